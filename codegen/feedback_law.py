"""Feedback transformation (30) for any fully actuated model (1)."""
from __future__ import annotations

import casadi as ca

from .frame import e_perp_prime
from .model import Model
from .projection import theta_star_dot
from .transversal import path_coordinates


def J_hat_of(model: Model, E):
    """(25): J_hat = L J with L = diag(E, I_{m_r})."""
    L = ca.diagcat(E, ca.SX.eye(model.m_r)) if model.m_r > 0 else E
    return L @ model.J


def feedback_law(model: Model, c, theta_s, theta_star, e_perp, v, tau_ext):
    """(30): tau = n - tau_ext + D J_hat^-1 (v - J_hat-dot dq).

    theta_star and e_perp are symbols; J_hat-dot dq is the time derivative of
    J_hat(q, theta*, e_perp) dq along the motion with ddq = 0, through q (dq),
    theta* (theta-dot* of (14)) and e_perp (e_perp-dot = e_perp' theta-dot*, (7)),
    all by CasADi's jtimes.
    """
    y_t = model.h[: model.m_t]
    coords = path_coordinates(y_t, c, theta_s, theta_star, e_perp)
    J_hat = J_hat_of(model, coords["E"])
    Jhat_dq = J_hat @ model.dq  # = [eta2, xi2, xi4, dy_r] by (16), (19), (20), (22)
    dy_t = (model.J @ model.dq)[: model.m_t]
    dtheta = theta_star_dot(y_t, dy_t, c, theta_s, theta_star)  # (14)
    de_perp = e_perp_prime(e_perp, c, theta_s, theta_star) * dtheta  # (7)
    Jhat_dot_dq = model.time_derivative(Jhat_dq, extra=[(theta_star, dtheta), (e_perp, de_perp)])
    tau = model.n - tau_ext + model.D @ ca.solve(J_hat, v - Jhat_dot_dq)  # (30)
    return {
        "tau": tau, "J_hat": J_hat, "Jhat_dq": Jhat_dq, "Jhat_dot_dq": Jhat_dot_dq,
        "theta_dot": dtheta, "de_perp": de_perp, **coords,
    }


def hadamard_ratio(A):
    """|det A| / prod of row norms: 1 for orthogonal rows, 0 for a singular matrix."""
    prod = 1
    for i in range(A.shape[0]):
        prod = prod * ca.norm_2(A[i, :].T)
    return ca.fabs(ca.det(A)) / ca.fmax(prod, 1e-300)
