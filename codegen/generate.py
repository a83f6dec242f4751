"""Generator: every result is a named casadi.Function, written as C into generated/<robot>/.

Writes, for a robot <r> (C symbols <r>_<role>, macros <R>_<NAME>, acados' convention):
  generated/<r>/<r>_functions.c/.h  CasADi's C for the controller's functions and the plant
                                    (one translation unit), post-processed by c_source.py
  generated/<r>/<r>_fast_plant.c/.h the simulation's fast plant (plant_step_fast) where the robot
                                    has one: its own unit, compiled only into the robot's library
                                    and the harnesses that time it (meta.py: SEPARATE_UNITS)
  generated/<r>/<r>.h               the documented header: sizes, layouts, status bits (c_header.py)
  generated/<r>/pfcgen.h            the same under generic names (pfc_step, PFC_X_SIZE, ...) for
                                    robot-independent C (loop core, harnesses): include one folder
  generated/<r>/<r>_meta.json       the same tables for the Python runtime, functions by role (meta.py)
This module: which functions, in which order, into which folder; and the CLI.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import casadi as ca

from . import observer, predictor, reference, step
from .c_header import generic_header, header
from .c_source import copy_by_memmove, guard_steps, inline_min_max, silence_unused_parameters
from .feedback_law import feedback_law
from .frame import e_perp_prime
from .functions import function
from .layout import CASADI_INT
from .meta import meta, role, split_units
from .orientation_path import N_COEF_R, lookup_quat, omega_sigma, quat_table_symbol, sigma_R
from .robots import RobotSpec, get_robot
from .spline_path import N_COEF, lookup_segment, sigma_derivatives, table_symbols

# static_aux: CasADi's helpers (casadi_sq, casadi_fabs, casadi_fmax, casadi_copy, ...) as static
# functions: extern ones in a -fPIC library are interposable, so gcc called them instead of inlining
# (issue 11: about 1,050 of the DELTA step's 9,641 instructions; the same numbers bit for bit)
CODEGEN_OPTIONS = {"with_header": True, "static_aux": True, "casadi_int": CASADI_INT, "casadi_real": "double"}


def path_functions(model, prefix=""):
    """path_eval (sigma and its derivatives at theta) and pfc_jhat (J_hat, J_hat dq, J_hat-dot dq)."""
    knots, arclen, coeffs, p_info = table_symbols(ca.MX)
    theta = ca.MX.sym("theta")
    c_s, ths_s, th_s = ca.SX.sym("c", N_COEF), ca.SX.sym("theta_s"), ca.SX.sym("theta")
    seg = function("path_segment", [c_s, ths_s, th_s], list(sigma_derivatives(c_s, ths_s, th_s)))
    idx, c, ths = lookup_segment(theta, knots, coeffs, p_info)
    s0, s1, s2, s3 = seg(c, ths, theta)
    if model.R is None:
        path_eval = function(prefix + "path_eval", [theta, knots, coeffs, p_info], [s0, s1, s2, s3],
                             ["theta", "path_knots", "path_coeffs", "path_info"],
                             ["sigma", "dsigma", "ddsigma", "dddsigma"])
    else:  # and the orientation: sigma_R(theta) and its rate per unit theta (CasADi's derivative)
        quat = quat_table_symbol(ca.MX)
        c_r = lookup_quat(idx, quat)
        c_rs = ca.SX.sym("c_r", N_COEF_R)
        rot = function("path_rotation", [c_rs, ths_s, th_s], [sigma_R(c_rs, ths_s, th_s), omega_sigma(c_rs, ths_s, th_s)])
        R_d, w_d = rot(c_r, ths, theta)
        path_eval = function(prefix + "path_eval", [theta, knots, coeffs, p_info, quat], [s0, s1, s2, s3, R_d, w_d],
                             ["theta", "path_knots", "path_coeffs", "path_info", "path_quat"],
                             ["sigma", "dsigma", "ddsigma", "dddsigma", "sigma_R", "omega_sigma"])
    e_perp = ca.SX.sym("e_perp", 3)
    v0 = ca.SX.zeros(model.m)
    rot = model.R is not None
    c_r = ca.SX.sym("c_r", N_COEF_R)
    law = feedback_law(model, c_s, ths_s, th_s, e_perp, v0, ca.SX.zeros(model.m), c_r if rot else None)
    de = e_perp_prime(e_perp, c_s, ths_s, th_s)
    seg_in = [model.q, model.dq, th_s, e_perp, c_s, ths_s] + ([c_r] if rot else [])
    jseg = function("pfc_jhat_segment", seg_in,
                       [model.resolve(law[k]) for k in ("J_hat", "Jhat_dq", "Jhat_dot_dq", "theta_dot")] + [de])
    q, dq, e_p = ca.MX.sym("q", model.m), ca.MX.sym("dq", model.m), ca.MX.sym("e_perp", 3)
    ins = [q, dq, theta, e_p, knots, coeffs, p_info]
    names = ["q", "dq", "theta", "e_perp", "path_knots", "path_coeffs", "path_info"]
    args = [q, dq, theta, e_p, c, ths]
    if rot:
        path_quat = quat_table_symbol(ca.MX)
        idx, _, _ = lookup_segment(theta, knots, coeffs, p_info)
        args.append(lookup_quat(idx, path_quat))
        ins.append(path_quat)
        names.append("path_quat")
    outs = jseg(*args)
    jhat = function(prefix + "pfc_jhat", ins, outs, names,
                       ["J_hat", "Jhat_dq", "Jhat_dot_dq", "theta_dot", "de_perp_dtheta"])
    return [path_eval, jhat]


def all_functions(spec: RobotSpec | None = None):
    """Every generated function of one robot, in a fixed order (deterministic output)."""
    spec = spec or get_robot("delta")
    model, pre = spec.model, spec.prefix
    p_nom = spec.params.nominal()
    pfc_step = step.step_function(model, spec.nominal_q, p_nom, prefix=pre)
    predict = predictor.predict_function(model, spec.f_size, prefix=pre)
    return [
        pfc_step,
        step.step_function(model, spec.nominal_q, p_nom, frenet=True, prefix=pre),
        step.init_function(model, prefix=pre),
        step.zoh_setup_function(model, prefix=pre),
        reference.reference_function(prefix=pre),
        *spec.functions(spec),
        *path_functions(model, prefix=pre),
        predict,  # one period of delay compensated (codegen/predictor.py), after every other function
        predictor.step_dc_function(model, pfc_step, predict, prefix=pre),
        observer.step_vo_function(model, pfc_step, predict, prefix=pre),  # codegen/observer.py
        observer.step_vo_function(model, pfc_step, predict, dc=True, prefix=pre),
    ]


def write_unit(folder: Path, base: str, spec: RobotSpec, functions) -> None:
    """One translation unit folder/<base>.c/.h of CasADi's C for `functions`, post-processed."""
    gen = ca.CodeGenerator(f"{base}.c", CODEGEN_OPTIONS)
    for f in functions:
        gen.add(f)
    cwd = os.getcwd()
    try:
        os.chdir(folder)
        gen.generate()
    finally:
        os.chdir(cwd)
    c_file = folder / f"{base}.c"
    c_file.write_text(guard_steps(copy_by_memmove(inline_min_max(silence_unused_parameters(c_file.read_text()))), spec,
                                  functions))


def generate(outdir: Path, spec: RobotSpec | None = None, verbose: bool = True) -> list[str]:
    """Write one robot's folder outdir/<robot>/; returns the generated functions' roles."""
    spec = spec or get_robot("delta")
    folder = outdir / spec.name
    folder.mkdir(parents=True, exist_ok=True)
    functions = all_functions(spec)
    units = split_units(spec, functions)
    for base, funs in units.items():
        write_unit(folder, base, spec, funs)
    for stale in folder.glob(f"{spec.name}_*.[ch]"):  # a unit an earlier generation wrote, no longer made
        if stale.stem not in units:
            stale.unlink()
    robot_header = header(spec, functions)
    (folder / f"{spec.name}.h").write_text(robot_header)
    (folder / "pfcgen.h").write_text(generic_header(spec, robot_header, {b: (folder / f"{b}.h").read_text() for b in units}))
    (folder / f"{spec.name}_meta.json").write_text(json.dumps(meta(spec, functions), indent=1, sort_keys=True) + "\n")
    roles = [role(spec, f) for f in functions]
    if verbose:
        print(f"generated {len(roles)} functions of robot {spec.name!r} into {folder}: {', '.join(roles)}")
    return roles


def main(argv=None):
    ap = argparse.ArgumentParser(prog="pfcgen generate", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.environ.get("PFCGEN_GENERATED", str(Path(__file__).resolve().parents[1] / "generated")),
                    help="output folder (default: $PFCGEN_GENERATED or generated/)")
    ap.add_argument("--robot", default="delta", help="bundled robot name or FILE.urdf")
    ap.add_argument("--tool", default=None)
    ap.add_argument("--joints", default=None)
    ap.add_argument("--name", default=None)
    ap.add_argument("--redundancy", default=None)
    args = ap.parse_args(argv)
    joints = args.joints.split(",") if args.joints else None
    generate(Path(args.out), get_robot(args.robot, args.tool, joints, args.name, args.redundancy))
    return 0


if __name__ == "__main__":
    sys.exit(main())
