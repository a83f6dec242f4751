"""`python -m pfcgen.runtime.fmu_bench DIR` (`make fmu-bench`): numbers of the FMUs of `make fmu`.

Per FMU: variables (and values) by causality, size of the .fmu and of its binary; the time per
doStep of 1 ms through FMPy (the controller and the plant each alone, and the whole closed-loop
period with its get/set calls); the same loop natively in C (runtime/fmu_template/fmu_host.c,
dlopen of the FMI 2.0 binaries). Needs FMPy and gcc; prints a table or --json.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path as FsPath

import numpy as np

from .fmu import TEMPLATE, platform_folder
from .library import PfcgenError

NAMES = ("controller_fmi2", "controller_fmi3", "plant_fmi2", "plant_fmi3")


def _slave(path: FsPath):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(path))
    cls = FMU2Slave if md.fmiVersion.startswith("2") else FMU3Slave
    s = cls(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    return md, s


def _refs(md, base):
    vr = {v.name: v.valueReference for v in md.modelVariables}
    if md.fmiVersion.startswith("3"):
        return [vr[base]]
    return [vr[k] for k in vr if k.startswith(base + "[")]


def describe(path: FsPath) -> dict:
    from fmpy import read_model_description

    md = read_model_description(str(path))
    by = {}
    values = 0
    for v in md.modelVariables:
        by[v.causality] = by.get(v.causality, 0) + 1
        n = int(np.prod([int(d.start) for d in v.dimensions])) if getattr(v, "dimensions", None) else 1
        values += n if v.causality != "independent" else 0
    with zipfile.ZipFile(path) as z:
        binary = sum(i.file_size for i in z.infolist() if i.filename.startswith("binaries/"))
    return {"variables": len(md.modelVariables), "values": values, "by_causality": by,
            "fmu_bytes": path.stat().st_size, "binary_bytes": binary}


def time_alone(path: FsPath, steps: int = 2000) -> float:
    """Mean wall time of doStep(t, 1 ms) through FMPy, inputs at their start values (us)."""
    md, s = _slave(path)
    v3 = md.fmiVersion.startswith("3")
    if v3:
        s.enterInitializationMode(startTime=0.0)
    else:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
    s.exitInitializationMode()
    t0 = time.perf_counter()
    for k in range(steps):
        s.doStep(k * 1e-3, 1e-3)
    dt = (time.perf_counter() - t0) / steps
    s.terminate()
    s.freeInstance()
    return dt * 1e6


def time_loop(ctrl: FsPath, plant: FsPath, steps: int = 2000) -> float:
    """One closed-loop period through FMPy: set q, dq, f_meas; doStep; get tau; set; doStep; get (us)."""
    mc, c = _slave(ctrl)
    mp, p = _slave(plant)
    v3 = mc.fmiVersion.startswith("3")
    m = len(_refs(mc, "q")) if not v3 else None
    for s in (c, p):
        if v3:
            s.enterInitializationMode(startTime=0.0)
        else:
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
    p.exitInitializationMode()
    if v3:
        m = int(next(v for v in mp.modelVariables if v.name == "q").dimensions[0].start)
        get = lambda s, r: s.getFloat64(r, nValues=m)  # noqa: E731
        put = lambda s, r, x: s.setFloat64(r, list(x))  # noqa: E731
    else:
        get = lambda s, r: s.getReal(r)  # noqa: E731
        put = lambda s, r, x: s.setReal(r, list(x))  # noqa: E731
    cq, cdq, cf, ctau = (_refs(mc, b) for b in ("q", "dq", "f_meas", "tau"))
    pq, pdq, pf, ptau = (_refs(mp, b) for b in ("q", "dq", "f_meas", "tau"))
    q, dq, f = get(p, pq), get(p, pdq), get(p, pf)
    put(c, cq, q)
    c.exitInitializationMode()
    t0 = time.perf_counter()
    for k in range(steps):
        put(c, cq, q), put(c, cdq, dq), put(c, cf, f)
        c.doStep(k * 1e-3, 1e-3)
        put(p, ptau, get(c, ctau))
        p.doStep(k * 1e-3, 1e-3)
        q, dq, f = get(p, pq), get(p, pdq), get(p, pf)
    dt = (time.perf_counter() - t0) / steps
    for s in (c, p):
        s.terminate()
        s.freeInstance()
    return dt * 1e6


def time_native(ctrl: FsPath, plant: FsPath, steps: int = 4500) -> dict:
    from fmpy import read_model_description

    with tempfile.TemporaryDirectory() as tmp:
        exe = FsPath(tmp) / "fmu_host"
        subprocess.run(["gcc", "-O2", "-std=c99", "-o", str(exe), str(TEMPLATE / "fmu_host.c"), "-ldl"], check=True)
        args, vrs = [], []
        for path in (ctrl, plant):
            md = read_model_description(str(path))
            d = FsPath(tmp) / path.stem
            with zipfile.ZipFile(path) as z:
                z.extractall(d)
            so = d / "binaries" / platform_folder(2) / f"{md.coSimulation.modelIdentifier}.so"
            args += [str(so), md.guid, (d / "resources").as_uri()]
            vr = {v.name: v.valueReference for v in md.modelVariables}
            vrs += [",".join(str(vr[k]) for k in vr if k.startswith(b + "[")) for b in ("q", "dq", "f_meas", "tau")]
        r = subprocess.run([str(exe), *args, str(steps), "0.001", *vrs], capture_output=True, text=True, check=True)
    words = r.stdout.split()
    return {"controller_doStep_us": float(words[words.index("controller_doStep_us") + 1]),
            "plant_doStep_us": float(words[words.index("plant_doStep_us") + 1]), "steps": steps}


def bench(folder: FsPath) -> dict:
    paths = {n: folder / f"{n}.fmu" for n in NAMES}
    missing = [str(p) for p in paths.values() if not p.exists()]
    if missing:
        raise PfcgenError(f"{', '.join(missing)} not found: run `make fmu` first")
    res = {"fmus": {n: describe(p) for n, p in paths.items()}}
    res["fmpy_doStep_us"] = {n: time_alone(p) for n, p in paths.items()}
    res["fmpy_closed_loop_period_us"] = {f"fmi{v}": time_loop(paths[f"controller_fmi{v}"], paths[f"plant_fmi{v}"])
                                         for v in (2, 3)}
    res["native_fmi2"] = time_native(paths["controller_fmi2"], paths["plant_fmi2"])
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pfcgen.runtime.fmu_bench", description=__doc__.splitlines()[0])
    ap.add_argument("dir", nargs="?", default="out/fmu")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        r = bench(FsPath(args.dir))
    except PfcgenError as exc:
        print(f"pfcgen: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    print(f"{'FMU':16s} {'variables':>9s} {'values':>7s} {'in/out/par':>11s} {'.fmu (B)':>9s} {'binary (B)':>10s} "
          f"{'FMPy doStep (us)':>17s}")
    for n, d in r["fmus"].items():
        b = d["by_causality"]
        iop = f"{b.get('input', 0)}/{b.get('output', 0)}/{b.get('parameter', 0)}"
        print(f"{n:16s} {d['variables']:9d} {d['values']:7d} {iop:>11s} {d['fmu_bytes']:9d} {d['binary_bytes']:10d} "
              f"{r['fmpy_doStep_us'][n]:17.1f}")
    for k, v in r["fmpy_closed_loop_period_us"].items():
        print(f"closed-loop period through FMPy ({k}, 2 doSteps + get/set): {v:.1f} us")
    n = r["native_fmi2"]
    print(f"native C host (FMI 2.0 binaries, {n['steps']} steps): controller doStep {n['controller_doStep_us']:.2f} us, "
          f"plant doStep {n['plant_doStep_us']:.2f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
