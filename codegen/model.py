"""A fully actuated rigid body system (1) as CasADi expressions.

The feedback law takes any such model: the DELTA robot is one instance.
m = m_t + m_r outputs, m_t = 3 the position y_t. The orientation comes in one of two forms:
- a minimal orientation y_r in h (m_r in {1, 2}; h has m entries, J is m x m), or
- a rotation matrix R(q) of the tool (m_r = 3, serial arms): then h holds the position only
  (3 entries), J = [J_t; J_omega] is 6 x m with J_omega the angular velocity in world axes
  (ADAM's MIXED representation), and the rotational output is a local error against the
  path's orientation (codegen/orientation_path.py), not a function of q alone.

Expressions may use auxiliary symbols `aux` besides q (for a parallel robot the
end-effector position y = h(q), which keeps the expressions small): each aux
symbol has a value `aux_value(q)` and a rate `aux_dot = aux_rate @ dq`. Time
derivatives along the motion and gradients with respect to q then follow the
chain rule through aux, every partial derivative taken by CasADi.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import casadi as ca


@dataclass
class Model:
    name: str
    q: ca.SX  # generalized coordinates, m x 1
    dq: ca.SX  # their velocities, m x 1
    params: ca.SX  # physical parameters (runtime input of the generated code)
    h: ca.SX  # output y = h(q) (1b)
    J: ca.SX  # dh/dq (2)
    D: ca.SX  # mass matrix D(q) (1a)
    n: ca.SX  # n(q, dq) = C dq + g + tau_f (1a)
    aux: ca.SX  # auxiliary symbols (may be empty)
    aux_value: ca.SX  # their values as functions of q
    aux_rate: ca.SX  # d(aux)/dq, so that d(aux)/dt = aux_rate dq
    valid: ca.SX  # >= 0 where h(q) is defined (e.g. a discriminant)
    m_t: int = 3
    R: ca.SX | None = None  # tool rotation (world <- tool), m_r = 3 only
    g: ca.SX | None = None  # gravity magnitude (an entry of params), for the sensor's payload weight
    layouts: object = None  # the robot's Layouts (set by its RobotSpec; sized from m_r otherwise)
    # J-dot dq where the model derives it from its own structure (the DELTA: from the closure
    # constraints, by CasADi); None: the time derivative of J dq through q and aux
    Jdot_dq_value: ca.SX | None = None
    # D, n of the simulated plant where they are derived apart from the controller's (the DELTA:
    # Lagrange's equations for the plant, the point-mass form for the controller; the same
    # numbers to rounding); None: the plant takes D, n
    D_plant: ca.SX | None = None
    n_plant: ca.SX | None = None
    # ddq -> D ddq + n (1a) where the model computes it by a recursion without forming D (an arm:
    # Newton-Euler along its chain); None: D @ ddq + n
    inverse_dynamics: Callable[[ca.SX], ca.SX] | None = None
    # a redundant arm's extra output y_n = h_n(q) (m_n = 1 rows after the rotational ones), which
    # makes J_hat square for m = m_t + m_r + m_n joints; None: no extra output
    h_n: ca.SX | None = None
    # the modelled joint friction tau_f(dq) inside n (an arm's), for a robot whose torque interface
    # adds it (torque_interface "without_gravity_friction"); None: no friction term of its own
    tau_f: ca.SX | None = None

    @property
    def m(self) -> int:
        return self.q.shape[0]

    @property
    def m_n(self) -> int:
        return 0 if self.h_n is None else self.h_n.numel()

    @property
    def m_r(self) -> int:
        return self.m - self.m_t - self.m_n

    def time_derivative(self, expr, extra=()):
        """d/dt expr along the motion with ddq = 0: through q (dq), aux (aux_rate dq) and
        any further (symbol, rate) pairs in `extra`."""
        out = ca.jtimes(expr, self.q, self.dq)
        if self.aux.numel() > 0:
            out = out + ca.jtimes(expr, self.aux, self.aux_rate @ self.dq)
        for sym, rate in extra:
            out = out + ca.jtimes(expr, sym, rate)
        return out

    def total_gradient(self, scalar):
        """d(scalar)/dq with aux = aux_value(q): partial in q plus aux_rate^T partial in aux."""
        g = ca.gradient(scalar, self.q)
        if self.aux.numel() > 0:
            g = g + self.aux_rate.T @ ca.gradient(scalar, self.aux)
        return g

    def resolve(self, expr):
        """Replace the auxiliary symbols by their values: an expression of q, dq, params only (a
        list of expressions: each, with the values shared)."""
        if self.aux.numel() == 0:
            return expr
        if isinstance(expr, (list, tuple)):
            return ca.substitute(list(expr), [self.aux], [self.aux_value])
        return ca.substitute(expr, self.aux, self.aux_value)

    def Jdot_dq(self) -> ca.SX:
        """J-dot q-dot = d(J dq)/dq dq (footnote 1), by CasADi: the model's own where it
        gives one (Jdot_dq_value), else the time derivative of J dq."""
        if self.Jdot_dq_value is not None:
            return self.Jdot_dq_value
        return self.time_derivative(self.J @ self.dq)

    def ddq(self, tau, tau_ext) -> ca.SX:
        """Forward dynamics of the simulated plant, ddq = D^-1 (tau + tau_ext - n) (1a)."""
        D = self.D if self.D_plant is None else self.D_plant
        n = self.n if self.n_plant is None else self.n_plant
        return ca.solve(D, tau + tau_ext - n)


def lagrange_dynamics(model_q, model_dq, T, V, tau_f, time_derivative, total_gradient):
    """D and n of (1a) from Lagrange's equations d/dt dT/ddq - dT/dq + dV/dq = tau - tau_f."""
    dT_ddq = ca.gradient(T, model_dq)
    D = ca.jacobian(dT_ddq, model_dq)
    n = time_derivative(dT_ddq) - total_gradient(T) + total_gradient(V) + tau_f
    return D, n


def point_mass_dynamics(bodies, V, tau_f, total_gradient):
    """D and n of (1a) for a kinetic energy of point masses, T = 1/2 sum m_b |J_b dq|^2, where
    each J_b is the Jacobian of a point's position and Jdot_dq_b its J_b-dot dq (by CasADi):
    D = sum m_b J_b^T J_b and C dq = sum m_b J_b^T (J_b-dot dq). These are Lagrange's
    equations for that T (the terms of dT/dq cancel against half of d/dt dT/ddq because the
    second derivatives of a position are symmetric), with fewer operations than
    differentiating T twice; lagrange_dynamics gives the same numbers to rounding.
    bodies: (m_b, J_b, Jdot_dq_b) per point."""
    D = sum(m_b * J_b.T @ J_b for m_b, J_b, _ in bodies)
    n = sum(m_b * J_b.T @ jd_b for m_b, J_b, jd_b in bodies) + total_gradient(V) + tau_f
    return D, n
