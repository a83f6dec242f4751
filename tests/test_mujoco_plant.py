"""The MuJoCo plant (runtime/mujoco_plant.py) against Pinocchio, on the UR5 and UR10 of example-robot-data.

Pinocchio is the oracle: M (crba), h (nonLinearEffects), tool pose, Jacobian (LOCAL_WORLD_ALIGNED,
the MIXED convention), forward dynamics (aba); trajectories are RK4 integrations of aba written here.
With a workpiece, the oracle of MuJoCo's contact force is the generated plant's shell law at the
disc's points, computed here from the surface's geometry; the closed loops are compared with the
generated plant's runs.
"""
from __future__ import annotations

import importlib.metadata

import numpy as np
import mujoco
import pinocchio as pin
import pytest

from pfcgen.runtime.sim.mujoco_plant import MujocoPlant, MujocoPlantError

# slow: MuJoCo models of two URDF arms and closed-loop runs on them
pytestmark = pytest.mark.slow

UR_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
             "wrist_3_joint"]
TOOL = "tool0"
G = 9.81
# smooth friction; h (d_visc + f_coulomb / v_coulomb) M^-1_ii stays below 0.4 on both arms at h = 0.1 ms
# (checked in the trajectory test), so the stick phases are resolved rather than chattering
FRICTION = {"d_visc": [0.5, 0.5, 0.5, 0.1, 0.1, 0.05], "f_coulomb": [2.0, 2.0, 1.5, 0.3, 0.2, 0.1],
            "v_coulomb": 0.05}
DT, SUBSTEPS = 1e-3, 10  # as the generated plant: 1 ms zero-order hold, 10 RK4 sub-steps
Q0 = np.array([0.3, -1.2, 1.4, -1.6, -1.4, 0.2])


def robots_dir():
    """example-robot-data's robots/ folder, wherever the wheel is installed."""
    return importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots")


def ur_urdf(arm: str):
    return robots_dir() / "ur_description" / "urdf" / f"{arm}_robot.urdf"


def friction(dq):
    return (np.asarray(FRICTION["d_visc"]) * dq
            + np.asarray(FRICTION["f_coulomb"]) * np.tanh(dq / FRICTION["v_coulomb"]))


class Oracle:
    """Pinocchio on the same URDF; its joint order is the UR chain order (checked)."""

    def __init__(self, urdf):
        self.urdf = urdf
        self.model = pin.buildModelFromUrdf(str(urdf))
        assert list(self.model.names)[1:] == UR_JOINTS
        self.model.gravity.linear[:] = (0.0, 0.0, -G)
        self.data = self.model.createData()

    def frame(self, name):
        return self.model.getFrameId(name, pin.BODY)

    def mass_matrix(self, q):
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle

    def bias(self, q, dq):
        return pin.nonLinearEffects(self.model, self.data, q, dq)

    def pose(self, q, frame=TOOL):
        pin.framesForwardKinematics(self.model, self.data, q)
        X = self.data.oMf[self.frame(frame)]
        return X.translation.copy(), X.rotation.copy()

    def jacobian(self, q, frame=TOOL):
        return pin.computeFrameJacobian(self.model, self.data, q, self.frame(frame), pin.LOCAL_WORLD_ALIGNED)

    def aba(self, q, dq, tau):
        return pin.aba(self.model, self.data, q, dq, tau)

    def rk4(self, q0, dq0, tau, duration, scheme="held", wrench=None):
        """(q, dq) after `duration` of RK4 sub-steps h = DT / SUBSTEPS with tau held. Friction from the
        sub-step's initial state ("held", as the MuJoCo plant), in every stage ("stages", as the
        generated plant) or none (None); the wrench mapped by J(q)^T at every stage."""
        h = DT / SUBSTEPS

        def ddq(q, dq, tau_f):
            t = tau - {"held": tau_f, "stages": friction(dq), None: 0.0}[scheme]
            if wrench is not None:
                t = t + self.jacobian(q).T @ wrench
            return self.aba(q, dq, t)

        q, dq = np.array(q0, dtype=float), np.array(dq0, dtype=float)
        for _ in range(int(round(duration / h))):
            tau_f = friction(dq)
            a1 = ddq(q, dq, tau_f)
            q2, v2 = q + h / 2 * dq, dq + h / 2 * a1
            a2 = ddq(q2, v2, tau_f)
            q3, v3 = q + h / 2 * v2, dq + h / 2 * a2
            a3 = ddq(q3, v3, tau_f)
            q4, v4 = q + h * v3, dq + h * a3
            a4 = ddq(q4, v4, tau_f)
            q, dq = q + h / 6 * (dq + 2 * v2 + 2 * v3 + v4), dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        return q, dq


@pytest.fixture(scope="module", params=["ur5", "ur10"])
def arm(request):
    urdf = ur_urdf(request.param)
    return MujocoPlant(urdf, UR_JOINTS, TOOL, g=G, substeps=SUBSTEPS, **FRICTION), Oracle(urdf)


def random_states(n, seed=7):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2.0, 2.0, 6), rng.uniform(-30.0, 30.0, 6)


def test_mass_matrix_and_bias_match_pinocchio(arm):
    plant, oracle = arm
    for q, dq, _ in random_states(25):
        np.testing.assert_allclose(plant.mass_matrix(q), oracle.mass_matrix(q), rtol=0, atol=1e-10)
        np.testing.assert_allclose(plant.bias(q, dq), oracle.bias(q, dq), rtol=0, atol=1e-10)


def test_tool_pose_and_jacobian_match_pinocchio(arm):
    plant, oracle = arm
    for q, dq, _ in random_states(25):
        plant.reset(q, dq)
        p, R = plant.tool_pose()
        p_ref, R_ref = oracle.pose(q)
        np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-10)
        np.testing.assert_allclose(R, R_ref, rtol=0, atol=1e-10)
        np.testing.assert_allclose(plant.jacobian(q), oracle.jacobian(q), rtol=0, atol=1e-10)


def test_tool_pose_after_step_is_at_the_new_state(arm):
    """RK4's mj_step leaves the poses of its last stage (q + h k3), ~2e-9 m away at h = 1 ms."""
    plant, oracle = arm
    plant.reset(Q0, np.ones(6))
    q, _ = plant.step(np.zeros(6), 10 * DT)
    p, R = plant.tool_pose()
    p_ref, R_ref = oracle.pose(q)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-13)
    np.testing.assert_allclose(R, R_ref, rtol=0, atol=1e-13)


def test_accelerations_match_aba(arm):
    """qacc from qfrc_applied = tau - tau_f(dq) against aba; relative, since |ddq| reaches ~1e3."""
    plant, oracle = arm
    for q, dq, tau in random_states(25):
        ref = oracle.aba(q, dq, tau - friction(dq))
        err = np.max(np.abs(plant.acceleration(q, dq, tau) - ref))
        assert err <= 1e-12 * max(1.0, np.max(np.abs(ref))), err  # measured <= 6e-14 relative


def test_free_trajectory_matches_rk4_of_aba(arm):
    """1 s, tau held constant (gravity at Q0 plus an offset), friction on.

    Same scheme as the plant (friction held per sub-step): measured 2e-15 rad and 9e-15 rad/s on
    both arms; 10,000 sub-steps of rounding, so the bound 1e-13 (10x the worst).
    The generated plant's scheme (friction in every RK4 stage) differs at first order in h:
    measured 5.0e-5 rad / 2.4e-4 rad/s (UR5) and 2.9e-5 rad / 1.3e-4 rad/s (UR10) at h = 0.1 ms,
    halving with h; bounds 1e-4 rad and 5e-4 rad/s.
    """
    plant, oracle = arm
    h = DT / SUBSTEPS
    stiffness = h * (np.asarray(FRICTION["d_visc"]) + np.asarray(FRICTION["f_coulomb"]) / FRICTION["v_coulomb"])
    assert np.max(stiffness * np.diag(np.linalg.inv(oracle.mass_matrix(Q0)))) < 0.5
    tau = pin.computeGeneralizedGravity(oracle.model, oracle.data, Q0) + np.array([1.0, -1.5, 1.0, 0.2, -0.2, 0.1])
    plant.reset(Q0)
    for _ in range(1000):
        q, dq = plant.step(tau, DT)
    assert np.max(np.abs(q - Q0)) > 0.05  # it moves
    q_ref, dq_ref = oracle.rk4(Q0, np.zeros(6), tau, 1.0)
    assert np.max(np.abs(q - q_ref)) < 1e-13
    assert np.max(np.abs(dq - dq_ref)) < 1e-13
    q_gen, dq_gen = oracle.rk4(Q0, np.zeros(6), tau, 1.0, scheme="stages")
    assert np.max(np.abs(q - q_gen)) < 1e-4
    assert np.max(np.abs(dq - dq_gen)) < 5e-4
    # friction is really applied: without it the end state is far away
    free = MujocoPlant(oracle.urdf, UR_JOINTS, TOOL, g=G, substeps=SUBSTEPS)
    free.reset(Q0)
    for _ in range(1000):
        q_free, _ = free.step(tau, DT)
    assert np.max(np.abs(q_free - q)) > 1e-3


def test_wrench_acts_at_the_tool_origin(arm):
    """acceleration with a wrench [f; m] = aba with tau + J_tool^T wrench (J at the tool origin,
    world axes); the same wrench at the wrist_3_link origin (8 cm away) would differ by far more."""
    plant, oracle = arm
    rng = np.random.default_rng(3)
    for q, dq, tau in random_states(20):
        wrench = np.concatenate([rng.uniform(-50, 50, 3), rng.uniform(-5, 5, 3)])
        ref = oracle.aba(q, dq, tau - friction(dq) + oracle.jacobian(q).T @ wrench)
        err = np.max(np.abs(plant.acceleration(q, dq, tau, wrench) - ref))
        assert err <= 1e-12 * max(1.0, np.max(np.abs(ref))), err  # measured <= 7e-14 relative
        elsewhere = oracle.aba(q, dq, tau - friction(dq) + oracle.jacobian(q, "wrist_3_link").T @ wrench)
        assert np.max(np.abs(elsewhere - ref)) > 1e-3 * max(1.0, np.max(np.abs(ref)))


def test_step_with_wrench_matches_rk4_of_JT_wrench(arm):
    """0.2 s with a constant world-frame force and torque at the tool: measured <= 2e-15 rad."""
    plant, oracle = arm
    wrench = np.array([20.0, -10.0, 15.0, 0.5, -0.3, 0.2])
    tau = pin.computeGeneralizedGravity(oracle.model, oracle.data, Q0)
    plant.reset(Q0)
    for _ in range(200):
        q, dq = plant.step(tau, DT, wrench)
    q_ref, dq_ref = oracle.rk4(Q0, np.zeros(6), tau, 0.2, wrench=wrench)
    q_nowrench, _ = oracle.rk4(Q0, np.zeros(6), tau, 0.2)
    assert np.max(np.abs(q_nowrench - q_ref)) > 1e-2  # the wrench matters
    assert np.max(np.abs(q - q_ref)) < 1e-13
    assert np.max(np.abs(dq - dq_ref)) < 1e-12


def test_model_settings(arm):
    plant, _ = arm
    plant.reset(Q0)
    plant.step(np.zeros(6), 2e-3)
    m = plant.model
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert m.opt.timestep == pytest.approx(2e-4, rel=1e-15)
    np.testing.assert_array_equal(m.opt.gravity, [0.0, 0.0, -G])
    assert not m.dof_damping.any() and not m.dof_armature.any() and not m.dof_frictionloss.any()


def test_joint_limits_are_not_active():
    """The URDF limits the elbow to +-pi; the generated plant has no limits, neither has this one."""
    urdf = ur_urdf("ur5")
    plant, oracle = MujocoPlant(urdf, UR_JOINTS, TOOL, g=G), Oracle(urdf)
    q0, dq0 = Q0.copy(), np.zeros(6)
    q0[2], dq0[2] = 3.0, 4.0
    plant.reset(q0, dq0)
    for _ in range(100):
        q, dq = plant.step(np.zeros(6), DT)
    assert q[2] > np.pi + 0.1
    q_ref, _ = oracle.rk4(q0, dq0, np.zeros(6), 0.1, scheme=None)
    assert np.max(np.abs(q - q_ref)) < 1e-12


def test_urdf_damping_and_friction_are_ignored(tmp_path):
    """URDF <dynamics damping friction> are imported by MuJoCo but not by ADAM/Pinocchio: zeroed."""
    text = ur_urdf("ur5").read_text().replace('damping="0.0" friction="0.0"', 'damping="3.0" friction="2.0"')
    assert text.count('damping="3.0"') == 6
    urdf = tmp_path / "ur5_damped.urdf"
    urdf.write_text(text)
    plant, oracle = MujocoPlant(urdf, UR_JOINTS, TOOL, g=G), Oracle(ur_urdf("ur5"))
    for q, dq, tau in random_states(5):
        ref = oracle.aba(q, dq, tau)
        assert np.max(np.abs(plant.acceleration(q, dq, tau) - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_unlisted_joint_is_frozen_at_zero():
    urdf = ur_urdf("ur5")
    plant = MujocoPlant(urdf, UR_JOINTS[:5], TOOL, g=G)
    full = Oracle(urdf)
    reduced = pin.buildReducedModel(full.model, [full.model.getJointId(UR_JOINTS[5])], np.zeros(6))
    reduced.gravity.linear[:] = (0.0, 0.0, -G)
    data = reduced.createData()
    for q, dq, _ in random_states(5):
        q5, dq5 = q[:5], dq[:5]
        M = pin.crba(reduced, data, q5)
        np.testing.assert_allclose(plant.mass_matrix(q5), np.triu(M) + np.triu(M, 1).T, rtol=0, atol=1e-10)
        np.testing.assert_allclose(plant.bias(q5, dq5), pin.nonLinearEffects(reduced, data, q5, dq5),
                                   rtol=0, atol=1e-10)
        assert plant.jacobian(q5).shape == (6, 5)


# -- errors ------------------------------------------------------------------------------------
def test_errors_are_value_errors():
    assert issubclass(MujocoPlantError, ValueError)


@pytest.mark.parametrize("joints, tool, match", [
    (UR_JOINTS[:5] + ["wrist_4_joint"], TOOL, "joint 'wrist_4_joint' is not in ur5_robot.urdf"),
    (UR_JOINTS[:5] + ["ee_fixed_joint"], TOOL, "joint 'ee_fixed_joint' in ur5_robot.urdf is 'fixed'"),
    (UR_JOINTS[:5] + [UR_JOINTS[0]], TOOL, "name a joint twice"),
    (UR_JOINTS, "flange", "tool 'flange' is not a link of ur5_robot.urdf"),
    (UR_JOINTS, "wrist_3_joint", "tool 'wrist_3_joint' is not a link"),
])
def test_unknown_joint_or_tool(joints, tool, match):
    with pytest.raises(MujocoPlantError, match=match):
        MujocoPlant(ur_urdf("ur5"), joints, tool)


def test_missing_urdf(tmp_path):
    with pytest.raises(MujocoPlantError, match="nothing.urdf does not exist"):
        MujocoPlant(tmp_path / "nothing.urdf", UR_JOINTS, TOOL)


def test_urdf_mujoco_cannot_load_carries_its_message(tmp_path):
    urdf = tmp_path / "negative_mass.urdf"
    urdf.write_text(ur_urdf("ur5").read_text().replace('<mass value="8.393"/>', '<mass value="-8.393"/>'))
    with pytest.raises(MujocoPlantError, match=r"MuJoCo cannot load .*negative_mass.urdf.*mass and inertia"):
        MujocoPlant(urdf, UR_JOINTS, TOOL)


def test_invalid_xml(tmp_path):
    urdf = tmp_path / "cut.urdf"
    urdf.write_text(ur_urdf("ur5").read_text()[:600])
    with pytest.raises(MujocoPlantError, match="cut.urdf is not valid XML"):
        MujocoPlant(urdf, UR_JOINTS, TOOL)


def test_not_a_urdf(tmp_path):
    mjcf = tmp_path / "arm.xml"
    mjcf.write_text("<mujoco><worldbody/></mujoco>")
    with pytest.raises(MujocoPlantError, match="arm.xml is not a URDF: its root element is <mujoco>"):
        MujocoPlant(mjcf, UR_JOINTS, TOOL)


@pytest.mark.parametrize("kwargs, match", [
    ({"d_visc": [0.1] * 5}, r"d_visc must be a scalar or have shape \(6,\)"),
    ({"f_coulomb": -1.0}, "f_coulomb = .* must be finite and non-negative"),
    ({"v_coulomb": 0.0}, "v_coulomb = 0.0 must be positive"),
    ({"substeps": 0}, "substeps = 0 must be a positive integer"),
])
def test_bad_parameters(kwargs, match):
    with pytest.raises(MujocoPlantError, match=match):
        MujocoPlant(ur_urdf("ur5"), UR_JOINTS, TOOL, **kwargs)


def test_bad_step_inputs(arm):
    plant, _ = arm
    plant.reset(Q0)
    with pytest.raises(MujocoPlantError, match=r"tau must have shape \(6,\), got shape \(5,\)"):
        plant.step(np.zeros(5), DT)
    tau = np.zeros(6)
    tau[2] = np.nan
    with pytest.raises(MujocoPlantError, match=r"tau is not finite at \['elbow_joint'\]"):
        plant.step(tau, DT)
    with pytest.raises(MujocoPlantError, match=r"wrench must have shape \(6,\), got shape \(3,\)"):
        plant.step(np.zeros(6), DT, wrench=np.zeros(3))
    with pytest.raises(MujocoPlantError, match="dt = 0.0 must be positive"):
        plant.step(np.zeros(6), 0.0)
    with pytest.raises(MujocoPlantError, match=r"q must have shape \(6,\)"):
        plant.reset(np.zeros(7))
    np.testing.assert_array_equal(plant.q, Q0)  # a refused step leaves the state alone


# -- the workpiece's contact: MuJoCo's solver against the generated plant's shell law ------------
K_SHELL, D_SHELL, R_DISC, MU = 10000.0, 30.0, 0.03, 0.2  # the generated plant's p_contact defaults
DEPTH = 1e-3  # m: the face centre this far inside the workpiece


def disc_points():
    """The generated plant's sample points of the face, from its description: the centre, 6 at half
    radius (every 60 deg), 12 on the rim (every 30 deg)."""
    ring = [(0.5 * np.cos(np.radians(60 * k)), 0.5 * np.sin(np.radians(60 * k))) for k in range(6)]
    rim = [(np.cos(np.radians(30 * k)), np.sin(np.radians(30 * k))) for k in range(12)]
    return np.array([(0.0, 0.0)] + ring + rim)


def plane(point, n):
    return lambda x: (n @ (point - x), n)


def cylinder(point, n, radius, axis):
    def surface(x):
        r = x - (point - radius * n)
        r = r - (r @ axis) * axis
        return radius - np.linalg.norm(r), r / np.linalg.norm(r)
    return surface


def sphere(point, n, radius):
    def surface(x):
        r = x - (point - radius * n)
        return radius - np.linalg.norm(r), r / np.linalg.norm(r)
    return surface


def shell_wrench(p, R, surface, v=np.zeros(3), ends=lambda x: False):
    """[f; m] at the tool origin of the generated plant's law, written here: every face point x
    (depth below the surface, outward normal) pushes with (k depth - d v_n)+ / 19 along the normal;
    `ends(x)`: beyond the material's end, no force."""
    f, m = np.zeros(3), np.zeros(3)
    for a, b in disc_points():
        r = R @ np.array([a * R_DISC, b * R_DISC, 0.0])
        depth, n = surface(p + r)
        if depth > 0 and not ends(p + r):
            f_i = max(0.0, (K_SHELL * depth - D_SHELL * (n @ v)) / 19) * n
            f, m = f + f_i, m + np.cross(r, f_i)
    return np.concatenate([f, m])


@pytest.fixture(scope="module")
def tool_at_q0():
    """The UR5's tool pose at Q0 (a general orientation: no axis along the world's)."""
    plant = MujocoPlant(ur_urdf("ur5"), UR_JOINTS, TOOL, g=G)
    plant.reset(Q0)
    return plant.tool_pose()


def pressed(wp, dq=np.zeros(6)):
    """MuJoCo's contact wrench at Q0, dq with gravity compensated (tau = h(q, dq))."""
    plant = MujocoPlant(ur_urdf("ur5"), UR_JOINTS, TOOL, g=G, workpiece=wp)
    return plant, plant.contact_wrench_at(Q0, dq, plant.bias(Q0, dq))


def test_disc_points_are_the_generated_plants():
    from pfcgen.codegen.plate_plant import DISC_POINTS as generated
    from pfcgen.runtime.sim.mujoco_plant import DISC_POINTS

    np.testing.assert_array_equal(np.array(DISC_POINTS), np.array(generated))
    np.testing.assert_allclose(np.array(DISC_POINTS), disc_points(), rtol=0, atol=1e-15)


def tilted(v, axis, deg):
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.radians(deg) * axis / np.linalg.norm(axis)).apply(v)


SURFACES = {  # name: (shape, radius, axis in tool axes or None, tilt of the normal: axis in tool axes, degrees)
    "plate": ("plane", None, None, ((1.0, 0.0, 0.0), 0.0)),
    "plate tilted 3 deg about the tool's x": ("plane", None, None, ((1.0, 0.0, 0.0), 3.0)),
    "plate tilted 4 deg about a diagonal": ("plane", None, None, ((1.0, 1.0, 0.0), 4.0)),
    "cylinder along the tool's x": ("cylinder", 0.05, (1.0, 0.0, 0.0), ((1.0, 0.0, 0.0), 0.0)),
    "cylinder, skew axis, tilted 2 deg": ("cylinder", 0.08, (1.0, 0.7, 0.0), ((0.3, 1.0, 0.0), 2.0)),
    "sphere": ("sphere", 0.3, None, ((1.0, 0.0, 0.0), 0.0)),
}


@pytest.mark.parametrize("name", SURFACES)
def test_pressed_disc_gives_the_shell_force(name, tool_at_q0):
    """The disc pressed 1 mm (its centre) into a workpiece at rest, frictionless: MuJoCo's summed
    contact force and moment are the generated plant's shell law at the 19 points, computed here
    from the surface's geometry (measured within 0.35 %; bound 1 %); on a plane every contact pushes
    along the plane's normal, tilted or not, so the force is along it to rounding."""
    from pfcgen.runtime.sim.mujoco_plant import Workpiece

    p, R = tool_at_q0
    shape, radius, axis, (tilt_axis, deg) = SURFACES[name]
    n = tilted(-R[:, 2], R @ np.array(tilt_axis), deg)  # outward normal where it touches the face centre
    point = p + DEPTH * n
    if shape == "plane":
        surface, extra = plane(point, n), {}
    elif shape == "cylinder":
        a = R @ np.array(axis)
        a = (a - (a @ n) * n) / np.linalg.norm(a - (a @ n) * n)
        surface, extra = cylinder(point, n, radius, a), {"radius": radius, "axis": a}
    else:
        surface, extra = sphere(point, n, radius), {"radius": radius}
    _, w = pressed(Workpiece(shape=shape, point=point, normal=n, mu=0.0, **extra))
    expected = shell_wrench(p, R, surface)
    f = np.linalg.norm(expected[:3])
    print(f"{name}: MuJoCo {w.round(5)}, expected {expected.round(5)}, force error "
          f"{np.linalg.norm(w[:3] - expected[:3]) / f:.2%}, moment error "
          f"{np.linalg.norm(w[3:] - expected[3:]) / (f * R_DISC):.2%} of |f| r_disc")
    assert f > 2.0  # several points touch
    np.testing.assert_allclose(w[:3], expected[:3], rtol=0, atol=1e-2 * f)
    np.testing.assert_allclose(w[3:], expected[3:], rtol=0, atol=1e-2 * f * R_DISC)
    if shape == "plane":
        assert np.linalg.norm(np.cross(w[:3], n)) < 1e-9 * f


def test_damping_and_sliding_friction(tool_at_q0):
    """The disc 1 mm into a plate: k depth (measured 9.967 N for 10 N); moving into it at 10 mm/s adds
    d v_n (measured 0.299 N for 0.3 N); sliding along it at 50 mm/s with mu = 0.2, the normal force
    stays the spring's (9.983 N) and the friction is Coulomb's, mu f_n, against the motion (its
    direction's cosine with -v 0.9993: the stuck friction's reaction to what the normal force
    accelerates is left in it). Bounds 1 %, 3 %, 1 %, 0.998."""
    from pfcgen.runtime.sim.mujoco_plant import Workpiece

    p, R = tool_at_q0
    n = -R[:, 2]
    plant, w0 = pressed(Workpiece(point=p + DEPTH * n, normal=n, mu=MU))
    J = plant.jacobian(Q0)
    into = np.linalg.solve(J, np.concatenate([-0.01 * n, np.zeros(3)]))
    _, w_in = pressed(Workpiece(point=p + DEPTH * n, normal=n, mu=MU), into)
    assert w0[:3] @ n == pytest.approx(K_SHELL * DEPTH, rel=1e-2)
    assert w_in[:3] @ n == pytest.approx(K_SHELL * DEPTH + D_SHELL * 0.01, rel=1e-2)
    assert (w_in - w0)[:3] @ n == pytest.approx(D_SHELL * 0.01, rel=3e-2)
    t = R[:, 0]
    slide = np.linalg.solve(J, np.concatenate([0.05 * t, np.zeros(3)]))
    _, w = pressed(Workpiece(point=p + DEPTH * n, normal=n, mu=MU), slide)
    f_n = w[:3] @ n
    f_t = w[:3] - f_n * n
    assert f_n == pytest.approx(K_SHELL * DEPTH, rel=1e-2)
    assert np.linalg.norm(f_t) == pytest.approx(MU * f_n, rel=1e-2)
    assert -f_t @ t / np.linalg.norm(f_t) > 0.998


def test_plate_that_ends_is_a_box(tool_at_q0):
    """[workpiece] extent 6 mm beyond the face centre along the tool's x: MuJoCo's box pushes on the
    points before its end only, as the generated plant's plate (no sample point within the sphere
    radius of the end: 7.5 mm is the nearest beyond it)."""
    from pfcgen.runtime.sim.mujoco_plant import Workpiece

    p, R = tool_at_q0
    n, e = -R[:, 2], R[:, 0]
    point = p + DEPTH * n
    plant, w = pressed(Workpiece(point=point, normal=n, mu=0.0, extent_dir=e, extent=0.006))
    assert plant.model.geom_type[plant.model.ngeom - 20] == mujoco.mjtGeom.mjGEOM_BOX
    expected = shell_wrench(p, R, plane(point, n), ends=lambda x: (x - point) @ e > 0.006)
    whole = shell_wrench(p, R, plane(point, n))
    assert np.linalg.norm(expected[:3]) < 0.75 * np.linalg.norm(whole[:3])  # the end matters
    np.testing.assert_allclose(w, expected, rtol=0, atol=1e-2 * np.linalg.norm(expected[:3]))


@pytest.mark.parametrize("kwargs, match", [
    ({"shape": "sphere", "extent": 0.02}, r"\[workpiece\] extent: a sphere that ends is not a MuJoCo geom"),
    ({"shape": "cylinder", "axis": (1.0, 0.0, 0.0), "extent_dir": (0.0, 1.0, 0.0), "extent": 0.02},
     r"\[workpiece\] extent: the MuJoCo plant ends a cylinder at a cap"),
    ({"shape": "cylinder", "axis": (0.0, 0.0, 1.0)}, r"workpiece axis \(across the normal\)"),
    ({"shape": "cone"}, "workpiece shape 'cone' is not one of"),
    ({"k_shell": 0.0}, "workpiece k_shell = 0.0 must be positive"),
    ({"point": (0.0, np.nan, 0.0)}, "workpiece point = .* must be 3 finite numbers"),
])
def test_workpieces_mujoco_cannot_model_are_refused(kwargs, match):
    from pfcgen.runtime.sim.mujoco_plant import Workpiece

    with pytest.raises(MujocoPlantError, match=match):
        Workpiece(**kwargs)


def test_config_refusal_is_one_line():
    from pfcgen.runtime.errors import ConfigError
    from pfcgen.runtime.sim.simulation import Simulation

    cfg = {"plant": {"engine": "mujoco"}, "workpiece": {"shape": "sphere", "extent": 0.02}}
    with pytest.raises(ConfigError, match=r'^\[plant\] engine = "mujoco": \[workpiece\] extent: a sphere that '
                       r"ends is not a MuJoCo geom[^\n]*$"):
        Simulation(cfg, "polishing", progress=False, robot="ur5")


def closed_loop(experiment, engine):
    from pfcgen.runtime.sim.simulation import Simulation
    from pfcgen.runtime.sim.summary import summary

    sim = Simulation({"plant": {"engine": engine}}, experiment, progress=False, robot="ur5")
    log = sim.run()
    return sim, log, summary(log)


def test_polishing_on_mujoco():
    """`pfcgen simulate polishing --robot ur5` with MuJoCo as the plant (the pipe a MuJoCo cylinder,
    the force MuJoCo's): the force error after settling stays within 1 N (measured RMS 0.052 N,
    against 0.036 N on the generated plant; largest 0.16 N); the first-touch peak 10.74 N against
    10.59 N (within 5 %); the run ends 0.21 mm further along the path. The controller's f_n (the
    sensor's reading through its low-pass, the payload compensated) is MuJoCo's own contact force
    along the force direction (measured 2.5e-5 N apart on average after settling; bound 0.02 N)."""
    sim, mj, s = closed_loop("polishing", "mujoco")
    _, _, g = closed_loop("polishing", "generated")
    f, fg = s["force"], g["force"]
    print(f"MuJoCo: {f}\ngenerated: {fg}")
    assert not s.get("stopped") and s["status_any"] == 0
    assert f["rms_force_error"] <= 1.0
    assert f["max_force_error"] <= 1.0
    assert abs(f["first_touch_peak"] - fg["first_touch_peak"]) < 0.05 * fg["first_touch_peak"]
    # where the path ends: 0.1397 m against 0.1395 m (the friction differs: see mujoco_plant.py)
    assert abs(s["eta1_final"] - g["eta1_final"]) < 1e-3
    late = mj["t"] > f["first_touch_time"] + 0.3
    n_f = np.asarray(sim.cfg["force"]["direction"], dtype=float)
    pushed = mj["f_contact"][late, :3] @ (-n_f / np.linalg.norm(n_f))  # MuJoCo's push against the force direction
    print(f"f_n - MuJoCo's contact force along n_f after settling: mean {np.mean(mj['f_n'][late] - pushed):.2g} N")
    assert abs(np.mean(mj["f_n"][late] - pushed)) < 0.02
    assert np.mean(pushed) == pytest.approx(10.0, abs=0.05)


def test_compliance_on_mujoco():
    """`pfcgen simulate compliance --robot ur5` on MuJoCo (the tilted plate a MuJoCo plane): the
    impedance takes up the plate's offset and the face aligns as on the generated plant. Measured:
    peak contact force 31.54 N (generated 31.75 N), final 3.385 N (3.321 N), final face
    misalignment 0.2937 deg (0.2940 deg); bounds 5 %, 10 %, 0.02 deg."""
    _, _, s = closed_loop("compliance", "mujoco")
    _, _, g = closed_loop("compliance", "generated")
    print({k: (s[k], g[k]) for k in ("peak_contact_force", "final_contact_force", "final_face_misalignment_deg")})
    assert not s.get("stopped")
    assert abs(s["peak_contact_force"] - g["peak_contact_force"]) < 0.05 * g["peak_contact_force"]
    assert abs(s["final_contact_force"] - g["final_contact_force"]) < 0.1 * g["final_contact_force"]
    assert abs(s["final_face_misalignment_deg"] - g["final_face_misalignment_deg"]) < 0.02
