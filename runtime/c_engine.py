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
Not supported (a clear error): [[path.changes]], [control] frame = "frenet", the MuJoCo plant.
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


def engine_library_path(lib: RobotLibrary):
    return lib.folder / f"libpfcloop_{lib.name}.so"


_CACHE: dict = {}


def engine_library(lib: RobotLibrary) -> ctypes.CDLL:
    """The robot's libpfcloop_<robot>.so, checked against its meta (sizes) and library (age)."""
    path = engine_library_path(lib)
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
    so.pfc_engine_run.argtypes = [ctypes.c_void_p, POINTER(_Run), c_long, c_long, c_int, POINTER(_Log), POINTER(c_long)]
    want = {"m": lib.m, "f_size": lib.f_size, "diag": lib.meta["layouts"]["diag"]["size"],
            "x": lib.meta["layouts"]["x"]["size"]}
    got = {k: int(so.pfc_engine_size(i)) for i, k in enumerate(want)}
    if got != want:
        raise LibraryMissing(f"{path} was built for other sizes ({got}, the meta says {want}): rebuild with "
                             f"`pfcgen build --robot {lib.name}`")
    _CACHE[key] = so
    return so


def check_supported(sim) -> None:
    """engine "c" runs what the loop core binds: the generated plant, pfc_step, no path changes."""
    if getattr(sim, "engine", "generated") == "mujoco":
        raise PfcgenError("[simulation] engine = \"c\" runs the generated plant: [plant] engine = \"mujoco\" is "
                          "simulated in Python only (use [simulation] engine = \"python\")")
    if sim.ctrl.frame != "parallel-transport":
        raise PfcgenError(f"[simulation] engine = \"c\": the loop core calls pfc_step (parallel transport), not "
                          f"[control] frame = {sim.ctrl.frame!r} (use [simulation] engine = \"python\")")
    if sim.changes:
        raise PfcgenError("[simulation] engine = \"c\" does not apply [[path.changes]] yet "
                          "(use [simulation] engine = \"python\")")


def run_into(sim, log: dict, q0, dq0, noise, n: int, p_plant, p_contact, state_from_x0=()) -> str:
    """One call into C for the whole run of `sim` (Simulation or ArmSimulation after its setup and
    ctrl.reset(q0)): fills log's q, dq, tau, eta1_ref, f_meas, f_contact, diag (n rows each) in place
    and returns (stopped, rows): log["stopped"] ("" or when and why, as the Python loop) and the number
    of rows written (n unless a fault stopped the run). The caller truncates the log to rows."""
    from .controller import ControllerFaultWarning, describe_status

    ctrl = sim.ctrl
    lib = ctrl.lib
    so = engine_library(lib)
    Ts = float(sim.Ts)
    keep = []  # every buffer C reads, alive until the call returns

    def arr(a):
        a = np.ascontiguousarray(a, dtype=float)
        keep.append(a)
        return a

    consts = [(b"plant_step", "p_robot", p_plant), (None, "p_ctrl", ctrl.p_ctrl), (None, "p_robot", ctrl.robot.p),
              (None, "p_contact", p_contact), (None, "p_ref", sim.tangential.p_ref)]
    consts += [(None, k, v) for k, v in sim.path.table().items()]
    table = (_RunInput * (len(consts) + 1))()
    for i, (role, name, values) in enumerate(consts):
        a = arr(values)
        table[i] = _RunInput(role, name.encode(), a.ctypes.data_as(_dp), a.size)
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
                             ctypes.byref(failed_at))
    if rows < 0:
        where = "pfc_loop_init" if failed_at.value < 0 else f"period {failed_at.value}"
        name = so.pfc_engine_error_name(loop.ctypes.data).decode()
        raise PfcgenError(f"C engine: {where} failed ({-rows}: {LOOP_ERRORS.get(-rows, 'unknown error')})"
                          + (f" at {name}" if name else ""))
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
