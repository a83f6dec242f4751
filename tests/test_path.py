"""Quartic C^3 spline (47): interpolation, continuity at every knot, table, errors."""
from __future__ import annotations

import numpy as np
import pytest

from pfcgen.codegen.layout import PATH_INFO
from pfcgen.runtime.library import CFunction, generated_robots, meta
from pfcgen.runtime.path import Path
from pfcgen.runtime.errors import PathError
from pfcgen.runtime.sim.delta import COMPLEX_PATH


def _segment_poly(path, s, t, k):
    """k-th derivative of segment s's own polynomial at local coordinate t (no lookup)."""
    c = path.coeffs[s]
    out = np.zeros(3)
    for j in range(k, 5):
        out += np.prod(range(j - k + 1, j + 1)) * t ** (j - k) * c[:, j]
    return out


@pytest.mark.parametrize("closed", [False, True])
def test_interpolates_points_and_is_c3_at_every_knot(closed):
    a = np.linspace(0, 2 * np.pi, 9, endpoint=False)
    pts = np.stack([0.1 * np.cos(a), 0.08 * np.sin(a), 0.14 + 0.02 * np.cos(3 * a)], axis=1)
    p = Path.from_points(pts if closed else pts[:7], closed=closed)
    n = p.n_seg
    for s in range(n):  # every taught point is interpolated, by its own segment's polynomial
        t = p.point_theta[s] - p.knots[s]
        assert np.allclose(_segment_poly(p, s, t, 0), p.points[s], rtol=0, atol=1e-14)  # points ~0.1 m
        if not closed:
            h = p.knots[s + 1] - p.knots[s]
            assert np.allclose(_segment_poly(p, s, h, 0), p.points[s + 1], rtol=0, atol=1e-13)
    joints = range(n) if closed else range(n - 1)
    for s in joints:
        h = p.knots[s + 1] - p.knots[s]
        for k in range(4):  # C^0..C^3
            left = _segment_poly(p, s, h, k)
            right = _segment_poly(p, (s + 1) % n, 0.0, k)
            scale = max(1.0, np.max(np.abs(left)))
            assert np.max(np.abs(left - right)) < 1e-9 * scale, f"derivative {k} jumps at knot {s + 1}"
        # the fourth derivative is not continuous in general: the spline is exactly C^3
    if not closed:
        assert np.allclose(p.evaluate(p.theta_0, 2), 0, rtol=0, atol=1e-12)
        assert np.allclose(p.evaluate(p.theta_end, 2), 0, rtol=0, atol=1e-10)


@pytest.mark.parametrize("n", [4, 8, 9, 12, 16, 17])
def test_closed_spline_is_accurate_for_even_and_odd_point_counts(n):
    """Regression: with knots at the taught points an even count makes the periodic quartic
    system (nearly) singular (15 % radius error on an 8-point circle); midpoint knots do not."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    p = Path.from_points(np.stack([0.05 * np.cos(a), 0.05 * np.sin(a), 0.1 + 0 * a], axis=1), closed=True)
    _, s = p.sample(4000)
    err = np.max(np.abs(np.hypot(s[:, 0], s[:, 1]) - 0.05)) / 0.05
    bound = {4: 1e-2, 8: 2e-4, 9: 1e-4, 12: 2e-5, 16: 5e-6, 17: 5e-6}[n]  # measured: 7.6e-3 ... 1.2e-6
    assert err < bound


def test_generated_path_eval_matches_numpy(complex_path, rng):
    f = CFunction("path_eval")
    t = complex_path.table()
    for th in rng.uniform(complex_path.theta_0, complex_path.theta_end, 50):
        outs = f.evaluate(th, t["path_knots"], t["path_coeffs"], t["path_info"])
        for k in range(4):
            assert np.allclose(outs[k], complex_path.evaluate(th, k), rtol=1e-12, atol=1e-12)


@pytest.mark.skipif("ur5" not in generated_robots(), reason="needs the generated ur5 (`make build`)")
def test_fractional_segment_count_counts_its_integer_part():
    """path_info's n_seg is a runtime input of the generated C: a fractional one (2.5 on a path of
    four segments) gives the generated path_eval of the UR5 (position and orientation, each read
    from its own table) the same outputs as its integer part, also at theta on the segments past
    it (clamped to the last counted one), where the orientation's block once came from half a
    segment further on."""
    from scipy.spatial.transform import Rotation

    s = np.linspace(0.0, 1.0, 5)
    pts = np.stack([0.4 + 0.1 * s, 0.05 * np.sin(3 * s), 0.3 + 0.05 * s ** 2], axis=1)
    path = Path.from_poses(pts, Rotation.from_euler("ZY", np.stack([40 * s, 20 * s], axis=1), degrees=True).as_quat())
    assert path.n_seg == 4
    f = CFunction("path_eval", "ur5")
    t = path.table()
    n_seg = PATH_INFO.index("n_seg")
    whole, half = t["path_info"].copy(), t["path_info"].copy()
    whole[n_seg], half[n_seg] = 2.0, 2.5
    for th in np.linspace(path.theta_0, path.theta_end, 9):
        a = f.evaluate(th, t["path_knots"], t["path_coeffs"], whole, t["path_quat"])
        b = f.evaluate(th, t["path_knots"], t["path_coeffs"], half, t["path_quat"])
        assert all(np.array_equal(x, y) for x, y in zip(a, b)), th  # the same C, the same segment
    full = f.evaluate(path.theta_end, t["path_knots"], t["path_coeffs"], t["path_info"], t["path_quat"])
    assert not np.allclose(full[0], a[0])  # theta_end lies past the second segment: clamped there


def test_arc_length_table_against_dense_quadrature(complex_path):
    th = np.linspace(complex_path.theta_0, complex_path.theta_end, 200001)
    speed = np.linalg.norm(complex_path.evaluate(th, 1), axis=1)
    dense = np.sum((speed[1:] + speed[:-1]) / 2 * np.diff(th))
    assert abs(complex_path.length - dense) < 1e-9


@pytest.mark.parametrize("points, closed, message", [
    ([[0, 0, 0.1], [0.01, 0, 0.1]], False, "at least 3"),
    ([[0, 0, 0.1], [0.05, 0, 0.1], [0.05, 0, 0.1], [0.1, 0.02, 0.1]], False, "points 1 and 2"),
    ([[0, 0, 0.1], [0.05, 0, 0.1], [0.05 + 1e-9, 0, 0.1], [0.1, 0.02, 0.1]], False, "nearly repeated"),
    ([[0, 0, 0.1], [0.05, float("nan"), 0.1], [0.1, 0.02, 0.1]], False, "point 1"),
    ([[0, 0, 0.1], [0.05, 0, 0.1], [0.1, 0.02, float("inf")]], False, "point 2"),
    ([[0, 0], [1, 1], [2, 2]], False, "shape"),
])
def test_bad_points_are_rejected_with_a_clear_error(points, closed, message):
    with pytest.raises(PathError, match=message):
        Path.from_points(points, closed=closed)


def test_cusp_is_rejected_as_not_regular():
    # going out and straight back: the interpolant must reverse direction, sigma' passes near zero
    pts = [[0, 0, 0.1], [0.05, 0, 0.1], [0.1, 0, 0.1], [0.05, 1e-4, 0.1], [0.0, 2e-4, 0.1]]
    with pytest.raises(PathError, match="not regular"):
        Path.from_points(pts)


def test_zero_derivative_is_rejected():
    p = Path.from_points(COMPLEX_PATH)
    coeffs = p.coeffs.copy()
    coeffs[2, :, 1] = 0.0  # sigma'(theta_2) = 0
    with pytest.raises(PathError, match="segment 2"):
        Path(p.knots, coeffs, False, p.points)


def test_too_many_segments_is_rejected():
    n = meta()["nseg_max"] + 2
    a = np.linspace(0, 4 * np.pi, n)
    pts = np.stack([0.1 * np.cos(a), 0.1 * np.sin(a), 0.1 + 0.01 * a], axis=1)
    with pytest.raises(PathError, match="compiled maximum"):
        Path.from_points(pts)


def test_table_layout(complex_path):
    t = complex_path.table()
    nmax = meta()["nseg_max"]
    assert t["path_knots"].shape == (nmax + 1,) and np.all(np.diff(t["path_knots"]) > 0)
    assert t["path_coeffs"].shape == (15 * nmax,)
    s, a, j = 3, 1, 2
    assert t["path_coeffs"][15 * s + 5 * a + j] == complex_path.coeffs[s, a, j]
    assert len(complex_path.points) == len(COMPLEX_PATH)


@pytest.mark.parametrize("closed", [False, True])
def test_theta_at_arc_length_is_the_interpolated_table_bit_for_bit(closed):
    """Path.theta_at_arc_length (the experiments' start parameter) equals np.interp on the whole
    4001-sample table of arc_length_at, though it evaluates only the bisection's samples."""
    from pfcgen.runtime.sim.delta import COMPLEX_PATH

    p = Path.from_points(COMPLEX_PATH, closed=closed)
    th = np.linspace(p.theta_0, p.theta_end, 4001)
    s = p.arc_length_at(th)
    etas = np.concatenate([np.random.default_rng(3).uniform(-0.01, s[-1] + 0.01, 500), s[:20], s[-3:], [0.0]])
    for eta in etas:
        assert p.theta_at_arc_length(eta) == float(np.interp(eta, s, th)), eta


def _gauss_arc(path, a, b, points):
    x, w = np.polynomial.legendre.leggauss(points)
    th = a + 0.5 * (b - a) * (x + 1)
    return 0.5 * (b - a) * np.sum(w * np.linalg.norm(path.evaluate(th, 1), axis=-1))


@pytest.mark.parametrize("which", ["complex_path", "notch_path", "closed_path"])
def test_short_arc_rule_is_exact_to_rounding_within_its_fraction(which, request, rng):
    """The step's increment of eta1 (38) takes ARC_SHORT_POINTS Gauss-Legendre points over an
    interval of at most ARC_SHORT_FRACTION of its segment's knot span: there, against 20 points,
    its relative error is at rounding level on the shipped paths (measured at most 2.4e-15;
    3 points would give 1.3e-11, 2 points 5.8e-8)."""
    from pfcgen.codegen.layout import ARC_SHORT_FRACTION, ARC_SHORT_POINTS

    path = request.getfixturevalue(which)
    worst = 0.0
    for _ in range(300):
        s = rng.integers(path.n_seg)
        k0, k1 = path.knots[s], path.knots[s + 1]
        a = k0 + rng.uniform(0, 1 - ARC_SHORT_FRACTION) * (k1 - k0)
        b = a + ARC_SHORT_FRACTION * (k1 - k0) * rng.choice([1.0, rng.uniform(0, 1)])
        ref = _gauss_arc(path, a, b, 20)
        worst = max(worst, abs(_gauss_arc(path, a, b, ARC_SHORT_POINTS) - ref) / ref)
    assert worst <= 1e-14


def test_generated_step_increments_eta1_by_the_arc_length(robot):
    """In closed loop every step's increment of eta1 equals the arc length between theta*_{k-1}
    and theta*_k (20-point Gauss-Legendre in numpy) to rounding: the generated short rule."""
    from pfcgen.runtime.sim.simulation import Simulation

    sim = Simulation({"simulation": {"duration": 0.4}}, "free-space", progress=False, robot=robot.name)
    log = sim.run()
    th, eta1 = np.asarray(log["theta"]), np.asarray(log["eta1"])
    for k in range(1, len(th)):
        ref = _gauss_arc(sim.path, th[k - 1], th[k], 20)
        assert abs((eta1[k] - eta1[k - 1]) - ref) <= 2 * np.spacing(abs(eta1[k])) + 1e-14 * abs(ref), k
