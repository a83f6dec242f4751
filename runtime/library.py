"""Load a robot's generated shared library and call its functions through ctypes.

One `RobotLibrary` per robot: its meta JSON (the constant model: sizes, layouts, joints)
and its CDLL; several robots live in one process. Every function gets its input, output
and work buffers once (numpy arrays whose memory the C code reads and writes directly); a
call is one ctypes call, with no allocation. Functions are asked for by role (`pfc_step`,
`fk`, `plant_step`); the C symbol is the robot's prefix plus the role.

Where generated robots live (`generated_dir()`): $PFCGEN_GENERATED if set; in a checkout of
pfcgen its generated/ folder; installed from a wheel, the user's cache folder
($XDG_CACHE_HOME/pfcgen/generated, default ~/.cache/pfcgen/generated) — never site-packages.
"""
from __future__ import annotations

import ctypes
import functools
import json
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from .errors import LibraryMissing, PfcgenError

REPO = Path(__file__).resolve().parents[1]
DEFAULT_ROBOT = "delta"


def in_checkout() -> bool:
    """Running from a source checkout of pfcgen (not an installed wheel)."""
    return (REPO / "pyproject.toml").is_file() and (REPO / "codegen").is_dir() and (REPO / "generated").is_dir()


def generated_dir() -> Path:
    """The folder holding one sub-folder per generated robot."""
    env = os.environ.get("PFCGEN_GENERATED")
    if env:
        return Path(env)
    if in_checkout():
        return REPO / "generated"
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(cache) / "pfcgen" / "generated"


def robot_dir(robot: str = DEFAULT_ROBOT) -> Path:
    return generated_dir() / robot


def generated_robots() -> list[str]:
    """Names of the robots generated in generated_dir() (those with a meta file)."""
    root = generated_dir()
    if not root.is_dir():
        return []
    return sorted(d.name for d in root.iterdir() if (d / f"{d.name}_meta.json").is_file())


_INT_TYPES = {"long long int": ctypes.c_longlong, "int": ctypes.c_int, "long int": ctypes.c_long}


class RobotLibrary:
    """One robot's generated library: `meta` (constant model) and the loaded CDLL."""

    def __init__(self, robot: str = DEFAULT_ROBOT, folder: Path | None = None):
        self.name = robot
        self.folder = Path(folder) if folder else robot_dir(robot)
        path = self.folder / f"{robot}_meta.json"
        if not path.exists():
            known = generated_robots()
            raise LibraryMissing(f"{path} not found: run `pfcgen generate --robot {robot}` (or `make generate`) first"
                                 + (f"; generated robots: {', '.join(known)}" if known else ""))
        self.meta = json.loads(path.read_text())
        r = self.meta["robot"]
        self.prefix, self.family = r["symbol_prefix"], r["family"]
        self.m, self.m_t, self.m_r, self.f_size = r["m"], r["m_t"], r["m_r"], r["f_size"]
        self.library_path = self.folder / r["library"]
        self._lib = None

    @property
    def lib(self) -> ctypes.CDLL:
        if self._lib is None:
            path = self.library_path
            if not path.exists():
                raise LibraryMissing(f"{path} not found: run `pfcgen build --robot {self.name}` (or `make build`) first")
            lib = ctypes.CDLL(str(path))
            size = getattr(lib, f"{self.meta['robot']['basename']}_casadi_int_size")()
            expected = ctypes.sizeof(self.casadi_int)
            if size != expected:  # a casadi_int mismatch corrupts every iw buffer (CasADi issue #2616)
                raise LibraryMissing(f"{path} was built with sizeof(casadi_int) = {size}, the runtime expects "
                                     f"{expected}: regenerate and rebuild (`make clean build`)")
            self._lib = lib
        return self._lib

    @property
    def casadi_int(self):
        return _INT_TYPES[self.meta["casadi_int"]]

    def function(self, role: str) -> "CFunction":
        return CFunction(role, self)

    def layout(self, name: str) -> "Layout":
        return Layout(name, self)

    def status_names(self, word) -> list[str]:
        word = int(word)
        return [n for n, b in self.meta["status_bits"].items() if word >> b["bit"] & 1]

    @property
    def fault_mask(self) -> int:
        return int(self.meta["fault_mask"])

    def __repr__(self):
        return f"RobotLibrary({self.name!r}, m={self.m}, m_r={self.m_r}, folder={str(self.folder)!r})"


_LOADED: dict = {}


def load(robot: "str | RobotLibrary | None" = None) -> RobotLibrary:
    """The library of a generated robot by name (cached per folder), or `robot` itself."""
    if isinstance(robot, RobotLibrary):
        return robot
    robot = robot or DEFAULT_ROBOT
    key = (str(generated_dir()), robot)
    if key not in _LOADED:
        _LOADED[key] = RobotLibrary(robot)
    return _LOADED[key]


def nseg_max() -> int:
    """The compiled path-table size (the same for every robot): from any generated robot's meta."""
    robots = generated_robots()
    if not robots:
        raise LibraryMissing(f"no generated robot in {generated_dir()}: run `pfcgen generate` first")
    return int(load(DEFAULT_ROBOT if DEFAULT_ROBOT in robots else robots[0]).meta["nseg_max"])


def meta(robot=None) -> dict:
    return load(robot).meta


def state_extra(meta: dict, role: str) -> int:
    """Entries of a generated step's state beyond the layout x: 0 for pfc_step, m for pfc_step_dc
    (the torque sent), 3 m + 1 and 4 m + 1 for pfc_step_vo and pfc_step_vo_dc (the velocity
    observer's estimate, the torques sent, its started flag), read from the function's signature."""
    x = dict((name, rows) for name, rows, _ in meta["functions"][role]["inputs"])["x"]
    return int(x) - int(meta["layouts"]["x"]["size"])


def library(robot=None) -> ctypes.CDLL:
    return load(robot).lib


def casadi_int(robot=None):
    return load(robot).casadi_int


class CFunction:
    """One generated function with preallocated buffers.

    `inputs[i]` and `outputs[i]` are float64 arrays; write inputs in place
    (`f.inputs[0][:] = q`), call `f()`, read outputs. Nothing is allocated per call.
    packed: the inputs are views of one buffer `packed_in` (the inputs named in `packed`, if a
    sequence of names, first and in that order, then the others), the outputs of `packed_out`.
    """

    def __init__(self, name: str, robot=None, packed=False):
        rl = load(robot)
        lib = rl.lib
        info = rl.meta["functions"].get(name)
        if info is None:
            raise PfcgenError(f"the generated library of robot {rl.name!r} has no function {name!r}")
        self.name = name
        self.robot = rl
        cint = rl.casadi_int
        name = info["symbol"]
        dptr = ctypes.POINTER(ctypes.c_double)
        work = getattr(lib, f"{name}_work")
        sizes = [cint() for _ in range(4)]
        rc = work(*[ctypes.byref(s) for s in sizes])
        if rc != 0:
            raise RuntimeError(f"{name}_work failed with {rc}")
        sz_arg, sz_res, sz_iw, sz_w = (int(s.value) for s in sizes)
        self.input_names = [n for n, _, _ in info["inputs"]]
        self.output_names = [n for n, _, _ in info["outputs"]]
        if packed:
            first = [n for n in packed if n in self.input_names] if not isinstance(packed, bool) else []
            order = first + [n for n in self.input_names if n not in first]
            sizes = {n: r * c for n, r, c in info["inputs"]}
            self.packed_in = np.zeros(sum(sizes.values()))
            offsets, off = {}, 0
            for n in order:
                offsets[n], off = off, off + sizes[n]
            self.inputs = [self.packed_in[offsets[n]: offsets[n] + sizes[n]] for n in self.input_names]
            self.packed_out = np.zeros(sum(r * c for _, r, c in info["outputs"]))
            ends = np.cumsum([0] + [r * c for _, r, c in info["outputs"]])
            self.outputs = [self.packed_out[a:b] for a, b in zip(ends[:-1], ends[1:])]
        else:
            self.inputs = [np.zeros(r * c) for _, r, c in info["inputs"]]
            self.outputs = [np.zeros(r * c) for _, r, c in info["outputs"]]
        self._arg = (dptr * max(sz_arg, 1))()
        self._res = (dptr * max(sz_res, 1))()
        for i, a in enumerate(self.inputs):
            self._arg[i] = a.ctypes.data_as(dptr)
        for i, a in enumerate(self.outputs):
            self._res[i] = a.ctypes.data_as(dptr)
        self._iw = np.zeros(max(sz_iw, 1), dtype=np.int64 if ctypes.sizeof(cint) == 8 else np.int32)
        self._w = np.zeros(max(sz_w, 1))
        self._iw_p = self._iw.ctypes.data_as(ctypes.POINTER(cint))
        self._w_p = self._w.ctypes.data_as(dptr)
        # the hot path: a handle without argtypes (no per-call conversion checks), its
        # arguments bound once
        raw = lib[name]
        raw.restype = ctypes.c_int
        self._call = functools.partial(raw, self._arg, self._res, self._iw_p, self._w_p, ctypes.c_int(0))

    def input(self, name: str) -> np.ndarray:
        return self.inputs[self.input_names.index(name)]

    def alias(self, output: str, input: str) -> None:
        """Write `output` over `input` (e.g. the next state over the state: no copy per call).
        Only for a function that reads its inputs before it writes that output, as pfc_step does
        (its outputs are copied out after the step's one call; tests/test_runtime.py checks it)."""
        i, j = self.output_names.index(output), self.input_names.index(input)
        if self.outputs[i].size != self.inputs[j].size:
            raise PfcgenError(f"{self.name}: output {output!r} and input {input!r} differ in size")
        self.outputs[i] = self.inputs[j]
        self._res[i] = self._arg[j]

    def output(self, name: str) -> np.ndarray:
        return self.outputs[self.output_names.index(name)]

    def __call__(self) -> None:
        rc = self._call()
        if rc != 0:
            raise RuntimeError(f"{self.name} returned {rc}")

    def evaluate(self, *args) -> list[np.ndarray]:
        """Convenience (allocates): set all inputs, call, return copies of the outputs."""
        if len(args) != len(self.inputs):
            raise PfcgenError(f"{self.name} takes {len(self.inputs)} inputs ({', '.join(self.input_names)}), got {len(args)}")
        for buf, a, n in zip(self.inputs, args, self.input_names):
            a = np.asarray(a, dtype=float).ravel(order="F")
            if a.size != buf.size:
                raise PfcgenError(f"{self.name}: input {n!r} needs {buf.size} values, got {a.size}")
            buf[:] = a
        self()
        return [o.copy() for o in self.outputs]


class Layout:
    """Named blocks of a flat vector, read from the generated meta data."""

    def __init__(self, name: str, robot=None):
        lay = load(robot).meta["layouts"][name]
        self.name = name
        self.size = lay["size"]
        self.entries = {e["name"]: e for e in lay["entries"]}

    def slice(self, name: str) -> slice:
        e = self.entries[name]
        return slice(e["offset"], e["offset"] + e["size"])

    def index(self, name: str) -> int:
        return self.entries[name]["offset"]

    def nominal(self) -> np.ndarray:
        out = np.zeros(self.size)
        for e in self.entries.values():
            out[self.slice(e["name"])] = e["nominal"]
        return out

    def names(self) -> list[str]:
        return list(self.entries)

    def vector(self, overrides: dict, what: str) -> np.ndarray:
        """The nominal vector with entries replaced by name; unknown names and wrong sizes
        raise a PfcgenError naming them."""
        vec = self.nominal()
        for k, v in overrides.items():
            if k not in self.entries:
                raise PfcgenError(f"unknown {what} {k!r}; known: {', '.join(self.names())}")
            size = self.entries[k]["size"]
            try:
                if np.ndim(v) > 1 or np.size(v) not in (1, size) or np.asarray(v).dtype.kind not in "biuf":
                    raise ValueError
                vec[self.slice(k)] = v
            except (ValueError, TypeError):
                raise PfcgenError(f"{what} {k!r} needs {size} values, got {_described(v)}") from None
        return vec

    def as_dict(self, vec) -> dict:
        return {n: (vec[self.slice(n)].copy() if e["size"] > 1 else float(vec[e["offset"]]))
                for n, e in self.entries.items()}


def status_names(word, robot=None) -> list[str]:
    return load(robot).status_names(word)


def fault_mask(robot=None) -> int:
    return load(robot).fault_mask


def _described(v) -> str:
    """A value in an error message: short and on one line (an array by its shape)."""
    try:
        if np.ndim(v) > 0 and np.size(v) > 6:
            return f"{type(v).__name__} of shape {np.shape(v)}"
    except (TypeError, ValueError):  # ragged
        return f"a ragged {type(v).__name__}"
    text = " ".join(repr(v).split())
    return text if len(text) <= 80 else text[:77] + "..."
