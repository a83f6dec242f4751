"""Smoke test of `pfcgen bench --quick --json`: it runs, prints JSON with every key the issue asks
for, and each implementation computes the same step as the native C. No timing assertions:
timings belong in the benchmark's output, not in tests."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

MODES = ("free_space", "compliance")
STATS = ("native_us", "runtime_us", "vm_us", "numpy_us")


@pytest.fixture(scope="module")
def bench():
    out = subprocess.run([sys.executable, "-m", "pfcgen.runtime.cli", "bench", "--quick", "--json"],
                         check=True, capture_output=True, text=True, timeout=120)
    return json.loads(out.stdout)


def test_bench_json_has_every_key_per_mode(bench):
    for mode in MODES:
        r = bench[mode]
        for key in STATS:
            s = r[key]
            assert set(s) == {"min", "median", "p99"}, (mode, key)
            assert 0 < s["min"] <= s["median"] <= s["p99"], (mode, key, s)
        assert r["sx_ops"] > 0
        assert r["sim_realtime_factor"] > 0
        assert r["callgrind_instructions"] is None or r["callgrind_instructions"] > r["sx_ops"]
    assert bench["build_s"] > 0
    assert {t["name"] for t in bench["targets"]} >= {"build_s", "free_space.native_median_us"}


def test_bench_modes_are_the_two_control_modes(bench):
    assert bench["compliance"]["state"]["f_meas"] != [0.0, 0.0, 0.0]  # compliance runs on a measured force
    assert bench["free_space"]["state"]["tau"] != bench["compliance"]["state"]["tau"]


def test_bench_implementations_agree_with_native(bench):
    for mode in MODES:
        d = bench[mode]["max_abs_diff_vs_native"]
        assert d["runtime"] < 1e-12  # the same generated C, the same inputs
        assert d["vm"] < 1e-9 and d.get("vm_buffer", 0.0) < 1e-9, (mode, d)
