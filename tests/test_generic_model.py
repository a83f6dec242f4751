"""The feedback law (30) is generic over the model: a second fully actuated model, a point mass
with one orientation angle (m = 4, m_r = 1, L = diag(E, 1) of (25)), is linearised exactly too."""
from __future__ import annotations

import casadi as ca
import numpy as np

from pfcgen.codegen.feedback_law import feedback_law
from pfcgen.codegen.model import Model, lagrange_dynamics
from pfcgen.runtime.path import Path
from test_linearisation import _project, _transport, second_derivative


def point_mass_with_yaw():
    q, dq = ca.SX.sym("q", 4), ca.SX.sym("dq", 4)
    p = ca.SX.sym("p", 3)  # mass, inertia, gravity
    T = 0.5 * p[0] * ca.sumsqr(dq[:3]) + 0.5 * p[1] * dq[3] ** 2
    V = p[0] * p[2] * q[2]
    model = Model(name="point", q=q, dq=dq, params=p, h=q, J=ca.SX.eye(4), D=None, n=None,
                  aux=ca.SX(0, 1), aux_value=ca.SX(0, 1), aux_rate=ca.SX(0, 4), valid=ca.SX(1), m_t=3)
    tau_f = 0.5 * dq + 0.3 * ca.tanh(dq / 0.01)
    model.D, model.n = lagrange_dynamics(q, dq, T, V, tau_f, model.time_derivative, model.total_gradient)
    return model


def test_law_is_generic_and_exact_for_a_model_with_orientation(rng):
    model = point_mass_with_yaw()
    assert model.m_r == 1
    pts = [[0.0, 0.0, 0.1], [0.05, 0.02, 0.11], [0.1, 0.0, 0.13], [0.15, -0.03, 0.12], [0.2, 0.0, 0.1]]
    path = Path.from_points(pts)
    c, ths, th = ca.SX.sym("c", 15), ca.SX.sym("theta_s"), ca.SX.sym("theta")
    e, v, f = ca.SX.sym("e_perp", 3), ca.SX.sym("v", 4), ca.SX.sym("f", 4)
    law = feedback_law(model, c, ths, th, e, v, f)
    assert law["J_hat"].shape == (4, 4)
    F = ca.Function("law", [model.q, model.dq, model.params, c, ths, th, e, v, f], [law["tau"]])
    tau_sym = ca.SX.sym("tau", 4)
    ddq = ca.Function("ddq", [model.q, model.dq, model.params, tau_sym, f], [model.ddq(tau_sym, f)])
    params = np.array([1.3, 0.02, 9.81])
    for _ in range(5):
        th0 = rng.uniform(0.05, path.theta_end - 0.05)
        y = path.evaluate(th0) + rng.uniform(-3e-3, 3e-3, 3)
        th0 = _project(path, y, th0)
        s, _ = path.segment_of(th0)
        e_par = path.evaluate(th0, 1) / np.linalg.norm(path.evaluate(th0, 1))
        e0 = np.cross(e_par, rng.normal(size=3))
        e0 /= np.linalg.norm(e0)
        q = np.r_[y, rng.uniform(-1, 1)]
        dq = rng.uniform(-0.2, 0.2, 4)
        vv, ff = rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 4)
        tau = np.asarray(F(q, dq, params, path.coeffs[s].reshape(-1), path.knots[s], th0, e0, vv, ff)).ravel()
        acc = np.asarray(ddq(q, dq, params, tau, ff)).ravel()

        def y_hat(t):
            qt = q + dq * t + 0.5 * acc * t * t
            th = _project(path, qt[:3], th0)
            et = _transport(path, e0, th0, th)
            ep = path.evaluate(th, 1) / np.linalg.norm(path.evaluate(th, 1))
            d = qt[:3] - path.evaluate(th)
            return np.array([path.arc_length_at(th), et @ d, np.cross(ep, et) @ d, qt[3]])

        got = second_derivative(y_hat, 2.5e-4)
        assert np.max(np.abs(got - vv)) < 1e-6 * max(1.0, np.max(np.abs(vv)))
