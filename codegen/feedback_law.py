"""Feedback transformation (30) for any fully actuated model (1)."""
from __future__ import annotations

import casadi as ca

from .frame import e_perp_prime
from .model import Model
from .orientation_path import omega_sigma, quat_vec, rotation_angle, sigma_R
from .projection import theta_star_dot
from .transversal import path_coordinates


def L_of(model: Model, E):
    """L = diag(E, I_{m_r}) of (25)."""
    return ca.diagcat(E, ca.SX.eye(model.m_r)) if model.m_r > 0 else E


def J_hat_of(model: Model, E):
    """(25): J_hat = L J with L = diag(E, I_{m_r})."""
    return L_of(model, E) @ model.J


def rotational_output(model: Model, c_r, theta_s, theta_star):
    """(21') zeta1 = 2 eps(sigma_R(theta*)^T R_e(q)): the local orientation error of the tool
    against the path's orientation at theta*, the vector part of the quaternion of R_de
    (about the rotation angle times its axis for small errors, in the path frame sigma_R).
    It replaces the minimal y_r of (21): no representation singularity below 180 degrees of
    error, whatever the taught orientation. A function of q (theta* = theta*(q) by (9))."""
    R_de = sigma_R(c_r, theta_s, theta_star).T @ model.R
    return 2 * quat_vec(R_de), rotation_angle(R_de)


def rotational_rate(R_e, omega_e, c_r, theta_s, theta_star, dtheta):
    """(22') zeta2 = d zeta1/dt: R_de-dot = S(w) R_de with w = sigma_R^T (omega_e - omega_d) the
    error's angular velocity (omega_e = J_omega dq, the tool's angular velocity; omega_d =
    omega_sigma(theta*) theta-dot*), and d zeta1 / d R_de along S(w) R_de by CasADi (jtimes).
    The same value as differentiating (21') through q and theta* directly, without a second
    pass through the forward kinematics."""
    R_d = sigma_R(c_r, theta_s, theta_star)
    R_de = R_d.T @ R_e
    w = R_d.T @ (omega_e - omega_sigma(c_r, theta_s, theta_star) * dtheta)
    X = ca.SX.sym("R_de", 3, 3)
    d = ca.jtimes(2 * quat_vec(X), ca.vec(X), ca.vec(skew(w) @ X))
    return ca.substitute(d, ca.vec(X), ca.vec(R_de))


def skew(w):
    """S(w) with S(w) x = w x x."""
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0))


def tool_rotation_terms(model: Model, c, theta_s, theta_star, e_perp, c_r):
    """The coordinates, (21'), (22'), (25') and J_hat-dot dq of a model with a tool rotation.

    J_hat dq = [E J_t dq; zeta2] is a function F(y_t, R_e, V, theta*, e_perp) of the tool's pose,
    its twist V = J dq and the path variables (E of (25), theta-dot* of (14) and zeta2 of (22')
    are), linear in V. So J_hat = dF/dV J (25') and, along the motion with ddq = 0,
    J_hat-dot dq = dF/dy_t v + dF/dR_e S(omega) R_e + dF/dV J-dot dq + dF/dtheta* theta-dot*
    + dF/de_perp e_perp-dot (7): the model's J-dot dq (an arm's by the forward recursion along its
    chain) enters once, and CasADi differentiates only F, not the forward kinematics (jtimes)."""
    m_t = model.m_t
    Y, R_e, V = ca.SX.sym("y_t", m_t), ca.SX.sym("R_e", 3, 3), ca.SX.sym("J_dq", model.J.shape[0])
    coords = path_coordinates(Y, c, theta_s, theta_star, e_perp)
    dtheta = theta_star_dot(Y, V[:m_t], c, theta_s, theta_star)  # (14)
    de_perp = e_perp_prime(e_perp, c, theta_s, theta_star) * dtheta  # (7)
    F = ca.vertcat(coords["E"] @ V[:m_t], rotational_rate(R_e, V[m_t:], c_r, theta_s, theta_star, dtheta))
    J_hat = ca.jacobian(F, V) @ model.J  # (25')
    along = ca.vertcat(V[:m_t], ca.vec(skew(V[m_t:]) @ R_e), model.Jdot_dq(), dtheta, de_perp)
    Jhat_dot_dq = ca.jtimes(F, ca.vertcat(Y, ca.vec(R_e), V, theta_star, e_perp), along)
    syms = ca.vertcat(Y, ca.vec(R_e), V)
    vals = ca.vertcat(model.h[:m_t], ca.vec(model.R), model.J @ model.dq)
    sub = lambda ex: ca.substitute(ex, syms, vals)
    return {k: sub(x) for k, x in coords.items()}, {
        "Jhat_dq": sub(F), "J_hat": sub(J_hat), "Jhat_dot_dq": sub(Jhat_dot_dq), "theta_dot": sub(dtheta),
        "de_perp": sub(de_perp)}


def feedback_law(model: Model, c, theta_s, theta_star, e_perp, v, tau_ext, c_r=None, n_ref=None):
    """(30): tau = n - tau_ext + D J_hat^-1 (v - J_hat-dot dq).

    theta_star and e_perp are symbols; J_hat-dot dq is the time derivative of
    J_hat(q, theta*, e_perp) dq along the motion with ddq = 0, through q (dq),
    theta* (theta-dot* of (14)) and e_perp (e_perp-dot = e_perp' theta-dot*, (7)),
    all by CasADi's jtimes. Without a tool rotation it is taken by the product rule,
    L-dot (J dq) + L (J-dot dq) with L of (25), so that the model's J-dot dq (which n of
    (1a) shares, and which a model may derive from its own structure) is not differentiated
    again through J.

    With a tool rotation (model.R, m_r = 3) the rotational rows are zeta2 = zeta1-dot (22'),
    the time derivative of (21') through q and theta* (theta-dot* of (14)); J_hat (25') is
    then d(J_hat dq)/d(dq), square since theta-dot* is linear in dq, and J_hat-dot dq is taken
    through the tool's pose and twist with the model's J-dot dq (tool_rotation_terms). Where the
    model gives its inverse dynamics (an arm: Newton-Euler along the chain), D ddq + n of (30)
    is that recursion at ddq = J_hat^-1 (v - J_hat-dot dq), without forming D.

    A redundant arm (model.h_n) adds the rows of its extra output's error y_n - n_ref(theta*)
    (with_redundancy_rows); n_ref: its reference, an expression of theta_star.
    """
    if model.R is not None:
        coords, t = tool_rotation_terms(model, c, theta_s, theta_star, e_perp, c_r)
        if model.h_n is not None:
            t = with_redundancy_rows(model, t, n_ref, (c, theta_s, theta_star))
        zeta, angle = rotational_output(model, c_r, theta_s, theta_star)  # (21')
        J_hat_f = JhatFactor(t["J_hat"])
        a = J_hat_f.solve(v - t["Jhat_dot_dq"])
        tau = model.inverse_dynamics(a) - tau_ext if model.inverse_dynamics else model.n - tau_ext + model.D @ a  # (30)
        return {"tau": tau, "J_hat_factor": J_hat_f, **t, **coords, "zeta": zeta, "rot_error": angle}
    y_t = model.h[: model.m_t]
    coords = path_coordinates(y_t, c, theta_s, theta_star, e_perp)
    dy_t = (model.J @ model.dq)[: model.m_t]
    dtheta = theta_star_dot(y_t, dy_t, c, theta_s, theta_star)  # (14)
    de_perp = e_perp_prime(e_perp, c, theta_s, theta_star) * dtheta  # (7)
    extra = [(theta_star, dtheta), (e_perp, de_perp)]
    J_hat = J_hat_of(model, coords["E"])
    Jhat_dq = J_hat @ model.dq  # = [eta2, xi2, xi4, dy_r] by (16), (19), (20), (22)
    # J_hat-dot dq = L-dot (J dq) + L (J-dot dq): the time derivative of L(q, theta*, e_perp) w
    # with w = J dq held, plus L times the model's J-dot dq (which n of (1a) shares)
    L, w = L_of(model, coords["E"]), ca.SX.sym("J_dq", model.m)
    Jhat_dot_dq = (ca.substitute(model.time_derivative(L @ w, extra=extra), w, model.J @ model.dq)
                   + L @ model.Jdot_dq())
    J_hat_f = JhatFactor(J_hat)
    tau = model.n - tau_ext + model.D @ J_hat_f.solve(v - Jhat_dot_dq)  # (30)
    return {
        "tau": tau, "J_hat": J_hat, "J_hat_factor": J_hat_f, "Jhat_dq": Jhat_dq, "Jhat_dot_dq": Jhat_dot_dq,
        "theta_dot": dtheta, "de_perp": de_perp, **coords,
    }


def with_redundancy_rows(model: Model, t, n_ref=None, path=None):
    """A redundant arm's extra output as the last rows of J_hat: the error e_n = y_n - n_ref(theta*)
    of y_n = h_n(q) from its reference along the path (n_ref None: a constant). J_n = dh_n/dq,
    J_hat dq gains e_n-dot = J_n dq - n_ref' theta-dot* and J_hat-dot dq its time derivative along
    the motion with ddq = 0 (all by CasADi: reference_rows), so that J_hat is square (m x m), (30)
    stays exact and the reference's time derivatives are the ones theta*'s progress gives.
    path: (c, theta_s, theta_star) of theta-dot* (14). "dy_n": J_n dq, the output's own rate."""
    J_n = ca.densify(ca.jacobian(model.h_n, model.q))  # dense: every output of J_hat has m x m entries
    dy_n = J_n @ model.dq
    row, rate, rate_dot = J_n, dy_n, model.time_derivative(dy_n)
    if n_ref is not None:
        G = reference_rows(model, n_ref, *path)
        row, rate, rate_dot = row - G["J"], rate - G["rate"], rate_dot - G["rate_dot"]
    return {**t, "J_hat": ca.vertcat(t["J_hat"], row), "Jhat_dq": ca.vertcat(t["Jhat_dq"], rate),
            "Jhat_dot_dq": ca.vertcat(t["Jhat_dot_dq"], rate_dot), "dy_n": dy_n}


def reference_rows(model: Model, n_ref, c, theta_s, theta_star):
    """A reference n_ref(theta*) of the extra output as the path's progress moves it: its rate
    G = n_ref'(theta*) theta-dot* (n_ref' by CasADi, theta-dot* of (14)), a function of the tool's
    position y_t, its twist V = J dq and theta*, linear in V; its row dG/dV J of J_hat and, along
    the motion with ddq = 0, G-dot = dG/dy_t v + dG/dV J-dot dq + dG/dtheta* theta-dot* (jtimes:
    n_ref'' theta-dot*^2 + n_ref' theta-ddot*), as tool_rotation_terms does for the orientation."""
    m_t = model.m_t
    Y, V = ca.SX.sym("y_t", m_t), ca.SX.sym("J_dq", model.J.shape[0])
    dtheta = theta_star_dot(Y, V[:m_t], c, theta_s, theta_star)  # (14)
    G = ca.jacobian(n_ref, theta_star) * dtheta
    J = ca.jacobian(G, V) @ model.J
    G_dot = ca.jtimes(G, ca.vertcat(Y, V, theta_star), ca.vertcat(V[:m_t], model.Jdot_dq(), dtheta))
    syms, vals = ca.vertcat(Y, V), ca.vertcat(model.h[:m_t], model.J @ model.dq)
    return {k: ca.substitute(x, syms, vals) for k, x in (("J", J), ("rate", G), ("rate_dot", G_dot))}


class JhatFactor:
    """J_hat^-1 b, J_hat^-T c and the Hadamard ratio of J_hat from one factorisation.

    Above 3 x 3 (an arm's 6 x 6): A = L Q by modified Gram-Schmidt on the rows (L lower
    triangular, the rows of Q orthonormal), so A^-1 b = Q^T L^-1 b, A^-T c = L^-T Q c and
    |det A| = prod L_ii: the law (30), the projected wrench (34) and the SINGULAR test share
    it instead of two symbolic solves and a third Gram-Schmidt. Up to 3 x 3 (the DELTA): CasADi's
    solve and the cofactor determinant. Near a singular J_hat (Hadamard ratio below
    hadamard_min) the step takes its safe output whatever the solves give."""

    def __init__(self, A):
        self.A = A
        self.n = A.shape[0]
        self.L = self.Q = None
        if self.n > 3:
            L, rows = ca.SX.zeros(self.n, self.n), []
            for i in range(self.n):
                u = A[i, :].T
                for j, b in enumerate(rows):
                    L[i, j] = ca.dot(b, u)
                    u = u - L[i, j] * b
                L[i, i] = ca.norm_2(u)
                rows.append(u / ca.fmax(L[i, i], 1e-300))
            self.L, self.Q = L, ca.horzcat(*rows).T

    def solve(self, b):
        """A^-1 b."""
        if self.L is None:
            return ca.solve(self.A, b)
        z = []
        for i in range(self.n):  # L z = b
            z.append((b[i] - sum((self.L[i, j] * z[j] for j in range(i)), 0)) / self.L[i, i])
        return self.Q.T @ ca.vertcat(*z)

    def solve_transposed(self, c):
        """A^-T c."""
        if self.L is None:
            return ca.solve(self.A.T, c)
        w, x = self.Q @ c, [None] * self.n
        for i in reversed(range(self.n)):  # L^T x = Q c
            x[i] = (w[i] - sum((self.L[j, i] * x[j] for j in range(i + 1, self.n)), 0)) / self.L[i, i]
        return ca.vertcat(*x)

    def hadamard(self):
        """|det A| / prod of row norms (hadamard_ratio): prod L_ii / ||a_i||, each factor in
        [0, 1] and scale-free per row (rows may carry other units, m/s and rad/s)."""
        if self.L is None:
            return hadamard_ratio(self.A)
        ratio = 1
        for i in range(self.n):
            ratio = ratio * self.L[i, i] / ca.fmax(ca.norm_2(self.A[i, :].T), 1e-300)
        return ratio


def hadamard_ratio(A):
    """|det A| / prod of row norms: 1 for orthogonal rows, 0 for a singular matrix. Up to 3 x 3
    by the cofactor determinant; larger (n! terms) by JhatFactor's Gram-Schmidt."""
    if A.shape[0] > 3:
        return JhatFactor(A).hadamard()
    prod = 1
    for i in range(A.shape[0]):
        prod = prod * ca.norm_2(A[i, :].T)
    return ca.fabs(ca.det(A)) / ca.fmax(prod, 1e-300)
