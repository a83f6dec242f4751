"""The public peer's own scenario side by side with pfcgen on the bundled iiwa14 (outside CI).

    pfcgen generate --robot iiwa14 --tool iiwa14_link_7 --name iiwa14_wrist --redundancy joint:iiwa14_joint_3
    pfcgen build --robot iiwa14_wrist
    python -m pfcgen.runtime.tools.peer_compare PEER_CHECKOUT [--path Linear] [--point wrist|flange]
        [--duration S] [--hadamard-min H] [--peer-python PYTHON]

PEER_CHECKOUT: a checkout of github.com/JeremyHTH/Path_Following_for_Fully_Actuated_Rigid_Body_Systems
(its package Path_Following_Package is run from there by peer_worker.py under PYTHON, an environment
with its own requirements: NumPy 1.x, SciPy, SymPy, Matplotlib, tqdm; nothing of it is part of
pfcgen). Per path, from one fixed start:

- the peer: its package's path frame, robot model and task-space control module with the gains of
  its demo, driven the way its demo loop drives them (the 7th row y_7 = q_3 with v_7 = 100 (0 - q_3)
  + 50 (0 - dq_3), u = J_H^-1 (v - J_H-dot dq) clipped to +-30, the computed torque on its own
  model, semi-implicit Euler, q wrapped to [-pi, pi)) at its 5 ms;
- pfcgen: the Controller of a generated iiwa14 (joint:iiwa14_joint_3 held at 0) on the generated
  plant (plant_step), at 5 ms and 1 ms. --point wrist (the default): the robot iiwa14_wrist, the
  bundled iiwa14 with the tool frame iiwa14_link_7, which sits at the wrist centre (joints 6 and 7
  have no offsets), the point the peer controls; --point flange: the bundled iiwa14 (its flange,
  0.126 m further along joint 7's axis). Its run stops at its first fault (the "stopped" column).
  --hadamard-min: its singularity guard on J_hat (default: the generated 1e-3); Random_smooth
  turns the tool at about 70 rad/m at its start, which puts J_hat's orientation rows close to its
  tangential one (a Hadamard ratio of 3.6e-4 there, the kinematic Jacobian's 0.17), so the default
  guard stops that run at its first step (the smallest ratio of each run goes to stderr).

The paths are the peer's "Linear" and "Random_smooth" (their points and orientations as its demo
builds them), the reference its open-path profile (rest 10 s, L/10 m/s for 10 s, rest 10 s, back
in 10 s). The peer's poses are of the wrist centre in a base frame at the shoulder: pfcgen's path
is the same poses moved to the iiwa14's base (+0.36 m), and for --point flange to its flange
(+0.126 m along the turning tool axis; Random_smooth's flange path has a cusp, which pfcgen's
Path refuses: that row says so). The start: the configuration with link 7 on the path's first
pose and q_3 = 0 (Newton on pfcgen's kinematics, joint limits not applied: the peer's paths start
outside the iiwa's joint 4 range), at rest. Each controller's errors are its own: the peer's xi_1,
xi_3 (wrist centre) and rotation error (against its desired orientation at the time-based
reference, as it computes it), pfcgen's xi1, xi3 (of the point it controls) and rotation error at
theta*.
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path as FilePath

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.spatial.transform import Rotation

from ...codegen.robots import iiwa14
from ..controller import Controller
from ..errors import ControllerFault, LibraryMissing, PfcgenError
from ..library import CFunction
from ..path import Path
from ..robot import ArmRobot
from ..sim.arm import contact_parameters
from ..sim.plants import GeneratedPlant
from .peer_worker import reference

GAINS = {"Kp_eta": 60, "Kd_eta": 50, "Kp_xi": 500, "Kd_xi": 50, "Kp_rot": 250, "Kd_rot": 200}  # its demo's
PEER_DT, DURATION, SETTLE = 0.005, 40.0, 1.0  # s: its demo's period and length; errors after SETTLE
U_CLIP = 30.0  # its demo's clip of u per entry


def peer_path(name: str):
    """The peer demo's pose path `name`: points (n x 3, m) and rotations (n x 3 x 3)."""
    if name == "Linear":
        n = 31
        pts = np.array([[0.1 + 0.3 * i / n, 0.1 + 0.3 * i / n, 0.25 + 0.1 * i / n] for i in range(n)])
        return pts, np.repeat(np.eye(3)[None], n, axis=0)
    if name == "Random_smooth":
        rng = np.random.default_rng(12345)
        s_ctrl, s = np.linspace(0.0, 1.0, 8), np.linspace(0.0, 1.0, 60)
        offsets = rng.normal(scale=0.05, size=(8, 3))
        offsets[0] = 0.0
        pts = make_interp_spline(s_ctrl, np.array([0.25, 0.15, 0.2]) + np.cumsum(offsets, axis=0), k=3)(s)
        angles = rng.normal(scale=0.4, size=(8, 3))
        angles[0] = 0.0
        return pts, Rotation.from_euler("zyx", make_interp_spline(s_ctrl, angles, k=3)(s)).as_matrix()
    raise PfcgenError(f"--path {name!r}: one of Linear, Random_smooth")


WRIST_TOOL = f"{iiwa14.NAME}_link_7"  # the bundled URDF's frame at the wrist centre
POINTS = {"wrist": f"{iiwa14.NAME}_wrist", "flange": iiwa14.NAME}  # --point: the generated robot pfcgen runs
START_GUESS = (0.8, 0.6, 0.0, 2.4, 0.0, 1.8, -0.8)  # rad: Newton's start for both paths' first poses


def pfcgen_poses(pts, rots, point: str):
    """The peer's wrist-centre poses (base at the shoulder) as poses of pfcgen's iiwa14 controlled
    at `point`: moved to its base, and for the flange along the turning tool axis."""
    pts = pts + np.array([0.0, 0.0, iiwa14.BASE_HEIGHT])
    return (pts + iiwa14.FLANGE * rots[:, :, 2] if point == "flange" else pts), rots


def load_robot(point: str) -> ArmRobot:
    """The generated iiwa14 that pfcgen runs for `point`; a one-line error with the commands that
    make it when it is missing."""
    name = POINTS[point]
    gen = (f"pfcgen generate --robot iiwa14 --tool {WRIST_TOOL} --name {name} --redundancy {iiwa14.REDUNDANCY}"
           if point == "wrist" else "pfcgen generate --robot iiwa14")
    make = f"{gen} && pfcgen build --robot {name}"
    try:
        robot = ArmRobot(name)
    except LibraryMissing:
        raise SystemExit(f"--point {point}: robot {name!r} is not built; make it with: {make}") from None
    tool = WRIST_TOOL if point == "wrist" else iiwa14.TOOL
    red = (robot.redundancy_spec or {}).get("spec")
    if robot.tool != tool or red != iiwa14.REDUNDANCY:
        raise SystemExit(f"--point {point}: robot {name!r} has tool {robot.tool!r} and extra output {red!r}, not "
                         f"{tool!r} and {iiwa14.REDUNDANCY!r}; remake it with: {make}")
    return robot


def start_configuration(robot: ArmRobot, p_tool, R, q_guess=START_GUESS) -> np.ndarray:
    """q with the robot's tool frame at (p_tool, R) and q_3 = 0, by Newton on the generated
    kinematics (no joint limits)."""
    q = np.array(q_guess, dtype=float)
    for _ in range(100):
        y, Rq = robot.pose(q)
        e = np.concatenate([p_tool - y, Rotation.from_matrix(R @ Rq.T).as_rotvec(), [-q[2]]])
        q = q + np.linalg.solve(np.vstack([robot.jacobian(q), robot.redundancy_row(q)]), e)
    if np.linalg.norm(e) > 1e-10:
        raise PfcgenError(f"no start configuration found (pose error {np.linalg.norm(e):.2g})")
    return (q + np.pi) % (2 * np.pi) - np.pi  # the same pose, each angle in [-pi, pi)


def run_peer(checkout: FilePath, python: str, pts, rots, q0, duration=DURATION, dt=PEER_DT):
    """The peer's demo loop (peer_worker.py) under `python`; per-step errors and step times."""
    cfg = {"robot": {"alpha": iiwa14.ALPHA, "a": iiwa14.A, "d": iiwa14.D, "offset": [0.0] * 7, "mass": iiwa14.MASS,
                     "com": iiwa14.COM, "inertia": iiwa14.INERTIA, "fv": iiwa14.FV, "fc": iiwa14.FC,
                     "gravity": [0.0, 0.0, -9.81], "range_deg": iiwa14.RANGE_DEG},
           "points": np.asarray(pts).tolist(), "rotations": np.asarray(rots).tolist(), "q0": np.asarray(q0).tolist(),
           "dt": dt, "duration": duration, "gains": GAINS, "u_clip": U_CLIP}
    with tempfile.TemporaryDirectory() as tmp:
        (FilePath(tmp) / "in.json").write_text(json.dumps(cfg))
        r = subprocess.run([python, str(FilePath(__file__).with_name("peer_worker.py")), str(checkout),
                            str(FilePath(tmp) / "in.json"), str(FilePath(tmp) / "out.npz")],
                           capture_output=True, text=True, cwd=tmp)
        if r.returncode:
            return np.zeros((0, 6)), np.zeros(0), "the peer's loop failed: " + (r.stderr.strip().splitlines() or ["?"])[-1]
        out = np.load(FilePath(tmp) / "out.npz")
        return out["rows"], out["times"], ""


def run_pfcgen(robot: ArmRobot, path: Path, q0, dt, duration=DURATION, hadamard_min=None):
    """pfcgen's Controller on the generated plant until its first fault; per-step errors and step
    times, why it stopped, and the smallest Hadamard ratio of J_hat (the faulted step's included)."""
    guard = {} if hadamard_min is None else {"hadamard_min": hadamard_min}
    ctrl = Controller(robot, path, Ts=dt, redundancy_ref=0.0, check_workspace=False, on_fault="raise", **guard)
    ctrl.reset(q0)
    plant = GeneratedPlant(CFunction("plant_step", robot.lib), robot.p, contact_parameters({}, robot, path),
                           path.table(), dt)
    plant.reset(q0, np.zeros(7), ctrl.state, ctrl.state_layout)
    D = ctrl.diag_layout
    i = {n: D.index(n) for n in ("xi1", "xi3", "rot_error", "redundancy", "hadamard")}
    ref = np.zeros(ctrl.ref_layout.size)
    rng = np.radians(iiwa14.RANGE_DEG)
    q, dq, f = q0.copy(), np.zeros(7), np.zeros(6)
    rows, times, stopped, hadamard = [], [], "", np.inf
    for k in range(int(round(duration / dt))):
        ref[:3] = reference(k * dt, path.length)
        t0 = time.perf_counter()
        try:
            tau = ctrl.step(q, dq, f, ref)
        except ControllerFault:  # the status bits' names (their meaning: the meta, docs/c-api.md)
            stopped = f"t = {k * dt:.3f} s: {', '.join(re.findall(r'[A-Z][A-Z_]{3,}', ctrl.fault_reason))}"
            hadamard = min(hadamard, ctrl.diag[i["hadamard"]])
            break
        times.append(time.perf_counter() - t0)
        d = ctrl.diag
        hadamard = min(hadamard, d[i["hadamard"]])
        rows.append((k * dt, d[i["xi1"]], d[i["xi3"]], d[i["rot_error"]], d[i["redundancy"]],
                     np.max(np.abs(q) - rng)))
        q, dq, f, _ = plant.step(tau)
        q, dq, f = q.copy(), dq.copy(), f.copy()
    return np.array(rows).reshape(-1, 6), np.array(times), stopped, hadamard


def summary(rows, times, stopped):
    """The table's numbers as text ("-" for a run that stopped at its first step)."""
    if not len(rows):
        return {k: "-" for k in ("xi", "rot", "extra", "step_us", "beyond")} | {"stopped": stopped}
    late = rows[:, 0] >= min(SETTLE, rows[-1, 0])
    vals = {"xi": 1e3 * np.max(np.hypot(rows[late, 1], rows[late, 2])), "rot": np.degrees(np.max(rows[late, 3])),
            "extra": np.max(np.abs(rows[late, 4])), "step_us": 1e6 * np.median(times),
            "beyond": 100.0 * np.mean(rows[:, 5] > 0)}
    return {k: f"{v:.3g}" for k, v in vals.items()} | {"stopped": stopped or "-"}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("peer", help="a checkout of the peer's repository (its Path_Following_Package/)")
    ap.add_argument("--path", action="append", choices=["Linear", "Random_smooth"], help="default: both")
    ap.add_argument("--point", choices=list(POINTS), default="wrist",
                    help="the point pfcgen controls: the wrist centre (as the peer; default, robot iiwa14_wrist) "
                    "or the flange (the bundled iiwa14)")
    ap.add_argument("--duration", type=float, default=DURATION, help="simulated time in s (default: its demo's 40)")
    ap.add_argument("--hadamard-min", type=float, default=None,
                    help="pfcgen's singularity guard on J_hat's Hadamard ratio (default: the generated default)")
    ap.add_argument("--peer-python", default=sys.executable,
                    help="the Python of an environment with the peer's requirements (default: this one)")
    args = ap.parse_args(argv)
    checkout = FilePath(args.peer).resolve()
    if not (checkout / "Path_Following_Package" / "__init__.py").is_file():
        raise SystemExit(f"{checkout}: no Path_Following_Package/ (a checkout of the peer's repository?)")
    if not args.duration > 0:
        raise SystemExit(f"--duration {args.duration}: a positive time in s")
    if args.hadamard_min is not None and not 0 <= args.hadamard_min < 1:
        raise SystemExit(f"--hadamard-min {args.hadamard_min}: a ratio in [0, 1)")
    robot = load_robot(args.point)
    print("| path | loop | dt (ms) | max transversal error after 1 s (mm) | max rotation error after 1 s (deg) "
          "| max extra output error after 1 s (rad) | median time per control step (us) | steps with a joint beyond "
          "its range (%) | stopped |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.path or ["Linear", "Random_smooth"]:
        pts, rots = peer_path(name)
        tp, tr = pfcgen_poses(pts, rots, args.point)
        q0 = start_configuration(robot, tp[0], tr[0])
        runs = [("peer", PEER_DT, run_peer(checkout, args.peer_python, pts, rots, q0, args.duration))]
        try:
            path = Path.from_poses(tp, Rotation.from_matrix(tr).as_quat())
        except PfcgenError as exc:
            path, refused = None, f"| {name} | pfcgen | - | - | - | - | - | - | the {args.point}'s path refused: {exc} |"
        runs += [("pfcgen", dt, run_pfcgen(robot, path, q0, dt, args.duration, args.hadamard_min))
                 for dt in (0.005, 0.001) if path]
        for who, dt, out in runs:
            s = summary(*out[:3])
            print(f"| {name} | {who} | {1e3 * dt:g} | {s['xi']} | {s['rot']} | {s['extra']} | {s['step_us']} | "
                  f"{s['beyond']} | {s['stopped']} |")
            if who == "pfcgen":
                print(f"{name}, pfcgen at {1e3 * dt:g} ms: smallest Hadamard ratio of J_hat {out[3]:.3g}",
                      file=sys.stderr)
        if path is None:
            print(refused)
        print(f"start q (deg): {np.round(np.degrees(q0), 1).tolist()}", file=sys.stderr)


if __name__ == "__main__":
    main()
