"""pfcgen sweep on real local Dask clusters (127.0.0.1 only): the same table with two workers as
with one, a killed worker loses no run and duplicates none, a restart skips done runs, bad studies
fail before any run, a run that raises or faults is a failed row. Workers append every run and
build to a trace file (PFCGEN_SWEEP_TRACE), which is how the runs executed are counted here.
"""
from __future__ import annotations

import collections
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from pfcgen.runtime import CONFIGS
from pfcgen.runtime.tools import cli
from pfcgen.runtime.tools import sweep
from pfcgen.runtime.library import generated_dir, generated_robots
from pfcgen.runtime.sim.summary import summary

DASK = str(Path(sys.executable).with_name("dask"))
# slow: real Dask clusters (scheduler and worker processes) and sweeps of up to 40 runs
pytestmark = [pytest.mark.slow, pytest.mark.skipif(not Path(DASK).exists(), reason="dask[distributed] is not installed")]

FREE_SPACE_SHORT = """
[study]
experiment = "free-space"
metrics = ["max_abs_xi_after_settle", "eta1_final_error"]
[base.simulation]
duration = {duration}
[[axis]]
key = "plant.stiction"
values = [false, true]
[[axis]]
key = "plant.mass_error"
distribution = "uniform"
low = -0.3
high = 0.3
samples = {samples}
seed = 7
"""


# Waits here are for events (a file appearing, a line in the trace, a process's exit, the scheduler's
# state), each with a generous timeout that only a hang reaches: nothing assumes a speed of the
# machine (a shared 2-core machine under load is many times slower than a quiet one). The sweeps'
# connection to the scheduler gets the same timeout (its default, 5 s, is for a user's typo, not
# for a loaded machine).
TIMEOUT = 1800.0  # s: a run may include the workers building the library, minutes on a loaded machine


def wait_for(condition, what: str, timeout: float = TIMEOUT, poll: float = 0.02):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out after {timeout:g} s waiting for {what}"
        time.sleep(poll)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """`dask scheduler` and N `dask worker` processes (no nanny: a killed worker stays dead)."""

    def __init__(self, tmp: Path, n: int, generated: Path | None = None):
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.trace = tmp / "trace.txt"
        self.trace.touch()
        env = {**os.environ, sweep.TRACE_ENV: str(self.trace)}
        if generated is not None:
            env["PFCGEN_GENERATED"] = str(generated)
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
        self.scheduler = subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                                           "--no-dashboard"], env=env, **quiet)
        self.workers = [subprocess.Popen([DASK, "worker", self.address, "--nthreads", "1", "--no-nanny",
                                          "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}"], env=env, **quiet)
                        for i in range(n)]
        from dask.distributed import Client

        deadline = time.monotonic() + TIMEOUT
        while True:
            try:
                with Client(self.address, timeout=2) as c:
                    c.wait_for_workers(n, timeout=max(1.0, deadline - time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline:
                    self.close()
                    raise

    def _lines(self, kind: str) -> list[tuple[str, int]]:
        out = []
        for line in self.trace.read_text().splitlines():
            parts = line.split()
            if parts[0] == kind:
                out.append((parts[1], int(parts[2])))
        return out

    def runs(self) -> list[tuple[str, int]]:
        """(hash, pid) of every run started so far."""
        return self._lines("run")

    def ended(self) -> list[tuple[str, int]]:
        """(hash, pid) of every run that has ended (run_one returned its row)."""
        return self._lines("done")

    def in_flight(self, pid: int | None = None) -> list[str]:
        """The runs started and not ended (on the worker `pid`, or on any)."""
        ended = collections.Counter(self.ended())
        out = []
        for h, p in self.runs():
            if pid is not None and p != pid:
                continue
            if ended[(h, p)]:
                ended[(h, p)] -= 1
            else:
                out.append(h)
        return out

    def scheduler_tasks(self) -> int:
        """Tasks the scheduler knows of (0 once no client holds any)."""
        from dask.distributed import Client

        with Client(self.address, timeout=TIMEOUT) as c:
            return c.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))

    def builds(self) -> list[str]:
        return [line for line in self.trace.read_text().splitlines() if line.startswith("build")]

    def close(self):
        for p in [*self.workers, self.scheduler]:
            if p.poll() is None:
                p.terminate()
        for p in [*self.workers, self.scheduler]:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """Two workers whose generated folder starts empty: they must generate and build it themselves."""
    tmp = tmp_path_factory.mktemp("cluster")
    c = Cluster(tmp, 2, generated=tmp / "generated")
    yield c
    c.close()


def _study(tmp: Path, text: str, name: str = "study.toml") -> sweep.Study:
    f = tmp / name
    f.write_text(text)
    return sweep.load_study(f)


def _deterministic(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=["seconds"]).reset_index(drop=True)


def test_two_workers_give_the_table_of_one_and_build_the_library_once(cluster, tmp_path):
    study = _study(tmp_path, FREE_SPACE_SHORT.format(duration=0.6, samples=4))
    two = sweep.sweep(study, tmp_path / "two", scheduler=cluster.address, timeout=TIMEOUT, progress=False)
    assert two["workers"] == 2 and two["executed"] == 8 and two["failed"] == 0
    # the workers' generated folder was empty: exactly one of the two built it, under the file lock
    assert len(cluster.builds()) == 1, cluster.builds()
    assert (cluster.trace.parent / "generated" / "delta" / "libpfcgen_delta.so").exists()
    one = sweep.sweep(study, tmp_path / "one", workers=1, progress=False)
    assert one["workers"] == 1 and one["executed"] == 8
    a, b = pd.read_parquet(two["table"]), pd.read_parquet(one["table"])
    assert len(a) == 8 and a["hash"].is_unique and list(a["run"]) == list(range(8))
    pd.testing.assert_frame_equal(_deterministic(a), _deterministic(b), check_exact=True)
    # the CSV holds the same table
    c = pd.read_csv(two["csv"])
    assert list(c["hash"]) == list(a["hash"])
    assert (c["max_abs_xi_after_settle"] - a["max_abs_xi_after_settle"]).abs().max() <= 1e-15
    # stiction raises the tracking error by orders of magnitude: the metric is a real number per run
    xi = a.groupby("plant.stiction")["max_abs_xi_after_settle"].median()
    assert xi[True] > 10 * xi[False]
    from pfcgen.runtime.tools import sweep_plots

    files = sweep_plots.figures(study, a, tmp_path / "fig")
    assert [f.name for f in files] == ["histograms.png", "scatter.png"] and all(f.stat().st_size > 5000 for f in files)


def test_a_run_that_raises_or_faults_is_a_failed_row_and_the_sweep_goes_on(cluster, tmp_path):
    study = _study(tmp_path, """
[study]
experiment = "free-space"
[base.simulation]
duration = 0.4
[[axis]]
key = "reference.end"
values = [0.2, 5.0]          # 5 m is beyond the 0.33 m path: Simulation raises
[[axis]]
key = "control.alpha_max"
values = [0.9, 0.05]         # alpha >= 0.05 at the 14 mm start offset: a controller fault
""")
    res = sweep.sweep(study, tmp_path / "out", scheduler=cluster.address, timeout=TIMEOUT, progress=False)
    df = pd.read_parquet(res["table"]).set_index(["reference.end", "control.alpha_max"])
    assert res["executed"] == 4 and res["failed"] == 3 and len(df) == 4
    ok = df.loc[(0.2, 0.9)]
    assert ok["status"] == "ok" and ok["reason"] == "" and math.isnan(ok["first_fault_time"])
    fault = df.loc[(0.2, 0.05)]
    assert fault["status"] == "failed" and fault["reason"].startswith("controller fault at t = ")
    assert "OUTSIDE_NEIGHBOURHOOD" in fault["reason"] and 0 <= fault["first_fault_time"] < 0.4
    assert fault["status_bits"] & (1 << 3)
    for alpha in (0.9, 0.05):
        raised = df.loc[(5.0, alpha)]
        assert raised["status"] == "failed" and "outside the open path" in raised["reason"]
        assert math.isnan(raised["max_abs_tau"])


def test_a_restarted_sweep_skips_the_runs_in_its_table(cluster, tmp_path):
    text = FREE_SPACE_SHORT.format(duration=4.5, samples=20)  # 40 runs of ~0.2 s on two workers
    f = tmp_path / "study.toml"
    f.write_text(text)
    study = sweep.load_study(f)
    hashes = {r.hash for r in study.runs}
    out = tmp_path / "out"
    # a sweep stopped hard (its client killed) once some results are in the journal
    proc = subprocess.Popen([sys.executable, "-m", "pfcgen.runtime.tools.cli", "sweep", str(f), "--out", str(out),
                             "--scheduler", cluster.address, "--timeout", str(TIMEOUT), "--no-figures", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    def part_written():
        assert proc.poll() is None, f"the sweep ended before its first journal part: {proc.stderr.read()[-2000:]}"
        return bool(list((out / "runs").glob("part-*.parquet")))

    wait_for(part_written, "the first journal part")
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=TIMEOUT) == -signal.SIGKILL
    # the tasks the dead client left: the scheduler forgets them (no new run starts), and the ones
    # already running end on their workers (a running task is not interrupted); wait for both
    wait_for(lambda: cluster.scheduler_tasks() == 0, "the scheduler to drop the dead client's tasks", poll=0.2)
    wait_for(lambda: not cluster.in_flight(), "the dead client's runs in flight to end")
    journal = pd.concat([pd.read_parquet(p) for p in (out / "runs").glob("part-*.parquet")])
    assert 0 < len(journal) < 40, len(journal)
    before = len(cluster.runs())
    res = sweep.sweep(study, out, scheduler=cluster.address, timeout=TIMEOUT, progress=False)
    restarted = cluster.runs()[before:]
    assert res["skipped"] == len(journal) and res["executed"] == 40 - len(journal)
    assert len(restarted) == res["executed"] and {h for h, _ in restarted} == hashes - set(journal["hash"])
    table = pd.read_parquet(res["table"])
    assert len(table) == 40 and table["hash"].is_unique and set(table["hash"]) == hashes
    # once more: nothing left to run; a new axis value runs only its own 20 runs
    before = len(cluster.runs())
    assert sweep.sweep(study, out, scheduler=cluster.address, timeout=TIMEOUT, progress=False)["executed"] == 0
    assert len(cluster.runs()) == before
    f.write_text(text.replace("values = [false, true]", "values = [false, true]\nlabel = \"stiction\"")
                 .replace("duration = 4.5", "duration = 4.5\n[base.plant]\nmass_error = 0.0"))
    assert sweep.sweep(sweep.load_study(f), out, scheduler=cluster.address, timeout=TIMEOUT, progress=False)["executed"] == 0


def test_a_worker_killed_mid_sweep_has_its_runs_redone_elsewhere(tmp_path):
    c = Cluster(tmp_path, 2)
    try:
        study = _study(tmp_path, FREE_SPACE_SHORT.format(duration=4.5, samples=10))  # 20 runs of ~0.2 s
        result = {}
        th = threading.Thread(target=lambda: result.update(
            sweep.sweep(study, tmp_path / "out", scheduler=c.address, timeout=TIMEOUT, progress=False)))
        th.start()
        victim = c.workers[1]

        def started(n):
            assert th.is_alive(), "the sweep ended before the worker's run"
            return sum(pid == victim.pid for _, pid in c.runs()) >= n

        wait_for(lambda: started(2), "the worker's second run")
        # stopped (SIGSTOP), the worker's trace is what it has done: a run started and not ended is
        # one it is in the middle of. Between two runs, let it go on to its next one.
        while True:
            victim.send_signal(signal.SIGSTOP)
            killed = c.in_flight(victim.pid)
            if killed:
                break
            n = sum(pid == victim.pid for _, pid in c.runs())
            victim.send_signal(signal.SIGCONT)
            wait_for(lambda: started(n + 1), "the worker's next run")
        victim.send_signal(signal.SIGKILL)
        assert victim.wait(timeout=TIMEOUT) == -signal.SIGKILL
        assert len(killed) == 1, killed  # one thread: one run at a time
        killed_in = killed[0]
        th.join(timeout=TIMEOUT)
        assert not th.is_alive()
        table = pd.read_parquet(result["table"])
        assert len(table) == 20 and table["hash"].is_unique
        assert set(table["hash"]) == {r.hash for r in study.runs}
        assert (table["status"] == "ok").all(), table.loc[table["status"] != "ok", ["hash", "reason"]].to_dict("records")
        # the run the worker died in was started again on the other worker
        pids = collections.defaultdict(set)
        for h, pid in c.runs():
            pids[h].add(pid)
        assert pids[killed_in] - {victim.pid}, f"{killed_in} was not redone"
    finally:
        c.close()


def _fails(tmp_path, capsys, text: str, *extra: str) -> str:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    code = cli.main(["sweep", str(f), "--out", str(tmp_path / "out"), "--no-figures", *extra])
    err = capsys.readouterr().err
    assert code == 1, err
    assert err.startswith("pfcgen: error: ") and err.count("\n") == 1, err
    assert not (tmp_path / "out" / "results.parquet").exists()  # nothing ran
    return err


GOOD_AXIS = '[[axis]]\nkey = "plant.mass_error"\nvalues = [0.0, 0.1]\n'


@pytest.mark.parametrize("text, message", [
    ('[study]\nexperiment = "free-space"\n[[axis]]\nkey = "plant.masserror"\nvalues = [0.1]\n',
     "unknown key 'masserror' in [plant]"),
    ('[study]\nexperiment = "free-space"\n[[axis]]\nkey = "robots.mass"\nvalues = [0.1]\n', "unknown section [robots]"),
    ('[study]\nexperiment = "free-space"\n[[axis]]\nkey = "plant.mass_error"\nvalues = []\n',
     "values must be a non-empty list"),
    ('[study]\nexperiment = "free-space"\n[[axis]]\nkey = "plant.mass_error"\nlinspace = [0, 1, 0]\n',
     "linspace has no values"),
    ('[study]\nexperiment = "free-space"\n[[axis]]\nkey = "plant.stiction"\nvalues = [false, 1]\n',
     "[plant] stiction = 1 must be true or false"),
    ('[study]\nexperiment = "compliance"\n[[axis]]\nkey = "workpiece.displacement[1]"\nvalues = [0.0, "x"]\n',
     "[workpiece] displacement = [-0.0025, 'x', 0.0] must be a list of 3 finite numbers"),
    ('[study]\nexperiment = "free-space"\n[[axis]]\nkey = "impedance.k[1]"\nvalues = [100.0]\n',
     "no list [impedance] k to index into"),
    ('[study]\nexperiment = "free-space"\n[[axis]]\nkey = "initial.offset[3]"\nvalues = [0.0]\n',
     "index 3 is outside [initial] offset"),
    ('[study]\nexperiment = "free-space"\nmetrics = ["peak_force"]\n' + GOOD_AXIS, "unknown metric 'peak_force'"),
    ('[study]\nexperiment = "free space"\n' + GOOD_AXIS, "experiment = 'free space' must be one of"),
    ('[study]\nexperiment = "free-space"\n', "a study needs at least one [[axis]]"),
    ('[study]\nexperiment = "free-space"\n[[axis]]\nkey = "plant.mass_error"\ndistribution = "uniform"\n'
     'low = 0.0\nhigh = 0.1\nsamples = 3\n[[axis]]\nkey = "sensor.noise"\ndistribution = "uniform"\n'
     'low = 0.0\nhigh = 0.1\nsamples = 4\n', "the random axes must share one samples = N"),
    ('[study]\nexperiment = "free-space"\n[[axis]]\nkey = "plant.mass_error"\ndistribution = "lognormal"\n'
     'samples = 3\n', "distribution = 'lognormal' must be one of"),
    ('[study]\nexperiment = "free-space"\n[[axis]]\nkey = "sensor.noise"\ndistribution = "normal"\nmean = 0.1\n'
     'std = 0.1\nsamples = 50\n', "[sensor] noise = -"),  # a negative draw: the schema refuses it
    ('[study]\nexperiment = "free-space"\n[base.plant]\nfriction = 1.0\n' + GOOD_AXIS, "unknown key 'friction'"),
    ('[study]\nexperiment = "free-space"\nrobot = "nosuchbot"\n' + GOOD_AXIS, "[study] robot = 'nosuchbot'"),
    ('[study]\nexperiment = "free-space"\nrobot = 5\n' + GOOD_AXIS, "[study] robot must be a robot name"),
])
def test_bad_studies_fail_before_any_run_with_one_line(tmp_path, capsys, text, message):
    assert message in _fails(tmp_path, capsys, text)


def test_an_unreachable_scheduler_fails_fast(tmp_path, capsys):
    t0 = time.monotonic()
    err = _fails(tmp_path, capsys, '[study]\nexperiment = "free-space"\n' + GOOD_AXIS,
                 "--scheduler", f"tcp://127.0.0.1:{_free_port()}", "--timeout", "1")
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:" in err
    assert " within 1 s " in err, err  # the --timeout given is the one the connection used
    # a guard against a hang only (Dask's own connect timeout is 30 s), not a measure of speed
    assert time.monotonic() - t0 < 120


def test_usage_errors_exit_2(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[study]\nexperiment = "free-space"\n' + GOOD_AXIS)
    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", str(f), "--out", str(tmp_path / "o"), "--workers", "0"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", str(f)])  # --out is required
    assert e.value.code == 2


def test_design_grid_times_shared_samples_and_stable_hashes(tmp_path):
    study = _study(tmp_path, """
[study]
experiment = "compliance"
[base.impedance]
k = [3000.0, 500.0, 500.0]
[[axis]]
key = "impedance.k[1,2]"
values = [250.0, 1000.0]
[[axis]]
key = "workpiece.displacement[0]"
linspace = [-0.008, 0.008, 3]
[[axis]]
key = "plant.mass_error"
distribution = "normal"
mean = 0.0
std = 0.1
low = -0.15
high = 0.15
samples = 5
[[axis]]
key = "sensor.seed"
distribution = "integers"
low = 0
high = 9
samples = 5
""")
    assert len(study.runs) == 2 * 3 * 5
    first = study.runs[0]
    assert first.cfg["impedance"]["k"] == [3000.0, 250.0, 250.0]
    assert first.cfg["workpiece"]["displacement"] == [-0.008, 0.0055, 0.0]
    # every grid point runs the same draws (common random numbers), sample s of every random axis
    draws = collections.defaultdict(set)
    for r in study.runs:
        draws[r.sample].add((r.inputs["plant.mass_error"], r.inputs["sensor.seed"]))
    assert all(len(v) == 1 for v in draws.values()) and len(draws) == 5
    me = [next(iter(v))[0] for v in draws.values()]
    assert all(-0.15 <= x <= 0.15 for x in me) and len(set(me)) == 5
    assert all(isinstance(next(iter(v))[1], int) for v in draws.values())
    # the hash is of the full merged config, whatever the order of its keys
    cfg = json.loads(json.dumps(first.cfg))
    shuffled = {k: dict(reversed(list(v.items()))) for k, v in reversed(list(cfg.items()))}
    assert sweep.run_hash("compliance", shuffled) == first.hash
    cfg["plant"]["mass_error"] += 1e-12
    assert sweep.run_hash("compliance", cfg) != first.hash
    assert sweep.load_study(tmp_path / "study.toml").runs[7].hash == study.runs[7].hash  # same seed: same runs


def test_shipped_studies_load_with_their_sizes():
    configs = CONFIGS
    notch = sweep.load_study(configs / "study_notch_displacement.toml")
    assert len(notch.runs) == 9 * 9 * 3 and notch.experiment == "compliance"
    xs = sorted({r.cfg["workpiece"]["displacement"][0] for r in notch.runs})
    assert xs[0] == pytest.approx(-0.008) and xs[-1] == pytest.approx(0.008) and len(xs) == 9
    mc = sweep.load_study(configs / "study_free_space_monte_carlo.toml")
    assert len(mc.runs) >= 500 and mc.experiment == "free-space"
    me = [r.cfg["plant"]["mass_error"] for r in mc.runs]
    assert -0.3 <= min(me) < -0.25 and 0.25 < max(me) <= 0.3
    assert generated_dir().exists()


def test_figures_for_one_two_and_three_grid_axes(tmp_path):
    from pfcgen.runtime.tools import sweep_plots

    axes = ['[[axis]]\nkey = "workpiece.displacement[0]"\nlinspace = [-0.004, 0.004, 3]\nscale = 1000.0\n',
            '[[axis]]\nkey = "workpiece.displacement[1]"\nvalues = [0.002, -0.002]\n',
            '[[axis]]\nkey = "impedance.k[1,2]"\nvalues = [250.0, 1000.0]\n']
    expected = {1: ["over_axis.png"], 2: ["heatmap_peak_contact_force.png"], 3: ["heatmap_peak_contact_force.png"]}
    for n in (1, 2, 3):
        study = _study(tmp_path, '[study]\nexperiment = "compliance"\nmetrics = ["peak_contact_force"]\n'
                       '[base.impedance]\nk = [3000.0, 500.0, 500.0]\n' + "".join(axes[:n]), f"s{n}.toml")
        rows = [{"run": r.index, "sample": r.sample, **r.inputs, "hash": r.hash, "peak_contact_force": float(r.index),
                 "status": "failed" if r.index == 1 else "ok"} for r in study.runs]
        files = sweep_plots.figures(study, pd.DataFrame(rows), tmp_path / f"fig{n}")
        assert [f.name for f in files] == expected[n] and all(f.stat().st_size > 5000 for f in files)


@pytest.mark.skipif("ur5" not in generated_robots(), reason="ur5 not generated")
def test_a_study_of_an_arm_runs_its_experiment_with_its_metrics(tmp_path):
    """[study] robot = "ur5": the arm's experiment defaults are the base, its rows carry the
    orientation's metrics, and its hashes differ from the same config's for the DELTA."""
    text = ('[study]\nexperiment = "free-space"\nrobot = "ur5"\n'
            'metrics = ["max_rot_error_after_settle_deg"]\n[base.simulation]\nduration = 0.6\n'
            '[[axis]]\nkey = "plant.mass_error"\nvalues = [0.0, 0.2]\n')
    study = _study(tmp_path, text)
    assert study.robot == "ur5" and study.base["path"]["orientations"]  # the arm's poses
    assert all(r.hash != sweep.run_hash(study.experiment, r.cfg) for r in study.runs)
    res = sweep.sweep(study, tmp_path / "out", workers=1, progress=False)
    assert res["robot"] == "ur5" and res["executed"] == 2 and res["failed"] == 0
    df = pd.read_parquet(res["table"])
    rot = df["max_rot_error_after_settle_deg"]
    assert rot.notna().all() and (rot < 1.0).all()  # from the 9.7 deg start, settled after 0.5 s
    assert df["initial_rot_error_deg"].gt(5.0).all()
    # the same runs through the Python API
    log = sweep.simulate("free-space", study.runs[1].cfg, "ur5")
    assert abs(summary(log)["max_rot_error_after_settle_deg"] - rot.iloc[1]) <= 1e-12


# -- the client killed, the folder full or read-only ----------------------------------------------

def _client(f: Path, out: Path, cluster, trace: Path, **popen):
    env = {**os.environ, sweep.TRACE_ENV: str(trace)}
    return subprocess.Popen([sys.executable, "-m", "pfcgen.runtime.tools.cli", "sweep", str(f), "--out", str(out),
                             "--scheduler", cluster.address, "--timeout", str(TIMEOUT), "--no-figures", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, **popen)


def _after_a_dead_client(cluster):
    """The scheduler has dropped a killed client's tasks and the runs it left in flight have ended."""
    wait_for(lambda: cluster.scheduler_tasks() == 0, "the scheduler to drop the dead client's tasks", poll=0.2)
    wait_for(lambda: not cluster.in_flight(), "the dead client's runs in flight to end")


def test_a_client_killed_again_and_again_ends_with_the_uninterrupted_table(cluster, tmp_path):
    """SIGKILL at random moments (seeded): while runs are in flight, and as the client starts
    writing a journal part or the table (its trace line `journal NAME` comes just before the
    write). After each kill the sweep is started again; at the end every run is in the table
    exactly once, with the numbers of an uninterrupted sweep of the same study (bit for bit:
    the same simulations in the same run of the tests), and no temporary file is left."""
    import numpy as np

    rng = np.random.default_rng(21)
    f = tmp_path / "study.toml"
    f.write_text(FREE_SPACE_SHORT.format(duration=4.5, samples=12))  # 24 runs of ~0.2 s on two workers
    study = sweep.load_study(f)
    reference = sweep.sweep(study, tmp_path / "reference", scheduler=cluster.address, timeout=TIMEOUT, progress=False)
    out, trace = tmp_path / "out", tmp_path / "client_trace.txt"
    kills = []
    for attempt in range(4):
        trace.write_text("")
        proc = _client(f, out, cluster, trace)
        if attempt % 2:  # as it writes: at the k-th journal write of this client
            k = int(rng.integers(1, 3))
            wait_for(lambda: proc.poll() is not None or trace.read_text().count("journal ") >= k, "a journal write",
                     poll=0.001)
        else:  # at a random moment after its first result is journalled
            wait_for(lambda: proc.poll() is not None or "journal " in trace.read_text(), "a first journal write")
            time.sleep(float(rng.uniform(0.0, 1.5)))
        if proc.poll() is not None:  # it finished first: nothing left to interrupt
            break
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=TIMEOUT) == -signal.SIGKILL
        kills.append(trace.read_text().count("journal "))
        _after_a_dead_client(cluster)
    assert len(kills) >= 2, kills  # at least two kills landed before the sweep was done
    res = sweep.sweep(study, out, scheduler=cluster.address, timeout=TIMEOUT, progress=False)
    table, ref = pd.read_parquet(res["table"]), pd.read_parquet(reference["table"])
    assert len(table) == len(study.runs) and table["hash"].is_unique
    pd.testing.assert_frame_equal(_deterministic(table), _deterministic(ref))
    assert not list((out / "runs").glob(".*.tmp")) and not list(out.glob(".*.tmp"))


def test_a_write_cut_by_a_kill_and_a_compaction_cut_in_half_leave_every_run_once(tmp_path):
    """The two states a kill can leave in the journal, laid out as the writer leaves them: a
    temporary file of a dead process (never renamed; removed, never read) and a compaction cut
    between writing the merged part and removing the old ones (the same rows in two parts: the
    later part wins, each run once)."""
    study = _study(tmp_path, FREE_SPACE_SHORT.format(duration=4.5, samples=2))
    runs = tmp_path / "out" / "runs"
    runs.mkdir(parents=True)
    rows = [{"hash": r.hash, "max_abs_xi_after_settle": float(i), "eta1_final_error": 0.0, "status": "ok",
             "reason": "", "seconds": 0.1} for i, r in enumerate(study.runs)]
    pd.DataFrame(rows[:3]).to_parquet(runs / "part-1-1.parquet", index=False)
    pd.DataFrame(rows).to_parquet(runs / "part-2-1.parquet", index=False)  # the merged part, written first
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a pid that no longer runs
    torn = runs / f".part-3-{dead.pid}.parquet.{dead.pid}.tmp"
    torn.write_bytes(b"PAR1\x00half a parquet file")
    # and the table that client was writing when it was killed
    torn_table = [tmp_path / "out" / f".results.{ext}.{dead.pid}.tmp" for ext in ("parquet", "csv")]
    for t in torn_table:
        t.write_bytes(b"half a table")
    table = sweep.Table(tmp_path / "out", study)
    assert not torn.exists() and not any(t.exists() for t in torn_table)
    df = table.frame()
    assert len(df) == len(study.runs) == 4 and df["hash"].is_unique
    assert list(df["max_abs_xi_after_settle"]) == [0.0, 1.0, 2.0, 3.0]
    live = runs / f".part-4-1.parquet.{os.getpid()}.tmp"  # a write in progress of a live process: kept
    live_table = tmp_path / "out" / f".results.parquet.{os.getpid()}.tmp"
    live.write_bytes(b"")
    live_table.write_bytes(b"")
    sweep.Table(tmp_path / "out", study)
    assert live.exists() and live_table.exists()


def _limit_file_size(limit: int):
    def preexec():
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return preexec


def test_a_full_folder_is_one_line_and_the_journal_is_kept(cluster, tmp_path):
    """No room for the next journal part (a file-size limit on the client process: its writes fail
    with EFBIG as on a full disk with ENOSPC): exit 1, one line naming the file, no traceback; the
    journal and table written before are unchanged, no temporary file is left, and the sweep
    completes once there is room."""
    f = tmp_path / "study.toml"
    text = FREE_SPACE_SHORT.format(duration=4.5, samples=2)
    f.write_text(text)
    out = tmp_path / "out"
    sweep.sweep(sweep.load_study(f), out, scheduler=cluster.address, timeout=TIMEOUT, progress=False)
    before = {p.name: p.read_bytes() for p in [*(out / "runs").iterdir(), *out.glob("results.*")]}
    f.write_text(text.replace("samples = 2", "samples = 4"))  # 4 runs more to journal
    proc = _client(f, out, cluster, tmp_path / "trace.txt", preexec_fn=_limit_file_size(64))
    _, err = proc.communicate(timeout=TIMEOUT)
    err = err.decode()
    assert proc.returncode == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("pfcgen: error: cannot write ") and "File too large" in lines[0], lines[0]
    after = {p.name: p.read_bytes() for p in [*(out / "runs").iterdir(), *out.glob("results.*")]}
    assert after == before
    _after_a_dead_client(cluster)
    res = sweep.sweep(sweep.load_study(f), out, scheduler=cluster.address, timeout=TIMEOUT, progress=False)
    assert res["skipped"] == 4 and res["executed"] == 4 and len(pd.read_parquet(res["table"])) == 8


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder (the full-folder test covers "
                                              "the same path)")
def test_a_read_only_folder_is_one_line_and_the_journal_is_kept(tmp_path):
    study = _study(tmp_path, FREE_SPACE_SHORT.format(duration=4.5, samples=2))
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    (out / "runs").chmod(0o555)
    try:
        table = sweep.Table(out, study)
        table.add({"hash": study.runs[0].hash, "status": "ok", "reason": "", "seconds": 0.1})
    except sweep.SweepError as exc:
        assert "cannot write" in str(exc) and "Permission denied" in str(exc), exc
        assert "\n" not in str(exc)
    else:
        pytest.fail("a read-only journal folder was written")
    finally:
        (out / "runs").chmod(0o755)
    assert not list((out / "runs").iterdir())
