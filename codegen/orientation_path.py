"""Orientation along the path, sigma_R(theta), as runtime data, and rotational error primitives.

The orientation is a quartic C^3 spline q_s(theta) of sign-aligned unit quaternion keys
[x, y, z, w] at the position spline's knots (runtime/path.py, Path.from_poses), normalised
where it is evaluated: sigma_R(theta) = R(q_s / |q_s|), C^3 wherever |q_s| > 0 (the runtime
checks min |q_s| > 0.5). Its table is one more input of the generated code:
  path_quat (20 NSEG_MAX)  per segment s, per component c (x, y, z, w), power j = 0..4:
                           path_quat[20 s + 5 c + j] = coefficient of (theta - theta_s)^j
The segment of theta is the position's (spline_path.lookup_segment): same knots.

Rotational errors act on R_de = sigma_R(theta*)^T R_e (ARMS.md, "Orientation errors"):
quat_vec(R_de) is the vector part eps of its unit quaternion with eta >= 0, smooth below
180 degrees of error, where eps-dot = 1/2 (eta I - S(eps)) w for R_de-dot = S(w) R_de.
"""
from __future__ import annotations

import casadi as ca

from .functions import function
from .layout import NSEG_MAX
from .spline_path import segment_block

N_COEF_R = 20  # 4 quaternion components x 5 powers
ETA_MIN = 1e-12  # guards eps = vee(R - R^T) / (4 eta) at exactly 180 degrees (eps undefined there)


def vee(W):
    """Axial vector of the skew-symmetric part of a 3x3 matrix: vee(S(w)) = w."""
    return 0.5 * ca.vertcat(W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1])


def quat_matrix(q):
    """Rotation matrix of q / |q| for any nonzero 4-vector q = [x, y, z, w]: the homogeneous
    form ((w^2 - v^T v) I + 2 v v^T + 2 w S(v)) / (q^T q), no square root."""
    v, w = q[:3], q[3]
    S = ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))
    return ((w * w - ca.dot(v, v)) * ca.DM.eye(3) + 2 * (v @ v.T) + 2 * w * S) / ca.dot(q, q)


def segment_quaternion(c_r, theta_s, theta):
    """Raw (not normalised) quaternion q_s(theta) of one segment's 20 coefficients."""
    t = theta - theta_s
    powers = ca.vertcat(1, t, t ** 2, t ** 3, t ** 4)
    C = ca.reshape(c_r, 5, 4)  # column c holds the 5 powers of component c
    return C.T @ powers


def _orientation_function():
    c_r, ths, th = ca.SX.sym("c_r", N_COEF_R), ca.SX.sym("theta_s"), ca.SX.sym("theta")
    R = quat_matrix(segment_quaternion(c_r, ths, th))
    dR = ca.reshape(ca.jacobian(ca.vec(R), th), 3, 3)
    omega = vee(dR @ R.T)  # R' R^T is skew on SO(3); vee of its skew part
    return function("path_orientation", [c_r, ths, th], [R, omega],
                    ["c_r", "theta_s", "theta"], ["sigma_R", "omega_sigma"])


_ORIENTATION = []


def _orientation(c_r, theta_s, theta):
    if not _ORIENTATION:
        _ORIENTATION.append(_orientation_function())
    return _ORIENTATION[0](c_r, theta_s, theta)


def sigma_R(c_r, theta_s, theta):
    """sigma_R(theta) = R(q_s / |q_s|); the arguments may be any SX expressions."""
    return _orientation(c_r, theta_s, theta)[0]


def omega_sigma(c_r, theta_s, theta):
    """Angular velocity of sigma_R per unit theta in world axes, vee(sigma_R' sigma_R^T), with
    sigma_R' by CasADi differentiation; omega_d = omega_sigma(theta*) theta*-dot."""
    return _orientation(c_r, theta_s, theta)[1]


def lookup_quat(idx, path_quat):
    """The 20 coefficients of segment idx (MX, idx from spline_path.lookup_segment)."""
    return segment_block(path_quat, 0, N_COEF_R, idx)


def quat_table_symbol(kind=ca.MX):
    return kind.sym("path_quat", N_COEF_R * NSEG_MAX)


# -- rotational error primitives on R_de = sigma_R^T R_e ----------------------------------------
def quat_scalar(R):
    """eta = 1/2 sqrt(1 + tr R) >= 0, the scalar part of the unit quaternion of R (fmax guards
    rounding below zero at 180 degrees)."""
    return 0.5 * ca.sqrt(ca.fmax(1 + ca.trace(R), 0))


def quat_vec(R):
    """eps = vee(R - R^T) / (4 eta), the vector part of the unit quaternion of R with eta >= 0:
    branch-free, smooth for rotation angles below 180 degrees (eps is undefined at 180)."""
    eta = quat_scalar(R)
    return ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]) / (4 * ca.fmax(eta, ETA_MIN))


def rotation_angle(R):
    """Rotation angle of R in [0, pi], 2 atan2(|eps|, eta) (not differentiable at 0, like a
    norm: for limits and diagnostics). |eps| = sin(angle/2) from vee(R - R^T) / (4 eta) up to
    120 degrees (eta >= 1/2; accurate at small angles), from 1/2 sqrt(3 - tr R) beyond (where
    vee(R - R^T) -> 0: accurate up to 180 degrees, at which R fixes the angle only to the square
    root of the rounding error, about 1e-8 rad)."""
    eta = quat_scalar(R)
    s_small = ca.norm_2(quat_vec(R))
    s_large = 0.5 * ca.sqrt(ca.fmax(3 - ca.trace(R), 0))
    return 2 * ca.atan2(ca.if_else(eta >= 0.5, s_small, s_large), eta)
