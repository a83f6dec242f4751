"""How the generator builds a named casadi.Function: with input/output names and common
subexpression elimination (the same path derivatives are needed by several equations; cse merges
them), and a branch between two of them (a CasADi Switch, i.e. a C if/else), recorded so that the
meta's operation count can follow each branch."""
from __future__ import annotations

import casadi as ca

OPTIONS = {"cse": True}


def function(name, inputs, outputs, names_in=None, names_out=None):
    if names_in is None:
        return ca.Function(name, inputs, outputs, OPTIONS)
    return ca.Function(name, inputs, outputs, names_in, names_out, OPTIONS)


SWITCHES: dict = {}  # name of a generated branch (CasADi Switch) -> (if 1, if 0, kind)


def switch(name, if_true, if_false, kind="rare"):
    """A C if/else between two functions of the same signature, if_true where the condition is
    1. kind "rare": if_false is the rare branch; "mode": if_true is compliance mode; "force":
    if_true is force mode (the counts follow if_false, the other modes); "shape": if_true is an
    arm plant's curved workpiece (the counts follow if_false, the plate). Recorded so that the
    operation count can follow each branch."""
    SWITCHES[name] = (if_true, if_false, kind)
    return ca.Function.if_else(name, if_true, if_false)
