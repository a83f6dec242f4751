"""7-joint (redundant) arms: the bundled Panda and iiwa14, each with its extra output y_n = q_3
(joint:panda_joint3, joint:iiwa14_joint_3).

Each is generated and built once per session into a folder of its own (not generated/, so
the every-robot fixtures do not see it): a checkout's generated/.redundant/<hash of the code
generator's and the loop core's sources>/ (reused while those sources are unchanged; older ones
are removed), else a temporary folder. Checked here: the generated kinematics and dynamics and the controller's own
model against Pinocchio (fingers locked); the exact linearisation y_hat-ddot = v on all 7 rows
through Pinocchio's forward dynamics; a short closed-loop free-space run; the bad-input errors
and the SINGULAR guard at a singularity the extra output adds.
"""
from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from pfcgen.codegen.functions import function
from pfcgen.codegen.robots import RobotError, get_robot
from pfcgen.codegen.robots.urdf_arm import arm_model, bundled_urdf
from pfcgen.runtime.errors import ControllerError
from pfcgen.runtime.library import REPO, CFunction, Layout, in_checkout

GENERATED = os.environ.get("PFCGEN_GENERATED")  # the suite's folder of generated robots, before this module's
TOL = 1e-10  # as the UR5 against Pinocchio (tests/test_arm_dynamics.py)
LIN_TOL = 1e-6  # as tests/test_linearisation.py
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _sources_hash() -> str:
    h = hashlib.sha256(ca.__version__.encode())
    for folder, pattern in ((REPO / "codegen", "**/*.py"), (REPO / "codegen", "**/*.urdf"),
                            (REPO / "runtime" / "engine" / "c", "*")):
        for f in sorted(folder.glob(pattern)):
            h.update(f.name.encode() + f.read_bytes())
    return h.hexdigest()[:16]


@pytest.fixture(scope="module")
def redundant_dir(tmp_path_factory):
    """The folder of this module's builds, PFCGEN_GENERATED while the module runs."""
    out = (REPO / "generated" / ".redundant" / _sources_hash()) if in_checkout() else tmp_path_factory.mktemp("gen")
    out.mkdir(parents=True, exist_ok=True)
    mp = pytest.MonkeyPatch()
    mp.setenv("PFCGEN_GENERATED", str(out))
    yield out
    mp.undo()


def built_robot(out, name, bundled=None, redundancy=None, tool=None):
    """A bundled 7-joint arm's generated library in `out`, generated and built at most once per
    source state (bundled, redundancy: the bundled arm `bundled` under the name `name` with that
    extra output)."""
    from pfcgen.codegen.generate import generate
    from pfcgen.runtime.engine.build import build
    from pfcgen.runtime.robot import ArmRobot

    with open(out / ".lock", "w") as lock:  # pytest-xdist workers: one builds, the others wait
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / name / ".built").exists():
            for old in (out.parent.iterdir() if in_checkout() else ()):  # builds of earlier sources
                if old != out and old.is_dir():
                    shutil.rmtree(old, ignore_errors=True)
            spec = get_robot(bundled, tool, name=name, redundancy=redundancy) if bundled else get_robot(name)
            generate(out, spec, verbose=False)
            build(name, verbose=False)
            (out / name / ".built").touch()
    return ArmRobot(name)


@pytest.fixture(scope="module")
def panda(redundant_dir):
    """The Panda's generated library."""
    return built_robot(redundant_dir, "panda")


@pytest.fixture(scope="module", params=["panda", "iiwa14"])
def arm7(request, redundant_dir):
    """Each bundled 7-joint arm's generated library (the checks every such arm passes)."""
    return built_robot(redundant_dir, request.param)


@pytest.fixture(scope="module", params=["panda", "iiwa14", pytest.param("srs7", marks=pytest.mark.long)])
def any_arm7(request, redundant_dir):
    """The bundled 7-joint arms and (`make test-long`) a user's: a light S-R-S arm from a modified
    DH table in a URDF of its own (`_srs_urdf`), extra output joint:j3, generated from the file as
    `pfcgen generate --robot srs.urdf --tool flange --redundancy joint:j3 --name srs7` does."""
    if request.param == "srs7":
        return built_robot(redundant_dir, "srs7", _srs_urdf(redundant_dir), "joint:j3", tool="flange")
    return built_robot(redundant_dir, request.param)


def pinocchio_arm(robot):
    """Pinocchio's model of a 7-joint arm, the joints off its chain (the Panda's fingers) locked at 0,
    gravity as the robot's."""
    full = pin.buildModelFromUrdf(robot.meta["urdf"])
    names = {j["name"] for j in robot.joints}
    locked = [i for i in range(1, full.njoints) if full.names[i] not in names]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    model.gravity.linear = np.array([0.0, 0.0, -robot.p[robot.layout.index("g")]])
    assert [model.names[i] for i in range(1, 8)] == [j["name"] for j in robot.joints]
    return model, model.createData(), model.getFrameId(robot.tool, pin.BODY)


def _crba(model, data, q):
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def _states(robot, n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(robot.lower, robot.upper), rng.uniform(-2.0, 2.0, 7)


def test_panda_is_seven_joints_with_the_extra_output_joint_3(panda):
    assert panda.m == 7 and panda.m_n == 1 and panda.lib.m_r == 3
    assert [j["name"] for j in panda.joints] == [f"panda_joint{i}" for i in range(1, 8)]  # fingers locked
    assert panda.tool == "panda_hand_tcp"
    assert panda.redundancy_spec["spec"] == "joint:panda_joint3"
    q = np.linspace(-0.5, 0.5, 7)
    assert panda.redundancy(q) == q[2]
    np.testing.assert_array_equal(panda.redundancy_row(q), np.eye(7)[[2]])
    P = Layout("p_ctrl", panda.lib)
    assert P.nominal()[P.index("redundancy_ref")] == panda.nominal_q[2]  # its value at the nominal pose


def redundancy_index(robot) -> int:
    """q's index of the joint a `joint:NAME` extra output holds."""
    name = robot.redundancy_spec["spec"].split(":", 1)[1]
    return [j["name"] for j in robot.joints].index(name)


def test_generated_functions_match_pinocchio(any_arm7):
    """The generated plant functions (ADAM's model): M, h, tool pose, J, J-dot dq."""
    panda = any_arm7
    model, data, frame = pinocchio_arm(panda)
    robot = panda.with_params(d_visc=0.0, f_coulomb=0.0)
    worst = 0.0
    for q, dq in _states(robot, 12, 3):
        pin.forwardKinematics(model, data, q, dq, np.zeros(7))
        pin.updateFramePlacements(model, data)
        y, R = robot.pose(q)
        acc = pin.getFrameClassicalAcceleration(model, data, frame, LWA).vector
        errs = [robot.mass_matrix(q) - _crba(model, data, q), robot.bias(q, dq) - pin.nonLinearEffects(model, data, q, dq),
                y - data.oMf[frame].translation, R - data.oMf[frame].rotation,
                robot.jacobian(q) - pin.computeFrameJacobian(model, data, q, frame, LWA), robot.jdot_dq(q, dq) - acc]
        worst = max(worst, max(np.max(np.abs(e)) for e in errs))
    print(f"{panda.name} generated functions against Pinocchio: worst |difference| {worst:.2g} over 12 states")
    assert worst < TOL, worst


def test_controllers_chain_model_matches_pinocchio(arm7):
    """The step's own model (the recursions along the chain), in CasADi: M, n, pose, J, J-dot dq."""
    panda = arm7
    urdf, tool, joints = bundled_urdf(panda.name)
    m = arm_model(urdf, tool, joints, redundancy=panda.redundancy_spec["spec"]).model
    f = function("arm_chain", [m.q, m.dq, m.params],  # the chain's cos q, sin q (its auxiliary symbols) in q
                 m.resolve([m.D, m.n, m.h, m.R, m.J, m.Jdot_dq()]))
    model, data, frame = pinocchio_arm(panda)
    p = panda.with_params(d_visc=0.0, f_coulomb=0.0).p
    worst = 0.0
    for q, dq in _states(panda, 8, 4):
        D, n, h, R, J, jd = (np.array(o) for o in f(q, dq, p))
        pin.forwardKinematics(model, data, q, dq, np.zeros(7))
        pin.updateFramePlacements(model, data)
        acc = pin.getFrameClassicalAcceleration(model, data, frame, LWA).vector
        errs = [D - _crba(model, data, q), n[:, 0] - pin.nonLinearEffects(model, data, q, dq),
                h[:, 0] - data.oMf[frame].translation, R - data.oMf[frame].rotation,
                J - pin.computeFrameJacobian(model, data, q, frame, LWA), jd[:, 0] - acc]
        worst = max(worst, max(np.max(np.abs(e)) for e in errs))
    print(f"{panda.name} controller's chain model against Pinocchio: worst |difference| {worst:.2g} over 8 states")
    assert worst < TOL, worst


class ArmOracle:
    """A 7-joint arm for tests/test_linearisation.py's check: Pinocchio's pose and ABA (friction
    added in numpy, the sensor's wrench on the tool), y_hat with the extra output y_n = q_k."""

    def __init__(self, robot):
        from pfcgen.runtime.sim.arm import arm_free_space_path

        self.robot, self.path = robot, arm_free_space_path(robot)
        self.model, self.data, self.frame = pinocchio_arm(robot)
        self.th, self.qs = robot.path_joints(self.path, 24)
        self.k = redundancy_index(robot)
        self.n_ref = lambda th: 0.0  # the extra output's reference along the path (a constant: 0)

    def state(self, rng):
        i = rng.integers(2, len(self.th) - 2)
        q = self.qs[i] + rng.uniform(-0.02, 0.02, 7)
        f = np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-0.5, 0.5, 3)])
        return q, rng.uniform(-0.3, 0.3, 7), f, self.th[i], self.robot.fk(q)

    def ddq(self, q, dq, tau, f_sensor):
        model, data, frame = self.model, self.data, self.frame
        p = self.robot.layout.as_dict(self.robot.p)
        friction = p["d_visc"] * dq + p["f_coulomb"] * np.tanh(dq / p["v_coulomb"])
        pin.framesForwardKinematics(model, data, q)
        R = data.oMf[frame].rotation
        J = pin.computeFrameJacobian(model, data, q, frame, LWA)
        return pin.aba(model, data, q, dq, tau - friction + J.T @ np.concatenate([R @ f_sensor[:3], R @ f_sensor[3:]]))

    def y_hat(self, q, th0, e0):
        from test_linearisation import y_hat_of_position, zeta_of

        pin.framesForwardKinematics(self.model, self.data, q)
        M = self.data.oMf[self.frame]
        pos, th = y_hat_of_position(self.path, M.translation.copy(), th0, e0)
        return np.concatenate([pos, zeta_of(self.path.orientation(th).T @ M.rotation), [q[self.k] - self.n_ref(th)]])


@pytest.mark.parametrize("per_point", [False, True], ids=["constant", "per-point"])
@pytest.mark.parametrize("mode", [0.0, 1.0])
def test_law_30_linearises_exactly_on_all_seven_rows(arm7, mode, per_point):
    """y_hat-ddot = v on all 7 rows (finite differences of y_hat through Pinocchio's forward dynamics);
    per-point: the extra output's reference splined along theta (0.3 rad sine over the path's
    points), the last row then y_n - y_n,ref(theta*(q)), its rates through theta* in J_hat."""
    from test_linearisation import _project, second_derivative

    from pfcgen.runtime import redundancy

    panda = arm7
    oracle, lib = ArmOracle(panda), panda.lib
    rng = np.random.default_rng(12345)
    step, table = CFunction("pfc_step", lib), oracle.path.table()
    P, X, D = (Layout(n, lib) for n in ("p_ctrl", "x", "diag"))
    p = P.nominal()
    p[P.index("mode")], p[P.slice("tau_max")] = mode, 1e9
    if per_point:
        n = len(oracle.path.points)
        values = panda.nominal_q[oracle.k] + 0.3 * np.sin(np.linspace(0.0, 2 * np.pi, n))
        redundancy.set_profile(p, P, oracle.path, values, lib.meta)
        oracle.n_ref = lambda th: float(redundancy.reference_at(p, P, oracle.path, th))
    worst = 0.0
    for _ in range(8):
        q, dq, f, th, y = oracle.state(rng)
        th = _project(oracle.path, y, th)
        e_par = oracle.path.evaluate(th, 1) / np.linalg.norm(oracle.path.evaluate(th, 1))
        e = np.cross(e_par, rng.normal(size=3))
        e /= np.linalg.norm(e)
        x = np.zeros(X.size)
        x[X.index("theta_star")], x[X.slice("e_perp")] = th, e
        for z in ("z", "z_r", "z_n"):
            x[X.slice(z)] = rng.uniform(-1e-4, 1e-4, X.slice(z).stop - X.slice(z).start)
        p[P.index("redundancy_ref")] = q[oracle.k] + rng.uniform(-0.1, 0.1)  # unused per point
        ins = {"q": q, "dq": dq, "f_meas": f, "x": x, "ref": rng.uniform(-0.01, 0.01, Layout("ref", lib).size),
               "p_ctrl": p, "p_robot": panda.p, **table}
        tau, _, diag = step.evaluate(*[ins[n] for n in step.input_names])
        assert int(diag[D.index("status")]) == 0, lib.status_names(diag[D.index("status")])
        v = np.concatenate([diag[D.slice("v")], diag[D.slice("v_r")], diag[D.slice("v_n")]])
        assert abs(v[6]) > 1.0  # the extra row is driven: its error is not zero
        ddq = oracle.ddq(q, dq, tau, f)
        acc = second_derivative(lambda t: oracle.y_hat(q + dq * t + 0.5 * ddq * t * t, th, e), 2.5e-4)
        err = np.max(np.abs(acc - v)) / max(1.0, np.max(np.abs(v)))
        worst = max(worst, err)
        assert err < LIN_TOL, f"|y_hat-ddot - v| / |v| = {err:.3g} at q = {q}: {acc - v}"
    print(f"{panda.name} mode {mode:g}{' per point' if per_point else ''}: worst |y_hat-ddot - v| / max(1, |v|) = "
          f"{worst:.2g} over 8 states")


def near(value, measured, factor=2.0):
    """value within a factor of `factor` of the measurement, both ways (same sign)."""
    return measured / factor <= value <= measured * factor


# the README's and docs/robots.md's numbers (`pfcgen simulate free-space|compliance --robot NAME
# --json`): after 0.5 s max|xi1|, max|xi3| (m), rotation error (deg), extra output error (rad); on
# the plate the final force (N) and the face's final misalignment (deg)
FREE_SPACE = {"panda": (3.1e-7, 7.7e-7, 1.1e-3, 6.9e-7), "iiwa14": (4.7e-7, 4.1e-7, 7.1e-4, 4.9e-7)}
PLATE = {"panda": (3.32, 0.294), "iiwa14": (3.32, 0.294)}


@pytest.fixture(scope="module")
def free_space_runs():
    return {}


def free_space_run(robot, runs, cfg=None):
    """The whole free-space experiment (5.5 s) of a 7-joint arm, once per module and plant."""
    from pfcgen.runtime.sim.simulation import Simulation
    from pfcgen.runtime.sim.summary import summary

    key = (robot.name, repr(cfg))
    if key not in runs:
        log = Simulation(cfg or {}, "free-space", progress=False, robot=robot.name).run()
        runs[key] = log, summary(log)
    return runs[key]


def test_free_space_experiment_settles_all_seven_outputs(arm7, free_space_runs):
    """The free-space experiment on the generated plant, started 20 mm, 10 degrees and 0.3 rad of
    the extra output off: after 0.5 s max|xi| <= 1 um, rotation error <= 0.01 deg, extra output
    <= 1e-4 rad from its reference (each within a factor 2 of the docs' numbers); no joint comes
    within 5 degrees of a limit."""
    panda = arm7
    log, s = free_space_run(panda, free_space_runs)
    assert not log["stopped"] and len(log["t"]) == 5500
    e_n = log["redundancy"] - log["redundancy_ref"]
    assert abs(abs(e_n[0]) - 0.3) < 1e-6 and abs(np.degrees(log["rot_error"][0]) - 10.0) < 0.5
    assert abs(np.hypot(log["xi1"][0], log["xi3"][0]) - 0.02) < 2e-3
    assert abs(s["initial_redundancy_error"] - e_n[0]) == 0.0
    xi, rot, red = (s["max_abs_xi1_after_settle"], s["max_abs_xi3_after_settle"]), \
        s["max_rot_error_after_settle_deg"], s["max_redundancy_error_after_settle"]
    print(f"{panda.name} free space after 0.5 s: max|xi1|, max|xi3| = {xi[0]:.3g}, {xi[1]:.3g} m, rotation error "
          f"{rot:.3g} deg, extra output {red:.3g} rad, closest joint to a limit {s['min_joint_limit_distance_deg']:.3g} deg")
    assert max(xi) <= 1e-6 and rot <= 0.01 and red <= 1e-4
    assert all(near(v, m) for v, m in zip((*xi, rot, red), FREE_SPACE[panda.name])), (xi, rot, red)
    assert abs(s["eta1_final"] - 0.40) < 1e-13, s["eta1_final"]
    assert np.all(log["redundancy_ref"] == panda.nominal_q[redundancy_index(panda)])
    bit = 1 << panda.lib.meta["status_bits"]["JOINT_LIMIT"]["bit"]
    assert not np.any(log["status"].astype(np.int64) & bit)  # the run keeps 5 degrees from every limit
    distance = np.minimum(log["q"] - panda.lower, panda.upper - log["q"])
    assert abs(s["min_joint_limit_distance_deg"] - np.degrees(distance.min())) < 1e-12
    assert s["min_joint_limit_distance_deg"] > 5.0


def test_compliance_on_the_plate_aligns_the_face(arm7):
    """The compliance experiment (the plate 5 mm off and tilted 5 degrees): the face aligns with
    the plate and the contact force settles, as on the UR5 (3.32 N, 0.29 degrees); the extra output
    keeps its stiff position control (within 1e-5 rad of its reference while the tool presses)."""
    from pfcgen.runtime.sim.simulation import Simulation
    from pfcgen.runtime.sim.summary import summary

    log = Simulation({}, "compliance", progress=False, robot=arm7.name).run()
    s = summary(log)
    assert not log["stopped"]
    f = np.linalg.norm(log["f_contact"][:, :3], axis=1)
    settled = log["t"] >= log["t"][-1] - 0.2
    print(f"{arm7.name} on the plate: peak {s['peak_contact_force']:.3g} N, final {s['final_contact_force']:.3g} N, "
          f"face {s['final_face_misalignment_deg']:.3g} deg, extra output {s['max_redundancy_error_after_settle']:.2g} rad")
    force, face = PLATE[arm7.name]
    assert near(s["final_contact_force"], force, 1.2) and near(s["final_face_misalignment_deg"], face, 1.5)
    assert np.ptp(f[settled]) < 0.05 * force  # settled: within 5 % over the last 0.2 s
    assert s["max_redundancy_error_after_settle"] < 1e-5
    assert abs(s["eta1_final"] - 0.28) < 1e-3


def test_polishing_on_the_pipe(arm7):
    """`pfcgen simulate polishing --robot NAME`: the disc pressed at 10 N along a pipe displaced 3 mm
    and tilted 5 degrees, unknown to the controller (measured: RMS force error 0.035 N on both arms,
    first touch 10.60 N (Panda) and 10.58 N (iiwa 14)); the extra output keeps its reference."""
    from pfcgen.runtime.sim.simulation import Simulation
    from pfcgen.runtime.sim.summary import summary

    s = summary(Simulation({}, "polishing", progress=False, robot=arm7.name).run())
    f = s["force"]
    print(f"{arm7.name} polishing: RMS force error {f['rms_force_error']:.3g} N, first touch {f['first_touch_peak']:.4g} N")
    assert not s.get("stopped") and s["status_any"] == 0
    assert f["rms_force_error"] <= 0.3 and near(f["rms_force_error"], 0.035)
    assert f["first_touch_peak"] <= 1.5 * f["f_ref"] and f["max_abs_xi_o"] <= 1e-4
    assert s["max_redundancy_error_after_settle"] < 1e-5


def test_mujoco_plant_agrees_with_the_generated_plant(panda, free_space_runs):
    """The Panda's free-space run against MuJoCo (as the UR5's: the joint friction and the payload
    held over MuJoCo's sub-steps, a difference by construction): both follow the path and the
    extra output as well, and the tool's positions agree to a few um."""
    gen, _ = free_space_run(panda, free_space_runs)
    mj, s = free_space_run(panda, free_space_runs, {"plant": {"engine": "mujoco"}})
    late = gen["t"] > 0.5
    dy, dy_late = np.max(np.abs(gen["y"] - mj["y"])), np.max(np.abs(gen["y"][late] - mj["y"][late]))
    print(f"panda, MuJoCo vs generated plant: max |q| difference {np.max(np.abs(gen['q'] - mj['q'])):.2g} rad, "
          f"tool position {dy:.2g} m, after 0.5 s {dy_late:.2g} m")
    assert not mj["stopped"] and dy < 1e-5 and dy_late < 1e-6
    assert s["max_rot_error_after_settle_deg"] < 0.01 and s["max_redundancy_error_after_settle"] < 1e-4
    assert max(s["max_abs_xi1_after_settle"], s["max_abs_xi3_after_settle"]) < 1e-6


@pytest.mark.parametrize("kind", ["without_gravity", "without_gravity_friction"])
def test_torque_interfaces_reproduce_the_full_torque_run(panda, kind):
    """libfranka's interface adds gravity and friction: the step sends tau less them and the
    simulated robot adds them back, so 0.5 s of the free-space run (saturated early on) has the
    full-torque run's q to 1e-9 rad."""
    from pfcgen.runtime.sim.simulation import Simulation

    cfg = {"simulation": {"duration": 0.5}}
    full = Simulation(cfg, "free-space", progress=False, robot="panda").run()
    log = Simulation({**cfg, "robot": {"torque_interface": kind}}, "free-space", progress=False, robot="panda").run()
    assert not log["stopped"] and not full["stopped"]
    assert np.max(np.abs(log["q"] - full["q"])) < 1e-9
    assert np.max(np.abs(log["tau"] - full["tau"])) > 1.0  # the Panda's gravity torques are taken off


def test_a_singularity_the_extra_output_adds_gives_the_safe_output(panda):
    """Held q_3 = 0, the shoulder singularity of the other 6 joints (panda_link7's origin, where
    the axes of joints 6 and 7 cross, on joint 1's axis; found by bisection on det J_hat along q_2
    from the nominal pose): the 6 x 7 J is regular there, J_hat is not, and the step raises
    SINGULAR with the safe output n(q, 0) - d_safe dq."""
    q = panda.nominal_q.copy()

    def det(q2):
        q[1] = q2
        return np.linalg.det(np.vstack([panda.jacobian(q), panda.redundancy_row(q)]))

    grid = np.linspace(-1.5, 1.5, 61)
    signs = np.sign([det(g) for g in grid])
    i = int(np.flatnonzero(signs[:-1] != signs[1:])[0])
    a, b = grid[i], grid[i + 1]
    for _ in range(60):
        c = 0.5 * (a + b)
        a, b = (c, b) if np.sign(det(c)) == np.sign(det(a)) else (a, c)
    det(0.5 * (a + b))
    assert np.linalg.svd(panda.jacobian(q), compute_uv=False)[-1] > 0.05  # the arm itself is regular
    model, data, _ = pinocchio_arm(panda)
    pin.framesForwardKinematics(model, data, q)
    assert np.hypot(*data.oMf[model.getFrameId("panda_link7")].translation[:2]) < 1e-9
    from pfcgen.runtime.sim.arm import arm_free_space_path

    lib = panda.lib
    path = arm_free_space_path(panda)
    step, table = CFunction("pfc_step", lib), path.table()
    P, X, D = (Layout(n, lib) for n in ("p_ctrl", "x", "diag"))
    x = np.zeros(X.size)
    x[X.slice("e_perp")] = (0.0, 0.0, 1.0)
    dq = np.full(7, 0.01)
    ins = {"q": q, "dq": dq, "f_meas": np.zeros(6), "x": x, "ref": np.zeros(Layout("ref", lib).size),
           "p_ctrl": P.nominal(), "p_robot": panda.p, **table}
    tau, _, diag = step.evaluate(*[ins[n] for n in step.input_names])
    assert "SINGULAR" in lib.status_names(diag[D.index("status")])
    assert diag[D.index("hadamard")] < 1e-6
    safe = panda.bias(q, np.zeros(7)) - P.nominal()[P.index("d_safe")] * dq
    assert np.max(np.abs(tau - safe)) < 1e-9


# -- bad input: one-line errors -------------------------------------------------------------------

def _panda_urdf():
    return bundled_urdf("panda")[0]


def _serial_urdf(tmp_path, n):
    """A serial arm of n revolute joints (axes alternating z, y) with light links."""
    links = "".join(f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
                    f'ixy="0" ixz="0" iyz="0"/></inertial></link>' for i in range(n + 1))
    joints = "".join(f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
                     f'<origin xyz="0 0 0.1"/><axis xyz="0 {i % 2} {1 - i % 2}"/>'
                     f'<limit lower="-3" upper="3" effort="10" velocity="1"/></joint>' for i in range(1, n + 1))
    path = tmp_path / f"arm{n}.urdf"
    path.write_text(f'<robot name="arm{n}">{links}{joints}</robot>')
    return str(path)


@pytest.mark.parametrize("kwargs,message", [
    ({"robot": "URDF", "tool": "panda_hand_tcp"},
     r"has 7 actuated joints .*redundant.*or give one extra output with --redundancy joint:NAME or "
     r"arm-angle\[:X,Y,Z\] \(e\.g\. joint:panda_joint3\)$"),
    ({"robot": "URDF", "tool": "panda_hand_tcp", "redundancy": "joint:panda_finger_joint1"},
     r"--redundancy 'joint:panda_finger_joint1': joint 'panda_finger_joint1' is not an actuated joint of the "
     r"chain \(the chain has: panda_joint1, .*panda_joint7\)$"),
    ({"robot": "URDF", "tool": "panda_hand_tcp", "redundancy": "elbow:panda_joint3"},
     r"unknown kind .elbow.; the options are: joint:NAME, arm-angle\[:X,Y,Z\]$"),
    ({"robot": "URDF", "tool": "panda_hand_tcp", "redundancy": "panda_joint3"},
     r"--redundancy .panda_joint3. is not one of: joint:NAME, arm-angle\[:X,Y,Z\]$"),
    ({"robot": "ur5", "redundancy": "joint:elbow_joint"}, r"robot 'ur5' is not a redundant \(7-joint\) arm$"),
])
def test_bad_redundancy_input_is_one_line(kwargs, message):
    kwargs = dict(kwargs)
    if kwargs["robot"] == "URDF":
        kwargs["robot"] = _panda_urdf()
    with pytest.raises(RobotError, match=message) as exc:
        get_robot(**kwargs)
    assert "\n" not in str(exc.value)


def test_eight_joints_are_refused(tmp_path):
    with pytest.raises(RobotError, match=r"has 8 actuated joints \(j1, .*, j8\); at most 7 joints") as exc:
        get_robot(_serial_urdf(tmp_path, 8), tool="l8", redundancy="joint:j3")
    assert "\n" not in str(exc.value)


def test_redundancy_on_a_six_joint_urdf_is_refused(tmp_path):
    with pytest.raises(RobotError, match=r"has 6 actuated joints .*--redundancy is for a 7-joint arm"):
        get_robot(_serial_urdf(tmp_path, 6), tool="l6", redundancy="joint:j3")


def test_cli_names_the_options_on_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pfcgen.runtime.tools.cli", "generate", "--out", str(tmp_path),
                        "--robot", _panda_urdf(), "--tool", "panda_hand_tcp"], capture_output=True, text=True)
    assert r.returncode == 1
    lines = [l for l in r.stderr.splitlines() if not l.startswith("Unknown attribute")]
    assert len(lines) == 1 and "--redundancy joint:NAME" in lines[0], r.stderr


def test_a_reference_outside_the_joints_limits_is_refused(panda):
    from pfcgen.runtime.controller import Controller
    from pfcgen.runtime.sim.arm import arm_free_space_path
    from pfcgen.runtime.sim.simulation import Simulation

    path = arm_free_space_path(panda)
    with pytest.raises(ControllerError, match=r"redundancy reference 3 rad is outside the limits of joint "
                                              r"panda_joint3 \[-2\.8973, 2\.8973\] rad$"):
        Controller(panda, path, check_workspace=False, redundancy_ref=3.0)
    with pytest.raises(ControllerError, match=r"gains a_n = \(10, 1, 1\) make \(49\) unstable"):
        Controller(panda, path, check_workspace=False, a_n=(10.0, 1.0, 1.0))
    with pytest.raises(ControllerError, match=r"outside the limits of joint panda_joint3"):
        Simulation({"redundancy": {"reference": -3.0}}, "free-space", progress=False, robot="panda")


# -- the extra output's reference per path point (redundancy_ref / [redundancy] reference as a list) --

PROFILE_CONFIG = REPO / "runtime" / "configs" / "panda_redundancy_profile.toml"
# docs/robots.md's numbers of that run (`pfcgen simulate free-space --robot panda --config
# runtime/configs/panda_redundancy_profile.toml --json`): after 0.5 s max|xi1|, max|xi3| (m), rotation
# error (deg), |y_n - y_n,ref(theta*)| (rad)
PROFILE_RUN = (3.0e-7, 6.6e-7, 1.2e-3, 1.0e-6)


def test_a_reference_per_path_point_is_followed_along_theta(panda, free_space_runs):
    """The free-space experiment with the extra output's reference ramping 0.2 rad over the path's 11
    points (PROFILE_CONFIG): the logged reference is the spline at the logged theta* and moves by
    more than 0.15 rad; after 0.5 s |y_n - y_n,ref(theta*)| <= 1e-4 rad, max|xi| <= 1 um, rotation
    error <= 0.01 deg (each within a factor 2 of the docs' numbers)."""
    from pfcgen.runtime.controller import Controller
    from pfcgen.runtime.redundancy import reference_at
    from pfcgen.runtime.sim import config as cfgmod
    from pfcgen.runtime.sim.arm import arm_free_space_path

    cfg = cfgmod.load(PROFILE_CONFIG)
    log, s = free_space_run(panda, free_space_runs, cfg)
    assert not log["stopped"] and len(log["t"]) == 5500
    path = arm_free_space_path(panda)
    ctrl = Controller(panda, path, check_workspace=False, redundancy_ref=cfg["redundancy"]["reference"])
    assert np.max(np.abs(log["redundancy_ref"] - reference_at(ctrl.p_ctrl, ctrl.layout, path, log["theta"]))) < 1e-12
    assert np.ptp(log["redundancy_ref"]) > 0.15 and log["redundancy"][-1] - panda.nominal_q[redundancy_index(panda)] > 0.15
    xi, rot, red = (s["max_abs_xi1_after_settle"], s["max_abs_xi3_after_settle"]), \
        s["max_rot_error_after_settle_deg"], s["max_redundancy_error_after_settle"]
    print(f"panda, reference per path point, after 0.5 s: max|xi1|, max|xi3| = {xi[0]:.3g}, {xi[1]:.3g} m, rotation "
          f"error {rot:.3g} deg, extra output {red:.3g} rad")
    assert max(xi) <= 1e-6 and rot <= 0.01 and red <= 1e-4
    assert all(near(v, m) for v, m in zip((*xi, rot, red), PROFILE_RUN)), (xi, rot, red)


def test_a_constant_reference_per_path_point_is_the_constant_reference(panda, free_space_runs):
    """The reference table switched on with one value at every point (its spline: that constant, no
    rate) runs the free-space experiment as the constant reference does (the switch off): tau to 1e-12."""
    n0 = float(panda.nominal_q[redundancy_index(panda)])
    const, _ = free_space_run(panda, free_space_runs)
    table, _ = free_space_run(panda, free_space_runs, {"redundancy": {"reference": [n0] * 11}})
    assert len(table["t"]) == len(const["t"]) == 5500
    assert np.max(np.abs(table["tau"] - const["tau"])) <= 1e-12 * np.max(np.abs(const["tau"]))
    assert np.all(table["redundancy_ref"] == n0)


def test_bad_references_per_path_point_are_one_line(panda):
    from pfcgen.runtime import redundancy
    from pfcgen.runtime.controller import Controller
    from pfcgen.runtime.errors import ConfigError
    from pfcgen.runtime.sim.arm import arm_free_space_path
    from pfcgen.runtime.sim.simulation import Simulation

    path = arm_free_space_path(panda)
    make = lambda values: Controller(panda, path, check_workspace=False, redundancy_ref=values)
    with pytest.raises(ControllerError, match=r"^redundancy_ref: 3 values for a path of 11 points: one value per "
                                              r"path point$"):
        make([0.0, 0.1, 0.2])
    with pytest.raises(ControllerError, match=r"^redundancy_ref: the values must be finite numbers$"):
        make([0.0] * 10 + [float("nan")])
    with pytest.raises(ControllerError, match=r"^redundancy_ref reaches 3 rad at theta = .* outside the limits of "
                                              r"joint panda_joint3 \[-2\.8973, 2\.8973\] rad$"):
        make([0.0] * 10 + [3.0])
    # every point within the limits, the spline between two of them not
    with pytest.raises(ControllerError, match=r"^redundancy_ref reaches [\d.]+ rad at theta = .*\(its spline between "
                                              r"the points\), outside the limits of joint panda_joint3"):
        make([0.0] * 5 + [2.85] * 6)
    ctrl = make([0.0] * 11)
    with pytest.raises(ControllerError, match=r"^a path change with a redundancy reference per path point"):
        ctrl.set_path(path)
    without = type("Layout", (), {"entries": {k: v for k, v in ctrl.layout.entries.items() if k != redundancy.TABLE}})
    with pytest.raises(ControllerError, match=r"^redundancy_ref: one value per path point needs the reference table "
                                              r"this library was generated without: run `pfcgen generate`"):
        redundancy.set_profile(ctrl.p_ctrl.copy(), without, path, [0.0] * 11, panda.lib.meta)
    from pfcgen.runtime.oracles.arm import NumpyArmStep

    with pytest.raises(NotImplementedError, match=r"^panda: the numpy oracle's extra output follows the constant "
                                                  r"redundancy_ref, not a reference per path point$"):
        NumpyArmStep(path, ctrl.p_ctrl, panda.p, "panda")
    with pytest.raises(ConfigError, match=r"^\[redundancy\] reference has 2 values, the path has 11 points"):
        Simulation({"redundancy": {"reference": [0.0, 0.1]}}, "free-space", progress=False, robot="panda")
    from pfcgen.runtime.sim.arm import free_space_poses

    pts, quats = free_space_poses(panda)
    swap = {"at": 2.5, "mode": "swap", "points": (np.array(pts) + 0.001).tolist(), "orientations": quats}
    with pytest.raises(ConfigError, match=r"^\[redundancy\] reference per path point and \[\[path\.changes\]\]"):
        Simulation({"redundancy": {"reference": [0.0] * 11}, "path": {"changes": [swap]}}, "free-space",
                   progress=False, robot="panda")
    with pytest.raises(ConfigError, match=r"\[redundancy\] reference = \[0\.0, 'a'\] must be a finite number, or a "
                                          r"list of finite numbers"):
        Simulation({"redundancy": {"reference": [0.0, "a"]}}, "free-space", progress=False, robot="panda")


# -- arm-angle: the swivel angle of an S-R-S arm (CasADi level) ----------------------------------

MDH_ALPHA = (0.0, np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2)  # an iiwa-like S-R-S arm
MDH_D = (0.0, 0.0, 0.42, 0.0, 0.4, 0.0, 0.0)


def _srs_urdf(tmp_path):
    """A 7-joint S-R-S arm from a modified DH table (a = 0): joint i's origin (0, -d_i sin alpha_{i-1},
    d_i cos alpha_{i-1}), rpy (alpha_{i-1}, 0, 0), axis z; light links, a flange 0.1 m beyond joint 7."""
    inertial = ('<inertial><origin xyz="0 0.01 0.02"/><mass value="2"/><inertia ixx="0.02" iyy="0.03" izz="0.01" '
                'ixy="0" ixz="0" iyz="0"/></inertial>')
    links = "".join(f'<link name="l{i}">{inertial if i else ""}</link>' for i in range(8)) + '<link name="flange"/>'
    joints = "".join(
        f'<joint name="j{i + 1}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0 {-d * np.sin(a):.17g} {d * np.cos(a):.17g}" rpy="{a:.17g} 0 0"/><axis xyz="0 0 1"/>'
        f'<limit lower="-2.9" upper="2.9" effort="100" velocity="2"/></joint>' for i, (a, d) in enumerate(zip(MDH_ALPHA, MDH_D)))
    joints += '<joint name="tool" type="fixed"><parent link="l7"/><child link="flange"/><origin xyz="0 0 0.1"/></joint>'
    path = tmp_path / "srs.urdf"
    path.write_text(f'<robot name="srs">{links}{joints}</robot>')
    return str(path)


def _swivel(S, E, W, r):
    u = (W - S) / np.linalg.norm(W - S)
    e, r_p = (E - S) - (E - S) @ u * u, r - r @ u * u
    return np.arctan2(u @ np.cross(r_p, e), r_p @ e)


def test_arm_angle_is_the_swivel_angle_and_its_rows_are_its_derivatives(tmp_path):
    """h_n of arm-angle:0,1,0 against numpy's swivel angle of Pinocchio's joint origins (S: joints
    1, 2; E: joints 3, 4; W: joints 5, 6, 7), and its rows of J_hat dq and J_hat-dot dq against
    central differences of h_n along q + dq t."""
    urdf = _srs_urdf(tmp_path)
    arm = arm_model(urdf, "flange", redundancy="arm-angle:0,1,0")
    m = arm.model
    f = function("swivel", [m.q, m.dq], [m.h_n, ca.jacobian(m.h_n, m.q) @ m.dq, m.time_derivative(ca.jacobian(m.h_n, m.q) @ m.dq)])
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, dq = rng.uniform(-2.0, 2.0, 7), rng.uniform(-1.0, 1.0, 7)
        pin.forwardKinematics(model, data, q)
        S, E, W = (data.oMi[i].translation for i in (1, 4, 6))
        psi, dpsi, ddpsi = (float(v) for v in f(q, dq))
        assert abs(psi - _swivel(S, E, W, np.array([0.0, 1.0, 0.0]))) < 1e-12
        g = lambda t: float(f(q + dq * t, dq)[0])
        h = 1e-4
        assert abs(dpsi - (g(h) - g(-h)) / (2 * h)) < 1e-6
        assert abs(ddpsi - (g(h) - 2 * g(0.0) + g(-h)) / h ** 2) < 1e-4
    J_hat = ca.Function("J_hat", [m.q], [ca.vertcat(m.resolve(m.J), ca.jacobian(m.h_n, m.q))])
    assert np.linalg.matrix_rank(np.array(J_hat(arm.nominal_q))) == 7


def test_arm_angle_needs_an_srs_arm_and_a_reference_vector(tmp_path):
    with pytest.raises(RobotError, match=r"the arm is not S-R-S .* miss by .* m; use joint:NAME$"):
        get_robot(_panda_urdf(), tool="panda_hand_tcp", redundancy="arm-angle")
    with pytest.raises(RobotError, match=r"the reference vector must be three finite numbers X,Y,Z, not all zero$"):
        get_robot(_srs_urdf(tmp_path), tool="flange", redundancy="arm-angle:0,0")


def test_a_seven_joint_arms_fmu_variables_are_unique(panda):
    """The Panda's controller FMU: its constant reference (p_ctrl redundancy_ref) and the reference
    the step used (diag redundancy_ref) are two variables, the parameter as control.redundancy_ref."""
    from pfcgen.runtime.tools import fmu

    for fmi in (2, 3):
        names = [v.name for v in fmu.variables("controller", fmi, fmu.export_inputs(robot="panda"))]
        assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
        assert {"redundancy_ref", "control.redundancy_ref"} <= set(names) or fmi == 2 and \
            {"redundancy_ref", "control.redundancy_ref"} <= {n.split("[")[0] for n in names}


# -- the 7-joint step in the other targets: an embedded folder, the FMUs -----------------------------

@pytest.fixture(scope="module")
def panda_folder(panda, tmp_path_factory):
    """`pfcgen embed --robot panda` built for the host (gcc -O2 -Werror -pedantic), and its log of
    the free-space experiment (`pfc_loop --fast`)."""
    from test_embed import make, need

    from pfcgen.runtime.tools import embed

    need("gcc", "make")
    folder = tmp_path_factory.mktemp("embed_panda")
    embed.embed(folder, "free-space", verbose=False, robot="panda")
    make(folder, "pfc_loop", CC="gcc")
    r = subprocess.run([str(folder / "pfc_loop"), "--fast", "-o", "log.csv"], cwd=folder, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return folder, embed.read_log(folder / "log.csv")


def test_embedded_folder_runs_the_free_space_experiment_as_simulate(panda, panda_folder, free_space_runs):
    """The Panda's embedded folder (no malloc, the run's data as literals) runs the free-space
    experiment as `pfcgen simulate` does, every log column to 1e-12 (as the DELTA's and the UR5's)."""
    from test_embed import close

    from pfcgen.runtime.tools import embed

    _, host = panda_folder
    log, _ = free_space_run(panda, free_space_runs)
    assert len(host["t"]) == len(log["t"]) == 5500 and "q6" in host and "q7" not in host
    assert close(host, embed.python_log_columns(log), 1e-12)


@pytest.mark.long
def test_embedded_folder_on_aarch64_and_the_cortex_m7(panda, panda_folder):
    """The same folder cross-built: aarch64 under qemu equals x86-64 (1e-12 over the run), the
    Cortex-M7 build has no warning, its first 100 steps under QEMU equal the host's (1e-11), and
    `make count-m7` counts one 7-joint step (more instructions than its SX operations, status 0)."""
    from test_embed import close, make, need

    from pfcgen.runtime.tools import embed

    folder, host = panda_folder
    need("aarch64-linux-gnu-gcc", "qemu-aarch64-static", "arm-none-eabi-gcc", "qemu-system-arm")
    make(folder, "run-aarch64", timeout=900)
    assert close(embed.read_log(folder / "log_aarch64.csv"), host, 1e-12)
    r = make(folder, "m7", timeout=900)
    assert "warning" not in (r.stdout + r.stderr).lower(), r.stderr
    make(folder, "run-m7", timeout=600)
    m7 = embed.read_log(folder / "log_m7.txt")
    # newlib's libm on the M7 against glibc's on the host: measured 2.5e-12 (relative, tau's first
    # 100 steps; aarch64 with glibc: 0.0)
    assert len(m7["t"]) == 100 and close(m7, host, 1e-11)
    make(folder, "count-m7", timeout=900)
    counts = embed.m7_instructions(folder)
    print(f"panda on the Cortex-M7: {counts['pfc_step_instructions']} instructions per pfc_step")
    assert counts["pfc_step_instructions"] > panda.lib.meta["functions"]["pfc_step"]["sx_ops"], counts
    assert "status 0" in (folder / "count_m7.txt").read_text()


def suite_module(name, monkeypatch):
    """Another test module of the suite, imported with the suite's generated robots (not this
    module's folder): its helpers, where its import reads the generated robots."""
    with monkeypatch.context() as m:
        if GENERATED is None:
            m.delenv("PFCGEN_GENERATED", raising=False)
        else:
            m.setenv("PFCGEN_GENERATED", GENERATED)
        return pytest.importorskip(name)


def test_fmus_in_closed_loop_reproduce_simulate(panda, free_space_runs, tmp_path, monkeypatch):
    """`pfcgen fmu --robot panda` (FMI 2.0, controller and plant) stepped by FMPy in closed loop:
    q, tau and eta1 of the free-space experiment as `pfcgen simulate` (to 1e-9, as the UR5's)."""
    test_fmu = suite_module("test_fmu", monkeypatch)  # it reads the default robot's sizes on import
    TOL, Instance, agreement, closed_loop = test_fmu.TOL, test_fmu.Instance, test_fmu.agreement, test_fmu.closed_loop

    from pfcgen.runtime.tools import fmu

    paths = {kind: tmp_path / f"{kind}.fmu" for kind in ("controller", "plant")}
    for kind, path in paths.items():
        fmu.export_fmu(path, 2, kind == "plant", "free-space", robot="panda")
    log, _ = free_space_run(panda, free_space_runs)
    ctrl, plant = Instance(paths["controller"], name="ctrl"), Instance(paths["plant"], name="plant")
    Q, T, E = closed_loop(ctrl, plant, len(log["t"]))
    assert ctrl.get_int("status") & panda.lib.meta["fault_mask"] == 0
    ctrl.close()
    plant.close()
    assert Q.shape == (5500, 7) and agreement(log, Q, T, E) <= TOL


# docs/benchmarks.md's and the README's SX operation counts of the step (free space, compliance)
SX_OPS = {"panda": (8405, 8521), "iiwa14": (8158, 8274)}


def test_the_steps_sx_operation_counts_are_the_docs(arm7):
    info = arm7.lib.meta["functions"]["pfc_step"]
    assert (info["sx_ops"], info["sx_ops_compliance"]) == SX_OPS[arm7.name]


@pytest.mark.long
def test_the_step_under_sanitizers(arm7):
    """`python -m pfcgen.runtime.tools.harness fuzz --robot NAME` (ASan + UBSan, random NaN / Inf /
    huge / tiny inputs and disturbed path tables) on a 7-joint arm: no sanitizer report, every
    output finite, every status bit reached (but FK_NO_SOLUTION: a serial arm's FK exists everywhere)."""
    from pfcgen.runtime.tools.harness import fuzz, fuzz_passed

    r = fuzz(calls=10_000, seed=7, verbose=False, robot=arm7.name)
    assert r["returncode"] == 0, r["stderr"][-2000:]
    assert "runtime error" not in r["stderr"] and "AddressSanitizer" not in r["stderr"]
    assert r["calls"] == 10_000 and r["bad"] == 0 and fuzz_passed(r) and 0 < r["faults"] < 10_000
    assert r["quat_fuzzed"] > 0 and r["tables_fuzzed"] > 0 and r["info_nonfinite"] > 0
    for name, v in arm7.lib.meta["status_bits"].items():
        assert name == "FK_NO_SOLUTION" or r.get(f"bit{v['bit']}", 0) > 0, name


@pytest.mark.long
def test_the_arm_angle_closes_the_loop(redundant_dir):
    """The iiwa 14 generated with `--redundancy arm-angle` (the elbow's swivel angle about the
    shoulder-wrist line as y_n, from the world x axis): its free-space experiment, started 0.3 rad
    of the swivel angle off, settles as the joint-3 arm's (measured 0.45 um, 0.0007 deg, 3.3e-7 rad);
    on the plate the face aligns as on the UR5."""
    from pfcgen.runtime.sim.simulation import Simulation
    from pfcgen.runtime.sim.summary import summary

    arm = built_robot(redundant_dir, "iiwa14_swivel", "iiwa14", "arm-angle")
    assert arm.lib.meta["redundancy"]["kind"] == "arm-angle"
    log = Simulation({}, "free-space", progress=False, robot=arm.name).run()
    s = summary(log)
    assert not log["stopped"] and abs(s["initial_redundancy_error"] - 0.3) < 1e-9
    assert max(s["max_abs_xi1_after_settle"], s["max_abs_xi3_after_settle"]) <= 1e-6
    assert s["max_rot_error_after_settle_deg"] <= 0.01 and s["max_redundancy_error_after_settle"] <= 1e-4
    y_n = np.array([arm.redundancy(q) for q in log["q"][::500]])
    assert np.max(np.abs(y_n - log["redundancy"][::500])) < 1e-12  # the log's y_n is the swivel angle of q
    plate = summary(Simulation({}, "compliance", progress=False, robot=arm.name).run())
    assert near(plate["final_contact_force"], 3.32, 1.2) and near(plate["final_face_misalignment_deg"], 0.294, 1.5)


@pytest.mark.parametrize("mode", [0.0, 1.0])
def test_generated_step_equals_the_numpy_step(arm7, mode, monkeypatch):
    """The whole generated step against the independent numpy step (runtime/oracles/arm.py with
    Pinocchio's M, h, FK, J, J-dot dq; the extra output y_n = q_k's row of (49) by hand) at random
    states near the free-space path, a payload on, the extra output's integrator set: tau, the
    next state and the diagnostics (the extra output's too) as for the UR5 (measured tau to 6e-12)."""
    ref_tests = suite_module("test_numpy_reference", monkeypatch)
    ArmFamily, assert_same, both_steps, controls, random_case = (getattr(ref_tests, n) for n in (
        "ArmFamily", "assert_same", "both_steps", "controls", "random_case"))
    family, X = ArmFamily(), Layout("x", arm7.lib)
    path = family.path(arm7)
    samples = family.samples(arm7, path)
    rng = np.random.default_rng(5)
    p = controls(arm7, family, mode)
    for _ in range(10):
        q, dq, f, x, ref = random_case(arm7, family, path, samples, rng)
        x[X.slice("z_n")] = rng.uniform(-1e-4, 1e-4, 1)
        generated, oracle = both_steps(arm7, family, path, p, (q, dq, f, x, ref))
        assert_same(arm7, generated, oracle, family.diag + ("redundancy", "dredundancy", "redundancy_ref", "v_n"))
