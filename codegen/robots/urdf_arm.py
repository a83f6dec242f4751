"""Serial 6- and 7-DOF arms from a URDF: kinematics and dynamics (1) by ADAM's CasADi backend.

The URDF is read once, by urdf_checks (defusedxml, no DTD, every element checked), which reports
bad input by name; here the chain from the root link to the tool is checked, and ADAM
(adam-robotics) builds the SX expressions from the checked tree written out again.
ADAM is a floating-base library; the fixed-base equations are the joint block of its
floating-base quantities with base pose = identity and base twist = 0 (exact, not an
approximation). Joints that are not actuated are frozen at zero by ADAM.

Frame: the URDF's root link is the world, gravity along its -z. The tool frame's origin is the
output y_t = h(q), its rotation R(q) (world <- tool) the orientation (m_r = 3, see model.py);
J = [J_t; J_omega] in ADAM's MIXED representation (linear velocity of the tool origin and angular
velocity, both in world axes; Pinocchio's LOCAL_WORLD_ALIGNED).

A 7-joint (redundant) arm needs one extra output y_n = h_n(q) (redundancy.py: --redundancy SPEC)
so that J_hat is square; it is a row of the controller's model (Model.h_n), not of the plant's.
"""
from __future__ import annotations

import copy
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import casadi as ca
import numpy as np

from ..layout import Entry, Layout
from ..model import Model
from .urdf_checks import URDFError, moving_inertias, read as _read, unit_axis
from .chain_dynamics import inverse_dynamics as chain_inverse_dynamics, kinematics as chain_kinematics, \
    mass_matrix as chain_mass_matrix
from .iiwa14 import JOINTS as IIWA_JOINTS, NOMINAL_Q as IIWA_NOMINAL, REDUNDANCY as IIWA_REDUNDANCY, \
    TOOL as IIWA_TOOL, URDF_PATH as IIWA_URDF
from .spec import RobotError
from .urdf_chain import Chain, chain_of
from .redundancy import OPTIONS as REDUNDANCY_OPTIONS, parse as parse_redundancy, output as redundancy_output

M_T, M_R = 3, 3
N_JOINTS = M_T + M_R  # fully actuated: square J for the law (30)
MAX_JOINTS = N_JOINTS + 1  # a redundant arm: one extra output (redundancy.py) keeps J_hat square
HADAMARD_NOMINAL = 1e-2  # |det J| / prod(row norms) at nominal_q: well away from singularities
LIMIT_MARGIN = 0.1  # nominal_q keeps this fraction of each joint's range from its limits

# The bundled arms (example-robot-data): URDF below the package's robots/ folder and tool frame.
_BUNDLED = {
    "ur3": ("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),  # fingers off the chain: locked
}
# ... and pfcgen's own: URDF (package data) and tool frame; their joints' friction is the URDF's <dynamics>
_OWN = {"iiwa14": (IIWA_URDF, IIWA_TOOL)}
BUNDLED = tuple(_BUNDLED) + tuple(_OWN)
_ROBOTS_DIR = "share/example-robot-data/robots/"

# Known good configurations by joint names: the UR's elbow-up "home" with the wrist bent.
_UR_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
              "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
_PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
# ... the Panda's "ready" pose (libfranka's examples; the hand pointing down) and the iiwa's
# (the arm along +y, the elbow bent 75 degrees, the flange pointing down; q_3 = 0; iiwa14.py)
_KNOWN_NOMINAL = {_UR_JOINTS: (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0),
                  _PANDA_JOINTS: (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4),
                  IIWA_JOINTS: IIWA_NOMINAL}


@dataclass
class ArmSpec:
    name: str  # C identifier: prefix of the generated symbols
    model: Model  # the controller's: the recursions along the chain (chain_model)
    plant_model: Model  # the simulated plant's and the robot's own functions': ADAM's (adam_model)
    chain: Chain
    params: Layout  # p_robot: runtime parameters of the generated code
    joints: list[dict]  # name, type, lower, upper, velocity, effort, in q order (chain order)
    tool: str
    base: str  # root link of the URDF (the world)
    urdf: str  # absolute path
    nominal_q: np.ndarray
    family: str = "urdf_arm"
    m_r: int = M_R
    redundancy: dict | None = None  # a 7-joint arm's extra output (redundancy.parse), else None


def robot_layout(joints, friction=None) -> Layout:
    """p_robot of an arm: gravity and joint friction, one entry per joint in q order; friction:
    the nominal (d_visc, f_coulomb) per joint (pfcgen's own URDFs' <dynamics>), else the defaults."""
    n = len(joints)
    order = ", ".join(j["name"] for j in joints)
    # nominal friction mild enough for the plant's 0.1 ms RK4 sub-steps on light wrist links:
    # h (d_visc + f_coulomb / v_coulomb) / M_ii stays below 0.5 on the UR5 and UR10
    d_visc, f_coulomb = friction if friction is not None else (0.5, 0.2)
    return Layout("p_robot", [
        Entry("g", 1, 9.81, "m/s^2", "gravity along -z of the base (root link)"),
        Entry("d_visc", n, d_visc, "N m s/rad (N s/m)", f"viscous friction per joint ({order})"),
        Entry("f_coulomb", n, f_coulomb, "N m (N)", "Coulomb friction per joint"),
        Entry("v_coulomb", 1, 0.1, "rad/s (m/s)", "smoothing velocity of tanh in the Coulomb term"),
        Entry("mass_scale", 1, 1.0, "-", "scale of every link's mass and inertia (a plant's mass error; exact, "
              "since M and the rigid-body bias are linear in the inertial parameters)"),
    ])


def friction(dq, d_visc, f_coulomb, v_coulomb, smooth=ca.tanh):
    """tau_f: viscous plus smooth Coulomb friction, per joint; smooth: tanh or an expression of
    the same function (tanh_by_exp)."""
    return d_visc * dq + f_coulomb * smooth(dq / v_coulomb)


def tanh_by_exp(x):
    """tanh x = 1 - 2 / (exp(2 x) + 1): one exp instead of libm's tanh (glibc's calls expm1; about
    50 instructions against 140); its error, below 4e-16 absolute (3.3e-16 measured on [-40, 40]),
    is the Coulomb term's rounding. exp(2 x) = Inf gives 1 and 0 gives -1, so it stays finite for
    every finite x."""
    return 1 - 2 / (ca.exp(2 * x) + 1)


# -- URDF reading and checks ---------------------------------------------------------------------

def _joint_dict(el: ET.Element, where: str) -> dict:
    name, jtype = el.get("name"), el.get("type")
    parent, child = el.find("parent"), el.find("child")
    if name is None or jtype is None or parent is None or child is None:
        raise URDFError(f"{where}: a <joint> needs name, type, <parent link> and <child link>")
    lim = el.find("limit")

    def get(key):
        if lim is None or lim.get(key) is None:
            return None
        try:
            return float(lim.get(key))
        except ValueError:
            raise URDFError(f"{where}: joint {name!r} has <limit {key}={lim.get(key)!r}>, not a number") from None

    return {"name": name, "type": jtype, "parent": parent.get("link"), "child": child.get("link"),
            "lower": get("lower"), "upper": get("upper"), "velocity": get("velocity"),
            "effort": get("effort")}


def _chain(path: Path, root: ET.Element, tool: str):
    """Root link and the joints from it to `tool`, in chain order (root first)."""
    links = [l.get("name") for l in root.findall("link")]
    joints = [_joint_dict(j, str(path)) for j in root.findall("joint")]  # direct children only
    if tool not in links:
        raise URDFError(f"{path}: unknown tool frame {tool!r}; the links are: {', '.join(links)}")
    by_child = {j["child"]: j for j in joints}
    roots = [l for l in links if l not in by_child]
    if len(roots) != 1:
        raise URDFError(f"{path}: expected one root link (a link no joint moves), found {roots}")
    chain, link = [], tool
    while link in by_child:
        j = by_child[link]
        chain.append(j)
        link = j["parent"]
        if len(chain) > len(joints):
            raise URDFError(f"{path}: the joints form a loop through link {link!r}")
    if link != roots[0]:
        raise URDFError(f"{path}: tool {tool!r} is not connected to the root link {roots[0]!r}")
    movable = [j for j in joints if j["type"] != "fixed"]
    return roots[0], chain[::-1], movable


def _actuated(path: Path, tool: str, chain, movable, joints, redundant: bool = False):
    """The actuated joints: the chain's movable joints, or the given names (in chain order);
    redundant: an extra output is given (--redundancy), so 7 joints are allowed."""
    on_chain = [j for j in chain if j["type"] != "fixed"]
    if joints is None:
        chosen = on_chain
    else:
        known = {j["name"] for j in movable}
        for name in joints:
            if name not in known:
                raise URDFError(f"{path}: unknown joint {name!r}; the movable joints are: "
                                f"{', '.join(j['name'] for j in movable)}")
        twice = sorted({n for n in joints if list(joints).count(n) > 1})
        if twice:
            raise URDFError(f"{path}: joint(s) {', '.join(twice)} given more than once")
        names = {j["name"] for j in on_chain}
        off = [n for n in joints if n not in names]
        if off:
            raise URDFError(f"{path}: joint(s) {', '.join(off)} not on the chain to {tool!r} "
                            f"(the chain has: {', '.join(j['name'] for j in on_chain)})")
        chosen = [j for j in on_chain if j["name"] in set(joints)]
    cont = [j["name"] for j in chosen if j["type"] == "continuous"]
    if cont:
        raise URDFError(f"{path}: joint(s) {', '.join(cont)} are 'continuous'; an arm joint must be "
                        "'revolute' with <limit lower upper> (edit the URDF)")
    other = [f"{j['name']} ({j['type']})" for j in chosen if j["type"] not in ("revolute", "prismatic")]
    if other:
        raise URDFError(f"{path}: joint(s) {', '.join(other)} are neither revolute nor prismatic")
    _check_count(path, tool, chosen, joints is None, redundant)
    for j in chosen:
        if j["lower"] is None or j["upper"] is None or not j["lower"] < j["upper"]:
            raise URDFError(f"{path}: joint {j['name']!r} needs <limit lower=... upper=...> "
                            f"with lower < upper (has lower={j['lower']}, upper={j['upper']})")
    return [{k: j[k] for k in ("name", "type", "lower", "upper", "velocity", "effort")} for j in chosen]


def _check_count(path, tool, chosen, from_chain: bool, redundant: bool):
    """6 actuated joints, or 7 with an extra output (--redundancy); anything else is refused."""
    n = len(chosen)
    if n == N_JOINTS and not redundant or n == MAX_JOINTS and redundant:
        return
    names = ", ".join(j["name"] for j in chosen)
    what = (f"the chain from the base to {tool!r} has {n} actuated joints" if from_chain
            else f"{n} actuated joints given")
    if n == MAX_JOINTS:
        hint = (f"the arm is redundant and the law (30) needs a square J_hat ({N_JOINTS} x {N_JOINTS}): lock "
                f"1 joint(s) by naming the other {N_JOINTS} with --joints, or give one extra output with "
                f"--redundancy {' or '.join(REDUNDANCY_OPTIONS)} (e.g. joint:{chosen[2]['name']})")
    elif n > MAX_JOINTS:
        hint = (f"at most {MAX_JOINTS} joints ({N_JOINTS}, or {MAX_JOINTS} with --redundancy): lock "
                f"{n - MAX_JOINTS} or more by naming the others with --joints")
    elif redundant:
        hint = f"--redundancy is for a {MAX_JOINTS}-joint arm; a {N_JOINTS}-joint arm takes none"
    else:
        hint = f"a fully actuated arm with position and orientation needs {N_JOINTS}"
    raise URDFError(f"{path}: {what} ({names}); {hint}")


def _c_name(name, root: ET.Element, path: Path) -> str:
    """The given name, which must be a C identifier, or the URDF's robot name made one."""
    if name is None:
        return _c_identifier(root.get("name") or path.stem)
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise URDFError(f"robot name {name!r} is not a C identifier (letters, digits, _; no digit first)")
    return name


def _c_identifier(text: str) -> str:
    ident = re.sub(r"\W", "_", text.lower(), flags=re.ASCII)
    return ident if ident and not ident[0].isdigit() else "arm_" + ident


# -- nominal configuration ---------------------------------------------------------------------

def hadamard_ratio(J) -> float:
    """|det J| / prod(row norms): 1 for orthogonal rows, 0 at a singularity (scale-free)."""
    J = np.asarray(J, dtype=float)
    with np.errstate(invalid="ignore"):  # NaN (an arm angle where it is undefined) is not regular either
        return float(abs(np.linalg.det(J)) / np.prod(np.linalg.norm(J, axis=1)))


def _nominal_q(joints, jacobian, path) -> np.ndarray:
    """A configuration well inside the limits where J (with a redundant arm's extra row: J_hat's
    q-dependent part) is regular: a known one for the joint names,
    else the range midpoints clipped to +-pi/2, else deterministic alternatives around them."""
    lo = np.array([j["lower"] for j in joints])
    hi = np.array([j["upper"] for j in joints])
    margin = LIMIT_MARGIN * (hi - lo)
    a, b = lo + margin, hi - margin  # every candidate stays in [a, b]
    mid = np.clip(np.clip(0.5 * (lo + hi), -np.pi / 2, np.pi / 2), a, b)
    candidates = []
    known = _KNOWN_NOMINAL.get(tuple(j["name"] for j in joints))
    if known is not None and np.all(np.array(known) >= a) and np.all(np.array(known) <= b):
        candidates.append(np.array(known))
    candidates.append(mid)
    alternate = np.array([1.0, -1.0] * (len(joints) // 2) + [1.0] * (len(joints) % 2))
    for step in (0.5, -0.5, 1.0, -1.0):  # zig-zag bends: away from stretched/aligned axes
        candidates.append(np.clip(mid + step * alternate, a, b))
    rng = np.random.default_rng(8)  # fixed seed: the same nominal_q on every run
    c, d = np.clip(-np.pi / 2, a, b), np.clip(np.pi / 2, a, b)
    candidates += [rng.uniform(c, d) for _ in range(8)]
    best_ratio = 0.0
    for q in candidates:
        ratio = hadamard_ratio(jacobian(q))
        if ratio >= HADAMARD_NOMINAL:
            return q
        best_ratio = max(best_ratio, ratio)
    raise URDFError(f"{path}: J is singular (Hadamard ratio <= {best_ratio:.2g}) at every tried "
                    f"configuration: do the {len(joints)} joints move the tool in all 6 directions"
                    + (" with the extra output held?" if len(joints) > N_JOINTS else "?"))


# -- ADAM -----------------------------------------------------------------------------------

def _with_urdf_defaults(root: ET.Element) -> str:
    """The URDF as a string with the defaults ADAM 0.5 does not fill in written out: a missing
    joint or inertial <origin> is the identity, a missing joint <axis> is x (URDF spec), an axis
    is normalised.
    <transmission> and <gazebo> are dropped: not dynamics, and urdf_parser_py warns on them; so are
    <dynamics> attributes other than damping and friction (the Panda's D, K, mu_coulomb, mu_viscous),
    which ADAM does not read."""
    root = copy.deepcopy(root)
    for el in root.findall("transmission") + root.findall("gazebo"):
        root.remove(el)
    for el in root.findall("joint/dynamics"):
        for key in [k for k in el.attrib if k not in ("damping", "friction")]:
            del el.attrib[key]
    for el in root.findall("joint") + root.findall("link/inertial"):
        if el.find("origin") is None:
            ET.SubElement(el, "origin", xyz="0 0 0", rpy="0 0 0")
    for el in root.findall("joint"):
        if el.get("type") != "fixed" and el.find("axis") is None:
            ET.SubElement(el, "axis", xyz="1 0 0")
        elif el.get("type") != "fixed":
            el.find("axis").set("xyz", unit_axis(el.find("axis")))  # within AXIS_TOLERANCE of unit: normalised
    return ET.tostring(root, encoding="unicode")


def _adam_algorithms(root: ET.Element, names: list[str]):
    """ADAM's rigid-body algorithms on SX for the actuated joints `names` (others frozen at 0)."""
    from adam.casadi.casadi_like import SpatialMath  # heavy import: only where a model is built
    from adam.core import RBDAlgorithms
    from adam.core.constants import Representations
    from adam.model import Model as AdamModel, build_model_factory

    math_ = SpatialMath()
    model = AdamModel.build(factory=build_model_factory(_with_urdf_defaults(root), math_),
                            joints_name_list=names)
    # ADAM 0.5 stacks three 3-vectors of zeros under a prismatic axis (12 x 1): give those joints
    # the 6 x 1 motion subspace [axis; 0] before the algorithms cache it
    zero = math_.zeros(1)
    for joint in model.joints.values():
        if joint.type == "prismatic":
            a = joint.axis
            joint.motion_subspace = (lambda a=a: math_.vertcat(a[0], a[1], a[2], zero, zero, zero))
    rbd = RBDAlgorithms(model=model, math=math_)
    rbd.set_frame_velocity_representation(Representations.MIXED_REPRESENTATION)
    return rbd


# -- the model -------------------------------------------------------------------------------

def urdf_friction(root: ET.Element, names) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(damping, friction) of each named joint's <dynamics> (missing: 0), in the order of names."""
    dyn = {j.get("name"): j.find("dynamics") for j in root.findall("joint")}

    def value(name, key):
        el = dyn.get(name)
        return 0.0 if el is None or el.get(key) is None else float(el.get(key))

    return tuple(value(n, "damping") for n in names), tuple(value(n, "friction") for n in names)


def arm_model(urdf, tool, joints=None, name=None, redundancy=None, friction_from_urdf=False) -> ArmSpec:
    """The arm of `urdf` with the output frame `tool` as a Model (1) with m_t = m_r = 3, twice:
    the controller's from the recursions along the chain (chain_model) and the plant's from ADAM
    (adam_model), two derivations of the same quantities (the same numbers to rounding).

    `joints`: the 6 actuated joints, or 7 with `redundancy` (the extra output's SPEC, redundancy.py;
    default: the movable joints on the chain from the root link to `tool`); q follows the chain
    order whatever the order given. Other joints are locked at 0. friction_from_urdf: p_robot's
    d_visc and f_coulomb default to the joints' <dynamics damping friction> (pfcgen's own URDFs),
    else to the generic defaults (robot_layout).
    """
    path, root = _read(urdf)
    base, chain, movable = _chain(path, root, tool)
    arm_joints = _actuated(path, tool, chain, movable, joints, redundant=redundancy is not None)
    moving_inertias(path, root, next(j["child"] for j in chain if j["name"] == arm_joints[0]["name"]))
    name = _c_name(name, root, path)
    names = [j["name"] for j in arm_joints]
    layout = robot_layout(arm_joints, urdf_friction(root, names) if friction_from_urdf else None)
    n = len(arm_joints)
    q, dq = ca.SX.sym("q", n), ca.SX.sym("dq", n)
    p = ca.SX.sym("p_robot", layout.size)
    arm_chain = chain_of(root, tool, names)
    red = None if redundancy is None else parse_redundancy(redundancy, arm_joints, path, arm_chain)
    plant = adam_model(name, root, tool, names, q, dq, p, layout)
    h_n = None if red is None else redundancy_output(red, q, arm_chain)
    model = chain_model(name, arm_chain, q, dq, p, layout, h_n)
    J_sq = plant.J if h_n is None else ca.vertcat(plant.J, ca.jacobian(h_n, q))
    jacobian = ca.Function("jacobian", [q], [J_sq])
    return ArmSpec(name=model.name, model=model, plant_model=plant, chain=arm_chain, params=layout, joints=arm_joints,
                   tool=tool, base=base, urdf=str(path), nominal_q=_nominal_q(arm_joints, jacobian, path),
                   redundancy=red)


def _model(name, q, dq, p, layout, aux=None, **terms) -> Model:
    """An arm's Model: h(q) exists everywhere (valid = 1), gravity and the tool rotation given;
    aux: (symbols, their values in q), else none (ADAM's model)."""
    sym, value = aux if aux is not None else (ca.SX(0, 1), ca.SX(0, 1))
    rate = ca.jacobian(value, q) if aux is not None else ca.SX(0, q.numel())
    return Model(name=name, q=q, dq=dq, params=p, aux=sym, aux_value=value, aux_rate=rate, valid=ca.SX(1), m_t=M_T,
                 g=p[layout.index("g")], **terms)


def _friction(dq, p, layout, smooth=ca.tanh):
    return friction(dq, p[layout.slice("d_visc")], p[layout.slice("f_coulomb")], p[layout.index("v_coulomb")], smooth)


def adam_model(name, root, tool, names, q, dq, p, layout) -> Model:
    """M(q), the bias h(q, dq), the tool pose and J by ADAM's rigid-body algorithms (the
    fixed-base joint block of its floating-base quantities)."""
    rbd = _adam_algorithms(root, names)
    H_base = ca.SX.eye(4)  # base pose = identity, base twist = 0: the fixed-base joint block
    T_tool = rbd.forward_kinematics(tool, H_base, q).array
    J = rbd.relative_jacobian(tool, q).array  # [linear; angular] in world axes (MIXED)
    D = rbd.crba(H_base, q)[0].array[6:, 6:]
    # gravity as a symbol: the RNEA is linear in it, so n is exact at every runtime g
    gravity = ca.vertcat(0, 0, -p[layout.index("g")], 0, 0, 0)
    bias = rbd.rnea(H_base, q, ca.SX.zeros(6), dq, gravity).array[6:]  # Coriolis/centrifugal + gravity
    # ADAM rebuilds the same link transforms for each quantity: merge them once
    s = p[layout.index("mass_scale")]
    h, R, J, D, n = ca.cse([T_tool[:3, 3], T_tool[:3, :3], J, s * D, s * bias + _friction(dq, p, layout)])
    return _model(name, q, dq, p, layout, h=h, J=J, D=D, n=n, R=R)


def chain_model(name, chain: Chain, q, dq, p, layout, h_n=None) -> Model:
    """The same model by the recursions along the chain (chain_dynamics): pose, J and J-dot dq by
    the forward recursion, D by the composite rigid bodies, n and the inverse dynamics D ddq + n
    by Newton-Euler (mass_scale scales the rigid-body terms, exactly: they are linear in the
    inertial parameters; the friction is added). The revolute joints' cos q and sin q are the
    model's auxiliary symbols: the step's output function evaluates them once with y_t, and
    pfc_law, which receives them, evaluates no sine or cosine of its own."""
    trig, aux = revolute_trig(chain, q)
    kin = chain_kinematics(chain, q, dq, trig=trig)
    gravity = ca.vertcat(0, 0, -p[layout.index("g")])
    s, tau_f = p[layout.index("mass_scale")], _friction(dq, p, layout, tanh_by_exp)

    def inverse_dynamics(ddq):
        return s * chain_inverse_dynamics(chain, q, dq, ddq, gravity, trig=trig) + tau_f

    D = s * chain_mass_matrix(chain, kin)
    return _model(name, q, dq, p, layout, aux=aux, h=kin.h, J=kin.J, D=D, n=inverse_dynamics(ca.SX.zeros(q.numel())),
                  R=kin.R, Jdot_dq_value=kin.accel, inverse_dynamics=inverse_dynamics, h_n=h_n, tau_f=tau_f)


def revolute_trig(chain: Chain, q):
    """((cos q, sin q) for the recursions, (aux symbols, their values)): the revolute joints'
    cosines and sines as symbols cos_<k>, sin_<k> (a prismatic joint's entries: cos q, sin q, unused)."""
    rev = [k for k, b in enumerate(chain.bodies) if b.kind == "revolute"]
    c, s = ca.SX.sym("cos_q", len(rev)), ca.SX.sym("sin_q", len(rev))
    cos_q, sin_q = ca.cos(q), ca.sin(q)
    values = ca.vertcat(cos_q[rev], sin_q[rev])
    cos_q[rev], sin_q[rev] = c, s
    return (cos_q, sin_q), (ca.vertcat(c, s), values)


# -- bundled arms ----------------------------------------------------------------------------

def example_robot_data_dir() -> Path:
    """example-robot-data's robots/ folder, found from the installed distribution's file list."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise URDFError("the bundled arms need example-robot-data (pip install example-robot-data)") from None
    for f in dist.files or ():
        s = f.as_posix()
        if _ROBOTS_DIR in s:
            return Path(dist.locate_file(s[: s.index(_ROBOTS_DIR) + len(_ROBOTS_DIR)]))
    raise URDFError(f"example-robot-data {dist.version} has no {_ROBOTS_DIR} folder")


# the default extra output of a bundled redundant arm (libfranka's elbow and the peer use joint 3)
BUNDLED_REDUNDANCY = {"panda": "joint:panda_joint3", "iiwa14": IIWA_REDUNDANCY}


def is_own(name: str) -> bool:
    """A bundled arm whose URDF pfcgen writes (its friction is the URDF's)."""
    return name in _OWN


def bundled_urdf(name: str) -> tuple[str, str, list[str]]:
    """(URDF path, tool frame, actuated joints in chain order) of a bundled arm."""
    if name not in BUNDLED:
        raise URDFError(f"unknown bundled arm {name!r}; known: {', '.join(BUNDLED)}")
    if name in _OWN:
        file, tool = _OWN[name]
    else:
        rel, tool = _BUNDLED[name]
        file = example_robot_data_dir() / rel
    path, root = _read(file)
    _, chain, movable = _chain(path, root, tool)
    return str(path), tool, [j["name"] for j in _actuated(path, tool, chain, movable, None,
                                                          redundant=name in BUNDLED_REDUNDANCY)]
