"""`pfcgen embed`: the standalone C folder runs the same closed loop as the Python runtime, on the
host (gcc, clang), on aarch64 under qemu-aarch64 and on a Cortex-M7 under qemu-system-arm, and
is memcheck-clean. Timings are printed by the loop but never asserted here."""
from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import pytest

from pfcgen.runtime import embed
from pfcgen.runtime.simulate import Simulation

EXPERIMENT = "free-space"  # the whole 4.5 s run: rest, acceleration, the motion, rest


def need(*tools):
    for t in tools:
        if shutil.which(t) is None:
            pytest.skip(f"{t} not installed")


def make(folder, *targets, timeout=600, **var):
    need("make")
    cmd = ["make", "-C", str(folder), *targets, *(f"{k}={v}" for k, v in var.items())]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{' '.join(cmd)} failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


def close(a, b, rtol):
    """max over log columns of |a - b| / max(1, |b|)."""
    n = min(len(a["t"]), len(b["t"]))
    return max(float(np.max(np.abs(a[k][:n] - b[k][:n]) / np.maximum(1.0, np.abs(b[k][:n]))))
               for k in embed.LOG_COLUMNS) <= rtol


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    need("gcc", "make")
    out = tmp_path_factory.mktemp("embed")
    embed.embed(out, EXPERIMENT, verbose=False)
    make(out, "pfc_loop", CC="gcc")
    return out


@pytest.fixture(scope="module")
def host_log(folder):
    r = subprocess.run([str(folder / "pfc_loop"), "--fast", "-o", "log.csv"], cwd=folder, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return embed.read_log(folder / "log.csv")


@pytest.fixture(scope="module")
def python_log():
    return embed.python_log_columns(Simulation({}, EXPERIMENT, progress=False).run())


def test_embed_folder_is_standalone_c(folder):
    names = {p.name for p in folder.iterdir()}
    assert {"delta_functions.c", "delta_functions.h", "delta.h", "pfcgen.h", "robot.mk", "run_data.c", "run_data.h", "pfc_loop.c",
            "main.c", "Makefile"} <= names
    assert not [n for n in names if n.endswith((".py", ".npz", ".so"))]
    recipes = [ln for ln in (folder / "Makefile").read_text().splitlines() if ln.startswith("\t")]
    assert recipes and not [ln for ln in recipes if "python" in ln or ".py" in ln or "pfcgen " in ln]


def test_run_data_literals_are_exact(rng):
    vals = np.concatenate([rng.normal(size=200) * 10.0 ** rng.integers(-300, 300, 200), [0.0, -0.0, 5e-324, 0.1]])
    for v in vals:
        lit = embed.c_double(v)
        assert float.fromhex(lit) == v and np.signbit(float.fromhex(lit)) == np.signbit(v), (v, lit)


def test_c_loop_matches_python_runtime(host_log, python_log):
    assert len(host_log["t"]) == len(python_log["t"]) == 4500
    assert np.all(host_log["status"] == python_log["status"])
    assert close(host_log, python_log, 1e-9), embed.max_errors(host_log, python_log)
    # and the run did what it should: eta1 went from rest to rest at the end of the reference
    assert abs(host_log["eta1"][-1] - 0.31) < 1e-6


def test_periodic_loop_reproduces_fast_loop(folder, host_log):
    r = subprocess.run([str(folder / "pfc_loop"), "-n", "50", "-o", "periodic.csv"], cwd=folder,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    for key in ("control_step", "period_jitter", "wake_latency", "overruns"):
        assert key in r.stdout, r.stdout
    log = embed.read_log(folder / "periodic.csv")
    assert len(log["t"]) == 50
    assert all(np.array_equal(log[k], host_log[k][:50]) for k in embed.LOG_COLUMNS)


def test_cli_writes_folder_of_given_duration(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pfcgen.runtime.cli", "embed", str(tmp_path / "e"), "--duration", "0.25"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "#define PFC_RUN_STEPS 250\n" in (tmp_path / "e" / "run_data.h").read_text()


def test_clang_build_matches_gcc(folder, host_log, tmp_path):
    need("clang")
    other = tmp_path / "clang"
    shutil.copytree(folder, other, ignore=shutil.ignore_patterns("pfc_loop", "*.csv", "build"))
    make(other, "pfc_loop", CC="clang")
    subprocess.run([str(other / "pfc_loop"), "--fast", "-q", "-o", "log.csv"], cwd=other, check=True, timeout=120)
    assert close(embed.read_log(other / "log.csv"), host_log, 1e-12)


def test_memcheck_no_error_no_leak(folder):
    need("valgrind")
    r = make(folder, "valgrind", STEPS=200)
    assert "ERROR SUMMARY: 0 errors" in r.stderr
    assert "All heap blocks were freed -- no leaks are possible" in r.stderr


def test_aarch64_under_qemu_matches_x86_64(folder, host_log):
    need("aarch64-linux-gnu-gcc", "qemu-aarch64-static")
    make(folder, "run-aarch64")
    assert close(embed.read_log(folder / "log_aarch64.csv"), host_log, 1e-12)


def test_cortex_m7_builds_without_warnings(folder):
    need("arm-none-eabi-gcc")
    r = make(folder, "m7")  # -Werror: any compiler warning fails the build
    assert "warning" not in (r.stdout + r.stderr).lower(), r.stderr


def test_cortex_m7_under_qemu_matches_host(folder, host_log):
    need("arm-none-eabi-gcc", "qemu-system-arm")
    make(folder, "run-m7", timeout=300)
    log = embed.read_log(folder / "log_m7.txt")
    assert len(log["t"]) == 100
    assert close(log, host_log, 1e-12)


@pytest.mark.parametrize("target,tools", [("host", ("gcc",)), ("m7", ("arm-none-eabi-gcc", "arm-none-eabi-nm"))])
def test_step_stack_use_is_static_and_bounded(folder, target, tools):
    need(*tools)
    make(folder, f"build/{target}/delta_functions.o")
    r = embed.report(folder)[target]
    for fname in ("pfc_step", "plant_step"):
        v = r[fname]
        assert v["stack_static"], f"{target} {fname}: a dynamic frame on {v['stack_chain']}"
        assert 0 < v["stack_bytes"] < 8192, v  # fits a Cortex-M main stack with room to spare
        assert 0 < v["text_bytes"] < v["object_text_bytes"], v
