"""Compile the generated C into the shared library (one place for the compiler command)."""
from __future__ import annotations

import os
import shlex
import subprocess
import time

from .library import LIBRARY_NAME, PfcgenError, generated_dir

CFLAGS = ["-O2", "-fPIC", "-std=c99", "-Wall"]


def build(cc: str | None = None, opt: str | None = None, extra: list[str] | None = None, verbose=True) -> float:
    """Compile generated/pfcgen_functions.c into generated/libpfcgen.so; return seconds taken."""
    gen = generated_dir()
    src = gen / "pfcgen_functions.c"
    if not src.exists():
        raise PfcgenError(f"{src} not found: run `pfcgen generate` (or `make generate`) first")
    cc = cc or os.environ.get("CC", "gcc")
    flags = list(CFLAGS)
    if opt:
        flags[0] = opt
    cmd = [cc, *flags, *(extra or []), "-shared", str(src), "-o", str(gen / LIBRARY_NAME), "-lm"]
    if verbose:
        print(shlex.join(cmd), flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0
