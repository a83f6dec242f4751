"""Force mode's parameters on the Python side: the checks that make bad input a one-line error.

The generated step presses with f_d along force_dir projected onto the normal plane at theta*
(or, for an arm with force_tool_z = 1, along the taught tool axis); see codegen/force.py.
"""
from __future__ import annotations

import numpy as np

from .errors import ControllerError, PathError

TANGENT_SIN_MIN = np.sin(np.radians(10.0))  # the direction must be at least 10 degrees off the tangent
POSITIVE = ("f_d", "approach_speed", "max_deviation", "f_max", "t_lost")
NON_NEGATIVE = ("force_ki", "f_contact")


def direction_parameters(params: dict, has_orientation: bool) -> dict:
    """force_dir = "tool_z" (arms) -> force_tool_z = 1; a DELTA has no tool axis."""
    if isinstance(params.get("force_dir"), str):
        if params["force_dir"] != "tool_z":
            raise ControllerError(f"force_dir = {params['force_dir']!r} must be a world vector [x, y, z] or \"tool_z\"")
        if not has_orientation:
            raise ControllerError("force_dir = \"tool_z\": this robot has no tool orientation (m_r = 0); "
                                  "give a world vector, e.g. [0, 0, -1]")
        params = dict(params)
        params.pop("force_dir")
        params["force_tool_z"] = 1.0
    return params


def check_force(p: np.ndarray, layout, path) -> None:
    """Force mode's parameters: positive where they must be, f_contact < f_d < f_max, and a world
    direction that is not along the path's tangent anywhere on the path."""
    for name in POSITIVE + NON_NEGATIVE:
        v = float(p[layout.index(name)])
        if not (v > 0 if name in POSITIVE else v >= 0):
            raise ControllerError(f"force parameter {name} = {v:g} must be {'positive' if name in POSITIVE else 'non-negative'}")
    f_d, f_max, f_c = (float(p[layout.index(n)]) for n in ("f_d", "f_max", "f_contact"))
    if not f_c < f_d < f_max:
        raise ControllerError(f"force parameters need f_contact < f_d < f_max, got {f_c:g} N, {f_d:g} N, {f_max:g} N")
    if p[layout.index("force_tool_z")] > 0.5:
        return
    d = p[layout.slice("force_dir")]
    if not np.linalg.norm(d) > 0:
        raise ControllerError("force_dir = [0, 0, 0] must be a non-zero direction")
    d = d / np.linalg.norm(d)
    theta = np.linspace(path.theta_0, path.theta_end, 201)
    t = np.asarray(path.evaluate(theta, 1), dtype=float)
    t /= np.linalg.norm(t, axis=1)[:, None]
    sin = np.linalg.norm(d - (t @ d)[:, None] * t, axis=1)
    i = int(np.argmin(sin))
    if sin[i] < TANGENT_SIN_MIN:
        raise ControllerError(f"force_dir = {np.round(d, 4).tolist()} lies along the path's tangent at theta = "
                              f"{theta[i]:.4g} ({np.degrees(np.arcsin(min(sin[i], 1.0))):.1f} deg off it, "
                              f"need >= 10): it has no component in the normal plane to press along")


PROFILE_SAMPLES = 401  # theta samples along the path where the profile's spline is checked


def write_profile(p: np.ndarray, layout, path, values, table: str, flag: str, what: str) -> np.ndarray:
    """One value per path point splined along theta (Path.profile) into p_ctrl's `table` (padded
    with zeros, [5 s + j]) with its switch `flag` = 1; the spline's coefficients. A bad count or
    value is a one-line error naming `what`."""
    try:
        coeffs = path.profile(values)
    except (PathError, TypeError, ValueError) as exc:
        raise ControllerError(f"{what}: {exc}") from None
    padded = np.zeros(layout.entries[table]["size"])
    padded[: coeffs.size] = coeffs.reshape(-1)
    p[layout.slice(table)] = padded
    p[layout.index(flag)] = 1.0
    return coeffs


def set_profile(p: np.ndarray, layout, path, values, f_d_given: bool) -> None:
    """f_profile (one value per path point, splined along theta: Path.profile) into p_ctrl's
    force_profile and f_profile; f_d becomes the spline's largest value (check_force: below f_max),
    its smallest must stay above f_contact. One-line errors for a library without it, f_d given
    too, a wrong count and a spline that leaves (f_contact, f_max)."""
    if "f_profile" not in layout.entries:
        raise ControllerError("f_profile: this library was generated without the force profile: run "
                              "`pfcgen generate` and `pfcgen build` again")
    if f_d_given:
        raise ControllerError("f_d and f_profile are mutually exclusive: give the set force as one value or "
                              "one per path point")
    coeffs = write_profile(p, layout, path, values, "f_profile", "force_profile", "f_profile")
    theta = np.linspace(path.theta_0, path.theta_end, PROFILE_SAMPLES)
    f = path.profile_value(coeffs, path.knots, theta)
    p[layout.index("f_d")] = float(np.max(f))
    i = int(np.argmin(f))
    if not f[i] > p[layout.index("f_contact")]:
        raise ControllerError(f"f_profile falls to {f[i]:.4g} N at theta = {theta[i]:.4g} (its spline between the "
                              f"points), not above f_contact = {p[layout.index('f_contact')]:g} N")
