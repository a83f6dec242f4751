"""The numbers a study records per run (its table's columns): a metric is computed from a run's log
and its summary (sim/summary.py); what it is, its unit in the figures and the scale to that unit."""
from __future__ import annotations

import math

from ..sim.summary import summary

FAILED, OK = "failed", "ok"  # a row's status


def _nan_if_missing(name):
    return lambda log, s: float(s.get(name, math.nan))


# name -> (what, unit shown in figures, scale to that unit, function(log, summary) -> number)
METRICS = {
    "max_abs_xi_after_settle": ("max |xi1|, |xi3| after settling", "mm", 1e3,
                                lambda log, s: max(s["max_abs_xi1_after_settle"], s["max_abs_xi3_after_settle"])),
    "eta1_final_error": ("|eta1 - eta1_ref| at the end", "mm", 1e3,
                         lambda log, s: abs(s["eta1_final"] - s["eta1_ref_final"])),
    "peak_contact_force": ("peak contact force (NaN without workpiece)", "N", 1.0, _nan_if_missing("peak_contact_force")),
    "max_abs_tau": ("max |tau|", "N", 1.0, lambda log, s: s["max_abs_tau"]),
    "status_bits": ("OR of the status words", "", 1.0, lambda log, s: int(s["status_any"])),
    # Simulation stops at the first step with a fault bit: its last row is the fault
    "first_fault_time": ("time of the first fault (NaN if none)", "s", 1.0,
                         lambda log, s: float(log["t"][-1]) if log.get("stopped") else math.nan),
}
STANDARD_METRICS = tuple(METRICS)
# with encoders, a velocity estimate or a delay (sim/drive.py): the errors of the plant's q (sim/true_error.py)
METRICS["max_abs_xi_true_after_settle"] = (
    "max |xi1|, |xi3| of the plant's q after settling (NaN with the exact loop)", "mm", 1e3,
    lambda log, s: max(s.get("max_abs_xi1_true_after_settle", math.nan), s.get("max_abs_xi3_true_after_settle", math.nan)))
# force mode (pfcgen simulate polishing, sim/force_metrics.py): NaN in the other modes
for _name, _key, _what, _unit in (("force_rms_error", "rms_force_error", "RMS |f_n - f_n_ref| after settling", "N"),
                                  ("force_first_touch_peak", "first_touch_peak", "peak force at the first touch", "N"),
                                  ("force_max_error", "max_force_error", "max |f_n - f_n_ref| after settling", "N"),
                                  ("force_max_abs_xi_o", "max_abs_xi_o", "max |xi_o| (the position-controlled "
                                   "normal direction) after settling", "mm")):
    METRICS[_name] = (_what + " (NaN outside force mode)", _unit, 1e3 if _unit == "mm" else 1.0,
                      lambda log, s, k=_key: float(s.get("force", {}).get(k, math.nan)))
# recorded in every study of a robot with an orientation output, beside the standard ones
ORIENTATION_METRICS = ("max_rot_error_after_settle_deg", "initial_rot_error_deg", "peak_contact_torque",
                       "final_face_misalignment_deg")
for _name, _unit, _scale in (("max_abs_xi1_after_settle", "mm", 1e3), ("max_abs_xi3_after_settle", "mm", 1e3),
                             ("eta1_final", "m", 1.0), ("steps", "", 1.0), ("final_contact_force", "N", 1.0),
                             ("max_inner_error_xi1_during_motion", "mm", 1e3),
                             ("max_inner_error_xi3_during_motion", "mm", 1e3),
                             ("max_inner_error_eta1_during_motion", "mm", 1e3),
                             ("final_xi1_p", "mm", 1e3), ("final_xi3_p", "mm", 1e3), ("max_eta2", "m/s", 1.0),
                             # robots with an orientation output (NaN for the DELTA)
                             ("max_rot_error_after_settle_deg", "deg", 1.0), ("initial_rot_error_deg", "deg", 1.0),
                             ("peak_contact_torque", "N m", 1.0), ("final_contact_torque", "N m", 1.0),
                             ("final_face_misalignment_deg", "deg", 1.0)):
    METRICS[_name] = (f"summary()['{_name}'] (NaN if absent)", _unit, _scale, _nan_if_missing(_name))


def metrics_of(log: dict, names) -> dict:
    s = summary(log)
    return {name: METRICS[name][3](log, s) for name in names}
