"""pfcgen command line: generate, build, info, simulate (its log as .npz, .mcap or .parquet: write_log),
embed, bench, sweep, fmu; every command's help ends in examples and the configuration it reads
(cli_help.py).

Exit codes: 0 success, 1 a pfcgen error (bad path, config, missing library, a
simulation stopped by a controller fault; one line on stderr, no traceback), 2 bad
command-line usage.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path as FsPath

import numpy as np

from ..errors import PfcgenError
from . import bench, cli_help, embed, fmu, sweep


def _robot_names(args) -> list[str]:
    return [r for r in (args.robot or ["delta"])]


def _cmd_generate(args):
    import os

    from pfcgen.codegen.generate import generate
    from pfcgen.codegen.robots import RobotError, get_robot

    from ..library import generated_dir

    out = FsPath(args.out) if args.out else generated_dir()
    if args.out:  # the runtime must find what it generated: later commands in this process too
        os.environ["PFCGEN_GENERATED"] = str(out.resolve())
    joints = args.joints.split(",") if args.joints else None
    robots = _robot_names(args)
    if (args.tool or joints or args.name or args.redundancy) and len(robots) != 1:
        raise PfcgenError("--tool, --joints, --name and --redundancy describe one robot: give one --robot")
    for robot in robots:
        try:
            spec = get_robot(robot, args.tool, joints, args.name, args.redundancy)
        except RobotError as exc:
            raise PfcgenError(str(exc)) from None
        generate(out, spec)
    return 0


def _cmd_build(args):
    from ..engine.build import build
    from ..library import generated_robots

    robots = args.robot or generated_robots() or ["delta"]
    for robot in robots:
        secs = build(robot, cc=args.cc, opt=args.opt)
        print(f"built {robot} in {secs:.2f} s")
    return 0


def _arm_info(args):
    from ..robot import load_robot

    robot = load_robot(args.robot)
    m = robot.meta
    info = {
        "robot": args.robot, "family": robot.family, "description": m["description"],
        "m": m["robot"]["m"], "m_t": m["robot"]["m_t"], "m_r": m["robot"]["m_r"], "units": m["robot"]["units"],
        "urdf": m["urdf"], "base": m["base"], "tool": m["tool"],
        "joints": m["joints"], "nominal_q": m["robot"]["nominal_q"],
        "parameters": {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in robot.layout.as_dict(robot.p).items()},
        "parameter_units": {e: robot.layout.entries[e]["unit"] for e in robot.layout.names()},
        "workspace": robot.workspace(),
        "nseg_max": m["nseg_max"], "newton_iters": m["newton_iters"], "casadi_version": m["casadi_version"],
        "functions": sorted(m["functions"]),
    }
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{args.robot}: {info['description']}; m = {info['m']} (m_t = 3, m_r = {info['m_r']})")
    print(f"tool frame {info['tool']}, base {info['base']}")
    for j in info["joints"]:
        print(f"  {j['name']:24s} {j['type']:10s} [{j['lower']:8.4f}, {j['upper']:8.4f}]  "
              f"velocity {j.get('velocity', float('nan')):g}, effort {j.get('effort', float('nan')):g}")
    ws = info["workspace"]
    print(f"workspace (sampled, {ws['samples']} configurations): tool at {ws['distance_from_base'][0]:.3f}-"
          f"{ws['distance_from_base'][1]:.3f} m from the base, z in [{ws['z'][0]:.3f}, {ws['z'][1]:.3f}] m")
    return 0


def _cmd_info(args):
    from ..library import load, meta
    from ..robot import DeltaRobot

    if load(args.robot).family != "delta":
        return _arm_info(args)
    robot = DeltaRobot(args.robot)
    m = meta(args.robot)
    info = {
        "robot": "DELTA robot with three linear drives (Sec. V-A)",
        "geometry": {k: v["value"] for k, v in m["geometry"].items()},
        "parameters": robot.layout.as_dict(robot.p),
        "parameter_units": {e: robot.layout.entries[e]["unit"] for e in robot.layout.names()},
        "workspace": robot.workspace(),
        "nseg_max": m["nseg_max"],
        "newton_iters": m["newton_iters"],
        "casadi_version": m["casadi_version"],
        "functions": sorted(m["functions"]),
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(info["robot"])
        for k, v in info["geometry"].items():
            print(f"  {k:10s} {v}")
        for k, v in info["parameters"].items():
            print(f"  {k:10s} {v} {info['parameter_units'][k]}")
        ws = info["workspace"]
        print(f"workspace: vertical cylinder, centre {ws['centre']} m, radius {ws['radius']} m, "
              f"height {ws['height']} m (reachable in the stroke, cond(J) < {ws['cond_max']})")
        print(f"path table: at most {info['nseg_max']} segments; Newton iterations per step: {info['newton_iters']}")
    return 0


def write_log(log: dict, out: str, robot: str, experiment: str) -> None:
    """The run's log into `out`, in the format its suffix names: .mcap (ROS 2 messages, log_mcap.py),
    .parquet (one row per period, log_parquet.py), else .npz (numpy's savez, as sim.run() returns it)."""
    out = FsPath(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".mcap":
        from . import log_mcap

        log_mcap.write(log, out, robot, experiment)
    elif out.suffix.lower() == ".parquet":
        from . import log_parquet

        log_parquet.write(log, out, robot, experiment)
    else:
        np.savez_compressed(out, **log)


def _compliance_companion(sim, cfg: dict, args):
    """The polishing run once more in compliance mode (the impedance alone), for the figures and
    the summary; None where the run itself is not in force mode."""
    if sim.ctrl.mode != "force":
        return None
    from ..sim import config as cfgmod
    from ..sim.simulation import Simulation

    other = cfgmod.merge(cfg, {"control": {"mode": "compliance"}})
    return Simulation(other, args.experiment, progress=not args.quiet, robot=args.robot, engine=args.engine).run()


def _cmd_simulate(args):
    from ..sim import config as cfgmod
    from ..sim.simulation import Simulation
    from ..sim.summary import summary

    cfg = cfgmod.load(args.config) if args.config else {}
    sim = Simulation(cfg, args.experiment, progress=not args.quiet, robot=args.robot, engine=args.engine)
    log = sim.run()
    for out in args.out or []:
        write_log(log, out, args.robot, args.experiment)
    files = []
    companion = _compliance_companion(sim, cfg, args) if args.experiment == "polishing" else None
    if args.plot and args.experiment == "polishing":  # with the same run in compliance mode beside it
        from .force_plots import polishing_figures

        files = polishing_figures(log, companion, args.plot)
    elif args.plot:
        from . import plots

        files = plots.figures(args.experiment, log, args.plot)
    s = summary(log)
    if companion is not None:  # the same run in compliance mode: its force against the same set point
        from ..sim.force_metrics import force_summary

        s["compliance_mode"] = force_summary(companion, f_ref=s.get("force", {}).get("f_ref"))
    s.update({"robot": args.robot, "experiment": args.experiment, "log": (args.out[0] if len(args.out) == 1 else args.out) if args.out else None, "plots": [str(f) for f in files]})
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        for k, v in s.items():
            print(f"{k}: {v}")
    if s.get("stopped"):  # the run ended early on a controller fault: the log is written, but say so
        print(f"pfcgen: error: the simulation stopped on a controller fault at {s['stopped']}", file=sys.stderr)
        return 1
    return 0


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pfcgen", description="CasADi-generated path following and compliance "
                                 "control (Bischof, Glueck, Kugi) for fully actuated robots: the paper's DELTA "
                                 "robot and serial arms from URDF")
    sub = ap.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="derive everything with CasADi and write C into generated/")
    g.add_argument("--out", help="output folder (default: $PFCGEN_GENERATED, a checkout's generated/, "
                   "else ~/.cache/pfcgen/generated)")
    g.add_argument("--robot", action="append", metavar="NAME|FILE.urdf",
                   help="bundled robot (delta, ur5, panda, iiwa14) or a URDF file; repeat for several (default: delta)")
    g.add_argument("--tool", help="URDF: the tool frame (a link name); a bundled arm: another link of its "
                   "URDF as the tool frame (with its own --name)")
    g.add_argument("--joints", help="URDF: the 6 (7 with --redundancy) actuated joints, comma separated "
                   "(default: the chain to the tool)")
    g.add_argument("--redundancy", metavar="SPEC", help="a 7-joint arm's extra output: joint:NAME (y_n = q of "
                   "joint NAME; panda, iiwa14: joint 3 by default) or arm-angle[:X,Y,Z] (an S-R-S arm's "
                   "swivel angle from the reference vector X,Y,Z)")
    g.add_argument("--name", help="URDF: the robot's name (prefix of its C symbols; default: the URDF's name)")
    g.set_defaults(func=_cmd_generate)
    b = sub.add_parser("build", help="compile generated/<robot>/ into its shared library")
    b.add_argument("--robot", action="append", metavar="NAME", help="robot to build; repeat (default: every generated one)")
    b.add_argument("--cc", help="C compiler (default: $CC or gcc)")
    b.add_argument("--opt", help="optimisation flag, e.g. -O3 (default -O2)")
    b.set_defaults(func=_cmd_build)
    i = sub.add_parser("info", help="robot parameters and workspace")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.add_argument("--robot", default="delta", help="a generated robot (default: delta)")
    i.set_defaults(func=_cmd_info)
    s = sub.add_parser("simulate", help="run one of the paper's experiments in closed loop")
    s.add_argument("experiment", choices=["free-space", "compliance", "polishing"])
    s.add_argument("--config", help="TOML file overriding the experiment's defaults")
    s.add_argument("--out", action="append", metavar="FILE", help="write the log; its suffix picks the format: "
                   ".npz (numpy), .mcap (ROS 2 messages: Foxglove, PlotJuggler, ros2 bag; the logs extra), "
                   ".parquet (pandas); repeat for several files of the same run")
    s.add_argument("--plot", metavar="DIR", help="write PNG figures into DIR")
    s.add_argument("--json", action="store_true", help="print the summary as JSON")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--robot", default="delta", help="a generated robot (default: delta; e.g. ur5)")
    s.add_argument("--engine", choices=["python", "c"], help="the loop: python (one ctypes call per function and "
                   "period) or c (the whole run in one call into C, the same log); default: the config's "
                   "[simulation] engine, else python")
    s.set_defaults(func=_cmd_simulate)
    for mod in (embed, bench, sweep, fmu):  # further subcommands, each module defines add_parser(sub)
        mod.add_parser(sub)
    cli_help.apply(ap, sub)  # examples and the config each command reads, in every epilog
    return ap


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except PfcgenError as exc:
        print(f"pfcgen: error: {exc}", file=sys.stderr)
        return 1
    except subprocess.CalledProcessError as exc:
        print(f"pfcgen: error: command failed ({exc.returncode}): {' '.join(map(str, exc.cmd))}", file=sys.stderr)
        return 1
    except FileNotFoundError as exc:
        print(f"pfcgen: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # the reader closed the pipe (`pfcgen info | head`): stop quietly, as cat does
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes stdout at exit
        return 141  # 128 + SIGPIPE, the shell's code for a writer whose reader went away


if __name__ == "__main__":
    sys.exit(main())
