"""The documented headers of one robot's generated folder: <robot>.h (sizes, layouts, status
bits, every function's arguments with units) and pfcgen.h (the same under robot-independent
names, for the loop core and harnesses)."""
from __future__ import annotations

import re

from .layout import CASADI_INT, NEWTON_ITERS, NSEG_MAX, PLANT_SUBSTEPS, fault_mask
from .meta import basename, layouts, role
from .robots.spec import RobotSpec

GENERIC_ROLES = ("pfc_", "plant_", "path_")  # roles robot-independent C calls through pfcgen.h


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
    "R": ("-", "tool rotation (world <- tool), column-major"),
    "sigma_R": ("-", "path orientation sigma_R(theta), column-major"),
    "omega_sigma": ("rad/m", "angular velocity of sigma_R per unit theta, world axes"),
    "path_quat": ("-", "orientation table, see above (m_r = 3)"),
    "zoh": ("-", "Phi (column-major), Gamma of the ZOH of (35) per impedance channel: p_ctrl's zoh"),
    "zoh_for": ("-", "the impedance parameters and Ts they are for: p_ctrl's zoh_for"),
}


def robot_arg_doc(spec: RobotSpec) -> dict:
    """ARG_DOC with the robot's own units and words for the joint-space arguments."""
    u = spec.units
    doc = dict(ARG_DOC)
    if spec.family != "delta":
        doc.update({
            "q": (u["q"], "joint positions (in the order of the meta's joints)"), "dq": (u["dq"], "joint velocities"),
            "tau": (u["tau"], "joint torques"), "ddq": (u["dq"] + "/s", "joint accelerations (1a)"),
            "f_meas": ("N, N m", "force/torque sensor reading [f; mu] in the sensor (tool) frame"),
            "f_ext": ("N, N m", "external wrench [f; mu] at the tool origin, world axes"),
            "f_sensor": ("N, N m", "sensor reading (low-pass state), sensor frame"),
            "f_sensor_next": ("N, N m", "f_sensor after dt"), "f_noise": ("N, N m", "sensor noise added during dt"),
            "f_contact": ("N, N m", "contact wrench of the plate at the tool origin, world axes"),
            "y": ("m", "tool position"), "J": ("-", "Jacobian [linear; angular] in world axes, column-major"),
            "D": ("kg m^2", "mass matrix M(q) (1a), column-major"),
            "n": ("N m", "Coriolis, centrifugal, gravity and friction torques (1a)"),
            "Jdot_dq": ("m/s^2, rad/s^2", "dJ/dt dq"), "J_hat": ("-", "J_hat (25'), column-major"),
            "Jhat_dq": ("-", "J_hat dq = [eta2, xi2, xi4, zeta2]"), "Jhat_dot_dq": ("-", "dJ_hat/dt dq"),
            "p_contact": ("-", "plate, tool face, payload and sensor, layout p_contact (PFC_CONTACT_*)"),
        })
    # pfc_predict (codegen/predictor.py)
    doc["tau_prev"] = (doc["tau"][0], "the torque sent in the previous period, held over dt")
    doc["q_p"] = (doc["q"][0], "q predicted after dt (one explicit step of (1a))")
    doc["dq_p"] = (doc["dq"][0], "dq predicted after dt")
    return doc


def _layouts_text(spec: RobotSpec):
    """The layouts' documentation lines and their #defines."""
    doc, defs = [], []
    for lay, suffix in layouts(spec):
        d, f = _layout_doc(lay, spec.name.upper() + "_" + suffix)
        doc += d + [" *"]
        defs += f + [""]
    return doc, defs


def _functions_doc(spec: RobotSpec, functions) -> list[str]:
    """Each function's arguments, in and out, with their sizes, units and meaning."""
    arg_doc = robot_arg_doc(spec)
    lines = []
    for f in functions:
        lines.append(f" * {role(spec, f)}(")
        for kind, n, names, s1, s2 in (("in ", f.n_in(), f.name_in, f.size1_in, f.size2_in),
                                       ("out", f.n_out(), f.name_out, f.size1_out, f.size2_out)):
            for i in range(n):
                unit, what = arg_doc.get(names(i), ("", ""))
                arg = f"{names(i)} [{s1(i)}x{s2(i)}]"
                lines.append(f" *     {kind} {arg:22s} {unit:7s} {what}".rstrip())
        lines.append(" * )")
    return lines


def header(spec: RobotSpec, functions):
    """<robot>.h: the calling convention, units, path table, layouts, status bits and every
    function's arguments, then the sizes and offsets as macros <ROBOT>_*."""
    P = spec.name.upper() + "_"
    doc, defs = _layouts_text(spec)
    fun_doc = _functions_doc(spec, functions)
    bits = [f"#define {P}STATUS_{n} (1u << {b})  /* {'fault' if fl else 'info'}: {d} */"
            for n, (b, fl, d) in spec.layouts.status_bits().items()]
    return "\n".join([
        f"/* {spec.name}.h - generated by `pfcgen generate --robot {spec.name}`; do not edit.",
        " *",
        f" * Path following and compliance control (Bischof, Glueck, Kugi) for the robot `{spec.name}`",
        f" * ({spec.info.get('description', spec.family)}; m = {spec.model.m}, m_t = {spec.model.m_t}, "
        f"m_r = {spec.model.m_r}),",
        " * generated by CasADi as plain C99: no malloc, no file I/O, no global state.",
        " *",
        " * Calling convention of every function F (CasADi):",
        " *   int F(const double** arg, double** res, casadi_int* iw, double* w, int mem);",
        " *   F_work(&sz_arg, &sz_res, &sz_iw, &sz_w) sizes the buffers once; allocate them",
        " *   statically, then call F with mem = 0 every period. Inputs and outputs are dense",
        " *   column vectors of doubles in the order listed below. Returns 0 on success.",
        f" *   casadi_int is `{CASADI_INT}`.",
        " *",
        f" * Every function F below is the C symbol {spec.prefix}F; pfcgen.h beside this file maps",
        " * the robot-independent roles (pfc_*, plant_*, path_*) and macros (PFC_*) to these names.",
        " *",
        f" * Units: SI (q in {spec.units.get('q', '-')}, tau in {spec.units.get('tau', '-')}, f_meas in "
        f"{spec.units.get('f_meas', '-')}). Path parameter theta: chord length of the taught points (m).",
        " *",
        " * Path table (runtime data, at most PFC_NSEG_MAX segments of (47)):",
        f" *   path_knots  [{P}NSEG_MAX+1]  theta_0 < ... < theta_l, padded increasing after theta_l",
        f" *   path_arclen [{P}NSEG_MAX+1]  arc length from theta_0 to each knot",
        f" *   path_coeffs [15*{P}NSEG_MAX] path_coeffs[15*s + 5*axis + j] = coefficient of",
        " *                                 (theta - theta_s)^j of axis (x, y, z) in segment s (47b)",
        *([f" *   path_quat   [20*{P}NSEG_MAX] path_quat[20*s + 5*c + j] = coefficient of (theta - theta_s)^j",
           " *                                 of quaternion component c (x, y, z, w) in segment s; sigma_R is",
           " *                                 the rotation of the normalised quaternion (m_r = 3)"]
          if spec.model.R is not None else []),
        " *",
        " * Vector layouts (offsets are also #defined below):",
        *doc,
        f" * Status word (diag[{P}DIAG_STATUS], an integer stored as double): bitmask below.",
        " * Any fault bit means the output tau is the safe output: gravity compensation",
        " * n(q, 0) (if h(q) exists) minus d_safe * dq, saturated to +-tau_max; integrators",
        " * and impedance states are held.",
        " *",
        " * Functions:",
        *fun_doc,
        " */",
        f"#ifndef {P}H",
        f"#define {P}H",
        f'#include "{basename(spec)}.h"',
        "",
        "/* pfc_step (and pfc_step_frenet) with the four pointers arg, res, iw, w in one array p,",
        " * mem = 0: one argument for a foreign-function call (ctypes) */",
        f"int {spec.prefix}pfc_step_call(void* const* p);",
        f"int {spec.prefix}pfc_step_frenet_call(void* const* p);",
        "",
        f"#define {P}M {spec.model.m}",
        f"#define {P}M_T {spec.model.m_t}",
        f"#define {P}M_R {spec.model.m_r}",
        f"#define {P}F_SIZE {spec.f_size}",
        f"#define {P}NSEG_MAX {NSEG_MAX}",
        f"#define {P}NEWTON_ITERS {NEWTON_ITERS}",
        f"#define {P}PLANT_SUBSTEPS {PLANT_SUBSTEPS}",
        f"#define {P}STATUS_FAULT_MASK {fault_mask()}u",
        *bits,
        "",
        *defs,
        f"#endif /* {P}H */",
        "",
    ])


def generic_header(spec: RobotSpec, robot_header: str, unit_headers: dict) -> str:
    """pfcgen.h: the robot's generic roles and macros under robot-independent names, so that
    one loop core or harness compiles for any robot (-I generated/<robot>). unit_headers: each
    translation unit's CasADi header by unit name, the controller's first; a separate unit's
    (<robot>_fast_plant.h) is included where its macro is defined (-DPFC_FAST_PLANT)."""
    P = spec.name.upper() + "_"
    macros = sorted(set(re.findall(rf"^#define ({P}\w+)", robot_header, re.M)))
    idents = sorted(set(re.findall(rf"\b({spec.prefix}\w+)\b", "\n".join(unit_headers.values()))))
    generic = [i for i in idents if i[len(spec.prefix):].startswith(GENERIC_ROLES)]
    separate = [u for u in unit_headers if u != basename(spec)]
    includes = [line for u in separate for line in (f"#ifdef PFC_{u[len(spec.name) + 1:].upper()}",
                                                     f'#include "{u}.h"', "#endif")]
    return "\n".join([
        f"/* pfcgen.h - generated by `pfcgen generate --robot {spec.name}`; do not edit.",
        f" * Robot-independent names for the robot `{spec.name}`: see {spec.name}.h for the documentation. */",
        "#ifndef PFCGEN_H",
        "#define PFCGEN_H",
        f'#include "{spec.name}.h"',
        *includes,
        f'#define PFC_ROBOT_NAME "{spec.name}"',
        *[f"#define PFC_{m[len(P):]} {m}" for m in macros if m != P + "H"],
        *[f"#define {i[len(spec.prefix):]} {i}" for i in generic],
        "#endif /* PFCGEN_H */",
        "",
    ])
