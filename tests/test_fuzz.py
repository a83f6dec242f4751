"""Fuzz: the Python API with hypothesis (random valid and invalid paths and states), and a short
run of the C fuzz harness (random NaN / Inf / huge / tiny inputs into pfc_step under ASan and
UBSan; the long run is `make fuzz`), for every generated robot."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfcgen.runtime.controller import Controller
from pfcgen.runtime.library import fault_mask
from pfcgen.runtime.errors import PfcgenError
from pfcgen.runtime.path import Path

finite = st.floats(-0.3, 0.3, allow_nan=False)
anything = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, 1e-300, 1e300, -1e300]))

# Each property test below has two branches, the input refused with a clear error and the input
# accepted and checked; a test whose examples all fall into one branch tests half of what it says.
# So each counts its examples per branch and asserts a minimum of both. The examples are drawn
# derandomized (hypothesis's fixed seed for the test: 35 accepted, 165 refused); drawn at random,
# 40 runs of 200 examples gave 22 - 62 accepted, and one CI run 16, below the minimum.
FROM_POINTS_EXAMPLES = 200
FROM_POINTS_MIN = 20  # per branch


def test_from_points_raises_a_clear_error_or_gives_a_regular_path():
    seen = {"refused": 0, "accepted": 0}

    # points of any floats (NaN, Inf, huge, tiny: almost always refused) or of coordinates within
    # 0.3 m (mostly a valid path, sometimes too few, repeated or cusped points)
    @settings(max_examples=FROM_POINTS_EXAMPLES, deadline=None, derandomize=True)
    @given(st.one_of(st.lists(st.tuples(anything, anything, anything), min_size=0, max_size=12),
                     st.lists(st.tuples(finite, finite, finite), min_size=0, max_size=12)), st.booleans())
    def check(points, closed):
        try:
            path = Path.from_points(points, closed)
        except PfcgenError as exc:
            assert str(exc) and "\n" not in str(exc)
            seen["refused"] += 1
            return
        # accepted: finite, interpolating, regular
        speed = np.linalg.norm(path.evaluate(np.linspace(path.theta_0, path.theta_end, 200), 1), axis=1)
        assert np.all(np.isfinite(path.coeffs)) and np.min(speed) > 0
        for th, p in zip(path.point_theta, path.points):
            assert np.max(np.abs(path.evaluate(th) - p)) <= 1e-9 * max(1.0, np.max(np.abs(path.points)))
        seen["accepted"] += 1

    check()
    assert seen["accepted"] >= FROM_POINTS_MIN and seen["refused"] >= FROM_POINTS_MIN, seen


@st.composite
def wavy_points(draw):
    n = draw(st.integers(3, 14))
    a = np.linspace(0, 2 * np.pi * draw(st.floats(0.3, 1.0)), n)
    r = draw(st.floats(0.03, 0.1))
    noise = np.array(draw(st.lists(st.tuples(*[st.floats(-0.004, 0.004)] * 3), min_size=n, max_size=n)))
    pts = np.stack([r * np.cos(a), r * np.sin(a), 0.14 + 0.02 * np.sin(a)], 1) + noise
    return pts


def wavy_path(robot, pts, turn):
    """The DELTA: a path of the points. An arm: the points moved to its nominal tool position
    (about z = 0) with the nominal tool rotation turned by up to `turn` rad about the tool's
    z axis and tilted by half that about its x axis along the path; q in the middle by IK."""
    if not robot.lib.m_r:
        path = Path.from_points(pts)
        return path, robot.ik(path.evaluate(0.5 * (path.theta_0 + path.theta_end)))
    from scipy.spatial.transform import Rotation

    y0, R0 = robot.pose(robot.nominal_q)
    s = np.linspace(0.0, 1.0, len(pts))
    quats = [(Rotation.from_matrix(R0) * Rotation.from_rotvec([0.5 * turn * si, 0.0, turn * si])).as_quat()
             for si in s]
    path = Path.from_poses(pts - [0.0, 0.0, 0.14] + y0, quats)
    th = 0.5 * (path.theta_0 + path.theta_end)
    return path, robot.ik(path.evaluate(th), path.orientation(th))


CONTROLLER_EXAMPLES = 40
CONTROLLER_MIN_ACCEPTED = 20  # measured 35 - 40 of 40 accepted (ur5: a path out of reach is refused), 17 - 37 faulted


def test_controller_output_is_finite_for_any_state(robot):
    """Valid paths, a valid reset, then measurements with random (also non-finite) entries: the
    output is finite, bounded by tau_max, and any non-finite measurement raises a fault bit."""
    m, nf = robot.lib.m, robot.lib.f_size
    seen = {"refused": 0, "accepted": 0, "faulted": 0}

    @settings(max_examples=CONTROLLER_EXAMPLES, deadline=None)
    @given(wavy_points(), st.lists(st.tuples(anything, anything, anything), min_size=6, max_size=6),
           st.integers(0, 2), st.floats(-1.5, 1.5))
    def check(pts, junk, which, turn):
        try:
            path, q = wavy_path(robot, pts, turn)
            # the arm's workspace check is IK along 200 poses (slow); its IK above is the check here
            ctrl = Controller(robot, path, check_workspace=not robot.lib.m_r)
        except PfcgenError as exc:
            assert "\n" not in str(exc)
            seen["refused"] += 1
            return
        ctrl.reset(q)
        meas = [q.copy(), np.zeros(m), np.zeros(nf)]
        flat = np.array(junk, dtype=float).ravel()
        meas[which] = flat[: meas[which].size]
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tau = ctrl.step(*meas)
        tau_max = ctrl.p_ctrl[ctrl.layout.slice("tau_max")]
        assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= tau_max)
        assert np.all(np.isfinite(ctrl.state)) and np.all(np.isfinite(ctrl.diag))
        if not np.all(np.isfinite(meas[which])) or np.max(np.abs(meas[which])) > 1e150:
            assert ctrl.status & fault_mask(robot.lib)
            seen["faulted"] += 1
        seen["accepted"] += 1

    check()
    # most examples reach the step (a valid path and reset), and some of those feed it non-finite
    # or huge measurements that must fault
    assert seen["accepted"] >= CONTROLLER_MIN_ACCEPTED and seen["faulted"] >= 5, seen


@pytest.mark.slow  # builds a harness under ASan/UBSan or runs a soak: 2-10 min here
def test_generated_step_under_sanitizers_short(robot):
    from pfcgen.runtime.tools.harness import fuzz, fuzz_passed

    r = fuzz(calls=10_000, seed=7, verbose=False, robot=robot.name)
    assert r["returncode"] == 0, r["stderr"][-2000:]
    assert "runtime error" not in r["stderr"] and "AddressSanitizer" not in r["stderr"]
    assert r["robot"] == robot.name and r["calls"] == 10_000 and r["bad"] == 0 and fuzz_passed(r)
    assert 0 < r["faults"] < 10_000  # both clean and faulty calls were made
    # README (`make fuzz`, 1e6 calls, the path tables disturbed too): delta 838,169 faults (83.8 %),
    # ur5 892,051 (89.2 %) with the orientation table disturbed in 125,495 calls (12.5 %). The share
    # is the harness's input distribution's; these 1e4 calls (seed 7) measured 83.7 % / 89.1 % and
    # 12.5 %: within 5 points
    share = {"delta": 0.838, "ur5": 0.892}.get(robot.name)
    if share is not None:
        assert abs(r["faults"] / r["calls"] - share) < 0.05, r["faults"]
    assert abs(r["tables_fuzzed"] / r["calls"] - 0.125) < 0.03 and r["info_nonfinite"] > 0, r  # the path tables too
    if robot.lib.m_r:
        assert r["quat_fuzzed"] > 0  # the orientation table was disturbed too
        if robot.name == "ur5":
            assert abs(r["quat_fuzzed"] / r["calls"] - 0.125) < 0.03, r["quat_fuzzed"]
    # every status bit occurred, except FK_NO_SOLUTION on a serial arm (its FK exists everywhere)
    bits = [b for n, b in ((n, v["bit"]) for n, v in robot.lib.meta["status_bits"].items())
            if not (n == "FK_NO_SOLUTION" and robot.lib.family == "urdf_arm")]
    for bit in bits:
        assert r.get(f"bit{bit}", 0) > 0, bit


SOAK_SHORT = {  # measured with soak(steps=4000), see below; another robot: the bounds before they were measured
    "delta": {"orth": 3.33e-16, "drift": 1.95e-14, "xi": 9.05e-6, "e_eta": 1.02e-5},
    "ur5": {"orth": 3.33e-16, "drift": 1.9e-14, "xi": 7.58e-8, "e_eta": 3.62e-7, "rot": 7.3e-6},
}
SOAK_LOOSE = {"orth": 1e-14 / 3, "drift": 1e-10 / 3, "xi": 1e-4 / 2, "e_eta": 1e-4 / 2, "rot": 1e-3 / 2}


@pytest.mark.slow  # builds a harness under ASan/UBSan or runs a soak: 2-10 min here
def test_closed_loop_soak_short(robot):
    """A few seconds of `make soak` (`python -m pfcgen.runtime.tools.harness soak --robot NAME`): the
    closed loop in C with the generated plant around a closed path (an arm's: a pose circle
    along which the tool turns once about its axis). No fault, the frame orthonormal to
    rounding, eta1 on the exact arc length, the errors settled after 1 s."""
    from pfcgen.runtime.tools.harness import soak

    r = soak(steps=4000, verbose=False, robot=robot.name)
    assert r["returncode"] == 0 and r["first_fault"] == -1, r
    # an arm saturates in its pull-in only; its tool's turn per lap winds the last joint, which reaches
    # its URDF limit (JOINT_LIMIT, a warning) after about one lap: past these 4 s
    assert int(r["status_after_settle"]) & ~(1 << 12) == 0, r
    assert r["robot"] == robot.name and r["steps"] == 4000
    # measured over these 4000 steps (README's `make soak` numbers are of 1e7 steps: frame error
    # 5.6e-16 at most, eta1 drift 7.1e-10 m, max |xi| after 1 s 1.1e-5 m): the frame orthonormal to
    # a few ulp (3.3e-16, both robots), eta1 on the exact arc length to rounding (1.9e-14 m, both),
    # the errors after 1 s (delta: xi 9.1e-6 m, e_eta 1.0e-5 m; ur5: 7.6e-8 m, 3.6e-7 m, rotation
    # 7.3e-6 rad): bounds 3x, 3x, 2x
    want = SOAK_SHORT.get(robot.name, SOAK_LOOSE)
    assert r["orth_err_max"] < 3 * want["orth"] and abs(r["eta1_drift_max"]) < 3 * want["drift"], r
    assert r["max_abs_xi_after_settle"] < 2 * want["xi"] and r["max_abs_e_eta_after_settle"] < 2 * want["e_eta"], r
    if robot.lib.m_r:
        assert r["max_rot_error_after_settle"] < 2 * want["rot"], r  # rad


@pytest.mark.long  # an ASan/UBSan build of its own: `make test-long`
@pytest.mark.parametrize("step", ("pfc_step_vo_dc",))
def test_observer_step_under_sanitizers_short(step):
    """The velocity observer with the predictor around pfc_step (pfc_step_vo_dc): its state's
    extra entries fuzzed with the rest; every output finite, no sanitizer report."""
    from pfcgen.runtime.library import generated_robots
    from pfcgen.runtime.tools.harness import fuzz, fuzz_passed

    if "delta" not in generated_robots():
        pytest.skip("delta not generated")
    r = fuzz(calls=10_000, seed=7, verbose=False, robot="delta", step=step)
    assert r["returncode"] == 0, r["stderr"][-2000:]
    assert r["calls"] == 10_000 and r["bad"] == 0 and fuzz_passed(r) and 0 < r["faults"] < 10_000
