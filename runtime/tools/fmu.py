"""`pfcgen fmu OUT.fmu`: the controller (or, with --plant, the simulated robot) as an FMI 2.0 or
3.0 co-simulation FMU.

The FMU wraps the generated C (pfc_step, pfc_init, pfc_reference, plant_step) in the C core
of runtime/fmu_template/ (pfc_fmu.c) and one FMI layer (fmi2_functions.c or fmi3_functions.c,
which declare the FMI types themselves from the standard's signatures: no FMI header is
needed, none is copied). Everything run-specific is written here from the generated meta data
(`library.meta(robot)`, any robot `pfcgen generate` wrote: `--robot NAME`) and from the same
Simulation setup as `pfcgen simulate --robot NAME`:

  modelDescription.xml      every variable with unit, description, start, causality and
                            variability, from the layout tables (p_ctrl, p_robot, p_ref,
                            p_contact, diag); the C starts from the same table (fmu_vars.h)
  sources/fmu_config.h      model identifier, GUID, sizes, the internal step Ts
  sources/fmu_vars.h        the value-reference table and the start values (hex floats)
  sources/buildDescription.xml  (and FMI2's <SourceFiles>) for a target tool chain
  resources/path.txt        the path table of `[path]` (exact hex floats), read at instantiate;
                            FMI 3.0 also exposes it as fixed array parameters path.*
  binaries/<platform>/      gcc -O2 -fPIC -shared -fvisibility=hidden -static-libgcc -lm
                            (omitted with --source-only)

A different path, gains or experiment is a new export (seconds), never a regeneration.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path as FsPath
from xml.sax.saxutils import quoteattr

import numpy as np

from ..library import generated_robots, meta, robot_dir, state_extra
from ..errors import PfcgenError

TEMPLATE = FsPath(__file__).resolve().parent / "fmu_template"
CORE_SOURCES = ("pfc_fmu.c",)
CORE_HEADERS = ("pfc_fmu.h",)
FMI_LAYER = {2: "fmi2_functions.c", 3: "fmi3_functions.c"}
PATH_FILE = "path.txt"
CFLAGS = ("-O2", "-std=c99", "-fPIC", "-fvisibility=hidden", "-Wall", "-Wextra")
LDFLAGS = ("-shared", "-static-libgcc")
LIBS = ("-lm",)
LOG_CATEGORIES = (("logStatusError", "errors: refused calls with their reason"),
                  ("logStatusFatal", "fatal errors: out of memory, a build that does not match"))

# controller parameters a master may change between communication steps (the rest is fixed:
# changing them would change the meaning of the controller state, or they are numerics)
TUNABLE = ("a_eta", "a_xi", "m_d", "d_d", "k_d", "tau_max", "alpha_max", "d_safe",
           "a_r", "m_r_d", "d_r_d", "k_r_d")  # the last four: an arm's rotational gains and impedance
HIDDEN = ("Ts", "zoh", "zoh_for", "force_profile", "f_profile", "redundancy_profile", "redundancy_table")
# Ts: fixedInternalStepSize; zoh, zoh_for: filled in by the Controller (pfc_zoh); force_profile, f_profile,
# redundancy_profile, redundancy_table: by the Controller from a profile per path point (start values)
INTEGER = {"p_ctrl": ("mode",), "p_contact": ("enabled",)}


def _generated_sources(robot: str | None = None) -> tuple[FsPath, tuple[str, ...], tuple[str, ...]]:
    """The one place that knows where the generated C lives: (folder, C files, headers)."""
    r = _robot_name(robot)
    return robot_dir(r), (f"{r}_functions.c",), (f"{r}_functions.h", f"{r}.h", "pfcgen.h")


def _robot_name(robot: str | None = None) -> str:
    return str(meta(robot)["robot"]["name"])


def robots() -> list[str]:
    return generated_robots()


def sizes(robot: str | None = None) -> dict[str, int]:
    """Vector sizes of the FMU, all from the generated signatures (NQUAT: path_quat's values per
    segment, 0 for a robot without orientation)."""
    f = meta(robot)["functions"]

    def size(fn, kind, name, missing=None):
        for n, r, c in f[fn][kind]:
            if n == name:
                return r * c
        if missing is not None:
            return missing
        raise PfcgenError(f"the generated {fn} has no {kind[:-1]} {name!r}: regenerate (`make generate`)")

    nmax = meta(robot)["nseg_max"]
    return {"NQ": size("pfc_step", "inputs", "q"), "NF": size("pfc_step", "inputs", "f_meas"),
            "NFEXT": size("plant_step", "inputs", "f_ext"), "NREF_IN": size("pfc_reference", "outputs", "eta1_ref"),
            "NCOEF": size("pfc_step", "inputs", "path_coeffs") // nmax,
            "NQUAT": size("pfc_step", "inputs", "path_quat", 0) // nmax, "NSEG_MAX": nmax}


def _layout(name: str, robot: str | None = None) -> dict:
    return meta(robot)["layouts"][name]


# -- variables --------------------------------------------------------------------------------

@dataclass
class Var:
    name: str
    block: str  # PFC_B_<block> of pfc_fmu.h
    offset: int
    count: int
    type: str  # "Real" or "Integer"
    causality: str  # parameter, input, output, independent
    variability: str  # fixed, tunable, discrete, continuous
    start: list | None
    unit: str | list
    description: str


def _units(unit: str, count: int) -> list[str]:
    """One unit per element: "1/s^3, 1/s^2, 1/s" lists them; "-" is dimensionless."""
    unit = "m" if unit == "path parameter" else unit  # theta is the chord length of the taught points
    parts = [u.strip() for u in unit.split(",")] if "," in unit else [unit] * count
    if len(parts) != count:
        parts = [unit] * count
    return ["" if u in ("-", "") else u for u in parts]


def _layout_vars(lay_name: str, block: str, values, prefix: str = "", skip=(), variability=lambda n: "fixed",
                 causality: str = "parameter", what: str = "", robot: str | None = None) -> list[Var]:
    lay = _layout(lay_name, robot)
    out = []
    values = None if values is None else np.asarray(values, dtype=float)
    for e in lay["entries"]:
        n = e["name"]
        if n in skip:
            continue
        typ = "Integer" if n in INTEGER.get(lay_name, ()) else "Real"
        start = None if values is None else values[e["offset"]: e["offset"] + e["size"]].tolist()
        doc = e["doc"] or n
        units = _units(e["unit"], e["size"])
        if len(set(units)) > 1:  # one unit per element: FMI 3.0 arrays have one unit, so say it here too
            doc += f" [units: {e['unit']}]"
        out.append(Var(prefix + n, block, e["offset"], e["size"], typ, causality, variability(n), start, units,
                       f"{what}{doc}"))
    return out


def _signal_units(unit: str, count: int) -> list[str]:
    """The meta data's unit of a measured signal, one per element: "N, N m (sensor frame)" of a
    6-entry wrench gives N for the force and N m for the moment."""
    unit = unit.split("(")[0].strip()
    parts = [u.strip() for u in unit.split(",") if u.strip()]
    if len(parts) > 1 and count % len(parts) == 0:
        return [u for u in parts for _ in range(count // len(parts))]
    return [unit] * count


def _signal_docs(robot: str | None) -> dict[str, str]:
    """What q, dq, f_meas, f_ext are, from the meta data (units and sizes), for the descriptions."""
    r = meta(robot)["robot"]
    linear = r["units"]["q"] == "m"
    joint = "drive (slide)" if linear else "joint"
    f = ("force of the end-effector force sensor (x, y, z)" if r["f_size"] == 3 else
         "wrench [f; mu] of the wrist force/torque sensor, in the sensor frame")
    ext = ("force on the end-effector (x, y, z)" if r["f_size"] == 3 else
           "wrench [f; mu] on the tool, in world axes at the tool frame's origin")
    return {"q": f"{joint} positions", "dq": f"{joint} velocities", "tau": f"{joint} forces" if linear else
            "joint torques", "f_meas": f, "f_ext": ext}


def controller_vars(inp: dict) -> list[Var]:
    robot = inp.get("robot")
    s = sizes(robot)
    nq, nf = s["NQ"], s["NF"]
    units = meta(robot)["robot"]["units"]
    doc = _signal_docs(robot)
    z = lambda n: [0.0] * n  # noqa: E731
    ref_names = (("eta1_ref", "m", "tangential reference eta1^d (eta1^p in position mode)"),
                 ("eta1_ref_dot", "m/s", "its first time derivative"),
                 ("eta1_ref_ddot", "m/s^2", "its second time derivative"))
    v = [
        Var("q", "Q", 0, nq, "Real", "input", "continuous", list(map(float, inp["q0"])), _signal_units(units["q"], nq),
            f"measured {doc['q']}; pfc_init runs at the value of exitInitializationMode"),
        Var("dq", "DQ", 0, nq, "Real", "input", "continuous", list(map(float, inp["dq0"])),
            _signal_units(units["dq"], nq), f"measured {doc['dq'].replace('(slide) ', '')}"),
        Var("f_meas", "F_MEAS", 0, nf, "Real", "input", "continuous", z(nf), _signal_units(units["f_meas"], nf),
            f"measured {doc['f_meas']}"),
    ]
    v += [Var(n, "REF_IN", i, 1, "Real", "input", "continuous", [0.0], [u],
              f"{d}; used when reference_source = 1") for i, (n, u, d) in enumerate(ref_names[: s["NREF_IN"]])]
    v.append(Var("tau", "TAU", 0, nq, "Real", "output", "discrete", None, _signal_units(units["tau"], nq),
                 f"{doc['tau'].replace('(slide) ', '')} of the last control step (saturated to +-tau_max; the safe "
                 "output on a fault)"))
    v += _layout_vars("diag", "DIAG", None, skip=("status",), variability=lambda n: "discrete", causality="output",
                      what="diagnostics: ", robot=robot)
    v.append(Var("status", "STATUS", 0, 1, "Integer", "output", "discrete", None, [""],
                 "status bitmask of the last control step: " + ", ".join(
                     f"{1 << b['bit']} {n}{' (fault)' if b['fault'] else ''}"
                     for n, b in meta(robot)["status_bits"].items())))
    outputs = {x.name for x in v}
    # a parameter named as a diagnostic (a 7-joint arm's redundancy_ref: its constant reference and the
    # reference the step used) is control.<name>
    v += [replace(x, name=f"control.{x.name}") if x.name in outputs else x
          for x in _layout_vars("p_ctrl", "P_CTRL", inp["p_ctrl"], skip=HIDDEN,
                                variability=lambda n: "tunable" if n in TUNABLE else "fixed", robot=robot)]
    v.append(Var("reference_source", "REF_SOURCE", 0, 1, "Integer", "parameter", "fixed", [0.0], [""],
                 "0: the tangential reference is generated inside (pfc_reference with reference.*, t since the "
                 "start), 1: it is read from the inputs eta1_ref, eta1_ref_dot, eta1_ref_ddot"))
    v += _layout_vars("p_ref", "P_REF", inp["p_ref"], prefix="reference.", what="reference generator: ", robot=robot)
    v += _layout_vars("p_robot", "P_ROBOT", inp["p_robot"], prefix="robot.", what="robot model of the controller: ",
                      robot=robot)
    return v


def plant_vars(inp: dict) -> list[Var]:
    robot = inp.get("robot")
    s = sizes(robot)
    nq, nf, ne = s["NQ"], s["NF"], s["NFEXT"]
    units = meta(robot)["robot"]["units"]
    u = {k: _signal_units(units[k], n) for k, n in (("q", nq), ("dq", nq), ("tau", nq), ("f_meas", nf))}
    u_ext = _signal_units(units["f_meas"], ne)
    doc = _signal_docs(robot)
    short = lambda k: doc[k].replace("(slide) ", "")  # noqa: E731
    z = lambda n: [0.0] * n  # noqa: E731
    force = "force" if nf == 3 else "wrench"
    v = [
        Var("tau", "TAU", 0, nq, "Real", "input", "continuous", z(nq), u["tau"],
            f"{short('tau')}, held over each internal step (a non-finite value counts as 0 and sets status 1)"),
        Var("f_ext", "F_EXT", 0, ne, "Real", "input", "continuous", z(ne), u_ext,
            f"external {doc['f_ext']}, besides the workpiece"),
        Var("f_noise", "F_NOISE", 0, nf, "Real", "input", "continuous", z(nf), u["f_meas"],
            f"sensor noise added to the {force} sensor in each internal step"),
        Var("q", "Q", 0, nq, "Real", "output", "discrete", None, u["q"], doc["q"]),
        Var("dq", "DQ", 0, nq, "Real", "output", "discrete", None, u["dq"], short("dq")),
        Var("f_meas", "F_MEAS", 0, nf, "Real", "output", "discrete", None, u["f_meas"],
            f"{force} sensor output (first-order low-pass of the contact {force}, cutoff contact.cutoff)"),
        Var("f_contact", "F_CONTACT", 0, ne, "Real", "output", "discrete", None, u_ext,
            f"contact {force} of the workpiece on the end-effector"),
        Var("status", "STATUS", 0, 1, "Integer", "output", "discrete", None, [""],
            "1: a non-finite input was replaced by 0; 2: the step gave a non-finite state, which is held"),
        Var("q0", "Q0", 0, nq, "Real", "parameter", "fixed", list(map(float, inp["q0"])), u["q"],
            f"initial {short('q')}"),
        Var("dq0", "DQ0", 0, nq, "Real", "parameter", "fixed", list(map(float, inp["dq0"])), u["dq"],
            f"initial {short('dq')}"),
    ]
    v += _layout_vars("p_robot", "P_ROBOT", inp["p_plant"], prefix="robot.", what="simulated robot: ", robot=robot)
    v += _layout_vars("p_contact", "P_CONTACT", inp["p_contact"], prefix="contact.", what="workpiece and sensor: ",
                      robot=robot)
    return v


PATH_VARS = (("path.knots", "PATH_KNOTS", "path_knots", "knots theta_0 < ... < theta_l, padded increasing"),
             ("path.arclen", "PATH_ARCLEN", "path_arclen", "arc length from theta_0 to each knot"),
             ("path.coeffs", "PATH_COEFFS", "path_coeffs", "quartic coefficients [15 s + 5 axis + j] of (47b)"),
             ("path.info", "PATH_INFO", "path_info", "n_seg, closed, theta_0, theta_end, length"))
# a path with orientations (m_r = 3) has one table more
PATH_QUAT_VAR = ("path.quat", "PATH_QUAT", "path_quat", "quartic coefficients of the sign-aligned quaternion keys, "
                 "20 per segment (4 components x 5 powers), sigma_R (m_r = 3)")


def path_table_vars(inp: dict) -> list[tuple]:
    """The rows of PATH_VARS (and PATH_QUAT_VAR) of this run's path tables."""
    return [row for row in PATH_VARS + (PATH_QUAT_VAR,) if row[2] in inp["path"]]


def path_keys(inp: dict) -> list[str]:
    """The path tables of this robot's path (path_quat only where the path has orientations)."""
    return [key for _, _, key, _ in path_table_vars(inp)]


def path_vars(inp: dict) -> list[Var]:
    out = []
    for name, block, key, doc in path_table_vars(inp):
        vals = np.asarray(inp["path"][key], dtype=float).tolist()
        unit = "m" if key in ("path_knots", "path_arclen") else ""
        out.append(Var(name, block, 0, len(vals), "Real", "parameter", "fixed", vals, [unit] * len(vals),
                       f"path table: {doc} (start: resources/{PATH_FILE})"))
    return out


def scalarize(variables: list[Var]) -> list[Var]:
    """FMI 2.0: one scalar per element, named x[1], x[2], ... (structured naming, 1-based)."""
    out = []
    for v in variables:
        if v.count == 1:
            out.append(Var(v.name, v.block, v.offset, 1, v.type, v.causality, v.variability, v.start,
                           v.unit[:1], v.description))
            continue
        for i in range(v.count):
            out.append(Var(f"{v.name}[{i + 1}]", v.block, v.offset + i, 1, v.type, v.causality, v.variability,
                           None if v.start is None else [v.start[i]], [v.unit[i]], v.description))
    return out


def variables(kind: str, fmi: int, inp: dict) -> list[Var]:
    """The FMU's variables, in value-reference order (vr = index)."""
    v = controller_vars(inp) if kind == "controller" else plant_vars(inp)
    if fmi == 3:
        v = [Var("time", "TIME", 0, 1, "Real", "independent", "continuous", None, ["s"], "simulation time")] + v
        v += path_vars(inp)
    else:
        v = scalarize(v)
    online = {x.block for x in v if x.variability == "tunable"}
    if not online <= {"P_CTRL", "P_ROBOT", "P_REF", "P_CONTACT"}:  # the blocks pfc_fmu_set can restore
        raise PfcgenError(f"tunable variables outside the parameter blocks: {sorted(online)}")
    names = [x.name for x in v]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise PfcgenError(f"FMU variable names are not unique: {sorted(dup)}")
    return v


# -- text of the FMU ----------------------------------------------------------------------------

def _num(x: float, typ: str = "Real") -> str:
    return str(int(round(x))) if typ == "Integer" else repr(float(x))


def _c_double(x: float) -> str:
    x = float(x)
    if not np.isfinite(x):
        raise PfcgenError(f"start values must be finite, got {x}")
    return "0.0" if x == 0.0 and not np.signbit(x) else x.hex()


def path_text(inp: dict) -> str:
    lines = ["# pfcgen path table: name count, then the values (exact C99 hex floats); written by `pfcgen fmu`"]
    for key in path_keys(inp):
        vals = np.asarray(inp["path"][key], dtype=float)
        lines.append(f"{key} {vals.size}")
        lines += [_c_double(x) for x in vals]
    return "\n".join(lines) + "\n"


def _ids(kind: str, fmi: int, robot: str | None = None) -> str:
    return f"pfcgen_{_robot_name(robot)}_{kind}"


def _guid(kind: str, fmi: int, inp: dict, var_list: list[Var]) -> str:
    h = hashlib.sha256()
    gen, cfiles, hfiles = _generated_sources(inp.get("robot"))
    for f in cfiles + hfiles:
        h.update((gen / f).read_bytes())
    for f in CORE_SOURCES + CORE_HEADERS + (FMI_LAYER[fmi],):
        h.update((TEMPLATE / f).read_bytes())
    h.update(json.dumps([kind, fmi, [vars(v) for v in var_list]], sort_keys=True, default=float).encode())
    h.update(path_text(inp).encode())
    h.update(repr(sorted((k, np.asarray(v).tolist()) for k, v in inp.items() if k.startswith("p_"))).encode())
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "pfcgen:" + h.hexdigest())) + "}"


def _unit_definitions(var_list) -> list[str]:
    units = sorted({u for v in var_list for u in v.unit if u})
    return ["  <UnitDefinitions>", *[f"    <Unit name={quoteattr(u)}/>" for u in units], "  </UnitDefinitions>"]


def _log_categories() -> list[str]:
    return ["  <LogCategories>",
            *[f"    <Category name={quoteattr(n)} description={quoteattr(d)}/>" for n, d in LOG_CATEGORIES],
            "  </LogCategories>"]


def model_description(kind: str, fmi: int, inp: dict, var_list: list[Var], guid: str, sources: list[str]) -> str:
    robot = inp.get("robot")
    ident = _ids(kind, fmi, robot)
    what = ("path following and compliance control (Bischof, Glueck, Kugi), one control step per 1 ms"
            if kind == "controller" else "simulated robot with its contact model (RK4 sub-steps per internal step)")
    desc = f"pfcgen {_robot_name(robot)} {kind}: {what}; experiment {inp['experiment']}"
    ts = repr(float(inp["Ts"]))
    stop = repr(float(inp["steps"] * inp["Ts"]))
    head = ['<?xml version="1.0" encoding="UTF-8"?>']
    if fmi == 2:
        src = ["    <SourceFiles>", *[f"      <File name={quoteattr(s)}/>" for s in sources], "    </SourceFiles>"]
        head += [
            f'<fmiModelDescription fmiVersion="2.0" modelName="{ident}" guid="{guid}" description={quoteattr(desc)}',
            '  generationTool="pfcgen" variableNamingConvention="structured" numberOfEventIndicators="0">',
            f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="false"',
            '    canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false"',
            '    canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false"',
            '    canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false">',
            *src,
            "  </CoSimulation>",
        ]
    else:
        head += [
            f'<fmiModelDescription fmiVersion="3.0" modelName="{ident}" instantiationToken="{guid}"',
            f'  description={quoteattr(desc)} generationTool="pfcgen" variableNamingConvention="structured">',
            f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="false"',
            f'    fixedInternalStepSize="{ts}" canBeInstantiatedOnlyOncePerProcess="false"',
            '    canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="false"',
            '    providesAdjointDerivatives="false" hasEventMode="false" providesIntermediateUpdate="false"/>',
        ]
    body = head + _unit_definitions(var_list) + _log_categories()
    body.append(f'  <DefaultExperiment startTime="0" stopTime="{stop}" stepSize="{ts}"/>')
    body.append("  <ModelVariables>")
    outputs, initial = [], []
    for vr, v in enumerate(var_list):
        attrs = f'name={quoteattr(v.name)} valueReference="{vr}" causality="{v.causality}" variability="{v.variability}"'
        attrs += f" description={quoteattr(v.description)}"
        if v.causality == "output":
            outputs.append(vr)
            initial.append(vr)
        typed = ""
        if v.start is not None:
            typed += ' start="' + " ".join(_num(x, v.type) for x in v.start) + '"'
        units = {u for u in v.unit}
        if v.type == "Real" and len(units) == 1 and next(iter(units)):
            typed += f' unit={quoteattr(next(iter(units)))}'
        if fmi == 2:
            body.append(f"    <ScalarVariable {attrs}>")
            body.append(f"      <{v.type}{typed}/>")
            body.append("    </ScalarVariable>")
        else:
            tag = "Float64" if v.type == "Real" else "Int32"
            if v.count > 1 or v.name.startswith("path."):
                body.append(f"    <{tag} {attrs}{typed}>")
                body.append(f'      <Dimension start="{v.count}"/>')
                body.append(f"    </{tag}>")
            else:
                body.append(f"    <{tag} {attrs}{typed}/>")
    body.append("  </ModelVariables>")
    body.append("  <ModelStructure>")
    if fmi == 2:  # 1-based indices into ModelVariables; outputs at t + h depend on no input at t + h
        body.append("    <Outputs>")
        body += [f'      <Unknown index="{vr + 1}" dependencies=""/>' for vr in outputs]
        body.append("    </Outputs>")
        body.append("    <InitialUnknowns>")
        body += [f'      <Unknown index="{vr + 1}"/>' for vr in initial]
        body.append("    </InitialUnknowns>")
    else:
        body += [f'    <Output valueReference="{vr}" dependencies=""/>' for vr in outputs]
        body += [f'    <InitialUnknown valueReference="{vr}"/>' for vr in initial]
    body.append("  </ModelStructure>")
    body.append("</fmiModelDescription>")
    return "\n".join(body) + "\n"


def build_description(ident: str, fmi: int, sources: list[str]) -> str:
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiBuildDescription fmiVersion="3.0">',
        f'  <BuildConfiguration modelIdentifier="{ident}" description="gcc/clang: -std=c99 -fvisibility=hidden, '
        'link -lm">',
        '    <SourceFileSet language="C99">',
        *[f'      <SourceFile name="{s}"/>' for s in sources],
        "    </SourceFileSet>",
        '    <Library name="m" external="true" description="the C math library (libm)"/>',
        "  </BuildConfiguration>",
        "</fmiBuildDescription>",
        "",
    ])


def config_header(kind: str, fmi: int, inp: dict, var_list: list[Var], guid: str) -> str:
    robot = inp.get("robot")
    s = sizes(robot)
    frame = inp["sim"].ctrl.frame
    ctrl = inp["sim"].ctrl
    step = ctrl.step_function.name if kind == "controller" else \
        "pfc_step" if frame == "parallel-transport" else "pfc_step_frenet"  # the controller's: the Controller's
    extra = state_extra(ctrl.lib.meta, step)  # pfc_step_dc: the torque sent; pfc_step_vo[_dc]: the observer's
    lay = _layout("p_ctrl", robot)
    ident = _ids(kind, fmi, robot)
    lines = [
        f"/* fmu_config.h - {ident}, FMI {fmi}.0, written by `pfcgen fmu`; do not edit. */",
        "#ifndef PFC_FMU_CONFIG_H",
        "#define PFC_FMU_CONFIG_H",
        f'#define PFC_FMU_MODEL_IDENTIFIER "{ident}"',
        f'#define PFC_FMU_GUID "{guid}"',
        f"#define PFC_FMU_FMI_VERSION {fmi}",
        f"#define PFC_FMU_PLANT {int(kind == 'plant')}",
        f"#define PFC_FMU_TS {_c_double(inp['Ts'])}  /* {inp['Ts']!r} s: the fixed internal step */",
        f'#define PFC_FMU_PATH_FILE "{PATH_FILE}"',
        f"#define PFC_FMU_NVARS {len(var_list)}",
        *[f"#define PFC_FMU_{k} {v}  /* from the generated signatures */" for k, v in s.items() if k != "NSEG_MAX"],
        *[f"#define PFC_FMU_P_{e['name'].upper()}_N {e['size']}  /* entries of p_ctrl.{e['name']} */"
          for e in lay["entries"]],
        f"#define PFC_FMU_STEP {step}  /* control.frame = {frame}" +
        (", [loop] delay_compensation" if ctrl.delay_compensation and kind == "controller" else "") +
        (", [loop] velocity_observer" if ctrl.velocity_observer is not None and kind == "controller" else "") + " */",
        f"#define PFC_FMU_X_EXTRA {extra}  /* the step's state beyond x (pfc_step_dc: the torque sent; "
        "pfc_step_vo: the observer's estimate, the torques sent, its flag) */",
        f"#define PFC_FMU_STEP_WORK {step}_work",
        f"#define PFC_FMU_START_REF_SOURCE 0.0",
        "#if PFC_NSEG_MAX != " + str(s["NSEG_MAX"]),
        '#error "fmu_config.h was written for another PFC_NSEG_MAX: re-export the FMU"',
        "#endif",
        "#endif /* PFC_FMU_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


_CAUS = {"parameter": "PFC_C_PARAMETER", "input": "PFC_C_INPUT", "output": "PFC_C_OUTPUT",
         "independent": "PFC_C_INDEPENDENT"}
_VARI = {"fixed": "PFC_V_FIXED", "tunable": "PFC_V_TUNABLE", "discrete": "PFC_V_DISCRETE",
         "continuous": "PFC_V_CONTINUOUS"}


def vars_header(kind: str, fmi: int, inp: dict, var_list: list[Var]) -> str:
    def arr(name, size_macro, values):
        vals = [_c_double(x) for x in np.asarray(values, dtype=float).ravel()]
        return f"static const double {name}[{size_macro}] = {{{', '.join(vals)}}};"

    rows = [f'  {{"{v.name}", PFC_B_{v.block}, PFC_T_{"REAL" if v.type == "Real" else "INT"}, {_CAUS[v.causality]}, '
            f"{_VARI[v.variability]}, {v.offset}, {v.count}}},  /* vr {i} */" for i, v in enumerate(var_list)]
    p_robot = inp["p_plant"] if kind == "plant" else inp["p_robot"]
    return "\n".join([
        f"/* fmu_vars.h - value references and start values of {_ids(kind, fmi, inp.get('robot'))} (FMI {fmi}.0), "
        "written by",
        " * `pfcgen fmu` from the same table as modelDescription.xml; do not edit. Included by pfc_fmu.c only. */",
        "#ifndef PFC_FMU_VARS_H",
        "#define PFC_FMU_VARS_H",
        "static const struct pfc_var pfc_fmu_vars[PFC_FMU_NVARS] = {",
        *rows,
        "};",
        arr("pfc_fmu_start_p_ctrl", "PFC_P_SIZE", inp["p_ctrl"]),
        arr("pfc_fmu_start_p_robot", "PFC_ROBOT_SIZE", p_robot),
        arr("pfc_fmu_start_p_ref", "PFC_PREF_SIZE", inp["p_ref"]),
        arr("pfc_fmu_start_p_contact", "PFC_CONTACT_SIZE", inp["p_contact"]),
        arr("pfc_fmu_start_q", "PFC_FMU_NQ", inp["q0"]),
        arr("pfc_fmu_start_dq", "PFC_FMU_NQ", inp["dq0"]),
        "#endif /* PFC_FMU_VARS_H */",
        "",
    ])


# -- export ------------------------------------------------------------------------------------

def platform_folder(fmi: int) -> str:
    mach = platform.machine().lower()
    arch = {"x86_64": "x86_64", "amd64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}.get(mach, mach)
    if platform.system() != "Linux":
        raise PfcgenError(f"binary FMUs are built for Linux only (this is {platform.system()}): use --source-only")
    if fmi == 2:
        return {"x86_64": "linux64"}.get(arch, f"{arch}-linux")
    return f"{arch}-linux"


def _object_cache(cc: str, src: FsPath, include: FsPath, robot: str | None = None) -> FsPath:
    """<robot>_functions.c compiled once per content and flags (the FMUs differ only in the small files)."""
    _, _, headers = _generated_sources(robot)
    key = hashlib.sha256(src.read_bytes() + b"".join((include / h).read_bytes() for h in headers) +
                         " ".join((cc, *CFLAGS)).encode()).hexdigest()
    d = FsPath(tempfile.gettempdir()) / f"pfcgen-fmu-objects-{os.getuid() if hasattr(os, 'getuid') else 0}"
    d.mkdir(mode=0o700, exist_ok=True)
    obj = d / f"{src.stem}-{key[:20]}.o"
    if not obj.exists():
        tmp = obj.with_suffix(f".{uuid.uuid4().hex}.tmp")
        subprocess.run([cc, *CFLAGS, "-I", str(include), "-c", str(src), "-o", str(tmp)], check=True,
                       capture_output=True, text=True)
        tmp.replace(obj)
    return obj


def compile_binary(src_dir: FsPath, sources: list[str], out: FsPath, cc: str = "gcc", robot: str | None = None) -> None:
    gen, cfiles, _ = _generated_sources(robot)
    objs = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in sources:
            if s in cfiles:
                objs.append(str(_object_cache(cc, src_dir / s, src_dir, robot)))
                continue
            o = FsPath(tmp) / (FsPath(s).stem + ".o")
            r = subprocess.run([cc, *CFLAGS, "-Werror", "-I", str(src_dir), "-c", str(src_dir / s), "-o", str(o)],
                               capture_output=True, text=True)
            if r.returncode:
                raise PfcgenError(f"compiling {s} failed:\n{r.stderr}")
            objs.append(str(o))
        out.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([cc, *LDFLAGS, *objs, "-o", str(out), *LIBS], check=True, capture_output=True, text=True)


def export_inputs(experiment: str = "free-space", cfg: dict | None = None, robot: str | None = None) -> dict:
    """The run inputs of `pfcgen simulate EXPERIMENT --robot ROBOT` with cfg: start values of every variable."""
    from .embed import DEFAULT_ROBOT, run_inputs

    robot = robot or DEFAULT_ROBOT
    if robot not in robots():
        raise PfcgenError(f"unknown robot {robot!r}; generated: {', '.join(robots()) or 'none'} "
                          f"(`pfcgen generate --robot {robot}` first)")
    inp = run_inputs(experiment, cfg or {}, robot)
    if inp["noise"] is not None:
        raise PfcgenError("[sensor] noise > 0: the plant FMU has no random generator; feed the input f_noise "
                          "instead and export with noise = 0")
    return inp


def check_carried(sim, plant: bool) -> None:
    """The FMUs hold the generated step (pfc_step, pfc_step_frenet, pfc_step_dc with [loop]
    delay_compensation) and the generated plant: what sits between them in a simulation (encoders,
    delays, drives) is the co-simulation's, and one path is exported; the rest is refused in one line."""
    from ..sim.drive import KEYS

    given = [f"[{sec}] {k}" for sec, keys in KEYS.items() for k in keys if k in sim.cfg.get(sec, {})]
    if given:
        raise PfcgenError(f"{', '.join(given)} model the robot's encoders and drives between controller "
                          "and plant, which the co-simulation connects: export without them")
    if sim.changes:
        raise PfcgenError("[[path.changes]]: an FMU follows the one path it is exported with")
    if sim.ctrl.on_contact_lost != "hold":
        raise PfcgenError("[force] on_contact_lost = \"stop\": the FMU steps on; the master reads CONTACT_LOST "
                          "in the controller's status and stops the co-simulation itself")
    if plant and sim.plant is not None and sim.plant.name != "plant_step":
        raise PfcgenError("[plant] integrator = \"fast\": the plant FMU steps plant_step")
    if plant and sim.ctrl.torque_interface != "full":  # the controller FMU sends tau less g(q) then
        raise PfcgenError(f"[robot] torque_interface = \"{sim.ctrl.torque_interface}\": the plant FMU adds "
                          "nothing to the torque it gets; export the plant without it (the controller FMU takes it)")
    if plant and sim.ctrl.external != "wrench":
        raise PfcgenError(f"[sensor] external = \"{sim.ctrl.external}\": the plant FMU outputs the sensor's "
                          "wrench; export the plant without it (the controller FMU takes it)")


def export_fmu(out, fmi: int = 2, plant: bool = False, experiment: str = "free-space", cfg: dict | None = None,
               source_only: bool = False, robot: str | None = None, cc: str = "gcc", inputs: dict | None = None) -> dict:
    """Write the FMU `out`; returns a summary (identifier, GUID, variables, size)."""
    if fmi not in FMI_LAYER:
        raise PfcgenError(f"--fmi must be 2 or 3, got {fmi}")
    if inputs is not None:
        if robot is not None and robot != inputs.get("robot"):
            raise PfcgenError(f"the inputs are of robot {inputs.get('robot')!r}, not {robot!r}")
        robot = inputs.get("robot")
    elif robot is not None and robot not in robots():
        raise PfcgenError(f"unknown robot {robot!r}; generated: {', '.join(robots()) or 'none'}")
    gen, cfiles, hfiles = _generated_sources(robot)
    missing = [f for f in cfiles + hfiles if not (gen / f).exists()]
    if missing:
        raise PfcgenError(f"{', '.join(missing)} not found in {gen}: run `make generate` (or `pfcgen generate`) first")
    kind = "plant" if plant else "controller"
    inp = inputs or export_inputs(experiment, cfg, robot)
    robot = inp["robot"]
    if plant and inp["sim"].plant_engine != "generated":
        raise PfcgenError(f"[plant] engine = {inp['sim'].plant_engine!r}: the plant FMU holds the generated plant only; "
                          "export it with the generated plant (the default)")
    check_carried(inp["sim"], plant)
    var_list = variables(kind, fmi, inp)
    guid = _guid(kind, fmi, inp, var_list)
    ident = _ids(kind, fmi, robot)
    sources = list(cfiles) + list(CORE_SOURCES) + [FMI_LAYER[fmi]]
    out = FsPath(out)
    with tempfile.TemporaryDirectory() as tmp:
        root = FsPath(tmp)
        src = root / "sources"
        src.mkdir()
        for f in cfiles + hfiles:
            shutil.copyfile(gen / f, src / f)
        for f in CORE_SOURCES + CORE_HEADERS + (FMI_LAYER[fmi],):
            shutil.copyfile(TEMPLATE / f, src / f)
        (src / "fmu_config.h").write_text(config_header(kind, fmi, inp, var_list, guid))
        (src / "fmu_vars.h").write_text(vars_header(kind, fmi, inp, var_list))
        (src / "buildDescription.xml").write_text(build_description(ident, fmi, sources))
        (root / "resources").mkdir()
        (root / "resources" / PATH_FILE).write_text(path_text(inp))
        (root / "modelDescription.xml").write_text(model_description(kind, fmi, inp, var_list, guid, sources))
        if not source_only:
            compile_binary(src, sources, root / "binaries" / platform_folder(fmi) / f"{ident}.so", cc, robot)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp_zip = out.with_name(out.name + ".part")
        with zipfile.ZipFile(tmp_zip, "w", zipfile.ZIP_DEFLATED) as z:
            for p in sorted(root.rglob("*")):
                if p.is_file():
                    z.write(p, p.relative_to(root).as_posix())
        tmp_zip.replace(out)
    n_scalars = sum(v.count for v in var_list if v.causality != "independent")
    return {"fmu": str(out), "robot": robot, "kind": kind, "fmi": fmi, "model_identifier": ident, "guid": guid,
            "experiment": inp["experiment"], "variables": len(var_list), "scalars": n_scalars,
            "by_causality": {c: sum(1 for v in var_list if v.causality == c)
                             for c in ("input", "output", "parameter", "independent")},
            "bytes": out.stat().st_size, "binary": not source_only}


def _cmd_fmu(args):
    from ..sim import config as cfgmod

    cfg = cfgmod.load(args.config) if args.config else {}
    s = export_fmu(args.out, fmi=args.fmi, plant=args.plant, experiment=args.experiment, cfg=cfg,
                   source_only=args.source_only, robot=args.robot)
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        print(f"wrote {s['fmu']}: {s['model_identifier']} (FMI {s['fmi']}.0 co-simulation, "
              f"{'binary + sources' if s['binary'] else 'sources only'}), {s['variables']} variables "
              f"({s['scalars']} values), {s['bytes']} bytes, experiment {s['experiment']}")
    return 0


def add_parser(sub) -> None:
    f = sub.add_parser("fmu", help="write the controller (or with --plant the simulated robot) as an FMI 2.0/3.0 "
                       "co-simulation FMU")
    f.add_argument("out", help="output file, e.g. out/fmu/controller.fmu")
    f.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    f.add_argument("--plant", action="store_true", help="the simulated robot with its contact model instead")
    f.add_argument("--robot", help="robot, any that `pfcgen generate` wrote (default: delta)")
    f.add_argument("--experiment", choices=["free-space", "compliance", "polishing"], default="free-space",
                   help="whose defaults (path, reference, gains, workpiece) give the start values")
    f.add_argument("--config", help="TOML file overriding the experiment's defaults (as for simulate); its "
                   "[path] is written into the FMU")
    f.add_argument("--source-only", action="store_true", help="sources and buildDescription only, no binary")
    f.add_argument("--json", action="store_true", help="print the summary as JSON")
    f.set_defaults(func=_cmd_fmu)
