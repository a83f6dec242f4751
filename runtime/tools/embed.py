"""`pfcgen embed DIR [--robot NAME]`: a standalone C folder that runs the closed loop of
Simulation.run for any generated robot.

The folder holds the robot's generated C and headers, run_data.c/.h (every input of the run,
written from the same Simulation setup as the Python runtime, as exact C99 hex floats, and a
table of the constant inputs by name), the loop core pfc_loop.c (the same file for every robot:
it binds the generated functions' arguments by name), a Linux main (periodic 1 kHz loop), a
Cortex-M7 main with semihosting, and its own Makefile. Nothing in it needs Python.

`pfcgen embed DIR --report` reads the objects that `make -C DIR analysis` builds and prints
each target's code size and worst-case stack depth of pfc_step (and plant_step), and the
Cortex-M7's instructions of one pfc_step from `make -C DIR count-m7` (count_m7.txt).
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path as FsPath

import numpy as np

from ..engine import C_DIR
from ..engine.build import step_defines
from ..engine.run_table import loop_sizes_source, plant_states_from_x0, run_table
from ..errors import PfcgenError
from ..library import Layout, meta, robot_dir

TEMPLATE = FsPath(__file__).resolve().parent / "embed_template"  # main, Makefile, the M7's start-up
DEFAULT_ROBOT = "delta"


def generated_files(robot: str = DEFAULT_ROBOT) -> tuple[str, ...]:
    return (f"{robot}_functions.c", f"{robot}_functions.h", f"{robot}.h", "pfcgen.h")

TEMPLATE_FILES = ("main.c", "main_m7.c", "count_m7.c", "startup_m7.c", "mps2_an500.ld", "Makefile", "README.md")
LOOP_CORE_FILES = ("pfc_loop.c", "pfc_loop.h")  # from the engine's C (engine/c/)
DRIVE_FILES = ("pfc_drive.c", "pfc_drive.h")  # the encoders and drives, with [sensor]/[loop]/[actuator] keys
ANALYSIS_TARGETS = ("host", "aarch64", "m7")


def log_columns(m: int, f_size: int, rotation: bool) -> tuple[str, ...]:
    """The columns of pfc_loop's log (pfc_log_groups in pfc_loop.c) for a robot of m joints."""
    vec = lambda name, n: tuple(f"{name}{i}" for i in range(n))  # noqa: E731
    return ("t", *vec("q", m), *vec("dq", m), *vec("tau", m), "theta", "eta1", "xi1", "xi3", "eta1_ref",
            "alpha", *(("rot_error",) if rotation else ()), *vec("f_meas", f_size), "status")


def robot_log_columns(robot: str = DEFAULT_ROBOT) -> tuple[str, ...]:
    r = meta(robot)["robot"]
    return log_columns(r["m"], r["f_size"], r["m_r"] > 0)


LOG_COLUMNS = log_columns(3, 3, False)  # the DELTA's


def c_double(v: float) -> str:
    """An exact C99 literal of a double (hex float), so the C run starts bit for bit where Python does."""
    v = float(v)
    if not np.isfinite(v):
        raise PfcgenError(f"run data must be finite, got {v}")
    return "0.0" if v == 0.0 and not np.signbit(v) else v.hex()


def _array(name: str, size_macro: str, values, names=None) -> str:
    values = np.asarray(values, dtype=float).ravel()
    lines = [f"const double {name}[{size_macro}] = {{"]
    if names is not None:
        for v, n in zip(values, names):
            lines.append(f"  {c_double(v)},  /* {n} = {v!r} */")
    else:
        items = [c_double(v) for v in values]
        for i in range(0, len(items), 4):
            lines.append("  " + ", ".join(items[i:i + 4]) + ",")
    lines.append("};")
    return "\n".join(lines)


def _entry_names(lay: Layout) -> list[str]:
    out = []
    for n, e in lay.entries.items():
        out += [n] if e["size"] == 1 else [f"{n}[{i}]" for i in range(e["size"])]
    return out


def run_inputs(experiment: str = "free-space", cfg: dict | None = None, robot: str = DEFAULT_ROBOT) -> dict:
    """Every input of the closed loop, from the same Simulation set-up as `pfcgen simulate --robot ROBOT`."""
    from ..sim.simulation import Simulation

    sim = Simulation(cfg or {}, experiment, progress=False, robot=robot)
    q0, dq0 = sim.initial_state()
    return {
        "sim": sim, "robot": robot, "experiment": experiment, "steps": sim.steps, "Ts": sim.Ts, "q0": q0, "dq0": dq0,
        "p_ctrl": sim.ctrl.p_ctrl, "p_robot": sim.robot.p, "p_plant": sim.p_plant, "p_contact": sim.p_contact,
        "p_ref": sim.reference.input("p_ref").copy(), "path": sim.path.table(), "noise": sim.noise(),
        "drive": sim.drive if sim.drive.active else None,
    }


def check_carried(sim) -> None:
    """The folder runs the generated plant, pfc_step (or pfc_step_dc, pfc_step_vo, pfc_step_vo_dc with
    [loop] delay_compensation, velocity_observer)
    and the drive model of pfc_drive.c: a config that needs more is refused in one line."""
    ctrl = sim.ctrl
    why = ("[[path.changes]]: the embedded loop follows one path" if sim.changes else
           "[plant] engine = \"mujoco\": the embedded loop steps the generated plant" if sim.plant is None else
           f"[plant] integrator = \"fast\": the embedded loop steps {sim.plant.name.replace('_fast', '')}"
           if sim.plant.name != "plant_step" else
           f"[control] frame = {ctrl.frame!r}: the embedded loop calls pfc_step (parallel transport)"
           if ctrl.frame != "parallel-transport" else
           f"[robot] torque_interface = {ctrl.torque_interface!r}: the embedded loop's plant takes the full torque"
           if ctrl.torque_interface != "full" else
           f"[sensor] external = {ctrl.external!r}: the embedded loop reads the wrench sensor"
           if ctrl.external != "wrench" else
           "[force] on_contact_lost = \"stop\": the embedded loop runs every period (its status word has CONTACT_LOST)"
           if ctrl.on_contact_lost != "hold" else None)
    if why:
        raise PfcgenError(f"pfcgen embed cannot carry {why} (`pfcgen simulate` runs it)")


def loop_defines(sim) -> str:
    """The loop core's macros for the run's controller step (pfc_loop.h)."""
    return " ".join(step_defines(sim.ctrl.lib.meta, sim.ctrl.step_function.name))


def drive_sources(drive) -> tuple[list[str], list[str]]:
    """run_data.h/.c lines of struct pfc_drive pfc_run_drive (pfc_drive.h) for an active Drive
    (sim/drive.py): its parameters, the torque noise table, a static work array; no log."""
    from ..sim.drive import VELOCITY

    h = ["", '#include "pfc_drive.h"', "#define PFC_RUN_DRIVE 1  /* encoders and drives between plant and step */",
         "extern struct pfc_drive pfc_run_drive;"]
    c = [""]

    def arr(name, values):
        if values is None:
            return "0"
        c.append(_array(f"pfc_run_drive_{name}", "PFC_M", values, [f"{name}[{i}]" for i in range(len(values))]))
        return f"pfc_run_drive_{name}"
    res, rate = arr("resolution", drive.resolution), arr("dtau_max", drive.dtau_max)
    ripple, period = arr("ripple", drive.ripple), arr("ripple_period", drive.ripple_period)
    noise = "0"
    if drive.tau_noise is not None:
        rows = ",\n".join("  {" + ", ".join(c_double(v) for v in row) + "}" for row in drive.tau_noise)
        c.append(f"static const double pfc_run_drive_tau_noise[PFC_RUN_STEPS][PFC_M] = {{\n{rows}\n}};")
        noise = "&pfc_run_drive_tau_noise[0][0]"
    c += ["static double pfc_run_drive_work[PFC_DRIVE_WORK_SIZE];",
          f"struct pfc_drive pfc_run_drive = {{{res}, {VELOCITY.index(drive.velocity)}, {c_double(drive.alpha)}, "
          f"{int(drive.delay)}, {rate}, {noise}, {drive.steps if drive.tau_noise is not None else 0}, "
          f"pfc_run_drive_work, 0, 0, 0, {ripple}, {period}}};"]
    return h, c


def run_data_sources(inp: dict) -> tuple[str, str]:
    robot = inp.get("robot", DEFAULT_ROBOT)
    r = meta(robot)["robot"]
    M, F = r["m"], r["f_size"]
    rows = run_table(robot, inp["p_ctrl"], inp["p_robot"], inp["p_plant"], inp["p_contact"], inp["p_ref"], inp["path"])
    # (role or None, name in the functions, C array, size macro, values, entry names)
    consts = [(r.role, r.name, f"pfc_run_{r.key}", r.size_macro, r.values,
               _entry_names(Layout(r.layout, robot)) if r.layout else None) for r in rows]
    from_x0 = plant_states_from_x0(robot)
    has_noise = inp["noise"] is not None
    h = [
        "/* run_data.h - inputs of one closed-loop run, written by `pfcgen embed`; do not edit. */",
        "#ifndef PFC_RUN_DATA_H",
        "#define PFC_RUN_DATA_H",
        '#include "pfc_loop.h"',
        "",
        f'#define PFC_RUN_EXPERIMENT "{inp["experiment"]}"',
        f"#define PFC_RUN_STEPS {inp['steps']}",
        f"#define PFC_RUN_TS {c_double(inp['Ts'])}  /* {inp['Ts']!r} s */",
        f"#define PFC_RUN_HAS_NOISE {int(has_noise)}",
        "",
        "extern const struct pfc_run pfc_run;  /* the run for pfc_loop_init: the tables below */",
        "extern const struct pfc_run_input pfc_run_inputs[];  /* ends with a null name */",
        "extern const struct pfc_run_state pfc_run_state_from_x0[];  /* ends with a null name */",
        "",
        f"extern const double pfc_run_q0[PFC_M];  /* initial joint positions ({r['units']['q']}) */",
        f"extern const double pfc_run_dq0[PFC_M];  /* initial joint velocities ({r['units']['dq']}) */",
    ]
    docs = {"p_ctrl": "controller parameters, layout p_ctrl", "p_robot": "robot model of the controller (nominal)",
            "p_plant": "robot parameters of the simulated plant", "p_contact": "workpiece and sensor of the plant",
            "p_ref": "reference trajectory eta1^d(t)"}
    for _, _, cname, macro, _, _ in consts:
        key = cname[len("pfc_run_"):]
        h.append(f"extern const double {cname}[{macro}];" + (f"  /* {docs[key]} */" if key in docs else ""))
    if has_noise:
        h.append("extern const double pfc_run_f_noise[PFC_RUN_STEPS][PFC_F_SIZE];  /* sensor noise of each step */")
    drive = inp.get("drive")
    drive_h, drive_c = drive_sources(drive) if drive is not None else ([], [])
    h += [*drive_h, "", "#endif /* PFC_RUN_DATA_H */", ""]
    c = [
        f"/* run_data.c - inputs of the {inp['experiment']} run of robot {robot} ({inp['steps']} steps of "
        f"{inp['Ts']!r} s), written by `pfcgen embed`",
        " * from the same Simulation setup as `pfcgen simulate`; hex floats are exact. Do not edit. */",
        '#include "run_data.h"',
        "",
        _array("pfc_run_q0", "PFC_M", inp["q0"], [f"q0[{i}]" for i in range(M)]),
        _array("pfc_run_dq0", "PFC_M", inp["dq0"], [f"dq0[{i}]" for i in range(M)]),
    ]
    if len(inp["q0"]) != M or len(inp["dq0"]) != M:
        raise PfcgenError(f"run data q0, dq0 must have {M} values")
    for _, _, cname, macro, values, names_ in consts:
        c.append(_array(cname, macro, values, names_))
    c.append("const struct pfc_run_input pfc_run_inputs[] = {")
    for scope, name, cname, macro, _, _ in consts:
        c.append(f'  {{{f"{chr(34)}{scope}{chr(34)}" if scope else "0"}, "{name}", {cname}, {macro}}},')
    c += ["  {0, 0, 0, 0}};",
          "const struct pfc_run_state pfc_run_state_from_x0[] = {",
          *[f'  {{"{s}", PFC_X_{x.upper()}}},' for s, x in from_x0],
          "  {0, 0}};"]
    if has_noise:
        if inp["noise"].shape[1] != F:
            raise PfcgenError(f"sensor noise must have {F} columns")
        rows = ",\n".join("  {" + ", ".join(c_double(v) for v in row) + "}" for row in inp["noise"])
        c.append(f"const double pfc_run_f_noise[PFC_RUN_STEPS][PFC_F_SIZE] = {{\n{rows}\n}};")
    c.append("const struct pfc_run pfc_run = {pfc_run_inputs, pfc_run_state_from_x0, pfc_run_q0, pfc_run_dq0, PFC_RUN_TS, "
             + ("&pfc_run_f_noise[0][0]" if has_noise else "0") + ", PFC_RUN_STEPS};")
    c += drive_c
    return "\n".join(h), "\n".join(c) + "\n"


def embed(out: FsPath, experiment: str = "free-space", cfg: dict | None = None, verbose: bool = True,
          robot: str = DEFAULT_ROBOT) -> dict:
    """Write the standalone folder `out` for `robot`; return the run inputs (with the Simulation in 'sim')."""
    gen = robot_dir(robot)
    missing = [f for f in generated_files(robot) if not (gen / f).exists()]
    if missing:
        raise PfcgenError(f"{', '.join(missing)} not found in {gen}: run `make generate` (or "
                          f"`pfcgen generate --robot {robot}`) first")
    inp = run_inputs(experiment, cfg, robot)
    check_carried(inp["sim"])
    h, c = run_data_sources(inp)
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*_functions.[ch]"):  # a folder written before for another robot
        if not old.name.startswith(f"{robot}_"):
            old.unlink()
    for f in generated_files(robot):
        shutil.copyfile(gen / f, out / f)
    drive = inp["drive"] is not None
    (out / "robot.mk").write_text(f"ROBOT = {robot}\nLOOP_DEFS = {loop_defines(inp['sim'])}\n"
                                  f"DRIVE = {' '.join(DRIVE_FILES) if drive else ''}\n")
    for f in TEMPLATE_FILES:
        shutil.copyfile(TEMPLATE / f, out / f)
    for f in LOOP_CORE_FILES + (DRIVE_FILES if drive else ()):
        shutil.copyfile(C_DIR / f, out / f)
    for f in () if drive else DRIVE_FILES:  # a folder written before with a drive
        (out / f).unlink(missing_ok=True)
    (out / "run_data.h").write_text(h)
    (out / "pfc_loop_sizes.h").write_text(loop_sizes_source(robot))
    (out / "run_data.c").write_text(c)
    if verbose:
        print(f"wrote {out}: robot {robot}, {inp['experiment']}, {inp['steps']} steps of {inp['Ts']} s; "
              f"`make -C {out} run` runs it at 1 kHz")
    return inp


# -- reading logs and analysis objects ----------------------------------------------------------

def read_log(path: FsPath) -> dict[str, np.ndarray]:
    """The CSV of pfc_loop as columns."""
    with open(path) as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, i] for i, n in enumerate(names)}


def python_log_columns(log: dict) -> dict[str, np.ndarray]:
    """Simulation.run's log under the CSV's column names."""
    out = {"t": log["t"], "theta": log["theta"], "eta1": log["eta1"], "xi1": log["xi1"], "xi3": log["xi3"],
           "eta1_ref": log["eta1_ref"], "alpha": log["alpha"], "status": log["status"].astype(float)}
    if "rot_error" in log:
        out["rot_error"] = log["rot_error"]
    for key in ("q", "dq", "tau", "f_meas"):
        for i in range(log[key].shape[1]):
            out[f"{key}{i}"] = log[key][:, i]
    return out


def max_errors(a: dict, b: dict, n: int | None = None, columns=LOG_COLUMNS) -> dict[str, float]:
    """Largest |a - b| per log column over the first n rows."""
    return {k: float(np.max(np.abs(a[k][:n] - b[k][:n]))) for k in columns}


_CI_NODE = re.compile(r'node:\s*\{\s*title:\s*"([^"]+)"\s*label:\s*"([^"]*)"')
_CI_EDGE = re.compile(r'edge:\s*\{\s*sourcename:\s*"([^"]+)"\s*targetname:\s*"([^"]+)"')
_CI_FRAME = re.compile(r"(\d+) bytes \((\w+(?:,\w+)?)\)")


def call_graph(ci: FsPath) -> tuple[dict[str, int], dict[str, set], dict[str, str]]:
    """Frames (bytes), callees and frame qualifiers (static/dynamic/bounded) from gcc's -fcallgraph-info=su."""
    text = ci.read_text()
    frames, quals, edges = {}, {}, {}
    for title, label in _CI_NODE.findall(text):
        m = _CI_FRAME.search(label.replace("\\n", " "))
        frames[title] = int(m.group(1)) if m else 0
        quals[title] = m.group(2) if m else "external"
    for src, dst in _CI_EDGE.findall(text):
        edges.setdefault(src, set()).add(dst)
    return frames, edges, quals


def _short(title: str) -> str:
    return title.split(":")[-1]


# gcc's -fstack-usage qualifiers: "static" frames are exact; "dynamic,bounded" ones adjust the
# stack in the body (e.g. around calls) by an amount bounded at compile time, and the reported
# size is an upper bound; plain "dynamic" ones are not bounded.
BOUNDED_FRAMES = ("static", "dynamic,bounded", "external")


def stack_depth(ci: FsPath, root: str) -> tuple[int, list[str], bool, bool]:
    """Deepest stack below `root` (sum of frames along the worst call chain), the chain, whether
    every frame on it is static, and whether every frame is bounded (the sum is then a bound,
    not an estimate). External callees (libm) count 0."""
    frames, edges, quals = call_graph(ci)
    by_name = {_short(t): t for t in frames}
    if root not in by_name:
        raise PfcgenError(f"{root} not in the call graph {ci}")
    memo: dict[str, tuple[int, list[str], bool, bool]] = {}

    def walk(t, seen):
        if t in memo:
            return memo[t]
        best = (0, [], True, True)
        for c in edges.get(t, ()):
            if c in seen:
                raise PfcgenError(f"recursion through {_short(c)} in {ci}")
            d = walk(c, seen | {c})
            if d[0] > best[0]:
                best = d
        q = quals.get(t, "external")
        res = (frames.get(t, 0) + best[0], [_short(t)] + best[1], best[2] and q in ("static", "external"),
               best[3] and q in BOUNDED_FRAMES)
        memo[t] = res
        return res

    return walk(by_name[root], {by_name[root]})


def text_size(obj: FsPath, ci: FsPath, root: str, nm: str = "nm") -> tuple[int, int]:
    """(.text bytes of the functions reachable from root, .text bytes of the whole object), from nm."""
    frames, edges, _ = call_graph(ci)
    by_name = {_short(t): t for t in frames}
    reach, todo = set(), [by_name[root]]
    while todo:
        t = todo.pop()
        if t not in reach:
            reach.add(t)
            todo += list(edges.get(t, ()))
    names = {_short(t) for t in reach}
    out = subprocess.run([nm, "-S", "--defined-only", str(obj)], check=True, capture_output=True, text=True).stdout
    closure = total = 0
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "Tt":
            size = int(parts[1], 16)
            total += size
            if re.sub(r"\.cold(\.\d+)?$", "", parts[3]) in names:  # gcc's split-off cold parts
                closure += size
    return closure, total


def _folder_robot(folder: FsPath) -> str:
    mk = folder / "robot.mk"
    m = re.search(r"^ROBOT = (\w+)", mk.read_text(), re.M) if mk.exists() else None
    if not m:
        raise PfcgenError(f"{mk} missing or without `ROBOT = name`: write the folder with `pfcgen embed` first")
    return m.group(1)


NM = {"host": "nm", "aarch64": "aarch64-linux-gnu-nm", "m7": "arm-none-eabi-nm"}


def report(folder: FsPath, roots=("pfc_step", "plant_step")) -> dict:
    """Code size and stack depth per target from `make -C folder analysis`'s objects."""
    res = {}
    for target in ANALYSIS_TARGETS:
        d = folder / "build" / target
        robot = _folder_robot(folder)
        obj, ci = d / f"{robot}_functions.o", d / f"{robot}_functions.ci"
        if not obj.exists() or not ci.exists():
            continue
        res[target] = {}
        for root in roots:
            depth, chain, static, bounded = stack_depth(ci, f"{robot}_{root}")
            text, total = text_size(obj, ci, f"{robot}_{root}", NM[target] if shutil.which(NM[target]) else "nm")
            res[target][root] = {"text_bytes": text, "stack_bytes": depth, "stack_static": static, "stack_bounded": bounded,
                                 "stack_chain": chain, "object_text_bytes": total}
    if not res:
        raise PfcgenError(f"no analysis objects in {folder}/build: run `make -C {folder} analysis` first")
    counts = m7_instructions(folder)
    if counts and "m7" in res:
        res["m7"]["pfc_step"]["instructions"] = counts.get("pfc_step_instructions")
    return res


def m7_instructions(folder: FsPath) -> dict:
    """count_m7.txt of `make -C folder count-m7`: instructions of one pfc_step (and pfc_reference)
    on the Cortex-M7 build under QEMU -icount shift=0; {} where it was not run."""
    path = folder / "count_m7.txt"
    if not path.exists():
        return {}
    out = {}
    for line in path.read_text().splitlines():
        key, _, value = line.partition(" ")
        if key.endswith("_instructions"):
            out[key] = int(float(value))
    return out


def _cmd_embed(args):
    out = FsPath(args.dir)
    if args.report:
        r = report(out)
        if args.json:
            print(json.dumps(r, indent=2))
        else:
            print(f"{'target':8s} {'function':11s} {'.text (B)':>10s} {'stack (B)':>10s}  deepest chain")
            for target, funcs in r.items():
                for name, v in funcs.items():
                    flag = "" if v["stack_static"] else " (dynamic frame, bounded)" if v["stack_bounded"] \
                        else " (dynamic frame, unbounded)"
                    print(f"{target:8s} {name:11s} {v['text_bytes']:10d} {v['stack_bytes']:10d}  "
                          f"{' -> '.join(v['stack_chain'])}{flag}")
                print(f"{target:8s} {'(object)':11s} {next(iter(funcs.values()))['object_text_bytes']:10d}")
            n = r.get("m7", {}).get("pfc_step", {}).get("instructions")
            print(f"m7       pfc_step instructions per step: {n if n is not None else '-'}"
                  + ("" if n is not None else f" (run `make -C {out} count-m7`)"))
        return 0
    from ..sim import config as cfgmod

    cfg = cfgmod.load(args.config) if args.config else {}
    if args.duration is not None:
        cfg.setdefault("simulation", {})["duration"] = args.duration
    embed(out, args.experiment, cfg, robot=args.robot)
    return 0


def add_parser(sub) -> None:
    e = sub.add_parser("embed", help="write a standalone C folder (generated C, run data, main, Makefile) "
                       "that runs the closed loop at 1 kHz without Python")
    e.add_argument("dir", nargs="?", default="embed", help="output folder (default: embed/)")
    e.add_argument("--robot", default=DEFAULT_ROBOT, help="a generated robot (default: delta; e.g. ur5)")
    e.add_argument("--experiment", choices=["free-space", "compliance", "polishing"], default="free-space",
                   help="the run whose inputs the folder holds (polishing: force mode on its workpiece)")
    e.add_argument("--config", help="TOML file overriding the experiment's defaults (as for simulate)")
    e.add_argument("--duration", type=float, help="simulated time in s (default: the experiment's)")
    e.add_argument("--report", action="store_true",
                   help="print code size and stack use per target from `make -C DIR analysis`, and the M7's "
                   "instructions of one pfc_step from `make -C DIR count-m7`; writes nothing")
    e.add_argument("--json", action="store_true", help="with --report: print JSON")
    e.set_defaults(func=_cmd_embed)
