"""Smooth tangential reference eta1(t): rest, accelerate, cruise at v_max, decelerate, rest.

The acceleration phase has velocity v_max (u - sin(2 pi u) / (2 pi)), u = t / T_acc,
so acceleration and jerk are continuous and vanish at both ends of the phase.
eta1-dot and eta1-ddot are CasADi derivatives of eta1(t).
"""
from __future__ import annotations

import math

import casadi as ca

from .functions import function

from .layout import Entry, Layout

REF_PARAMS = Layout("p_ref", [
    Entry("start", 1, 0.022, "m", "eta1 at rest before the motion"),
    Entry("end", 1, 0.31, "m", "eta1 at rest after the motion"),
    Entry("v_max", 1, 0.1, "m/s", "largest tangential velocity"),
    Entry("t_acc", 1, 0.5, "s", "duration of the acceleration (and deceleration) phase"),
    Entry("t_start", 1, 0.5, "s", "time at which the motion starts"),
])


def _ramp_distance(u, v, t_acc):
    """Distance covered in the acceleration phase after u = t / t_acc of it."""
    return v * t_acc * (u ** 2 / 2 + (ca.cos(2 * math.pi * u) - 1) / (4 * math.pi ** 2))


def eta1_reference(t, p):
    s0, s1, vmax, ta, t0 = (p[REF_PARAMS.index(n)] for n in ("start", "end", "v_max", "t_acc", "t_start"))
    dist = ca.fabs(s1 - s0)
    sgn = ca.if_else(s1 >= s0, 1.0, -1.0)
    v = ca.fmin(vmax, dist / ta)  # short motions never reach v_max
    t_cruise = (dist - v * ta) / v
    t_total = 2 * ta + t_cruise
    tau = t - t0
    # no clamping of u: a clamp at a phase boundary would zero the derivatives there
    u_acc = tau / ta
    u_dec = (t_total - tau) / ta
    s = ca.if_else(tau <= 0, 0.0,
        ca.if_else(tau < ta, _ramp_distance(u_acc, v, ta),
        ca.if_else(tau < ta + t_cruise, v * ta / 2 + v * (tau - ta),
        ca.if_else(tau < t_total, dist - _ramp_distance(u_dec, v, ta), dist))))
    return s0 + sgn * s, t0 + t_total


def reference_function(prefix: str = ""):
    t = ca.SX.sym("t")
    p = ca.SX.sym("p_ref", REF_PARAMS.size)
    eta, t_end = eta1_reference(t, p)
    deta = ca.jacobian(eta, t)
    ddeta = ca.jacobian(deta, t)
    return function(prefix + "pfc_reference", [t, p], [ca.vertcat(eta, deta, ddeta), t_end],
                       ["t", "p_ref"], ["eta1_ref", "t_end"])
