"""Fuzz: the Python API with hypothesis (random valid and invalid paths and states), and a short
run of the C fuzz harness (random NaN / Inf / huge / tiny inputs into pfc_step under ASan and
UBSan; the long run is `make fuzz`)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pfcgen.runtime.controller import Controller
from pfcgen.runtime.library import PfcgenError, fault_mask
from pfcgen.runtime.path import Path

finite = st.floats(-0.3, 0.3, allow_nan=False)
anything = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, 1e-300, 1e300, -1e300]))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(anything, anything, anything), min_size=0, max_size=12), st.booleans())
def test_from_points_raises_a_clear_error_or_gives_a_regular_path(points, closed):
    try:
        path = Path.from_points(points, closed)
    except PfcgenError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    # accepted: finite, interpolating, regular
    speed = np.linalg.norm(path.evaluate(np.linspace(path.theta_0, path.theta_end, 200), 1), axis=1)
    assert np.all(np.isfinite(path.coeffs)) and np.min(speed) > 0


@st.composite
def wavy_points(draw):
    n = draw(st.integers(3, 14))
    a = np.linspace(0, 2 * np.pi * draw(st.floats(0.3, 1.0)), n)
    r = draw(st.floats(0.03, 0.1))
    noise = np.array(draw(st.lists(st.tuples(*[st.floats(-0.004, 0.004)] * 3), min_size=n, max_size=n)))
    pts = np.stack([r * np.cos(a), r * np.sin(a), 0.14 + 0.02 * np.sin(a)], 1) + noise
    return pts


@pytest.fixture(scope="module")
def controllers(robot):
    return {}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(wavy_points(), st.lists(st.tuples(anything, anything, anything), min_size=3, max_size=3), st.integers(0, 2))
def test_controller_output_is_finite_for_any_state(robot, pts, junk, which):
    """Valid paths, a valid reset, then measurements with random (also non-finite) entries: the
    output is finite, bounded by tau_max, and any non-finite measurement raises a fault bit."""
    try:
        path = Path.from_points(pts)
        ctrl = Controller(robot, path)
    except PfcgenError as exc:
        assert "\n" not in str(exc)
        return
    q = robot.ik(path.evaluate(0.5 * (path.theta_0 + path.theta_end)))
    ctrl.reset(q)
    meas = [q.copy(), np.zeros(3), np.zeros(3)]
    meas[which] = np.array(junk[which], dtype=float)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tau = ctrl.step(*meas)
    assert np.all(np.isfinite(tau)) and np.max(np.abs(tau)) <= 400.0
    assert np.all(np.isfinite(ctrl.state)) and np.all(np.isfinite(ctrl.diag))
    if not np.all(np.isfinite(meas[which])) or np.max(np.abs(meas[which])) > 1e150:
        assert ctrl.status & fault_mask()


def test_generated_step_under_sanitizers_short():
    from pfcgen.runtime.harness import fuzz

    r = fuzz(calls=10_000, seed=7, verbose=False)
    assert r["returncode"] == 0, r["stderr"][-2000:]
    assert "runtime error" not in r["stderr"] and "AddressSanitizer" not in r["stderr"]
    assert r["calls"] == 10_000 and r["bad"] == 0
    assert 0 < r["faults"] < 10_000  # both clean and faulty calls were made
    for bit in range(10):  # every status bit occurred
        assert r.get(f"bit{bit}", 0) > 0, bit
