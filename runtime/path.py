"""Quartic C^3 spline interpolation of taught points (Sec. III-A, V-C, (47)), as runtime data.

The path parameter is the chord length of the taught points (theta in metres,
close to the arc length). Each segment is a quartic; the spline interpolates every
point and is C^3 everywhere. Open paths: the knots are the taught points, with
sigma'' = 0 at both ends and a continuous fourth derivative at the first interior
knot (not-a-knot). Closed paths: periodic C^3, the knots midway between the taught
points (well-posed for any number of points, see _solve_quartic_periodic). The table
written here is the generated code's path input.

Poses (Path.from_poses): the orientation sigma_R(theta) along the same parameter is the
same quartic C^3 spline fitted component-wise to the sign-aligned unit quaternion keys
[x, y, z, w] at the same knots, normalised where it is evaluated:
sigma_R(theta) = R(q_s(theta) / |q_s(theta)|). It is C^3 wherever |q_s| > 0 (checked:
min |q_s| > QUAT_NORM_MIN) and has no representation singularity (no Euler angles).
"""
from __future__ import annotations

import numpy as np

import functools

from .errors import PathError, PfcgenError
from .library import nseg_max as _nseg_max

NEARLY_REPEATED = 1e-4  # consecutive points closer than this times the median chord are rejected
REGULARITY_MIN = 1e-3  # min ||sigma'|| (chord-length parametrisation gives about 1)
MAX_COORDINATE = 1e6  # m: larger coordinates are rejected (overflow in the spline's powers)
MIN_RADIUS = 1e-3  # m: a smaller radius of curvature is a cusp or kink (feasible neighbourhood alpha < 1 below 1 mm)
_FACT = np.array([1.0, 1.0, 2.0, 6.0, 24.0])
UNIT_TOL = 1e-6  # | |q| - 1 | above this: a taught quaternion is rejected, not silently normalised
MAX_KEY_ANGLE = 120.0  # deg: larger rotations between consecutive taught poses are rejected
QUAT_NORM_MIN = 0.5  # min |q_s(theta)| of the fitted quaternion spline (1 at the keys)
SAME_POSE_ANGLE = 1e-6  # rad: a closed path's repeated last pose must repeat the first orientation


@functools.lru_cache(maxsize=None)
def _gauss(order):
    return np.polynomial.legendre.leggauss(order)


_NSEG = []


def nseg_max() -> int:
    """The compiled segment limit, read once (a stream of extensions asks for it each time)."""
    if not _NSEG:
        _NSEG.append(_nseg_max())
    return _NSEG[0]


def _falling(j, k):
    """j! / (j - k)!, the factor of the k-th derivative of t^j."""
    out = 1.0
    for i in range(k):
        out *= (j - i)
    return out


def _real_array(values, what: str) -> np.ndarray:
    """values as a float array, or a PathError naming `what` (complex numbers too: numpy would drop
    their imaginary parts with a warning only)."""
    try:
        A = np.asarray(values)
        if A.dtype.kind == "c":
            raise PathError(f"{what} must be real numbers, got complex ones")
        return np.asarray(A, dtype=float)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, PathError):
            raise
        raise PathError(f"{what} must be numbers: {exc}") from None


def _check_points(points, closed):
    P = _real_array(points, "path points")
    if P.ndim != 2 or P.shape[1] != 3:
        raise PathError(f"path points must have shape (N, 3), got {P.shape}")
    bad = np.argwhere(~np.isfinite(P))
    if bad.size:
        i, j = bad[0]
        raise PathError(f"path point {i} has a non-finite coordinate {'xyz'[j]} = {P[i, j]}")
    big = np.argwhere(np.abs(P) > MAX_COORDINATE)
    if big.size:  # the spline's powers of theta would overflow long before a robot cares
        i, j = big[0]
        raise PathError(f"path point {i} has coordinate {'xyz'[j]} = {P[i, j]:g} m beyond +-{MAX_COORDINATE:g} m")
    if closed and len(P) > 1 and np.linalg.norm(P[-1] - P[0]) <= 1e-12 * max(1.0, np.abs(P).max()):
        P = P[:-1]  # the first point given again as the last: drop it, the path closes itself
    need = 3
    if len(P) < need:
        raise PathError(f"a {'closed' if closed else 'open'} quartic spline needs at least {need} distinct points, got {len(P)}")
    ring = np.vstack([P, P[:1]]) if closed else P
    chords = np.linalg.norm(np.diff(ring, axis=0), axis=1)
    scale = np.median(chords)
    if scale <= 0:
        raise PathError("path points are all the same")
    for i, c in enumerate(chords):
        if c < NEARLY_REPEATED * scale:
            j = (i + 1) % len(P)
            raise PathError(f"path points {i} and {j} are repeated or nearly repeated (distance {c:.3g} m, "
                            f"median spacing {scale:.3g} m)")
    return P, chords


def _solve_quartic_open(P, h):
    """Open path: scaled coefficients b[s, j, column] with sigma_s = sum_j b_j ((theta - theta_s) / h_s)^j.
    P has one column per interpolated component (3 for positions, 4 for quaternions)."""
    n = len(h)  # segments
    N = 5 * n
    A = np.zeros((N, N))
    rhs = np.zeros((N, P.shape[1]))
    row = 0
    col = lambda s, j: 5 * s + j
    for s in range(n):  # interpolation at both ends of every segment
        A[row, col(s, 0)] = 1.0
        rhs[row] = P[s]
        row += 1
        A[row, col(s, 0):col(s, 0) + 5] = 1.0
        rhs[row] = P[s + 1]
        row += 1
    for s in range(n - 1):  # C^1, C^2, C^3 at the knot between segment s and s + 1
        t = s + 1
        for k in (1, 2, 3):
            for j in range(k, 5):
                A[row, col(s, j)] = _falling(j, k)
            A[row, col(t, k)] = -_FACT[k] * (h[s] / h[t]) ** k
            row += 1
    A[row, col(0, 2)] = 1.0  # sigma''(theta_0) = 0
    row += 1
    for j in range(2, 5):  # sigma''(theta_l) = 0
        A[row, col(n - 1, j)] = _falling(j, 2)
    row += 1
    A[row, col(0, 4)] = 1.0  # not-a-knot: equal fourth derivative across theta_1
    A[row, col(1, 4)] = -(h[0] / h[1]) ** 4
    row += 1
    assert row == N
    try:
        b = np.linalg.solve(A, rhs)
    except np.linalg.LinAlgError:
        raise PathError("the spline through the path points has no unique solution (singular interpolation "
                        "system): check for points that are repeated or far out of scale") from None
    return b.reshape(n, 5, P.shape[1])


def _solve_quartic_periodic(P, chords, wrap_sign=1.0):
    """Closed path: a periodic quartic spline whose knots lie midway between the taught points,
    each point inside its own segment. Interpolating at the knots themselves is ill-posed for an
    even degree and an even number of points (a periodic alternating spline vanishes at every
    knot: 15 % radius error on an 8-point circle); midpoints make it well-posed for any count.
    wrap_sign = -1 makes it anti-periodic, sigma(theta + period) = -sigma(theta): the quaternion
    keys of a loop whose orientation closes on -q_0 (see _align_quaternions).
    Returns (knots, coeffs[s, column, j], theta of each point)."""
    n = len(P)
    d = P.shape[1]
    theta = np.concatenate([[0.0], np.cumsum(chords)])  # theta[n] = period
    period = theta[-1]
    prev = np.concatenate([[theta[n - 1] - period], theta[:n - 1]])
    knots = np.concatenate([(prev + theta[:n]) / 2, [(prev[0] + theta[0]) / 2 + period]])
    h = np.diff(knots)
    u = (theta[:n] - knots[:n]) / h  # each point's place inside its segment, in (0, 1)
    N = 5 * n
    A = np.zeros((N, N))
    rhs = np.zeros((N, d))
    col = lambda s, j: 5 * s + j
    row = 0
    for s in range(n):
        A[row, col(s, 0):col(s, 0) + 5] = u[s] ** np.arange(5)  # sigma_s(theta_s) = p_s
        rhs[row] = P[s]
        row += 1
        t = (s + 1) % n
        sign = wrap_sign if t == 0 else 1.0
        for k in range(4):  # C^0..C^3 at the knot between segment s and s + 1
            for j in range(k, 5):
                A[row, col(s, j)] = _falling(j, k)
            A[row, col(t, k)] = -_FACT[k] * (h[s] / h[t]) ** k * sign
            row += 1
    try:
        b = np.linalg.solve(A, rhs).reshape(n, 5, d)
    except np.linalg.LinAlgError:
        raise PathError("the periodic spline through the path points has no unique solution (singular "
                        "interpolation system): check for points that are repeated or far out of scale") from None
    coeffs = np.empty((n, d, 5))
    for j in range(5):
        coeffs[:, :, j] = b[:, j, :] / h[:, None] ** j
    return knots, coeffs, theta[:n]


def _unscale(b, h):
    """Scaled open-path coefficients b[s, j, column] to coeffs[s, column, j] of (theta - theta_s)^j."""
    coeffs = np.empty((b.shape[0], b.shape[2], 5))
    for j in range(5):
        coeffs[:, :, j] = b[:, j, :] / h[:, None] ** j
    return coeffs


def _solve_quartic_tail(P, h, start, split=0):
    """Extension of an open path (Path.extend): quartic segments from a joint on, C^3 there.

    P (m+1, d): the joint's value P[0] and the taught points after it; h (m,) their spacings in
    theta; start (3, d): sigma^(1..3) of the kept segment at the joint. Continuity C^1..C^3 at
    the joint, interpolation of P[1:] and sigma'' = 0 at the new end are one condition more than
    m quartics carry; segment `split` is therefore split into two halves at its middle (a knot
    without a taught point, C^0..C^3 across it): 5 (m + 1) conditions for 5 (m + 1)
    coefficients. Without the split the fit is an initial-value propagation from the joint, whose
    error grows along the extension. Returns (spacings (m+1,), coeffs[s, column, j])."""
    m, d = len(h), P.shape[1]
    hs = np.concatenate([h[:split], [h[split] / 2, h[split] / 2], h[split + 1:]])
    taught_end = np.ones(m + 1, dtype=bool)
    taught_end[split] = False  # the first half ends at the split knot
    point_of_end = np.cumsum(taught_end)  # the index in P of a taught end
    T = m + 1
    N = 5 * T
    A = np.zeros((N, N))
    rhs = np.zeros((N, d))
    col = lambda s, j: 5 * s + j
    row = 0
    A[row, col(0, 0)] = 1.0  # the joint's value
    rhs[row] = P[0]
    row += 1
    for k in (1, 2, 3):  # sigma^(k) of the kept segment: k! b_k / h_0^k
        A[row, col(0, k)] = _FACT[k]
        rhs[row] = start[k - 1] * hs[0] ** k
        row += 1
    for s in range(T):
        if taught_end[s]:
            A[row, col(s, 0):col(s, 0) + 5] = 1.0
            rhs[row] = P[point_of_end[s]]
            row += 1
        if s + 1 < T:  # C^0..C^3 at the knot between s and s + 1
            for k in range(4):
                for j in range(k, 5):
                    A[row, col(s, j)] = _falling(j, k)
                A[row, col(s + 1, k)] = -_FACT[k] * (hs[s] / hs[s + 1]) ** k
                row += 1
    for j in range(2, 5):  # sigma''(new end) = 0
        A[row, col(T - 1, j)] = _falling(j, 2)
    row += 1
    assert row == N
    try:
        b = np.linalg.solve(A, rhs).reshape(T, 5, d)
    except np.linalg.LinAlgError:
        raise PathError("the extension's spline has no unique solution (singular system): check the new "
                        "points for repeats or a far different scale") from None
    return hs, _unscale(b, hs)


def _key_angle(a, b):
    """Rotation angle (rad) between the rotations of unit quaternions a and b, sign-invariant."""
    if np.dot(a, b) < 0:
        b = -b
    return 4.0 * np.arctan2(np.linalg.norm(a - b), np.linalg.norm(a + b))


def _check_quaternions(quaternions, n_points, n_kept, closed):
    """Shape (N, 4) matching the N points, finite, unit within UNIT_TOL; consecutive keys (and the
    wrap of a closed path) at most MAX_KEY_ANGLE apart. Returns the keys normalised to rounding
    (the deviation allowed is far below any teach-in accuracy), without a closed path's
    repeated last pose when _check_points dropped its point."""
    Q = _real_array(quaternions, "path quaternions")
    if Q.ndim != 2 or Q.shape[1] != 4:
        raise PathError(f"path quaternions must have shape (N, 4) as [x, y, z, w], got {Q.shape}")
    if len(Q) != n_points:
        raise PathError(f"path quaternions must have one row per point: {len(Q)} quaternions for {n_points} points")
    bad = np.argwhere(~np.isfinite(Q))
    if bad.size:
        i, j = bad[0]
        raise PathError(f"path quaternion {i} has a non-finite component {'xyzw'[j]} = {Q[i, j]}")
    norms = np.linalg.norm(Q, axis=1)
    for i, nrm in enumerate(norms):
        if abs(nrm - 1.0) > UNIT_TOL:
            raise PathError(f"path quaternion {i} is not a unit quaternion: |q| = {nrm:.9g} "
                            f"(tolerance {UNIT_TOL:g}); normalise the taught orientations")
    Q = Q / norms[:, None]
    if n_kept < len(Q):  # closed path given with the first point again as the last
        angle = _key_angle(Q[0], Q[-1])
        if angle > SAME_POSE_ANGLE:
            raise PathError(f"the closed path's last point repeats the first, but its orientation differs by "
                            f"{np.degrees(angle):.3g} deg: a closed path must come back to the first pose")
        Q = Q[:n_kept]
    pairs = [(i, i + 1) for i in range(len(Q) - 1)] + ([(len(Q) - 1, 0)] if closed else [])
    for i, j in pairs:
        angle = np.degrees(_key_angle(Q[i], Q[j]))
        if angle > MAX_KEY_ANGLE * (1 + 1e-9):  # 120 deg itself, up to rounding, is allowed
            raise PathError(f"path poses {i} and {j} are {angle:.1f} deg of rotation apart, more than "
                            f"{MAX_KEY_ANGLE:g} deg: teach intermediate poses between them")
    return Q


def _align_quaternions(Q, closed):
    """Sign-align the keys (q and -q are the same rotation): flip key i where its dot with key i-1
    is negative, so that the spline interpolates the shorter way. Returns (keys, wrap_sign).

    A closed path may end with the last key close to -q_0 instead of q_0: this happens when
    the loop's orientation turns by an odd multiple of 360 deg (e.g. the tool turns once
    about a vertical axis along a circle), since a 360 deg rotation is the quaternion -1.
    No choice of signs then makes every consecutive pair, wrap included, agree. The spline is
    made anti-periodic instead, q_s(theta + period) = -q_s(theta): the quaternion changes sign
    over one lap, the rotation R(q_s) is periodic and C^3 across the wrap (wrap_sign = -1)."""
    Q = Q.copy()
    for i in range(1, len(Q)):
        if np.dot(Q[i], Q[i - 1]) < 0:
            Q[i] = -Q[i]
    wrap_sign = -1.0 if closed and np.dot(Q[-1], Q[0]) < 0 else 1.0
    return Q, wrap_sign


def quat_to_matrix(q):
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) [x, y, z, w], normalised here."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


class Path:
    """A regular C^3 path sigma_t(theta) of l quartic segments (47), optionally with an
    orientation sigma_R(theta) (quaternion spline at the same knots, see from_poses)."""

    def __init__(self, knots, coeffs, closed, points, point_theta=None, quat_coeffs=None, quaternions=None,
                 arclen=None, checked_before: int = 0):
        """arclen: the arc length at every knot when known (a window of a longer path keeps its
        absolute values, see extend and drop_before); checked_before: segments below this index
        are already checked (regularity, orientation) and their arc lengths are taken from arclen."""
        self.knots = np.asarray(knots, dtype=float)  # (l+1,)
        self.coeffs = np.asarray(coeffs, dtype=float)  # (l, 3, 5): [segment, axis, power]
        self.closed = bool(closed)
        self.points = np.asarray(points, dtype=float)
        # path parameter of each taught point (the knots of an open path)
        self.point_theta = self.knots[: len(self.points)] if point_theta is None else np.asarray(point_theta)
        # orientation: (l, 4, 5) [segment, component x y z w, power]; the sign-aligned keys (N, 4)
        self.quat_coeffs = None if quat_coeffs is None else np.asarray(quat_coeffs, dtype=float)
        self.quaternions = None if quaternions is None else np.asarray(quaternions, dtype=float)
        if arclen is not None and len(arclen) == self.n_seg + 1:
            self.arclen = np.asarray(arclen, dtype=float)
        else:  # arc length from the window's first knot on, after the given values (absolute)
            known = 0 if arclen is None else max(0, min(len(arclen) - 1, self.n_seg))
            first = np.asarray(arclen, dtype=float)[: known + 1] if known else np.zeros(1)
            tail = self._segment_lengths(range(known, self.n_seg))
            self.arclen = np.concatenate([first, first[-1] + np.cumsum(tail)])
        self._check_regular(first=checked_before)
        if self.has_orientation:
            self._check_orientation(first=checked_before)

    @classmethod
    def from_points(cls, points, closed: bool = False) -> "Path":
        P, chords = _check_points(points, closed)
        n = len(chords)
        nmax = nseg_max()
        if n > nmax:
            raise PathError(f"the path has {n} segments, more than the compiled maximum of {nmax} "
                            f"(PFC_NSEG_MAX): use fewer points or regenerate with a larger NSEG_MAX")
        if closed:
            knots, coeffs, point_theta = _solve_quartic_periodic(P, chords)
            return cls(knots, coeffs, True, P, point_theta)
        knots = np.concatenate([[0.0], np.cumsum(chords)])
        b = _solve_quartic_open(P, chords)
        coeffs = np.empty((n, 3, 5))
        for j in range(5):
            coeffs[:, :, j] = b[:, j, :] / chords[:, None] ** j
        return cls(knots, coeffs, False, P)

    @classmethod
    def from_poses(cls, points, quaternions, closed: bool = False) -> "Path":
        """Taught poses: points (N, 3) and unit quaternions (N, 4) as [x, y, z, w] (SciPy, ROS).
        The position spline is exactly that of from_points (same knots, same theta); the
        sign-aligned quaternion keys are interpolated by the same quartic C^3 spline at the
        same knots (anti-periodic for a loop that closes on -q_0, see _align_quaternions)."""
        base = cls.from_points(points, closed)
        P, chords = _check_points(points, closed)  # the chords from_points used
        Q = _check_quaternions(quaternions, len(np.asarray(points)), len(P), closed)
        Q, wrap_sign = _align_quaternions(Q, closed)
        if closed:
            _, quat_coeffs, _ = _solve_quartic_periodic(Q, chords, wrap_sign)
        else:
            quat_coeffs = _unscale(_solve_quartic_open(Q, chords), chords)
        return cls(base.knots, base.coeffs, closed, base.points, base.point_theta, quat_coeffs, Q)

    def profile(self, values) -> np.ndarray:
        """One value per taught point splined along theta as the points and the orientation are (the
        same quartic C^3 spline at the same knots): the coefficients (n_seg, 5) of (theta - theta_s)^j
        per segment (force mode's f_profile). A PathError where the count differs from the points'
        or the path is no longer its points' spline (after extend or drop_before)."""
        v = np.asarray(values, dtype=float).reshape(-1, 1)
        if len(v) != len(self.points):
            raise PathError(f"{len(v)} values for a path of {len(self.points)} points: one value per path point")
        if not np.all(np.isfinite(v)):
            raise PathError("the values must be finite numbers")
        _, chords = _check_points(self.points, self.closed)
        if len(chords) != self.n_seg:
            raise PathError(f"the path has {self.n_seg} segments, not its {len(self.points)} points' "
                            f"{len(chords)} (extended or windowed): a profile is for a taught path")
        if self.closed:
            return _solve_quartic_periodic(v, chords)[1][:, 0, :]
        return _unscale(_solve_quartic_open(v, chords), chords)[:, 0, :]

    @staticmethod
    def profile_value(coeffs, knots, theta) -> np.ndarray:
        """A profile's value (coefficients from profile()) at theta, on the segments of `knots`."""
        th = np.asarray(theta, dtype=float)
        s = np.clip(np.searchsorted(knots, th, side="right") - 1, 0, len(coeffs) - 1)
        t = th - knots[s]
        return sum(coeffs[s, j] * t ** j for j in range(coeffs.shape[1]))

    # -- evaluation (numpy, for plots, checks and the Python side) -------------------------
    @property
    def has_orientation(self) -> bool:
        return self.quat_coeffs is not None

    @property
    def n_seg(self) -> int:
        return len(self.coeffs)

    @property
    def theta_0(self) -> float:
        return float(self.knots[0])

    @property
    def theta_end(self) -> float:
        return float(self.knots[-1])

    @property
    def length(self) -> float:
        """Arc length of the path (of the window, after drop_before)."""
        return float(self.arclen[-1] - self.arclen[0])

    @property
    def eta1_0(self) -> float:
        """Arc length at theta_0: 0, or what a ring buffer has dropped before the window (drop_before)."""
        return float(self.arclen[0])

    @property
    def eta1_end(self) -> float:
        return float(self.arclen[-1])

    def segment_of(self, theta):
        theta = np.asarray(theta, dtype=float)
        if self.closed:
            period = self.theta_end - self.theta_0
            theta = self.theta_0 + np.mod(theta - self.theta_0, period)
        else:
            theta = np.clip(theta, self.theta_0, self.theta_end)
        s = np.clip(np.searchsorted(self.knots, theta, side="right") - 1, 0, self.n_seg - 1)
        return s, theta

    def evaluate(self, theta, der: int = 0) -> np.ndarray:
        """sigma_t^(der)(theta) for scalar or array theta; shape (..., 3)."""
        s, th = self.segment_of(theta)
        t = th - self.knots[s]
        out = np.zeros(np.shape(th) + (3,))
        for j in range(der, 5):
            out += (_falling(j, der) * t ** (j - der))[..., None] * self.coeffs[s, :, j]
        return out

    def _segment_lengths(self, segments, sub=8, order=8):
        xg, wg = _gauss(order)
        segments = list(segments)
        seg_len = np.zeros(len(segments))
        for i, s in enumerate(segments):
            a, b = self.knots[s], self.knots[s + 1]
            edges = np.linspace(a, b, sub + 1)
            mids, halves = (edges[1:] + edges[:-1]) / 2, (edges[1:] - edges[:-1]) / 2
            th = (mids[:, None] + halves[:, None] * xg[None, :]).ravel()
            d = self._segment_eval(s, th - a, 1)
            seg_len[i] = np.sum(np.linalg.norm(d, axis=1).reshape(sub, order) * wg[None, :] * halves[:, None])
        return seg_len

    def _segment_eval(self, s, t, der):
        """der-th derivative of segment s's own polynomial at local coordinates t (no lookup)."""
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape + (3,))
        for j in range(der, 5):
            out += (_falling(j, der) * t ** (j - der))[..., None] * self.coeffs[s, :, j]
        return out

    def _check_regular(self, samples=64, first=0):
        for s in range(first, self.n_seg):
            t = np.linspace(0.0, self.knots[s + 1] - self.knots[s], samples)
            th = self.knots[s] + t
            d1, d2 = self._segment_eval(s, t, 1), self._segment_eval(s, t, 2)
            speed = np.linalg.norm(d1, axis=1)
            if not np.all(np.isfinite(speed)):
                raise PathError(f"segment {s} of the path has non-finite coefficients")
            i = int(np.argmin(speed))
            between = (f"in segment {s} (around point {s})" if self.closed
                       else f"in segment {s} (between points {s} and {s + 1})")
            if speed[i] < REGULARITY_MIN:
                raise PathError(f"the path is not regular: |sigma'| = {speed[i]:.3g} at theta = {th[i]:.4g} "
                                f"{between}; a cusp or a reversal of direction")
            radius = speed ** 3 / np.maximum(np.linalg.norm(np.cross(d1, d2), axis=1), 1e-300)
            i = int(np.argmin(radius))
            if radius[i] < MIN_RADIUS:
                raise PathError(f"the path is not regular: radius of curvature {radius[i]:.3g} m < {MIN_RADIUS} m "
                                f"at theta = {th[i]:.4g} {between}; a cusp or a reversal of direction")

    def _check_orientation(self, samples=257, first=0):
        if self.quat_coeffs.shape != (self.n_seg, 4, 5):
            raise PathError(f"quaternion coefficients must have shape ({self.n_seg}, 4, 5), got {self.quat_coeffs.shape}")
        for s in range(first, self.n_seg):
            t = np.linspace(0.0, self.knots[s + 1] - self.knots[s], samples)
            nrm = np.linalg.norm(self._quat_segment_eval(s, t, 0), axis=1)
            if not np.all(np.isfinite(nrm)):
                raise PathError(f"segment {s} of the orientation has non-finite coefficients")
            i = int(np.argmin(nrm))
            if nrm[i] < QUAT_NORM_MIN:
                between = (f"in segment {s} (around pose {s})" if self.closed
                           else f"in segment {s} (between poses {s} and {s + 1})")
                raise PathError(f"the orientation spline is degenerate: |q_s| = {nrm[i]:.3g} < {QUAT_NORM_MIN} "
                                f"at theta = {self.knots[s] + t[i]:.4g} {between}; the rotation between the "
                                f"poses is too large for their spacing: teach intermediate poses")

    def _quat_segment_eval(self, s, t, der):
        """der-th derivative of the quaternion polynomial of segment(s) s at local coordinates t."""
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape + (4,))
        for j in range(der, 5):
            out += (_falling(j, der) * t ** (j - der))[..., None] * self.quat_coeffs[s, :, j]
        return out

    def quaternion_spline(self, theta, der: int = 0) -> np.ndarray:
        """der-th derivative of the raw (not normalised) quaternion spline q_s(theta); (..., 4)."""
        if not self.has_orientation:
            raise PathError("the path has no orientation: build it with Path.from_poses")
        s, th = self.segment_of(theta)
        return self._quat_segment_eval(s, th - self.knots[s], der)

    def orientation(self, theta, as_quat: bool = False) -> np.ndarray:
        """sigma_R(theta): rotation matrices (..., 3, 3), or the unit quaternions (..., 4)
        [x, y, z, w] of q_s / |q_s| (its sign may change at the wrap of a closed path)."""
        q = self.quaternion_spline(theta)
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
        return q if as_quat else quat_to_matrix(q)

    def sample_poses(self, n=400, as_quat: bool = False):
        """n poses evenly spread in theta: (theta (n,), positions (n, 3), rotations (n, 3, 3) or
        quaternions (n, 4))."""
        th = np.linspace(self.theta_0, self.theta_end, n)
        return th, self.evaluate(th), self.orientation(th, as_quat)

    def sample(self, n=400):
        th = np.linspace(self.theta_0, self.theta_end, n)
        return th, self.evaluate(th)

    def arc_length_at(self, theta) -> np.ndarray:
        """Arc length from theta_0 to theta (composite Gauss-Legendre inside the segment)."""
        s, th = self.segment_of(theta)
        xg, wg = _gauss(12)
        a = self.knots[s]
        half = (np.asarray(th) - a) / 2
        pts = (a + half)[..., None] + half[..., None] * xg
        speed = np.linalg.norm(self.evaluate(pts, 1), axis=-1)
        return self.arclen[s] + half * np.sum(speed * wg, axis=-1)

    def theta_at_arc_length(self, eta, samples: int = 4001) -> float:
        """theta where the arc length reaches eta: linear interpolation of arc_length_at on `samples`
        points evenly spread over [theta_0, theta_end] (np.interp on that table, the same number),
        with the bracket found by bisection, so that only ~log2(samples) points are evaluated."""
        th = np.linspace(self.theta_0, self.theta_end, samples)
        lo, hi = 0, samples - 1  # arc_length_at(th[lo]) <= eta < arc_length_at(th[hi]) once bracketed
        if not float(eta) > float(self.arc_length_at(th[lo])):
            return float(th[0])
        if not float(eta) < float(self.arc_length_at(th[hi])):
            return float(th[-1])
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if float(self.arc_length_at(th[mid])) <= eta:
                lo = mid
            else:
                hi = mid
        return float(np.interp(eta, self.arc_length_at(th[lo:hi + 1]), th[lo:hi + 1]))

    # -- paths that change while they are followed ---------------------------------------------
    def extend(self, points, quaternions=None, theta_star=None) -> "Path":
        """This open path with the taught points (and, for poses, the quaternions) appended behind
        its end; returns a new Path, this one is unchanged.

        Which segments change: at most the last one, and only if theta_star (the parameter the
        controller is at) lies before it. The last segment is re-fitted together with the new ones
        from its first knot on, with sigma', sigma'', sigma^(3) of the segment before as boundary
        conditions, so the path stays C^3 there (_solve_quartic_tail; the re-fitted segment is
        split in two halves). If theta_star is in the last segment already, no existing segment
        changes and the first new segment is the split one. Segments before the last never change,
        nor do theta, the arc length table (absolute values) or the taught points."""
        if self.closed:
            raise PathError("only an open path can be extended: a closed path has no end")
        P_new = _real_array(points, "path points")
        if P_new.ndim != 2 or P_new.shape[1] != 3 or len(P_new) == 0:
            raise PathError(f"extend needs new points of shape (N, 3), N >= 1, got {P_new.shape}")
        _check_points(np.vstack([self.points[-2:], P_new]), False)  # finite, no repeats, scale
        if self.has_orientation != (quaternions is not None):
            raise PathError("a pose path is extended by points and quaternions" if self.has_orientation
                            else "this path has no orientation: extend it by points only")
        refit = bool(self.n_seg >= 2 and (theta_star is None or float(theta_star) < self.knots[-2]))
        K = self.n_seg - 1 if refit else self.n_seg  # first knot of the re-fitted part: the joint
        joint = self.knots[K]
        chords = np.linalg.norm(np.diff(np.vstack([self.points[-1:], P_new]), axis=0), axis=1)
        h = np.concatenate([[self.knots[-1] - joint], chords]) if refit else chords
        n_new = K + len(h) + 1
        nmax = nseg_max()
        if n_new > nmax:
            raise PathError(f"the extended path has {n_new} segments, more than the compiled maximum of {nmax} "
                            f"(PFC_NSEG_MAX): drop the passed segments first (Path.drop_before; "
                            f"Controller.extend_path does it) or regenerate with a larger NSEG_MAX")
        s_fix = K - 1  # the kept segment that ends at the joint
        t_fix = np.array(joint - self.knots[s_fix])

        def tail(coef, seg_eval, values):
            start = np.array([seg_eval(s_fix, t_fix, k) for k in (1, 2, 3)])
            P_tail = np.vstack([seg_eval(s_fix, t_fix, 0)[None], values])
            hs, c = _solve_quartic_tail(P_tail, h, start)
            return hs, np.concatenate([coef[:K], c])

        hs, coeffs = tail(self.coeffs, self._segment_eval, self.points[-1:].tolist() * refit + P_new.tolist())
        new_theta = self.knots[-1] + np.cumsum(chords)  # the new taught points' theta (chord length)
        taught = np.concatenate([[joint], [self.knots[-1]] if refit else [], new_theta])
        knots = np.concatenate([self.knots[:K + 1], [(taught[0] + taught[1]) / 2], taught[1:]])  # the split
        points = np.vstack([self.points, P_new])
        point_theta = np.concatenate([self.point_theta, new_theta])
        quat_coeffs = Q = None
        if self.has_orientation:
            Qn = _check_quaternions(quaternions, len(P_new), len(P_new), False)
            Q = np.vstack([self.quaternions, Qn])
            for i in range(len(self.quaternions), len(Q)):  # sign-align to the previous key
                if np.dot(Q[i], Q[i - 1]) < 0:
                    Q[i] = -Q[i]
            _check_quaternions(Q[-len(Qn) - 1:], len(Qn) + 1, len(Qn) + 1, False)  # the turn from the old end
            _, quat_coeffs = tail(self.quat_coeffs, self._quat_segment_eval, Q[-len(Qn) - (1 if refit else 0):])
        return Path(knots, coeffs, False, points, point_theta, quat_coeffs, Q,
                    arclen=self.arclen[:K + 1], checked_before=K)

    def drop_before(self, theta, keep: int = 1) -> "Path":
        """The window of this open path from the segment `keep` segments before theta's on (a ring
        buffer of segments): knots, theta and the arc lengths keep their absolute values, so a
        controller state (theta*, eta1) stays valid unchanged, and every kept segment keeps its
        coefficients bit for bit. Returns this path if nothing is to drop."""
        if self.closed:
            raise PathError("drop_before is for open paths: a closed path keeps all its segments")
        s, _ = self.segment_of(theta)
        first = max(0, int(s) - int(keep))
        if first == 0:
            return self
        knots = self.knots[first:]
        kept = self.point_theta >= knots[0] - 1e-12 * max(1.0, abs(knots[0]))
        return Path(knots, self.coeffs[first:], False, self.points[kept], self.point_theta[kept],
                    None if self.quat_coeffs is None else self.quat_coeffs[first:],
                    None if self.quaternions is None else self.quaternions[kept],
                    arclen=self.arclen[first:], checked_before=self.n_seg - first)

    def rows_after(self, base: "Path") -> dict:
        """What an extension changed against `base` (the path it extended, same first knot), as the
        rows pfc_path_extend (runtime/engine/c/pfc_path.h) writes into base's table: first
        (the first replaced segment), knots and arclen [first..n_seg], coeffs (and quat) of the
        segments from first on."""
        if base.knots[0] != self.knots[0]:
            raise PathError("rows_after needs the path that was extended (the same first knot)")
        first = 0
        while (first < min(base.n_seg, self.n_seg) and base.knots[first + 1] == self.knots[first + 1]
               and np.array_equal(base.coeffs[first], self.coeffs[first])):
            first += 1
        out = {"first": first, "knots": self.knots[first:], "arclen": self.arclen[first:],
               "coeffs": self.coeffs[first:].reshape(-1)}
        if self.has_orientation:
            out["quat"] = self.quat_coeffs[first:].reshape(-1)
        return out

    def projection_candidates(self, y, samples_per_segment: int = 32):
        """Local minima of the distance from the point y to the path over theta, nearest first:
        a list of (distance, theta) from evenly spread samples (no refinement; the generated
        pfc_init refines the nearest). Used to refuse ambiguous swaps."""
        n = samples_per_segment
        t = (np.arange(n) / n)[None, :] * np.diff(self.knots)[:, None] + self.knots[:-1, None]
        th = t.ravel() if self.closed else np.concatenate([t.ravel(), [self.theta_end]])
        d = np.linalg.norm(self.evaluate(th) - np.asarray(y, dtype=float), axis=1)
        if self.closed:
            prev, nxt = np.roll(d, 1), np.roll(d, -1)
        else:
            prev = np.concatenate([[np.inf], d[:-1]])
            nxt = np.concatenate([d[1:], [np.inf]])
        idx = np.flatnonzero((d <= prev) & (d < nxt))
        order = idx[np.argsort(d[idx])]
        return [(float(d[i]), float(th[i])) for i in order]

    # -- the generated code's input ----------------------------------------------------------
    def table(self) -> dict[str, np.ndarray]:
        nmax = nseg_max()
        knots = np.empty(nmax + 1)
        knots[: self.n_seg + 1] = self.knots
        pad = np.arange(1, nmax - self.n_seg + 1, dtype=float)
        knots[self.n_seg + 1:] = self.knots[-1] + pad  # increasing padding, never selected
        arclen = np.full(nmax + 1, self.arclen[-1])
        arclen[: self.n_seg + 1] = self.arclen
        coeffs = np.zeros(15 * nmax)
        coeffs[: 15 * self.n_seg] = self.coeffs.reshape(-1)  # [15 s + 5 axis + j]
        info = np.array([self.n_seg, 1.0 if self.closed else 0.0, self.theta_0, self.theta_end, self.length])
        out = {"path_knots": knots, "path_arclen": arclen, "path_coeffs": coeffs, "path_info": info}
        if self.has_orientation:
            quat = np.zeros(20 * nmax)
            quat[: 20 * self.n_seg] = self.quat_coeffs.reshape(-1)  # [20 s + 5 component + j]
            out["path_quat"] = quat
        return out
