"""Position controller (49) with integral action and inner loop (36) of the compliance control."""
from __future__ import annotations

import casadi as ca


def position_control(e, de, dd_ref, z, a0, a1, a2):
    """(49): v = ddy^p - a2 de - a1 e - a0 z, z the integral of e."""
    return dd_ref - a2 * de - a1 * e - a0 * z


def inner_loop(e, de, dd_ref, a1, a2):
    """(36): v = ddy^p - a2 de - a1 e (no integral action)."""
    return dd_ref - a2 * de - a1 * e
