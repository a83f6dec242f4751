"""The simulated robot: forward dynamics (1a) with the notch contact, RK4 sub-steps, force sensor.

The plant has its own parameter vector (mass mismatch, Stribeck friction) and is
generated like the controller, so the same C runs in Python and in the embedded loop.
Over one control period dt the drive forces tau are held (zero-order hold) and
PLANT_SUBSTEPS RK4 steps integrate the dynamics with the contact force inside.
"""
from __future__ import annotations

import casadi as ca

from .functions import function
from .contact import CONTACT, contact_force, sensor_lowpass
from .layout import PLANT_SUBSTEPS
from .model import Model
from .spline_path import N_COEF, lookup_segment, table_symbols, wrap_theta


def forward_dynamics_function(model: Model, prefix: str = ""):
    tau = ca.SX.sym("tau", model.m)
    f_ext = ca.SX.sym("f_ext", model.m_t)
    tau_ext = model.J[: model.m_t, :].T @ f_ext  # tau_ext = J^T f
    ddq = model.ddq(tau, tau_ext)  # (1a)
    return function(f"{prefix}ddq", [model.q, model.dq, tau, f_ext, model.params], [model.resolve(ddq)],
                    ["q", "dq", "tau", "f_ext", "p_robot"], ["ddq"])


def _kinematics_function(model: Model):
    return function(f"{model.name}_kinematics", [model.q], [model.resolve(model.h[: model.m_t]),
                                                            model.resolve(model.J[: model.m_t, :])])


def contact_at_function(model: Model):
    """Contact force at configuration (q, dq), within one groove segment."""
    kin = _kinematics_function(model)
    q, dq = ca.SX.sym("q", model.m), ca.SX.sym("dq", model.m)
    c, ths, th0 = ca.SX.sym("c", N_COEF), ca.SX.sym("theta_s"), ca.SX.sym("theta_c")
    p_c = ca.SX.sym("p_contact", CONTACT.size)
    y, J = kin(q)
    f, th = contact_force(y, J @ dq, c, ths, th0, p_c)
    return function(f"{model.name}_contact", [q, dq, c, ths, th0, p_c], [f, th])


def rk4_function(model: Model):
    """One RK4 sub-step of length h with tau and f_ext held, contact force inside every stage."""
    ddq = forward_dynamics_function(model)
    contact = contact_at_function(model)
    m = model.m
    s = ca.SX.sym("s", 2 * m)
    tau, f_ext = ca.SX.sym("tau", m), ca.SX.sym("f_ext", model.m_t)
    p, h = ca.SX.sym("p_robot", model.params.numel()), ca.SX.sym("h")
    c, ths, th0 = ca.SX.sym("c", N_COEF), ca.SX.sym("theta_s"), ca.SX.sym("theta_c")
    p_c = ca.SX.sym("p_contact", CONTACT.size)
    last = {}

    def rhs(st):
        f_c, th = contact(st[:m], st[m:], c, ths, th0, p_c)
        last["theta"] = th
        return ca.vertcat(st[m:], ddq(st[:m], st[m:], tau, f_ext + f_c, p))

    k1 = rhs(s)
    k2 = rhs(s + h / 2 * k1)
    k3 = rhs(s + h / 2 * k2)
    k4 = rhs(s + h * k3)
    s_next = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return function(f"{model.name}_rk4", [s, tau, f_ext, p, h, c, ths, th0, p_c], [s_next, last["theta"]])


def plant_step_function(model: Model, prefix: str = ""):
    """plant_step: advance (q, dq) over one control period dt in PLANT_SUBSTEPS RK4 sub-steps;
    return the sensor's filtered force measurement too."""
    rk4 = rk4_function(model)
    contact = contact_at_function(model)
    m = model.m
    knots, _, coeffs, p_info = table_symbols(ca.MX)
    # one sub-step as an MX body: segment lookup for the warm start, then RK4 (SX)
    acc = ca.MX.sym("acc", 2 * m + 1)
    tau, f_ext = ca.MX.sym("tau", m), ca.MX.sym("f_ext", model.m_t)
    p, h = ca.MX.sym("p_robot", model.params.numel()), ca.MX.sym("h")
    p_c = ca.MX.sym("p_contact", CONTACT.size)
    _, c, ths = lookup_segment(acc[2 * m], knots, coeffs, p_info)
    s_next, th = rk4(acc[: 2 * m], tau, f_ext, p, h, c, ths, acc[2 * m], p_c)
    body = function("plant_substep", [acc, tau, f_ext, p, h, p_c, knots, coeffs, p_info],
                    [ca.vertcat(s_next, wrap_theta(th, p_info))])

    q, dq = ca.MX.sym("q", m), ca.MX.sym("dq", m)
    dt = ca.MX.sym("dt")
    theta_c = ca.MX.sym("theta_c")
    f_sensor, f_noise = ca.MX.sym("f_sensor", model.m_t), ca.MX.sym("f_noise", model.m_t)
    # explicit calls rather than mapaccum: a map repeats its non-accumulated inputs (the path
    # table) once per sub-step in the work vector, calls pass pointers
    end = ca.vertcat(q, dq, theta_c)
    for _ in range(PLANT_SUBSTEPS):
        end = body(end, tau, f_ext, p, dt / PLANT_SUBSTEPS, p_c, knots, coeffs, p_info)
    q_n, dq_n, th_n = end[:m], end[m:2 * m], end[2 * m]
    _, c, ths = lookup_segment(th_n, knots, coeffs, p_info)
    f_c, _ = contact(q_n, dq_n, c, ths, th_n, p_c)
    f_meas = sensor_lowpass(f_sensor, f_c + f_noise, p_c[CONTACT.index("cutoff")], dt)
    return function(f"{prefix}plant_step",
                    [q, dq, tau, f_ext, p, p_c, knots, coeffs, p_info, theta_c, f_sensor, f_noise, dt],
                    [q_n, dq_n, th_n, f_meas, f_c],
                    ["q", "dq", "tau", "f_ext", "p_robot", "p_contact", "path_knots", "path_coeffs", "path_info",
                     "theta_c", "f_sensor", "f_noise", "dt"],
                    ["q_next", "dq_next", "theta_c_next", "f_sensor_next", "f_contact"])
