"""A serial arm's family part of a closed-loop run (m_r = 3): the paper's two experiments carried
over to an arm, the plant's parameters, the plate workpiece, the initial state, the MuJoCo plant
and the log's extra keys. The loop itself is sim/simulation.py.

Experiment 1 (free space): a pose path, a 3-D curve along which the tool turns 100 degrees about
the path's tangent and tilts by up to 25 degrees; the tool starts 20 mm and 10 degrees off.
Experiment 2 (compliance): a tool with a flat face (a disc) runs along a plate that is displaced
5 mm along its normal and tilted 5 degrees about the path against the taught poses (taught
2 mm inside the nominal surface, so that there is a contact force at all); the face first touches
on its edge. The translational impedance takes up the offset, the rotational one lets the face
align. Both paths are placed relative to the robot's nominal tool pose, so any URDF arm runs them.
Polishing (force mode): the disc pressed at 10 N along a line on a pipe (a cylinder) displaced and
tilted against the taught path (runtime/configs/polishing_plate.toml: on a plate).

The plant: the generated plant_step (RK4 sub-steps, the plate's contact, the payload's weight,
the sensor's low-pass) or MuJoCo (sim/mujoco_plant.py: the workpiece as MuJoCo geoms, the disc's
contact force from MuJoCo's solver) with the payload's weight as a wrench.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError, PfcgenError
from ..library import CFunction, Layout
from ..path import Path
from ..redundancy import reference_at
from ..robot import ArmRobot
from . import workpiece

PAYLOAD = {"mass": 0.5, "com": [0.0, 0.0, -0.04], "compensate": True}


def _pose_keys(robot: ArmRobot, offsets, turn, tilt, s):
    """Points y0 + offsets; orientations: a turn about the local chord direction growing along s,
    then a tilt about the tool's x axis, applied to the nominal tool rotation R0."""
    y0, R0 = robot.pose(robot.nominal_q)
    pts = y0 + np.asarray(offsets)
    chords = np.gradient(pts, axis=0)
    quats = []
    for p_i, t_i, s_i, c in zip(pts, turn, tilt, chords):
        axis = c / np.linalg.norm(c)
        R = Rotation.from_rotvec(np.radians(t_i) * axis) * Rotation.from_matrix(R0) * \
            Rotation.from_rotvec(np.radians(s_i) * np.array([1.0, 0.0, 0.0]))
        quats.append(R.as_quat())
    return pts.tolist(), np.array(quats).tolist()


def free_space_poses(robot: ArmRobot):
    s = np.linspace(0.0, 1.0, 11)
    offsets = np.stack([-0.06 * np.sin(np.pi * s), 0.32 * (s - 0.5), 0.08 * np.sin(1.5 * np.pi * s)], 1)
    return _pose_keys(robot, offsets, turn=100.0 * s, tilt=25.0 * np.sin(np.pi * s), s=s)


def compliance_poses(robot: ArmRobot):
    """A straight seam along world y, 2 mm inside the nominal plate; the tool turns 90 degrees
    about its own axis (the disc's symmetry axis) along the way."""
    s = np.linspace(0.0, 1.0, 7)
    offsets = np.stack([np.zeros_like(s), 0.30 * (s - 0.5), np.full_like(s, -0.002)], 1)
    y0, R0 = robot.pose(robot.nominal_q)
    pts = (y0 + offsets).tolist()
    quats = [(Rotation.from_matrix(R0) * Rotation.from_rotvec([0, 0, np.radians(90.0) * si])).as_quat().tolist()
             for si in s]
    return pts, quats


def experiments(robot: ArmRobot) -> dict:
    pts1, quats1 = free_space_poses(robot)
    pts2, quats2 = compliance_poses(robot)
    free = {
        "path": {"points": pts1, "orientations": quats1, "closed": False},
        "reference": {"start": 0.02, "end": 0.40, "v_max": 0.1, "t_acc": 0.5, "t_start": 0.5},
        "initial": {"offset": [0.0, 0.012, -0.016], "rotation_offset": list(np.radians(10.0) * np.array([0.6, 0.0, 0.8])),
                    "velocity": 0.0, **({"redundancy_offset": 0.3} if robot.m_n else {})},
        "gains": {},
        "plant": {"mass_error": 0.0, "engine": "generated"},
        "simulation": {"duration": 5.5, "Ts": 1e-3},
        "control": {"mode": "position"},
        "payload": dict(PAYLOAD),
    }
    compliance = {
        "path": {"points": pts2, "orientations": quats2, "closed": False},
        "reference": {"start": 0.02, "end": 0.28, "v_max": 0.1, "t_acc": 0.3, "t_start": 0.5},
        "initial": {"velocity": 0.0},
        "gains": {},
        "plant": {"mass_error": 0.0, "engine": "generated"},
        "simulation": {"duration": 3.8, "Ts": 1e-3},
        "control": {"mode": "compliance"},
        # a soft rotational impedance (the edge contact's torque is ~ 0.1 N m): the face can align
        "impedance": {"zeta": 5.0, "m_r": [5e-4, 5e-4, 5e-4], "k_r": [0.2, 0.2, 0.2], "zeta_r": 5.0},
        # the plate 5 mm above and tilted 5 degrees about the seam (y) against the taught poses
        "workpiece": {"displacement": [0.0, 0.0, 0.005], "tilt": [0.0, float(np.radians(5.0)), 0.0]},
        "sensor": {"noise": 0.0, "cutoff": 200.0, "seed": 0},
        "payload": dict(PAYLOAD),
    }
    return {"free-space": free, "compliance": compliance, "polishing": polishing(robot)}


def polishing(robot: ArmRobot) -> dict:
    """The disc pressed at 10 N along a line on a pipe: a cylinder of radius 50 mm (the [workpiece]
    radius default) whose axis runs along the straight seam (world y, 0.16 m, the nominal tool pose
    held: the surface's normal is the same all along the line, the taught tool axis), 3 mm beyond
    the taught path and tilted 5 degrees about the axis across the seam so that it rises along it,
    unknown to the controller; the force along the taught tool axis. The tilt keeps the contact's
    normal in the plane of the seam and the force direction: none along the other normal
    direction. runtime/configs/polishing_plate.toml: the same run on a plate."""
    y0, R0 = robot.pose(robot.nominal_q)
    t, axis = np.array([0.0, 1.0, 0.0]), R0[:, 2]  # the seam's direction, the tool axis (into the pipe)
    pts = workpiece.straight_line(y0 - 0.08 * t, y0 + 0.08 * t)
    quats = [Rotation.from_matrix(R0).as_quat().tolist()] * len(pts)
    normal = -axis
    cfg = workpiece.polishing_config(pts, quats, force=10.0, direction=axis.tolist(), workpiece={
        # the pipe's axis along the seam (the default axis: the path's direction at its middle);
        # taught 2 mm inside the nominal surface (contact_parameters): 5 mm back is 3 mm beyond the path
        "shape": "cylinder", "displacement": (-0.005 * normal).tolist(),
        "tilt": (np.radians(5.0) * np.cross(t, normal)).tolist()})
    cfg["plant"] = {"mass_error": 0.0, "engine": "generated"}
    cfg["impedance"] = {"zeta": 5.0, "m_r": [5e-4, 5e-4, 5e-4], "k_r": [0.2, 0.2, 0.2], "zeta_r": 5.0}
    cfg["payload"] = dict(PAYLOAD)
    return cfg


def arm_free_space_path(robot: ArmRobot) -> Path:
    c = experiments(robot)["free-space"]["path"]
    return Path.from_poses(c["points"], c["orientations"])

def make_robot(name: str) -> ArmRobot:
    return ArmRobot(name)


def check_config(cfg: dict, robot: str) -> None:
    """A pose path: points and orientations together."""
    given = cfg.get("path", {}) if isinstance(cfg, dict) else {}
    if isinstance(given, dict) and ("points" in given) != ("orientations" in given):
        have, need = ("points", "orientations") if "points" in given else ("orientations", "points")
        raise ConfigError(f"[path] {have} without [path] {need}: robot {robot} controls the orientation "
                          f"too (m_r = 3), its path is taught as poses: one [x, y, z] point and one "
                          f"[x, y, z, w] unit quaternion each")


def mujoco_workpiece(sim):
    """The [workpiece] as the MuJoCo plant's (sim/mujoco_plant.py), from the generated plant's
    p_contact; None in free space."""
    from .mujoco_plant import Workpiece  # mujoco is imported only where it is used

    if not sim.contact_enabled:
        return None
    return Workpiece.from_p_contact(Layout("p_contact", sim.robot.lib).as_dict(sim.p_contact))


def check_mujoco(exp) -> None:
    """A workpiece MuJoCo's geoms cannot model is a one-line error (a sphere that ends, a cylinder
    ending across its axis)."""
    from .mujoco_plant import MujocoPlantError

    try:
        mujoco_workpiece(exp)
    except MujocoPlantError as e:
        raise ConfigError(f"[plant] engine = \"mujoco\": {e}") from None


def plant_parameters(robot: ArmRobot, plant: dict) -> np.ndarray:
    """The plant's p_robot: the masses and inertias scaled by 1 + mass_error, the joints' friction."""
    lay = robot.layout
    p = robot.p.copy()
    e = float(plant.get("mass_error", 0.0))
    if not e > -1:
        raise PfcgenError(f"[plant] mass_error = {e} must be greater than -1")
    p[lay.index("mass_scale")] *= 1 + e
    for key in ("d_visc", "f_coulomb"):
        if key in plant:
            p[lay.slice(key)] = plant[key]
    return p


def contact_parameters(cfg: dict, robot: ArmRobot, path: Path) -> np.ndarray:
    """p_contact: the payload, the sensor's cut-off and the plate ([workpiece]): taught through the
    path's middle 2 mm outside it, normal against the taught tool axis, then displaced and tilted."""
    lay = Layout("p_contact", robot.lib)
    p = lay.nominal()
    wp = cfg.get("workpiece")
    payload = cfg.get("payload", {})
    p[lay.index("payload_mass")] = payload.get("mass", 0.0)
    p[lay.slice("payload_com")] = payload.get("com", (0.0, 0.0, 0.0))
    if "cutoff" in cfg.get("sensor", {}):
        p[lay.index("cutoff")] = cfg["sensor"]["cutoff"]
    if wp is None:
        return p
    workpiece.shape_keys(wp, ("displacement", "tilt", "extent", "r_disc", "k_shell", "d_shell", "mu"), "the arm's")
    # the taught workpiece: touching the path's middle 2 mm outside it (the path is taught 2 mm
    # inside), normal opposite to the taught tool axis at the path's start; then tilted and displaced
    normal = -path.orientation(path.theta_0)[:, 2]
    centre = path.evaluate(0.5 * (path.theta_0 + path.theta_end)) + 0.002 * normal
    p[lay.index("enabled")] = 1.0
    workpiece.set_surface(p, lay, wp, path, centre, normal, robot.name)
    for key in ("r_disc", "k_shell", "d_shell", "mu"):
        if key in wp:
            p[lay.index(key)] = wp[key]
    return p


def initial_state(exp):
    """At the reference's start on the path plus [initial] offset and rotation_offset (with a
    workpiece and no offset: the face 1 mm above the plate), moving along the path at [initial]
    velocity with the path's turn rate."""
    c = exp.cfg
    theta0 = exp.path.theta_at_arc_length(c["reference"]["start"])  # on a table of 4001 samples
    y0 = exp.path.evaluate(theta0) + np.asarray(c["initial"].get("offset", [0.0, 0.0, 0.0]), dtype=float)
    R0 = exp.path.orientation(theta0) @ Rotation.from_rotvec(c["initial"].get("rotation_offset", [0, 0, 0])).as_matrix()
    if exp.cfg.get("workpiece") is not None and "offset" not in c["initial"]:
        # the face starts 1 mm above the displaced plate, in the taught orientation
        lay = Layout("p_contact", exp.robot.lib)
        n = exp.p_contact[lay.slice("plate_normal")]
        n = n / np.linalg.norm(n)
        gap = n @ (y0 - exp.p_contact[lay.slice("plate_point")])
        r = exp.p_contact[lay.index("r_disc")]
        edge = r * np.linalg.norm(np.cross(n, R0[:, 2]))  # the lowest rim point below the centre
        y0 = y0 + (0.001 + edge - gap) * n
    q0 = exp.robot.ik(y0, R0, redundancy=_initial_redundancy(exp, theta0))
    v0 = float(c["initial"].get("velocity", 0.0))
    if not v0:
        return q0, np.zeros(exp.robot.m)
    # moving along the path at v0 with the path's turn rate: twist [v0 e_par; omega_sigma theta-dot]
    peval = CFunction("path_eval", exp.robot.lib)
    tab = exp.path.table()
    outs = peval.evaluate(*[[theta0] if n == "theta" else tab[n] for n in peval.input_names])
    s1, w_sigma = outs[1], outs[5]
    dtheta = v0 / np.linalg.norm(s1)
    twist = np.concatenate([v0 * s1 / np.linalg.norm(s1), w_sigma * dtheta])
    if exp.robot.m_n:  # the extra output at rest
        J = np.vstack([exp.robot.jacobian(q0), exp.robot.redundancy_row(q0)])
        return q0, np.linalg.solve(J, np.append(twist, 0.0))
    return q0, np.linalg.solve(exp.robot.jacobian(q0), twist)


def _initial_redundancy(exp, theta0):
    """A redundant arm's extra output at t = 0: its reference (at theta0, where it is one value per
    path point) plus [initial] redundancy_offset."""
    offset = exp.cfg["initial"].get("redundancy_offset")
    if not exp.robot.m_n:
        if offset is not None:
            raise ConfigError(f"[initial] redundancy_offset: robot {exp.robot.name} has no extra output "
                              "(not a 7-joint arm)")
        return None
    return float(reference_at(exp.ctrl.p_ctrl, exp.ctrl.layout, exp.path, theta0)) + float(offset or 0.0)


class MujocoPeriod:
    """The arm in MuJoCo as the loop's plant: the same mass error and joint friction as the
    generated plant's, the workpiece as MuJoCo geoms and the disc's contact as MuJoCo computes it,
    the payload's weight held over each period; the sensor as the generated plant's: the flange's
    wrench (contact and payload, at the period's end) in the tool axes through the first-order
    low-pass."""

    def __init__(self, sim, q0, dq0):
        from .mujoco_plant import MujocoPlant  # mujoco is imported only where it is used

        robot, lay = sim.robot, Layout("p_contact", sim.robot.lib)
        pr = robot.layout.as_dict(sim.p_plant)
        self.plant = pl = MujocoPlant(robot.meta["urdf"], [j["name"] for j in robot.joints], robot.tool, g=pr["g"],
                                      d_visc=pr["d_visc"], f_coulomb=pr["f_coulomb"], v_coulomb=pr["v_coulomb"],
                                      substeps=robot.lib.meta["plant_substeps"], workpiece=mujoco_workpiece(sim))
        s = pr["mass_scale"]
        pl.model.body_mass[:] *= s  # the same mass error as the generated plant's mass_scale
        pl.model.body_inertia[:] *= s
        pl.reset(q0, dq0)
        self.Ts, self.g = sim.Ts, pr["g"]
        self.m_p, self.c_p = sim.p_contact[lay.index("payload_mass")], sim.p_contact[lay.slice("payload_com")]
        self.a = np.exp(-2 * np.pi * sim.p_contact[lay.index("cutoff")] * sim.Ts)
        self.f = np.zeros(6)

    def payload(self, R):
        weight = self.m_p * np.array([0.0, 0.0, -self.g])
        return np.concatenate([weight, np.cross(R @ self.c_p, weight)])

    def step(self, tau, noise=None):
        pl = self.plant
        _, R = pl.tool_pose()
        q, dq = pl.step(tau, self.Ts, self.payload(R))  # the payload's weight held over the period
        _, R = pl.tool_pose()
        w_contact = pl.contact_wrench()
        w = self.payload(R) + w_contact
        reading = np.concatenate([R.T @ w[:3], R.T @ w[3:]]) + (0.0 if noise is None else noise)
        self.f = self.a * self.f + (1 - self.a) * reading
        return q, dq, self.f, w_contact


def mujoco_plant(sim, q0, dq0) -> MujocoPeriod:
    return MujocoPeriod(sim, q0, dq0)


def add_to_log(sim, log: dict) -> None:
    """The taught poses' samples, the plate, the robot's name, its joint limits and the tool's rotation
    every 1/40 of the run."""
    _, pts, Rs = sim.path.sample_poses(400)
    log["path_samples"], log["path_rotations"] = pts, Rs
    log["path_points"] = sim.path.points
    lay = Layout("p_contact", sim.robot.lib)
    log["plate_point"], log["plate_normal"] = sim.p_contact[lay.slice("plate_point")], sim.p_contact[lay.slice("plate_normal")]
    log["robot"] = np.array(sim.robot.name)
    log["q_lower"], log["q_upper"] = sim.robot.lower, sim.robot.upper  # the URDF's joint limits
    log["tool_R"] = np.array([sim.robot.pose(qk)[1] for qk in log["q"][:: max(1, len(log["q"]) // 40)]])
