"""Position-based impedance (33), (35), discretised exactly for a zero-order-hold force.

Each channel (tangential, e_perp, e_perp2) is m w'' + d w' + k w = f with
w = (reference of the inner loop) - (desired motion), f the projected force (34).
The force is sampled by the 1 ms controller and held, so the exact ZOH
discretisation x_{k+1} = Phi x_k + Gamma f_k is exact at the samples, stable for
every stable (m, d, k) and any Ts, and costs a few exponentials per channel.
"""
from __future__ import annotations

import casadi as ca

from .layout import ZOH_SIZE  # per channel: Phi column-major (2x2), then Gamma (2)

SMALL_DISC = 1e-10  # |Delta| Ts^2 below which the double-root series is used


def overdamped(m, d, k, Ts):
    """1 where impedance_zoh takes its overdamped formulas (real distinct roots, not near double)."""
    mu = -d / (2 * m)
    disc = mu ** 2 - k / m
    return ca.logic_and(ca.logic_not(ca.fabs(disc * Ts ** 2) < SMALL_DISC), disc > 0)


def impedance_zoh(m, d, k, Ts, overdamped_only=False):
    """Phi = exp(A Ts) and Gamma = A^-1 (Phi - I) B for A = [[0, 1], [-k/m, -d/m]], B = [0, 1/m].
    overdamped_only: the overdamped formulas alone (the same numbers where overdamped(...) is 1)."""
    mu = -d / (2 * m)
    disc = mu ** 2 - k / m  # eigenvalues mu +- sqrt(disc)
    r_re = ca.sqrt(ca.fmax(disc, 0.0))
    # e^{mu T} cosh / sinh written with non-positive exponents only (no overflow)
    e_p, e_m = ca.exp((mu + r_re) * Ts), ca.exp((mu - r_re) * Ts)
    c_over = 0.5 * (e_p + e_m)
    s_over = 0.5 * (e_p - e_m) / ca.if_else(r_re > 0, r_re, 1.0)
    if overdamped_only:
        return _phi_gamma(c_over, s_over, mu, m, d, k)
    r_im = ca.sqrt(ca.fmax(-disc, 0.0))
    e_mu = ca.exp(mu * Ts)
    c_under = e_mu * ca.cos(r_im * Ts)
    s_under = e_mu * ca.sin(r_im * Ts) / ca.if_else(r_im > 0, r_im, 1.0)
    x = disc * Ts ** 2
    c_crit = e_mu * (1 + x / 2 + x ** 2 / 24)
    s_crit = e_mu * Ts * (1 + x / 6 + x ** 2 / 120)
    near = ca.fabs(x) < SMALL_DISC
    C = ca.if_else(near, c_crit, ca.if_else(disc > 0, c_over, c_under))
    S = ca.if_else(near, s_crit, ca.if_else(disc > 0, s_over, s_under))
    return _phi_gamma(C, S, mu, m, d, k)


def _phi_gamma(C, S, mu, m, d, k):
    A = ca.vertcat(ca.horzcat(0, 1), ca.horzcat(-k / m, -d / m))
    Phi = (C - mu * S) * ca.SX.eye(2) + S * A
    Gamma = ca.vertcat(-(d / k) * Phi[0, 1] / m - (Phi[1, 1] - 1) / k, Phi[0, 1] / m)
    return Phi, Gamma


def impedance_accel(w, dw, f, m, d, k):
    """(35): w'' = f/m - (d/m) w' - (k/m) w."""
    return f / m - d / m * dw - k / m * w


def zoh_entries(m, d, k, Ts, overdamped_only=False):
    """Phi and Gamma of impedance_zoh as ZOH_SIZE entries (Phi column-major, then Gamma)."""
    Phi, Gamma = impedance_zoh(m, d, k, Ts, overdamped_only)
    return [Phi[0, 0], Phi[1, 0], Phi[0, 1], Phi[1, 1], Gamma[0], Gamma[1]]


def zoh_next(zoh, i, w, dw, f):
    """[w, w'] after one period of channel i, from its ZOH_SIZE entries in zoh (35)."""
    e = zoh[ZOH_SIZE * i: ZOH_SIZE * (i + 1)]
    Phi = ca.horzcat(ca.vertcat(e[0], e[1]), ca.vertcat(e[2], e[3]))
    return Phi @ ca.vertcat(w, dw) + ca.vertcat(e[4], e[5]) * f
