"""Fuzz and soak of the generated C, outside Python's loop (runtime/fuzz_harness.c, soak_harness.c).

  python -m pfcgen.runtime.tools.harness fuzz --calls 1000000   # ASan + UBSan, random inputs into pfc_step
  python -m pfcgen.runtime.tools.harness fuzz --robot ur5       # one robot (default: every generated one)
  python -m pfcgen.runtime.tools.harness soak --steps 10000000  # closed loop with the generated plant

Both compile a robot's generated sources (generated/<robot>/<robot>_functions.c, $PFCGEN_GENERATED
honoured) with the harness (-I generated/<robot>: the harness uses the generic names of its
pfcgen.h) into a binary next to them, write the input buffers (valid paths and operating
points, prepared here with the runtime) into a file, run it and print its report.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path as FsPath

import numpy as np

from ..controller import Controller
from ..library import DEFAULT_ROBOT, CFunction, generated_robots, load, robot_dir
from ..errors import PfcgenError
from ..path import Path
from ..robot import load_robot

HARNESS_C = FsPath(__file__).resolve().parent / "harness_c"  # the C harnesses
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=undefined", "-fno-omit-frame-pointer"]
SAN_ENV = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:halt_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}


def compile_harness(name: str, sanitize: bool, opt: str = "-O2", robot: str = DEFAULT_ROBOT,
                    defines: tuple = ()) -> FsPath:
    """Compile runtime/<name>.c with the robot's generated sources; cached by the hash of both."""
    gen = robot_dir(robot)
    src = gen / f"{robot}_functions.c"
    if not src.exists():
        raise PfcgenError(f"{src} not found: run `pfcgen generate --robot {robot}` first")
    harness = HARNESS_C / f"{name}.c"
    flags = [opt, "-g", "-std=c99", "-Wall", *(SANITIZE if sanitize else []), *defines]
    key = hashlib.sha256(src.read_bytes() + harness.read_bytes() + " ".join(flags).encode()).hexdigest()[:12]
    exe = gen / f"{name}{'_asan' if sanitize else ''}_{key}"
    if not exe.exists():
        cc = os.environ.get("CC", "gcc")
        tmp = exe.with_name(f"{exe.name}.{os.getpid()}.tmp")  # per process: pytest workers may build it at once
        subprocess.run([cc, *flags, f"-I{gen}", str(harness), str(src), "-o", str(tmp), "-lm"], check=True)
        tmp.replace(exe)
    return exe


def fuzz_paths(robot=None):
    """A few valid paths of the robot: open, closed, straight, self-intersecting (poses for an arm)."""
    if robot is not None and robot.lib.m_r:
        return arm_fuzz_paths(robot)
    from ..sim.delta import COMPLEX_PATH, NOTCH_PATH

    a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    ellipse = np.stack([0.09 * np.cos(a), 0.07 * np.sin(a), 0.14 + 0.02 * np.sin(2 * a)], 1)
    eight = np.stack([0.08 * np.sin(a), 0.06 * np.sin(a) * np.cos(a), 0.14 + 0.02 * np.sin(2 * a)], 1)
    line = np.stack([np.linspace(-0.08, 0.08, 6), np.zeros(6), np.full(6, 0.14)], 1)
    return [Path.from_points(COMPLEX_PATH), Path.from_points(NOTCH_PATH), Path.from_points(ellipse, closed=True),
            Path.from_points(eight, closed=True), Path.from_points(line)]


def arm_fuzz_paths(robot):
    """Pose paths of an arm around its nominal tool pose: the two experiments' paths (a 3-D curve
    turning and tilting the tool, a straight seam) and a closed circle along which the tool turns
    once about its axis (an anti-periodic quaternion spline)."""
    from scipy.spatial.transform import Rotation

    from ..sim.arm import experiments

    paths = [Path.from_poses(c["path"]["points"], c["path"]["orientations"])
             for c in experiments(robot).values()]
    y0, R0 = robot.pose(robot.nominal_q)
    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    pts = y0 + np.stack([0.06 * np.cos(a), 0.05 * np.sin(a), 0.02 * np.sin(2 * a)], 1)
    quats = [(Rotation.from_matrix(R0) * Rotation.from_rotvec([0.0, 0.0, ai])).as_quat() for ai in a]
    return paths + [Path.from_poses(pts, quats, closed=True)]


def _near_pose(robot, path, theta, rng, q_path):
    """An arm configuration next to the pose of `path` at theta: 3 mm and 1 degree off."""
    from scipy.spatial.transform import Rotation

    th_s, qs = q_path
    q0 = qs[int(np.argmin(np.abs(th_s - theta)))]
    R = path.orientation(theta) @ Rotation.from_rotvec(np.radians(1.0) * rng.uniform(-1, 1, 3)).as_matrix()
    return robot.ik(path.evaluate(theta) + rng.uniform(-3e-3, 3e-3, 3), R, q0)


# the steps `fuzz` takes (pfc_step's signature) and the Controller keywords that select each
FUZZ_STEPS = {"pfc_step": {}, "pfc_step_dc": {"delay_compensation": True},
              "pfc_step_vo": {"velocity_observer": 100.0},
              "pfc_step_vo_dc": {"velocity_observer": 100.0, "delay_compensation": True}}


def _step_inputs(robot, path, theta, rng, q_path=None, step="pfc_step"):
    """Every input of `step` (FUZZ_STEPS) at a valid operating point next to `path`."""
    ctrl = Controller(robot, path, check_workspace=False, **FUZZ_STEPS[step])
    m, nf = robot.lib.m, robot.lib.f_size
    if robot.lib.m_r:
        q = _near_pose(robot, path, theta, rng, q_path)
    else:
        q = robot.ik(path.evaluate(theta) + rng.uniform(-3e-3, 3e-3, 3))
    ctrl.reset(q)
    step = ctrl.step_function
    step.input("q")[:] = q
    step.input("dq")[:] = rng.uniform(-0.1, 0.1, m)
    step.input("f_meas")[:] = rng.uniform(-5, 5, nf)
    step.input("ref")[:] = 0.0
    step.input("ref")[0] = ctrl.state[ctrl.state_layout.index("eta1")]
    step.input("x")[:] = ctrl.state
    return [np.asarray(a, dtype=np.float64) for a in step.inputs]


def fuzz(calls: int = 1_000_000, seed: int = 1, sanitize: bool = True, verbose: bool = True,
         robot: str = DEFAULT_ROBOT, step: str = "pfc_step") -> dict:
    """`calls` random steps into the robot's pfc_step (or another of FUZZ_STEPS); the report's
    key=value pairs as a dict (robot, calls, bad, faults, bit<b> counts, returncode, stderr)."""
    if step not in FUZZ_STEPS:
        raise PfcgenError(f"--step {step!r}: one of {', '.join(FUZZ_STEPS)}")
    defines = (f"-DPFC_FUZZ_STEP={step}",) if step != "pfc_step" else ()
    exe = compile_harness("fuzz_harness", sanitize, opt="-O1" if sanitize else "-O2", robot=robot, defines=defines)
    rob, rng = load_robot(robot), np.random.default_rng(seed)
    blocks = []
    for path in fuzz_paths(rob):
        q_path = rob.path_joints(path, 100) if rob.lib.m_r else None
        for th in path.theta_0 + (path.theta_end - path.theta_0) * np.array([0.1, 0.4, 0.6, 0.9]):
            blocks.append(_step_inputs(rob, path, th, rng, q_path, step))
    with tempfile.TemporaryDirectory() as tmp:
        f = FsPath(tmp) / "fuzz_inputs.bin"
        np.concatenate([[float(len(blocks))]] + [a for b in blocks for a in b]).tofile(f)
        return _run([str(exe), str(f), str(calls), str(seed)], verbose)


def fuzz_passed(r: dict) -> bool:
    return (r["returncode"] == 0 and r.get("bad") == 0 and "runtime error" not in r["stderr"]
            and "ERROR: AddressSanitizer" not in r["stderr"])


SOAK_CFG = {
    "path": {"closed": True},
    "reference": {"start": 0.05, "v_max": 0.3, "t_acc": 0.5, "t_start": 0.2},
    "initial": {"offset": [0.0, 0.003, -0.002]},
}


def _delta_soak_simulation(steps: int, Ts: float):
    """The closed-loop run of the ellipse-like closed path of tests/conftest.py at 0.3 m/s."""
    from ..sim.simulation import Simulation

    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    pts = np.stack([0.09 * np.cos(a), 0.07 * np.sin(a), 0.14 + 0.02 * np.sin(2 * a)], 1).tolist()
    end = 0.05 + 0.3 * (steps * Ts - 0.2 - 0.5)  # the reference moves until the last step
    cfg = {**SOAK_CFG, "path": {"points": pts, "closed": True},
           "reference": {**SOAK_CFG["reference"], "end": end}, "simulation": {"duration": 1.0, "Ts": Ts}}
    return Simulation(cfg, progress=False)


def _arm_soak_simulation(robot: str, steps: int, Ts: float):
    """An arm's closed pose path: the closed circle of arm_fuzz_paths (tool turning once about its
    axis per lap: an anti-periodic quaternion spline) at 0.1 m/s, in free space, started 3 mm and
    about 1 degree off; the payload on the sensor, compensated."""
    from ..sim.simulation import Simulation

    circle = arm_fuzz_paths(load_robot(robot))[-1]
    v = 0.1
    end = 0.05 + v * (steps * Ts - 0.2 - 0.5)
    cfg = {"path": {"points": circle.points.tolist(), "orientations": circle.quaternions.tolist(), "closed": True},
           "reference": {"start": 0.05, "end": end, "v_max": v, "t_acc": 0.5, "t_start": 0.2},
           "initial": {"offset": [0.0, 0.003, -0.002], "rotation_offset": [0.015, -0.01, 0.0]},
           "simulation": {"duration": 1.0, "Ts": Ts}}
    return Simulation(cfg, "free-space", robot=robot, progress=False)


def soak(steps: int = 10_000_000, verbose: bool = True, t_settle: float = 1.0, robot: str = DEFAULT_ROBOT) -> dict:
    """A long closed loop in C with the robot's generated plant around a closed path: the DELTA's
    ellipse-like path at 0.3 m/s, or an arm's closed pose path (_arm_soak_simulation)."""
    exe = compile_harness("soak_harness", sanitize=False, robot=robot)
    lib = load(robot)
    Ts = 1e-3
    sim = _arm_soak_simulation(robot, steps, Ts) if lib.m_r else _delta_soak_simulation(steps, Ts)
    q0, dq0 = sim.initial_state()
    sim.ctrl.reset(q0)
    step = sim.ctrl.step_function
    step.input("q")[:], step.input("dq")[:] = q0, dq0
    step.input("x")[:] = sim.ctrl.state
    plant = sim.plant  # not run yet: f_ext, f_sensor, f_noise (and the DELTA's theta_c) are zero
    values = {"q": q0, "dq": dq0, "p_robot": sim.p_plant, "p_contact": sim.p_contact, "dt": Ts, **sim.path.table()}
    for name in plant.input_names:
        if name in values:
            plant.input(name)[:] = values[name]
    peval = CFunction("path_eval", lib)
    for name in ("path_knots", "path_coeffs", "path_info"):
        peval.input(name)[:] = sim.path.table()[name]
    with tempfile.TemporaryDirectory() as tmp:
        f = FsPath(tmp) / "soak_inputs.bin"
        bufs = [*step.inputs, *sim.reference.inputs, *plant.inputs, *peval.inputs, np.array([t_settle])]
        np.concatenate([np.asarray(b, dtype=np.float64).ravel() for b in bufs]).tofile(f)
        out = _run([str(exe), str(f), str(steps)], verbose)
    out["path_length_m"] = sim.path.length
    return out


def _run(cmd, verbose):
    env = {**os.environ, **SAN_ENV}
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if verbose:
        sys.stdout.write(p.stdout)
        sys.stderr.write(p.stderr)
    out = {}
    for tok in p.stdout.split():
        k, _, v = tok.partition("=")
        try:
            out[k] = float(v)
        except ValueError:
            out[k] = v
    out["returncode"] = p.returncode
    out["stderr"] = p.stderr
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pfcgen.runtime.tools.harness", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    f = sub.add_parser("fuzz", help="random inputs into pfc_step (ASan + UBSan)")
    f.add_argument("--step", default="pfc_step", choices=list(FUZZ_STEPS),
                   help="the generated step to fuzz (default: pfc_step)")
    f.add_argument("--calls", type=int, default=1_000_000)
    f.add_argument("--seed", type=int, default=1)
    f.add_argument("--no-sanitize", action="store_true")
    f.add_argument("--robot", action="append", metavar="NAME",
                   help="a generated robot; repeat for several (default: every generated robot)")
    s = sub.add_parser("soak", help="closed loop around a closed path with the generated plant")
    s.add_argument("--steps", type=int, default=10_000_000)
    s.add_argument("--robot", default=DEFAULT_ROBOT, help="a generated robot (default: delta)")
    args = ap.parse_args(argv)
    try:
        if args.command == "fuzz":
            robots = args.robot or generated_robots()
            if not robots:
                raise PfcgenError("no generated robot: run `pfcgen generate` (or `make build`) first")
            ok = True
            for name in robots:
                load(name)  # a clear error for a robot that is not generated
                ok &= fuzz_passed(fuzz(args.calls, args.seed, not args.no_sanitize, robot=name, step=args.step))
        else:
            r = soak(args.steps, robot=args.robot)
            ok = r["returncode"] == 0 and r.get("orth_err_end", 1) <= 1e-12
    except PfcgenError as exc:
        print(f"pfcgen: error: {exc}", file=sys.stderr)
        return 1
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
