"""A velocity observer in the generated step: the joint velocity estimated from the measured q
alone, with the model (1a) and the torque already sent, for a target whose encoders give positions
only.

Per period k, from the estimate (q_hat, dq_hat) of sample k-1 and the torque tau_a that acted
since (the latest one sent; with one period of delay compensated, the one before it):
  (q_pr, dq_pr) = pfc_predict(q_hat, dq_hat, tau_a, f_meas)      one explicit step of (1a) over Ts
  e = q - q_pr                                                   the innovation of the sample q
  q_hat' = q_pr + l1 e,   dq_hat' = dq_pr + (l2 / Ts) e
with l1 = 1 - r^2, l2 = (1 - r)^2, r = exp(-2 pi f_o Ts): the estimation error's two eigenvalues
(of the exact model) both at r, f_o = p_ctrl observer_bandwidth (Hz). At the first call (the
state's flag 0, as after reset) the estimate is the sample q and the step's dq input (the initial
velocity); after it the step's dq input is not read. pfc_step then runs on (q_hat', dq_hat').

pfc_step_vo (MX): x_vo = [x; q_hat; dq_hat; tau; started], 3 m + 1 entries beyond x.
pfc_step_vo_dc: the same, then pfc_step_dc's prediction one period ahead with the torque sent
last, x_vo = [x; q_hat; dq_hat; tau; tau_before; started] (4 m + 1): with one period of delay
the torque that acted over the last period is the one sent before the latest.

A non-finite estimate (a NaN sample) or torque restarts the observer: its entries of x_next are zero, so
the next step starts from its sample again; pfc_step's own guard gives the safe output and the
status bit for the step that saw it. Both functions call the robot's pfc_predict and pfc_step
function objects and are generated after every other function of the robot's C file.
"""
from __future__ import annotations

import math

import casadi as ca

from .functions import function
from .model import Model
from .step import layouts_of


def gains(f_o, Ts):
    """(l1, l2) with both eigenvalues of the estimation error at r = exp(-2 pi f_o Ts)."""
    r = ca.exp(-2.0 * math.pi * f_o * Ts)
    return 1.0 - r * r, (1.0 - r) * (1.0 - r)


def extra_size(m: int, dc: bool) -> int:
    """Entries of the step's state beyond x: q_hat, dq_hat, the torque(s) sent, the started flag."""
    return (4 if dc else 3) * m + 1


def step_vo_function(model: Model, step: ca.Function, predict: ca.Function, dc: bool = False, prefix: str = ""):
    """pfc_step_vo (dc: pfc_step_vo_dc): `step` (pfc_step) on the observer's estimate, with
    `predict` (pfc_predict) as the observer's model step and, with dc, once more one period ahead."""
    m, n_x = model.m, step.nnz_in(3)
    ins = [ca.MX.sym(step.name_in(i), step.sparsity_in(i)) for i in range(step.n_in())]
    q, dq, f, _, ref, p_ctrl, p_robot = ins[:7]
    x_vo = ca.MX.sym("x", n_x + extra_size(m, dc))
    lay = layouts_of(model).ctrl
    Ts, f_o = p_ctrl[lay.index("Ts")], p_ctrl[lay.index("observer_bandwidth")]
    q_hat, dq_hat = x_vo[n_x:n_x + m], x_vo[n_x + m:n_x + 2 * m]
    tau_last = x_vo[n_x + 2 * m:n_x + 3 * m]
    tau_acted = x_vo[n_x + 3 * m:n_x + 4 * m] if dc else tau_last
    started = x_vo[n_x + extra_size(m, dc) - 1]
    q_pr, dq_pr = predict(q_hat, dq_hat, tau_acted, f, p_robot, Ts)
    l1, l2 = gains(f_o, Ts)
    e = q - q_pr
    on = started > 0.5
    q_e = ca.if_else(on, q_pr + l1 * e, q)
    dq_e = ca.if_else(on, dq_pr + (l2 / Ts) * e, dq)
    if dc:  # pfc_step_dc's prediction: the state when the torque takes effect
        q_s, dq_s = predict(q_e, dq_e, tau_last, f, p_robot, Ts)
    else:
        q_s, dq_s = q_e, dq_e
    tau, x_next, diag = step(q_s, dq_s, f, x_vo[:n_x], ref, p_ctrl, p_robot, *ins[7:])
    sent = ca.vertcat(tau, tau_last) if dc else tau
    finite = ca.sum1(ca.fabs(ca.vertcat(q_e, dq_e, sent))) < ca.inf  # false for NaN and Inf
    obs = ca.if_else(finite, ca.vertcat(q_e, dq_e, sent, 1.0), ca.MX.zeros(extra_size(m, dc)))
    ins[3] = x_vo
    name = "pfc_step_vo_dc" if dc else "pfc_step_vo"
    return function(prefix + name, ins, [tau, ca.vertcat(x_next, obs), diag],
                    [step.name_in(i) for i in range(step.n_in())], ["tau", "x_next", "diag"])
