"""The serial arm's part of the independent numpy step (m_r = 3), for tests and benchmarks only.

Nothing here comes from CasADi or the generated code. The rigid-body terms come from Pinocchio
(a test dependency): tool pose, Jacobian J = [J_t; J_w] in world axes (LOCAL_WORLD_ALIGNED),
J-dot dq (classical acceleration at ddq = 0), M (crba) and the bias (nonLinearEffects), scaled by
mass_scale, plus the joint friction. The path, the frame (46), the translational coordinates,
the law and the guards are the oracle's core (core.py); here are the rotational output and the
wrench, every derivative by hand:

  R_de = sigma_R^T R_e,  zeta1 = 2 eps(R_de) (21'),  w = sigma_R^T (J_w dq - omega_sigma theta-dot),
  zeta2 = (eta I - S(eps)) w (22'),  J_hat's rotational rows = d zeta2 / d dq (25'),
  J_hat-dot dq's rotational rows = (eta-dot I - S(eps-dot)) w + (eta I - S(eps)) w-dot (ddq = 0),

with sigma_R = R(q_s / |q_s|) and its first two theta-derivatives by the quotient rule on the
homogeneous rotation matrix of the raw quaternion polynomial q_s(theta), and theta-double-dot of
(14) at ddq = 0 by hand; the sensor's wrench in world axes for (30), without the payload's weight
for the impedance (34). Sanitising of non-finite inputs is not modelled (finite inputs only).
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from ..library import Layout, meta
from .core import Channel, OracleStep, Output, poly_derivs, segment_index, solve, translational_rows

ETA_MIN = 1e-12  # as codegen/orientation_path.py: eps = vee(R - R^T) / (4 eta) at 180 degrees


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _vee(W):
    """Axial vector of the skew-symmetric part."""
    return 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])


def _bilinear(a, b):
    """B(a, b) with B(p, p) = (w^2 - v.v) I + 2 v v^T + 2 w S(v), the numerator of R(p / |p|)."""
    av, aw, bv, bw = a[:3], a[3], b[:3], b[3]
    return ((aw * bw - av @ bv) * np.eye(3) + np.outer(av, bv) + np.outer(bv, av)
            + aw * _skew(bv) + bw * _skew(av))


class NumpyArm:
    """The arm's M, n, pose, J, J-dot dq from Pinocchio with the generated robot's parameters."""

    def __init__(self, p_robot, robot: str = "ur5"):
        import pinocchio as pin

        self.pin = pin
        info = meta(robot)
        self.model = pin.buildModelFromUrdf(info["urdf"])
        chain = [j["name"] for j in info["joints"]]
        locked = [i for i in range(1, self.model.njoints) if self.model.names[i] not in chain]
        if locked:  # joints off the generated chain (the Panda's fingers): locked at their neutral value
            self.model = pin.buildReducedModel(self.model, locked, pin.neutral(self.model))
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        if names != chain:
            raise ValueError(f"{robot}: the URDF's joints {names} are not the generated chain's {chain}")
        lay = Layout("p_robot", robot)
        self.p = {n: p_robot[lay.slice(n)] if lay.entries[n]["size"] > 1 else float(p_robot[lay.index(n)])
                  for n in lay.names()}
        self.model.gravity.linear = np.array([0.0, 0.0, -self.p["g"]])
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(info["tool"], pin.BODY)
        self.lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self.zero = np.zeros(self.model.nv)

    def terms(self, q, dq):
        pin, model, data = self.pin, self.model, self.data
        pin.forwardKinematics(model, data, q, dq, self.zero)
        pose = pin.updateFramePlacement(model, data, self.frame)
        J = pin.computeFrameJacobian(model, data, q, self.frame, self.lwa)
        jd = pin.getFrameClassicalAcceleration(model, data, self.frame, self.lwa).vector
        s = self.p["mass_scale"]
        M = s * pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        n = s * pin.nonLinearEffects(model, data, q, dq) + self.friction(dq)
        g = s * pin.computeGeneralizedGravity(model, data, q)
        return pose.translation.copy(), pose.rotation.copy(), J, jd, M, n, g

    def friction(self, dq):
        p = self.p
        return p["d_visc"] * dq + p["f_coulomb"] * np.tanh(dq / p["v_coulomb"])


class NumpyQuatPath:
    """sigma_R(theta) and its first two derivatives from the raw quaternion table path_quat."""

    def __init__(self, table, n_seg, knots):
        self.n, self.knots = n_seg, knots
        self.C = table["path_quat"][: 20 * n_seg].reshape(n_seg, 4, 5)  # [segment, component, power]

    def derivs(self, th):
        s = segment_index(self.knots, self.n, th)
        p = poly_derivs(self.C[s], th - self.knots[s], 3)
        N0 = _bilinear(p[0], p[0])
        N1 = 2 * _bilinear(p[0], p[1])
        N2 = 2 * _bilinear(p[1], p[1]) + 2 * _bilinear(p[0], p[2])
        s0, s1, s2 = p[0] @ p[0], 2 * p[0] @ p[1], 2 * p[1] @ p[1] + 2 * p[0] @ p[2]
        R = N0 / s0
        dR = (N1 - R * s1) / s0
        ddR = (N2 - 2 * dR * s1 - R * s2) / s0
        return R, dR, ddR


def theta_ddot(g, Jd_t):
    """theta-double-dot* at ddq = 0: the time derivative of (14) theta-dot* = s1^T dy / den."""
    s0, s1, s2, s3 = g.s
    th_dot, dy, r = g.th_dot, g.dy, g.r
    d_num = (s2 * th_dot) @ dy + s1 @ Jd_t
    d_den = 2 * (s1 @ s2) * th_dot - (dy - s1 * th_dot) @ s2 - r @ s3 * th_dot
    return (d_num - th_dot * d_den) / g.den


def extra_joint(robot: str) -> int | None:
    """q's index of a 7-joint arm's extra output `joint:NAME` (None for a 6-joint arm); the
    arm-angle is not in this oracle."""
    spec = meta(robot).get("redundancy")
    if not spec:
        return None
    if spec["kind"] != "joint":
        raise NotImplementedError(f"{robot}: the numpy oracle's extra output is a joint angle, not {spec['kind']}")
    return int(spec["index"])


class NumpyArmStep(OracleStep):
    """pfc_step of an arm in numpy + Pinocchio: step(q, dq, f_meas, x, ref) -> (tau, x_next, diag)."""

    def __init__(self, path, p_ctrl, p_robot, robot: str = "ur5"):
        super().__init__(path, p_ctrl, robot)
        self.quat = NumpyQuatPath(self.table, self.path.n, self.path.knots)
        self.arm = NumpyArm(p_robot, robot)
        self.add_channel(Channel(("z_r", "w_r", "dw_r"), tuple(self.P("a_r")), ("m_r_d", "d_r_d", "k_r_d"),
                                 ("zeta", "dzeta", "ddzeta"), "v_r", "f_proj_r", ("zeta_p",)))
        self.k = extra_joint(robot)  # a 7-joint arm's extra output y_n = q_k (None: 6 joints)
        if self.k is not None and "redundancy_profile" in self.L.entries and self.P("redundancy_profile") > 0.5:
            raise NotImplementedError(f"{robot}: the numpy oracle's extra output follows the constant "
                                      "redundancy_ref, not a reference per path point")
        self._extra = {}

    def terms(self, q, dq):
        y, R_e, J, Jd_dq, D, n, g_q = self.arm.terms(q, dq)
        return SimpleNamespace(y=y, R_e=R_e, fk_ok=True, J=J, J_t=J[:3], J_w=J[3:], Jd_dq=Jd_dq, D=D, n=n, g_q=g_q,
                               q=q, dq=dq)

    def extra_law(self, t, out, x) -> np.ndarray:
        """The extra output's row of (49) against the constant redundancy_ref, stiff in both
        modes, its integral always on: v_n = -a2 dy_n - a1 (y_n - r_n) - a0 z_n."""
        if self.k is None:
            return np.zeros(0)
        a0, a1, a2 = self.P("a_n")
        y_n, dy_n, r_n = t.q[self.k], t.dq[self.k], self.P("redundancy_ref")
        z_prev = self.state(x, "z_n")
        z_n = z_prev + self.P("Ts") * (y_n - r_n)
        v_n = -a2 * dy_n - a1 * (y_n - r_n) - a0 * z_n
        self._extra = {"z_prev": z_prev, "z_n": z_n, "diag": {"redundancy": y_n, "dredundancy": dy_n,
                                                            "redundancy_ref": r_n, "v_n": v_n}}
        return np.array([v_n])

    def extra_next(self, hold: bool) -> dict:
        if self.k is None:
            return {}
        return {"z_n": self._extra["z_prev"] if hold else self._extra["z_n"]}

    def extra_diag(self) -> dict:
        return self._extra.get("diag", {}) if self.k is not None else {}

    def output_rows(self, t, g):
        """The translational rows (core) and the rotational rows (21'), (22'), (25') with their
        J_hat-dot dq; SINGULAR also beyond rot_error_max."""
        J_t, Jd_t, Jd_w, dq = t.J_t, t.Jd_dq[:3], t.Jd_dq[3:], t.dq
        Jh_t, Jhdq_t, Jhd_t = translational_rows(g, J_t, Jd_t)
        sig, dsig, ddsig = self.quat.derivs(g.th)
        om_s, dom_s = _vee(dsig @ sig.T), _vee(ddsig @ sig.T)
        R_de = sig.T @ t.R_e
        eta = 0.5 * np.sqrt(max(1 + np.trace(R_de), 0.0))
        eps = 2 * _vee(R_de) / (4 * max(eta, ETA_MIN))
        s_half = np.linalg.norm(eps) if eta >= 0.5 else 0.5 * np.sqrt(max(3 - np.trace(R_de), 0.0))
        rot_error = 2 * np.arctan2(s_half, eta)  # as codegen/orientation_path.py: rotation_angle
        A = eta * np.eye(3) - _skew(eps)
        om_e = t.J_w @ dq
        w_de = sig.T @ (om_e - om_s * g.th_dot)
        dzeta = A @ w_de
        dth_ddq = g.s[1] @ J_t / g.den  # (14) as a row: theta-dot* = dth_ddq dq
        th_dd = theta_ddot(g, Jd_t)
        dw_de = (-sig.T @ np.cross(om_s * g.th_dot, om_e - om_s * g.th_dot)
                 + sig.T @ (Jd_w - dom_s * g.th_dot ** 2 - om_s * th_dd))
        deps, deta = 0.5 * A @ w_de, -0.5 * eps @ w_de
        J_hat = np.vstack([Jh_t, A @ sig.T @ (t.J_w - np.outer(om_s, dth_ddq))])
        Jhat_dq = np.concatenate([Jhdq_t, dzeta])
        Jhat_dot_dq = np.concatenate([Jhd_t, (deta * np.eye(3) - _skew(deps)) @ w_de + A @ dw_de])
        diag = {"zeta": 2 * eps, "dzeta": dzeta, "rot_error": rot_error}
        if self.k is not None:  # y_n = q_k: its row of J_hat is e_k, of J_hat-dot dq zero
            J_hat = np.vstack([J_hat, np.eye(len(dq))[self.k]])
            Jhat_dq, Jhat_dot_dq = np.append(Jhat_dq, dq[self.k]), np.append(Jhat_dot_dq, 0.0)
        return Output(J_hat, Jhat_dq, Jhat_dot_dq, positions=[g.yhat, 2 * eps], regular=rot_error < self.P("rot_error_max"),
                      diag=diag)

    def contact_force(self, t, f):
        """The contact force in world axes: the sensor's, without the payload's weight."""
        return t.R_e @ f[:3] - self.P("payload_mass") * np.array([0.0, 0.0, -self.arm.p["g"]])

    def forces(self, t, g, out, f):
        """The sensor's wrench at the flange in world axes for (30); (34) J_hat^-T J^T of the
        contact's, without the payload's weight: forces along the frame, torques tau_r."""
        R_e, P = t.R_e, self.P
        weight = P("payload_mass") * np.array([0.0, 0.0, -self.arm.p["g"]])
        w_raw = np.concatenate([R_e @ f[:3], R_e @ f[3:]])
        w_contact = w_raw - np.concatenate([weight, np.cross(R_e @ P("payload_com"), weight)])
        f_all = solve(out.J_hat.T, t.J.T @ w_contact)
        return t.J.T @ w_raw, [f_all[:3], f_all[3:6]]  # (a 7-joint arm: the extra output takes no force)
