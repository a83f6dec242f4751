"""The C engine's library (libpfcloop_<robot>.so, built by engine/build.py from the loop core in
engine/c/): loaded once per robot and plant function, checked against the robot's meta, and the
ctypes structs its entry point pfc_engine_run takes (struct pfc_run and the log, pfc_loop.h;
the path-change structs, pfc_path.h and pfc_engine.c)."""
from __future__ import annotations

import ctypes
from ctypes import POINTER, c_char_p, c_double, c_int, c_long

from ..errors import LibraryMissing
from ..library import RobotLibrary, state_extra
from . import C_DIR
from .build import ENGINE_PLANTS, ENGINE_STEPS

DOUBLE_P = POINTER(c_double)


class CRunInput(ctypes.Structure):
    _fields_ = [("role", c_char_p), ("name", c_char_p), ("data", DOUBLE_P), ("size", c_long)]


class CRunState(ctypes.Structure):
    _fields_ = [("name", c_char_p), ("x_index", c_int)]


class CRun(ctypes.Structure):
    _fields_ = [("inputs", POINTER(CRunInput)), ("state_from_x0", POINTER(CRunState)), ("q0", DOUBLE_P), ("dq0", DOUBLE_P),
                ("Ts", c_double), ("f_noise", DOUBLE_P), ("steps", c_long)]


class CLog(ctypes.Structure):
    _fields_ = [(k, DOUBLE_P) for k in ("q", "dq", "tau", "eta1_ref", "f_meas", "f_contact", "diag", "x")]


class CPathTable(ctypes.Structure):  # struct pfc_path_table (pfc_path.h)
    _fields_ = [("knots", DOUBLE_P), ("arclen", DOUBLE_P), ("coeffs", DOUBLE_P), ("info", DOUBLE_P), ("quat", DOUBLE_P), ("nseg_max", c_int)]


class CChange(ctypes.Structure):  # struct pfc_engine_change (pfc_engine.c)
    _fields_ = [("k", c_long), ("mode", c_int), ("policy", c_int), ("next", CPathTable)]


class CDrive(ctypes.Structure):  # struct pfc_drive (pfc_drive.h)
    _fields_ = [("resolution", DOUBLE_P), ("velocity", c_int), ("alpha", c_double), ("delay", c_int),
                ("dtau_max", DOUBLE_P), ("tau_noise", DOUBLE_P), ("steps", c_long), ("work", DOUBLE_P),
                ("q_meas", DOUBLE_P), ("dq_meas", DOUBLE_P), ("tau_applied", DOUBLE_P), ("ripple", DOUBLE_P),
                ("ripple_period", DOUBLE_P)]


ROWS_CALLBACK = ctypes.CFUNCTYPE(c_int, ctypes.c_void_p, c_int, c_double, POINTER(c_int), POINTER(c_int))


class CChanges(ctypes.Structure):  # struct pfc_engine_changes (pfc_engine.c)
    _fields_ = [("n", c_int), ("change", POINTER(CChange)), ("live", CPathTable), ("spare", CPathTable),
                ("rows", CPathTable), ("extend_rows", ROWS_CALLBACK), ("ctx", ctypes.c_void_p), ("margin", c_double),
                ("alpha_max", c_double), ("end_margin", c_double), ("keep", c_int), ("p_ref", DOUBLE_P),
                ("p_ref_end", c_int), ("out", DOUBLE_P), ("failed", c_int), ("failed_code", c_int)]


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


def engine_library_path(lib: RobotLibrary, plant: str = "plant_step", step: str = "pfc_step"):
    return lib.folder / f"libpfcloop_{lib.name}{ENGINE_PLANTS[plant]}{ENGINE_STEPS[step]}.so"


_CACHE: dict = {}


def engine_library(lib: RobotLibrary, plant: str = "plant_step", step: str = "pfc_step") -> ctypes.CDLL:
    """The robot's libpfcloop_<robot>.so (libpfcloop_<robot>_fast.so for plant_step_fast; _dc after
    either for pfc_step_dc, _vo, _vo_dc for pfc_step_vo, pfc_step_vo_dc), checked against its meta
    (sizes), its library and the loop core's C sources (age)."""
    path = engine_library_path(lib, plant, step)
    key = str(path)
    if key in _CACHE:
        return _CACHE[key]
    if not path.exists():
        raise LibraryMissing(f"{path} not found: run `pfcgen build --robot {lib.name}` (or `make build`) first; "
                             "it holds the C engine (engine = \"c\")")
    built = path.stat().st_mtime
    if lib.library_path.exists() and built < lib.library_path.stat().st_mtime:
        raise LibraryMissing(f"{path} is older than {lib.library_path.name}: rebuild with "
                             f"`pfcgen build --robot {lib.name}`")
    newer = [c.name for c in C_DIR.glob("pfc_*.[ch]") if c.stat().st_mtime > built]
    if newer:  # the loop core's sources changed since (e.g. struct pfc_drive): its structs may differ from ours
        raise LibraryMissing(f"{path} is older than {', '.join(sorted(newer))}: rebuild with "
                             f"`pfcgen build --robot {lib.name}`")
    lib.lib  # the generated library first (casadi_int check), then the engine that links it
    so = ctypes.CDLL(str(path))
    so.pfc_engine_loop_size.restype = c_long
    so.pfc_engine_size.restype = c_long
    so.pfc_engine_size.argtypes = [c_int]
    so.pfc_engine_error_name.restype = c_char_p
    so.pfc_engine_error_name.argtypes = [ctypes.c_void_p]
    so.pfc_engine_run.restype = c_long
    so.pfc_engine_run.argtypes = [ctypes.c_void_p, POINTER(CRun), c_long, c_long, c_int, POINTER(CLog), POINTER(c_long),
                                  POINTER(CChanges), POINTER(CDrive)]
    so.pfc_drive_work_size.restype = c_long
    want = {"m": lib.m, "f_size": lib.f_size, "diag": lib.meta["layouts"]["diag"]["size"],
            "x": lib.meta["layouts"]["x"]["size"]}
    want["x_step"] = want["x"] + state_extra(lib.meta, step)  # the step's state (pfc_step_dc: x, tau; ...)
    got = {k: int(so.pfc_engine_size(i)) for i, k in enumerate(want)}
    if got != want:
        raise LibraryMissing(f"{path} was built for other sizes ({got}, the meta says {want}): rebuild with "
                             f"`pfcgen build --robot {lib.name}`")
    _CACHE[key] = so
    return so


