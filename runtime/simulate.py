"""Closed-loop simulation of the paper's experiments: controller step and plant, both generated.

Per control period Ts: reference (pfc_reference), controller (pfc_step) with the
measured force, then the plant (plant_step: RK4 sub-steps, zero-order hold on tau).
Every buffer is allocated before the loop.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from . import c_engine
from . import config as cfgmod
from .controller import Controller, ControllerFault
from .library import CFunction, Layout, PfcgenError, load
from .path import Path
from .path_changes import ChangeSchedule, TangentialReference, check_changes, final_length
from .robot import DeltaRobot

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

EXPERIMENTS = {"free-space": FREE_SPACE, "compliance": COMPLIANCE}


class Progress:
    """A one-line progress bar on stderr for runs longer than a few seconds."""

    def __init__(self, total: int, label: str, enabled: bool = True, min_seconds: float = 2.0):
        self.total, self.label, self.enabled = total, label, enabled
        self.t0 = time.perf_counter()
        self.min_seconds = min_seconds
        self.last = -1
        self.tty = sys.stderr.isatty()

    def update(self, k: int) -> None:
        if not self.enabled:
            return
        pct = int(100 * (k + 1) / self.total)
        if pct == self.last or time.perf_counter() - self.t0 < self.min_seconds and pct < 100:
            return
        if not self.tty and pct % 10 and pct < 100:
            return
        self.last = pct
        bar = "#" * (pct // 4) + "-" * (25 - pct // 4)
        if self.tty:
            end = "\n" if pct >= 100 else ""
            sys.stderr.write(f"\r{self.label} [{bar}] {pct:3d}%{end}")
        else:
            sys.stderr.write(f"{self.label} {pct:3d}%\n")
        sys.stderr.flush()


# the per-period arrays of a run's log (one row per control period)
LOG_KEYS = ("t", "q", "dq", "tau", "eta1_ref", "f_meas", "f_contact", "diag")


def cut_log(log: dict, rows: int) -> None:
    """Keep the first `rows` periods of the log's per-period arrays (a run stopped by a fault)."""
    for key in LOG_KEYS:
        log[key] = log[key][:rows]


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


PLANT_INTEGRATORS = {"rk4": "plant_step", "fast": "plant_step_fast"}  # [plant] integrator -> role


def plant_role(plant_cfg: dict, lib) -> str:
    """The generated plant function of `[plant] integrator`: "rk4" (default, plant_step: the
    reference, PLANT_SUBSTEPS RK4 sub-steps) or "fast" (plant_step_fast, codegen/plant_fast.py)."""
    integrator = plant_cfg.get("integrator", "rk4")
    if integrator not in PLANT_INTEGRATORS:
        raise cfgmod.ConfigError(f"[plant] integrator = {integrator!r} must be one of {', '.join(PLANT_INTEGRATORS)}")
    role = PLANT_INTEGRATORS[integrator]
    if role not in lib.meta["functions"]:
        raise PfcgenError(f"[plant] integrator = {integrator!r}: robot {lib.name!r} has no {role} "
                          f"(the fast plant exists for the DELTA's notch plant); use \"rk4\"")
    return role


class Simulation:
    """One closed-loop run; `run()` returns the log as a dict of arrays (one row per step).

    Fault policy: on_fault="stop" (default) ends the run at the first step with a fault bit;
    the log then ends with that step and log["stopped"] says when and why (summary() and the
    CLI print it). on_fault="hold" runs to the end on the controller's safe output.

    engine="python" (default; or [simulation] engine) steps the loop in Python, one ctypes call per
    generated function and period; engine="c" runs the whole loop in one call into the loop core
    pfc_loop.c (runtime/c_engine.py), with the same log. The argument overrides the config.
    """

    def __new__(cls, cfg: dict = None, experiment: str = "free-space", progress: bool = True, on_fault: str = "stop",
                robot: str = "delta", engine: str | None = None):
        if cls is Simulation and load(robot).family == "urdf_arm":  # an arm: its own experiments and plant
            from .simulate_arm import ArmSimulation
            return ArmSimulation(cfg or {}, experiment, robot=robot, progress=progress, on_fault=on_fault,
                                 engine=engine)
        return super().__new__(cls)

    def __init__(self, cfg: dict, experiment: str = "free-space", progress: bool = True, on_fault: str = "stop",
                 robot: str = "delta", engine: str | None = None):
        if on_fault not in ("stop", "hold"):
            raise PfcgenError(f"on_fault must be 'stop' or 'hold', got {on_fault!r}")
        self.on_fault = on_fault
        if experiment not in EXPERIMENTS:
            raise PfcgenError(f"unknown experiment {experiment!r}; known: {', '.join(EXPERIMENTS)}")
        self.cfg = cfgmod.merge(EXPERIMENTS[experiment], cfg)
        cfgmod.validate(self.cfg)
        self.loop_engine = c_engine.check_engine(engine or self.cfg["simulation"].get("engine", c_engine.DEFAULT_ENGINE))
        if "orientations" in self.cfg.get("path", {}):
            raise cfgmod.ConfigError(f"[path] orientations: robot {robot} has no orientation output (m_r = 0); "
                                     "its path is [path] points only")
        self.experiment = experiment
        self.progress = progress
        c = self.cfg
        self.robot = DeltaRobot(robot)
        lib = self.robot.lib
        self.path = Path.from_points(c["path"]["points"], c["path"].get("closed", False))
        self._check_path_in_workspace()
        self.changes = check_changes(c["path"].get("changes", []), has_orientation=False)
        ctrl_params = {"Ts": c["simulation"].get("Ts", 1e-3), **{k: tuple(v) for k, v in c.get("gains", {}).items()}}
        for key in ("mode", "tau_max", "alpha_max", "frame"):
            if key in c.get("control", {}):
                ctrl_params[key] = c["control"][key]
        ctrl_params.update(self._impedance_params())
        self._check_reference_on_path()
        self.ctrl = Controller(self.robot, self.path, on_fault="raise" if on_fault == "stop" else "hold",
                               check_workspace=False, **ctrl_params)
        self.Ts = self.ctrl.Ts
        self.p_plant = plant_parameters(self.robot, c.get("plant", {}))
        self.p_contact = self.contact_parameters()
        self.plant = CFunction(plant_role(c.get("plant", {}), lib), lib)
        self.tangential = TangentialReference(lib, c["reference"])  # pfc_reference with a restart offset
        self.reference = self.tangential.fn
        self.reference.input("t")[:] = 0.0
        self.reference()
        self.t_end_motion = float(self.reference.output("t_end")[0])
        if self.loop_engine == "c":
            c_engine.check_supported(self)
            c_engine.engine_library(lib, c_engine.plant_of(self))  # missing or stale: LibraryMissing now

    def contact_parameters(self) -> np.ndarray:
        lay = Layout("p_contact", self.robot.lib)
        p = lay.nominal()
        wp = self.cfg.get("workpiece")
        p[lay.index("enabled")] = 1.0 if wp is not None else 0.0
        for k, v in (wp or {}).items():
            p[lay.slice(k)] = v
        sensor = self.cfg.get("sensor", {})
        if "cutoff" in sensor:
            p[lay.index("cutoff")] = sensor["cutoff"]
        if p[lay.index("r_groove")] <= p[lay.index("r_ball")]:
            raise PfcgenError(f"[workpiece] r_groove = {p[lay.index('r_groove')]} must be larger than "
                              f"r_ball = {p[lay.index('r_ball')]}")
        return p

    def _impedance_params(self) -> dict:
        imp = self.cfg.get("impedance", {})
        out = {}
        if "m" in imp:
            out["m_d"] = tuple(imp["m"])
        if "k" in imp:
            out["k_d"] = tuple(imp["k"])
        if "d" in imp:
            out["d_d"] = tuple(imp["d"])
        elif "zeta" in imp or "m" in imp or "k" in imp:
            lay = Layout("p_ctrl", self.robot.lib)
            nom = lay.nominal()
            m = np.array(out.get("m_d", nom[lay.slice("m_d")]))
            k = np.array(out.get("k_d", nom[lay.slice("k_d")]))
            zeta = imp.get("zeta", 5.0)
            out["d_d"] = tuple(2 * zeta * np.sqrt(np.abs(m * k)))  # d = 2 zeta sqrt(m k), Table II
        return out

    def _check_reference_on_path(self):
        """An open path ends: the tangential reference must stay within [0, length]."""
        if self.path.closed:
            return
        length = self.path.length
        end_length = final_length(self.path, self.changes) if self.changes else length
        for key, top in (("start", length), ("end", end_length)):
            v = self.cfg["reference"].get(key)
            if v is not None and not 0.0 <= v <= top:
                raise PfcgenError(f"[reference] {key} = {v} m is outside the open path, whose arc length is "
                                  f"{top:.4f} m" + (" after its changes" if top != length else ""))

    def _check_path_in_workspace(self):
        self.robot.check_path(self.path)

    def initial_state(self):
        c = self.cfg
        eta_start = c["reference"]["start"]
        # parameter of the reference start point: invert the arc length on a table of 4001 samples
        theta0 = self.path.theta_at_arc_length(eta_start)
        offset = c["initial"].get("offset")
        if offset is None:  # with a workpiece: the ball starts seated in the (displaced) notch
            offset = c.get("workpiece", {}).get("displacement", [0.0, 0.0, 0.0])
        y0 = self.path.evaluate(theta0) + np.asarray(offset, dtype=float)
        q0 = self.robot.ik(y0)
        v0 = float(c["initial"].get("velocity", 0.0))
        dq0 = np.linalg.solve(self.robot.jacobian(q0), v0 * self.path.evaluate(theta0, 1) /
                              np.linalg.norm(self.path.evaluate(theta0, 1))) if v0 else np.zeros(3)
        return q0, dq0

    def run(self) -> dict:
        c = self.cfg
        Ts = self.Ts
        n = int(round(c["simulation"]["duration"] / Ts))
        q0, dq0 = self.initial_state()
        ctrl, plant, ref = self.ctrl, self.plant, self.reference
        if ctrl.path is not self.path:  # a run before changed it ([[path.changes]])
            ctrl.load_path(self.path)
        ctrl.reset(q0)
        q, dq = plant.input("q"), plant.input("dq")
        q[:], dq[:] = q0, dq0
        plant.input("p_robot")[:] = self.p_plant
        plant.input("p_contact")[:] = self.p_contact
        for name, arr in self.path.table().items():
            if name in plant.input_names:
                plant.input(name)[:] = arr
        plant.input("theta_c")[:] = ctrl.state[ctrl.state_layout.index("theta_star")]
        plant.input("dt")[:] = Ts
        plant.input("f_ext")[:] = 0.0
        plant.input("f_sensor")[:] = 0.0
        tau_in, theta_c, f_sensor, f_noise = (plant.input(k) for k in ("tau", "theta_c", "f_sensor", "f_noise"))
        q_next, dq_next, th_next, f_meas, f_contact = plant.outputs
        sensor = c.get("sensor", {})
        noise_std = float(sensor.get("noise", 0.0))
        noise = (np.random.default_rng(int(sensor.get("seed", 0))).normal(0.0, noise_std, (n, 3))
                 if noise_std > 0 else None)
        tangential = self.tangential
        tangential.offset = 0.0
        ref_vec = np.zeros(Layout("ref", self.robot.lib).size)
        dl = ctrl.diag_layout
        schedule = ChangeSchedule(self.changes, ctrl, tangential, Ts)
        i_eta1 = dl.index("eta1")
        log = {
            "t": np.arange(n) * Ts, "q": np.zeros((n, 3)), "dq": np.zeros((n, 3)), "tau": np.zeros((n, 3)),
            "eta1_ref": np.zeros(n), "f_meas": np.zeros((n, 3)), "f_contact": np.zeros((n, 3)),
            "diag": np.zeros((n, dl.size)),
        }
        diag = ctrl.diag
        bar = Progress(n, f"simulate {self.experiment}", self.progress)
        stopped = ""
        if self.loop_engine == "c":  # the whole loop in one call into C (runtime/c_engine.py)
            from .embed import PLANT_STATE_FROM_X0
            sl = ctrl.state_layout
            from_x0 = [(s, sl.index(x)) for s, x in PLANT_STATE_FROM_X0.items() if s in plant.input_names]
            stopped, rows = c_engine.run_into(self, log, q0, dq0, noise, n, self.p_plant, self.p_contact, from_x0, schedule)
            if rows < n:
                cut_log(log, rows)
            bar.update(rows - 1)
        for k in (range(n) if self.loop_engine == "python" else ()):  # the Python loop
            if schedule.pending:  # [[path.changes]]: between step k - 1 and step k
                schedule.apply(k, q, diag[i_eta1] if k else ctrl.state[ctrl.state_layout.index("eta1")],
                               ref_vec[0] if k else tangential.plan(0.0)[0])
            eta_ref = tangential.evaluate(k * Ts)
            ref_vec[:3] = eta_ref
            if self.changes:
                schedule.check_reference(k * Ts, eta_ref[0])
            try:
                tau = ctrl.step(q, dq, f_sensor, ref_vec)  # the sensor's value at sample k
            except ControllerFault:
                tau = ctrl._tau  # the safe output of the faulted step, logged as the last row
                stopped = f"t = {k * Ts:.3f} s, {ctrl.fault_reason}"
            log["q"][k], log["dq"][k], log["tau"][k] = q, dq, tau
            log["f_meas"][k], log["f_contact"][k] = f_sensor, f_contact
            log["diag"][k] = diag
            log["eta1_ref"][k] = eta_ref[0]
            tau_in[:] = tau
            if noise is not None:
                f_noise[:] = noise[k]
            if stopped:
                cut_log(log, k + 1)
                break
            plant()
            q[:], dq[:], theta_c[:], f_sensor[:] = q_next, dq_next, th_next, f_meas
            bar.update(k)
        log["stopped"] = stopped
        D = log.pop("diag")
        for name, key in (("theta_star", "theta"), ("eta1", "eta1"), ("eta2", "eta2"), ("xi1", "xi1"),
                          ("xi2", "xi2"), ("xi3", "xi3"), ("xi4", "xi4"), ("alpha", "alpha"),
                          ("eta1_p", "eta1_p"), ("xi1_p", "xi1_p"), ("xi3_p", "xi3_p")):
            log[key] = D[:, dl.index(name)]
        log["status"] = D[:, dl.index("status")].astype(np.int64)
        for name in ("v", "y", "f_proj", "e_par", "e_perp2", "e_perp", "de_perp"):
            log[name] = D[:, dl.slice(name)]
        log["eta1_d"] = log["eta1_ref"]
        log["path_samples"] = self.path.sample(400)[1]
        log["path_points"] = self.path.points
        if self.changes:
            schedule.log(log)
        log["displacement"] = self.p_contact[Layout("p_contact", self.robot.lib).slice("displacement")]
        log["contact_enabled"] = np.array(self.p_contact[Layout("p_contact", self.robot.lib).index("enabled")])
        return log


def summary(log: dict, t_settle: float = 0.5) -> dict:
    """The run's numbers (the README's results): tracking after settling, contact forces."""
    if "rot_error" in log:
        from .simulate_arm import summary as arm_summary
        return arm_summary(log, t_settle)
    return translational_summary(log, t_settle)


def translational_summary(log: dict, t_settle: float = 0.5) -> dict:
    late = log["t"] >= min(t_settle, log["t"][-1] / 2)
    out = {
        "steps": int(len(log["t"])),
        "eta1_final": float(log["eta1"][-1]),
        "eta1_ref_final": float(log["eta1_ref"][-1]),
        "max_abs_xi1_after_settle": float(np.max(np.abs(log["xi1"][late]))),
        "max_abs_xi3_after_settle": float(np.max(np.abs(log["xi3"][late]))),
        "max_abs_tau": float(np.max(np.abs(log["tau"]))),
        "status_any": int(np.bitwise_or.reduce(log["status"])),
        **({"stopped": log["stopped"]} if log.get("stopped") else {}),
    }
    if float(log.get("contact_enabled", 0.0)) > 0.5:
        f = np.linalg.norm(log["f_contact"], axis=1)
        started = np.flatnonzero(np.abs(np.diff(log["eta1_ref"])) > 0)
        moving = log["t"] >= (log["t"][started[0]] if started.size else 0.0)
        out.update({
            "peak_contact_force": float(np.max(f)),
            "final_contact_force": float(f[-1]),
            "max_inner_error_xi1_during_motion": float(np.max(np.abs(log["xi1"] - log["xi1_p"])[moving])),
            "max_inner_error_xi3_during_motion": float(np.max(np.abs(log["xi3"] - log["xi3_p"])[moving])),
            "max_inner_error_eta1_during_motion": float(np.max(np.abs(log["eta1"] - log["eta1_p"])[moving])),
            "final_xi1_p": float(log["xi1_p"][-1]),
            "final_xi3_p": float(log["xi3_p"][-1]),
            "max_eta2": float(np.max(log["eta2"])),
        })
    return out
