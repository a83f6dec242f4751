"""Generator: every result is a named casadi.Function, written as C into generated/.

Writes
  generated/pfcgen_functions.c/.h  CasADi's C for all functions (one translation unit)
  generated/pfcgen.h                the documented header: sizes, layouts, status bits
  generated/pfcgen_meta.json        the same tables for the Python runtime
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
from pathlib import Path

import casadi as ca

from .functions import function

from . import contact, delta_robot, plant, reference, step
from .frame import e_perp_prime
from .layout import (CASADI_INT, CONTROL, DIAG, NEWTON_ITERS, NSEG_MAX, PATH_INFO, PLANT_SUBSTEPS,
                     REFERENCE, STATE, STATUS_BITS, fault_mask)
from .spline_path import N_COEF, lookup_segment, sigma_derivatives, table_symbols
from .feedback_law import feedback_law

BASENAME = "pfcgen_functions"
# every vector layout the generated code exposes, with the prefix of its #defines in pfcgen.h
LAYOUTS = ((STATE, "PFC_X"), (REFERENCE, "PFC_REF"), (CONTROL, "PFC_P"), (PATH_INFO, "PFC_PATH_INFO"),
           (DIAG, "PFC_DIAG"), (delta_robot.ROBOT, "PFC_ROBOT"), (reference.REF_PARAMS, "PFC_PREF"),
           (contact.CONTACT, "PFC_CONTACT"))
CODEGEN_OPTIONS = {"with_header": True, "casadi_int": CASADI_INT, "casadi_real": "double"}


def robot_functions(model):
    q, dq, p = model.q, model.dq, model.params
    y = ca.SX.sym("y", 3)
    q_ik, disc_ik = delta_robot.inverse_kinematics(y)
    r = model.resolve
    return [
        function("delta_fk", [q], [r(model.h), model.valid], ["q"], ["y", "valid"]),
        function("delta_ik", [y], [q_ik, disc_ik], ["y"], ["q", "valid"]),
        function("delta_jacobian", [q], [r(model.J)], ["q"], ["J"]),
        function("delta_Jdot_dq", [q, dq], [r(model.Jdot_dq())], ["q", "dq"], ["Jdot_dq"]),
        function("delta_mass_matrix", [q, p], [r(model.D)], ["q", "p_robot"], ["D"]),
        function("delta_bias", [q, dq, p], [r(model.n)], ["q", "dq", "p_robot"], ["n"]),
    ]


def path_functions(model):
    """path_eval (sigma and its derivatives at theta) and pfc_jhat (J_hat, J_hat dq, J_hat-dot dq)."""
    knots, arclen, coeffs, p_info = table_symbols(ca.MX)
    theta = ca.MX.sym("theta")
    c_s, ths_s, th_s = ca.SX.sym("c", N_COEF), ca.SX.sym("theta_s"), ca.SX.sym("theta")
    seg = function("path_segment", [c_s, ths_s, th_s], list(sigma_derivatives(c_s, ths_s, th_s)))
    _, c, ths = lookup_segment(theta, knots, coeffs, p_info)
    s0, s1, s2, s3 = seg(c, ths, theta)
    path_eval = function("path_eval", [theta, knots, coeffs, p_info], [s0, s1, s2, s3],
                            ["theta", "path_knots", "path_coeffs", "path_info"],
                            ["sigma", "dsigma", "ddsigma", "dddsigma"])
    e_perp = ca.SX.sym("e_perp", 3)
    v0 = ca.SX.zeros(model.m)
    law = feedback_law(model, c_s, ths_s, th_s, e_perp, v0, ca.SX.zeros(model.m))
    de = e_perp_prime(e_perp, c_s, ths_s, th_s)
    jseg = function("pfc_jhat_segment", [model.q, model.dq, th_s, e_perp, c_s, ths_s],
                       [model.resolve(law[k]) for k in ("J_hat", "Jhat_dq", "Jhat_dot_dq", "theta_dot")] + [de])
    q, dq, e_p = ca.MX.sym("q", model.m), ca.MX.sym("dq", model.m), ca.MX.sym("e_perp", 3)
    outs = jseg(q, dq, theta, e_p, c, ths)
    jhat = function("pfc_jhat", [q, dq, theta, e_p, knots, coeffs, p_info], outs,
                       ["q", "dq", "theta", "e_perp", "path_knots", "path_coeffs", "path_info"],
                       ["J_hat", "Jhat_dq", "Jhat_dot_dq", "theta_dot", "de_perp_dtheta"])
    return [path_eval, jhat]


def all_functions():
    """Every generated function, in a fixed order (deterministic output)."""
    model = delta_robot.delta_model()
    p_nom = delta_robot.ROBOT.nominal()
    return [
        step.step_function(model, delta_robot.nominal_q(), p_nom),
        step.step_function(model, delta_robot.nominal_q(), p_nom, frenet=True),
        step.init_function(model),
        reference.reference_function(),
        plant.plant_step_function(model),
        plant.forward_dynamics_function(model),
        *robot_functions(model),
        *path_functions(model),
    ]


def meta(functions):
    geometry = {k: {"value": v[0], "unit": v[1], "doc": v[2]} for k, v in delta_robot.GEOMETRY.items()}
    return {
        "casadi_version": ca.__version__,
        "casadi_int": CASADI_INT,
        "nseg_max": NSEG_MAX,
        "newton_iters": NEWTON_ITERS,
        "plant_substeps": PLANT_SUBSTEPS,
        "layouts": {lay.name: lay.to_json() for lay, _ in LAYOUTS},
        "status_bits": {n: {"bit": b, "fault": f, "doc": d} for n, (b, f, d) in STATUS_BITS.items()},
        "fault_mask": fault_mask(),
        "geometry": geometry,
        "stiction": delta_robot.STICTION,
        "functions": {
            f.name(): {
                "inputs": [[f.name_in(i), f.size1_in(i), f.size2_in(i)] for i in range(f.n_in())],
                "outputs": [[f.name_out(i), f.size1_out(i), f.size2_out(i)] for i in range(f.n_out())],
                "sx_ops": _op_count(f),
            }
            for f in functions
        },
    }


def _op_count(f):
    """Scalar operations of one evaluation: SX instructions, summed through the calls of an
    MX function (a mapaccum over N counts N times its body)."""
    if f.is_a("SXFunction"):
        return int(f.n_instructions())
    total = 0
    for k in range(f.n_instructions()):
        if f.instruction_id(k) == ca.OP_CALL:
            total += _op_count(f.instruction_MX(k).which_function())
        else:
            total += 1
    return total


def _layout_doc(lay, prefix):
    lines = [f" * {lay.name} ({lay.size} doubles):"]
    for e in lay.entries:
        o = lay.offsets[e.name]
        span = f"[{o}]" if e.size == 1 else f"[{o}..{o + e.size - 1}]"
        lines.append(f" *   {span:10s} {e.name:14s} {e.unit:18s} {e.doc}")
    defs = [f"#define {prefix}_SIZE {lay.size}"]
    defs += [f"#define {prefix}_{e.name.upper()} {lay.offsets[e.name]}" for e in lay.entries]
    return lines, defs


# unit and meaning of every function argument, for the header (layouts are documented above it)
ARG_DOC = {
    "q": ("m", "drive (slide) positions"), "dq": ("m/s", "drive velocities"),
    "f_meas": ("N", "measured force of the end-effector force sensor (x, y, z)"),
    "x": ("-", "controller state, layout x (PFC_X_*)"), "x_next": ("-", "controller state for the next step"),
    "x0": ("-", "initial controller state, layout x"), "ref": ("-", "reference, layout ref (PFC_REF_*)"),
    "p_ctrl": ("-", "controller parameters, layout p_ctrl (PFC_P_*)"),
    "p_robot": ("-", "robot parameters, layout p_robot (PFC_ROBOT_*)"),
    "p_contact": ("-", "workpiece and sensor, layout p_contact (PFC_CONTACT_*)"),
    "p_ref": ("-", "reference parameters, layout p_ref (PFC_PREF_*)"),
    "path_knots": ("m", "path table, see above"), "path_arclen": ("m", "path table, see above"),
    "path_coeffs": ("-", "path table, see above"), "path_info": ("-", "path table, layout path_info"),
    "tau": ("N", "drive forces"), "diag": ("-", "diagnostics, layout diag (PFC_DIAG_*)"),
    "status": ("-", "status bitmask (PFC_STATUS_*), 0 when the initialisation succeeded"),
    "t": ("s", "time"), "eta1_ref": ("m", "eta1^d and its first two time derivatives (m, m/s, m/s^2)"),
    "t_end": ("s", "time at which the reference reaches `end` and rests"),
    "f_ext": ("N", "external force on the end-effector"),
    "theta_c": ("m", "path parameter of the contact point (plant state)"),
    "theta_c_next": ("m", "theta_c after dt"),
    "f_sensor": ("N", "force sensor output (low-pass state)"), "f_sensor_next": ("N", "f_sensor after dt"),
    "f_noise": ("N", "sensor noise added during this dt"), "dt": ("s", "integration interval (tau held)"),
    "q_next": ("m", "q after dt"), "dq_next": ("m/s", "dq after dt"),
    "f_contact": ("N", "contact force of the workpiece at the end of dt"),
    "ddq": ("m/s^2", "drive accelerations (1a)"), "y": ("m", "end-effector position"),
    "valid": ("m^2", "discriminant: < 0 where no real solution exists"),
    "J": ("-", "Jacobian dh/dq (column-major)"), "Jdot_dq": ("m/s^2", "dJ/dt dq"),
    "D": ("kg", "mass matrix (1a), column-major"), "n": ("N", "C(q, dq) dq + g(q) + friction (1a)"),
    "theta": ("m", "path parameter"), "sigma": ("m", "sigma(theta) (47)"), "dsigma": ("-", "d sigma / d theta"),
    "ddsigma": ("1/m", "d^2 sigma / d theta^2"), "dddsigma": ("1/m^2", "d^3 sigma / d theta^3"),
    "e_perp": ("-", "first normal of the frame (46)"), "J_hat": ("-", "J_hat = L J (25), column-major"),
    "Jhat_dq": ("m/s", "J_hat dq"), "Jhat_dot_dq": ("m/s^2", "dJ_hat/dt dq"),
    "theta_dot": ("m/s", "d theta* / dt"), "de_perp_dtheta": ("1/m", "d e_perp / d theta (46)"),
}


def header(functions):
    doc, defs = [], []
    for lay, pre in LAYOUTS:
        d, f = _layout_doc(lay, pre)
        doc += d + [" *"]
        defs += f + [""]
    fun_doc = []
    for f in functions:
        fun_doc.append(f" * {f.name()}(")
        for kind, n, names, s1, s2 in (("in ", f.n_in(), f.name_in, f.size1_in, f.size2_in),
                                       ("out", f.n_out(), f.name_out, f.size1_out, f.size2_out)):
            for i in range(n):
                unit, what = ARG_DOC.get(names(i), ("", ""))
                arg = f"{names(i)} [{s1(i)}x{s2(i)}]"
                fun_doc.append(f" *     {kind} {arg:22s} {unit:7s} {what}".rstrip())
        fun_doc.append(" * )")
    bits = [f"#define PFC_STATUS_{n} (1u << {b})  /* {'fault' if fl else 'info'}: {d} */"
            for n, (b, fl, d) in STATUS_BITS.items()]
    return "\n".join([
        "/* pfcgen.h - generated by `make generate`; do not edit.",
        " *",
        " * Path following and compliance control (Bischof, Glueck, Kugi) for the DELTA robot,",
        " * generated by CasADi as plain C99: no malloc, no file I/O, no global state.",
        " *",
        " * Calling convention of every function F (CasADi):",
        " *   int F(const double** arg, double** res, casadi_int* iw, double* w, int mem);",
        " *   F_work(&sz_arg, &sz_res, &sz_iw, &sz_w) sizes the buffers once; allocate them",
        " *   statically, then call F with mem = 0 every period. Inputs and outputs are dense",
        " *   column vectors of doubles in the order listed below. Returns 0 on success.",
        f" *   casadi_int is `{CASADI_INT}`.",
        " *",
        " * Units: SI (m, s, kg, N). Path parameter theta: chord length of the taught points (m).",
        " *",
        " * Path table (runtime data, at most PFC_NSEG_MAX segments of (47)):",
        " *   path_knots  [PFC_NSEG_MAX+1]  theta_0 < ... < theta_l, padded increasing after theta_l",
        " *   path_arclen [PFC_NSEG_MAX+1]  arc length from theta_0 to each knot",
        " *   path_coeffs [15*PFC_NSEG_MAX] path_coeffs[15*s + 5*axis + j] = coefficient of",
        " *                                 (theta - theta_s)^j of axis (x, y, z) in segment s (47b)",
        " *",
        " * Vector layouts (offsets are also #defined below):",
        *doc,
        " * Status word (diag[PFC_DIAG_STATUS], an integer stored as double): bitmask below.",
        " * Any fault bit means the output tau is the safe output: gravity compensation",
        " * n(q, 0) (if h(q) exists) minus d_safe * dq, saturated to +-tau_max; integrators",
        " * and impedance states are held.",
        " *",
        " * Functions:",
        *fun_doc,
        " */",
        "#ifndef PFCGEN_H",
        "#define PFCGEN_H",
        f'#include "{BASENAME}.h"',
        "",
        f"#define PFC_NSEG_MAX {NSEG_MAX}",
        f"#define PFC_NEWTON_ITERS {NEWTON_ITERS}",
        f"#define PFC_PLANT_SUBSTEPS {PLANT_SUBSTEPS}",
        f"#define PFC_STATUS_FAULT_MASK {fault_mask()}u",
        *bits,
        "",
        *defs,
        "#endif /* PFCGEN_H */",
        "",
    ])


_DEF = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )?[A-Za-z_][\w \*]*?\b(\w+)\(([^()]*)\) \{$")


def silence_unused_parameters(src: str) -> str:
    """CasADi's C passes every function the same arguments whether it uses them or not;
    mark each parameter used so the sources compile with -Wall -Wextra -Werror."""
    out = []
    for line in src.splitlines():
        out.append(line)
        m = _DEF.match(line)
        if not m or m.group(2).strip() in ("", "void"):
            continue
        names = [re.findall(r"\w+", a)[-1] for a in m.group(2).split(",")]
        out.append("  " + " ".join(f"(void){n};" for n in names))
    return "\n".join(out) + "\n"


def generate(outdir: Path, verbose: bool = True) -> list[str]:
    outdir.mkdir(parents=True, exist_ok=True)
    functions = all_functions()
    gen = ca.CodeGenerator(f"{BASENAME}.c", CODEGEN_OPTIONS)
    for f in functions:
        gen.add(f)
    cwd = os.getcwd()
    try:
        os.chdir(outdir)
        gen.generate()
    finally:
        os.chdir(cwd)
    c_file = outdir / f"{BASENAME}.c"
    c_file.write_text(silence_unused_parameters(c_file.read_text()))
    (outdir / "pfcgen.h").write_text(header(functions))
    (outdir / "pfcgen_meta.json").write_text(json.dumps(meta(functions), indent=1, sort_keys=True) + "\n")
    names = [f.name() for f in functions]
    if verbose:
        print(f"generated {len(names)} functions into {outdir}: {', '.join(names)}")
    return names


def main(argv=None):
    ap = argparse.ArgumentParser(prog="pfcgen generate", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.environ.get("PFCGEN_GENERATED", str(Path(__file__).resolve().parents[1] / "generated")),
                    help="output folder (default: $PFCGEN_GENERATED or generated/)")
    args = ap.parse_args(argv)
    generate(Path(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
