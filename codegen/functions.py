"""One way to build a named casadi.Function: with input/output names and common subexpression
elimination (the same path derivatives are needed by several equations; cse merges them)."""
from __future__ import annotations

import casadi as ca

OPTIONS = {"cse": True}


def function(name, inputs, outputs, names_in=None, names_out=None):
    if names_in is None:
        return ca.Function(name, inputs, outputs, OPTIONS)
    return ca.Function(name, inputs, outputs, names_in, names_out, OPTIONS)
