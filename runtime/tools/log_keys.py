"""The columns of a run's log (sim/simulation.py) for the exports to other formats (log_mcap.py,
log_parquet.py): which keys have one row per control period, their entries' labels (a vector key
`q` of m entries gives q_0 .. q_{m-1}), their units, and the rest of the log as JSON metadata.
"""
from __future__ import annotations

import json

import numpy as np

from ..library import Layout, load
from ..sim.simulation import LOG_KEYS, LOG_SCALARS, LOG_VECTORS

# with encoders and drives (sim/drive.py) or the delay compensation: what the step read, what the
# plant got, and the errors of the plant's own q (sim/true_error.py)
DRIVE_KEYS = ("q_meas", "dq_meas", "tau_applied")
TRUE_ERROR_KEYS = ("xi1_true", "xi3_true", "deviation")
# the per-period keys of every log, in the order of the exports' columns ("diag" is split by the run)
PER_STEP = tuple(k for k in LOG_KEYS if k != "diag") + tuple(k for _, k in LOG_SCALARS) + ("status",) \
    + LOG_VECTORS + ("eta1_d",) + DRIVE_KEYS + TRUE_ERROR_KEYS
# diagnostics entry of a log key where the two names differ (sim/simulation.py's LOG_SCALARS)
DIAG_NAME = {key: name for name, key in LOG_SCALARS}
FORMAT_VERSION = "1"


def per_step_keys(log: dict) -> list[str]:
    """The log's keys with one row per period, in PER_STEP's order (a robot has only some)."""
    return [k for k in PER_STEP if k in log]


def labels(log: dict, key: str) -> list[str]:
    """The entries of one per-period key: [key] for a scalar, key_0 .. key_{n-1} for a vector."""
    a = np.asarray(log[key])
    return [key] if a.ndim == 1 else [f"{key}_{i}" for i in range(a.shape[1])]


def columns(log: dict, keys=None) -> dict[str, np.ndarray]:
    """label -> one column (float64, int64 for status) of the per-period keys."""
    out = {}
    for key in keys or per_step_keys(log):
        a = np.asarray(log[key])
        cols = [a] if a.ndim == 1 else list(a.T)
        out.update(zip(labels(log, key), cols))
    return out


def units(log: dict, robot: str) -> dict[str, str]:
    """Unit of every per-period key, from the robot's meta ("-" where it has none)."""
    lib = load(robot)
    u = lib.meta["robot"]["units"]
    diag = Layout("diag", robot).entries
    out = {"t": "s", "q": u["q"], "dq": u["dq"], "tau": u["tau"], "eta1_ref": "m", "eta1_d": "m",
           "f_meas": u["f_meas"], "f_contact": "N, N m (world axes, at the tool origin)" if lib.m_r else "N",
           "status": "-", "q_meas": u["q"], "dq_meas": u["dq"], "tau_applied": u["tau"],
           **{k: "m" for k in TRUE_ERROR_KEYS}}
    for key in per_step_keys(log):
        if key not in out:
            out[key] = diag[DIAG_NAME.get(key, key)].get("unit", "-") or "-"
    return out


def _jsonable(v):
    a = np.asarray(v)
    if a.dtype.kind in "US":
        return str(a) if a.ndim == 0 else a.tolist()
    return a.item() if a.ndim == 0 else a.tolist()


def metadata(log: dict, robot: str, experiment: str) -> dict[str, str]:
    """What the exports carry beside the columns, as strings: robot, experiment, why the run
    stopped ("" if it did not), the units and every key without one row per period (the path's
    samples and points, the workpiece, ...) as JSON."""
    rest = {k: _jsonable(v) for k, v in log.items() if k not in PER_STEP and k != "stopped"}
    return {"format_version": FORMAT_VERSION, "robot": robot, "experiment": experiment,
            "stopped": str(log.get("stopped", "")), "units": json.dumps(units(log, robot)),
            "log": json.dumps(rest)}
