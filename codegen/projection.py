"""Projection onto the path (9), Newton iteration (37), alpha (12), beta (15), theta-dot (14)."""
from __future__ import annotations

import casadi as ca

from .spline_path import info, segment_sigma, sigma_derivatives, wrap_theta


def clamp_theta(theta, path_info):
    """Keep theta inside [theta_0, theta_end] also where wrapping a huge value rounds outside."""
    return ca.fmin(ca.fmax(theta, info(path_info, "theta_0")), info(path_info, "theta_end"))


def newton_update(y_t, c, theta_s, theta, path_info, step_max):
    """One Newton step (37) on J(theta) = ||y_t - sigma_t(theta)||^2 (9) within one segment.

    J' and J'' come from CasADi. Where J'' <= 0 (outside the feasible
    neighbourhood) the step falls back to a descent step of length step_max;
    every step is limited to step_max. Returns (theta_new, |step|).
    """
    cost = ca.sumsqr(y_t - segment_sigma(c, theta_s, theta))
    dcost = ca.jacobian(cost, theta)
    ddcost = ca.jacobian(dcost, theta)
    newton = -dcost / ca.if_else(ddcost > 0, ddcost, 1.0)
    step = ca.if_else(ddcost > 0, newton, -ca.sign(dcost) * step_max)
    step = ca.fmin(ca.fmax(step, -step_max), step_max)
    theta_new = clamp_theta(wrap_theta(theta + step, path_info), path_info)
    return theta_new, ca.fabs(step)


def alpha_beta(y_t, c, theta_s, theta_star):
    """alpha (12) and beta = 1/(1 - alpha) (15); beta is returned unguarded."""
    s0, s1, s2, _ = sigma_derivatives(c, theta_s, theta_star)
    alpha = ca.dot(y_t - s0, s2) / ca.dot(s1, s1)
    return alpha, 1.0 / (1.0 - alpha)


def theta_star_dot(y_t, dy_t, c, theta_s, theta_star):
    """(14): theta-dot* = beta e_par^T dy_t / ||sigma_t'||."""
    _, s1, _, _ = sigma_derivatives(c, theta_s, theta_star)
    _, beta = alpha_beta(y_t, c, theta_s, theta_star)
    e_par = s1 / ca.norm_2(s1)
    return beta * ca.dot(e_par, dy_t) / ca.norm_2(s1)
