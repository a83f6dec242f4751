"""MuJoCo as an independent plant for a serial arm from URDF (`[plant] engine = "mujoco"`).

The controller's generated plant (codegen/plant.py) integrates the symbolic dynamics with RK4
sub-steps; this class runs the same URDF in MuJoCo, so that a closed loop against it checks the
generated plant with a physics engine that shares no code with it. Choices, each made so that
the two plants model the same system:

- Dynamics from `<inertial>` only: `<visual>` and `<collision>` are stripped from an in-memory copy
  of the URDF (meshes, .dae in particular, cannot break the load; there are no contacts), and the
  compiler block keeps every link a body (`fusestatic="false"`: the tool frame survives).
- Joints not listed are fixed at zero in that copy (as ADAM freezes them).
- No joint limits or other constraints: the generated plant has none. In free space the
  constraints are off (`mjDSBL_CONSTRAINT`); with a workpiece its contacts with the tool are the
  only ones (below). URDF joint damping, frictionloss and stiffness, and armature, are zeroed (ADAM
  and Pinocchio ignore them).
- Friction is the generated plant's smooth model, tau_f = d_visc dq + f_coulomb tanh(dq / v_coulomb),
  applied through `qfrc_applied`. MuJoCo's frictionloss is a constraint (dry friction, not smooth)
  and would be a different model. `qfrc_applied` is constant inside one `mj_step`, so tau_f is
  re-evaluated from the state at the start of every sub-step and held over its RK4 stages.
  (A passive-force callback, `mujoco.set_mjcb_passive`, would put tau_f in every stage, as the
  generated plant does, but it is one callback for the whole process; not used.)
- Integrator RK4, timestep dt / substeps, gravity [0, 0, -g] set explicitly (MuJoCo's default step
  is 2 ms, ADAM's default gravity 9.80665).
- tau is held over dt (zero-order hold). An external wrench [f; m] (world axes) acts at the tool
  frame origin: it goes through `xfrc_applied` on a massless body added at that origin, which MuJoCo
  maps to J^T wrench at the configuration of every RK4 stage, as the generated plant does.

The workpiece (`Workpiece`: the generated plant's p_contact entries) is one MuJoCo geom placed as
the generated plant's surface: a plane (a box where [workpiece] extent ends it), a cylinder (capped
where it ends, along its axis) or a sphere; a sphere that ends, or a cylinder ending across its
axis, is refused. The disc face is the generated plant's 19 sample points (codegen/plate_plant.py),
each the lowest point of a small sphere (SPHERE_RADIUS) on the tool, each with its share of the
shell's stiffness and damping: the same discretisation, so that a flat face has the same stiffness
whatever touches (one flat cylinder geom would give MuJoCo's own 1 to 4 contact points, each with
the whole stiffness, and a stiffness that jumps as they change), and a tilted face touches on its
rim. Every sphere-workpiece pair is an explicit contact pair with MuJoCo's analytic colliders
(sphere against plane, box, cylinder, sphere). Its force is MuJoCo's solver's, read with
mj_contactForce: with the impedance IMP and solref's direct form (-stiffness, -damping) scaled by
MuJoCo's inverse-weight estimate, the normal force is the generated plant's shell law
k_i depth - d_i v_n (>= 0) to ~0.3 %; the friction is MuJoCo's elliptic cone with the generated
plant's mu (Coulomb while sliding, a stiff soft constraint while stuck; _set_contact_parameters).

Expected agreement (measured in tests/test_mujoco_plant.py, UR5 and UR10). M(q), h(q, dq), the tool
pose and the Jacobian agree with Pinocchio, and so with ADAM's symbolic model, to rounding (<= 1e-13);
accelerations to ~1e-13 relative. Both plants integrate with the same RK4 and step h, so without
friction they agree to rounding, amplified only by the motion's own sensitivity. With friction they
differ at first order in h, because the generated plant evaluates tau_f in every RK4 stage and this
plant once per sub-step: over 1 s at h = 0.1 ms, ~5e-5 rad and ~2e-4 rad/s on the test trajectory,
halving with h (against an RK4 of Pinocchio's ABA with friction held per sub-step, like this plant:
2e-15 rad). Either scheme is only meaningful while h (d_visc + f_coulomb / v_coulomb) (M^-1)_ii stays
well below 2 (the stability limit of a force held over a step; RK4 in every stage: 2.8). Beyond, a
stick phase chatters instead of creeping and the two plants part: 2.6e-2 rad over 1 s on the UR10's
light wrist 3 with f_coulomb = 0.5 N m, v_coulomb = 0.01 rad/s (that number is 9.5 there).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from ..errors import PfcgenError
from .workpiece import NO_END

# without fusestatic="false" the tool frame's body is fused into its parent
COMPILER = {"fusestatic": "false", "discardvisual": "true", "balanceinertia": "false", "strippath": "false"}
MOVABLE = ("revolute", "continuous", "prismatic")
WRENCH_BODY_SUFFIX = "_pfcgen_wrench"

# the disc face's sample points (x, y) / r_disc in the tool frame: the generated plant's DISC_POINTS
# (codegen/plate_plant.py; tests/test_mujoco_plant.py checks that they are the same): the centre,
# a ring of 6 at half radius, 12 on the rim
RING = 6
DISC_POINTS = [(0.0, 0.0)] + [(0.5 * math.cos(2 * math.pi * k / RING), 0.5 * math.sin(2 * math.pi * k / RING))
                              for k in range(RING)] + \
    [(math.cos(math.pi * k / RING), math.sin(math.pi * k / RING)) for k in range(2 * RING)]
SPHERE_RADIUS = 5e-4  # m: each sample point is the bottom of a sphere this size behind the face
IMP = 1e-4  # MuJoCo's smallest constraint impedance (mjMINIMP): the force is the spring-damper alone
IMPRATIO = 1 / IMP  # the friction rows' regulariser is A_hat (an impedance of 0.5): Coulomb when sliding
SLIP_DEPTH = 1e-3  # m: a stuck contact's friction slope is the smoothed Coulomb law's at f_n = k_shell SLIP_DEPTH
FAR = 10.0  # m: half the size of a box or cylinder along a direction in which the workpiece does not end
THICKNESS = 0.1  # m: a plate that ends (a box) this thick


class MujocoPlantError(PfcgenError):
    """Bad input to the MuJoCo plant: the message names what is wrong."""


def dynamics_urdf(urdf: str | Path, joints: list[str], tool: str) -> str:
    """The URDF text MuJoCo loads: no geometry, unlisted joints fixed, a massless body at the tool
    origin for the external wrench, the compiler block."""
    path = Path(urdf)
    if not path.is_file():
        raise MujocoPlantError(f"URDF {path} does not exist")
    import defusedxml.ElementTree as DET
    from defusedxml import DefusedXmlException

    try:  # as codegen/robots/urdf_checks.py: no DTD, so no entity expanded, no external reference resolved
        robot = DET.parse(path, forbid_dtd=True).getroot()
    except ET.ParseError as e:
        raise MujocoPlantError(f"URDF {path} is not valid XML: {e}") from None
    except DefusedXmlException as e:
        raise MujocoPlantError(f"URDF {path} has a <!DOCTYPE> ({type(e).__name__}): a URDF needs no DTD, and its "
                               "entities and external references are never resolved here") from None
    if robot.tag != "robot":  # MuJoCo would load an MJCF file as its own model
        raise MujocoPlantError(f"{path} is not a URDF: its root element is <{robot.tag}>, not <robot>")
    links = {link.get("name") for link in robot.findall("link")}
    types = {j.get("name"): j.get("type") for j in robot.findall("joint")}
    if len(set(joints)) != len(joints):
        raise MujocoPlantError(f"joints {joints} name a joint twice")
    for name in joints:
        if name not in types:
            movable = [j for j, t in types.items() if t in MOVABLE]
            raise MujocoPlantError(f"joint {name!r} is not in {path.name}; its movable joints are {movable}")
        if types[name] not in MOVABLE:
            raise MujocoPlantError(f"joint {name!r} in {path.name} is {types[name]!r}, not one of {MOVABLE}")
    if tool not in links:
        raise MujocoPlantError(f"tool {tool!r} is not a link of {path.name}; its links are {sorted(links)}")
    wrench_body = tool + WRENCH_BODY_SUFFIX
    if wrench_body in links or wrench_body in types:
        raise MujocoPlantError(f"{path.name} already has a link or joint named {wrench_body!r}")

    for link in robot.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for joint in robot.findall("joint"):
        if joint.get("type") in MOVABLE and joint.get("name") not in joints:
            joint.set("type", "fixed")  # frozen at q = 0: the fixed joint keeps the joint's origin
    link = ET.SubElement(robot, "link", name=wrench_body)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value="0")
    ET.SubElement(inertial, "inertia", ixx="0", ixy="0", ixz="0", iyy="0", iyz="0", izz="0")
    joint = ET.SubElement(robot, "joint", name=wrench_body, type="fixed")
    ET.SubElement(joint, "parent", link=tool)
    ET.SubElement(joint, "child", link=wrench_body)
    ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
    block = robot.find("mujoco")
    if block is None:
        block = ET.SubElement(robot, "mujoco")
    compiler = block.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(block, "compiler")
    for key, value in COMPILER.items():
        compiler.set(key, value)
    return ET.tostring(robot, encoding="unicode")


@dataclass(frozen=True)
class Workpiece:
    """A workpiece and the tool's disc face in the generated plant's terms (its p_contact entries,
    codegen/plate_plant.py): the surface touches `point` with outward `normal` there; a cylinder's
    axis (direction `axis`) or a sphere's centre lies `radius` behind it; the material ends
    `extent` beyond `point` along `extent_dir` (NO_END or more: it does not end). The disc of radius
    r_disc lies in the tool frame's x-y plane, centred on its origin; its shell has stiffness k_shell
    and damping d_shell (whole face), the friction coefficient mu and smoothing velocity v_eps."""

    shape: str = "plane"
    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)
    radius: float = 0.05
    axis: tuple = (1.0, 0.0, 0.0)
    extent_dir: tuple = (1.0, 0.0, 0.0)
    extent: float = NO_END
    r_disc: float = 0.03
    k_shell: float = 10000.0
    d_shell: float = 30.0
    mu: float = 0.2
    v_eps: float = 0.002
    geom: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ("point", "normal", "axis", "extent_dir"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise MujocoPlantError(f"workpiece {name} = {getattr(self, name)!r} must be 3 finite numbers")
            object.__setattr__(self, name, tuple(v.tolist()))
        for name in ("radius", "extent", "r_disc", "k_shell", "v_eps"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise MujocoPlantError(f"workpiece {name} = {getattr(self, name)} must be positive")
        for name in ("d_shell", "mu"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise MujocoPlantError(f"workpiece {name} = {getattr(self, name)} must be non-negative")
        object.__setattr__(self, "geom", workpiece_geom(self))

    @classmethod
    def from_p_contact(cls, values: dict) -> Workpiece:
        """From p_contact's entries by name (Layout.as_dict); shape 1, 2, 3: plane, cylinder, sphere."""
        shapes = {1: "plane", 2: "cylinder", 3: "sphere"}
        code = int(round(float(values.get("shape", 1.0))))
        if code not in shapes:
            raise MujocoPlantError(f"workpiece shape {code} is not one of {shapes} (the arm's p_contact shape)")
        return cls(shape=shapes[code], point=values["plate_point"], normal=values["plate_normal"],
                   **{k: (values[k] if np.ndim(values[k]) else float(values[k])) for k in
                      ("radius", "axis", "extent_dir", "extent", "r_disc", "k_shell", "d_shell", "mu", "v_eps")
                      if k in values})


def _unit(v, name: str) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    if not np.linalg.norm(v) > 0:
        raise MujocoPlantError(f"workpiece {name} = {v.tolist()} must not be zero")
    return v / np.linalg.norm(v)


def _frame(z, x) -> np.ndarray:
    """A rotation whose z axis is z and whose x axis is x made normal to it."""
    x = x - (x @ z) * z
    if not np.linalg.norm(x) > 1e-9:
        x = np.eye(3)[int(np.argmin(np.abs(z)))]
        x = x - (x @ z) * z
    x = x / np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def workpiece_geom(wp: Workpiece) -> dict:
    """The workpiece as one MuJoCo geom (type, size, pos, quat), as the generated plant's surface:
    a plane (a box where it ends: its top face the plane, its end face `extent` beyond the point
    along extent_dir), a cylinder (its axis `radius` behind the point, capped `extent` beyond it
    along the axis where it ends, else FAR both ways) or a sphere. A one-line error where MuJoCo's
    geom cannot end as the generated plant's workpiece does."""
    n, e = _unit(wp.normal, "normal"), _unit(wp.extent_dir, "extent_dir")
    p = np.asarray(wp.point, dtype=float)
    ends = wp.extent < NO_END
    if wp.shape == "plane":
        R = _frame(n, e)
        if not ends:
            return {"type": mujoco.mjtGeom.mjGEOM_PLANE, "size": [FAR, FAR, 1.0], "pos": p, "R": R}
        e_t = R[:, 0]  # extent_dir in the plane, as the generated plant's
        if abs(e @ n) > 1e-6:
            raise MujocoPlantError(f"[workpiece] extent: its direction {np.round(e, 6).tolist()} is not in the plane")
        half = 0.5 * (wp.extent + FAR)
        pos = p + e_t * (wp.extent - half) - n * 0.5 * THICKNESS
        return {"type": mujoco.mjtGeom.mjGEOM_BOX, "size": [half, FAR, 0.5 * THICKNESS], "pos": pos, "R": R}
    centre = p - wp.radius * n
    if wp.shape == "sphere":
        if ends:
            raise MujocoPlantError("[workpiece] extent: a sphere that ends is not a MuJoCo geom; the MuJoCo plant "
                                   "simulates a whole sphere (drop extent, or use engine = \"generated\")")
        return {"type": mujoco.mjtGeom.mjGEOM_SPHERE, "size": [wp.radius, 0.0, 0.0], "pos": centre, "R": np.eye(3)}
    if wp.shape != "cylinder":
        raise MujocoPlantError(f"workpiece shape {wp.shape!r} is not one of 'plane', 'cylinder', 'sphere'")
    a = np.asarray(wp.axis, dtype=float)
    a = a - (a @ n) * n  # as the generated plant's cylinder_axis: normal to the normal
    a = _unit(a, "axis (across the normal)")
    if not ends:
        return {"type": mujoco.mjtGeom.mjGEOM_CYLINDER, "size": [wp.radius, FAR, 0.0], "pos": centre,
                "R": _frame(a, n)}
    along = float(e @ a)
    if abs(along) < 1 - 1e-9:
        raise MujocoPlantError(f"[workpiece] extent: the MuJoCo plant ends a cylinder at a cap, across its axis; "
                               f"the extent's direction {np.round(e, 6).tolist()} is not along the axis "
                               f"{np.round(a, 6).tolist()}")
    a = np.sign(along) * a
    half = 0.5 * (wp.extent + FAR)
    return {"type": mujoco.mjtGeom.mjGEOM_CYLINDER, "size": [wp.radius, half, 0.0],
            "pos": centre + a * (wp.extent - half), "R": _frame(a, n)}


def _per_joint(value, n: int, name: str) -> np.ndarray:
    v = np.asarray(0.0 if value is None else value, dtype=float)
    if v.ndim == 0:
        v = np.full(n, float(v))
    if v.shape != (n,):
        raise MujocoPlantError(f"{name} must be a scalar or have shape ({n},), got shape {v.shape}")
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise MujocoPlantError(f"{name} = {v.tolist()} must be finite and non-negative")
    return v


class MujocoPlant:
    """A serial arm from URDF simulated by MuJoCo; vectors in the order of `joints`.

    `data` holds the simulated state (advanced by `step`); `mass_matrix`, `bias`, `jacobian` and
    `acceleration` evaluate at a given state on a second MjData and leave the simulation alone.
    """

    def __init__(self, urdf: str | Path, joints: list[str], tool: str, g: float = 9.81, d_visc=None,
                 f_coulomb=None, v_coulomb: float = 0.01, substeps: int = 10, workpiece: Workpiece | None = None):
        self.joints, self.tool, self.n = list(joints), tool, len(joints)
        if self.n == 0:
            raise MujocoPlantError("joints is empty")
        if not np.isfinite(g):
            raise MujocoPlantError(f"g = {g} must be finite")
        if not (np.isfinite(v_coulomb) and v_coulomb > 0):
            raise MujocoPlantError(f"v_coulomb = {v_coulomb} must be positive")
        if int(substeps) != substeps or substeps < 1:
            raise MujocoPlantError(f"substeps = {substeps} must be a positive integer")
        self.d_visc = _per_joint(d_visc, self.n, "d_visc")
        self.f_coulomb = _per_joint(f_coulomb, self.n, "f_coulomb")
        self.v_coulomb, self.substeps, self.g = float(v_coulomb), int(substeps), float(g)

        if workpiece is not None and not isinstance(workpiece, Workpiece):
            raise MujocoPlantError(f"workpiece must be a Workpiece, got {type(workpiece).__name__}")
        self.workpiece = workpiece
        text = dynamics_urdf(urdf, self.joints, tool)
        try:
            spec = mujoco.MjSpec.from_string(text)
            if workpiece is not None:
                self._add_contact(spec, tool + WRENCH_BODY_SUFFIX, workpiece)
            m = spec.compile()
        except ValueError as e:
            raise MujocoPlantError(f"MuJoCo cannot load {urdf}: {e}") from None
        if m.nv != self.n or m.nq != self.n:
            raise MujocoPlantError(f"{urdf}: MuJoCo model has nq = {m.nq}, nv = {m.nv}, expected {self.n} "
                                   "(a floating or multi-DOF joint?)")
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        m.opt.gravity[:] = (0.0, 0.0, -self.g)
        if workpiece is None:
            m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT  # no limits, no contacts
        m.jnt_limited[:] = 0  # with a workpiece: its contacts are the only constraints
        m.dof_damping[:] = 0.0
        m.dof_frictionloss[:] = 0.0
        m.dof_armature[:] = 0.0
        m.jnt_stiffness[:] = 0.0
        self.model = m
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) for name in self.joints]
        self._qadr = np.array([m.jnt_qposadr[i] for i in ids])
        self._dadr = np.array([m.jnt_dofadr[i] for i in ids])
        self._tool = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, tool)
        self._wrench = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, tool + WRENCH_BODY_SUFFIX)
        if self._tool < 0 or self._wrench < 0:
            raise MujocoPlantError(f"{urdf}: the tool link {tool!r} is not a MuJoCo body")
        if np.any(m.body_ipos[self._wrench] != 0.0):  # xfrc_applied acts at the body's centre of mass
            raise MujocoPlantError(f"{urdf}: the wrench body's centre of mass is not at the tool origin")
        if workpiece is not None:
            self._set_contact_parameters(workpiece)
        self.data = mujoco.MjData(m)
        self._query = mujoco.MjData(m)
        self._M = np.zeros((m.nv, m.nv))
        self._jac = np.zeros((6, m.nv))
        self._f6 = np.zeros(6)
        mujoco.mj_forward(m, self.data)

    # -- the workpiece and the disc ------------------------------------------------------------
    @staticmethod
    def _add_contact(spec, body: str, wp: Workpiece) -> None:
        """The disc's spheres on the wrench body (massless: the inertias stay the URDF's), the
        workpiece in the world, one contact pair each (the only collisions: contype 0 everywhere),
        elliptic friction cones."""
        geom = wp.geom
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.asarray(geom["R"], dtype=float).flatten())
        spec.worldbody.add_geom(name="pfcgen_workpiece", type=geom["type"], size=geom["size"], pos=geom["pos"],
                                quat=quat, contype=0, conaffinity=0)
        tool = spec.body(body)
        for i, (a, b) in enumerate(DISC_POINTS):
            name = f"{body}_disc{i}"
            # the sphere's bottom along the tool axis (into the workpiece) is the face's sample point
            tool.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[SPHERE_RADIUS, 0.0, 0.0],
                          pos=[a * wp.r_disc, b * wp.r_disc, -SPHERE_RADIUS], density=0.0, contype=0, conaffinity=0)
            spec.add_pair(geomname1=name, geomname2="pfcgen_workpiece", condim=3 if wp.mu > 0 else 1,
                          friction=[wp.mu, wp.mu, 0.0, 0.0, 0.0], margin=0.0, gap=0.0,
                          solimp=[IMP, IMP, 0.001, 0.5, 2.0])
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = IMPRATIO

    def _set_contact_parameters(self, wp: Workpiece) -> None:
        """solref and solreffriction of every pair in the direct form (-stiffness, -damping).

        Normal: with the impedance IMP the solver's regulariser R = (1 - IMP) / IMP A_hat dwarfs the
        contact's inverse mass, so the force is a_ref / R: f_n = k_i depth - d_i v_n (>= 0) with k_i,
        d_i = k_shell / N, d_shell / N over the generated plant's N sample points (to ~N IMP of the
        force, and IMP of what else pushes on the tool); A_hat is MuJoCo's estimate of the inverse
        mass, body_invweight0 of the tool (the workpiece is the world).
        Friction: the elliptic cone with mu; its rows' regulariser R / IMPRATIO = A_hat (stiff), so
        that a small reference damping b_f reaches the cone at a small slip: a sliding contact carries
        mu f_n, and a stuck one holds as a soft constraint whose slip decays at the rate b_f. In the
        cone's middle zone (sliding) MuJoCo adds mu |a_ref,t| / R to f_n, a_ref,t = -b_f v_t: with
        b_f small that stays ~1e-3 N per contact, where friction rows as soft as the normal one would
        need b_f, and so the extra f_n, 1e4 times larger. b_f = c A_hat, c = mu k_shell SLIP_DEPTH /
        v_eps the smoothed Coulomb law's slope at rest (for a rigid tool the stuck friction then
        rises as ~c v_t up to the cone)."""
        m, N = self.model, len(DISC_POINTS)
        a_hat = float(m.body_invweight0[self._wrench, 0] + m.body_invweight0[0, 0])
        if not a_hat > 0:
            raise MujocoPlantError(f"the tool body's inverse weight is {a_hat}: no contact stiffness can be set")
        scale = a_hat * (1 - IMP)
        m.pair_solref[:] = (-wp.k_shell / N * scale, -wp.d_shell / N * scale)
        b_f = wp.mu * wp.k_shell * SLIP_DEPTH / wp.v_eps * a_hat
        m.pair_solreffriction[:] = (0.0, -b_f * IMP)  # the reference's damping is -solref[1] / IMP
        self._piece = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "pfcgen_workpiece")

    def contact_wrench(self) -> np.ndarray:
        """[f; m] of the workpiece on the tool at the simulated state (world axes, the moment about
        the tool origin): MuJoCo's contact forces (mj_contactForce), summed over the disc's spheres;
        zeros without a workpiece."""
        return self._contact_wrench(self.data)

    def contact_wrench_at(self, q, dq, tau) -> np.ndarray:
        """contact_wrench at a given state with tau applied (on the query data): MuJoCo's contact
        force depends, at the order IMP, on what else accelerates the tool (tau - tau_f, gravity)."""
        d = self._at(q, dq)
        d.qfrc_applied[self._dadr] = self._vector(tau, "tau") - self.friction(d.qvel[self._dadr])
        mujoco.mj_forward(self.model, d)
        return self._contact_wrench(d)

    def _contact_wrench(self, d: mujoco.MjData) -> np.ndarray:
        if self.workpiece is None:
            return np.zeros(6)
        m = self.model
        forces, points = [], []
        for i in range(d.ncon):
            con = d.contact[i]
            if con.efc_address < 0 or self._piece not in (con.geom[0], con.geom[1]):
                continue
            mujoco.mj_contactForce(m, d, i, self._f6)
            # the force of geom[0] on geom[1], in the contact frame (rows: normal, two tangents)
            f = con.frame.reshape(3, 3).T @ self._f6[:3]
            forces.append(f if con.geom[0] == self._piece else -f)  # the tool's sphere is geom[1], or the opposite
            points.append(con.pos)
        if not forces:
            return np.zeros(6)
        F, r = np.array(forces), np.array(points) - d.xpos[self._tool]
        return np.concatenate([F.sum(axis=0), np.cross(r, F).sum(axis=0)])

    # -- checks -------------------------------------------------------------------------------
    def _vector(self, value, name: str, size: int | None = None) -> np.ndarray:
        size = self.n if size is None else size
        v = np.asarray(value, dtype=float)
        if v.shape != (size,):
            raise MujocoPlantError(f"{name} must have shape ({size},), got shape {v.shape}")
        bad = ~np.isfinite(v)
        if bad.any():
            where = [self.joints[i] for i in np.flatnonzero(bad)] if size == self.n else np.flatnonzero(bad).tolist()
            raise MujocoPlantError(f"{name} is not finite at {where}: {v.tolist()}")
        return v

    # -- simulation ---------------------------------------------------------------------------
    def friction(self, dq) -> np.ndarray:
        """tau_f = d_visc dq + f_coulomb tanh(dq / v_coulomb), the generated plant's smooth model."""
        return self.d_visc * dq + self.f_coulomb * np.tanh(dq / self.v_coulomb)

    def reset(self, q, dq=None) -> None:
        q = self._vector(q, "q")
        dq = np.zeros(self.n) if dq is None else self._vector(dq, "dq")
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[self._qadr], d.qvel[self._dadr] = q, dq
        mujoco.mj_forward(self.model, d)

    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self._qadr].copy()

    @property
    def dq(self) -> np.ndarray:
        return self.data.qvel[self._dadr].copy()

    def step(self, tau, dt: float, wrench=None) -> tuple[np.ndarray, np.ndarray]:
        """Advance by dt with tau held: `substeps` RK4 steps of dt / substeps. wrench = [f; m] in
        world axes at the tool origin, held over dt. Returns (q, dq)."""
        tau = self._vector(tau, "tau")
        if not (np.isfinite(dt) and dt > 0):
            raise MujocoPlantError(f"dt = {dt} must be positive")
        m, d = self.model, self.data
        m.opt.timestep = dt / self.substeps
        d.xfrc_applied[self._wrench] = 0.0 if wrench is None else self._vector(wrench, "wrench", 6)
        for _ in range(self.substeps):
            # friction from the sub-step's initial state, held over its RK4 stages
            d.qfrc_applied[self._dadr] = tau - self.friction(d.qvel[self._dadr])
            mujoco.mj_step(m, d)
        # RK4's mj_step leaves the poses (and contacts) of its last stage, not of the new state
        (mujoco.mj_kinematics if self.workpiece is None else mujoco.mj_forward)(m, d)
        return self.q, self.dq

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(p, R) of the tool frame in the world at the simulated state."""
        return self.data.xpos[self._tool].copy(), self.data.xmat[self._tool].reshape(3, 3).copy()

    # -- model at a given state (on the query data) ---------------------------------------------
    def _at(self, q, dq=None) -> mujoco.MjData:
        d = self._query
        d.qpos[self._qadr] = self._vector(q, "q")
        d.qvel[self._dadr] = 0.0 if dq is None else self._vector(dq, "dq")
        d.qfrc_applied[:] = 0.0
        d.xfrc_applied[:] = 0.0
        return d

    def mass_matrix(self, q) -> np.ndarray:
        d = self._at(q)
        mujoco.mj_forward(self.model, d)
        mujoco.mj_fullM(self.model, d, self._M)
        return self._M[np.ix_(self._dadr, self._dadr)].copy()

    def bias(self, q, dq) -> np.ndarray:
        """h(q, dq) = C(q, dq) dq + g(q), without friction: M ddq + h = tau."""
        d = self._at(q, dq)
        mujoco.mj_forward(self.model, d)
        return d.qfrc_bias[self._dadr].copy()

    def jacobian(self, q) -> np.ndarray:
        """6 x n, rows [linear; angular] in world axes at the tool origin (MIXED)."""
        d = self._at(q)
        mujoco.mj_forward(self.model, d)
        mujoco.mj_jac(self.model, d, self._jac[:3], self._jac[3:], d.xpos[self._tool], self._tool)
        return self._jac[:, self._dadr].copy()

    def acceleration(self, q, dq, tau, wrench=None) -> np.ndarray:
        """ddq of the plant: M ddq + h = tau - tau_f(dq) + J^T wrench, plus the workpiece's contact
        forces where it touches (the right-hand side of step)."""
        d = self._at(q, dq)
        dq = d.qvel[self._dadr]
        d.qfrc_applied[self._dadr] = self._vector(tau, "tau") - self.friction(dq)
        if wrench is not None:
            d.xfrc_applied[self._wrench] = self._vector(wrench, "wrench", 6)
        mujoco.mj_forward(self.model, d)
        return d.qacc[self._dadr].copy()
