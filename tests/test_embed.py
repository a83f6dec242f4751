"""`pfcgen embed --robot ROBOT`: the standalone C folder runs the same closed loop as the Python
runtime (Simulation, for the DELTA and the UR5), on the host (gcc, clang), on aarch64
under qemu-aarch64 and on a Cortex-M7 under qemu-system-arm, and is memcheck-clean; its loop core
is the same file for every robot. Timings are printed by the loop but never asserted here."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from pfcgen.runtime.engine import C_DIR
from pfcgen.runtime.tools import embed
from pfcgen.runtime.library import generated_robots, meta
from pfcgen.runtime.sim.simulation import Simulation
from pfcgen.runtime.tools.cli import main as cli_main

# slow: each robot's folder is embedded and built with make, its whole run on the host, under
# qemu (aarch64, Cortex-M7) and memcheck
pytestmark = pytest.mark.slow

EXPERIMENT = "free-space"  # the whole run: rest, acceleration, the motion, rest (DELTA 4.5 s, UR5 5.5 s)
ROBOTS = ("delta", "ur5")
FINAL_ETA1 = {"delta": 0.31, "ur5": 0.40}  # the reference's end (runtime/sim/delta.py, arm.py)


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
    cols = [k for k in a if k not in ("k", "step_ns", "plant_ns", "wake_late_ns")]
    assert set(cols) <= set(b), set(cols) - set(b)
    return max(float(np.max(np.abs(a[k][:n] - b[k][:n]) / np.maximum(1.0, np.abs(b[k][:n])))) for k in cols) <= rtol


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    if request.param not in generated_robots():
        pytest.skip(f"robot {request.param} not generated (make generate ROBOTS=\"{' '.join(ROBOTS)}\")")
    return request.param


@pytest.fixture(scope="module")
def folder(tmp_path_factory, robot):
    need("gcc", "make")
    out = tmp_path_factory.mktemp(f"embed_{robot}")
    embed.embed(out, EXPERIMENT, verbose=False, robot=robot)
    make(out, "pfc_loop", CC="gcc")
    return out


@pytest.fixture(scope="module")
def host_log(folder):
    r = subprocess.run([str(folder / "pfc_loop"), "--fast", "-o", "log.csv"], cwd=folder, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return embed.read_log(folder / "log.csv")


@pytest.fixture(scope="module")
def python_log(robot):
    return embed.python_log_columns(Simulation({}, EXPERIMENT, progress=False, robot=robot).run())


def test_embed_folder_is_standalone_c(folder, robot):
    names = {p.name for p in folder.iterdir()}
    assert {f"{robot}_functions.c", f"{robot}_functions.h", f"{robot}.h", "pfcgen.h", "robot.mk", "run_data.c",
            "run_data.h", "pfc_loop.c", "main.c", "Makefile"} <= names
    assert not [n for n in names if n.endswith((".py", ".npz", ".so"))]
    recipes = [ln for ln in (folder / "Makefile").read_text().splitlines() if ln.startswith("\t")]
    assert recipes and not [ln for ln in recipes if "python" in ln or ".py" in ln or "pfcgen " in ln]


def test_run_data_literals_are_exact(rng):
    vals = np.concatenate([rng.normal(size=200) * 10.0 ** rng.integers(-300, 300, 200), [0.0, -0.0, 5e-324, 0.1]])
    for v in vals:
        lit = embed.c_double(v)
        assert float.fromhex(lit) == v and np.signbit(float.fromhex(lit)) == np.signbit(v), (v, lit)


def test_log_columns_are_sized_by_the_robot(host_log, robot):
    assert tuple(k for k in host_log if k not in ("k", "step_ns", "plant_ns", "wake_late_ns")) == \
        embed.robot_log_columns(robot)
    m = {"delta": 3, "ur5": 6}[robot]
    assert f"q{m - 1}" in host_log and f"q{m}" not in host_log and f"f_meas{m - 1}" in host_log
    assert ("rot_error" in host_log) == (robot == "ur5")


def test_c_loop_matches_python_runtime(host_log, python_log, robot):
    assert len(host_log["t"]) == len(python_log["t"]) == {"delta": 4500, "ur5": 5500}[robot]
    assert np.all(host_log["status"] == python_log["status"])
    assert close(host_log, python_log, 1e-9), embed.max_errors(host_log, python_log,
                                                               columns=embed.robot_log_columns(robot))
    # and the run did what it should: eta1 went from rest to rest at the end of the reference
    assert abs(host_log["eta1"][-1] - FINAL_ETA1[robot]) < 1e-6
    if robot == "ur5":  # started 10 degrees off, the orientation error has converged
        assert python_log["rot_error"][0] > np.radians(9.0) and host_log["rot_error"][-1] < 1e-6


def test_periodic_loop_reproduces_fast_loop(folder, host_log):
    r = subprocess.run([str(folder / "pfc_loop"), "-n", "50", "-o", "periodic.csv"], cwd=folder,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    for key in ("control_step", "period_jitter", "wake_latency", "overruns"):
        assert key in r.stdout, r.stdout
    log = embed.read_log(folder / "periodic.csv")
    assert len(log["t"]) == 50
    assert all(np.array_equal(log[k], host_log[k][:50]) for k in embed.robot_log_columns(_folder_robot(folder)))


def _folder_robot(folder):
    return re.search(r"ROBOT = (\w+)", (folder / "robot.mk").read_text()).group(1)


def test_cli_writes_folder_of_given_duration(tmp_path, robot):
    r = subprocess.run([sys.executable, "-m", "pfcgen.runtime.tools.cli", "embed", str(tmp_path / "e"), "--duration", "0.25",
                        "--robot", robot], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "#define PFC_RUN_STEPS 250\n" in (tmp_path / "e" / "run_data.h").read_text()
    assert (tmp_path / "e" / "robot.mk").read_text() == f"ROBOT = {robot}\nLOOP_DEFS = \nDRIVE = \n"
    assert not (tmp_path / "e" / "pfc_drive.c").exists()


def test_loop_core_is_the_same_for_every_robot_and_free_of_robot_literals():
    """pfc_loop.c/.h know no joint count, force size or plant signature: every size is a PFC_*
    macro or comes from the generated function, every argument is bound by its name."""
    for name in ("pfc_loop.c", "pfc_loop.h"):
        code = re.sub(r"/\*.*?\*/", "", (C_DIR / name).read_text(), flags=re.S)  # no comments
        for word in ("theta_c", r"path_\w+", "p_robot", "p_plant", "p_contact", "delta", "ur5", "DELTA", "UR5"):
            assert not re.search(rf"\b{word}\b", code), f"{name} names {word}"
        code = re.sub(r'"(?:[^"\\]|\\.)*"', '""', code)  # no strings
        code = "\n".join(ln for ln in code.splitlines() if not ln.lstrip().startswith("#define PFC_LOOP_E_"))
        literals = {int(v) for v in re.findall(r"(?<![\w.])(\d+)(?![\w.])", code)}
        assert literals <= {0, 1}, f"{name}: integer literals {sorted(literals - {0, 1})}"


def test_init_names_an_unbound_input(folder, tmp_path):
    """A constant input missing from the run data is an error naming it, not a silent zero."""
    other = tmp_path / "unbound"
    shutil.copytree(folder, other, ignore=shutil.ignore_patterns("pfc_loop", "*.csv", "build", "*.aarch64", "*.elf"))
    c = (other / "run_data.c").read_text()
    (other / "run_data.c").write_text(c.replace('{0, "p_ctrl", pfc_run_p_ctrl', '{0, "p_ctrl_renamed", pfc_run_p_ctrl'))
    make(other, "pfc_loop", CC="gcc")
    r = subprocess.run([str(other / "pfc_loop"), "--fast", "-q", "-n", "1", "-o", "x.csv"], cwd=other,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "pfc_loop_init failed (5) at p_ctrl" in r.stderr, r.stderr


def test_clang_build_matches_gcc(folder, host_log, tmp_path):
    need("clang")
    other = tmp_path / "clang"
    shutil.copytree(folder, other, ignore=shutil.ignore_patterns("pfc_loop", "*.csv", "build"))
    make(other, "pfc_loop", CC="clang")
    subprocess.run([str(other / "pfc_loop"), "--fast", "-q", "-o", "log.csv"], cwd=other, check=True, timeout=300)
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


def test_cortex_m7_counts_one_step(folder, robot):
    """`make count-m7`: the M7's instructions of one pfc_step under QEMU -icount (every robot, the
    arm's as the DELTA's); at least one per SX operation of the branch taken, status 0."""
    need("arm-none-eabi-gcc", "qemu-system-arm")
    make(folder, "count-m7", timeout=900)
    counts = embed.m7_instructions(folder)
    sx = meta(robot)["functions"]["pfc_step"]["sx_ops"]
    assert counts["pfc_step_instructions"] > sx and counts["pfc_reference_instructions"] > 0, counts
    assert "status 0" in (folder / "count_m7.txt").read_text()


@pytest.mark.parametrize("target,tools", [("host", ("gcc",)), ("m7", ("arm-none-eabi-gcc", "arm-none-eabi-nm"))])
def test_step_stack_use_is_static_and_bounded(folder, robot, target, tools):
    need(*tools)
    make(folder, f"build/{target}/{robot}_functions.o")
    r = embed.report(folder)[target]
    for fname in ("pfc_step", "plant_step"):
        v = r[fname]
        assert v["stack_bounded"], f"{target} {fname}: an unbounded frame on {v['stack_chain']}"
        # the DELTA's frames are all static; gcc gives the UR5's huge plant_step on x86-64 a frame
        # that adjusts the stack around calls, "dynamic,bounded": its size is still an upper bound
        assert v["stack_static"] or (robot, target, fname) == ("ur5", "host", "plant_step"), v
        assert 0 < v["stack_bytes"] < 8192, v  # fits a Cortex-M main stack with room to spare
        assert 0 < v["text_bytes"] < v["object_text_bytes"], v


# -- what the folder carries of a run's config -------------------------------------------------

REAL = "runtime/configs/delta_real_free_space"  # 1 um encoders, filtered velocity, one period of delay


@pytest.mark.parametrize("dc", ("", "_dc", "_vo"))
def test_encoders_drives_and_delay_compensation_run_as_in_simulate(tmp_path, dc):
    """The paper's experiment as measured (encoders, velocity filter, one period of delay,
    stiction, mass error), without and with the delay compensation, and with the step's velocity
    observer and a torque ripple: the folder steps pfc_drive.c and pfc_step (pfc_step_dc,
    pfc_step_vo) as the Python loop does, the same log to 1e-9."""
    import tomllib

    from pfcgen.runtime import CONFIGS

    need("gcc", "make")
    cfg = tomllib.loads((CONFIGS / f"delta_real_free_space{dc}.toml").read_text())
    if dc == "_vo":  # and a drive's torque ripple (cogging)
        cfg["actuator"] = {"tau_ripple": [1.0, 0.5, 0.0], "ripple_period": 0.005}
    out = tmp_path / "e"
    inp = embed.embed(out, EXPERIMENT, cfg, verbose=False, robot="delta")
    mk = (out / "robot.mk").read_text()
    assert ("PFC_LOOP_STEP_FN=pfc_step" + dc + " " in mk + " ") == bool(dc) and "DRIVE = pfc_drive.c pfc_drive.h" in mk
    make(out, "pfc_loop", CC="gcc")
    subprocess.run([str(out / "pfc_loop"), "--fast", "-q", "-o", "log.csv"], cwd=out, check=True, timeout=300)
    log = embed.read_log(out / "log.csv")
    py = embed.python_log_columns(inp["sim"].run())
    assert len(log["t"]) == len(py["t"]) == 4500 and np.all(log["status"] == py["status"])
    assert close(log, py, 1e-9), embed.max_errors(log, py, columns=embed.robot_log_columns("delta"))
    exact = embed.python_log_columns(Simulation({}, EXPERIMENT, progress=False, robot="delta").run())
    assert np.max(np.abs(log["tau0"] - exact["tau0"])) > 1e-3  # the drive is in the loop


def test_force_mode_runs_as_in_simulate(tmp_path):
    """`pfcgen embed --experiment polishing`: the DELTA pressing 5 N on its displaced, tilted plane
    (force mode in the generated step, the plane in the generated plant): the same log as
    `pfcgen simulate polishing` to 1e-9, the force reached."""
    need("gcc", "make")
    assert cli_main(["embed", str(tmp_path / "e"), "--experiment", "polishing"]) == 0
    out = tmp_path / "e"
    make(out, "pfc_loop", CC="gcc")
    subprocess.run([str(out / "pfc_loop"), "--fast", "-q", "-o", "log.csv"], cwd=out, check=True, timeout=300)
    log = embed.read_log(out / "log.csv")
    sim = Simulation({}, "polishing", progress=False, robot="delta").run()
    py = embed.python_log_columns(sim)
    assert len(log["t"]) == len(py["t"]) == 3900 and np.all(log["status"] == py["status"])
    assert close(log, py, 1e-9), embed.max_errors(log, py, columns=embed.robot_log_columns("delta"))
    assert abs(sim["f_n"][-1] - 5.0) < 0.05 and np.all(sim["f_n_ref"][-100:] == 5.0)


@pytest.mark.parametrize("robot_, cfg, named", [
    ("delta", {"plant": {"integrator": "fast"}}, "[plant] integrator"),
    ("delta", {"control": {"frame": "frenet"}}, "[control] frame"),
    ("ur5", {"robot": {"torque_interface": "without_gravity"}}, "[robot] torque_interface"),
    ("ur5", {"sensor": {"external": "joint_torques"}}, "[sensor] external"),
    ("ur5", {"plant": {"engine": "mujoco"}}, "[plant] engine"),
])
def test_a_config_the_folder_cannot_carry_is_refused_in_one_line(tmp_path, robot_, cfg, named):
    """Refused before anything is written, naming the key, instead of a folder that runs another loop."""
    from pfcgen.runtime.errors import PfcgenError

    if robot_ not in generated_robots():
        pytest.skip(f"robot {robot_} not generated")
    if cfg.get("plant", {}).get("engine") == "mujoco":
        pytest.importorskip("mujoco")
    with pytest.raises(PfcgenError) as e:
        embed.embed(tmp_path / "e", EXPERIMENT, cfg, verbose=False, robot=robot_)
    assert named in str(e.value) and "\n" not in str(e.value) and not (tmp_path / "e").exists()


def test_path_changes_are_refused_in_one_line(tmp_path):
    import tomllib

    from pfcgen.runtime import CONFIGS
    from pfcgen.runtime.errors import PfcgenError

    cfg = tomllib.loads((CONFIGS / "delta_path_swap.toml").read_text())
    with pytest.raises(PfcgenError, match=r"\[\[path.changes\]\]"):
        embed.embed(tmp_path / "e", EXPERIMENT, cfg, verbose=False, robot="delta")
