"""Recursions along a serial chain (urdf_chain.Chain) as CasADi expressions, in world axes.

- kinematics: one forward recursion from the base to the tool of every body's pose, angular
  velocity, the velocity of its joint origin and the accelerations of both at a given joint
  acceleration (ddq = 0: the bias accelerations); at the tool its pose, the Jacobian J = [J_t;
  J_omega] (2) in ADAM's MIXED representation (the origin's velocity and the angular velocity, world
  axes) and J-dot dq, the tool origin's classical acceleration and the angular acceleration at
  ddq = 0 (Pinocchio's LOCAL_WORLD_ALIGNED frame acceleration).
- inverse_dynamics: the recursive Newton-Euler algorithm on that recursion, tau = D(q) ddq +
  C(q, dq) dq + g(q) (1a), without forming D.
- mass_matrix: D(q) by the composite rigid bodies, and ltdl / ltdl_solve, its factorisation
  D = L^T diag(d) L along the chain (Featherstone's LTDL: from the tool back to the base, no fill).

Every derivative is CasADi's where one is taken; these recursions are the rigid-body algorithms
themselves (the same quantities as ADAM's and Pinocchio's to rounding; tests/test_arm_dynamics.py;
ltdl / ltdl_solve through the fast plant, tests/test_arm_fast_plant.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .urdf_chain import Chain


def _dm(a) -> ca.DM:
    return ca.DM(np.asarray(a, dtype=float))


def axis_rotation(axis, c, s):
    """Rotation about a unit axis by the angle with cosine c and sine s (Rodrigues); the
    entries that are 0 or 1 for a coordinate axis stay constants."""
    x, y, z = (float(v) for v in axis)
    t = 1 - c
    return ca.vertcat(ca.horzcat(c + x * x * t, x * y * t - z * s, x * z * t + y * s),
                      ca.horzcat(y * x * t + z * s, c + y * y * t, y * z * t - x * s),
                      ca.horzcat(z * x * t - y * s, z * y * t + x * s, c + z * z * t))


@dataclass
class BodyState:
    """One body in world axes: rotation R, joint origin p, joint axis z, angular velocity w,
    velocity v of the joint origin, angular acceleration dw, acceleration a of the joint origin
    (at the recursion's joint acceleration)."""

    R: ca.SX
    p: ca.SX
    z: ca.SX
    w: ca.SX
    v: ca.SX
    dw: ca.SX
    a: ca.SX


@dataclass
class Kinematics:
    """kinematics()'s result: the bodies and the tool's pose, twist, J and acceleration."""

    bodies: list
    h: ca.SX  # tool origin (1b)
    R: ca.SX  # tool rotation, world <- tool
    J: ca.SX  # 6 x m, [J_t; J_omega]
    twist: ca.SX  # [v; omega] of the tool (J dq)
    accel: ca.SX  # [classical acceleration; angular acceleration] of the tool at the given ddq


def kinematics(chain: Chain, q, dq, ddq=None, base_accel=None, trig=None) -> Kinematics:
    """The forward recursion (ddq = None: zero, the bias accelerations, so that accel = J-dot dq;
    base_accel: a linear acceleration of the base, e.g. -gravity for the Newton-Euler terms;
    trig: (cos q, sin q) as expressions to use for the revolute joints, e.g. auxiliary symbols;
    default cos(q), sin(q))."""
    cos_q, sin_q = trig if trig is not None else (ca.cos(q), ca.sin(q))
    R, p = ca.SX.eye(3), ca.SX.zeros(3)
    w, v, dw = ca.SX.zeros(3), ca.SX.zeros(3), ca.SX.zeros(3)
    a = ca.SX.zeros(3) if base_accel is None else base_accel
    bodies = []
    for k, b in enumerate(chain.bodies):
        r = R @ _dm(b.r)  # joint origin relative to the previous one
        w_x_r = ca.cross(w, r)
        a = a + ca.cross(dw, r) + ca.cross(w, w_x_r)
        v = v + w_x_r
        p = p + r
        R = R @ _dm(b.C)
        z = R @ _dm(b.axis)
        qd, qdd = dq[k], (0 if ddq is None else ddq[k])
        if b.kind == "revolute":
            R = R @ axis_rotation(b.axis, cos_q[k], sin_q[k])
            dw = dw + ca.cross(w, z) * qd + z * qdd
            w = w + z * qd
        else:  # prismatic: the origin moves along z
            p = p + z * q[k]
            a = a + ca.cross(dw, z * q[k]) + ca.cross(w, ca.cross(w, z * q[k])) + 2 * ca.cross(w, z) * qd + z * qdd
            v = v + ca.cross(w, z * q[k]) + z * qd
        bodies.append(BodyState(R, p, z, w, v, dw, a))
    r = R @ _dm(chain.tool_p)
    h = p + r
    v_t = v + ca.cross(w, r)
    a_t = a + ca.cross(dw, r) + ca.cross(w, ca.cross(w, r))
    cols = []
    for b, s in zip(chain.bodies, bodies):
        cols.append(ca.vertcat(ca.cross(s.z, h - s.p), s.z) if b.kind == "revolute" else ca.vertcat(s.z, ca.SX.zeros(3)))
    return Kinematics(bodies, h, R @ _dm(chain.tool_R), ca.horzcat(*cols), ca.vertcat(v_t, w), ca.vertcat(a_t, dw))


def inverse_dynamics(chain: Chain, q, dq, ddq, gravity, trig=None):
    """tau = D ddq + C dq + g(q) (1a) by Newton-Euler: the forward recursion at ddq with the base
    accelerated by -gravity (a 3-vector, world axes), then each body's inertial force and moment
    at its centre of mass, summed from the tool back to the base."""
    kin = kinematics(chain, q, dq, ddq, base_accel=-gravity, trig=trig)
    f, n, p_next = ca.SX.zeros(3), ca.SX.zeros(3), None
    taus = []
    for b, s in reversed(list(zip(chain.bodies, kin.bodies))):
        if p_next is not None:
            n = n + ca.cross(p_next - s.p, f)  # moment of the outer bodies' force about this origin
        if b.mass > 0:
            c = s.R @ _dm(b.com)  # centre of mass relative to the joint origin
            a_c = s.a + ca.cross(s.dw, c) + ca.cross(s.w, ca.cross(s.w, c))
            w_b, dw_b = s.R.T @ s.w, s.R.T @ s.dw  # body axes: the inertia is constant there
            I = _dm(b.inertia)
            F = b.mass * a_c
            f = f + F
            n = n + ca.cross(c, F) + s.R @ (I @ dw_b + ca.cross(w_b, I @ w_b))
        taus.append(ca.dot(s.z, n) if b.kind == "revolute" else ca.dot(s.z, f))
        p_next = s.p
    return ca.vertcat(*reversed(taus))


def mass_matrix(chain: Chain, kin: Kinematics):
    """D(q) (1a) by the composite rigid bodies: the spatial inertia of the bodies k..n about the
    world origin (world axes) accumulated from the tool back to the base, D_ij = S_i^T I^c_j S_j
    (i <= j) with S_j the joint's motion axis as a world Plücker vector [z; p x z] (revolute) or
    [0; z] (prismatic). kin: any recursion at q (velocities unused)."""
    m_c, h_c, I_c = 0, ca.SX.zeros(3), ca.SX.zeros(3, 3)  # composite: mass, first moment, inertia about 0
    S, F = [], []
    for b, s in reversed(list(zip(chain.bodies, kin.bodies))):
        if b.mass > 0:
            c = s.p + s.R @ _dm(b.com)
            I_w = s.R @ _dm(b.inertia) @ s.R.T
            m_c = m_c + b.mass
            h_c = h_c + b.mass * c
            I_c = I_c + I_w + b.mass * (ca.dot(c, c) * ca.SX.eye(3) - c @ c.T)
        if b.kind == "revolute":
            w_j, v_j = s.z, ca.cross(s.p, s.z)
        else:
            w_j, v_j = ca.SX.zeros(3), s.z
        # I^c S_j: the moment about 0 and the force of the composite body moving with S_j
        n_j = I_c @ w_j + ca.cross(h_c, v_j)
        f_j = m_c * v_j - ca.cross(h_c, w_j)
        S.append(ca.vertcat(w_j, v_j))
        F.append(ca.vertcat(n_j, f_j))
    S, F = S[::-1], F[::-1]
    m = len(S)
    D = ca.SX.zeros(m, m)
    for j in range(m):
        for i in range(j + 1):
            D[i, j] = ca.dot(S[i], F[j])
            D[j, i] = D[i, j]
    return D


def ltdl(D):
    """D = L^T diag(d) L with L unit lower triangular, eliminated from the last joint to the first
    (Featherstone's LTDL: along a chain's parent order it fills nothing in); returns (L, d)."""
    m = D.shape[0]
    A = [[D[i, j] for j in range(m)] for i in range(m)]
    d = [None] * m
    for k in reversed(range(m)):
        d[k] = A[k][k]
        for i in range(k):
            A[k][i] = A[k][i] / d[k]  # L_ki
        for i in range(k):
            for j in range(i + 1):
                A[i][j] = A[i][j] - A[k][i] * A[k][j] * d[k]
                A[j][i] = A[i][j]
    L = ca.SX.eye(m)
    for k in range(m):
        for i in range(k):
            L[k, i] = A[k][i]
    return L, ca.vertcat(*d)


def ltdl_solve(L, d, b):
    """D^-1 b from D = L^T diag(d) L: L^T y = b (from the last row up), then x = L^-1 (y / d)."""
    m = L.shape[0]
    y = [None] * m
    for k in reversed(range(m)):
        y[k] = b[k] - sum((L[j, k] * y[j] for j in range(k + 1, m)), 0)
    x = [None] * m
    for k in range(m):
        x[k] = y[k] / d[k] - sum((L[k, j] * x[j] for j in range(k)), 0)
    return ca.vertcat(*x)
