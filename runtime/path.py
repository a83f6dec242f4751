"""Quartic C^3 spline interpolation of taught points (Sec. III-A, V-C, (47)), as runtime data.

The path parameter is the chord length of the taught points (theta in metres,
close to the arc length). Each segment is a quartic; the spline interpolates every
point and is C^3 everywhere. Open paths: the knots are the taught points, with
sigma'' = 0 at both ends and a continuous fourth derivative at the first interior
knot (not-a-knot). Closed paths: periodic C^3, the knots midway between the taught
points (well-posed for any number of points, see _solve_quartic_periodic). The table
written here is the generated code's path input.
"""
from __future__ import annotations

import numpy as np

from .library import PfcgenError, meta

NEARLY_REPEATED = 1e-4  # consecutive points closer than this times the median chord are rejected
REGULARITY_MIN = 1e-3  # min ||sigma'|| (chord-length parametrisation gives about 1)
MAX_COORDINATE = 1e6  # m: larger coordinates are rejected (overflow in the spline's powers)
MIN_RADIUS = 1e-3  # m: a smaller radius of curvature is a cusp or kink (feasible neighbourhood alpha < 1 below 1 mm)
_FACT = np.array([1.0, 1.0, 2.0, 6.0, 24.0])


class PathError(PfcgenError):
    pass


def _falling(j, k):
    """j! / (j - k)!, the factor of the k-th derivative of t^j."""
    out = 1.0
    for i in range(k):
        out *= (j - i)
    return out


def _check_points(points, closed):
    try:
        P = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PathError(f"path points must be numbers: {exc}") from None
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
    """Open path: scaled coefficients b[s, j, axis] with sigma_s = sum_j b_j ((theta - theta_s) / h_s)^j."""
    n = len(h)  # segments
    N = 5 * n
    A = np.zeros((N, N))
    rhs = np.zeros((N, 3))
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
    return b.reshape(n, 5, 3)


def _solve_quartic_periodic(P, chords):
    """Closed path: a periodic quartic spline whose knots lie midway between the taught points,
    each point inside its own segment. Interpolating at the knots themselves is ill-posed for an
    even degree and an even number of points (a periodic alternating spline vanishes at every
    knot: 15 % radius error on an 8-point circle); midpoints make it well-posed for any count.
    Returns (knots, coeffs[s, axis, j], theta of each point)."""
    n = len(P)
    theta = np.concatenate([[0.0], np.cumsum(chords)])  # theta[n] = period
    period = theta[-1]
    prev = np.concatenate([[theta[n - 1] - period], theta[:n - 1]])
    knots = np.concatenate([(prev + theta[:n]) / 2, [(prev[0] + theta[0]) / 2 + period]])
    h = np.diff(knots)
    u = (theta[:n] - knots[:n]) / h  # each point's place inside its segment, in (0, 1)
    N = 5 * n
    A = np.zeros((N, N))
    rhs = np.zeros((N, 3))
    col = lambda s, j: 5 * s + j
    row = 0
    for s in range(n):
        A[row, col(s, 0):col(s, 0) + 5] = u[s] ** np.arange(5)  # sigma_s(theta_s) = p_s
        rhs[row] = P[s]
        row += 1
        t = (s + 1) % n
        for k in range(4):  # C^0..C^3 at the knot between segment s and s + 1
            for j in range(k, 5):
                A[row, col(s, j)] = _falling(j, k)
            A[row, col(t, k)] = -_FACT[k] * (h[s] / h[t]) ** k
            row += 1
    try:
        b = np.linalg.solve(A, rhs).reshape(n, 5, 3)
    except np.linalg.LinAlgError:
        raise PathError("the periodic spline through the path points has no unique solution (singular "
                        "interpolation system): check for points that are repeated or far out of scale") from None
    coeffs = np.empty((n, 3, 5))
    for j in range(5):
        coeffs[:, :, j] = b[:, j, :] / h[:, None] ** j
    return knots, coeffs, theta[:n]


class Path:
    """A regular C^3 path sigma_t(theta) of l quartic segments (47)."""

    def __init__(self, knots, coeffs, closed, points, point_theta=None):
        self.knots = np.asarray(knots, dtype=float)  # (l+1,)
        self.coeffs = np.asarray(coeffs, dtype=float)  # (l, 3, 5): [segment, axis, power]
        self.closed = bool(closed)
        self.points = np.asarray(points, dtype=float)
        # path parameter of each taught point (the knots of an open path)
        self.point_theta = self.knots[: len(self.points)] if point_theta is None else np.asarray(point_theta)
        self.arclen = self._arc_lengths()
        self._check_regular()

    @classmethod
    def from_points(cls, points, closed: bool = False) -> "Path":
        P, chords = _check_points(points, closed)
        n = len(chords)
        nmax = meta()["nseg_max"]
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

    # -- evaluation (numpy, for plots, checks and the Python side) -------------------------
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

    def _arc_lengths(self, sub=8, order=8):
        xg, wg = np.polynomial.legendre.leggauss(order)
        seg_len = np.zeros(self.n_seg)
        for s in range(self.n_seg):
            a, b = self.knots[s], self.knots[s + 1]
            edges = np.linspace(a, b, sub + 1)
            mids, halves = (edges[1:] + edges[:-1]) / 2, (edges[1:] - edges[:-1]) / 2
            th = (mids[:, None] + halves[:, None] * xg[None, :]).ravel()
            d = self._segment_eval(s, th - a, 1)
            seg_len[s] = np.sum(np.linalg.norm(d, axis=1).reshape(sub, order) * wg[None, :] * halves[:, None])
        return np.concatenate([[0.0], np.cumsum(seg_len)])

    def _segment_eval(self, s, t, der):
        """der-th derivative of segment s's own polynomial at local coordinates t (no lookup)."""
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape + (3,))
        for j in range(der, 5):
            out += (_falling(j, der) * t ** (j - der))[..., None] * self.coeffs[s, :, j]
        return out

    def _check_regular(self, samples=64):
        for s in range(self.n_seg):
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

    def sample(self, n=400):
        th = np.linspace(self.theta_0, self.theta_end, n)
        return th, self.evaluate(th)

    def arc_length_at(self, theta) -> np.ndarray:
        """Arc length from theta_0 to theta (composite Gauss-Legendre inside the segment)."""
        s, th = self.segment_of(theta)
        xg, wg = np.polynomial.legendre.leggauss(12)
        a = self.knots[s]
        half = (np.asarray(th) - a) / 2
        pts = (a + half)[..., None] + half[..., None] * xg
        speed = np.linalg.norm(self.evaluate(pts, 1), axis=-1)
        return self.arclen[s] + half * np.sum(speed * wg, axis=-1)

    # -- the generated code's input ----------------------------------------------------------
    def table(self) -> dict[str, np.ndarray]:
        nmax = meta()["nseg_max"]
        knots = np.empty(nmax + 1)
        knots[: self.n_seg + 1] = self.knots
        pad = np.arange(1, nmax - self.n_seg + 1, dtype=float)
        knots[self.n_seg + 1:] = self.knots[-1] + pad  # increasing padding, never selected
        arclen = np.full(nmax + 1, self.arclen[-1])
        arclen[: self.n_seg + 1] = self.arclen
        coeffs = np.zeros(15 * nmax)
        coeffs[: 15 * self.n_seg] = self.coeffs.reshape(-1)  # [15 s + 5 axis + j]
        info = np.array([self.n_seg, 1.0 if self.closed else 0.0, self.theta_0, self.theta_end, self.length])
        return {"path_knots": knots, "path_arclen": arclen, "path_coeffs": coeffs, "path_info": info}
