"""Parallel transport frame (Sec. III-C, V-B 2): (4), (7), (8), (39), (46)."""
from __future__ import annotations

import casadi as ca

from .spline_path import sigma_derivatives

REINIT_NORM = 1e-6  # below this |e_perp,k-1 - (e_par^T e_perp,k-1) e_par| the normal is re-initialised


def e_par_of(c, theta_s, theta):
    """(4) unit tangent e_par = sigma_t' / ||sigma_t'||."""
    _, s1, _, _ = sigma_derivatives(c, theta_s, theta)
    return s1 / ca.norm_2(s1)


def initial_e_perp(e_par, e_ref):
    """A first normal that satisfies the algebraic part of (39): the component of the
    reference direction e_ref orthogonal to e_par, normalised. Where e_ref is
    (nearly) parallel to e_par, the world axis least aligned with e_par is used."""
    fallback = ca.if_else(ca.fabs(e_par[0]) < 0.5, ca.DM([1, 0, 0]), ca.DM([0, 1, 0]))
    r_raw = e_ref - ca.dot(e_ref, e_par) * e_par
    use_ref = ca.norm_2(r_raw) > 1e-3 * ca.norm_2(e_ref)
    r = ca.if_else(use_ref, e_ref, fallback)
    r = r - ca.dot(r, e_par) * e_par
    return r / ca.norm_2(r)


def transport(e_perp_prev, e_par, e_ref):
    """(46) with the positive root (Remark 1): project e_perp,k-1 onto the normal plane
    of e_par,k and normalise. The denominator sqrt(1 - (e_par^T e_perp,k-1)^2) of (46)
    is the norm of the numerator on the constraint manifold |e_perp,k-1| = 1; the
    norm itself is used so that rounding errors do not accumulate over 1e7 steps.
    Returns (e_perp_k, reinit) with reinit = 1 where the projection degenerates."""
    num = e_perp_prev - ca.dot(e_par, e_perp_prev) * e_par
    nrm = ca.norm_2(num)
    ok = nrm > REINIT_NORM
    e_new = num / ca.if_else(ok, nrm, 1.0)
    e_new = ca.if_else(ok, e_new, initial_e_perp(e_par, e_ref))
    return e_new, 1 - ok


def e_perp_prime(e_perp, c, theta_s, theta):
    """(7) e_perp'(theta) = -(e_perp^T e_par'(theta)) e_par(theta), e_par' by CasADi."""
    e_par = e_par_of(c, theta_s, theta)
    de_par = ca.jacobian(e_par, theta)
    return -ca.dot(e_perp, de_par) * e_par


def e_perp2_of(e_par, e_perp):
    """(8) second normal."""
    return ca.cross(e_par, e_perp)


FRENET_MIN = 1e-9  # ||e_par'(theta)|| below this: the Frenet-Serret normal is undefined


def frenet_normal(c, theta_s, theta):
    """Frenet-Serret principal normal n = e_par' / ||e_par'|| (the baseline of Sec. I), its
    derivative n'(theta) by CasADi, and ||e_par'|| (curvature times ||sigma_t'||). The normal
    is undefined where the curvature vanishes and flips or spins fast near such points;
    the caller falls back to the parallel transport frame where ||e_par'|| < FRENET_MIN."""
    e_par = e_par_of(c, theta_s, theta)
    de_par = ca.jacobian(e_par, theta)
    k = ca.norm_2(de_par)
    n = de_par / ca.if_else(k > FRENET_MIN, k, 1.0)
    return n, ca.jacobian(n, theta), k
