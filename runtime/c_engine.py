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
from ctypes import POINTER, c_char_p, c_double, c_int, c_long

import numpy as np

from .library import LibraryMissing, PfcgenError, RobotLibrary

ENGINES = ("python", "c")
DEFAULT_ENGINE = "python"

_dp = POINTER(c_double)


class _RunInput(ctypes.Structure):
    _fields_ = [("role", c_char_p), ("name", c_char_p), ("data", _dp), ("size", c_long)]


class _RunState(ctypes.Structure):
    _fields_ = [("name", c_char_p), ("x_index", c_int)]


class _Run(ctypes.Structure):
    _fields_ = [("inputs", POINTER(_RunInput)), ("state_from_x0", POINTER(_RunState)), ("q0", _dp), ("dq0", _dp),
                ("Ts", c_double), ("f_noise", _dp), ("steps", c_long)]


class _Log(ctypes.Structure):
    _fields_ = [(k, _dp) for k in ("q", "dq", "tau", "eta1_ref", "f_meas", "f_contact", "diag", "x")]


class _PathTable(ctypes.Structure):  # struct pfc_path_table (pfc_path.h)
    _fields_ = [("knots", _dp), ("arclen", _dp), ("coeffs", _dp), ("info", _dp), ("quat", _dp), ("nseg_max", c_int)]


class _Change(ctypes.Structure):  # struct pfc_engine_change (pfc_engine.c)
    _fields_ = [("k", c_long), ("mode", c_int), ("policy", c_int), ("next", _PathTable)]


_ROWS_CB = ctypes.CFUNCTYPE(c_int, ctypes.c_void_p, c_int, c_double, POINTER(c_int), POINTER(c_int))


class _Changes(ctypes.Structure):  # struct pfc_engine_changes (pfc_engine.c)
    _fields_ = [("n", c_int), ("change", POINTER(_Change)), ("live", _PathTable), ("spare", _PathTable),
                ("rows", _PathTable), ("extend_rows", _ROWS_CB), ("ctx", ctypes.c_void_p), ("margin", c_double),
                ("alpha_max", c_double), ("end_margin", c_double), ("keep", c_int), ("p_ref", _dp),
                ("p_ref_end", c_int), ("out", _dp), ("failed", c_int), ("failed_code", c_int)]


ENGINE_ERRORS = {20: "a path change was refused", 21: "the reference plan cannot end on the new path",
                 22: "the reference passed the end of the path", 23: "the rows of an extension failed"}
PATH_CODES = {1: "bad arguments", 2: "more segments than the compiled maximum", 4: "a bad table",
              8: "the path is closed", 16: "the segment in use would change", 32: "ambiguous projection",
              64: "outside the feasible neighbourhood", 128: "the projection (pfc_init) failed"}


# PFC_LOOP_E_* of pfc_loop.h
LOOP_ERRORS = {1: "an argument is not dense or its size differs from its buffer's",
               2: "a generated function needs larger work buffers than compiled",
               3: "pfc_init reported a nonzero status", 4: "a generated function returned nonzero",
               5: "an input has no run data, no loop signal and is no carried state",
               6: "the signals need more than the compiled pool (pfc_loop_sizes.h)",
               7: "a period outside the run's noise rows"}


def check_engine(engine) -> str:
    if engine not in ENGINES:
        raise PfcgenError(f"engine must be one of {', '.join(repr(e) for e in ENGINES)}, got {engine!r}")
    return engine


def plant_of(sim) -> str:
    """The plant function a simulation steps (plant_step unless [plant] integrator = "fast")."""
    plant = getattr(sim, "plant", None)
    return plant.name if plant is not None else "plant_step"


def engine_library_path(lib: RobotLibrary, plant: str = "plant_step"):
    from .build import ENGINE_PLANTS

    return lib.folder / f"libpfcloop_{lib.name}{ENGINE_PLANTS[plant]}.so"


_CACHE: dict = {}


def engine_library(lib: RobotLibrary, plant: str = "plant_step") -> ctypes.CDLL:
    """The robot's libpfcloop_<robot>.so (libpfcloop_<robot>_fast.so for plant_step_fast), checked
    against its meta (sizes) and library (age)."""
    path = engine_library_path(lib, plant)
    key = str(path)
    if key in _CACHE:
        return _CACHE[key]
    if not path.exists():
        raise LibraryMissing(f"{path} not found: run `pfcgen build --robot {lib.name}` (or `make build`) first; "
                             "it holds the C engine (engine = \"c\")")
    if lib.library_path.exists() and path.stat().st_mtime < lib.library_path.stat().st_mtime:
        raise LibraryMissing(f"{path} is older than {lib.library_path.name}: rebuild with "
                             f"`pfcgen build --robot {lib.name}`")
    lib.lib  # the generated library first (casadi_int check), then the engine that links it
    so = ctypes.CDLL(str(path))
    so.pfc_engine_loop_size.restype = c_long
    so.pfc_engine_size.restype = c_long
    so.pfc_engine_size.argtypes = [c_int]
    so.pfc_engine_error_name.restype = c_char_p
    so.pfc_engine_error_name.argtypes = [ctypes.c_void_p]
    so.pfc_engine_run.restype = c_long
    so.pfc_engine_run.argtypes = [ctypes.c_void_p, POINTER(_Run), c_long, c_long, c_int, POINTER(_Log), POINTER(c_long),
                                  POINTER(_Changes)]
    want = {"m": lib.m, "f_size": lib.f_size, "diag": lib.meta["layouts"]["diag"]["size"],
            "x": lib.meta["layouts"]["x"]["size"]}
    got = {k: int(so.pfc_engine_size(i)) for i, k in enumerate(want)}
    if got != want:
        raise LibraryMissing(f"{path} was built for other sizes ({got}, the meta says {want}): rebuild with "
                             f"`pfcgen build --robot {lib.name}`")
    _CACHE[key] = so
    return so


def check_supported(sim) -> None:
    """engine "c" runs what the loop core binds: a generated plant (plant_step or plant_step_fast) and pfc_step."""
    if getattr(sim, "engine", "generated") == "mujoco":
        raise PfcgenError("[simulation] engine = \"c\" runs the generated plant: [plant] engine = \"mujoco\" is "
                          "simulated in Python only (use [simulation] engine = \"python\")")
    if sim.ctrl.frame != "parallel-transport":
        raise PfcgenError(f"[simulation] engine = \"c\": the loop core calls pfc_step (parallel transport), not "
                          f"[control] frame = {sim.ctrl.frame!r} (use [simulation] engine = \"python\")")


def _table(tab: dict, keep: list) -> _PathTable:
    """A struct pfc_path_table over the arrays of a Path.table() dict (kept alive in `keep`)."""
    def ptr(name):
        a = tab.get(name)
        if a is None:
            return None
        keep.append(a)
        return a.ctypes.data_as(_dp)
    return _PathTable(ptr("path_knots"), ptr("path_arclen"), ptr("path_coeffs"), ptr("path_info"), ptr("path_quat"),
                      len(tab["path_knots"]) - 1)


class _Changes_run:
    """The [[path.changes]] of one C run: the tables, the callback that computes an extension's rows
    at the current theta* (Path.drop_before, Path.extend, Path.rows_after, as Controller.extend_path)
    and, after the run, the ChangeSchedule's events and paths (the log's path_*)."""

    def __init__(self, sim, n, live: dict, keep: list, log: dict):
        from .controller import AMBIGUITY_MARGIN
        from .path_changes import END_MARGIN, build_swap_path

        ctrl, Ts = sim.ctrl, float(sim.Ts)
        self.sim, self.keep, self.error, self.log = sim, keep, None, log
        self.changes = list(sim.changes)
        self.k, t_k = [], [k * Ts for k in range(n)]
        for ch in self.changes:  # ChangeSchedule.apply: before the first step k with k Ts >= at
            self.k.append(next((k for k, t in enumerate(t_k) if t >= ch["at"] - 1e-12), n))
        self.swap_paths = {}
        arr = (_Change * max(1, len(self.changes)))()
        for j, ch in enumerate(self.changes):
            if ch["mode"] == "swap":
                path = self.swap_paths[j] = build_swap_path(ch)
                ctrl._check_path_kind(path)
                if self.k[j] < n:
                    ctrl.robot.check_path(path)  # Controller.set_path(check_workspace=True)
                tab = {k: np.ascontiguousarray(v, dtype=float) for k, v in path.table().items()}
                arr[j] = _Change(self.k[j], 0, 1 if ch.get("policy", "keep") == "reset" else 0, _table(tab, keep))
            else:
                arr[j] = _Change(self.k[j], 1, 0, _PathTable())
        nmax = len(live["path_knots"]) - 1
        spare = {k: np.zeros_like(v) for k, v in live.items()}
        self.rows = {"path_knots": np.zeros(nmax + 1), "path_arclen": np.zeros(nmax + 1),
                     "path_coeffs": np.zeros(15 * nmax), "path_info": np.zeros(5)}
        if "path_quat" in live:
            self.rows["path_quat"] = np.zeros(20 * nmax)
        self.out = np.full(4 * len(self.changes) + 1, np.nan)
        self.current, self.next_i = sim.path, 0
        self.callback = _ROWS_CB(self._rows)
        keep += [arr, spare, self.rows, self.out, self.callback]
        self.struct = _Changes(len(self.changes), arr, _table(live, keep), _table(spare, keep), _table(self.rows, keep),
                               self.callback, None, AMBIGUITY_MARGIN, float(ctrl.p_ctrl[ctrl.layout.index("alpha_max")]),
                               END_MARGIN, 2, sim.tangential.p_ref.ctypes.data_as(_dp),
                               sim.tangential.layout.index("end"), self.out.ctypes.data_as(_dp), -1, 0)

    def _follow(self, j):
        """The path followed before change j: the latest swap before it, extended since."""
        for i in range(self.next_i, j):
            if self.changes[i]["mode"] == "swap":
                self.current = self.swap_paths[i]
        self.next_i = max(self.next_i, j)

    def _rows(self, ctx, j, theta, first, n_new) -> int:
        try:
            from .controller import check_extension_reachable

            self._follow(j)
            ch = self.changes[j]
            base = self.current.drop_before(theta, keep=2)  # Controller.extend_path(drop_passed=True, keep_behind=2)
            new = base.extend(ch["points"], ch.get("orientations"), theta_star=theta)
            ctrl, k = self.sim.ctrl, self.k[j]  # the latest measured q: the step before the change's
            q = self.log["q"][k - 1].copy() if k else (ctrl._q.copy() if ctrl.steps else None)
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
        from .path_changes import MODES  # noqa: F401  (the modes the log encodes)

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
            ctrl._load_table(self.current)
            ctrl.path = self.current
        self.sim.tangential.offset = float(self.out[-1])


def run_into(sim, log: dict, q0, dq0, noise, n: int, p_plant, p_contact, state_from_x0=(), schedule=None) -> str:
    """One call into C for the whole run of `sim` (Simulation or ArmSimulation after its setup and
    ctrl.reset(q0)): fills log's q, dq, tau, eta1_ref, f_meas, f_contact, diag (n rows each) in place
    and returns (stopped, rows): log["stopped"] ("" or when and why, as the Python loop) and the number
    of rows written (n unless a fault stopped the run). The caller truncates the log to rows.
    With [[path.changes]] (sim.changes) the loop core applies them (pfc_loop_path.c) and `schedule`
    (a ChangeSchedule) gets their events and paths."""
    from .controller import ControllerError, ControllerFaultWarning, describe_status

    ctrl = sim.ctrl
    lib = ctrl.lib
    so = engine_library(lib, plant_of(sim))
    Ts = float(sim.Ts)
    keep = []  # every buffer C reads, alive until the call returns

    def arr(a):
        a = np.ascontiguousarray(a, dtype=float)
        keep.append(a)
        return a

    original = {k: np.array(v, dtype=float) for k, v in sim.path.table().items()}  # the plant's workpiece
    live = {k: np.array(v, dtype=float) for k, v in original.items()}  # the controller's, changed by swaps
    consts = [(b"plant_step", "p_robot", p_plant), (None, "p_ctrl", ctrl.p_ctrl), (None, "p_robot", ctrl.robot.p),
              (None, "p_contact", p_contact), (None, "p_ref", sim.tangential.p_ref)]
    consts += [(b"plant_step", k, v) for k, v in original.items()] + [(None, k, v) for k, v in live.items()]
    table = (_RunInput * (len(consts) + 1))()
    for i, (role, name, values) in enumerate(consts):
        a = arr(values)
        if name == "p_ref" and a is not sim.tangential.p_ref:
            raise PfcgenError("p_ref must be a float64 array: the C engine writes a retargeted plan into it")
        table[i] = _RunInput(role, name.encode(), a.ctypes.data_as(_dp), a.size)
    changes = _Changes_run(sim, n, live, keep, log) if sim.changes else None
    states = (_RunState * (len(state_from_x0) + 1))()
    for i, (name, x_index) in enumerate(state_from_x0):
        states[i] = _RunState(name.encode(), int(x_index))
    q0a, dq0a = arr(q0), arr(dq0)
    if noise is not None:
        noise = arr(noise)
        if noise.shape != (n, lib.f_size):
            raise PfcgenError(f"sensor noise must be {n} x {lib.f_size}, got {noise.shape}")
    run = _Run(table, states, q0a.ctypes.data_as(_dp), dq0a.ctypes.data_as(_dp), Ts,
               noise.ctypes.data_as(_dp) if noise is not None else None, n if noise is not None else 0)
    x_final = np.zeros(ctrl.state_layout.size)
    for key in ("q", "dq", "tau", "eta1_ref", "f_meas", "f_contact", "diag"):
        a = log[key]
        if a.dtype != np.float64 or not a.flags.c_contiguous or len(a) != n:
            raise PfcgenError(f"log[{key!r}] must be a C-contiguous float64 array of {n} rows")
    out = _Log(*(log[k].ctypes.data_as(_dp) for k in ("q", "dq", "tau", "eta1_ref", "f_meas", "f_contact", "diag")),
               x_final.ctypes.data_as(_dp))
    loop = np.zeros(int(so.pfc_engine_loop_size()) // 8 + 1)  # struct pfc_loop, 8-byte aligned
    failed_at = c_long(0)
    stop = sim.on_fault == "stop"
    rows = so.pfc_engine_run(loop.ctypes.data, ctypes.byref(run), n, lib.fault_mask, int(stop), ctypes.byref(out),
                             ctypes.byref(failed_at), ctypes.byref(changes.struct) if changes else None)
    if rows < 0:
        code, k = -rows, failed_at.value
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
    if changes:
        changes.finish(schedule, Ts)
    # the controller as after the Python loop: state, output, diagnostics, step count, fault episodes
    steps0 = ctrl.steps
    ctrl.steps += rows
    ctrl._x[:] = x_final
    ctrl._tau[:] = log["tau"][rows - 1]
    ctrl._diag[:] = log["diag"][rows - 1]
    status = log["diag"][:rows, ctrl.diag_layout.index("status")].astype(np.int64) & lib.fault_mask
    faulted = status != 0
    stopped = ""
    if stop:  # on_fault="raise" in the controller: the faulted step is the last row
        if faulted[-1]:
            k = rows - 1
            ctrl.fault_reason = f"step {steps0 + k + 1}: {describe_status(int(status[k]), lib)}"
            stopped = f"t = {k * Ts:.3f} s, {ctrl.fault_reason}"
    else:  # on_fault="hold": one warning per fault episode
        for k in np.flatnonzero(faulted & ~np.concatenate([[ctrl._in_fault], faulted[:-1]])):
            ctrl.fault_reason = f"step {steps0 + k + 1}: {describe_status(int(status[k]), lib)}"
            warnings.warn(f"controller fault at {ctrl.fault_reason}; holding the safe output", ControllerFaultWarning,
                          stacklevel=3)
    ctrl._in_fault = bool(faulted[-1])
    return stopped, rows
