"""The numpy oracle's core: the parts of the control step pfc_step that do not depend on the robot.

For tests and benchmarks only. Nothing here comes from CasADi or the generated code; the layouts,
status bits and Newton budget are read from the generated meta data (pfcgen.runtime.library). A
robot's oracle (delta.py: the DELTA's kinematics and dynamics; arm.py: Pinocchio's terms, the
quaternion path and the rotational rows) subclasses OracleStep and gives

  terms(q, dq)            y = h(q), whether h(q) exists, J, J-dot dq, D, n and n(q, 0),
  output_rows(t, g)       J_hat, J_hat dq, J_hat-dot dq and each channel's position (an Output),
  forces(t, g, out, f)    tau_ext of (30) and each channel's projected force (34),

and this module does the rest, every derivative by hand:

  the path (spline lookup and derivatives, arc length (13)), Newton (37), the frame (46) with its
  re-initialisation from e_ref where it degenerates (39), the arc length (38), alpha (12), beta
  (15), theta-dot* (14), the translational coordinates (17), (18) and their rows of J_hat and
  J_hat-dot dq, the per-channel law (49) / (35) + (36) with the exact ZOH of (35), the guards and
  status bits, the safe output and saturation, the next state and the diagnostics,

with the same guards as the generated step: the fault conditions written so that NaN is a fault,
SINGULAR, OUTSIDE_NEIGHBOURHOOD and NUMERICAL only where h(q) exists, the safe output without
gravity where it does not, and the path state (theta*, e_perp, eta1) held then. Sanitising of
non-finite inputs is not modelled (finite inputs only); non-finite outputs are replaced as
pfc_output_clean does.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from scipy.linalg import expm

from ..library import Layout, meta
from .force import force_entries

BIG = 1e150  # |x| <= BIG counts as finite (codegen/step.py)
REINIT_NORM = 1e-6  # e_perp is re-initialised below this norm of its projection (codegen/frame.py)
_F = [1.0, 1.0, 2.0, 6.0, 24.0]  # j! for the quartic segments


def finite(v) -> bool:
    """Every entry within +-BIG (NaN fails the comparison)."""
    return bool(np.all(np.abs(np.asarray(v, dtype=float)) <= BIG))


def segment_index(knots, n_seg: int, th: float) -> int:
    """The segment holding theta (the first or the last beyond the ends)."""
    return int(np.clip(np.searchsorted(knots, th, side="right") - 1, 0, n_seg - 1))


def poly_derivs(c, t: float, orders: int) -> list:
    """Derivatives 0 .. orders-1 at t of the quartic with coefficients c[component, power]."""
    out = []
    for k in range(orders):
        v = np.zeros(c.shape[0])
        for j in range(k, 5):
            v += _F[j] / _F[j - k] * t ** (j - k) * c[:, j]
        out.append(v)
    return out


class NumpyPath:
    """sigma_t(theta) from the path tables: lookup, derivatives, wrapping, arc length (13)."""

    def __init__(self, table, robot: str | None = None):
        info = Layout("path_info", robot)
        pi = table["path_info"]
        self.n = int(pi[info.index("n_seg")])
        self.closed = pi[info.index("closed")] > 0.5
        self.th0, self.th1 = pi[info.index("theta_0")], pi[info.index("theta_end")]
        self.knots = table["path_knots"][: self.n + 1]
        self.arclen = table["path_arclen"][: self.n + 1]
        self.length = pi[info.index("length")]
        self.C = table["path_coeffs"][: 15 * self.n].reshape(self.n, 3, 5)

    def wrap(self, th):
        """Into [theta_0, theta_end]: periodic for a closed path, clamped for an open one."""
        if self.closed:
            per = self.th1 - self.th0
            th = th - per * np.floor((th - self.th0) / per)
        return min(max(th, self.th0), self.th1)

    def arc_length(self, th):
        """(13) from theta_0: the table's value at the segment's knot plus Gauss-Legendre inside."""
        s = segment_index(self.knots, self.n, th)
        xg, wg = np.polynomial.legendre.leggauss(12)
        a, half = self.knots[s], (th - self.knots[s]) / 2
        speed = [np.linalg.norm(self.derivs(a + half * (1 + x))[1]) for x in xg]
        return self.arclen[s] + half * float(np.dot(wg, speed))

    def wrap_arc(self, d):
        """An arc-length increment of a closed path into [-length/2, length/2)."""
        return d - self.length * np.floor(d / self.length + 0.5) if self.closed else d

    def derivs(self, th):
        """sigma_t and its first three derivatives at theta."""
        s = segment_index(self.knots, self.n, th)
        return poly_derivs(self.C[s], th - self.knots[s], 4)


def zoh(m, d, k, Ts):
    """Exact discretisation of m w'' + d w' + k w = f for a held f (35): (Phi, Gamma), by the
    matrix exponential of the augmented system."""
    A = np.zeros((3, 3))
    A[:2, :2] = [[0.0, 1.0], [-k / m, -d / m]]
    A[1, 2] = 1.0 / m
    E = expm(A * Ts)
    return E[:2, :2], E[:2, 2]


def newton(path: NumpyPath, y, th, step_max: float, iters: int):
    """(37): Newton on ||y - sigma_t(theta)||^2, a descent step of step_max where the second
    derivative is not positive, every step limited to step_max. Returns (theta*, |last step|)."""
    step = 0.0
    for _ in range(iters):
        s0, s1, s2, _ = path.derivs(th)
        d1 = -2 * (y - s0) @ s1
        d2 = 2 * (s1 @ s1 - (y - s0) @ s2)
        st = -d1 / d2 if d2 > 0 else -np.sign(d1) * step_max
        st = float(np.clip(st, -step_max, step_max))
        th = path.wrap(th + st)
        step = abs(st)
    return th, step


def initial_e_perp(e_par, e_ref):
    """(39): e_ref's component normal to e_par, normalised; where e_ref is (nearly) parallel to
    e_par, the world axis x (or y where e_par is close to x) instead."""
    r = e_ref
    if not np.linalg.norm(e_ref - (e_ref @ e_par) * e_par) > 1e-3 * np.linalg.norm(e_ref):
        r = np.array([1.0, 0.0, 0.0]) if abs(e_par[0]) < 0.5 else np.array([0.0, 1.0, 0.0])
    num = r - (r @ e_par) * e_par
    return num / np.linalg.norm(num)


def transport(e_prev, e_par, e_ref):
    """(46): e_perp,k-1 projected onto e_par's normal plane and normalised; (39) where that
    projection degenerates. Returns (e_perp, reinit)."""
    num = e_prev - (e_par @ e_prev) * e_par
    nrm = np.linalg.norm(num)
    if nrm > REINIT_NORM:
        return num / nrm, False
    return initial_e_perp(e_par, e_ref), True


def path_geometry(step, y, dy, x):
    """theta* by (37) from theta*_{k-1}, the frame (46), eta1 (38) and the translational
    coordinates at theta*: alpha (12), beta (15), theta-dot* (14), E and its time derivative
    E-dot (ddq = 0; e_par-dot from sigma_t'', e_perp-dot by (7), beta-dot from sigma_t''')."""
    pa, P = step.path, step.P
    th_prev = pa.wrap(step.state(x, "theta_star"))
    th, newton_step = newton(pa, y, th_prev, P("theta_step_max"), step.newton_iters)
    s0, s1, s2, s3 = pa.derivs(th)
    ns1 = np.linalg.norm(s1)
    e_par = s1 / ns1
    e_perp, reinit = transport(step.state(x, "e_perp"), e_par, P("e_ref"))
    e_perp2 = np.cross(e_par, e_perp)
    eta1 = step.state(x, "eta1") + pa.wrap_arc(pa.arc_length(th) - pa.arc_length(th_prev))  # exact increment
    r = y - s0
    alpha = r @ s2 / (s1 @ s1)
    beta = 1 / (1 - alpha)
    den = s1 @ s1 - r @ s2  # (14): theta-dot* = beta e_par^T dy / |s1| = s1^T dy / den
    th_dot = (s1 @ dy) / den
    de_par_dth = (s2 - (e_par @ s2) * e_par) / ns1
    de_par = de_par_dth * th_dot
    de_perp = -(e_perp @ de_par_dth) * e_par * th_dot  # (7)
    de_perp2 = np.cross(de_par, e_perp) + np.cross(e_par, de_perp)
    dalpha = (((dy - s1 * th_dot) @ s2 + r @ s3 * th_dot) / (s1 @ s1)
              - (r @ s2) * 2 * (s1 @ s2) * th_dot / (s1 @ s1) ** 2)
    E = np.vstack([beta * e_par, e_perp, e_perp2])
    dE = np.vstack([beta ** 2 * dalpha * e_par + beta * de_par, de_perp, de_perp2])
    at_end = not pa.closed and (th <= pa.th0 or th >= pa.th1)
    return SimpleNamespace(th=th, newton_step=newton_step, reinit=reinit, eta1=eta1, s=(s0, s1, s2, s3), r=r,
                           e_par=e_par, e_perp=e_perp, e_perp2=e_perp2, de_perp=de_perp, alpha=alpha, beta=beta,
                           den=den, th_dot=th_dot, E=E, dE=dE, dy=dy, at_end=at_end,
                           yhat=np.array([eta1, e_perp @ r, e_perp2 @ r]))


def translational_rows(g, J_t, Jd_t):
    """The translational rows of J_hat = E J_t (25), J_hat dq = E dy ((16), (19), (20)) and
    J_hat-dot dq = E-dot dy + E J-dot_t dq."""
    return g.E @ J_t, g.E @ g.dy, g.dE @ g.dy + g.E @ Jd_t


@dataclass
class Output:
    """What a robot's output rows give the core: J_hat (square), J_hat dq, J_hat-dot dq, each
    channel's position (the translational yhat first), the extra regularity condition of the
    SINGULAR test and the robot's own diagnostics."""

    J_hat: np.ndarray
    Jhat_dq: np.ndarray
    Jhat_dot_dq: np.ndarray
    positions: list
    regular: bool = True
    diag: dict | None = None


@dataclass
class Channel:
    """A group of rows of (49) / (35) + (36): its state (integrator, impedance w, dw), gains
    a_0..a_2, impedance (m, d, k), reference entries (position, velocity, acceleration) and the
    names of its diagnostics (v, projected force, inner-loop reference)."""

    state: tuple
    gains: tuple
    impedance: tuple
    ref: tuple
    diag_v: str
    diag_f: str
    diag_p: tuple
    zoh: list | None = None


def channel_law(step, ch: Channel, pos, vel, force, x, ref):
    """(49) in position mode, (35) + (36) in compliance mode (with the integral action of (49)
    where inner_integral is set) for one channel: its v and what its next state needs."""
    P, Ts = step.P, step.P("Ts")
    n = len(pos)
    if step.compliant:
        w, dw = step.state(x, ch.state[1]), step.state(x, ch.state[2])
        m, d, k = (P(name) for name in ch.impedance)
        ddw = (force - d * dw - k * w) / m  # (35)
    else:
        w = dw = ddw = np.zeros(n)
    rp, rv, ra = (ref[step.R.slice(name)] if isinstance(name, str) else ref[[step.R.index(e) for e in name]]
                  for name in ch.ref)
    e, de = pos - (rp + w), vel - (rv + dw)
    z_prev = step.state(x, ch.state[0])
    z = z_prev + Ts * e
    a0, a1, a2 = ch.gains
    v = ra + ddw - a2 * de - a1 * e - (a0 * z if step.integral else 0.0)
    return SimpleNamespace(w=w, dw=dw, z_prev=z_prev, z=z, v=v, p=rp + w, f=force)


def channel_next(step, ch: Channel, row, hold: bool, fault: bool):
    """The channel's next state: z frozen while held (fault, saturation, path end; anti-windup)
    and zero without integral action; w, dw by the exact ZOH of (35) in compliance mode (zero
    in position mode), held in a fault."""
    n = len(row.v)
    z_n = (row.z_prev if hold else row.z) if step.integral else np.zeros(n)
    if fault:
        return z_n, row.w, row.dw
    if not step.compliant:
        return z_n, np.zeros(n), np.zeros(n)
    s = [ch.zoh[i][0] @ [row.w[i], row.dw[i]] + ch.zoh[i][1] * row.f[i] for i in range(n)]
    return z_n, np.array([si[0] for si in s]), np.array([si[1] for si in s])


def solve(A, b):
    """A^-1 b; NaN where A is exactly singular (the generated solve gives no finite value there)."""
    try:
        return np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return np.full(len(b), np.nan)


def hadamard(A) -> float:
    """|det A| / prod of row norms: 1 for orthogonal rows, 0 for a singular matrix."""
    return abs(np.linalg.det(A)) / max(np.prod(np.linalg.norm(A, axis=1)), 1e-300)


def guards(step, fk_ok: bool, had: float, alpha: float, out: Output, tau_raw):
    """The fault conditions of the generated step (NaN is a fault): (status flags, fault)."""
    P = step.P
    regular = had >= P("hadamard_min") and out.regular
    flags = {"FK_NO_SOLUTION": not fk_ok,
             "SINGULAR": fk_ok and not regular,
             "OUTSIDE_NEIGHBOURHOOD": fk_ok and not alpha < P("alpha_max"),
             "NUMERICAL": fk_ok and not finite(tau_raw)}
    return flags, any(flags.values())


def safe_output(step, tau_raw, fault: bool, t, dq):
    """tau_safe = n(q, 0) - d_safe dq in a fault (without n(q, 0) where h(q) does not exist or
    it is not finite), non-finite entries to +-tau_max (NaN to 0), then saturation to tau_max.
    Returns (tau, saturated)."""
    tmax = np.broadcast_to(step.P("tau_max"), tau_raw.shape)
    if fault:
        g_q = t.g_q if t.fk_ok and finite(t.g_q) else np.zeros_like(dq)
        tau_cmd = g_q - step.P("d_safe") * dq
    else:
        tau_cmd = tau_raw
    tau_cmd = np.where(np.abs(tau_cmd) <= BIG, tau_cmd,
                       np.where(tau_cmd > 0, tmax, np.where(tau_cmd < 0, -tmax, 0.0)))
    return np.clip(tau_cmd, -tmax, tmax), bool(np.max(np.abs(tau_cmd) - tmax) > 0)


class OracleStep:
    """pfc_step in numpy: step(q, dq, f_meas, x, ref) -> (tau, x_next, diag). A robot's subclass
    gives terms, output_rows and forces (the module's doc) and its channels beyond the
    translational one (add_channel)."""

    def __init__(self, path, p_ctrl, robot: str):
        table = path.table() if hasattr(path, "table") else path
        self.table = table
        self.path = NumpyPath(table, robot)
        info = meta(robot)
        self.newton_iters = info["newton_iters"]
        self.bit = {k: 1 << v["bit"] for k, v in info["status_bits"].items()}
        self.L, self.X, self.D, self.R = (Layout(n, robot) for n in ("p_ctrl", "x", "diag", "ref"))
        self.p = np.asarray(p_ctrl, dtype=float)
        self.compliant = self.P("mode") > 0.5
        self.integral = (not self.compliant) or self.P("inner_integral") > 0.5
        a_eta, a_xi = self.P("a_eta"), self.P("a_xi")
        self.channels = []
        self.add_channel(Channel(("z", "w", "dw"), tuple(np.array([a_eta[j], a_xi[j], a_xi[j]]) for j in range(3)),
                                 ("m_d", "d_d", "k_d"), (("eta1", "xi1", "xi3"), ("deta1", "dxi1", "dxi3"),
                                                         ("ddeta1", "ddxi1", "ddxi3")),
                                 "v", "f_proj", ("eta1_p", "xi1_p", "xi3_p")))

    def extra_law(self, t, out, x) -> np.ndarray:
        """v of the rows beyond the channels' (a 7-joint arm's extra output); none here."""
        return np.zeros(0)

    def extra_next(self, hold: bool) -> dict:
        """The next state's entries of those rows (held with the integrators)."""
        return {}

    def extra_diag(self) -> dict:
        """Their diagnostics."""
        return {}

    def add_channel(self, ch: Channel) -> None:
        """A channel and its exact ZOH of (35) from p_ctrl's impedance parameters and Ts."""
        m, d, k = (np.atleast_1d(self.P(n)) for n in ch.impedance)
        ch.zoh = [zoh(m[i], d[i], k[i], self.P("Ts")) for i in range(len(m))]
        self.channels.append(ch)

    def P(self, name):
        v = self.p[self.L.slice(name)]
        return v if v.size > 1 else float(v[0])

    def state(self, x, name):
        v = x[self.X.slice(name)]
        return v.copy() if v.size > 1 else float(v[0])

    def step(self, q, dq, f_meas, x, ref):
        q, dq, f, x, ref = (np.asarray(v, dtype=float) for v in (q, dq, f_meas, x, ref))
        with np.errstate(all="ignore"):  # overflow shows as NUMERICAL, as in the generated step
            t = self.terms(q, dq)
            g = path_geometry(self, t.y, t.J_t @ dq, x)
            out = self.output_rows(t, g)
            tau_ext, chan_forces = self.forces(t, g, out, f)
            self._f_world = self.contact_force(t, f)  # the force entries (oracles/force.py)
            ends = np.cumsum([len(pos) for pos in out.positions])  # an extra output's rows follow the channels'
            vels = [out.Jhat_dq[e - len(pos):e] for e, pos in zip(ends, out.positions)]
            rows = [channel_law(self, ch, pos, vel, force, x, ref) for ch, pos, vel, force in
                    zip(self.channels, out.positions, vels, chan_forces)]
            v = np.concatenate([row.v for row in rows] + [self.extra_law(t, out, x)])
            tau_raw = t.n - tau_ext + t.D @ solve(out.J_hat, v - out.Jhat_dot_dq)  # (30)
            self.last = {"J": t.J, "Jdot_dq": t.Jd_dq, "J_hat": out.J_hat, "Jhat_dq": out.Jhat_dq,
                         "Jhat_dot_dq": out.Jhat_dot_dq, "D": t.D, "n": t.n}
            return self._finish(t, g, out, rows, tau_raw, x, dq)

    def _finish(self, t, g, out, rows, tau_raw, x, dq):
        """Guards, safe output and saturation, next state and diagnostics."""
        had = hadamard(out.J_hat)
        flags, fault = guards(self, t.fk_ok, had, g.alpha, out, tau_raw)
        tau, saturated = safe_output(self, tau_raw, fault, t, dq)
        flags.update({"NEWTON_NOT_CONVERGED": g.newton_step > self.P("newton_tol"), "PATH_END": g.at_end,
                      "TAU_SATURATED": saturated, "FRAME_REINIT": g.reinit})
        status = sum(self.bit[name] for name, on in flags.items() if on)
        hold = fault or saturated or g.at_end
        held = not t.fk_ok  # no usable measured position: theta*, e_perp, eta1 held
        nxt = {"theta_star": self.state(x, "theta_star") if held else g.th,
               "e_perp": self.state(x, "e_perp") if held else g.e_perp,
               "eta1": self.state(x, "eta1") if held else g.eta1}
        for ch, row in zip(self.channels, rows):
            nxt.update(zip(ch.state, channel_next(self, ch, row, hold, fault)))
        nxt.update(self.extra_next(hold))
        x_force, self._diag_force = force_entries(self, g, self._f_world)
        nxt.update(x_force)
        x_next = self._vector(self.X, nxt)
        x_next = np.where(np.abs(x_next) <= BIG, x_next, x)
        diag = self._vector(self.D, self._diagnostics(t, g, out, rows, had, status))
        return tau, x_next, np.where(np.abs(diag) <= BIG, diag, 0.0)

    def _diagnostics(self, t, g, out, rows, had, status) -> dict:
        dyhat = out.Jhat_dq[:3]
        vals = {"theta_star": g.th, "eta1": g.eta1, "eta2": dyhat[0], "xi1": g.yhat[1], "xi2": dyhat[1],
                "xi3": g.yhat[2], "xi4": dyhat[2], "alpha": g.alpha, "beta": g.beta, "y": t.y, "e_par": g.e_par,
                "e_perp2": g.e_perp2, "hadamard": had, "newton_step": g.newton_step, "status": status,
                "e_perp": g.e_perp, "de_perp": g.de_perp, **(out.diag or {}), **self._diag_force, **self.extra_diag()}
        for ch, row in zip(self.channels, rows):
            vals[ch.diag_v], vals[ch.diag_f] = row.v, row.f
            vals.update(zip(ch.diag_p, row.p) if len(ch.diag_p) > 1 else [(ch.diag_p[0], row.p)])
        return vals

    @staticmethod
    def _vector(layout: Layout, values: dict) -> np.ndarray:
        """Every entry of the layout from values by name (a missing name is an error)."""
        vec = np.zeros(layout.size)
        for name in layout.names():
            vec[layout.slice(name)] = values[name]
        return vec
