"""Load the generated shared library and call its functions through ctypes.

Every function gets its input, output and work buffers once (numpy arrays whose
memory the C code reads and writes directly); a call is one ctypes call, with
no allocation.
"""
from __future__ import annotations

import ctypes
import functools
import json
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
LIBRARY_NAME = "libpfcgen.so"


class PfcgenError(ValueError):
    """Bad input to pfcgen: the message names what is wrong and where."""


class LibraryMissing(PfcgenError):
    pass


def generated_dir() -> Path:
    return Path(os.environ.get("PFCGEN_GENERATED", REPO / "generated"))


@lru_cache(maxsize=None)
def meta() -> dict:
    path = generated_dir() / "pfcgen_meta.json"
    if not path.exists():
        raise LibraryMissing(f"{path} not found: run `make generate` (or `pfcgen generate`) first")
    return json.loads(path.read_text())


_INT_TYPES = {"long long int": ctypes.c_longlong, "int": ctypes.c_int, "long int": ctypes.c_long}


@lru_cache(maxsize=None)
def library() -> ctypes.CDLL:
    path = generated_dir() / LIBRARY_NAME
    if not path.exists():
        raise LibraryMissing(f"{path} not found: run `make build` (or `pfcgen build`) first")
    lib = ctypes.CDLL(str(path))
    size = lib.pfcgen_functions_casadi_int_size()
    expected = ctypes.sizeof(_INT_TYPES[meta()["casadi_int"]])
    if size != expected:  # a casadi_int mismatch corrupts every iw buffer (CasADi issue #2616)
        raise LibraryMissing(f"{path} was built with sizeof(casadi_int) = {size}, the runtime expects {expected}: "
                             "regenerate and rebuild (`make clean build`)")
    return lib


def casadi_int():
    return _INT_TYPES[meta()["casadi_int"]]


class CFunction:
    """One generated function with preallocated buffers.

    `inputs[i]` and `outputs[i]` are float64 arrays; write inputs in place
    (`f.inputs[0][:] = q`), call `f()`, read outputs. Nothing is allocated per call.
    """

    def __init__(self, name: str):
        lib = library()
        info = meta()["functions"].get(name)
        if info is None:
            raise PfcgenError(f"the generated library has no function {name!r}")
        self.name = name
        cint = casadi_int()
        dptr = ctypes.POINTER(ctypes.c_double)
        work = getattr(lib, f"{name}_work")
        sizes = [cint() for _ in range(4)]
        rc = work(*[ctypes.byref(s) for s in sizes])
        if rc != 0:
            raise RuntimeError(f"{name}_work failed with {rc}")
        sz_arg, sz_res, sz_iw, sz_w = (int(s.value) for s in sizes)
        self.input_names = [n for n, _, _ in info["inputs"]]
        self.output_names = [n for n, _, _ in info["outputs"]]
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

    def __init__(self, name: str):
        lay = meta()["layouts"][name]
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
            try:
                vec[self.slice(k)] = v
            except (ValueError, TypeError):
                raise PfcgenError(f"{what} {k!r} needs {self.entries[k]['size']} values, got {v!r}") from None
        return vec

    def as_dict(self, vec) -> dict:
        return {n: (vec[self.slice(n)].copy() if e["size"] > 1 else float(vec[e["offset"]]))
                for n, e in self.entries.items()}


def status_names(word) -> list[str]:
    word = int(word)
    return [n for n, b in meta()["status_bits"].items() if word >> b["bit"] & 1]


def fault_mask() -> int:
    return int(meta()["fault_mask"])
