"""Closed-loop simulation of a serial arm with orientation (m_r = 3): the two experiments of the
paper carried over to a 6-DOF arm, with the generated plant or MuJoCo.

Experiment 1 (free space): a pose path, a 3-D curve along which the tool turns 100 degrees about
the path's tangent and tilts by up to 25 degrees; the tool starts 20 mm and 10 degrees off.
Experiment 2 (compliance): a tool with a flat face (a disc) runs along a plate that is displaced
5 mm along its normal and tilted 5 degrees about the path against the taught poses (taught
2 mm inside the nominal surface, so that there is a contact force at all); the face first touches
on its edge. The translational impedance takes up the offset, the rotational one lets the face
align. Both paths are placed relative to the robot's nominal tool pose, so any URDF arm runs them.

Per control period Ts: reference (pfc_reference), controller (pfc_step) with the sensor's reading,
then the plant: the generated plant_step (RK4 sub-steps, the plate's contact, the payload's weight,
the sensor's low-pass) or MuJoCo (free space only) with the payload's weight as a wrench.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from . import c_engine
from . import config as cfgmod
from .controller import Controller, ControllerFault
from .library import CFunction, Layout, PfcgenError
from .path import Path
from .path_changes import ChangeSchedule, TangentialReference, check_changes, final_length
from .robot import ArmRobot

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
                    "velocity": 0.0},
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
    return {"free-space": free, "compliance": compliance}


def arm_free_space_path(robot: ArmRobot) -> Path:
    c = experiments(robot)["free-space"]["path"]
    return Path.from_poses(c["points"], c["orientations"])


class ArmSimulation:
    """One closed-loop run of an arm; `run()` returns the log (the DELTA's keys plus the
    rotational ones: rot_error, zeta, zeta_p, dzeta, f_proj_r; f_meas and f_contact are 6-vectors)."""

    def __init__(self, cfg: dict, experiment: str = "free-space", robot: str = "ur5", progress: bool = True,
                 on_fault: str = "stop", engine: str | None = None):
        if on_fault not in ("stop", "hold"):
            raise PfcgenError(f"on_fault must be 'stop' or 'hold', got {on_fault!r}")
        self.robot = ArmRobot(robot)
        self.on_fault, self.experiment, self.progress = on_fault, experiment, progress
        if experiment not in ("free-space", "compliance"):
            raise PfcgenError(f"unknown experiment {experiment!r}; known: free-space, compliance")
        given = (cfg or {}).get("path", {}) if isinstance(cfg, dict) else {}
        if isinstance(given, dict) and ("points" in given) != ("orientations" in given):
            have, need = ("points", "orientations") if "points" in given else ("orientations", "points")
            raise cfgmod.ConfigError(f"[path] {have} without [path] {need}: robot {robot} controls the orientation "
                                     f"too (m_r = 3), its path is taught as poses: one [x, y, z] point and one "
                                     f"[x, y, z, w] unit quaternion each")
        self.cfg = cfgmod.merge(experiments(self.robot)[experiment], cfg)
        cfgmod.validate(self.cfg)
        self.loop_engine = c_engine.check_engine(engine or self.cfg["simulation"].get("engine", c_engine.DEFAULT_ENGINE))
        c = self.cfg
        self.path = Path.from_poses(c["path"]["points"], c["path"]["orientations"], c["path"].get("closed", False))
        self.robot.check_path(self.path)
        self.changes = check_changes(c["path"].get("changes", []), has_orientation=True)
        end_length = final_length(self.path, self.changes) if self.changes else self.path.length
        for key, top in (("start", self.path.length), ("end", end_length)):
            v = c["reference"].get(key)
            if v is not None and not self.path.closed and not 0.0 <= v <= top:
                raise PfcgenError(f"[reference] {key} = {v} m is outside the open path, whose arc length is "
                                  f"{top:.4f} m" + (" after its changes" if top != self.path.length else ""))
        lib = self.robot.lib
        ctrl_params = {"Ts": c["simulation"].get("Ts", 1e-3), **{k: tuple(v) for k, v in c.get("gains", {}).items()}}
        for key in ("mode", "tau_max", "alpha_max", "frame"):
            if key in c.get("control", {}):
                ctrl_params[key] = c["control"][key]
        ctrl_params.update(self._impedance_params())
        payload = c.get("payload", {})
        if payload.get("compensate", True):
            ctrl_params["payload_mass"] = payload.get("mass", 0.0)
            ctrl_params["payload_com"] = tuple(payload.get("com", (0.0, 0.0, 0.0)))
        self.ctrl = Controller(self.robot, self.path, on_fault="raise" if on_fault == "stop" else "hold",
                               check_workspace=False, **ctrl_params)
        self.Ts = self.ctrl.Ts
        self.engine = c.get("plant", {}).get("engine", "generated")
        from .simulate import plant_role
        plant_role(c.get("plant", {}), lib)  # [plant] integrator = "fast": the DELTA only (a clear error)
        self.p_plant = self._plant_parameters(c.get("plant", {}))
        self.p_contact = self._contact_parameters()
        if self.engine == "mujoco" and self.p_contact[Layout("p_contact", lib).index("enabled")] > 0.5:
            raise PfcgenError("[plant] engine = \"mujoco\" simulates free space only: the plate's contact is "
                              "modelled by the generated plant (engine = \"generated\")")
        self.tangential = TangentialReference(lib, c["reference"])  # pfc_reference with a restart offset
        self.reference = self.tangential.fn
        if self.loop_engine == "c":
            c_engine.check_supported(self)
            c_engine.engine_library(lib, c_engine.plant_of(self))  # missing or stale: LibraryMissing now

    def _impedance_params(self) -> dict:
        imp = self.cfg.get("impedance", {})
        lay = self.ctrl_layout = Layout("p_ctrl", self.robot.lib)
        nom = lay.nominal()
        out = {}
        for key, (m_name, d_name, k_name, z_name) in (("", ("m_d", "d_d", "k_d", "zeta")),
                                                     ("_r", ("m_r_d", "d_r_d", "k_r_d", "zeta_r"))):
            m_key, k_key, d_key = f"m{key}", f"k{key}", f"d{key}"
            if m_key in imp:
                out[m_name] = tuple(imp[m_key])
            if k_key in imp:
                out[k_name] = tuple(imp[k_key])
            if d_key in imp:
                out[d_name] = tuple(imp[d_key])
            elif z_name in imp or m_key in imp or k_key in imp:
                m = np.array(out.get(m_name, nom[lay.slice(m_name)]))
                k = np.array(out.get(k_name, nom[lay.slice(k_name)]))
                out[d_name] = tuple(2 * imp.get(z_name, 5.0) * np.sqrt(np.abs(m * k)))  # d = 2 zeta sqrt(m k)
        return out

    def _plant_parameters(self, plant: dict) -> np.ndarray:
        lay = self.robot.layout
        p = self.robot.p.copy()
        e = float(plant.get("mass_error", 0.0))
        if not e > -1:
            raise PfcgenError(f"[plant] mass_error = {e} must be greater than -1")
        p[lay.index("mass_scale")] *= 1 + e
        for key in ("d_visc", "f_coulomb"):
            if key in plant:
                p[lay.slice(key)] = plant[key]
        return p

    def _contact_parameters(self) -> np.ndarray:
        lay = Layout("p_contact", self.robot.lib)
        p = lay.nominal()
        wp = self.cfg.get("workpiece")
        payload = self.cfg.get("payload", {})
        p[lay.index("payload_mass")] = payload.get("mass", 0.0)
        p[lay.slice("payload_com")] = payload.get("com", (0.0, 0.0, 0.0))
        if "cutoff" in self.cfg.get("sensor", {}):
            p[lay.index("cutoff")] = self.cfg["sensor"]["cutoff"]
        if wp is None:
            return p
        unknown = set(wp) - {"displacement", "tilt", "r_disc", "k_shell", "d_shell", "mu"}
        if unknown:
            raise PfcgenError(f"[workpiece] {', '.join(sorted(unknown))}: not a parameter of the arm's plate "
                              "(displacement, tilt, r_disc, k_shell, d_shell, mu)")
        # the taught plate: through the path's first point plus 2 mm (the path is taught 2 mm inside),
        # normal opposite to the taught tool axis; then displaced and tilted
        R_tilt = Rotation.from_rotvec(wp.get("tilt", [0.0, 0.0, 0.0])).as_matrix()
        R_first = self.path.orientation(self.path.theta_0)
        normal = -R_first[:, 2]
        centre = self.path.evaluate(0.5 * (self.path.theta_0 + self.path.theta_end)) + 0.002 * normal
        p[lay.index("enabled")] = 1.0
        p[lay.slice("plate_point")] = centre + np.asarray(wp.get("displacement", [0.0, 0.0, 0.0]))
        p[lay.slice("plate_normal")] = R_tilt @ normal
        for key in ("r_disc", "k_shell", "d_shell", "mu"):
            if key in wp:
                p[lay.index(key)] = wp[key]
        return p

    def initial_state(self):
        c = self.cfg
        theta0 = self.path.theta_at_arc_length(c["reference"]["start"])  # on a table of 4001 samples
        y0 = self.path.evaluate(theta0) + np.asarray(c["initial"].get("offset", [0.0, 0.0, 0.0]), dtype=float)
        R0 = self.path.orientation(theta0) @ Rotation.from_rotvec(c["initial"].get("rotation_offset", [0, 0, 0])).as_matrix()
        if self.cfg.get("workpiece") is not None and "offset" not in c["initial"]:
            # the face starts 1 mm above the displaced plate, in the taught orientation
            lay = Layout("p_contact", self.robot.lib)
            n = self.p_contact[lay.slice("plate_normal")]
            n = n / np.linalg.norm(n)
            gap = n @ (y0 - self.p_contact[lay.slice("plate_point")])
            r = self.p_contact[lay.index("r_disc")]
            edge = r * np.linalg.norm(np.cross(n, R0[:, 2]))  # the lowest rim point below the centre
            y0 = y0 + (0.001 + edge - gap) * n
        q0 = self.robot.ik(y0, R0)
        v0 = float(c["initial"].get("velocity", 0.0))
        if not v0:
            return q0, np.zeros(self.robot.m)
        # moving along the path at v0 with the path's turn rate: twist [v0 e_par; omega_sigma theta-dot]
        peval = CFunction("path_eval", self.robot.lib)
        tab = self.path.table()
        outs = peval.evaluate(*[[theta0] if n == "theta" else tab[n] for n in peval.input_names])
        s1, w_sigma = outs[1], outs[5]
        dtheta = v0 / np.linalg.norm(s1)
        twist = np.concatenate([v0 * s1 / np.linalg.norm(s1), w_sigma * dtheta])
        return q0, np.linalg.solve(self.robot.jacobian(q0), twist)

    def run(self) -> dict:
        from .simulate import Progress, cut_log

        c = self.cfg
        Ts, m = self.Ts, self.robot.m
        n = int(round(c["simulation"]["duration"] / Ts))
        q0, dq0 = self.initial_state()
        ctrl, tangential = self.ctrl, self.tangential
        if ctrl.path is not self.path:  # a run before changed it ([[path.changes]])
            ctrl.load_path(self.path)
        ctrl.reset(q0)
        tangential.offset = 0.0
        sensor = c.get("sensor", {})
        noise_std = float(sensor.get("noise", 0.0))
        noise = (np.random.default_rng(int(sensor.get("seed", 0))).normal(0.0, noise_std, (n, 6))
                 if noise_std > 0 else None)
        step_plant = (None if self.loop_engine == "c" else
                      self._generated_plant(q0, dq0) if self.engine == "generated" else self._mujoco_plant(q0, dq0))
        q, dq, f_sensor, f_contact = np.array(q0), np.array(dq0), np.zeros(6), np.zeros(6)
        ref_vec = np.zeros(Layout("ref", self.robot.lib).size)
        dl = ctrl.diag_layout
        schedule = ChangeSchedule(self.changes, ctrl, tangential, Ts)
        i_eta1 = dl.index("eta1")
        log = {"t": np.arange(n) * Ts, "q": np.zeros((n, m)), "dq": np.zeros((n, m)), "tau": np.zeros((n, m)),
               "eta1_ref": np.zeros(n), "f_meas": np.zeros((n, 6)), "f_contact": np.zeros((n, 6)),
               "diag": np.zeros((n, dl.size))}
        bar = Progress(n, f"simulate {self.experiment} ({self.robot.name})", self.progress)
        stopped = ""
        if self.loop_engine == "c":  # the whole loop in one call into C (runtime/c_engine.py)
            stopped, rows = c_engine.run_into(self, log, q0, dq0, noise, n, self.p_plant, self.p_contact, schedule=schedule)
            if rows < n:
                cut_log(log, rows)
            bar.update(rows - 1)
        for k in (range(n) if self.loop_engine == "python" else ()):  # the Python loop
            if schedule.pending:  # [[path.changes]]: between step k - 1 and step k
                schedule.apply(k, q, ctrl.diag[i_eta1] if k else ctrl.state[ctrl.state_layout.index("eta1")],
                               ref_vec[0] if k else tangential.plan(0.0)[0])
            eta_ref = tangential.evaluate(k * Ts)
            ref_vec[:3] = eta_ref
            if self.changes:
                schedule.check_reference(k * Ts, eta_ref[0])
            try:
                tau = ctrl.step(q, dq, f_sensor, ref_vec)
            except ControllerFault:
                tau = ctrl._tau
                stopped = f"t = {k * Ts:.3f} s, {ctrl.fault_reason}"
            log["q"][k], log["dq"][k], log["tau"][k] = q, dq, tau
            log["f_meas"][k], log["f_contact"][k] = f_sensor, f_contact
            log["diag"][k] = ctrl.diag
            log["eta1_ref"][k] = eta_ref[0]
            if stopped:
                cut_log(log, k + 1)
                break
            q, dq, f_sensor, f_contact = step_plant(tau, None if noise is None else noise[k])
            bar.update(k)
        log["stopped"] = stopped
        D = log.pop("diag")
        for name, key in (("theta_star", "theta"), ("eta1", "eta1"), ("eta2", "eta2"), ("xi1", "xi1"),
                          ("xi2", "xi2"), ("xi3", "xi3"), ("xi4", "xi4"), ("alpha", "alpha"),
                          ("eta1_p", "eta1_p"), ("xi1_p", "xi1_p"), ("xi3_p", "xi3_p"), ("rot_error", "rot_error")):
            log[key] = D[:, dl.index(name)]
        log["status"] = D[:, dl.index("status")].astype(np.int64)
        for name in ("v", "y", "f_proj", "e_par", "e_perp2", "e_perp", "de_perp", "zeta", "dzeta", "zeta_p",
                     "f_proj_r", "v_r"):
            log[name] = D[:, dl.slice(name)]
        log["eta1_d"] = log["eta1_ref"]
        th_s, pts, Rs = self.path.sample_poses(400)
        log["path_samples"], log["path_rotations"] = pts, Rs
        log["path_points"] = self.path.points
        if self.changes:
            schedule.log(log)
        lay = Layout("p_contact", self.robot.lib)
        log["contact_enabled"] = np.array(self.p_contact[lay.index("enabled")])
        log["plate_point"], log["plate_normal"] = self.p_contact[lay.slice("plate_point")], self.p_contact[lay.slice("plate_normal")]
        log["robot"] = np.array(self.robot.name)
        log["tool_R"] = np.array([self.robot.pose(qk)[1] for qk in log["q"][:: max(1, len(log["q"]) // 40)]])
        return log

    def _generated_plant(self, q0, dq0):
        plant = self.plant = CFunction("plant_step", self.robot.lib)  # as Simulation.plant (bench, tests)
        for key, val in (("q", q0), ("dq", dq0), ("p_robot", self.p_plant), ("p_contact", self.p_contact),
                         ("dt", self.Ts), ("f_ext", 0.0), ("f_sensor", 0.0), ("f_noise", 0.0)):
            plant.input(key)[:] = val
        tau_in, f_noise, q, dq, f_s = (plant.input(k) for k in ("tau", "f_noise", "q", "dq", "f_sensor"))
        q_n, dq_n, f_s_n, f_c = plant.outputs

        def step(tau, noise):
            tau_in[:] = tau
            if noise is not None:
                f_noise[:] = noise
            plant()
            q[:], dq[:], f_s[:] = q_n, dq_n, f_s_n
            return q, dq, f_s, f_c
        return step

    def _mujoco_plant(self, q0, dq0):
        from .mujoco_plant import MujocoPlant

        pr = self.robot.layout.as_dict(self.p_plant)
        pl = MujocoPlant(self.robot.meta["urdf"], [j["name"] for j in self.robot.joints], self.robot.tool, g=pr["g"],
                         d_visc=pr["d_visc"], f_coulomb=pr["f_coulomb"], v_coulomb=pr["v_coulomb"],
                         substeps=self.robot.lib.meta["plant_substeps"])
        s = pr["mass_scale"]
        pl.model.body_mass[:] *= s  # the same mass error as the generated plant's mass_scale
        pl.model.body_inertia[:] *= s
        pl.reset(q0, dq0)
        lay = Layout("p_contact", self.robot.lib)
        m_p, c_p = self.p_contact[lay.index("payload_mass")], self.p_contact[lay.slice("payload_com")]
        a = np.exp(-2 * np.pi * self.p_contact[lay.index("cutoff")] * self.Ts)
        state = {"f": np.zeros(6)}

        def payload(R):
            weight = m_p * np.array([0.0, 0.0, -pr["g"]])
            return np.concatenate([weight, np.cross(R @ c_p, weight)])

        def step(tau, noise):
            _, R = pl.tool_pose()
            q, dq = pl.step(tau, self.Ts, payload(R))  # the payload's weight held over the period
            _, R = pl.tool_pose()
            w = payload(R)
            reading = np.concatenate([R.T @ w[:3], R.T @ w[3:]]) + (0.0 if noise is None else noise)
            state["f"] = a * state["f"] + (1 - a) * reading
            return q, dq, state["f"], np.zeros(6)
        return step


def summary(log: dict, t_settle: float = 0.5) -> dict:
    from .simulate import translational_summary

    out = translational_summary({**log, "f_contact": log["f_contact"][:, :3]}, t_settle)
    late = log["t"] >= min(t_settle, log["t"][-1] / 2)
    out["max_rot_error_after_settle_deg"] = float(np.degrees(np.max(log["rot_error"][late])))
    out["initial_rot_error_deg"] = float(np.degrees(log["rot_error"][0]))
    if float(log.get("contact_enabled", 0.0)) > 0.5:
        out["peak_contact_torque"] = float(np.max(np.linalg.norm(log["f_contact"][:, 3:], axis=1)))
        out["final_contact_torque"] = float(np.linalg.norm(log["f_contact"][-1, 3:]))
        n = log["plate_normal"] / np.linalg.norm(log["plate_normal"])
        # misalignment of the face with the plate at the end: angle between tool z and -normal
        Rz = log["tool_R"][-1][:, 2]
        out["final_face_misalignment_deg"] = float(np.degrees(np.arccos(np.clip(-Rz @ n, -1, 1))))
    return out
