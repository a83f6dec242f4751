"""The description of one robot's generated folder: its names (the C translation unit's
basename, the shared library, each function's role), the vector layouts it exposes, and the
meta JSON <robot>_meta.json that gives the Python runtime all of it (with each function's
inputs, outputs and operation counts)."""
from __future__ import annotations

import casadi as ca

from . import reference
from .functions import SWITCHES
from .layout import CASADI_INT, NEWTON_ITERS, NSEG_MAX, PATH_INFO, PLANT_SUBSTEPS, fault_mask
from .robots.spec import RobotSpec


def basename(spec: RobotSpec) -> str:
    """The C translation unit's name: <robot>_functions.c and .h."""
    return f"{spec.name}_functions"


# roles generated into a translation unit of their own, <robot>_<unit>.c/.h: the arm's fast plant
# is half of an arm's generated C and only the simulation uses it, so that embedding, FMUs and
# the fuzz and soak harnesses, which compile <robot>_functions.c, do not compile it
SEPARATE_UNITS = {"plant_step_fast": "fast_plant"}


def unit_of(spec: RobotSpec, role_name: str) -> str:
    """The translation unit (file name without .c) a role's C is in."""
    unit = SEPARATE_UNITS.get(role_name)
    return f"{spec.name}_{unit}" if unit else basename(spec)


def split_units(spec: RobotSpec, functions) -> dict:
    """{unit: [functions]} in the functions' order, the controller's unit first."""
    units = {basename(spec): []}
    for f in functions:
        units.setdefault(unit_of(spec, role(spec, f)), []).append(f)
    return units


def layouts(spec: RobotSpec):
    """Every vector layout the generated code exposes, with the suffix of its #defines."""
    L = spec.layouts
    out = [(L.state, "X"), (L.ref, "REF"), (L.ctrl, "P"), (PATH_INFO, "PATH_INFO"), (L.diag, "DIAG"),
           (spec.params, "ROBOT"), (reference.REF_PARAMS, "PREF")]
    if "contact" in spec.info:
        out.append((spec.info["contact"], "CONTACT"))
    return out


def library_name(spec: RobotSpec) -> str:
    """The shared library `pfcgen build` makes of the folder."""
    return f"libpfcgen_{spec.name}.so"


def role(spec: RobotSpec, f) -> str:
    """A function's role: its name without the robot prefix (pfc_step, fk, plant_step, ...)."""
    assert f.name().startswith(spec.prefix), f.name()
    return f.name()[len(spec.prefix):]


def meta(spec: RobotSpec, functions):
    """<robot>_meta.json's content: the robot, the compile-time sizes, layouts, status bits, the
    robot's constant data (spec.info) and every function by role with its inputs, outputs and
    operation counts."""
    m = spec.model
    extra = {k: v for k, v in spec.info.items() if k != "contact"}
    return {
        "robot": {"name": spec.name, "family": spec.family, "m": m.m, "m_t": m.m_t, "m_r": m.m_r,
                  "f_size": spec.f_size, "units": spec.units, "nominal_q": [float(v) for v in spec.nominal_q],
                  "symbol_prefix": spec.prefix, "macro_prefix": spec.name.upper() + "_",
                  "library": library_name(spec), "basename": basename(spec),
                  "sources": [f"{u}.c" for u in split_units(spec, functions)]},
        "casadi_version": ca.__version__,
        "casadi_int": CASADI_INT,
        "nseg_max": NSEG_MAX,
        "newton_iters": NEWTON_ITERS,
        "plant_substeps": PLANT_SUBSTEPS,
        "layouts": {lay.name: lay.to_json() for lay, _ in layouts(spec)},
        "status_bits": {n: {"bit": b, "fault": f, "doc": d} for n, (b, f, d) in spec.layouts.status_bits().items()},
        "fault_mask": fault_mask(),
        **extra,
        "functions": {
            role(spec, f): {
                "symbol": f.name(),
                "source": unit_of(spec, role(spec, f)) + ".c",
                "inputs": [[f.name_in(i), f.size1_in(i), f.size2_in(i)] for i in range(f.n_in())],
                "outputs": [[f.name_out(i), f.size1_out(i), f.size2_out(i)] for i in range(f.n_out())],
                "sx_ops": _op_count(f),
                "sx_ops_compliance": _op_count(f, compliance=True),
                "sx_ops_rare": _op_count(f, rare=True, compliance=True),
            }
            for f in functions
        },
    }


def _op_count(f, rare=False, compliance=False):
    """Scalar operations of one evaluation: SX instructions, summed through the calls of an
    MX function (a mapaccum over N counts N times its body); through a branch (functions.SWITCHES)
    the one taken in position mode (compliance=True: in compliance mode) and in the common case
    (rare=True: the rare one, a non-finite input or output, a Newton iterate leaving its segment,
    the ZOH not given in p_ctrl, Newton's last step where the one before it was not converged)."""
    if f.is_a("SXFunction"):
        if f.name() == "pfc_output_clean" and not rare:  # the C guard runs it only on the rare path
            return 0
        return int(f.n_instructions())
    if f.name() in SWITCHES:
        if_true, if_false, kind = SWITCHES[f.name()]
        taken = if_true if (compliance if kind == "mode" else not rare) else if_false
        taken = if_false if kind in ("force", "shape") else taken  # force mode has a law of its own; shape:
        # the plate's branch of an arm's plant (a cylinder's or sphere's is the other)
        return 1 + _op_count(taken, rare, compliance)
    total = 0
    for k in range(f.n_instructions()):
        if f.instruction_id(k) == ca.OP_CALL:
            total += _op_count(f.instruction_MX(k).which_function(), rare, compliance)
        else:
            total += 1
    return total
