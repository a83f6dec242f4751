"""Smoke test of `pfcgen bench --quick --json` (both bundled robots, side by side in one run): it
runs, prints JSON with every key the issue asks for, per robot, each implementation computes
the same step as the native C, and the repeatable counts meet their targets and the README's
numbers: callgrind's instructions per step and the SX operations. No timing assertions, not even
an ordering of two wall times: timings belong in the benchmark's output, not in tests (on a shared
machine one run's median is twice another's minutes apart)."""
from __future__ import annotations

import json
import subprocess
import sys

import re

import numpy as np
import pytest

from pfcgen.runtime.tools import bench as benchmod
from pfcgen.runtime.library import generated_robots

MODES = ("free_space", "compliance")
STATS = ("native_us", "runtime_us", "vm_us", "numpy_us")
ARM_STATS = ("native_us", "runtime_us", "vm_us", "vm_buffer_us", "numpy_us", "pinocchio_us")
STAT_KEYS = {"min", "median", "p99"}

# slow: the bench fixture runs `pfcgen bench` for both robots (callgrind, builds, simulations)
pytestmark = [pytest.mark.slow, pytest.mark.skipif(not {"delta", "ur5"} <= set(generated_robots()),
                                reason="needs the generated delta and ur5 (`make build`)")]


@pytest.fixture(scope="module")
def bench():
    # the ur5's clean generate + build alone takes up to a minute on a shared 2-core machine, and the
    # whole quick bench more than 15 minutes when other jobs load it: the timeout guards against a
    # hang only, it is no measure of speed
    out = subprocess.run([sys.executable, "-m", "pfcgen.runtime.tools.cli", "bench", "--quick", "--json"],
                         check=True, capture_output=True, text=True, timeout=3600)
    return json.loads(out.stdout)


@pytest.fixture(scope="module")
def delta(bench):
    return bench["robots"]["delta"]


@pytest.fixture(scope="module")
def ur5(bench):
    return bench["robots"]["ur5"]


def test_bench_runs_both_robots_in_one_run(bench):
    assert list(bench["robots"]) == ["delta", "ur5"]
    assert bench["command"] == "pfcgen bench --quick"
    names = {t["name"] for t in bench["targets"]}
    assert {"delta.build_s", "delta.free_space.native_median_us", "ur5.build_s",
            "ur5.compliance.runtime_median_us"} <= names


def test_bench_json_has_every_key_per_mode(delta):
    for mode in MODES:
        r = delta[mode]
        for key in STATS:
            s = r[key]
            assert set(s) == STAT_KEYS, (mode, key)
            assert 0 < s["min"] <= s["median"] <= s["p99"], (mode, key, s)
        assert r["sx_ops"] > 0
        assert r["sim_realtime_factor"] > 0
        assert r["callgrind_instructions"] is None or r["callgrind_instructions"] > r["sx_ops"]
    assert delta["build_s"] > 0
    assert {t["name"] for t in delta["targets"]} >= {"build_s", "free_space.native_median_us"}


def test_bench_modes_are_the_two_control_modes(delta):
    assert delta["compliance"]["state"]["f_meas"] != [0.0, 0.0, 0.0]  # compliance runs on a measured force
    assert delta["free_space"]["state"]["tau"] != delta["compliance"]["state"]["tau"]


def test_bench_implementations_agree_with_native(bench):
    for robot, r in bench["robots"].items():
        for mode in MODES:
            d = r[mode]["max_abs_diff_vs_native"]
            assert d["runtime"] < 1e-12, (robot, mode, d)  # the same generated C, the same inputs
            assert d["vm"] < 1e-9 and d.get("vm_buffer", 0.0) < 1e-9, (robot, mode, d)


def test_bench_arm_has_the_deltas_fields(delta, ur5):
    for key in ("free_space", "compliance", "build_s", "generate_s", "compile_s", "opt_levels", "targets"):
        assert key in ur5, key
    for mode in MODES:
        # the arm reports every field the DELTA does, plus Pinocchio's part of its numpy step
        assert set(delta[mode]) <= set(ur5[mode]) and "pinocchio_us" in ur5[mode], mode
    assert ur5["symbol"] == "ur5_pfc_step" and ur5["family"] == "urdf_arm" and (ur5["m"], ur5["m_r"]) == (6, 3)


def test_bench_arm_timings_are_plausible(ur5, delta):
    for mode in MODES:
        r = ur5[mode]
        for key in ARM_STATS:
            s = r[key]
            assert set(s) == STAT_KEYS and 0 < s["min"] <= s["median"] <= s["p99"], (mode, key, s)
        # one generated function, one count; the arm's step is the larger one (m = 6, rotation)
        # the branch each mode takes: compliance adds the impedance's ZOH
        assert r["sx_ops"] >= ur5["free_space"]["sx_ops"] > delta[mode]["sx_ops"]
        assert r["callgrind_instructions"] is None or r["callgrind_instructions"] > r["sx_ops"]
        assert r["sim_realtime_factor"] > 0
        assert r["sim"]["plant_step_sx_ops"] > 0
        assert np.isfinite(r["state"]["tau"]).all() and len(r["state"]["tau"]) == 6
    # the clean build's time is its two parts' sum (each rounded to 1 ms)
    assert ur5["generate_s"] > 0 and ur5["compile_s"] > 0
    assert ur5["build_s"] == pytest.approx(ur5["generate_s"] + ur5["compile_s"], abs=2e-3)


def test_bench_arm_numpy_step_is_the_same_step(ur5):
    for mode in MODES:
        r = ur5[mode]
        assert "numpy_note" not in r  # Pinocchio is a test dependency: installed here
        d = r["max_abs_diff_vs_native"]
        # tau ~ 10 N m through Pinocchio's RNEA/CRBA; eta1 by 12 against 8 Gauss points
        assert d["numpy_tau"] < 1e-9 and d["numpy_x_next"] < 1e-10, (mode, d)


def test_bench_arm_without_pinocchio_says_numpy_is_not_available(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pinocchio(name, *args, **kwargs):
        if name == "pinocchio":
            raise ModuleNotFoundError("No module named 'pinocchio'", name="pinocchio")
        return real_import(name, *args, **kwargs)
    monkeypatch.setattr(builtins, "__import__", no_pinocchio)
    assert benchmod.numpy_note("ur5").startswith("not available for urdf_arm")
    assert benchmod.numpy_note("delta") is None
    assert benchmod.numpy_step(None, [], [], 1, "ur5") is None


def test_bench_arm_modes_are_position_and_compliance_with_contact(ur5):
    fs, cp = ur5["free_space"]["state"], ur5["compliance"]["state"]
    assert len(fs["f_meas"]) == len(cp["f_meas"]) == 6  # a wrench at the flange
    assert fs["tau"] != cp["tau"]
    # both states on the path: the rotational error of a settled run is small (rad)
    assert 0 <= fs["rot_error"] < 0.3 and 0 <= cp["rot_error"] < 0.3


# The bench's one-run counts (`pfcgen bench --quick`, 100 calls per count, as this test runs it;
# 1,000 calls spread the first call's one-time cost, the lazy binding of the libm calls, over more
# calls: about 12 instructions less per call for the DELTA, 28 for the UR5). The step includes the
# path tables' finiteness guard (segment_ok, path_info in the input sum); the UR5's computes J-dot dq,
# J and the inverse dynamics by the recursions along the chain (codegen/robots/chain_dynamics.py).
README_INSTRUCTIONS = {"delta": {"free_space": 6322, "compliance": 6612},
                       "ur5": {"free_space": 14576, "compliance": 14962}}
README_SX_OPS = {"delta": {"free_space": 2798, "compliance": 2860}, "ur5": {"free_space": 6867, "compliance": 6983}}
DELTA_INSTRUCTION_TARGET = 8000  # issue 11, README: callgrind instructions per step <= 8,000


def test_bench_instruction_counts_meet_the_target_and_the_readme(bench):
    """Instruction counts repeat from run to run (no wall time in them): the DELTA's pfc_step
    within issue 11's 8,000 in both modes, and both robots within 3 % of the README's counts (the
    lazy binding above is 0.2 %; another gcc than the README's 12.2 may move them by a few %, a
    change of the generated step by more)."""
    for robot, modes in README_INSTRUCTIONS.items():
        r = bench["robots"][robot]
        for mode, readme in modes.items():
            n = r[mode]["callgrind_instructions"]
            if n is None:
                pytest.skip("valgrind is not installed (.ci/run installs it)")
            assert abs(n - readme) <= 0.03 * readme, (robot, mode, n, readme)
            if robot == "delta":
                assert n <= DELTA_INSTRUCTION_TARGET, (mode, n)
    t = {x["name"]: x for x in bench["targets"]}
    for mode in README_INSTRUCTIONS["delta"]:
        entry = t[f"delta.{mode}.callgrind_instructions"]
        assert entry["target"] == DELTA_INSTRUCTION_TARGET and entry["at_most"] and entry["met"], entry


def test_bench_sx_operation_counts_are_the_readmes(bench):
    """The SX operations of the branch each mode takes: a property of the generated expression graph
    (CasADi's count, no compiler, no machine in it). Within 2 % of the README's table: a change of the
    step's formulas moves them by more (issue 11's rounds: -7 % to -26 %), a CasADi release may move
    them a little."""
    for robot, modes in README_SX_OPS.items():
        for mode, readme in modes.items():
            n = bench["robots"][robot][mode]["sx_ops"]
            assert abs(n - readme) <= 0.02 * readme, (robot, mode, n, readme)


def test_bench_arm_targets_are_issue_8s(ur5):
    t = {x["name"]: x for x in ur5["targets"]}
    assert (t["free_space.native_median_us"]["target"], t["free_space.runtime_median_us"]["target"],
            t["build_s"]["target"]) == (3.0, 6.0, 60.0)
    assert all(x["at_most"] and x["met"] == (x["value"] <= x["target"]) for x in t.values())


def test_a_seven_joint_arm_is_held_to_its_own_targets():
    """A 7-joint arm's result (pfcgen bench --robot panda): native <= 3 us, <= 20,000 instructions,
    Controller.step <= 6 us, clean generate + build <= 90 s; a 6-joint arm's stay issue 8's."""
    mode = {"native_us": {"median": 2.5}, "runtime_us": {"median": 6.5}, "runtime_packed_us": {"median": 3.5},
            "callgrind_instructions": 19000.0, "vm_us": {"median": 1000.0}, "sim_realtime_factor": 7.0}
    result = {"family": "urdf_arm", "m": 7, "build_s": 80.0, "free_space": mode, "compliance": mode}
    t = {x["name"]: x for x in benchmod.targets(result)}
    assert (t["free_space.native_median_us"]["target"], t["compliance.callgrind_instructions"]["target"],
            t["free_space.runtime_median_us"]["target"], t["build_s"]["target"]) == (3.0, 20000, 6.0, 90.0)
    assert t["build_s"]["met"] and t["free_space.callgrind_instructions"]["met"]
    assert not t["free_space.runtime_median_us"]["met"] and t["free_space.runtime_median_us"]["missed_by"]
    six = {x["name"] for x in benchmod.targets({**result, "m": 6})}
    assert "free_space.callgrind_instructions" not in six and {"build_s", "free_space.native_median_us"} <= six


def test_bench_table_reports_both_robots(bench):
    text = benchmod.table(bench)
    assert "== delta: delta, m = 3" in text and "== ur5: urdf_arm, m = 6, m_r = 3, C symbol ur5_pfc_step ==" in text
    assert "numpy NumpyStep.step" in text and "numpy NumpyArmStep.step" in text
    # without Pinocchio the arm's row says so instead of a number
    r = bench["robots"]["ur5"]
    missing = {**r, **{m: {**r[m], "numpy_us": None, "numpy_note": "not available for urdf_arm: x",
                           "pinocchio_us": None} for m in MODES}}
    assert "numpy: not available for urdf_arm: x" in benchmod.table({**bench, "robots": {"ur5": missing}})
    assert "side by side (medians, us)" in text
    side = text.split("side by side (medians, us)")[1]
    for line in ("native C (-O2)", "runtime Controller.step", "callgrind instructions / step", "SX operations"):
        count = lambda t: len(re.findall(rf"^{re.escape(line)}(?!_packed)", t, re.M))
        assert count(text) == 3 and count(side) == 1, line  # a row per robot section and side by side
    # the DELTA's section is the single-robot table, unchanged
    alone = benchmod.table({**bench, "robots": {"delta": bench["robots"]["delta"]}})
    section = text.split("== delta:")[1].split("== ur5:")[0].split("\n", 1)[1].rstrip("\n")
    assert section == alone.split("\n", 1)[1].split("\n\nload average")[0]
    assert text.endswith(benchmod.load_line(bench)) and "at the end" in text


FAST_PLANT_CASES = ("free_space", "free_space_stiction", "compliance", "compliance_stiction")


def test_bench_fast_plant_rows(delta, ur5):
    """Issue 10 part 2: plant_step and plant_step_fast side by side over each whole run, with the
    fast plant's deviation from plant_step in both experiments, nominal and with stiction."""
    fp = delta["fast_plant"]
    assert "fast_plant" not in ur5  # the notch plant's rows: the arm's fast plant is in its engine rows
    assert list(fp["cases"]) == list(FAST_PLANT_CASES)
    assert fp["substeps"]["rk4"] == 10 and fp["substeps"]["fast"] < fp["substeps"]["rk4"]
    for key, r in fp["cases"].items():
        for s in ("plant_step_us", "plant_step_fast_us", "pfc_step_us", "pfc_reference_us"):
            st = r[s]
            assert 0 < st["min"] <= st["median"] <= st["p99"] and st["min"] <= st["mean"], (key, s, st)
            assert st["sets"] == (4500 if key.startswith("free_space") else 2000), (key, s)
        assert r["stiction"] == key.endswith("stiction")
        assert r["bound_m"] == (1e-5 if r["stiction"] else 1e-6)
        assert 0 < r["max_abs_dq_m"] <= r["bound_m"] and 0 < r["max_tcp_m"] <= r["bound_m"], key
        assert r["within_bound"]
        if r["plant_step_instructions"] is not None:  # valgrind: the fast plant is the cheaper one
            assert r["plant_step_fast_instructions"] < r["plant_step_instructions"] / 1.5, key
        assert (r["fine_share"] > 0.2) == r["stiction"], key
        total = r["pfc_reference_us"]["mean"] + r["pfc_step_us"]["mean"] + r["plant_step_fast_us"]["mean"]
        assert r["c_run_us_per_ms"] == pytest.approx(total)
        assert r["c_run_realtime_factor"] == pytest.approx(1000.0 / total)
        assert r["c_run_target"] == (200.0 if key.startswith("free_space") else 150.0)


def test_bench_table_has_the_fast_plant_rows(bench):
    text = benchmod.table(bench)
    assert text.count("A faster plant: plant_step (10 RK4 sub-steps) vs plant_step_fast") == 1
    section = text.split("A faster plant")[1].split("targets:")[0]
    for row in ("plant_step ", "plant_step_fast ", "  instructions rk4 / fast", "  periods in the stiff branch",
                "C run: ref + step + fast plant", "max |q_fast - q_rk4|, m", "max |y_fast - y_rk4| (TCP), m"):
        assert re.search(rf"^{re.escape(row)}", section, re.M), row
    assert len(re.findall(r"\bmet\b", section.split("bound, m")[1].split("\n")[0])) == 4

# -- the C engine (issue 10): the whole run's real-time factor, Python loop and C engine -----------

def test_bench_reports_the_c_engines_realtime_factor_per_robot_and_experiment(bench):
    for name in ("delta", "ur5"):
        e = bench["robots"][name]["engine"]
        assert set(e) == set(MODES), name
        engines = ("python", "c", "c_fast")  # both have a fast plant
        for mode in MODES:
            r = e[mode]
            assert set(engines) <= set(r), (name, mode)
            for engine in engines:
                w = r[engine]["wall_s"]
                assert set(w) == STAT_KEYS and 0 < w["min"] <= w["median"] <= w["p99"], (name, mode, engine)
                assert r[engine]["realtime_factor"] == pytest.approx(r["simulated_s"] / w["min"], rel=1e-2)
            assert r["speedup"] == pytest.approx(r["c"]["realtime_factor"] / r["python"]["realtime_factor"], rel=1e-2)
            assert r["max_abs_log_diff"] <= 1e-12, (name, mode)  # the two engines run the same loop
            assert bench["robots"][name][mode]["engine_realtime_factor"] == \
                {k: r[k]["realtime_factor"] for k in engines}
            if name == "delta":  # the issue's bound for the fast plant against RK4 at 0.1 ms
                assert 0 < r["fast_vs_rk4_max_abs_q"] < 1e-6, mode
            else:  # the arm's: at the tool, 1 um in free space, 10 um on the plate
                assert 0 < r["fast_vs_rk4_max_tool_m"] <= (1e-6 if mode == "free_space" else 1e-5), mode
            plant = bench["robots"][name][mode]["sim"]
            if plant.get("plant_step_callgrind_instructions") is not None:  # valgrind
                assert plant["plant_step_fast_callgrind_instructions"] < plant["plant_step_callgrind_instructions"]
    text = benchmod.table(bench)
    assert text.count("C engine (engine c, one call)") == 2 and text.count("Python loop (engine python)") == 2
    assert text.count("C engine, fast plant (integrator fast)") == 2
    side = text.split("side by side (medians, us)")[1]
    assert "whole run, engine c (x)" in side and "whole run, engine python (x)" in side


def test_engine_comparison_measures_both_engines_on_the_same_run():
    r = benchmod.engine_comparison("delta", repeats=1, experiments={"compliance": ("compliance", 1.0, 1.2)})
    assert list(r) == ["compliance"]
    c = r["compliance"]
    assert c["simulated_s"] == pytest.approx(2.0) and c["runs"] == 1 and c["max_abs_log_diff"] == 0.0
    assert c["c"]["realtime_factor"] > 0 and c["python"]["realtime_factor"] > 0
    # the DELTA has the fast plant: the C engine on it, within the issue's 1 um of the RK4 plant
    assert c["c_fast"]["realtime_factor"] > 0 and 0 < c["fast_vs_rk4_max_abs_q"] < 1e-6
    assert benchmod.engine_rows({"engine": {}}) == []


def test_sweep_throughput_rows_name_the_engine(monkeypatch):
    fake = {"study": "x/study_free_space_monte_carlo.toml", "runs": 20, "engine": "c",
            "runs_per_s": {"1": 1.5, "2": 2.5}, "wall_s": {"1": 13.3, "2": 8.0}}
    line = benchmod.sweep_line(fake)
    assert line == ("sweep throughput (20 runs of study_free_space_monte_carlo.toml, engine c): "
                    "1.50 runs/s with 1 worker, 2.50 runs/s with 2 workers")


def test_sweep_run_split_times_setup_and_run_per_engine():
    r = benchmod.sweep_run_split(runs=2)
    assert r["runs"] == 2 and len(r["load_avg"]) == 3
    for engine in ("c", "python"):
        assert r[engine]["setup_s"] > 0 and r[engine]["run_s"] > 0, r
