"""The numbers of a force-mode run (pfcgen simulate polishing): the first touch, the force error
after the contact has settled, the other normal direction and the progress."""
from __future__ import annotations

import numpy as np

from ..library import meta

SETTLE = 0.3  # s after the first touch: the contact has settled
TOUCH = 0.5  # the first touch: the force reaches TOUCH times the set force


def force_summary(log: dict, f_ref: float | None = None, settle: float = SETTLE) -> dict:
    """first_touch_time (s), first_touch_peak (N, within `settle` after it), rms_force_error and
    max_force_error after it (N, against f_ref: the log's f_n_ref, sample by sample, where not given; steps with
    CONTACT_LOST left out), max_abs_xi_o (m, the other normal direction, after the first touch),
    max_eta1_error (m, eta1 - eta1_ref over the run), and over the motion along the path (the
    reference moving) rms_force_error_moving, min_force_moving, max_force_moving. The first sample
    is left out: the simulated sensor's filter starts at zero (an arm's then reads no payload
    weight). {} without a set force."""
    f = np.asarray(log["f_n"], dtype=float)
    ref_t = np.asarray(log["f_n_ref"], dtype=float) if f_ref is None else np.full(f.shape, float(f_ref))
    ref = float(np.max(ref_t))  # a force profile's largest value
    if not ref > 0:
        return {}
    t = np.asarray(log["t"])
    valid = t > t[0]
    moving = valid & (np.abs(np.gradient(np.asarray(log["eta1_ref"], dtype=float))) > 0)
    out = {"f_ref": ref, "max_eta1_error": float(np.max(np.abs(log["eta1"] - log["eta1_ref"]))),
           "max_force": float(np.max(f[valid]))}
    if np.any(moving):
        out.update({"rms_force_error_moving": float(np.sqrt(np.mean((f[moving] - ref_t[moving]) ** 2))),
                    "min_force_moving": float(np.min(f[moving])), "max_force_moving": float(np.max(f[moving]))})
    touched = np.flatnonzero(valid & (f >= TOUCH * ref_t))
    if not touched.size:
        return out
    k0 = int(touched[0])
    first = (t >= t[k0]) & (t < t[k0] + settle)
    late = t >= t[k0] + settle
    if "status" in log:
        late &= (np.asarray(log["status"]) & contact_lost_bit(str(log["robot"]) if "robot" in log else None)) == 0
    err = f[late] - ref_t[late]
    out.update({"first_touch_time": float(t[k0]), "first_touch_peak": float(np.max(f[first])),
                "max_abs_xi_o": float(np.max(np.abs(log["xi_o"][t >= t[k0]]))) if "xi_o" in log else float("nan")})
    if err.size:
        out.update({"rms_force_error": float(np.sqrt(np.mean(err ** 2))), "max_force_error": float(np.max(np.abs(err))),
                    "min_force_after_settle": float(np.min(f[late]))})
    return out


def contact_lost_bit(robot: str | None = None) -> int:
    """CONTACT_LOST's bit in the generated meta of `robot` (default: the default robot's)."""
    return 1 << meta(robot)["status_bits"]["CONTACT_LOST"]["bit"]
