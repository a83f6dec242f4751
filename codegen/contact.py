"""Contact of a soft-shelled ball with a ball notch (Sec. V-E), for the simulated plant.

The workpiece has a groove of circular cross-section (radius R_g) cut into its
horizontal top surface; a ball of radius r_b seated at the bottom of the groove
has its centre on the taught path sigma_t. The workpiece is displaced by
`displacement` from where it was taught, so the groove's centre line is
sigma_t(theta) + displacement and the axis of its circular profile lies
R_g - r_b above that (the groove opens upwards, +z).

Forces on the ball (world frame), with n the unit vector from the profile axis
to the ball centre and delta = |d| + r_b - R_g the penetration:
  normal   f_n = max(0, k delta + c delta_dot) where delta > 0 and the contact
           point is in the material (below the top surface), pushing along -n: never pulls;
  friction -mu f_n v_t / sqrt(|v_t|^2 + v_eps^2), v_t the slip velocity (smoothed Coulomb).
The sensor sees the contact force through a first-order low-pass (exact discretisation)
plus optional noise (added by the caller before the filter).
"""
from __future__ import annotations

import casadi as ca

from .layout import Entry, Layout
from .spline_path import N_COEF, segment_sigma
from .workpiece import CURVED_ENTRIES, EXTENT_ENTRIES, PLANE_ENTRIES, ball_plane_force

CONTACT = Layout("p_contact", [
    Entry("enabled", 1, 0.0, "-", "1: the workpiece is there; 0: free space"),
    Entry("displacement", 3, (-0.0025, 0.0055, 0.0), "m", "displacement of the workpiece from the taught path"),
    Entry("r_ball", 1, 0.010, "m", "radius of the ball on the end-effector"),
    Entry("r_groove", 1, 0.0105, "m", "radius of the groove's circular profile (a ball notch: just above r_ball)"),
    Entry("k_shell", 1, 10000.0, "N/m", "stiffness of the ball's soft shell"),
    Entry("d_shell", 1, 30.0, "N s/m", "damping of the soft shell"),
    Entry("mu", 1, 0.2, "-", "Coulomb friction coefficient ball / notch"),
    Entry("v_eps", 1, 0.002, "m/s", "smoothing velocity of the Coulomb friction"),
    Entry("cutoff", 1, 200.0, "Hz", "cut-off frequency of the force sensor's first-order low-pass"),
] + PLANE_ENTRIES + EXTENT_ENTRIES + CURVED_ENTRIES)  # shape >= 1: a plane, cylinder or sphere (codegen/workpiece.py)

CONTACT_NEWTON_ITERS = 2  # Newton iterations per RK4 stage, warm-started from the last closest point
WALL_TOP = 0.3  # the groove wall reaches up to n_z = WALL_TOP (0.3 r_groove above the profile axis)
MATERIAL_BAND = 0.1  # contact fades out over n_z in [WALL_TOP - MATERIAL_BAND, WALL_TOP + MATERIAL_BAND]


def _newton_function():
    y, c = ca.SX.sym("y", 3), ca.SX.sym("c", N_COEF)
    ths, th = ca.SX.sym("theta_s"), ca.SX.sym("theta")
    cost = ca.sumsqr(y - segment_sigma(c, ths, th))
    d1 = ca.jacobian(cost, th)
    d2 = ca.jacobian(d1, th)
    return ca.Function("contact_newton", [y, c, ths, th], [th - d1 / ca.if_else(d2 > 0, d2, 1.0)])


def closest_parameter(y_rel, c, theta_s, theta0):
    """Closest point on one segment polynomial: fixed Newton iterations from theta0 (9), (37)."""
    newton = _newton_function()
    theta = theta0
    for _ in range(CONTACT_NEWTON_ITERS):
        theta = newton(y_rel, c, theta_s, theta)
    return theta


def contact_force(y, dy, c, theta_s, theta0, p):
    """Force of the notch on the ball (world frame) and the closest path parameter."""
    P = lambda n: p[CONTACT.slice(n)] if CONTACT.entry(n).size > 1 else p[CONTACT.index(n)]
    y_rel = y - P("displacement")
    theta = closest_parameter(y_rel, c, theta_s, theta0)
    axis = segment_sigma(c, theta_s, theta) + ca.vertcat(0, 0, P("r_groove") - P("r_ball"))
    d = y_rel - axis
    dist = ca.sqrt(ca.sumsqr(d) + 1e-18)
    n = d / dist
    delta = dist + P("r_ball") - P("r_groove")
    delta_dot = ca.dot(n, dy)
    in_material = ca.fmin(ca.fmax((WALL_TOP + MATERIAL_BAND - n[2]) / (2 * MATERIAL_BAND), 0.0), 1.0)
    f_n = ca.fmax(0.0, P("k_shell") * delta + P("d_shell") * delta_dot)
    f_n = ca.if_else(delta > 0, f_n, 0.0) * in_material * P("enabled")
    v_t = dy - delta_dot * n
    friction = -P("mu") * f_n * v_t / ca.sqrt(ca.sumsqr(v_t) + P("v_eps") ** 2)
    f_plane = P("enabled") * ball_plane_force(y, dy, P("r_ball"), P("plane_point"), P("plane_normal"), P("extent_dir"),
                                              P("extent"), P("k_shell"), P("d_shell"), P("mu"), P("v_eps"),
                                              P("shape"), P("radius"), P("axis"))
    return ca.if_else(P("shape") > 0.5, f_plane, -f_n * n + friction), theta


def sensor_lowpass(f_prev, f_now, cutoff, dt):
    """First-order low-pass, exact for a held input: f_k = a f_{k-1} + (1 - a) f_now."""
    a = ca.exp(-2 * ca.pi * cutoff * dt)
    return a * f_prev + (1 - a) * f_now
