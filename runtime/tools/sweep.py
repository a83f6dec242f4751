"""pfcgen sweep: parameter sweeps and Monte Carlo studies of the closed loop, run by Dask.

    pfcgen sweep STUDY.toml --out DIR [--scheduler tcp://HOST:PORT] [--workers N] [--json]

A study (TOML) names an experiment, an optional base config, the metrics and the axes:

    [study]
    experiment = "compliance"          # "free-space" or "compliance"
    robot = "delta"                    # optional: any generated robot (default "delta"), e.g. "ur5"
    config = "base.toml"               # optional, relative to the study file (as for simulate)
    metrics = ["peak_contact_force"]   # optional: extra metrics and the figures' metrics
    [base.impedance]                   # optional: config sections inline, applied after `config`
    k = [3000.0, 500.0, 500.0]

    [[axis]]                           # a grid axis: `values` or `linspace = [start, stop, num]`
    key = "workpiece.displacement[0]"
    linspace = [-0.008, 0.008, 9]
    label = "notch x / mm"             # optional, figures only
    scale = 1000.0                     # optional, figures only (value shown = value * scale)

    [[axis]]                           # a random axis (Monte Carlo)
    key = "plant.mass_error"
    distribution = "uniform"           # low, high | "normal": mean, std (low, high truncate) |
    low = -0.3                         # "integers": low, high (both included)
    high = 0.3
    samples = 300                      # shared by every random axis of the study
    seed = 1                           # default 0; the stream is keyed by (seed, key)

Keys are `section.key` of the config schema (runtime/config.py), with an optional index into a
list value, `section.key[i]`, or several indices that all get the same value, `section.key[i,j]`
(e.g. `impedance.k[1,2]` for k_perp and k_perp2); an indexed key needs the list in the base config
(the experiment's defaults, `config`, or `[base]`). Several grid axes form their product (the
first axis varies slowest). Random axes are drawn together: run s of the Monte Carlo takes sample
s of every random axis. With grid and random axes, every grid point runs the same `samples` draws
(common random numbers), so a study has prod(len(values)) * samples runs.

Every axis value is checked against the config schema before any run; a study that the schema
refuses, an unknown key or metric, an empty axis or an unreachable scheduler fails with one line.

The robot's own experiment defaults are the base (runtime/sim/delta.py, an arm's from runtime/sim/arm.py); its
metrics add the orientation's (max_rot_error_after_settle, peak_contact_torque, ...).

Runs are keyed by the hash of their experiment, robot (other than the DELTA) and full merged config
(stable JSON). Each run is one Dask task `run_one(experiment, cfg, metrics, robot) -> row`; results are journalled in Parquet parts
(DIR/runs/part-*.parquet, each written to a temporary name and renamed) as they arrive (the
first at once, then every 2 s or 200 rows), and the study's table is rewritten the same way
(DIR/results.parquet, DIR/results.csv). A restarted sweep skips every run whose hash is in the
journal (with `--redo-failed`, every ok run). Tasks of a worker that dies are rescheduled by
Dask's scheduler on the other workers, and so is a finished run whose result died with its
worker before the client fetched it; a task that kills
its worker `distributed.scheduler.allowed-failures` times, a run that raises and a run that stops
on a controller fault are rows with status "failed" and the reason. The hash does not cover the
code: after changing the controller or the plant, use a new DIR.
"""
from __future__ import annotations

import fcntl
import hashlib
import itertools
import json
import math
import os
import re
import sys
import tempfile
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

from ..sim import config as cfgmod
# the one place where the sweep touches the simulation and the generated library
from .. import CONFIGS
from ..library import generated_dir, load
from ..errors import LibraryMissing, PfcgenError
from ..sim.delta import EXPERIMENTS
from ..sim.experiment import FAMILIES
from ..sim.simulation import Simulation
from .sweep_metrics import FAILED, METRICS, OK, ORIENTATION_METRICS, STANDARD_METRICS, metrics_of

DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "integers": ("low", "high")}
AXIS_KEYS = {"key", "values", "linspace", "distribution", "low", "high", "mean", "std", "samples", "seed",
             "label", "scale"}
STUDY_KEYS = {"experiment", "config", "metrics", "robot"}
TRACE_ENV = "PFCGEN_SWEEP_TRACE"  # a file: every run (at its start and end) and library build appends a line (tests, audits)
TABLE = "results"


class SweepError(PfcgenError):
    pass


# -- study --------------------------------------------------------------------------------------

_KEY = re.compile(r"^([a-z_]+)\.([A-Za-z_][A-Za-z_0-9]*)(?:\[(\d+(?:\s*,\s*\d+)*)\])?$")


@dataclass
class Axis:
    key: str
    section: str
    name: str
    index: tuple[int, ...] | None
    values: list  # grid values, or the drawn samples of a random axis
    random: bool = False
    distribution: str = ""
    label: str = ""
    scale: float = 1.0

    def apply(self, cfg: dict, value) -> None:
        body = cfg.setdefault(self.section, {})
        if self.index is None:
            body[self.name] = value
        else:
            vec = list(body[self.name])
            for i in self.index:
                vec[i] = value
            body[self.name] = vec


@dataclass
class Run:
    index: int
    sample: int  # Monte Carlo sample, -1 without random axes
    inputs: dict  # axis key -> value
    cfg: dict  # the full merged config
    hash: str


@dataclass
class Study:
    path: FsPath
    experiment: str
    base: dict  # the robot's experiment defaults merged with `config` and [base]
    axes: list[Axis]
    metrics: list[str]  # recorded: the standard metrics plus the study's
    plot_metrics: list[str]
    samples: int = 0
    robot: str = "delta"
    runs: list[Run] = field(default_factory=list)

    @property
    def grid_axes(self) -> list[Axis]:
        return [a for a in self.axes if not a.random]

    @property
    def random_axes(self) -> list[Axis]:
        return [a for a in self.axes if a.random]


def _plain(v):
    """numpy scalars and tuples to the TOML/JSON types the config schema checks."""
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


def run_hash(experiment: str, cfg: dict, robot: str = "delta") -> str:
    """The run's key; the DELTA's hashes are those of studies without a robot (journals stay valid)."""
    key = {"experiment": experiment, "config": cfg, **({"robot": robot} if robot != "delta" else {})}
    text = json.dumps(key, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _draw(where: str, ax: dict, samples: int, key: str) -> list:
    dist = ax["distribution"]
    if not isinstance(dist, str) or dist not in DISTRIBUTIONS:
        raise SweepError(f"{where}: distribution = {dist!r} must be one of {', '.join(map(repr, DISTRIBUTIONS))}")
    for p in DISTRIBUTIONS[dist]:
        if p not in ax:
            raise SweepError(f"{where}: a {dist} axis needs {' and '.join(DISTRIBUTIONS[dist])}")
    for p in ("low", "high", "mean", "std"):
        if p in ax and not _is_num(ax[p]):
            raise SweepError(f"{where}: {p} = {ax[p]!r} must be a finite number")
    seed = ax.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise SweepError(f"{where}: seed = {seed!r} must be a non-negative integer")
    rng = np.random.default_rng([seed, zlib.crc32(key.encode())])
    low, high = ax.get("low", -math.inf), ax.get("high", math.inf)
    if not low < high and not (dist == "integers" and low == high):
        raise SweepError(f"{where}: low = {low} must be below high = {high}")
    if dist == "uniform":
        return [float(x) for x in rng.uniform(low, high, samples)]
    if dist == "integers":
        if not (float(low).is_integer() and float(high).is_integer()):
            raise SweepError(f"{where}: an integers axis needs integer low and high")
        return [int(x) for x in rng.integers(int(low), int(high), samples, endpoint=True)]
    if not ax["std"] > 0:
        raise SweepError(f"{where}: std = {ax['std']} must be positive")
    out = rng.normal(ax["mean"], ax["std"], samples)
    for _ in range(1000):  # truncation by redrawing what falls outside [low, high]
        bad = (out < low) | (out > high)
        if not bad.any():
            return [float(x) for x in out]
        out[bad] = rng.normal(ax["mean"], ax["std"], int(bad.sum()))
    raise SweepError(f"{where}: [low, high] holds almost none of the normal distribution")


def _reject_unknown(where, given: dict, known, within: str = "") -> None:
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise SweepError(f"{where}: unknown key {unknown[0]!r}{within}; known: {', '.join(sorted(known))}")


def _axis(where: str, ax, base: dict) -> tuple[Axis, dict]:
    if not isinstance(ax, dict):
        raise SweepError(f"{where}: must be a table")
    _reject_unknown(where, ax, AXIS_KEYS)
    key = ax.get("key")
    if not isinstance(key, str):
        raise SweepError(f"{where}: needs key = \"section.name\" (optionally with [i] or [i,j])")
    where = f"{where} ({key})"
    m = _KEY.match(key.strip())
    if not m:
        raise SweepError(f"{where}: key must look like \"section.name\", \"section.name[i]\" or \"section.name[i,j]\"")
    section, name, idx = m.group(1), m.group(2), m.group(3)
    if section not in cfgmod.SCHEMA:
        raise SweepError(f"{where}: unknown section [{section}]; known: {', '.join(cfgmod.SCHEMA)}")
    if name not in cfgmod.SCHEMA[section]:
        raise SweepError(f"{where}: unknown key {name!r} in [{section}]; known: {', '.join(cfgmod.SCHEMA[section])}")
    index = None
    if idx is not None:
        index = tuple(int(i) for i in idx.split(","))
        current = base.get(section, {}).get(name)
        if not isinstance(current, list):
            raise SweepError(f"{where}: the base config has no list [{section}] {name} to index into; "
                             f"set it in the study's config or [base.{section}]")
        if max(index) >= len(current):
            raise SweepError(f"{where}: index {max(index)} is outside [{section}] {name}, which has "
                             f"{len(current)} entries")
    label = ax.get("label", key)
    scale = ax.get("scale", 1.0)
    if not isinstance(label, str) or not _is_num(scale) or scale == 0:
        raise SweepError(f"{where}: label must be a string and scale a non-zero number")
    axis = Axis(key, section, name, index, [], label=label, scale=float(scale))
    kinds = [k for k in ("values", "linspace", "distribution") if k in ax]
    if len(kinds) != 1:
        raise SweepError(f"{where}: give exactly one of values = [...], linspace = [start, stop, num] "
                         "or distribution = \"uniform\" | \"normal\" | \"integers\"")
    if kinds[0] == "values":
        if not isinstance(ax["values"], list) or not ax["values"]:
            raise SweepError(f"{where}: values must be a non-empty list")
        axis.values = list(ax["values"])
    elif kinds[0] == "linspace":
        ls = ax["linspace"]
        if not (isinstance(ls, list) and len(ls) == 3 and all(_is_num(x) for x in ls) and float(ls[2]).is_integer()):
            raise SweepError(f"{where}: linspace must be [start, stop, num] with an integer num")
        if ls[2] < 1:
            raise SweepError(f"{where}: linspace has no values (num = {ls[2]})")
        axis.values = [float(x) for x in np.linspace(ls[0], ls[1], int(ls[2]))]
    else:
        axis.random = True
        axis.distribution = ax["distribution"]
    if not axis.random:
        for p in ("samples", "seed", "low", "high", "mean", "std"):
            if p in ax:
                raise SweepError(f"{where}: {p} belongs to a random axis (distribution = ...)")
    return axis, ax


def load_study(path) -> Study:
    """Read and check a study; build every run's config and check it against the schema."""
    p = FsPath(path)
    doc = cfgmod.read_toml(p, "study file", SweepError)
    unknown = sorted(set(doc) - {"study", "base", "axis"})
    if unknown:
        raise SweepError(f"{p}: unknown table [{unknown[0]}]; known: [study], [base.<section>], [[axis]]")
    st = doc.get("study")
    if not isinstance(st, dict):
        raise SweepError(f"{p}: needs a [study] table with experiment = \"free-space\" or \"compliance\"")
    _reject_unknown(p, st, STUDY_KEYS, " in [study]")
    experiment = st.get("experiment")
    if not isinstance(experiment, str) or experiment not in EXPERIMENTS:
        raise SweepError(f"{p}: [study] experiment = {experiment!r} must be one of {', '.join(map(repr, EXPERIMENTS))}")
    robot = st.get("robot", "delta")
    if not isinstance(robot, str):
        raise SweepError(f"{p}: [study] robot must be a robot name such as \"delta\" or \"ur5\"")
    base = cfgmod.merge(_defaults(p, robot, experiment), {})
    if "config" in st:
        if not isinstance(st["config"], str):
            raise SweepError(f"{p}: [study] config must be a file name")
        base = cfgmod.merge(base, cfgmod.load(p.parent / st["config"]))
    if "base" in doc:
        base = cfgmod.merge(base, cfgmod.validate(doc["base"], f"{p} [base]"))
    metrics = st.get("metrics", [])
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise SweepError(f"{p}: [study] metrics must be a list of names")
    for m in metrics:
        if m not in METRICS:
            raise SweepError(f"{p}: unknown metric {m!r}; known: {', '.join(METRICS)}")
    standard = list(STANDARD_METRICS) + (list(ORIENTATION_METRICS) if robot != "delta" else [])
    recorded = standard + [m for m in metrics if m not in standard]
    plot_metrics = list(dict.fromkeys(metrics)) or [m for m in STANDARD_METRICS if m != "status_bits"]

    raw_axes = doc.get("axis", [])
    if not isinstance(raw_axes, list) or not raw_axes:
        raise SweepError(f"{p}: a study needs at least one [[axis]]")
    axes, specs = [], []
    for i, ax in enumerate(raw_axes):
        axis, spec = _axis(f"{p}: axis {i + 1}", ax, base)
        if any(a.key == axis.key for a in axes):
            raise SweepError(f"{p}: axis {i + 1}: key {axis.key!r} appears twice")
        axes.append(axis)
        specs.append(spec)
    samples = 0
    random_specs = [(a, s) for a, s in zip(axes, specs) if a.random]
    if random_specs:
        for a, s in random_specs:
            n = s.get("samples")
            if n is not None and (not isinstance(n, int) or isinstance(n, bool) or n < 1):
                raise SweepError(f"{p}: axis {axes.index(a) + 1} ({a.key}): samples = {n!r} must be a positive integer")
        counts = {s.get("samples") for _, s in random_specs} - {None}
        if len(counts) != 1:
            raise SweepError(f"{p}: the random axes must share one samples = N (given: "
                             f"{sorted(counts) if counts else 'none'})")
        samples = counts.pop()
        if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
            raise SweepError(f"{p}: samples = {samples!r} must be a positive integer")
        for i, (a, s) in enumerate(random_specs):
            a.values = _draw(f"{p}: axis {axes.index(a) + 1} ({a.key})", s, samples, a.key)
    study = Study(p, experiment, base, axes, recorded, plot_metrics, samples, robot)
    study.runs = _design(study)
    return study


def _defaults(where, robot: str, experiment: str) -> dict:
    """The robot's experiment defaults (what Simulation merges a config onto)."""
    if robot == "delta":
        return EXPERIMENTS[experiment]
    try:
        lib = load(robot)
    except PfcgenError as exc:  # not generated here: the one-line error names what to do
        raise SweepError(f"{where}: [study] robot = {robot!r}: {exc}") from None
    family = FAMILIES.get(lib.family)
    if family is None:
        raise SweepError(f"{where}: [study] robot = {robot!r} has family {lib.family!r}, which sweeps do not know")
    return family.experiments(family.make_robot(robot))[experiment]


def _design(study: Study) -> list[Run]:
    grid = study.grid_axes
    rand = study.random_axes
    runs, seen = [], {}
    samples = range(study.samples) if rand else [-1]
    for point in itertools.product(*(a.values for a in grid)):
        for s in samples:
            cfg = json.loads(json.dumps(_plain(study.base)))  # a deep copy
            inputs = {}
            for a, v in zip(grid, point):
                a.apply(cfg, _plain(v))
                inputs[a.key] = _plain(v)
            for a in rand:
                a.apply(cfg, a.values[s])
                inputs[a.key] = a.values[s]
            cfg = _plain(cfg)
            where = f"{study.path}: run {len(runs)} ({', '.join(f'{k} = {v!r}' for k, v in inputs.items())})"
            try:
                cfgmod.validate(cfg, where)
            except cfgmod.ConfigError as exc:
                raise SweepError(str(exc)) from None
            h = run_hash(study.experiment, cfg, study.robot)
            if h in seen:
                raise SweepError(f"{where}: the same config as run {seen[h]} (two axis values give one run)")
            seen[h] = len(runs)
            runs.append(Run(len(runs), s, inputs, cfg, h))
    return runs


# -- one run, on a worker ---------------------------------------------------------------------

def _trace(line: str) -> None:
    path = os.environ.get(TRACE_ENV)
    if path:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{line} {os.getpid()}\n".encode())  # one short write: atomic with O_APPEND
        finally:
            os.close(fd)


def _lock_path() -> FsPath:
    """One lock per generated folder and machine (outside the folder, which generate rewrites)."""
    folder = str(generated_dir().resolve())
    return FsPath(tempfile.gettempdir()) / f"pfcgen-build-{hashlib.sha256(folder.encode()).hexdigest()[:12]}.lock"


def ensure_library(probe, robot: str = "delta") -> None:
    """After a LibraryMissing: generate and build the library into generated_dir().

    Worker processes on one machine serialise on a file lock; each runs `probe()` (which raises
    LibraryMissing while the library is not there) once it holds the lock, so only the first builds.
    """
    with open(_lock_path(), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, or the process dies
        try:
            probe()
            return
        except LibraryMissing:
            pass
        from pfcgen.codegen.generate import generate
        from pfcgen.codegen.robots import get_robot

        from ..engine.build import build

        _trace("build")
        generate(generated_dir(), get_robot(robot), verbose=False)
        build(robot, verbose=False)


SWEEP_ENGINE = "c"  # a sweep's runs: the C engine, unless the run's config names [simulation] engine


def _simulation(experiment: str, cfg: dict, robot: str = "delta"):
    engine = None if "engine" in cfg.get("simulation", {}) else SWEEP_ENGINE
    return Simulation(cfg, experiment, progress=False, robot=robot, engine=engine)


def simulate(experiment: str, cfg: dict, robot: str = "delta") -> dict:
    """One closed-loop run: config -> log. The engine is the config's [simulation] engine, else the C
    engine (one call into C per run, sim/c_engine.py; the same log as the Python loop)."""
    return _simulation(experiment, cfg, robot).run()


def run_one(experiment: str, cfg: dict, metrics: list[str], robot: str = "delta") -> dict:
    """A Dask task: one run -> one row (metrics, status, reason, seconds). Never raises for a run."""
    h = run_hash(experiment, cfg, robot)
    _trace(f"run {h}")
    t0 = time.perf_counter()
    row = {"hash": h, **{m: math.nan for m in metrics}, "status": OK, "reason": ""}
    try:
        try:
            log = simulate(experiment, cfg, robot)
        except LibraryMissing:  # a worker without the generated library builds it, once per machine
            ensure_library(lambda: _simulation(experiment, cfg, robot), robot)
            log = simulate(experiment, cfg, robot)
        row.update(metrics_of(log, metrics))
        if log.get("stopped"):
            row.update(status=FAILED, reason=f"controller fault at {log['stopped']}")
    except Exception as exc:  # a run that raises is a failed row; the sweep goes on
        row.update(status=FAILED, reason=" ".join(f"{type(exc).__name__}: {exc}".split()))
    row["seconds"] = time.perf_counter() - t0
    _trace(f"done {h}")
    return row


# -- the table ----------------------------------------------------------------------------------

def _alive(pid: str) -> bool:
    """Whether the process that wrote a temporary file (its name's pid) still runs here."""
    try:
        os.kill(int(pid), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _atomic(path: FsPath, write) -> None:
    """`write(tmp)` then rename onto path: a reader (or a restarted sweep) sees the old file or
    the new one, never a part of one. A failed write (a full or read-only folder) removes its
    temporary file and is a SweepError naming the file; what was written before stays."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    _trace(f"journal {path.name}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise SweepError(f"cannot write {path}: {exc.strerror or exc} (the journal in {path.parent} is kept; "
                         "run the sweep again once there is room)") from None


class Table:
    """The journal (DIR/runs/part-*.parquet, append-only) and the study's table built from it."""

    def __init__(self, out: FsPath, study: Study):
        import pandas as pd

        self.pd = pd
        self.out = FsPath(out)
        self.parts = self.out / "runs"
        try:
            self.parts.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SweepError(f"cannot create the sweep's folder {self.parts}: {exc.strerror or exc}") from None
        # a write a killed client left (a journal part, or the table it was writing): never renamed, never read
        for tmp in [*self.parts.glob(".part-*.tmp"), *self.out.glob(f".{TABLE}.*.tmp")]:
            if not _alive(tmp.suffixes[-2].lstrip(".")):
                try:
                    tmp.unlink()
                except OSError:
                    pass
        self.study = study
        self.rows: dict[str, dict] = {}
        for f in sorted(self.parts.glob("part-*.parquet")):  # part by part: a row has its part's columns
            for rec in pd.read_parquet(f).to_dict("records"):
                self.rows[rec["hash"]] = rec  # later parts win (a redone run)
        self.pending: list[dict] = []
        self.last_flush = time.monotonic()
        self.flushed = False  # the first result goes to the journal at once, then every every_s or every_rows

    def done(self, h: str, redo_failed: bool = False) -> bool:
        row = self.rows.get(h)
        if row is None or redo_failed and row.get("status") == FAILED:
            return False
        return all(m in row for m in self.study.metrics)  # a row lacking a metric asked for now is redone

    def add(self, row: dict, every_s: float = 2.0, every_rows: int = 200) -> None:
        self.pending.append(row)
        if not self.flushed or time.monotonic() - self.last_flush >= every_s or len(self.pending) >= every_rows:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            part = self.parts / f"part-{time.time_ns()}-{os.getpid()}.parquet"
            df = self.pd.DataFrame(self.pending)
            _atomic(part, lambda tmp: df.to_parquet(tmp, index=False))
            for row in self.pending:
                self.rows[row["hash"]] = row
            self.pending = []
            self.write_table()
            self.flushed = True
        self.last_flush = time.monotonic()

    def compact(self) -> None:
        """Many parts into one per set of columns: the merged parts are written first (a later name
        wins), then the old parts go; a crash in between leaves duplicates the later part resolves."""
        old = sorted(self.parts.glob("part-*.parquet"))
        if len(old) < 2:
            return
        by_columns: dict[tuple, list] = {}
        for row in self.rows.values():
            by_columns.setdefault(tuple(row), []).append(row)
        for rows in by_columns.values():
            df = self.pd.DataFrame(rows)
            part = self.parts / f"part-{time.time_ns()}-{os.getpid()}.parquet"
            _atomic(part, lambda tmp: df.to_parquet(tmp, index=False))
        for f in old:
            f.unlink()

    def frame(self):
        """The study's runs in design order: run, sample, the axes, hash, metrics, status, reason, seconds."""
        cols = ["run", "sample", *(a.key for a in self.study.axes), "hash", *self.study.metrics,
                "status", "reason", "seconds"]
        recs = []
        for r in self.study.runs:
            res = self.rows.get(r.hash)
            if res is None:
                continue
            recs.append({"run": r.index, "sample": r.sample, **r.inputs, "hash": r.hash,
                         **{m: res.get(m, math.nan) for m in self.study.metrics},
                         "status": res["status"], "reason": res["reason"], "seconds": res["seconds"]})
        df = self.pd.DataFrame(recs, columns=cols)
        return df.astype({"run": "int64", "sample": "int64", "status_bits": "Int64"}) if len(df) else df

    def write_table(self) -> tuple[FsPath, FsPath]:
        df = self.frame()
        pq, csv = self.out / f"{TABLE}.parquet", self.out / f"{TABLE}.csv"
        _atomic(pq, lambda tmp: df.to_parquet(tmp, index=False))
        _atomic(csv, lambda tmp: df.to_csv(tmp, index=False))
        return pq, csv


# -- Dask ---------------------------------------------------------------------------------------

def connect(scheduler: str | None, workers: int | None, timeout: float = 5.0):
    """A Dask client: to `scheduler`, or to a new LocalCluster of `workers` processes (1 thread each)."""
    import logging

    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=timeout)
        except Exception as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler} within {timeout:g} s "
                             f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})") from None
        try:
            client.wait_for_workers(1, timeout=timeout)
        except Exception:
            client.close()
            raise SweepError(f"the Dask scheduler at {scheduler} has no worker (waited {timeout:g} s)") from None
        return client, None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=":0", silence_logs=logging.ERROR)
    return Client(cluster), cluster


class SweepProgress:
    """One line on stderr: runs done, failed, the rate and the time left."""

    def __init__(self, total: int, skipped: int, enabled: bool = True):
        self.total, self.skipped, self.enabled = total, skipped, enabled
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.last = -math.inf
        self.done = self.failed = 0

    def update(self, failed: bool, final: bool = False) -> None:
        if not final:
            self.done += 1
            self.failed += failed
        now = time.perf_counter()
        if not self.enabled or not final and now - self.last < (0.5 if self.tty else 5.0):
            return
        self.last = now
        rate = self.done / max(now - self.t0, 1e-9)
        left = self.total - self.skipped - self.done
        line = (f"sweep: {self.skipped + self.done}/{self.total} runs ({self.skipped} skipped), "
                f"{self.failed} failed, {rate:.2f} runs/s" + (f", ~{left / rate:.0f} s left" if rate and left else ""))
        sys.stderr.write(f"\r{line}\033[K" + ("\n" if final else "") if self.tty else line + "\n")
        sys.stderr.flush()


def sweep(study: Study, out, scheduler: str | None = None, workers: int | None = None, timeout: float = 5.0,
          redo_failed: bool = False, progress: bool = True) -> dict:
    """Run what the journal in `out` lacks; return counts, wall time and the table's files."""
    from dask.distributed import as_completed

    t0 = time.perf_counter()
    client = cluster = None
    if scheduler:  # an unreachable scheduler is an error before anything is written
        client, cluster = connect(scheduler, None, timeout)
    table = Table(out, study)
    todo = [r for r in study.runs if not table.done(r.hash, redo_failed)]
    skipped = len(study.runs) - len(todo)
    result = {"study": str(study.path), "experiment": study.experiment, "robot": study.robot, "runs": len(study.runs),
              "skipped": skipped, "executed": 0, "failed": 0}
    t_submit = t_last = t0
    n_workers = 0
    if todo and client is None:
        client, cluster = connect(None, workers, timeout)
    if client is not None:
        try:
            n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
            bar = SweepProgress(len(study.runs), skipped, progress)
            by_key = {}
            futures = []
            t_submit = time.perf_counter()
            for r in todo:  # the key is the run's hash: one task per config on the scheduler
                f = client.submit(run_one, study.experiment, r.cfg, study.metrics, study.robot, key=f"pfcgen-run-{r.hash}")
                by_key[f.key] = r
                futures.append(f)
            written = set()
            completed = as_completed(futures)
            for f in completed:
                r = by_key[f.key]
                if r.hash in written:
                    continue
                if f.status in ("lost", "pending"):
                    # finished on a worker that died before its result was fetched: the scheduler
                    # computes it again (the client still holds the future); wait for that
                    completed.add(f)
                    continue
                if f.status == "finished":
                    row = f.result()
                else:  # erred (a run that raised, KilledWorker) or cancelled: recorded, not retried here
                    try:
                        exc = f.exception()
                    except BaseException as err:  # a cancelled future raises its CancelledError
                        exc = err
                    row = {"hash": r.hash, **{m: math.nan for m in study.metrics}, "status": FAILED,
                           "reason": " ".join(f"{type(exc).__name__}: {exc}".split()), "seconds": math.nan}
                f.release()
                written.add(r.hash)
                table.add(row)
                result["executed"] += 1
                result["failed"] += row["status"] == FAILED
                bar.update(row["status"] == FAILED)
            t_last = time.perf_counter()
            bar.update(False, final=True)
        finally:
            try:
                table.flush()
                table.compact()
            finally:  # a journal that cannot be written still closes the cluster
                client.close()
                if cluster is not None:
                    cluster.close()
    pq, csv = table.write_table()
    wall = time.perf_counter() - t0
    result.update(wall_s=round(wall, 3), startup_s=round(t_submit - t0, 3), workers=n_workers,
                  # from the first submission to the last result: the cluster's start is not in it
                  runs_per_s=round(result["executed"] / (t_last - t_submit), 3) if result["executed"] else None,
                  failed_in_table=int((table.frame()["status"] == FAILED).sum()) if len(study.runs) else 0,
                  table=str(pq), csv=str(csv))
    return result


# -- throughput (pfcgen bench --sweep) -----------------------------------------------------------

SHIPPED_MONTE_CARLO = CONFIGS / "study_free_space_monte_carlo.toml"


def throughput(workers=(1, 2), runs: int = 60, study_file=None, engine: str = SWEEP_ENGINE) -> dict:
    """Runs per second of `runs` runs spread over the shipped Monte Carlo study (stiction off and
    on), on a new LocalCluster of each size in `workers`; from submission to the last result.
    `engine`: every run's [simulation] engine ("c", the sweeps' default, or "python")."""
    import dataclasses

    study = load_study(study_file or SHIPPED_MONTE_CARLO)
    step = max(1, len(study.runs) // runs)
    picked = []
    for r in study.runs[::step][:runs]:
        cfg = cfgmod.merge(r.cfg, {"simulation": {"engine": engine}})
        picked.append(dataclasses.replace(r, cfg=cfg, hash=run_hash(study.experiment, cfg, study.robot)))
    study.runs = picked
    out = {"study": str(study.path), "runs": len(study.runs), "engine": engine, "runs_per_s": {}, "wall_s": {}}
    for n in workers:
        with tempfile.TemporaryDirectory() as tmp:
            r = sweep(study, tmp, workers=n, progress=False)
        out["runs_per_s"][str(n)] = r["runs_per_s"]
        out["wall_s"][str(n)] = r["wall_s"]
    return out


# -- command line -------------------------------------------------------------------------------

def _cmd_sweep(args) -> int:
    if args.workers is not None and args.workers < 1:
        args.parser.error("--workers must be at least 1")
    if args.scheduler and args.workers is not None:
        args.parser.error("--workers starts a local cluster; with --scheduler the cluster has its own workers")
    study = load_study(args.study)
    result = sweep(study, args.out, args.scheduler, args.workers, args.timeout, args.redo_failed,
                   progress=not args.quiet)
    if not args.no_figures:
        import pandas as pd

        from . import sweep_plots

        files = sweep_plots.figures(study, pd.read_parquet(result["table"]), FsPath(args.out) / "figures")
        result["figures"] = [str(f) for f in files]
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return 0


def add_parser(sub) -> None:
    s = sub.add_parser("sweep", help="run a parameter sweep or Monte Carlo study (TOML) on a Dask cluster")
    s.add_argument("study", help="the study's TOML file")
    s.add_argument("--out", required=True, help="folder for the journal, results.parquet/.csv and figures/")
    s.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://HOST:8786 "
                   "(default: a local cluster of processes)")
    s.add_argument("--workers", type=int, help="processes of the local cluster (default: the core count)")
    s.add_argument("--timeout", type=float, default=5.0, help="seconds to reach the scheduler (default 5)")
    s.add_argument("--redo-failed", action="store_true", help="run failed runs of the journal again")
    s.add_argument("--no-figures", action="store_true", help="write the table only")
    s.add_argument("--json", action="store_true", help="print the result as JSON")
    s.add_argument("--quiet", action="store_true", help="no progress line")
    s.set_defaults(func=_cmd_sweep, parser=s)
