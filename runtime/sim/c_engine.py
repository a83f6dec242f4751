"""The C engine: a whole closed-loop run in one call into C (`Simulation(..., engine="c")`,
`[simulation] engine = "c"`).

The loop core is the embedded folder's pfc_loop.c (runtime/embed_template/), built per robot with
pfc_engine.c into generated/<robot>/libpfcloop_<robot>.so by `pfcgen build`. Its run inputs, which
`pfcgen embed` compiles into run_data.c, are here a `struct pfc_run` filled at run time from the
Simulation's setup: the constant inputs by name (p_ctrl, the controller's p_robot, the plant's
p_robot with mass error and friction, p_contact, p_ref, the path tables), q0, dq0, Ts and the
sensor noise, drawn in Python with the same RNG draws as the Python loop. The log is written into
the numpy arrays of the Python loop's log (same keys, same shapes); nothing is allocated in C.

What the Python loop does per period besides the C calls is done around the one call: a fault
with on_fault="stop" ends the run in C after the faulted step's row (the same row as the Python
loop's last); with on_fault="hold" the warnings of the controller (one per fault episode) are
issued after the run from the logged status words; the progress bar shows the end of the run; the
controller's state, output and step count are left as after the Python loop.

[[path.changes]] (issue 12) are applied in C by the loop core (pfc_loop_path.c with pfc_path.c),
before the control step of their period, in the order of ChangeSchedule.apply: a swap to a table
prepared before the run (Controller.set_path's steps: pfc_init, a trial step, the ambiguity and
feasibility verdict, the state; the tangential reference restarted and, where needed,
retargeted); an extension with pfc_path_drop and pfc_path_extend, whose rows (Path.extend at the
theta* of that moment, Path.rows_after) a Python callback computes into preallocated arrays.
Nothing is allocated in C; the logs equal the Python loop's bit for bit (tests/test_c_engine.py).
Not supported (a clear error): [control] frame = "frenet", the MuJoCo plant.
"""
from __future__ import annotations

import ctypes
import warnings
from ctypes import c_long

import numpy as np

from ..engine.loop_core import (DOUBLE_P, ENGINE_ERRORS, LOOP_ERRORS, PATH_CODES, ROWS_CALLBACK, CChange, CChanges,
                                CDrive, CLog, CPathTable, CRun, CRunInput, CRunState, engine_library)
from ..controller import AMBIGUITY_MARGIN, check_extension_reachable, describe_status
from ..engine.run_table import plant_states_from_x0, run_table
from ..errors import ControllerError, ControllerFaultWarning, PfcgenError

ENGINES = ("python", "c")
DEFAULT_ENGINE = "python"


def check_engine(engine) -> str:
    if engine not in ENGINES:
        raise PfcgenError(f"engine must be one of {', '.join(repr(e) for e in ENGINES)}, got {engine!r}")
    return engine


def check_supported(exp) -> None:
    """engine "c" runs what the loop core binds: a generated plant (plant_step or plant_step_fast) and
    pfc_step; its library must be there and current (LibraryMissing now, not at run())."""
    if exp.plant is None:
        raise PfcgenError("[simulation] engine = \"c\" runs the generated plant: [plant] engine = \"mujoco\" is "
                          "simulated in Python only (use [simulation] engine = \"python\")")
    if exp.ctrl.frame != "parallel-transport":
        raise PfcgenError(f"[simulation] engine = \"c\": the loop core calls pfc_step (parallel transport), not "
                          f"[control] frame = {exp.ctrl.frame!r} (use [simulation] engine = \"python\")")
    if exp.ctrl.torque_interface != "full" or exp.ctrl.external != "wrench":
        raise PfcgenError("[simulation] engine = \"c\": the loop core sends the full torque and reads the wrench "
                          "sensor; [robot] torque_interface and [sensor] external run with engine = \"python\"")
    engine_library(exp.robot.lib, exp.plant.name, exp.ctrl.step_function.name)


def _table(tab: dict, keep: list) -> CPathTable:
    """A struct pfc_path_table over the arrays of a Path.table() dict (kept alive in `keep`)."""
    def ptr(name):
        a = tab.get(name)
        if a is None:
            return None
        keep.append(a)
        return a.ctypes.data_as(DOUBLE_P)
    return CPathTable(ptr("path_knots"), ptr("path_arclen"), ptr("path_coeffs"), ptr("path_info"), ptr("path_quat"),
                      len(tab["path_knots"]) - 1)


class _ChangesRun:
    """The [[path.changes]] of one C run: the tables, the callback that computes an extension's rows
    at the current theta* (Path.drop_before, Path.extend, Path.rows_after, as Controller.extend_path)
    and, after the run, the ChangeSchedule's events and paths (the log's path_*)."""

    def __init__(self, sim, n, live: dict, keep: list, log: dict):
        from .path_changes import END_MARGIN, build_swap_path

        ctrl, Ts = sim.ctrl, float(sim.Ts)
        self.sim, self.keep, self.error, self.log = sim, keep, None, log
        self.changes = list(sim.changes)
        self.k, t_k = [], [k * Ts for k in range(n)]
        for ch in self.changes:  # ChangeSchedule.apply: before the first step k with k Ts >= at
            self.k.append(next((k for k, t in enumerate(t_k) if t >= ch["at"] - 1e-12), n))
        self.swap_paths = {}
        arr = (CChange * max(1, len(self.changes)))()
        for j, ch in enumerate(self.changes):
            if ch["mode"] == "swap":
                path = self.swap_paths[j] = build_swap_path(ch)
                ctrl.check_path_kind(path)
                if self.k[j] < n:
                    ctrl.robot.check_path(path)  # Controller.set_path(check_workspace=True)
                tab = {k: np.ascontiguousarray(v, dtype=float) for k, v in path.table().items()}
                arr[j] = CChange(self.k[j], 0, 1 if ch.get("policy", "keep") == "reset" else 0, _table(tab, keep))
            else:
                arr[j] = CChange(self.k[j], 1, 0, CPathTable())
        nmax = len(live["path_knots"]) - 1
        spare = {k: np.zeros_like(v) for k, v in live.items()}
        self.rows = {"path_knots": np.zeros(nmax + 1), "path_arclen": np.zeros(nmax + 1),
                     "path_coeffs": np.zeros(15 * nmax), "path_info": np.zeros(5)}
        if "path_quat" in live:
            self.rows["path_quat"] = np.zeros(20 * nmax)
        self.out = np.full(4 * len(self.changes) + 1, np.nan)
        self.current, self.next_i = sim.path, 0
        self.callback = ROWS_CALLBACK(self._rows)
        keep += [arr, spare, self.rows, self.out, self.callback]
        self.struct = CChanges(len(self.changes), arr, _table(live, keep), _table(spare, keep), _table(self.rows, keep),
                               self.callback, None, AMBIGUITY_MARGIN, float(ctrl.p_ctrl[ctrl.layout.index("alpha_max")]),
                               END_MARGIN, 2, sim.tangential.p_ref.ctypes.data_as(DOUBLE_P),
                               sim.tangential.layout.index("end"), self.out.ctypes.data_as(DOUBLE_P), -1, 0)

    def _follow(self, j):
        """The path followed before change j: the latest swap before it, extended since."""
        for i in range(self.next_i, j):
            if self.changes[i]["mode"] == "swap":
                self.current = self.swap_paths[i]
        self.next_i = max(self.next_i, j)

    def _rows(self, ctx, j, theta, first, n_new) -> int:
        try:
            self._follow(j)
            ch = self.changes[j]
            base = self.current.drop_before(theta, keep=2)  # Controller.extend_path(drop_passed=True, keep_behind=2)
            new = base.extend(ch["points"], ch.get("orientations"), theta_star=theta)
            ctrl, k = self.sim.ctrl, self.k[j]  # the latest measured q: the step before the change's
            q = self.log["q"][k - 1].copy() if k else (ctrl.input("q").copy() if ctrl.steps else None)
            check_extension_reachable(ctrl.robot, base, new, theta, q)
            rows = new.rows_after(base)
            m = len(rows["knots"])
            self.rows["path_knots"][:m] = rows["knots"]
            self.rows["path_arclen"][:m] = rows["arclen"]
            self.rows["path_coeffs"][:len(rows["coeffs"])] = rows["coeffs"]
            if "quat" in rows:
                self.rows["path_quat"][:len(rows["quat"])] = rows["quat"]
            first[0], n_new[0] = int(rows["first"]), m - 1
            self.current, self.next_i = new, j + 1
            return 0
        except Exception as exc:  # raised again after the C call returns
            self.error = exc
            return 1

    def finish(self, schedule, Ts) -> None:
        """The schedule's events and paths as ChangeSchedule.apply leaves them; the controller on the
        final path; the reference's offset."""
        applied = [j for j in range(len(self.changes)) if np.isfinite(self.out[4 * j])]
        if applied:
            self._follow(applied[-1] + 1)
        for j in applied:
            ch, (k, before, after, kept) = self.changes[j], self.out[4 * j: 4 * j + 4]
            t = int(k) * Ts
            if ch["mode"] == "swap":
                schedule.events.append((t, "swap", float(before), float(after), "continued" if kept else "reinit"))
                schedule.paths.append(self.swap_paths[j])
            else:
                schedule.events.append((t, "extend", float(before), float(after), "kept"))
                try:  # the whole extended path, for the figures only
                    schedule.paths[-1] = schedule.paths[-1].extend(ch["points"], ch.get("orientations"))
                except PfcgenError:
                    pass
        schedule.pending = [c for j, c in enumerate(self.changes) if j not in applied]
        ctrl = self.sim.ctrl
        if self.current is not ctrl.path:
            ctrl.load_path(self.current)
        self.sim.tangential.offset = float(self.out[-1])


def run_into(sim, log: dict, q0, dq0, noise, n: int, schedule=None) -> tuple[str, int]:
    """One call into C for the whole run of `sim` (an Experiment after ctrl.reset(q0)): fills log's
    q, dq, tau, eta1_ref, f_meas, f_contact, diag (n rows each) in place and returns (stopped, rows):
    log["stopped"] ("" or when and why, as the Python loop) and the number of rows written (n unless
    a fault stopped the run). The caller truncates the log to rows. With [[path.changes]]
    (sim.changes) the loop core applies them (pfc_loop_path.c) and `schedule` (a ChangeSchedule)
    gets their events and paths."""
    ctrl, lib = sim.ctrl, sim.ctrl.lib
    so = engine_library(lib, sim.plant.name, ctrl.step_function.name)
    keep = []  # every buffer C reads, alive until the call returns
    original = {k: np.array(v, dtype=float) for k, v in sim.path.table().items()}  # the plant's workpiece
    live = {k: np.array(v, dtype=float) for k, v in original.items()}  # the controller's, changed by swaps
    changes = _ChangesRun(sim, n, live, keep, log) if sim.changes else None
    run = _run_struct(sim, q0, dq0, noise, n, live, original, keep)
    x_final = np.zeros(ctrl.state.size)  # pfc_step_dc: x, then the torque sent
    for key in ("q", "dq", "tau", "eta1_ref", "f_meas", "f_contact", "diag"):
        a = log[key]
        if a.dtype != np.float64 or not a.flags.c_contiguous or len(a) != n:
            raise PfcgenError(f"log[{key!r}] must be a C-contiguous float64 array of {n} rows")
    out = CLog(*(log[k].ctypes.data_as(DOUBLE_P) for k in ("q", "dq", "tau", "eta1_ref", "f_meas", "f_contact", "diag")),
               x_final.ctypes.data_as(DOUBLE_P))
    loop = np.zeros(int(so.pfc_engine_loop_size()) // 8 + 1)  # struct pfc_loop, 8-byte aligned
    failed_at = c_long(0)
    drive = _drive_struct(so, sim.drive, keep) if sim.drive.active else None
    rows = so.pfc_engine_run(loop.ctypes.data, ctypes.byref(run), n, sim.ctrl.fault_mask, int(sim.on_fault == "stop"),
                             ctypes.byref(out), ctypes.byref(failed_at), ctypes.byref(changes.struct) if changes else None,
                             ctypes.byref(drive) if drive else None)
    if rows < 0:
        _raise_engine_error(so, loop, -rows, failed_at.value, float(sim.Ts), changes, live)
    if changes:
        changes.finish(schedule, float(sim.Ts))
    return _hand_over(sim, log, rows, x_final), rows


def _run_struct(sim, q0, dq0, noise, n: int, live: dict, original: dict, keep: list) -> CRun:
    """struct pfc_run: the run table (engine/run_table.py), the plant states started from x0, q0,
    dq0, Ts and the sensor noise (its arrays kept alive in `keep`)."""
    ctrl, lib = sim.ctrl, sim.ctrl.lib

    def arr(a):
        a = np.ascontiguousarray(a, dtype=float)
        keep.append(a)
        return a

    rows = run_table(lib.name, ctrl.p_ctrl, ctrl.robot.p, sim.p_plant, sim.p_contact, sim.tangential.p_ref, live,
                     plant_path=original)
    table = (CRunInput * (len(rows) + 1))()
    for i, r in enumerate(rows):
        a = arr(r.values)
        if r.name == "p_ref" and a is not sim.tangential.p_ref:
            raise PfcgenError("p_ref must be a float64 array: the C engine writes a retargeted plan into it")
        table[i] = CRunInput(r.role.encode() if r.role else None, r.name.encode(), a.ctypes.data_as(DOUBLE_P), a.size)
    state_from_x0 = [(name, ctrl.state_layout.index(x)) for name, x in plant_states_from_x0(lib.name)]
    states = (CRunState * (len(state_from_x0) + 1))()
    for i, (name, x_index) in enumerate(state_from_x0):
        states[i] = CRunState(name.encode(), int(x_index))
    q0a, dq0a = arr(q0), arr(dq0)
    if noise is not None:
        noise = arr(noise)
        if noise.shape != (n, lib.f_size):
            raise PfcgenError(f"sensor noise must be {n} x {lib.f_size}, got {noise.shape}")
    keep += [table, states]
    return CRun(table, states, q0a.ctypes.data_as(DOUBLE_P), dq0a.ctypes.data_as(DOUBLE_P), float(sim.Ts),
                noise.ctypes.data_as(DOUBLE_P) if noise is not None else None, n if noise is not None else 0)


def _drive_struct(so, drive, keep: list) -> CDrive:
    """struct pfc_drive of a Drive after its reset (sim/drive.py): its parameters, a work array and
    the log's q_meas, dq_meas, tau_applied, which C fills (all kept alive in `keep`)."""
    from .drive import VELOCITY

    def ptr(a):
        if a is None:
            return None
        a = a if a.flags.c_contiguous and a.dtype == np.float64 else np.ascontiguousarray(a, dtype=float)
        keep.append(a)
        return a.ctypes.data_as(DOUBLE_P)
    work = np.zeros(int(so.pfc_drive_work_size()))
    d = drive
    return CDrive(ptr(d.resolution), VELOCITY.index(d.velocity), d.alpha, int(d.delay), ptr(d.dtau_max),
                  ptr(d.tau_noise), d.steps if d.tau_noise is not None else 0, ptr(work),
                  ptr(d.log["q_meas"]), ptr(d.log["dq_meas"]), ptr(d.log["tau_applied"]), ptr(d.ripple),
                  ptr(d.ripple_period))


def _raise_engine_error(so, loop, code: int, k: int, Ts: float, changes, live: dict):
    """The error of a failed pfc_engine_run, as the Python loop would raise it."""
    if changes and changes.error is not None:
        raise changes.error
    if changes and code in ENGINE_ERRORS:
        t, j = k * Ts, changes.struct.failed
        if code == 20:
            why = PATH_CODES.get(changes.struct.failed_code, f"code {changes.struct.failed_code}")
            raise ControllerError(f"[[path.changes]] {j} ({changes.changes[j]['mode']}) at t = {t:.3f} s refused: "
                                  f"{why}; the old path stays")
        if code == 21:
            end = changes.swap_paths[j].eta1_end - changes.struct.end_margin
            raise PfcgenError(f"the tangential reference cannot end at eta1 = {end:.4f} m without a jump at "
                              f"t = {t:.3f} s (its plan is decelerating already)")
        if code == 22:
            raise PfcgenError(f"at t = {t:.3f} s the tangential reference has passed the end of the path "
                              f"({float(live['path_arclen'][int(live['path_info'][0])]):.4f} m) before the next "
                              "extension: teach faster or move slower")
    where = "pfc_loop_init" if k < 0 else f"period {k}"
    name = so.pfc_engine_error_name(loop.ctypes.data).decode()
    raise PfcgenError(f"C engine: {where} failed ({code}: {ENGINE_ERRORS.get(code) or LOOP_ERRORS.get(code, 'unknown error')})"
                      + (f" at {name}" if name else ""))


def _hand_over(sim, log: dict, rows: int, x_final) -> str:
    """The controller as after the Python loop (state, output, diagnostics, step count, fault
    episodes: one warning per episode with on_fault="hold"); returns log["stopped"]."""
    ctrl, lib, Ts = sim.ctrl, sim.ctrl.lib, float(sim.Ts)
    steps0, was_in_fault = ctrl.steps, ctrl.in_fault
    status = log["diag"][:rows, ctrl.diag_layout.index("status")].astype(np.int64) & ctrl.fault_mask
    faulted = status != 0
    stopped, reason = "", None
    if sim.on_fault == "stop":  # on_fault="raise" in the controller: the faulted step is the last row
        if faulted[-1]:
            k = rows - 1
            reason = f"step {steps0 + k + 1}: {describe_status(int(status[k]), lib)}"
            stopped = f"t = {k * Ts:.3f} s, {reason}"
    else:
        for k in np.flatnonzero(faulted & ~np.concatenate([[was_in_fault], faulted[:-1]])):
            reason = f"step {steps0 + k + 1}: {describe_status(int(status[k]), lib)}"
            warnings.warn(f"controller fault at {reason}; the output {ctrl.fault_output(status[k])}",
                          ControllerFaultWarning, stacklevel=4)  # _hand_over <- run_into <- Simulation.run <- its caller
    ctrl.take_over(x_final, log["tau"][rows - 1], log["diag"][rows - 1], rows, fault_reason=reason)
    return stopped
