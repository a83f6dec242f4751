"""The closed loop of every robot family: per control period Ts the reference (pfc_reference),
the controller (pfc_step) with the sensor's reading, then the plant (sim/plants.py, or MuJoCo for
an arm) with tau held over the period. Every buffer is allocated before the loop.

`Simulation(cfg, experiment, robot=...)` sets the run up (sim/experiment.py) and `run()` returns
the log: one row per period of t, q, dq, tau, eta1_ref, f_meas (the sensor's reading), f_contact
and the diagnostics by name (theta, eta1, xi1, ..., status), then the family's own keys (the
path's samples, the workpiece). engine="c" runs the same loop in one call into C (sim/c_engine.py)
with the same log.
"""
from __future__ import annotations

import numpy as np

from ..errors import ControllerFault
from ..library import Layout
from . import c_engine
from .experiment import Experiment
from .path_changes import ChangeSchedule
from .plants import GeneratedPlant
from .progress import Progress
from .robot_interface import ExternalFeed, InterfaceTorque
from .true_error import true_errors

LOG_KEYS = ("t", "q", "dq", "tau", "eta1_ref", "f_meas", "f_contact", "diag")  # one row per control period
# diagnostics in the log: (DIAG entry, log key) of the scalars, then the vectors, where the robot has them
LOG_SCALARS = (("theta_star", "theta"), ("eta1", "eta1"), ("eta2", "eta2"), ("xi1", "xi1"), ("xi2", "xi2"),
               ("xi3", "xi3"), ("xi4", "xi4"), ("alpha", "alpha"), ("eta1_p", "eta1_p"), ("xi1_p", "xi1_p"),
               ("xi3_p", "xi3_p"), ("rot_error", "rot_error"), ("redundancy", "redundancy"),
               ("redundancy_ref", "redundancy_ref"), ("f_n", "f_n"), ("f_n_ref", "f_n_ref"),
               ("xi_f", "xi_f"), ("xi_o", "xi_o"))
LOG_VECTORS = ("v", "y", "f_proj", "e_par", "e_perp2", "e_perp", "de_perp", "zeta", "dzeta", "zeta_p", "f_proj_r", "v_r")


def cut_log(log: dict, rows: int) -> None:
    """Keep the first `rows` periods of the log's per-period arrays (a run stopped by a fault)."""
    for key in LOG_KEYS:
        log[key] = log[key][:rows]


class Simulation(Experiment):
    """One closed-loop run; `run()` returns the log as a dict of arrays (one row per step).

    Fault policy: on_fault="stop" (default) ends the run at the first step with a fault bit;
    the log then ends with that step and log["stopped"] says when and why (summary() and the
    CLI print it). on_fault="hold" runs to the end on the controller's safe output.

    engine="python" (default; or [simulation] engine) steps the loop in Python, one ctypes call per
    generated function and period; engine="c" runs the whole loop in one call into the loop core
    pfc_loop.c (sim/c_engine.py), with the same log. The argument overrides the config.
    """

    def __init__(self, cfg: dict | None = None, experiment: str = "free-space", progress: bool = True,
                 on_fault: str = "stop", robot: str = "delta", engine: str | None = None):
        super().__init__(cfg, experiment, on_fault=on_fault, robot=robot, engine=engine)
        self.progress = progress

    def run(self) -> dict:
        n, Ts, ctrl, lib = self.steps, self.Ts, self.ctrl, self.robot.lib
        q0, dq0 = self.initial_state()
        if ctrl.path is not self.path:  # a run before changed it ([[path.changes]])
            ctrl.load_path(self.path)
        ctrl.reset(q0)
        self.tangential.offset = 0.0
        noise = self.noise()
        m, dl = lib.m, ctrl.diag_layout
        log = {"t": np.arange(n) * Ts, "q": np.zeros((n, m)), "dq": np.zeros((n, m)), "tau": np.zeros((n, m)),
               "eta1_ref": np.zeros(n), "f_meas": np.zeros((n, lib.f_size)), "f_contact": np.zeros((n, lib.f_size)),
               "diag": np.zeros((n, dl.size))}
        schedule = ChangeSchedule(self.changes, ctrl, self.tangential, Ts)
        bar = Progress(n, f"simulate {self.experiment} ({self.robot.name})", self.progress)
        if self.drive.active:
            self.drive.reset(q0, dq0, n)
        if self.loop_engine == "c":  # the whole loop in one call into C
            stopped, rows = c_engine.run_into(self, log, q0, dq0, noise, n, schedule)
            if rows < n:
                cut_log(log, rows)
            bar.update(rows - 1)
        else:
            stopped = self._python_loop(log, q0, dq0, noise, schedule, bar)
        if self.drive.active:  # the encoders' q, the velocity estimate, the torque the plant got
            self.drive.cut(len(log["t"]))
            log.update(self.drive.log)
        log["stopped"] = stopped
        D = log["diag"]
        if self.drive.active or ctrl.estimates_state:  # the errors of the plant's q (the step's: measured, estimated)
            log.update(true_errors(self.robot, self.path, log["q"], D[:, dl.index("theta_star")], D[:, dl.slice("e_perp")],
                                   D[:, dl.slice("e_perp2")]))
        D = log.pop("diag")
        for name, key in LOG_SCALARS:
            if name in dl.entries:
                log[key] = D[:, dl.index(name)]
        log["status"] = D[:, dl.index("status")].astype(np.int64)
        for name in LOG_VECTORS:
            if name in dl.entries:
                log[name] = D[:, dl.slice(name)]
        log["eta1_d"] = log["eta1_ref"]
        if self.changes:
            schedule.log(log)
        log["contact_enabled"] = np.array(self.p_contact[Layout("p_contact", lib).index("enabled")])
        self.family.add_to_log(self, log)  # the path's samples, the workpiece
        return log

    def plant_model(self, q0, dq0):
        """The plant of the Python loop, at q0, dq0: the generated one (self.plant, as it is now:
        a tool may wrap it), or MuJoCo (an arm's)."""
        if self.plant is None:
            return self.family.mujoco_plant(self, q0, dq0)
        plant = GeneratedPlant(self.plant, self.p_plant, self.p_contact, self.path.table(), self.Ts)
        plant.reset(q0, dq0, self.ctrl.state, self.ctrl.state_layout)
        return plant

    def _python_loop(self, log, q0, dq0, noise, schedule, bar) -> str:
        n, Ts, ctrl, tangential = self.steps, self.Ts, self.ctrl, self.tangential
        plant = self.plant_model(q0, dq0)
        q, dq = np.array(q0, dtype=float), np.array(dq0, dtype=float)
        f_sensor, f_contact = np.zeros(self.robot.lib.f_size), np.zeros(self.robot.lib.f_size)
        ref_vec = np.zeros(ctrl.ref_layout.size)
        diag, i_eta1, x_eta1 = ctrl.diag, ctrl.diag_layout.index("eta1"), ctrl.state_layout.index("eta1")
        drive = self.drive if self.drive.active else None
        added = InterfaceTorque(self.robot, ctrl.torque_interface) if ctrl.torque_interface != "full" else None
        feed = ExternalFeed(self, ctrl.external) if ctrl.external != "wrench" else None
        f_in = f_sensor if feed is None else feed(q, f_contact, first=True)
        for k in range(n):
            if schedule.pending:  # [[path.changes]]: between step k - 1 and step k
                schedule.apply(k, q, diag[i_eta1] if k else ctrl.state[x_eta1],
                               ref_vec[0] if k else tangential.plan(0.0)[0])
            eta_ref = tangential.evaluate(k * Ts)
            ref_vec[:3] = eta_ref
            if self.changes:
                schedule.check_reference(k * Ts, eta_ref[0])
            stopped = ""
            q_c, dq_c = drive.measure(q, dq, k) if drive else (q, dq)  # the encoders' q, the velocity estimate
            try:
                tau = ctrl.step(q_c, dq_c, f_in, ref_vec)  # the sensor's (or robot's) value at sample k
            except ControllerFault:
                tau = ctrl.tau  # the safe output of the faulted step, logged as the last row
                stopped = f"t = {k * Ts:.3f} s, {ctrl.fault_reason}"
            log["q"][k], log["dq"][k], log["tau"][k] = q, dq, tau
            log["f_meas"][k], log["f_contact"][k] = f_sensor, f_contact
            log["diag"][k] = diag
            log["eta1_ref"][k] = eta_ref[0]
            if stopped:
                cut_log(log, k + 1)
                return stopped
            if drive:  # the command of sample k - delay, rate-limited, with the drive's noise
                tau = drive.actuate(tau, k)
            if added is not None:  # what the robot's torque interface adds at the sample
                tau = tau + added(q_c, dq_c)
            q, dq, f_sensor, f_contact = plant.step(tau, None if noise is None else noise[k])
            f_in = f_sensor if feed is None else feed(q, f_contact)
            bar.update(k)
        return ""
