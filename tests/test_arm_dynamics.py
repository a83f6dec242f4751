"""The URDF arm model (codegen/robots/urdf_arm.py) against Pinocchio, an independent numeric
implementation of the same rigid-body algorithms: M, n, FK, J, J-dot dq and forward dynamics at
random states, for both derivations of the model (the controller's, by the recursions along the
chain, codegen/robots/chain_dynamics.py; the plant's, by ADAM), the chain's inverse dynamics
against Pinocchio's RNEA, J-dot dq against frameJacobianTimeVariation, the runtime gravity at two values, the friction term, and clear errors for URDFs
that cannot give a 6-DOF arm. The symbolic model of several URDFs (ur5, ur10, synthetic arms, the
Kinova, a reduced Panda); the generated code of every generated robot is checked against its
family's oracle in tests/test_kinematics_dynamics.py."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from pfcgen.codegen.functions import function
from pfcgen.codegen.robots.urdf_arm import (BUNDLED, URDFError, arm_model, bundled_urdf,
                                            example_robot_data_dir, hadamard_ratio)

N_STATES = 24
TOL = 1e-10  # ADAM and Pinocchio run the same recursions in double precision: ~1e-14 expected
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED  # = ADAM's MIXED representation


def numeric(f: ca.Function):
    """Call a casadi.Function with numpy in and out: column vectors as 1-D arrays."""
    def call(*args):
        out = [np.array(o) for o in f.call([np.asarray(a, dtype=float) for a in args])]
        out = [o[:, 0] if o.shape[1] == 1 else o for o in out]
        return out[0] if len(out) == 1 else tuple(out)
    return call


class Arm:
    """One arm: its spec, the model's casadi.Functions and the Pinocchio oracle."""

    def __init__(self, urdf, tool, joints=None, pin_model=None, which="model"):
        self.spec = arm_model(urdf, tool, joints)
        m = getattr(self.spec, which)  # "model" (the chain's recursions) or "plant_model" (ADAM's)
        self.model = m
        q, dq, p, tau = m.q, m.dq, m.params, ca.SX.sym("tau", m.m)
        R = m.resolve  # the chain model's cos q, sin q (its auxiliary symbols) as functions of q
        self.mass = numeric(function("arm_mass_matrix", [q, p], [R(m.D)], ["q", "p_robot"], ["D"]))
        self.bias = numeric(function("arm_bias", [q, dq, p], [R(m.n)], ["q", "dq", "p_robot"], ["n"]))
        self.fk = numeric(function("arm_fk", [q], [R(m.h), R(m.R)], ["q"], ["y", "R"]))
        self.jac = numeric(function("arm_jacobian", [q], [R(m.J)], ["q"], ["J"]))
        self.jdot_dq = numeric(function("arm_Jdot_dq", [q, dq], [R(m.Jdot_dq())], ["q", "dq"], ["Jdot_dq"]))
        self.ddq = numeric(function("arm_ddq", [q, dq, p, tau], [R(m.ddq(tau, ca.SX.zeros(m.m)))],
                                    ["q", "dq", "p_robot", "tau"], ["ddq"]))
        self.pin = pin.buildModelFromUrdf(self.spec.urdf) if pin_model is None else pin_model
        self.data = self.pin.createData()
        self.frame = self.pin.getFrameId(tool, pin.BODY)
        lo = np.array([j["lower"] for j in self.spec.joints])
        hi = np.array([j["upper"] for j in self.spec.joints])
        self.q_range = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)

    def p(self, g=9.81, friction=False, **values):
        layout = self.spec.params
        p = np.array(layout.nominal())
        p[layout.index("g")] = g
        if not friction:
            p[layout.slice("d_visc")] = 0.0
            p[layout.slice("f_coulomb")] = 0.0
        for k, v in values.items():
            p[layout.slice(k)] = v
        return p

    def states(self, seed=1):
        rng = np.random.default_rng(seed)
        for _ in range(N_STATES):
            yield rng.uniform(*self.q_range), rng.uniform(-2.0, 2.0, 6)

    def set_gravity(self, g):
        self.pin.gravity.linear = np.array([0.0, 0.0, -g])


MODELS = ("model", "plant_model")  # the controller's (chain recursions) and the plant's (ADAM)


@pytest.fixture(scope="module", params=[(r, w) for r in ("ur5", "ur10") for w in MODELS], ids="-".join)
def arm(request):
    robot, which = request.param
    path, tool, joints = bundled_urdf(robot)
    a = Arm(path, tool, which=which)
    assert [j["name"] for j in a.spec.joints] == joints == [a.pin.names[i] for i in range(1, 7)]
    return a


EXAMPLE_URDFS = {"kinova": "kinova_description/robots/kinova.urdf", "panda": "panda_description/urdf/panda.urdf"}


def shipped_urdf(name):
    """The URDF of an arm shipped by example-robot-data; the test is skipped where it has none."""
    path = example_robot_data_dir() / EXAMPLE_URDFS[name]
    if not path.is_file():
        pytest.skip(f"example-robot-data has no {name}")
    return path


def crba(a, q):
    M = pin.crba(a.pin, a.data, q)
    return np.triu(M) + np.triu(M, 1).T  # Pinocchio fills the upper triangle only


def assert_matches_pinocchio(a):
    """M, n, J and J-dot dq of the arm a at its random states equal Pinocchio's (g = 9.81, no friction)."""
    a.set_gravity(9.81)
    for q, dq in a.states():
        assert np.max(np.abs(a.mass(q, a.p()) - crba(a, q))) < TOL
        assert np.max(np.abs(a.bias(q, dq, a.p()) - pin.nonLinearEffects(a.pin, a.data, q, dq))) < TOL
        assert np.max(np.abs(a.jac(q) - pin.computeFrameJacobian(a.pin, a.data, q, a.frame, LWA))) < TOL
        pin.forwardKinematics(a.pin, a.data, q, dq, np.zeros(len(q)))
        acc = pin.getFrameClassicalAcceleration(a.pin, a.data, a.frame, LWA).vector
        assert np.max(np.abs(a.jdot_dq(q, dq) - acc)) < TOL


def arm_pair(urdf, tool, joints=None, pin_model=None):
    """Both derivations of one arm (the chain's, ADAM's), each against Pinocchio."""
    return [Arm(urdf, tool, joints, pin_model, which=w) for w in MODELS]


def test_bundled_arms_are_found_and_ordered():
    assert BUNDLED == ("ur3", "ur5", "ur10", "panda", "iiwa14")
    for name in BUNDLED[:3]:
        path, tool, joints = bundled_urdf(name)
        assert path.endswith(f"{name}_robot.urdf") and tool == "tool0"
        assert joints == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                          "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
    path, tool, joints = bundled_urdf("panda")  # 7 joints, the fingers off the chain (tests/test_redundant.py)
    assert path.endswith("panda.urdf") and tool == "panda_hand_tcp"
    assert joints == [f"panda_joint{i}" for i in range(1, 8)]
    path, tool, joints = bundled_urdf("iiwa14")  # pfcgen's own URDF (tests/test_iiwa14.py)
    assert path.endswith("iiwa14.urdf") and tool == "iiwa14_flange"
    assert joints == [f"iiwa14_joint_{i}" for i in range(1, 8)]
    with pytest.raises(URDFError, match="unknown bundled arm 'ur7'; known: ur3, ur5, ur10, panda, iiwa14"):
        bundled_urdf("ur7")


def test_spec_fields(arm):
    s = arm.spec
    assert s.family == "urdf_arm" and s.m_r == 3 and s.model.m_t == 3 and s.model.m_r == 3
    assert s.name in ("ur5", "ur10") and s.base == "world" and s.tool == "tool0"
    assert s.model.h.shape == (3, 1) and s.model.R.shape == (3, 3) and s.model.J.shape == (6, 6)
    assert s.params.names() == ["g", "d_visc", "f_coulomb", "v_coulomb", "mass_scale"] and s.params.size == 15
    assert s.joints[2] == {"name": "elbow_joint", "type": "revolute", "lower": -3.14159265359,
                           "upper": 3.14159265359, "velocity": 3.15, "effort": s.joints[2]["effort"]}
    np.testing.assert_allclose(s.nominal_q, [0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0])
    assert hadamard_ratio(arm.jac(s.nominal_q)) > 0.2  # far from singular (1 = orthogonal rows)


def test_aux_of_each_model(arm):
    """ADAM's model has no auxiliary symbols (resolve is the identity); the chain's has the
    revolute joints' cos q and sin q, whose rates carry its derivatives in q: the total gradient
    of x(q) is the first row of J_t, the time derivative of h(q) is J_t dq."""
    m = arm.model
    assert float(ca.DM(m.valid)) == 1.0
    if arm.spec.plant_model is m:
        assert m.aux.numel() == 0 and m.resolve(m.h) is m.h
    else:
        revolute = sum(j["type"] == "revolute" for j in arm.spec.joints)
        assert m.aux.numel() == 2 * revolute and not ca.depends_on(m.resolve(m.h), m.aux)
        assert not ca.depends_on(m.h, m.q)  # the UR5's revolute joints: the kinematics in cos q, sin q alone
    R = m.resolve
    grad = numeric(ca.Function("g", [m.q], [R(m.total_gradient(m.h[0]))]))
    jac0 = numeric(ca.Function("j", [m.q], [R(m.J[0, :].T)]))
    rate = numeric(ca.Function("d", [m.q, m.dq], [R(m.time_derivative(m.h)), R(m.J[:3, :] @ m.dq)]))
    q = arm.spec.nominal_q + 0.1
    assert np.max(np.abs(grad(q) - jac0(q))) < 1e-14  # total gradient = first row of J_t
    dh, Jdq = rate(q, np.linspace(-1, 1, 6))
    assert np.max(np.abs(dh - Jdq)) < 1e-14


def test_mass_matrix_matches_crba(arm):
    err = max(np.max(np.abs(arm.mass(q, arm.p()) - crba(arm, q))) for q, _ in arm.states())
    assert err < TOL


@pytest.mark.parametrize("g", [9.81, 3.7])
def test_bias_matches_nonlinear_effects(arm, g):
    arm.set_gravity(g)
    err = max(np.max(np.abs(arm.bias(q, dq, arm.p(g)) - pin.nonLinearEffects(arm.pin, arm.data, q, dq)))
              for q, dq in arm.states())
    assert err < TOL


def test_gravity_is_the_runtime_parameter(arm):
    """n(q, 0) at two g is Pinocchio's gravity torque at each; the two differ by O(10 N m)."""
    q = arm.spec.nominal_q
    n = {}
    for g in (9.81, 3.7):
        arm.set_gravity(g)
        n[g] = arm.bias(q, np.zeros(6), arm.p(g))
        assert np.max(np.abs(n[g] - pin.computeGeneralizedGravity(arm.pin, arm.data, q))) < TOL
    assert np.max(np.abs(n[9.81] - n[3.7])) > 5.0
    np.testing.assert_allclose(n[9.81] / 9.81, n[3.7] / 3.7, rtol=0, atol=1e-12)  # linear in g


def test_mass_scale_scales_every_inertial_parameter(arm):
    """mass_scale s (the plant's mass error): M and the rigid-body bias scale by s exactly, the
    friction does not (Pinocchio at s times every link's mass and inertia as the oracle)."""
    scaled = arm.pin.copy()
    scaled.gravity.linear = np.array([0.0, 0.0, -9.81])  # arm.p() below is at g = 9.81
    for i in range(1, scaled.njoints):
        I = scaled.inertias[i]
        scaled.inertias[i] = pin.Inertia(1.3 * I.mass, I.lever, 1.3 * I.inertia)
    data = scaled.createData()
    for q, dq in arm.states():
        M = pin.crba(scaled, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.max(np.abs(arm.mass(q, arm.p(mass_scale=1.3)) - M)) < TOL
        nle = pin.nonLinearEffects(scaled, data, q, dq)
        assert np.max(np.abs(arm.bias(q, dq, arm.p(mass_scale=1.3)) - nle)) < TOL


def test_friction_term(arm):
    rng = np.random.default_rng(7)
    d_visc, f_c, v_c = rng.uniform(0.2, 2.0, 6), rng.uniform(0.1, 1.0, 6), 0.05
    p = arm.p(friction=True, d_visc=d_visc, f_coulomb=f_c, v_coulomb=v_c)
    for q, dq in arm.states():
        tau_f = arm.bias(q, dq, p) - arm.bias(q, dq, arm.p())
        np.testing.assert_allclose(tau_f, d_visc * dq + f_c * np.tanh(dq / v_c), rtol=0, atol=1e-12)


def test_forward_kinematics(arm):
    for q, _ in arm.states():
        pin.framesForwardKinematics(arm.pin, arm.data, q)
        oMf = arm.data.oMf[arm.frame]
        y, R = arm.fk(q)
        assert np.max(np.abs(y - oMf.translation)) < TOL
        assert np.max(np.abs(R - oMf.rotation)) < TOL


def test_jacobian_local_world_aligned(arm):
    for q, _ in arm.states():
        J_pin = pin.computeFrameJacobian(arm.pin, arm.data, q, arm.frame, LWA)
        assert np.max(np.abs(arm.jac(q) - J_pin)) < TOL


def test_jdot_dq_central_difference(arm):
    """J-dot dq by CasADi (jtimes of J dq) against (J(q + h dq) - J(q - h dq)) / (2h) dq.

    Truncation h^2/6 |d^3(J dq)/ds^3| with |dq_i| <= 2: measured ~40 h^2 (4e-7 at h = 1e-4,
    4e-9 at 1e-5); rounding eps |J dq| / h ~ 2e-16 * 5 / h. At h = 3e-6 both are ~4e-10 (the
    optimum; measured total 5e-10), so 5e-9 leaves a factor 10; a wrong J-dot dq is off by O(1)."""
    h = 3e-6
    for q, dq in arm.states():
        fd = (arm.jac(q + h * dq) - arm.jac(q - h * dq)) / (2 * h) @ dq
        assert np.max(np.abs(arm.jdot_dq(q, dq) - fd)) < 5e-9


def test_jdot_dq_is_classical_acceleration(arm):
    """With ddq = 0, J-dot dq is the tool origin's classical acceleration and angular
    acceleration in world axes (Pinocchio's LOCAL_WORLD_ALIGNED)."""
    for q, dq in arm.states():
        pin.forwardKinematics(arm.pin, arm.data, q, dq, np.zeros(6))
        a = pin.getFrameClassicalAcceleration(arm.pin, arm.data, arm.frame, LWA)
        assert np.max(np.abs(arm.jdot_dq(q, dq) - a.vector)) < TOL


def test_jdot_dq_is_the_jacobians_time_variation(arm):
    """J-dot dq = (dJ/dt) dq with Pinocchio's frame Jacobian time variation (LOCAL_WORLD_ALIGNED),
    an independent derivation from the classical acceleration above."""
    for q, dq in arm.states(seed=5):
        pin.computeJointJacobiansTimeVariation(arm.pin, arm.data, q, dq)
        pin.updateFramePlacements(arm.pin, arm.data)
        dJ = pin.getFrameJacobianTimeVariation(arm.pin, arm.data, arm.frame, LWA)
        assert np.max(np.abs(arm.jdot_dq(q, dq) - dJ @ dq)) < TOL


def test_chain_inverse_dynamics_is_rnea(arm):
    """The controller's D ddq + n by Newton-Euler along the chain (without forming D) equals
    Pinocchio's RNEA at random ddq, and the model's own D ddq + n; with friction and mass_scale."""
    m = arm.model
    if m.inverse_dynamics is None:
        pytest.skip("ADAM's model forms D and n")
    ddq_s = ca.SX.sym("ddq", m.m)
    f = numeric(ca.Function("id", [m.q, m.dq, m.params, ddq_s],
                            [m.resolve(m.inverse_dynamics(ddq_s)), m.resolve(m.D @ ddq_s + m.n)]))
    rng = np.random.default_rng(7)
    arm.set_gravity(9.81)
    p = arm.p(friction=True, mass_scale=1.3)
    lay = arm.spec.params
    for q, dq in arm.states(seed=7):
        ddq = rng.uniform(-5, 5, 6)
        tau, tau_D = f(q, dq, p, ddq)
        tau_f = (p[lay.slice("d_visc")] * dq
                 + p[lay.slice("f_coulomb")] * np.tanh(dq / p[lay.index("v_coulomb")]))
        assert np.max(np.abs(tau - (1.3 * pin.rnea(arm.pin, arm.data, q, dq, ddq) + tau_f))) < TOL
        assert np.max(np.abs(tau - tau_D)) < TOL


def test_forward_dynamics_matches_aba(arm):
    rng = np.random.default_rng(3)
    arm.set_gravity(9.81)
    for q, dq in arm.states():
        tau = rng.uniform(-20, 20, 6)
        ddq = arm.ddq(q, dq, arm.p(), tau)
        # cond(M) reaches ~2e4 (UR10, light wrist): measured <= 1e-10
        assert np.max(np.abs(ddq - pin.aba(arm.pin, arm.data, q, dq, tau))) < 1e-8


# -- synthetic arms: prismatic joints, the nominal configuration, locking, bad input -----------

LINKS = [  # (joint type, axis, origin of the joint in the parent link)
    ("revolute", "0 0 1", "0 0 0.1"), ("revolute", "0 1 0", "0 0 0.2"), ("revolute", "0 1 0", "0.4 0 0"),
    ("revolute", "1 0 0", "0.3 0 0.05"), ("revolute", "0 1 0", "0.1 0 0"), ("revolute", "1 0 0", "0.1 0 0"),
]


def serial_urdf(tmp_path, links=LINKS, extra="", name="Test-Arm 1"):
    """A URDF of a serial chain base_link -> link1 ... -> linkN -> flange (fixed)."""
    out = [f'<robot name="{name}">', '<link name="base_link"/>']
    for i, (jtype, axis, xyz) in enumerate(links, start=1):
        lim = "-0.2" if jtype == "prismatic" else "-2.5"
        up = "0.3" if jtype == "prismatic" else "2.5"
        out += [f'<link name="link{i}"><inertial><origin xyz="0.05 0.01 0.02"/><mass value="{1.5 - 0.1 * i}"/>'
                f'<inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.03" iyz="0.002" izz="0.02"/></inertial></link>',
                f'<joint name="j{i}" type="{jtype}"><parent link="{"base_link" if i == 1 else f"link{i - 1}"}"/>'
                f'<child link="link{i}"/>' + (f'<origin xyz="{xyz}" rpy="0.1 0 0"/>' if xyz else "")
                + (f'<axis xyz="{axis}"/>' if axis else "") +
                f'<limit lower="{lim}" upper="{up}" effort="50" velocity="2"/></joint>']
    out += ['<link name="flange"/>', f'<joint name="flange_joint" type="fixed"><parent link="link{len(links)}"/>'
            '<child link="flange"/><origin xyz="0.05 0 0"/></joint>', extra, "</robot>"]
    path = tmp_path / "arm.urdf"
    path.write_text("\n".join(out))
    return path


VARIANTS = {
    "prismatic": [("prismatic", "0 1 0", "0 0 0.1")] + LINKS[1:],
    # URDF defaults: no <axis> (x) on joint 1, no <origin> (identity) on joint 5
    "defaults": [("revolute", None, "0 0 0.1")] + LINKS[1:4] + [("revolute", "0 1 0", None), LINKS[5]],
}


@pytest.mark.parametrize("variant", VARIANTS)
def test_synthetic_arm_matches_pinocchio(tmp_path, variant):
    for a in arm_pair(serial_urdf(tmp_path, VARIANTS[variant]), "flange"):
        assert a.spec.name == "test_arm_1" and a.spec.base == "base_link"
        assert [j["type"] for j in a.spec.joints].count("prismatic") == (variant == "prismatic")
        assert_matches_pinocchio(a)


def test_nominal_q_of_an_unknown_arm_is_regular_and_inside_the_limits(tmp_path):
    s = arm_model(serial_urdf(tmp_path), "flange")
    assert np.all(np.abs(s.nominal_q) <= 2.5 - 0.1 * 5.0)  # 10 % of the range away from the limits
    J = numeric(ca.Function("J", [s.model.q], [s.model.resolve(s.model.J)]))
    assert hadamard_ratio(J(np.zeros(6))) < 1e-2  # the midpoint is singular (stretched): an alternative
    assert hadamard_ratio(J(s.nominal_q)) >= 1e-2
    assert np.array_equal(s.nominal_q, arm_model(serial_urdf(tmp_path), "flange").nominal_q)  # deterministic


def test_kinova_as_revolute_matches_pinocchio(tmp_path):
    """The Kinova with its continuous joints rewritten as revolute (limits +-2 pi in the file):
    a real arm with unknown joint names, so nominal_q comes from the clipped range midpoints."""
    src = shipped_urdf("kinova")
    path = tmp_path / "kinova.urdf"
    path.write_text(src.read_text().replace('type="continuous"', 'type="revolute"'))
    for a in arm_pair(path, "j2s6s200_end_effector"):
        np.testing.assert_allclose(a.spec.nominal_q, [0, np.pi / 2, np.pi / 2, 0, np.pi / 2, 0])
        assert hadamard_ratio(a.jac(a.spec.nominal_q)) >= 1e-2
        assert_matches_pinocchio(a)


def test_locked_joint_is_frozen_at_zero():
    """The 7-joint panda with joint 7 locked: Pinocchio's reduced model at q7 = 0 (fingers 0)."""
    path = shipped_urdf("panda")
    full = pin.buildModelFromUrdf(str(path))
    locked = [full.getJointId(n) for n in ("panda_joint7", "panda_finger_joint1", "panda_finger_joint2")]
    reduced = pin.buildReducedModel(full, locked, pin.neutral(full))
    for a in arm_pair(path, "panda_hand_tcp", [f"panda_joint{i}" for i in range(1, 7)], pin_model=reduced):
        assert a.spec.name == "panda" and len(a.spec.joints) == 6
        assert_matches_pinocchio(a)


def test_missing_file(tmp_path):
    with pytest.raises(URDFError, match=r"URDF file not found: .*nowhere\.urdf"):
        arm_model(tmp_path / "nowhere.urdf", "tool0")


def test_not_xml(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text("robot: ur5\n")
    with pytest.raises(URDFError, match=r"arm\.urdf is not XML: syntax error: line 1"):
        arm_model(path, "tool0")


def test_not_a_urdf(tmp_path):
    path = tmp_path / "arm.sdf"
    path.write_text('<sdf version="1.6"><model name="arm"/></sdf>')
    with pytest.raises(URDFError, match=r"arm\.sdf is not a URDF: the root element is <sdf>"):
        arm_model(path, "tool0")


def test_unknown_tool(tmp_path):
    with pytest.raises(URDFError, match=r"unknown tool frame 'tool0'; the links are: base_link, link1, .*flange"):
        arm_model(serial_urdf(tmp_path), "tool0")


def test_unknown_joint(tmp_path):
    joints = ["j1", "j2", "j3", "j4", "j5", "wrist"]
    with pytest.raises(URDFError, match=r"unknown joint 'wrist'; the movable joints are: j1, j2, j3, j4, j5, j6$"):
        arm_model(serial_urdf(tmp_path), "flange", joints)


def test_seven_joints_are_redundant(tmp_path):
    links = LINKS + [("revolute", "0 0 1", "0.05 0 0")]
    with pytest.raises(URDFError, match=r"'flange' has 7 actuated joints \(j1, .*, j7\); the arm is redundant and "
                                        r"the law \(30\) needs a square J_hat.*--joints"):
        arm_model(serial_urdf(tmp_path, links), "flange")


def test_panda_is_redundant():
    path = shipped_urdf("panda")
    with pytest.raises(URDFError, match=r"panda\.urdf: .* has 7 actuated joints .*redundant"):
        arm_model(path, "panda_hand_tcp")


def test_five_joints_are_too_few():
    path, tool, joints = bundled_urdf("ur5")
    with pytest.raises(URDFError, match=r"5 actuated joints given \(shoulder_pan_joint, .*\); .* needs 6"):
        arm_model(path, tool, joints[:5])
    with pytest.raises(URDFError, match=r"joint\(s\) elbow_joint given more than once"):
        arm_model(path, tool, joints[:5] + ["elbow_joint"])


def test_continuous_joints(tmp_path):
    links = list(LINKS)
    links[3] = ("continuous", "1 0 0", "0.3 0 0.05")
    with pytest.raises(URDFError, match=r"joint\(s\) j4 are 'continuous'; an arm joint must be 'revolute' with <limit"):
        arm_model(serial_urdf(tmp_path, links), "flange")


def test_kinova_continuous_joints():
    path = shipped_urdf("kinova")
    with pytest.raises(URDFError, match=r"j2s6s200_joint_1, j2s6s200_joint_4, j2s6s200_joint_6 are 'continuous'"):
        arm_model(path, "j2s6s200_end_effector")


def test_joint_not_on_the_chain(tmp_path):
    branch = ('<link name="camera"/><joint name="pan" type="revolute"><parent link="link2"/>'
              '<child link="camera"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
    with pytest.raises(URDFError, match=r"joint\(s\) pan not on the chain to 'flange' \(the chain has: j1, .*j6\)"):
        arm_model(serial_urdf(tmp_path, extra=branch), "flange", ["j1", "j2", "j3", "j4", "j5", "pan"])
    # by default only the chain is actuated: the branch joint stays at 0
    assert [j["name"] for j in arm_model(serial_urdf(tmp_path, extra=branch), "flange").joints] == \
        ["j1", "j2", "j3", "j4", "j5", "j6"]


def test_degenerate_arm_is_singular_everywhere(tmp_path):
    links = LINKS[:4] + [("revolute", "1 0 0", "0.1 0 0"), LINKS[5]]  # three parallel x axes in a row
    with pytest.raises(URDFError, match=r"J is singular .* at every tried configuration"):
        arm_model(serial_urdf(tmp_path, links), "flange")


def test_name_must_be_a_c_identifier(tmp_path):
    with pytest.raises(URDFError, match=r"robot name 'arm-1' is not a C identifier"):
        arm_model(serial_urdf(tmp_path), "flange", name="arm-1")
    assert arm_model(serial_urdf(tmp_path), "flange", name="arm_1").model.name == "arm_1"


def test_limit_not_a_number(tmp_path):
    path = serial_urdf(tmp_path)
    path.write_text(path.read_text().replace('upper="2.5"', 'upper="2.5rad"', 1))
    with pytest.raises(URDFError, match=r"joint 'j1' <limit upper> is '2.5rad', not 1 finite number"):
        arm_model(path, "flange")


def test_revolute_without_limits(tmp_path):
    path = serial_urdf(tmp_path)
    path.write_text(path.read_text().replace('<limit lower="-2.5" upper="2.5" effort="50" velocity="2"/></joint>\n'
                                             '<link name="link3"', '</joint>\n<link name="link3"'))
    with pytest.raises(URDFError, match=r"joint 'j2' needs <limit lower=... upper=...>"):
        arm_model(path, "flange")


def test_law_terms_of_the_chain_equal_the_time_derivative_through_q():
    """J_hat (25') and J_hat-dot dq of the law on the chain's model (through the tool's pose and
    twist with the forward recursion's J-dot dq) equal those of ADAM's model with J_hat-dot dq as
    the time derivative of J_hat dq through q, theta* and e_perp (CasADi's jtimes), at random
    states near a path; and tau of (30) by Newton-Euler equals n + D J_hat^-1 (v - J_hat-dot dq)."""
    from pfcgen.codegen.feedback_law import feedback_law
    from pfcgen.codegen.orientation_path import N_COEF_R
    from pfcgen.codegen.spline_path import N_COEF

    spec = arm_model(*bundled_urdf("ur5"))
    c, ths, th = ca.SX.sym("c", N_COEF), ca.SX.sym("theta_s"), ca.SX.sym("theta")
    c_r, e, v, f = ca.SX.sym("c_r", N_COEF_R), ca.SX.sym("e_perp", 3), ca.SX.sym("v", 6), ca.SX.sym("tau_ext", 6)
    outs = []
    for model in (spec.model, spec.plant_model):
        law = feedback_law(model, c, ths, th, e, v, f, c_r)
        extra = [(th, law["theta_dot"]), (e, law["de_perp"])]
        ref = model.time_derivative(law["Jhat_dq"], extra=extra)
        J_hat = law["J_hat"]
        tau_ref = model.n - f + model.D @ ca.solve(J_hat, v - ref)
        outs.append(ca.Function("t", [model.q, model.dq, model.params, c, ths, th, c_r, e, v, f],
                                model.resolve([J_hat, law["Jhat_dq"], law["Jhat_dot_dq"], ref, law["tau"], tau_ref])))
    rng = np.random.default_rng(11)
    p = np.array(spec.params.nominal())
    for _ in range(12):
        q, dq = spec.nominal_q + rng.uniform(-0.3, 0.3, 6), rng.uniform(-1, 1, 6)
        c_r = rng.uniform(-0.2, 0.2, N_COEF_R)
        c_r[15] = 1.0  # the constant power of the quaternion's w: near the identity
        e_perp = rng.normal(size=3)
        args = [q, dq, p, rng.uniform(-0.5, 0.5, N_COEF), 0.0, rng.uniform(0, 0.5), c_r,
                e_perp / np.linalg.norm(e_perp), rng.uniform(-1, 1, 6), rng.uniform(-5, 5, 6)]
        (Jc, Fc, Ac, Rc, tc, trc), (Ja, Fa, Aa, Ra, ta, tra) = ([np.array(x) for x in o(*args)] for o in outs)
        scale = max(1.0, np.max(np.abs(Ra)))
        assert np.max(np.abs(Jc - Ja)) < TOL and np.max(np.abs(Fc - Fa)) < TOL
        assert np.max(np.abs(Ac - Ra)) < TOL * scale and np.max(np.abs(Ac - Rc)) < TOL * scale
        assert np.max(np.abs(Aa - Ra)) < TOL * scale
        # through the solve with J_hat: rounding times its condition number (1e1..1e3 on random paths)
        bound = 1e-12 * np.linalg.cond(Ja) * max(1.0, np.max(np.abs(tra)))
        assert np.max(np.abs(tc - tra)) < bound and np.max(np.abs(ta - tra)) < bound


def test_tanh_by_exp_is_tanh_to_rounding_and_finite_everywhere():
    """The chain model's Coulomb term (urdf_arm.tanh_by_exp) against numpy's tanh: within 4e-16 on
    [-40, 40] and at tiny arguments, exactly +-1 for huge ones (exp overflows to Inf), 0 at 0."""
    from pfcgen.codegen.robots.urdf_arm import tanh_by_exp

    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [tanh_by_exp(x)])
    xs = np.concatenate([np.linspace(-40, 40, 20001), np.geomspace(1e-300, 1, 500), -np.geomspace(1e-300, 1, 500)])
    y = np.asarray(f(xs.reshape(1, -1))).ravel()
    assert np.max(np.abs(y - np.tanh(xs))) < 4e-16  # measured 3.3e-16
    big = np.asarray(f(np.array([[1e300, -1e300, 710.0, -710.0, 0.0]]))).ravel()
    assert np.array_equal(big, [1.0, -1.0, 1.0, -1.0, 0.0])


def test_ltdl_factorises_the_mass_matrix_along_the_chain():
    """D = L^T diag(d) L (chain_dynamics.ltdl, the fast plant's solve) with L unit lower
    triangular, and ltdl_solve(b) = D^-1 b, at random states of the UR5."""
    from pfcgen.codegen.robots.chain_dynamics import ltdl, ltdl_solve

    spec = arm_model(*bundled_urdf("ur5"))
    m = spec.model
    L, d = ltdl(m.D)
    b = ca.SX.sym("b", 6)
    f = ca.Function("f", [m.q, m.params, b], m.resolve([m.D, L, d, ltdl_solve(L, d, b)]))
    rng = np.random.default_rng(9)
    p = np.array(spec.params.nominal())
    for _ in range(12):
        rb = rng.normal(size=6)
        D, L_, d_, x = (np.array(v) for v in f(rng.uniform(-np.pi, np.pi, 6), p, rb))
        assert np.allclose(np.triu(L_, 1), 0) and np.allclose(np.diag(L_), 1) and np.all(d_ > 0)
        assert np.max(np.abs(L_.T @ np.diag(d_[:, 0]) @ L_ - D)) < 1e-13 * np.max(np.abs(D))
        assert np.max(np.abs(x[:, 0] - np.linalg.solve(D, rb))) < 1e-9 * max(1.0, np.max(np.abs(x)))
