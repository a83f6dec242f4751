"""Force mode: a set contact force along one direction of the normal plane (polishing, sanding).

The direction n_f is the world vector force_dir (or, for an arm with force_tool_z, the taught
tool axis sigma_R(theta*) e_z) projected onto the normal plane at theta* (4), (8):
n_f = c e_perp + s e_perp2, and n_o = -s e_perp + c e_perp2 the other normal direction. In force
mode the impedance states w[1], w[2] of (35) are the deviations along n_f and n_o (instead of
along e_perp, e_perp2): along n_o the impedance (35) of channel 2 as in compliance mode; along
n_f (35) with k = 0 and the set force on its right-hand side,

    m w_f'' + d w_f' = f_d - f_n + k_i z_f,    z_f = integral of (f_d - f_n) while in contact
                                          (held while the speed limit holds w_f back),

f_n = -n_f^T f the measured contact force along n_f (pressing: positive). In free space w_f
moves towards the surface, its speed limited to approach_speed; w_f <= max_deviation. The
inner loop's reference (36) is y^p = ref + [w_0, c w_f - s w_o, s w_f + c w_o] (the basis
(n_f, n_o) is taken as constant over one period). Contact: once f_n >= f_contact for t_lost;
CONTACT_LOST when f_n stayed below f_contact for t_lost since (w_f and its integral are then held);
FORCE_LIMIT (a fault) when f_n > f_max.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from . import impedance
from .force_layout import PROFILE_COEF, PROFILE_FLAG, PROFILE_TABLE, state_entries
from .layout import MODE_FORCE, Entry
from .orientation_path import sigma_R

DIR_MIN = 1e-9  # |projection of the direction onto the normal plane| below this: e_perp instead
N_STATES = len(state_entries(Entry))  # x's force entries (z_f, t_low, contact, t_high)


@dataclass
class ForceChannel:
    """Force mode's quantities of one step (force: 1 in force mode)."""

    force: ca.SX
    c: ca.SX
    s: ca.SX
    f_n: ca.SX
    f_o: ca.SX = None  # projected force (34) along n_o; this and the rest: force mode's law only
    u_f: ca.SX = None  # right-hand side of (35) along n_f, k = 0
    ddw: ca.SX = None  # (w_f'', w_o'') by (35)
    contact: ca.SX = None
    t_low: ca.SX = None
    t_high: ca.SX = None
    lost: ca.SX = None
    limit: ca.SX = None
    z_f: ca.SX = None  # the integral after this step (not yet held)


def force_mode(P):
    return P("mode") > MODE_FORCE - 0.5


def direction(P, e_par, e_perp, e_perp2, tool_axis=None):
    """(c, s) of n_f = c e_perp + s e_perp2: the direction projected onto the normal plane."""
    d = P("force_dir")
    if tool_axis is not None:
        d = ca.if_else(P("force_tool_z") > 0.5, tool_axis, d)
    u = d - ca.dot(d, e_par) * e_par
    c, s = ca.dot(u, e_perp), ca.dot(u, e_perp2)
    r = ca.sqrt(c ** 2 + s ** 2)
    ok = r > DIR_MIN
    return ca.if_else(ok, c / ca.if_else(ok, r, 1.0), 1.0), ca.if_else(ok, s / ca.if_else(ok, r, 1.0), 0.0)


def tool_axis_of(c_r, theta_s, theta_star):
    """The taught tool axis sigma_R(theta*) e_z (arms)."""
    return sigma_R(c_r, theta_s, theta_star)[:, 2]


def force_channel(s, e_par, e_perp, e_perp2, f_world, f_proj, w, dw, tool_axis=None, full=True) -> ForceChannel:
    """n_f, f_n and (35) along n_f (k = 0) and n_o; s: step.LawSymbols, w, dw the state's (n_f, n_o)
    rows. full=False: the direction and f_n only (the other modes' law, for its diagnostics)."""
    P = s.P
    c, sn = direction(P, e_par, e_perp, e_perp2, tool_axis)
    n_f = c * e_perp + sn * e_perp2
    f_n = -ca.dot(n_f, f_world)
    if not full:
        return ForceChannel(ca.DM(0.0), c, sn, f_n)
    on = force_mode(P)
    f_o = -sn * f_proj[1] + c * f_proj[2]
    m_f, d_f = P("m_d")[1], P("d_d")[1]
    contact_prev, t_low_prev, z_prev = s.state("contact") > 0.5, s.state("t_low"), s.state("z_f")
    touching = f_n >= P("f_contact")
    # the contact begins after t_lost at least f_contact (a single reading does not make one)
    t_high = ca.if_else(ca.logic_and(ca.logic_not(contact_prev), touching), s.state("t_high") + s.Ts, 0.0)
    began = t_high >= P("t_lost") - 0.5 * s.Ts
    contact = ca.logic_and(on, ca.logic_or(contact_prev, began))
    t_low = ca.if_else(ca.logic_and(contact_prev, ca.logic_not(touching)), t_low_prev + s.Ts, 0.0)
    lost = ca.logic_and(contact, t_low >= P("t_lost") - 0.5 * s.Ts)
    err = s.f_set - f_n  # f_d, or the profile at theta* (step.force_profile_at)
    # at the approach speed or the largest deviation the reference does not accelerate further
    # (next_deviation's limits): nor does the inner loop's feed-forward (36), and the integral
    # does not wind up towards the surface meanwhile (anti-windup)
    limited = ca.logic_or(dw[0] >= P("approach_speed"), w[0] >= P("max_deviation"))
    integrate = ca.logic_and(ca.logic_and(contact, ca.logic_not(lost)), ca.logic_not(ca.logic_and(limited, err > 0)))
    z_f = ca.if_else(integrate, z_prev + s.Ts * err, z_prev)
    u_f = err + P("force_ki") * z_f  # (35) with k = 0 and f_d on the right-hand side
    acc = impedance.impedance_accel(0.0, dw[0], u_f, m_f, d_f, 0.0)
    ddw_f = ca.if_else(ca.logic_or(lost, ca.logic_and(limited, acc > 0)), 0.0, acc)
    ddw_o = impedance.impedance_accel(w[1], dw[1], f_o, P("m_d")[2], P("d_d")[2], P("k_d")[2])
    limit = ca.logic_and(on, ca.logic_not(f_n <= P("f_max")))
    return ForceChannel(on, c, sn, f_n, f_o, u_f, ca.vertcat(ddw_f, ddw_o), contact, t_low, t_high, lost, limit, z_f)


def to_path_frame(fc: ForceChannel, v):
    """(along e_perp, along e_perp2) of a vector given along (n_f, n_o)."""
    return ca.vertcat(fc.c * v[0] - fc.s * v[1], fc.s * v[0] + fc.c * v[1])


def to_force_frame(fc: ForceChannel, v):
    """(along n_f, along n_o) of a vector given along (e_perp, e_perp2)."""
    return ca.vertcat(fc.c * v[0] + fc.s * v[1], -fc.s * v[0] + fc.c * v[1])


def admittance_zoh(m, d, Ts):
    """Phi, Gamma of the exact ZOH of (35) with k = 0: A = [[0, 1], [0, -d/m]], B = [0, 1/m]."""
    a = d / m
    e = ca.exp(-a * Ts)
    g = (1 - e) / a
    return ca.vertcat(ca.horzcat(1, g), ca.horzcat(0, e)), ca.vertcat((Ts - g) / d, (1 - e) / d)


def next_deviation(s, fc: ForceChannel, w, dw):
    """(w_f, w_f', w_o, w_o') after one period: (35) with k = 0 along n_f (speed towards the
    surface at most approach_speed, w_f at most max_deviation, held while the contact is lost),
    the ZOH of channel 2 along n_o."""
    P = s.P
    Phi, Gamma = admittance_zoh(P("m_d")[1], P("d_d")[1], s.Ts)
    nf = Phi @ ca.vertcat(w[0], dw[0]) + Gamma * fc.u_f
    v_a = P("approach_speed")
    # at the approach speed the deviation moves at it (the ZOH's own displacement would not be limited)
    fast = nf[1] > v_a
    wf = ca.if_else(fast, w[0] + 0.5 * s.Ts * (ca.fmin(dw[0], v_a) + v_a), nf[0])
    dwf = ca.fmin(nf[1], v_a)
    at_max = wf >= P("max_deviation")
    wf, dwf = ca.fmin(wf, P("max_deviation")), ca.if_else(at_max, ca.fmin(dwf, 0.0), dwf)
    wf, dwf = ca.if_else(fc.lost, w[0], wf), ca.if_else(fc.lost, 0.0, dwf)
    no = impedance.zoh_next(s.zoh, 2, w[1], dw[1], fc.f_o)
    return ca.vertcat(wf, no[0]), ca.vertcat(dwf, no[1])


def next_state(s, fc: ForceChannel, fault):
    """x's force entries (z_f, t_low, contact, t_high): held in fault, zero outside force mode."""
    prev = ca.vertcat(s.state("z_f"), s.state("t_low"), s.state("contact"), s.state("t_high"))
    new = ca.vertcat(fc.z_f, fc.t_low, ca.if_else(fc.contact, 1.0, 0.0), fc.t_high)
    return ca.if_else(fc.force, ca.if_else(fault, prev, new), ca.DM.zeros(4))
