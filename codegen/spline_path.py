"""Piecewise quartic path (47) as runtime data, and its derivatives by CasADi.

The path table is an input of the generated code (so a new path needs no
regeneration):
  path_knots  (NSEG_MAX+1)  knots theta_0 < ... < theta_l, padded increasing after theta_l
  path_arclen (NSEG_MAX+1)  arc length from theta_0 to each knot
  path_coeffs (15 NSEG_MAX) per segment s, per axis a (x, y, z), power j = 0..4:
                            path_coeffs[15 s + 5 a + j] = a_{j,s}, b_{j,s}, c_{j,s} of (47b)
  path_info   PATH_INFO layout (n_seg, closed, theta_0, theta_end, length)
"""
from __future__ import annotations

import casadi as ca

from .functions import function

from .layout import NSEG_MAX, PATH_INFO

N_COEF = 15  # 3 axes x 5 powers


def segment_sigma(c, theta_s, theta):
    """sigma_s(theta) of (47b) for one segment's 15 coefficients."""
    t = theta - theta_s
    powers = ca.vertcat(1, t, t ** 2, t ** 3, t ** 4)
    C = ca.reshape(c, 5, 3)  # column a holds the 5 powers of axis a
    return C.T @ powers


def _segment_derivatives_function():
    c, ths, th = ca.SX.sym("c", N_COEF), ca.SX.sym("theta_s"), ca.SX.sym("theta")
    s0 = segment_sigma(c, ths, th)
    s1 = ca.jacobian(s0, th)
    s2 = ca.jacobian(s1, th)
    s3 = ca.jacobian(s2, th)
    return function("path_segment", [c, ths, th], [s0, s1, s2, s3])


_SEGMENT = []


def sigma_derivatives(c, theta_s, theta):
    """sigma and its first three derivatives by CasADi differentiation with respect to
    theta; the arguments may be any SX expressions (the function is inlined)."""
    if not _SEGMENT:
        _SEGMENT.append(_segment_derivatives_function())
    return tuple(_SEGMENT[0](c, theta_s, theta))


def info(path_info, name):
    return path_info[PATH_INFO.index(name)]


def wrap_theta(theta, path_info):
    """Closed path: theta into [theta_0, theta_end); open path: clamp into [theta_0, theta_end]."""
    th0, th1 = info(path_info, "theta_0"), info(path_info, "theta_end")
    period = th1 - th0
    wrapped = theta - period * ca.floor((theta - th0) / period)
    clamped = ca.fmin(ca.fmax(theta, th0), th1)
    return ca.if_else(info(path_info, "closed") > 0.5, wrapped, clamped)


def lookup_segment(theta, knots, coeffs, path_info):
    """Segment of theta (MX): index, its 15 coefficients and its first knot.

    Binary search over the knot table (bounded work), index clamped to the used
    segments so that theta_end itself belongs to the last one; n_seg's integer part counts
    (a fractional n_seg selects the same segment for every block of a table).
    """
    idx = ca.low(knots, theta, {"lookup_mode": "binary"})  # in [0, NSEG_MAX - 1], never NaN
    idx = ca.fmax(0, ca.fmin(idx, ca.floor(info(path_info, "n_seg")) - 1))  # fmin/fmax ignore a NaN n_seg
    return idx, segment_block(coeffs, 0, N_COEF, idx), knots[idx]


def segment_block(table, offset: int, n: int, idx):
    """table[offset + idx n : offset + (idx + 1) n] (MX, idx from lookup_segment: an integer in
    [0, NSEG_MAX - 1], and the table holds NSEG_MAX blocks of n from offset on): one pointer
    offset in C, where an index vector took a conversion and a bounds test per entry."""
    return table.get_nz(False, ca.Slice(offset, offset + n), idx * n)


def table_symbols(kind=ca.MX):
    return (kind.sym("path_knots", NSEG_MAX + 1), kind.sym("path_arclen", NSEG_MAX + 1),
            kind.sym("path_coeffs", N_COEF * NSEG_MAX), kind.sym("path_info", PATH_INFO.size))
