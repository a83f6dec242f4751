"""The controller and plant FMUs (FMI 2.0) of the DELTA's free-space run closed in Ecos
(`ecospy`, runtime/tools/fmu_ecos.py), a second FMI master beside FMPy.

Ecos' step is parallel (Jacobi): it equals, to the bit, an FMPy driver that hands the plant the
torque of the previous communication step (the controller's output after initialisation, 0, in
the first), while the sequential driver (test_fmu.closed_loop) gives `pfcgen simulate`. That
parallel run is simulate's `[loop] delay = 1` once the first period's torque has died out; the
controller exported with `[loop] delay_compensation` gives there the sequential run one period
later. One second of robot time shows all of it (the start transient is over after 0.5 s).
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

try:
    import ecospy  # noqa: F401
except (ImportError, OSError) as exc:  # OSError: the engine's libtbb.so.12 (Debian libtbb12) is missing
    pytest.skip(f"Ecos not usable: {exc}", allow_module_level=True)
pytest.importorskip("fmpy")

from test_fmu import MEASURED, Instance, agreement, closed_loop, start  # noqa: E402

from pfcgen.runtime.tools import fmu_ecos  # noqa: E402
from pfcgen.runtime.tools.fmu import TEMPLATE  # noqa: E402

# slow: the three exports (gcc) and the FMPy loops; the Ecos runs themselves take 0.1 s each
pytestmark = pytest.mark.slow

DURATION = 1.0
STEPS = int(round(DURATION / fmu_ecos.TS))
EXACT = 1e-12  # two masters over the same binaries: the same arithmetic, only rounding may differ


@pytest.fixture(scope="module")
def measurement(tmp_path_factory):
    """fmu_ecos.measure over 1 s, its FMUs kept: (result, {name: FMU path})."""
    d = tmp_path_factory.mktemp("ecos")
    r = fmu_ecos.measure(DURATION, d)
    return r, {name: d / f"controller_{name}.fmu" for name in fmu_ecos.CONTROLLERS} | {"plant": d / "plant.fmu"}


@pytest.fixture(scope="module")
def ecos_runs(measurement):
    _, fmus = measurement
    return {name: fmu_ecos.run(fmus[name], fmus["plant"], STEPS) for name in fmu_ecos.CONTROLLERS}


def difference(measurement, controller, simulate, shift):
    rows = [r for r in measurement[0]["rows"] if (r["controller"], r["simulate"], r["shift"]) == (controller, simulate, shift)]
    assert len(rows) == 1
    return rows[0]["whole"], rows[0]["settled"]


def parallel_loop(ctrl: Instance, plant: Instance, n: int, h: float = 1e-3):
    """A Jacobi master in FMPy: both FMUs step on the values of the last communication point, so
    the plant gets the torque of the step before (the first: the controller's output after
    initialisation). q before each step, tau and eta1 after it."""
    measured = start(ctrl, plant)
    tau = ctrl.get("tau")
    assert not np.any(tau)  # no torque before the controller's first step
    Q, T, E = np.zeros((n, len(measured[0]))), np.zeros((n, len(tau))), np.zeros(n)
    for k in range(n):
        Q[k] = measured[0]
        for name, v in zip(MEASURED, measured):
            ctrl.set(name, v)
        plant.set("tau", tau)
        ctrl.step(k * h, h)
        plant.step(k * h, h)
        tau = ctrl.get("tau")
        T[k], E[k] = tau, ctrl.get("eta1")[0]
        measured = tuple(plant.get(name) for name in MEASURED)
    return Q, T, E


def test_the_loop_connects_q_dq_f_meas_and_tau(measurement):
    _, fmus = measurement
    pairs = fmu_ecos.loop_connections(fmus["exact"], fmus["plant"])
    want = [(f"plant::{b}[{i}]", f"controller::{b}[{i}]") for b in ("dq", "f_meas", "q") for i in (1, 2, 3)]
    assert pairs == want + [(f"controller::tau[{i}]", f"plant::tau[{i}]") for i in (1, 2, 3)]


@pytest.mark.parametrize("controller", list(fmu_ecos.CONTROLLERS))
def test_ecos_is_an_fmpy_master_in_parallel_order(measurement, ecos_runs, controller):
    _, fmus = measurement
    e = ecos_runs[controller]
    assert e["status"] == 0
    ctrl, plant = Instance(fmus[controller], name="controller"), Instance(fmus["plant"], name="plant")
    Q, T, E = parallel_loop(ctrl, plant, STEPS)
    ctrl.close()
    plant.close()
    assert agreement({"t": Q[:, 0], "q": e["q"], "tau": e["tau"], "eta1": e["eta1"]}, Q, T, E) <= EXACT


def test_the_sequential_order_is_simulate_and_the_parallel_one_is_off(measurement):
    """Sequential (test_fmu.closed_loop): simulate to 1e-9 (measured 0.0). Parallel (Ecos): 0.27 mm
    over the run (the first periods, where tau is large) and 4.0 um after 0.5 s."""
    from pfcgen.runtime.sim.simulation import Simulation

    _, fmus = measurement
    log = Simulation({"simulation": {"duration": DURATION}}, "free-space", progress=False).run()
    ctrl, plant = Instance(fmus["exact"], name="controller"), Instance(fmus["plant"], name="plant")
    Q, T, E = closed_loop(ctrl, plant, STEPS)
    ctrl.close()
    plant.close()
    assert agreement(log, Q, T, E) <= 1e-9
    whole, settled = difference(measurement, "exact", "exact", 0)
    assert whole > 1e-4 and settled > 1e-6


def test_the_parallel_order_is_simulate_with_one_period_of_delay(measurement):
    """After the start simulate's [loop] delay = 1 (measured after 0.5 s: 9.5e-9 m, with the
    compensation 5.1e-9 m); the first period differs (Ecos: no torque, simulate: the first
    command), which makes 0.4 mm during the start transient."""
    for controller, simulate in (("exact", "delay 1"), ("compensated", "delay 1, compensated")):
        whole, settled = difference(measurement, controller, simulate, 0)
        assert settled <= 1e-7 and whole > 1e-4, (controller, simulate)


def test_the_compensation_gives_the_sequential_run_one_period_later(measurement):
    """Behind Ecos the compensated controller's q is the sequential run's one period later (measured
    over 1 s: 57 um over the run, 0.41 um after 0.5 s); without the compensation the run is 0.27 mm
    and 4.0 um off the sequential one at the same sample. The shift is the compensation's: at the
    same sample, and the uncompensated run one period later, are tens of um off (57 um each)."""
    comp_whole, comp_settled = difference(measurement, "compensated", "exact", 1)
    exact_whole, exact_settled = difference(measurement, "exact", "exact", 0)
    assert comp_settled <= 1e-6 and comp_whole <= 1e-4
    assert comp_settled <= exact_settled / 5 and comp_whole <= exact_whole / 3
    assert difference(measurement, "exact", "exact", 1)[1] > 10 * comp_settled
    assert difference(measurement, "compensated", "exact", 0)[1] > 10 * comp_settled


def test_the_docs_ecos_script_runs(tmp_path, measurement):
    """The Ecos script of docs/fmi.md runs on the FMUs of `make fmu` and ends where fmu_ecos.run ends."""
    _, fmus = measurement
    text = (TEMPLATE.parents[2] / "docs" / "fmi.md").read_text()
    script = re.search(r"```python\n(from ecospy.*?)```", text, re.S).group(1)
    (tmp_path / "out" / "fmu").mkdir(parents=True)
    shutil.copyfile(fmus["exact"], tmp_path / "out" / "fmu" / "controller_fmi2.fmu")
    shutil.copyfile(fmus["plant"], tmp_path / "out" / "fmu" / "plant_fmi2.fmu")
    (tmp_path / "script.py").write_text(script)
    r = subprocess.run([sys.executable, "script.py"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    eta1 = float(r.stdout.split("eta1 =")[1].split()[0])
    steps = int(re.search(r"sim\.step\((\d+)\)", script).group(1))
    ref = fmu_ecos.run(fmus["exact"], fmus["plant"], steps)["eta1"][-1]
    assert abs(eta1 - ref) <= EXACT and "status = 0" in r.stdout


def test_a_short_duration_is_refused_in_one_line(capsys):
    assert fmu_ecos.main(["--duration", "0.2"]) == 1
    err = capsys.readouterr().err
    assert "longer than the 0.5 s start transient" in err and err.count("\n") == 1
