"""Compile a robot's generated C into its shared library (one place for the compiler command)."""
from __future__ import annotations

import json
import os
import shlex
import subprocess
import time

from .library import PfcgenError, generated_dir, generated_robots

CFLAGS = ["-O2", "-fPIC", "-std=c99", "-Wall"]


def robot_sources(robot: str):
    """(C source, shared library) of a generated robot."""
    folder = generated_dir() / robot
    meta_file = folder / f"{robot}_meta.json"
    if not meta_file.exists():
        known = generated_robots()
        raise PfcgenError(f"{meta_file} not found: run `pfcgen generate --robot {robot}` first"
                          + (f" (generated: {', '.join(known)})" if known else ""))
    r = json.loads(meta_file.read_text())["robot"]
    return folder / f"{r['basename']}.c", folder / r["library"]


def build(robot: str = "delta", cc: str | None = None, opt: str | None = None, extra: list[str] | None = None,
          verbose=True) -> float:
    """Compile generated/<robot>/<robot>_functions.c into its shared library; return seconds taken."""
    src, lib = robot_sources(robot)
    if not src.exists():
        raise PfcgenError(f"{src} not found: run `pfcgen generate --robot {robot}` first")
    cc = cc or os.environ.get("CC", "gcc")
    flags = list(CFLAGS)
    if opt:
        flags[0] = opt
    cmd = [cc, *flags, *(extra or []), "-shared", str(src), "-o", str(lib), "-lm"]
    if verbose:
        print(shlex.join(cmd), flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0
