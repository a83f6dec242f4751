"""The numbers a study records per run (runtime/tools/sweep_metrics.py), without a cluster: force
mode's metrics are its summary's `force` numbers, NaN in the other modes."""
from __future__ import annotations

import math

from pfcgen.runtime.sim.simulation import Simulation
from pfcgen.runtime.sim.summary import summary
from pfcgen.runtime.tools.sweep_metrics import METRICS, metrics_of

FORCE_METRICS = {"force_rms_error": "rms_force_error", "force_first_touch_peak": "first_touch_peak",
                 "force_max_error": "max_force_error", "force_max_abs_xi_o": "max_abs_xi_o"}


def test_force_metrics_are_the_polishing_summary_and_nan_elsewhere():
    log = Simulation({"simulation": {"engine": "c"}}, "polishing", progress=False).run()
    got, want = metrics_of(log, FORCE_METRICS), summary(log)["force"]
    assert all(got[m] == want[k] for m, k in FORCE_METRICS.items()), (got, want)
    assert 0 < got["force_rms_error"] < 0.15 and 5.0 < got["force_first_touch_peak"] < 7.5  # 5 N set
    assert METRICS["force_max_abs_xi_o"][1:3] == ("mm", 1e3) and METRICS["force_rms_error"][1] == "N"
    other = Simulation({"simulation": {"engine": "c", "duration": 0.3}}, "compliance", progress=False).run()
    assert all(math.isnan(v) for v in metrics_of(other, FORCE_METRICS).values())

