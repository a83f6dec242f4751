"""The C engine (issue 10, part 1): `Simulation(..., engine="c")` runs the whole closed loop in one
call into the loop core pfc_loop.c (runtime/sim/c_engine.py, libpfcloop_<robot>.so) and returns the
Python loop's log: the same keys, shapes and values (to 1e-12) for both experiments of the DELTA
and of the UR5, nominal and with mass error, friction and sensor noise; faults stop or hold as in
the Python loop; bad input is refused with a clear error."""
import re
import warnings

import numpy as np
import pytest

from pfcgen.runtime.sim import c_engine
from pfcgen.runtime.sim import config as cfgmod
from pfcgen.runtime import CONFIGS
from pfcgen.runtime.engine import C_DIR
from pfcgen.runtime.engine import loop_core
from pfcgen.runtime.library import generated_robots
from pfcgen.runtime.errors import PfcgenError
from pfcgen.runtime.sim.simulation import Simulation

# slow: whole closed-loop runs of both robots in both engines (Python loop and C)
pytestmark = pytest.mark.slow

TOL = 1e-12
# mass error, friction and sensor noise of each robot's plant (the DELTA's Stribeck stiction; the
# arm's Coulomb and viscous joint friction)
DISTURBED = {
    "delta": {"plant": {"mass_error": 0.2, "stiction": True}, "sensor": {"noise": 0.3, "seed": 7}},
    "ur5": {"plant": {"mass_error": -0.15, "f_coulomb": 0.8, "d_visc": 0.3}, "sensor": {"noise": 0.3, "seed": 7}},
}



def need(robot):
    if robot not in generated_robots():
        pytest.skip(f"robot {robot} not generated (make build ROBOTS=\"delta ur5\")")


def compare(a: dict, b: dict) -> float:
    """Largest difference (relative above 1) over every numeric entry; same keys and shapes."""
    assert set(a) == set(b), set(a) ^ set(b)
    worst = 0.0
    for k in a:
        va, vb = np.asarray(a[k]), np.asarray(b[k])
        assert va.shape == vb.shape, (k, va.shape, vb.shape)
        assert va.dtype == vb.dtype, (k, va.dtype, vb.dtype)
        if va.dtype.kind in "fi" and va.size:
            d = np.abs(va.astype(float) - vb.astype(float)) / np.maximum(1.0, np.abs(va.astype(float)))
            worst = max(worst, float(np.max(d)))
        elif va.dtype.kind not in "fi":
            assert np.array_equal(va, vb), k
    return worst


@pytest.mark.parametrize("robot", ["delta", "ur5"])
@pytest.mark.parametrize("experiment", ["free-space", "compliance"])
@pytest.mark.parametrize("variant", ["nominal", "disturbed"])
def test_c_engine_log_equals_python_loop(robot, experiment, variant):
    need(robot)
    cfg = DISTURBED[robot] if variant == "disturbed" else {}
    py = Simulation(cfg, experiment, progress=False, robot=robot).run()
    # the argument for the nominal runs, the config key for the disturbed ones
    if variant == "nominal":
        sim = Simulation(cfg, experiment, progress=False, robot=robot, engine="c")
    else:
        sim = Simulation(cfgmod.merge(cfg, {"simulation": {"engine": "c"}}), experiment, progress=False, robot=robot)
    assert sim.loop_engine == "c"
    c = sim.run()
    assert len(c["t"]) == len(py["t"]) > 1000 and not c["stopped"]
    assert compare(py, c) <= TOL
    if variant == "disturbed":  # the noise and the friction reached the run: not the nominal log
        nominal = Simulation({}, experiment, progress=False, robot=robot).run()
        assert np.max(np.abs(nominal["f_meas"] - c["f_meas"])) > 1e-3
        assert np.max(np.abs(nominal["tau"] - c["tau"])) > 1e-3
    # the controller is left as after the Python loop: state, last output, step count
    ref = Simulation(cfg, experiment, progress=False, robot=robot)
    ref.run()
    assert np.array_equal(ref.ctrl.state, sim.ctrl.state) and np.array_equal(ref.ctrl.diag, sim.ctrl.diag)
    assert ref.ctrl.steps == sim.ctrl.steps == len(c["t"])


FAULTING = {"control": {"alpha_max": 0.05}, "initial": {"offset": [0.0, 0.03, -0.02]}}  # alpha >= alpha_max


@pytest.mark.parametrize("on_fault", ["stop", "hold"])
def test_faults_stop_or_hold_as_the_python_loop(on_fault):
    need("delta")
    logs, caught = {}, {}
    for engine in ("python", "c"):
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            logs[engine] = Simulation(FAULTING, "free-space", progress=False, on_fault=on_fault, engine=engine).run()
        caught[engine] = [str(x.message) for x in w]
    assert compare(logs["python"], logs["c"]) <= TOL
    assert logs["c"]["stopped"] == logs["python"]["stopped"]
    assert caught["c"] == caught["python"]
    if on_fault == "stop":
        assert len(logs["c"]["t"]) < 100 and "OUTSIDE_NEIGHBOURHOOD" in logs["c"]["stopped"]
    else:
        assert len(logs["c"]["t"]) == 4500 and len(caught["c"]) >= 1 and "OUTSIDE_NEIGHBOURHOOD" in caught["c"][0]


def test_a_second_run_of_the_same_simulation_equals_the_first():
    need("delta")
    sim = Simulation({}, "compliance", progress=False, engine="c")
    a, b = sim.run(), sim.run()
    assert compare(a, b) == 0.0 and sim.ctrl.steps == 2 * len(a["t"])


def test_unknown_engine_is_refused():
    need("delta")
    with pytest.raises(PfcgenError, match=r"engine must be one of 'python', 'c', got 'fortran'"):
        Simulation({}, "free-space", progress=False, engine="fortran")
    with pytest.raises(cfgmod.ConfigError, match=r"\[simulation\] engine = 'rust' must be \"python\" or \"c\""):
        Simulation({"simulation": {"engine": "rust"}}, "free-space", progress=False)


def test_c_engine_with_mujoco_is_refused():
    need("ur5")
    with pytest.raises(PfcgenError, match=r'engine = "c" runs the generated plant: \[plant\] engine = "mujoco"'):
        Simulation({"plant": {"engine": "mujoco"}, "simulation": {"engine": "c"}}, "free-space", progress=False,
                   robot="ur5")


@pytest.mark.parametrize("robot", ["delta", "ur5"])
@pytest.mark.parametrize("kind", ["swap", "stream"])
def test_c_engine_applies_path_changes_as_the_python_loop(robot, kind):
    """Issue 12 in the loop core: the shipped swap (one swap mid-motion) and stream (19 extensions
    while moving, passed segments dropped) runs give the Python loop's log, its path_* entries, and
    leave the controller on the same path table and state."""
    need(robot)
    cfg = cfgmod.load(CONFIGS / f"{robot}_path_{kind}.toml")
    py_sim = Simulation(cfg, "free-space", progress=False, robot=robot)
    py = py_sim.run()
    c_sim = Simulation(cfg, "free-space", progress=False, robot=robot, engine="c")
    c = c_sim.run()
    assert compare(py, c) <= TOL and not c["stopped"]
    n_changes = {"swap": 1, "stream": 19}[kind]
    assert len(c["path_change_t"]) == n_changes and np.array_equal(c["path_change_mode"], py["path_change_mode"])
    for name, arr in py_sim.ctrl.path.table().items():  # the same final path, bit for bit
        assert np.array_equal(arr, c_sim.ctrl.path.table()[name]), name
        assert np.array_equal(py_sim.ctrl.step_function.input(name), c_sim.ctrl.step_function.input(name)), name
    assert np.array_equal(py_sim.ctrl.state, c_sim.ctrl.state)
    assert py_sim.tangential.offset == c_sim.tangential.offset
    assert np.array_equal(py_sim.tangential.p_ref, c_sim.tangential.p_ref)
    if kind == "swap":  # the swap did something: eta1 jumps onto the new path's arc length
        before, after = c["path_change_eta1"][0]
        assert before != after


def test_a_refused_swap_is_a_clear_error_in_both_engines():
    need("delta")
    far = [[p[0] - 0.03, p[1] - 0.03, p[2] + 0.02]
           for p in Simulation({}, "free-space", progress=False).cfg["path"]["points"]]
    cfg = {"path": {"changes": [{"at": 1.0, "mode": "swap", "points": far}]}, "control": {"alpha_max": 0.2}}
    with pytest.raises(PfcgenError, match=r"set_path refused: the robot is outside the feasible neighbourhood"):
        Simulation(cfg, "free-space", progress=False).run()  # alpha = 0.262 on the new path
    with pytest.raises(PfcgenError, match=r"\[\[path.changes\]\] 0 \(swap\) at t = 1.000 s refused: outside the "
                                          r"feasible neighbourhood; the old path stays"):
        Simulation(cfg, "free-space", progress=False, engine="c").run()


def test_c_engine_refuses_what_its_loop_core_does_not_run():
    need("delta")
    with pytest.raises(PfcgenError, match=r"calls pfc_step \(parallel transport\), not \[control\] frame = 'frenet'"):
        Simulation({"control": {"frame": "frenet"}}, "free-space", progress=False, engine="c")


def test_engine_sources_allocate_nothing_and_do_no_io():
    for name in ("pfc_loop.c", "pfc_engine.c", "pfc_loop_path.c", "pfc_path.c", "pfc_drive.c"):
        code = re.sub(r"/\*.*?\*/", "", (C_DIR / name).read_text(), flags=re.S)
        for word in ("malloc", "calloc", "realloc", "free", "fopen", "printf", "static struct pfc_loop"):
            assert not re.search(rf"\b{word}\b", code), f"{name} uses {word}"


COUNTED_RUN = """
import ctypes, sys
import numpy as np
from pfcgen.runtime.engine import loop_core
from pfcgen.runtime.sim import c_engine
from pfcgen.runtime.sim import config as cfgmod
from pfcgen.runtime.sim.simulation import Simulation
mc = ctypes.CDLL(None)
on, count = mc.pfc_count_on, mc.pfc_count
count.restype = ctypes.c_long
on(1); np.zeros(10 ** 6); on(0)  # the counter counts: a numpy allocation is seen
seen = count()
robot, experiment, cfg_file = sys.argv[1:4]
sim = Simulation(cfgmod.load(cfg_file) if cfg_file != "-" else {}, experiment, progress=False, robot=robot, engine="c")
so = loop_core.engine_library(sim.ctrl.lib)
run = so.pfc_engine_run
def counted(*args):
    on(1)
    try:
        return run(*args)
    finally:
        on(0)
so.pfc_engine_run = counted
rows = c_engine._ChangesRun._rows
def uncounted(self, *args):  # an extension's rows: Path.extend in Python (not the C loop)
    on(0)
    try:
        return rows(self, *args)
    finally:
        on(1)
c_engine._ChangesRun._rows = uncounted
log = sim.run()
print(seen, count() - seen, len(log["t"]), len(log.get("path_change_t", [])))
"""


@pytest.mark.parametrize("robot, experiment, config", [("delta", "compliance", "-"), ("ur5", "free-space", "-"),
                                                       ("delta", "free-space", "delta_path_stream.toml"),
                                                       ("ur5", "free-space", "ur5_path_swap.toml")])
def test_the_c_loop_allocates_nothing(tmp_path, robot, experiment, config):
    """Issue 12's "the C loop core swaps and extends without allocation", and a plain run: malloc,
    calloc, realloc and free counted (LD_PRELOAD of tests/malloc_count.c) during pfc_engine_run."""
    import subprocess
    import sys
    from pathlib import Path

    need(robot)
    here = Path(__file__).resolve().parent
    lib = tmp_path / "libmalloc_count.so"
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", str(here / "malloc_count.c"), "-o", str(lib)], check=True)
    cfg = "-" if config == "-" else str(CONFIGS / config)
    r = subprocess.run([sys.executable, "-c", COUNTED_RUN, robot, experiment, cfg], capture_output=True, text=True,
                       timeout=600, env={**__import__("os").environ, "LD_PRELOAD": str(lib)})
    assert r.returncode == 0, r.stderr[-2000:]
    seen, allocations, steps, changes = map(int, r.stdout.split())
    assert seen >= 1 and steps > 1000
    assert changes == {"-": 0, "delta_path_stream.toml": 19, "ur5_path_swap.toml": 1}[config]
    assert allocations == 0


def test_missing_engine_library_is_named(tmp_path, monkeypatch):
    need("delta")
    from pfcgen.runtime import library

    lib = library.load("delta")
    monkeypatch.setattr(loop_core, "engine_library_path", lambda lib, plant="plant_step", step="pfc_step": tmp_path / "libpfcloop_delta.so")
    monkeypatch.setattr(loop_core, "_CACHE", {})
    with pytest.raises(library.LibraryMissing, match=r"libpfcloop_delta.so not found: run `pfcgen build --robot delta`"):
        loop_core.engine_library(lib)


def test_an_engine_built_before_its_loop_core_changed_is_refused(tmp_path, monkeypatch):
    """A loop-core source newer than the robot's libpfcloop (its structs may have changed since):
    a one-line error that says to rebuild, not a run with stale structs."""
    if "delta" not in generated_robots():
        pytest.skip("delta not generated")
    from pfcgen.runtime.errors import LibraryMissing
    from pfcgen.runtime.library import load

    (tmp_path / "pfc_drive.h").write_text("/* changed after the build */\n")
    monkeypatch.setattr(loop_core, "C_DIR", tmp_path)
    monkeypatch.setattr(loop_core, "_CACHE", {})
    with pytest.raises(LibraryMissing, match=r"is older than pfc_drive\.h: rebuild with `pfcgen build --robot delta`"):
        loop_core.engine_library(load("delta"))
