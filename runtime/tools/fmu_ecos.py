"""`python -m pfcgen.runtime.tools.fmu_ecos`: the controller and the plant FMU (FMI 2.0) closed in
Ecos, a second FMI master (PyPI `ecospy`; its engine needs Debian's `libtbb12`), against
`pfcgen simulate`.

Ecos has one stepping algorithm, a fixed communication step for every instance: each instance
steps on the inputs of the last communication point, in parallel threads, and only then does Ecos
move the connected values (Jacobi). So the plant integrates period k with the torque of sample
k - 1: the loop of `pfcgen simulate` with `[loop] delay = 1`, except in the first period, where
the plant gets the controller's output after initialisation (0; simulate's delay holds the first
command there). The controller exported with `[loop] delay_compensation` steps on the state
predicted one period ahead; behind Ecos it follows the delay-free run one period later (how
closely: docs/fmi.md, "Ecos").

`measure()` exports the two controllers (without and with the compensation) and the plant, runs
both pairs in Ecos and `Simulation(...).run()` with and without `[loop] delay = 1` and the
compensation, and gives the largest |q| differences over the run and after the start transient.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import zipfile
from pathlib import Path as FsPath

import numpy as np
from defusedxml import ElementTree

from ..errors import PfcgenError

TS = 1e-3  # the FMUs' fixed internal step, the communication step here
SETTLE = 0.5  # s: the start transient (the first period's torque, the 14 mm initial offset) is over
# the simulate runs compared against: [loop] delay (the Jacobi master's one period), the compensation
SIMULATIONS = {"exact": {}, "delay 1": {"loop": {"delay": 1}},
               "delay 1, compensated": {"loop": {"delay": 1, "delay_compensation": True}}}
CONTROLLERS = {"exact": None, "compensated": {"loop": {"delay_compensation": True}}}
# (controller behind Ecos, simulate run, shift): shift 1 compares with the simulate run one period later
COMPARISONS = (("exact", "exact", 0), ("exact", "delay 1", 0), ("exact", "exact", 1),
               ("compensated", "exact", 0), ("compensated", "exact", 1), ("compensated", "delay 1, compensated", 0))


def _ecospy():
    try:
        import ecospy
    except ImportError as exc:
        raise PfcgenError(f"Ecos is not installed ({exc}): pip install 'ecospy>=0.7.2,<0.8'") from None
    except OSError as exc:  # the wheel's engine is there, a library it links is not
        raise PfcgenError(f"Ecos' engine does not load ({exc}): apt-get install libtbb12") from None
    return ecospy


def causalities(fmu) -> dict[str, set[str]]:
    """{causality: names} of an FMI 2.0 FMU's scalar variables, from its modelDescription.xml."""
    try:
        with zipfile.ZipFile(fmu) as z:
            root = ElementTree.fromstring(z.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile) as exc:
        raise PfcgenError(f"{fmu}: not an FMU ({exc})") from None
    if not str(root.get("fmiVersion", "")).startswith("2"):
        raise PfcgenError(f"{fmu}: FMI {root.get('fmiVersion')}, this master takes FMI 2.0")
    out: dict[str, set[str]] = {}
    for v in root.iter("ScalarVariable"):
        out.setdefault(v.get("causality", "local"), set()).add(v.get("name"))
    return out


def _order(names) -> list[str]:
    """q[1], q[2], ..., q[10] in index order."""
    return sorted(names, key=lambda n: (n.split("[")[0], int(n.split("[")[1][:-1]) if "[" in n else 0))


def loop_connections(controller, plant) -> list[tuple[str, str]]:
    """(source, sink) of the closed loop: each plant output that is a controller input (q, dq,
    f_meas), each controller output that is a plant input (tau)."""
    c, p = causalities(controller), causalities(plant)
    pairs = [(f"plant::{n}", f"controller::{n}") for n in _order(p.get("output", set()) & c.get("input", set()))]
    pairs += [(f"controller::{n}", f"plant::{n}") for n in _order(c.get("output", set()) & p.get("input", set()))]
    if not any(s.startswith("plant::q[") for s, _ in pairs) or not any(s.startswith("controller::tau[") for s, _ in pairs):
        raise PfcgenError(f"{controller}, {plant}: not a pfcgen controller and plant (no q, tau to connect)")
    return pairs


def run(controller, plant, steps: int, step_size: float = TS) -> dict:
    """Both FMUs in Ecos, connected by `loop_connections`, `steps` communication steps: the plant's
    q at each communication point before a step (as simulate's log), the controller's tau and eta1
    after it, the controller's last status."""
    ecospy = _ecospy()
    pairs = loop_connections(controller, plant)
    q_names = [s for s, _ in pairs if s.startswith("plant::q[")]
    tau_names = [s for s, _ in pairs if s.startswith("controller::tau[")]
    Q, T, E = np.zeros((steps, len(q_names))), np.zeros((steps, len(tau_names))), np.zeros(steps)
    with ecospy.EcosSimulationStructure() as ss:
        ss.add_model("controller", str(controller))
        ss.add_model("plant", str(plant))
        for source, sink in pairs:
            ss.make_real_connection(source, sink)
        with ecospy.EcosSimulation(structure=ss, step_size=step_size) as sim:
            if not sim.init():
                raise PfcgenError(f"Ecos: initialisation failed: {ecospy.EcosLib.get_last_error()}")
            for k in range(steps):
                Q[k] = [sim.get_real(n) for n in q_names]
                sim.step()
                T[k] = [sim.get_real(n) for n in tau_names]
                E[k] = sim.get_real("controller::eta1")
            status = sim.get_integer("controller::status")
            sim.terminate()
    return {"q": Q, "tau": T, "eta1": E, "status": status, "connections": pairs}


def q_difference(a, b, shift: int = 0, start: int = 0) -> float:
    """max |a[k + shift] - b[k]| over k >= start (shift 1: a is b one period later)."""
    n = min(len(a) - shift, len(b))
    return float(np.max(np.abs(np.asarray(a)[start + shift:shift + n] - np.asarray(b)[start:n])))


def export(directory, robot: str | None = None) -> dict:
    """{"exact", "compensated", "plant"}: the free-space FMUs (FMI 2.0) in `directory`."""
    from .fmu import export_fmu

    d = FsPath(directory)
    out = {}
    for name, cfg in CONTROLLERS.items():
        out[name] = d / f"controller_{name}.fmu"
        export_fmu(out[name], 2, False, "free-space", cfg, robot=robot)
    out["plant"] = d / "plant.fmu"
    export_fmu(out["plant"], 2, True, "free-space", None, robot=robot)
    return out


def measure(duration: float = 4.5, directory=None, robot: str | None = None) -> dict:
    """The COMPARISONS of the controllers behind Ecos with the simulate runs of SIMULATIONS: max |q|
    difference over the run and after SETTLE."""
    from ..sim.simulation import Simulation

    steps = int(round(duration / TS))
    start = int(round(SETTLE / TS))
    if not steps > start:
        raise PfcgenError(f"--duration {duration} s: it must be longer than the {SETTLE} s start transient")
    _ecospy()  # before the exports
    with tempfile.TemporaryDirectory() as tmp:
        fmus = export(directory or tmp, robot)
        ecos = {name: run(fmus[name], fmus["plant"], steps) for name in CONTROLLERS}
    logs = {}
    for name, cfg in SIMULATIONS.items():
        cfg = {**cfg, "simulation": {"duration": duration}}
        logs[name] = Simulation(cfg, "free-space", progress=False, robot=robot or "delta").run()
        if len(logs[name]["t"]) != steps:
            raise PfcgenError(f"simulate {name}: {len(logs[name]['t'])} steps, not {steps} (stopped: {logs[name]['stopped']})")
    rows = [{"controller": c, "simulate": s, "shift": shift,
             "whole": q_difference(ecos[c]["q"], logs[s]["q"], shift),
             "settled": q_difference(ecos[c]["q"], logs[s]["q"], shift, start)} for c, s, shift in COMPARISONS]
    return {"duration": duration, "steps": steps, "settle": SETTLE, "robot": robot or "delta",
            "status": {c: r["status"] for c, r in ecos.items()}, "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pfcgen.runtime.tools.fmu_ecos", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.5, help="s of robot time (default: free-space's 4.5)")
    ap.add_argument("--dir", help="keep the exported FMUs in this folder")
    ap.add_argument("--robot", help="robot, any that `pfcgen generate` wrote (default: delta)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        r = measure(args.duration, args.dir, args.robot)
    except PfcgenError as exc:
        print(f"pfcgen: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    print(f"{r['robot']}, free space, {r['steps']} steps of {TS * 1e3:g} ms in Ecos (Jacobi); "
          f"controller status at the end: {r['status']}")
    print(f"{'controller in Ecos':20s} {'pfcgen simulate':22s} {'compared':18s} "
          f"{'max |Δq|, whole run':>20s} {'after ' + str(r['settle']) + ' s':>12s}")
    for row in r["rows"]:
        when = "one period later" if row["shift"] else "same sample"
        print(f"{row['controller']:20s} {row['simulate']:22s} {when:18s} {row['whole']:20.3e} {row['settled']:12.3e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
