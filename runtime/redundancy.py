"""A 7-joint arm's extra output y_n = h_n(q) on the Python side: its reference, one value or one per
path point, and the checks that make bad input a one-line error.

The generated step holds y_n at redundancy_ref, or where redundancy_profile = 1 at the spline of
redundancy_table along theta at theta* (codegen/step.py, redundancy_row): the per-point values are
splined as the force profile's (Path.profile) at the path's knots.
"""
from __future__ import annotations

import numbers

import numpy as np

from .errors import ControllerError
from .force import PROFILE_SAMPLES, write_profile  # the force profile's: the same spline table

FLAG, TABLE = "redundancy_profile", "redundancy_table"  # p_ctrl's switch and spline table
COEF = 5  # coefficients per path segment in the table: Path.profile's (theta - theta_s)^0..4


def split_profile(params: dict, layout) -> list | None:
    """Pop the Controller's redundancy_ref where it is one value per path point (a sequence), else None."""
    value = params.get("redundancy_ref")
    if "redundancy_ref" not in layout.entries or value is None or isinstance(value, (numbers.Number, str)):
        return None
    if np.ndim(value) == 0:
        return None
    return params.pop("redundancy_ref")


def set_profile(p: np.ndarray, layout, path, values, robot_meta: dict) -> None:
    """redundancy_ref given one value per path point: its spline along theta (Path.profile) into p_ctrl's
    redundancy_table, redundancy_profile = 1. One-line errors for a library without the table, a wrong
    count, a value that is not a finite number and a spline that leaves the joint's limits (joint:NAME)
    or (-pi, pi) (arm-angle) anywhere along the path."""
    if TABLE not in layout.entries:
        raise ControllerError("redundancy_ref: one value per path point needs the reference table this library "
                              "was generated without: run `pfcgen generate` and `pfcgen build` again")
    coeffs = write_profile(p, layout, path, values, TABLE, FLAG, "redundancy_ref")
    theta = np.linspace(path.theta_0, path.theta_end, PROFILE_SAMPLES)
    theta = np.union1d(theta, path.knots)
    y = path.profile_value(coeffs, path.knots, theta)
    red = robot_meta.get("redundancy") or {}
    if red.get("kind") == "arm-angle":  # atan2's range: the error is not wrapped
        lo, hi, what, inside = -np.pi, np.pi, "an arm angle's range (-pi, pi)", lambda v: -np.pi < v < np.pi
    else:
        lo, hi = red["lower"], red["upper"]
        what, inside = f"the limits of joint {red['joint']} [{lo:g}, {hi:g}] rad", lambda v: lo <= v <= hi
    i = int(np.argmax(np.maximum(y - hi, lo - y)))
    if not inside(y[i]):
        raise ControllerError(f"redundancy_ref reaches {y[i]:.4g} rad at theta = {theta[i]:.4g} (its spline between "
                              f"the points), outside {what}")


def reference_at(p: np.ndarray, layout, path, theta) -> np.ndarray:
    """The extra output's reference at theta as the step takes it: redundancy_ref, or its spline."""
    th = np.asarray(theta, dtype=float)
    if FLAG not in layout.entries or not p[layout.index(FLAG)] > 0.5:
        return np.full(th.shape, float(p[layout.index("redundancy_ref")]))
    coeffs = p[layout.slice(TABLE)][: COEF * path.n_seg].reshape(path.n_seg, COEF)
    return path.profile_value(coeffs, path.knots, th)
