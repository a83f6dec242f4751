"""The DELTA robot's family part of a closed-loop run (Sec. V): the paper's two experiments, the
plant's parameters (mass error, stiction), the notch workpiece, the initial state and the
log's extra keys. The loop itself is sim/simulation.py.

Experiment 1 (free space): a taught "complex" path (an arc, a straight part, a tighter curve); the
end-effector starts next to it. Experiment 2 (compliance): a ball with a soft shell runs in a notch
displaced against the taught path, as in Fig. 6/7.
"""
from __future__ import annotations

import numpy as np

from ..errors import ConfigError, PfcgenError
from ..library import Layout
from ..robot import DeltaRobot
from . import workpiece

# Built-in "complex" taught path of experiment 1: a rising arc, a straight part along +y,
# and a second, tighter curve (inside the workspace cylinder of `pfcgen info`).
_arc1 = [(0.1 * np.cos(a), 0.1 * np.sin(a), 0.10 + 0.03 * (a + 2.2) / 2.2) for a in np.linspace(-2.2, 0.0, 7)]
_straight = [(0.1, y, 0.13) for y in (0.025, 0.05, 0.075)]
_arc2 = [(0.1 - 0.05 + 0.05 * np.cos(a), 0.075 + 0.05 * np.sin(a), 0.13 + 0.04 * a / np.pi)
         for a in np.linspace(np.pi / 5, np.pi, 5)]
COMPLEX_PATH = [list(map(float, p)) for p in _arc1 + _straight + _arc2]

FREE_SPACE = {
    "path": {"points": COMPLEX_PATH, "closed": False},
    "reference": {"start": 0.022, "end": 0.31, "v_max": 0.1, "t_acc": 0.5, "t_start": 0.5},
    "initial": {"offset": [0.0, 0.012, -0.008], "velocity": 0.0},
    "gains": {},
    "plant": {"mass_error": 0.0, "stiction": False},
    "simulation": {"duration": 4.5, "Ts": 1e-3},
    "control": {"mode": "position"},
}

# Taught notch path of experiment 2: a horizontal arc of 280 degrees (0.54 m) at z = 0.10 m.
NOTCH_PATH = [[float(0.11 * np.cos(a)), float(0.11 * np.sin(a)), 0.10]
              for a in np.radians(np.arange(-140.0, 141.0, 20.0))]

COMPLIANCE = {
    "path": {"points": NOTCH_PATH, "closed": False},
    "reference": {"start": 0.02, "end": 0.49, "v_max": 0.5, "t_acc": 0.3, "t_start": 0.3},
    "initial": {"velocity": 0.0},
    "gains": {},
    "plant": {"mass_error": 0.0, "stiction": False},
    "simulation": {"duration": 2.0, "Ts": 1e-3},
    "control": {"mode": "compliance"},
    "impedance": {"zeta": 5.0},
    "workpiece": {"displacement": [-0.0025, 0.0055, 0.0]},
    "sensor": {"noise": 0.0, "cutoff": 200.0, "seed": 0},
}

# Polishing: the ball pressed at 5 N along a straight path on a plane displaced 3 mm away from it
# and tilted 5 degrees about the axis across the path (y, rising along it), unknown to the controller.
POLISHING_PATH = workpiece.straight_line([-0.08, 0.0, 0.10], [0.08, 0.0, 0.10])
POLISHING = workpiece.polishing_config(POLISHING_PATH, force=5.0, workpiece={
    "shape": "plane", "displacement": [0.0, 0.0, -0.003], "tilt": [0.0, float(np.radians(-5.0)), 0.0]})
POLISHING["plant"] = {"mass_error": 0.0, "stiction": False}

EXPERIMENTS = {"free-space": FREE_SPACE, "compliance": COMPLIANCE, "polishing": POLISHING}


NOTCH_KEYS = ("displacement", "r_ball", "r_groove", "k_shell", "d_shell", "mu")  # [workpiece] of the DELTA
SURFACE_KEYS = ("displacement", "tilt", "extent", "r_ball", "k_shell", "d_shell", "mu")  # ... its plane, cylinder,
# sphere (with their own keys: sim/workpiece.py)


def make_robot(name: str) -> DeltaRobot:
    return DeltaRobot(name)


def experiments(robot: DeltaRobot) -> dict:
    return EXPERIMENTS


def check_config(cfg: dict, robot: str) -> None:
    if isinstance(cfg.get("path"), dict) and "orientations" in cfg["path"]:
        raise ConfigError(f"[path] orientations: robot {robot} has no orientation output (m_r = 0); "
                          "its path is [path] points only")


def plant_parameters(robot: DeltaRobot, plant_cfg: dict) -> np.ndarray:
    """The plant's p_robot: masses scaled by 1 + mass_error, Stribeck friction if stiction."""
    p = robot.p.copy()
    lay = robot.layout
    e = float(plant_cfg.get("mass_error", 0.0))
    if not e > -1:
        raise PfcgenError(f"[plant] mass_error = {e} must be greater than -1")
    for name in ("m_slide", "m_plate"):
        p[lay.index(name)] *= 1 + e
    if plant_cfg.get("stiction", False):
        for name, value in robot.lib.meta["stiction"].items():
            p[lay.index(name)] = value
    return p


def contact_parameters(cfg: dict, robot: DeltaRobot, path) -> np.ndarray:
    """p_contact: the notch ([workpiece]: displacement, radii, shell) and the sensor's cut-off."""
    lay = Layout("p_contact", robot.lib)
    p = lay.nominal()
    wp = cfg.get("workpiece")
    p[lay.index("enabled")] = 1.0 if wp is not None else 0.0
    plane = (wp or {}).get("shape", "notch") != "notch"  # a plane, cylinder or sphere
    if plane:
        workpiece.shape_keys(wp, SURFACE_KEYS, "the DELTA's")
        _plane_parameters(p, lay, wp, path, robot.name)
    unknown = set(wp or {}) - set(NOTCH_KEYS) - {"shape"}
    if not plane and unknown:
        raise PfcgenError(f"[workpiece] {', '.join(sorted(unknown))}: not a parameter of the DELTA's notch "
                          f"({', '.join(NOTCH_KEYS)})")
    for k, v in (wp or {}).items():
        if k in NOTCH_KEYS and k != "displacement":
            p[lay.slice(k)] = v
    if not plane and "displacement" in (wp or {}):
        p[lay.slice("displacement")] = wp["displacement"]
    sensor = cfg.get("sensor", {})
    if "cutoff" in sensor:
        p[lay.index("cutoff")] = sensor["cutoff"]
    if p[lay.index("r_groove")] <= p[lay.index("r_ball")]:
        raise PfcgenError(f"[workpiece] r_groove = {p[lay.index('r_groove')]} must be larger than "
                          f"r_ball = {p[lay.index('r_ball')]}")
    return p


def _plane_parameters(p, lay, wp: dict, path, robot: str) -> None:
    """The plane, cylinder or sphere: taught touching the ball at the path's middle r_ball below it
    (normal +z, the ball on top), then tilted about that point and displaced; it may end
    ([workpiece] extent)."""
    if "shape" not in lay.entries:
        raise PfcgenError(f"[workpiece] shape = \"{wp['shape']}\": the DELTA's library was generated without it: run "
                          "`pfcgen generate` and `pfcgen build` again")
    r_ball = float(wp.get("r_ball", p[lay.index("r_ball")]))
    mid = path.evaluate(0.5 * (path.theta_0 + path.theta_end))
    workpiece.set_surface(p, lay, wp, path, mid - np.array([0.0, 0.0, r_ball]), np.array([0.0, 0.0, 1.0]), robot)


def check_mujoco(exp) -> None:
    raise PfcgenError(f"[plant] engine = \"mujoco\": robot {exp.robot.name} is simulated by its generated plant "
                      "(the MuJoCo plant is for URDF arms); use engine = \"generated\"")


def initial_state(exp):
    """At the reference's start on the path plus [initial] offset (with a workpiece and no offset:
    the ball seated in the displaced notch), moving along the path at [initial] velocity."""
    c, path, robot = exp.cfg, exp.path, exp.robot
    theta0 = path.theta_at_arc_length(c["reference"]["start"])  # on a table of 4001 samples
    offset = c["initial"].get("offset")
    if offset is None and c.get("workpiece", {}).get("shape", "notch") != "notch":
        offset = [0.0, 0.0, 0.0]  # the ball on the taught path, above or on the plane (cylinder, sphere)
    if offset is None:  # with a workpiece: the ball starts seated in the (displaced) notch
        offset = c.get("workpiece", {}).get("displacement", [0.0, 0.0, 0.0])
    y0 = path.evaluate(theta0) + np.asarray(offset, dtype=float)
    q0 = robot.ik(y0)
    v0 = float(c["initial"].get("velocity", 0.0))
    dq0 = np.linalg.solve(robot.jacobian(q0), v0 * path.evaluate(theta0, 1) /
                          np.linalg.norm(path.evaluate(theta0, 1))) if v0 else np.zeros(3)
    return q0, dq0


def add_to_log(sim, log: dict) -> None:
    """The taught path's samples and points, the notch's displacement."""
    log["path_samples"] = sim.path.sample(400)[1]
    log["path_points"] = sim.path.points
    log["displacement"] = sim.p_contact[Layout("p_contact", sim.robot.lib).slice("displacement")]
