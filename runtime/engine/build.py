"""Compile a robot's generated C into its shared library (one place for the compiler command)."""
from __future__ import annotations

import json
import os
import shlex
import subprocess
import time

from ..library import generated_dir, generated_robots, meta, state_extra
from .run_table import loop_sizes_source
from . import C_DIR
from ..errors import PfcgenError

CFLAGS = ["-O2", "-fPIC", "-std=c99", "-Wall"]


def robot_sources(robot: str):
    """([C sources], shared library) of a generated robot: <robot>_functions.c first, then the
    units generated apart (<robot>_fast_plant.c)."""
    folder = generated_dir() / robot
    meta_file = folder / f"{robot}_meta.json"
    if not meta_file.exists():
        known = generated_robots()
        raise PfcgenError(f"{meta_file} not found: run `pfcgen generate --robot {robot}` first"
                          + (f" (generated: {', '.join(known)})" if known else ""))
    return unit_sources(folder), folder / json.loads(meta_file.read_text())["robot"]["library"]


def unit_sources(folder) -> list:
    """The C sources of a generated folder (any folder `generate` wrote, by its meta file):
    <robot>_functions.c first, then the units generated apart."""
    r = json.loads((folder / f"{folder.name}_meta.json").read_text())["robot"]
    return [folder / s for s in r.get("sources", [f"{r['basename']}.c"])]


def compile_objects(sources, flags: list[str], cc: str, verbose=False, out_dir=None, tag: str = "") -> list:
    """Each source compiled to an object <name><tag>.o (next to it, or in out_dir), all at once
    (one process per translation unit: an arm's two units on two cores); the objects."""
    objects = [(out_dir or src.parent) / f"{src.stem}{tag}.o" for src in sources]
    cmds = [[cc, *flags, "-c", str(src), "-o", str(obj)] for src, obj in zip(sources, objects)]
    procs = []
    for cmd in cmds:
        if verbose:
            print(shlex.join(cmd), flush=True)
        procs.append(subprocess.Popen(cmd))
    failed = [shlex.join(cmd) for cmd, p in zip(cmds, procs) if p.wait() != 0]
    if failed:
        raise subprocess.CalledProcessError(1, failed[0])
    return objects


def build(robot: str = "delta", cc: str | None = None, opt: str | None = None, extra: list[str] | None = None,
          verbose=True) -> float:
    """Compile generated/<robot>/<robot>_functions.c (and a unit generated apart) into its shared
    library; return seconds taken."""
    sources, lib = robot_sources(robot)
    for src in sources:
        if not src.exists():
            raise PfcgenError(f"{src} not found: run `pfcgen generate --robot {robot}` first")
    cc = cc or os.environ.get("CC", "gcc")
    flags = list(CFLAGS)
    if opt:
        flags[0] = opt
    t0 = time.perf_counter()
    objects = compile_objects(sources, [*flags, *(extra or [])], cc, verbose)
    cmd = [cc, *flags, *(extra or []), "-shared", *map(str, objects), "-o", str(lib), "-lm"]
    if verbose:
        print(shlex.join(cmd), flush=True)
    subprocess.run(cmd, check=True)
    for obj in objects:
        obj.unlink()
    seconds = time.perf_counter() - t0
    build_engine(robot, cc=cc, verbose=verbose)
    return seconds


ENGINE_SOURCES = ("pfc_loop.c", "pfc_loop_path.c", "pfc_path.c", "pfc_engine.c", "pfc_drive.c")  # engine/c/: the
# loop core, its path changes, the path table functions, the whole-run driver and its encoders and drives


# the plants the C engine is built for, and its library's suffix for each ([plant] integrator)
ENGINE_PLANTS = {"plant_step": "", "plant_step_fast": "_fast"}


# the controller steps it is built for, and the library's further suffix ([loop] delay_compensation,
# velocity_observer)
ENGINE_STEPS = {"pfc_step": "", "pfc_step_dc": "_dc", "pfc_step_vo": "_vo", "pfc_step_vo_dc": "_vo_dc"}


def step_defines(robot_meta: dict, step: str) -> list[str]:
    """The loop core's macros (pfc_loop.h) for one of ENGINE_STEPS: its function and how many
    entries its state has beyond x (library.state_extra)."""
    if step == "pfc_step":
        return []
    return [f"-DPFC_LOOP_STEP_FN={step}", f"-DPFC_LOOP_X_EXTRA={state_extra(robot_meta, step)}"]


def declare_flags(folder, role: str) -> list[str]:
    """The compiler flags that make pfcgen.h declare a generated role: none for a role of the
    controller's unit (<robot>_functions.c, always included), -DPFC_FAST_PLANT for one in
    <robot>_fast_plant.c (the unit's name after the robot's, codegen/meta.py SEPARATE_UNITS)."""
    r = json.loads((folder / f"{folder.name}_meta.json").read_text())
    source = r["functions"][role].get("source", f"{r['robot']['basename']}.c")
    if source == f"{r['robot']['basename']}.c":
        return []
    return ["-DPFC_" + source[len(folder.name) + 1:].rsplit(".", 1)[0].upper()]


def engine_library(robot: str, plant: str = "plant_step", step: str = "pfc_step"):
    """The C engine's library of a generated robot for one plant function and step (next to its
    libpfcgen_<robot>.so): libpfcloop_<robot>.so for plant_step, libpfcloop_<robot>_fast.so for
    plant_step_fast; with pfc_step_dc, libpfcloop_<robot>_dc.so, libpfcloop_<robot>_fast_dc.so; _vo and
    _vo_dc for pfc_step_vo and pfc_step_vo_dc."""
    return generated_dir() / robot / f"libpfcloop_{robot}{ENGINE_PLANTS[plant]}{ENGINE_STEPS[step]}.so"


def build_engine(robot: str = "delta", cc: str | None = None, verbose=True) -> float:
    """Compile the loop core pfc_loop.c and pfc_engine.c for `robot` into libpfcloop_<robot>.so, linked
    against the robot's libpfcgen_<robot>.so (found next to it at load time), and, where the robot
    has plant_step_fast, once more with it as the loop's plant (libpfcloop_<robot>_fast.so); return
    seconds taken."""
    _, lib = robot_sources(robot)
    if not lib.exists():
        raise PfcgenError(f"{lib} not found: run `pfcgen build --robot {robot}` first")
    folder = lib.parent
    (folder / "pfc_loop_sizes.h").write_text(loop_sizes_source(robot))
    cc = cc or os.environ.get("CC", "gcc")
    # -Bsymbolic: the loop core's own calls stay inside this library when several robots' are loaded
    t0 = time.perf_counter()
    funs = meta(robot)["functions"]
    for plant, step in ((p, s) for p in ENGINE_PLANTS for s in ENGINE_STEPS if p in funs and s in funs):
        dc = step_defines(meta(robot), step)
        dc += declare_flags(folder, plant)
        cmd = [cc, *CFLAGS, "-Wextra", "-shared", f"-I{folder}", f"-I{C_DIR}", f"-DPFC_LOOP_PLANT_FN={plant}", *dc,
               *(str(C_DIR / f) for f in ENGINE_SOURCES), f"-L{folder}", f"-l:{lib.name}", "-Wl,-rpath,$ORIGIN",
               "-Wl,-Bsymbolic", "-o", str(engine_library(robot, plant, step)), "-lm"]
        if verbose:
            print(shlex.join(cmd), flush=True)
        subprocess.run(cmd, check=True)
    return time.perf_counter() - t0
