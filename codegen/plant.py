"""The simulated robot: forward dynamics (1a) integrated with fixed RK4 sub-steps.

The plant has its own parameter vector (mass mismatch, Stribeck friction) and is
generated like the controller, so the same C runs in Python and in the embedded loop.
"""
from __future__ import annotations

import casadi as ca

from .functions import function

from .layout import PLANT_SUBSTEPS
from .model import Model


def forward_dynamics_function(model: Model):
    tau = ca.SX.sym("tau", model.m)
    f_ext = ca.SX.sym("f_ext", model.m_t)
    tau_ext = model.J[: model.m_t, :].T @ f_ext  # tau_ext = J^T f
    ddq = model.ddq(tau, tau_ext)  # (1a)
    return function(f"{model.name}_ddq", [model.q, model.dq, tau, f_ext, model.params], [model.resolve(ddq)],
                       ["q", "dq", "tau", "f_ext", "p_robot"], ["ddq"])


def rk4_function(model: Model):
    """One RK4 sub-step of length h with tau and f_ext held (zero-order hold)."""
    ddq = forward_dynamics_function(model)
    m = model.m
    s = ca.SX.sym("s", 2 * m)
    tau, f_ext = ca.SX.sym("tau", m), ca.SX.sym("f_ext", model.m_t)
    p, h = ca.SX.sym("p_robot", model.params.numel()), ca.SX.sym("h")
    rhs = lambda st: ca.vertcat(st[m:], ddq(st[:m], st[m:], tau, f_ext, p))
    k1 = rhs(s)
    k2 = rhs(s + h / 2 * k1)
    k3 = rhs(s + h / 2 * k2)
    k4 = rhs(s + h * k3)
    s_next = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return function(f"{model.name}_rk4", [s, tau, f_ext, p, h], [s_next])


def plant_step_function(model: Model):
    """plant_step: advance (q, dq) over one control period dt in PLANT_SUBSTEPS RK4 sub-steps."""
    rk4 = rk4_function(model).mapaccum(f"{model.name}_rk4_loop", PLANT_SUBSTEPS)
    m = model.m
    q, dq = ca.MX.sym("q", m), ca.MX.sym("dq", m)
    tau, f_ext = ca.MX.sym("tau", m), ca.MX.sym("f_ext", model.m_t)
    p, dt = ca.MX.sym("p_robot", model.params.numel()), ca.MX.sym("dt")
    traj = rk4(ca.vertcat(q, dq), tau, f_ext, p, dt / PLANT_SUBSTEPS)
    s_end = traj[:, -1]
    return function("plant_step", [q, dq, tau, f_ext, p, dt], [s_end[:m], s_end[m:]],
                       ["q", "dq", "tau", "f_ext", "p_robot", "dt"], ["q_next", "dq_next"])
