"""Every status bit of the generated step: the case that raises it, the bit, a finite output
and the documented safe output (tau_safe = n(q, 0) - d_safe dq, saturated), and the
runtime's fault policy (Controller on_fault, Simulation stops and says why)."""
from __future__ import annotations

import numpy as np
import pytest

from pfcgen.runtime.controller import Controller, ControllerFault, ControllerFaultWarning
from pfcgen.runtime.library import CFunction, Layout, fault_mask, meta, status_names
from pfcgen.runtime.path import Path
from pfcgen.runtime.simulate import Simulation

X, D, P, R = (Layout(n) for n in ("x", "diag", "p_ctrl", "ref"))
BITS = {n: 1 << b["bit"] for n, b in meta()["status_bits"].items()}
FAULT = fault_mask()
Q_NOM = np.full(3, 0.6)  # the sanitizer's replacement for a non-finite q (delta_robot.nominal_q)


class Step:
    """pfc_step with a consistent state at a point of `path` (plus an offset)."""

    def __init__(self, robot, path, theta, offset=(0.0, 0.0, 0.0)):
        self.robot, self.path = robot, path
        self.f = CFunction("pfc_step")
        self.init = CFunction("pfc_init")
        self.table = path.table()
        self.p = P.nominal()
        self.q = robot.ik(path.evaluate(theta) + np.asarray(offset))
        self.dq = np.zeros(3)
        self.f_meas = np.zeros(3)
        self.ref = np.zeros(R.size)
        t = self.table
        x0, st = self.init.evaluate(self.q, self.p, t["path_knots"], t["path_arclen"], t["path_coeffs"],
                                    t["path_info"])
        self.x = x0
        self.ref[0] = x0[X.index("eta1")]
        self.p_robot = robot.p.copy()

    def __call__(self, q=None, dq=None, f=None, x=None, ref=None, p=None, p_robot=None):
        t = self.table
        args = [self.q if q is None else q, self.dq if dq is None else dq, self.f_meas if f is None else f,
                self.x if x is None else x, self.ref if ref is None else ref, self.p if p is None else p,
                self.p_robot if p_robot is None else p_robot,
                t["path_knots"], t["path_arclen"], t["path_coeffs"], t["path_info"]]
        tau, x_next, diag = self.f.evaluate(*args)
        assert np.all(np.isfinite(tau)) and np.all(np.isfinite(x_next)) and np.all(np.isfinite(diag))
        return tau, x_next, diag, int(diag[D.index("status")])

    def safe(self, q, dq, with_gravity=True, p=None):
        p = self.p if p is None else p
        g = self.robot.bias(q, np.zeros(3)) if with_gravity else np.zeros(3)
        tmax = p[P.index("tau_max")]
        return np.clip(g - p[P.index("d_safe")] * dq, -tmax, tmax)


@pytest.fixture
def at_path(robot, complex_path):
    s = Step(robot, complex_path, 0.15, offset=(0.0, 0.002, -0.001))
    s.dq = np.array([0.01, -0.02, 0.015])
    return s


def test_nominal_step_has_no_status_bit(at_path):
    _, _, _, status = at_path()
    assert status & ~BITS["TAU_SATURATED"] == 0, status_names(status)


INPUTS = [("q", 3), ("dq", 3), ("f", 3), ("ref", R.size), ("p", P.size), ("p_robot", Layout("p_robot").size)]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e200])
@pytest.mark.parametrize("name,size", INPUTS)
def test_nonfinite_input_gives_the_safe_output(at_path, name, size, bad):
    s = at_path
    nominal = {"q": s.q, "dq": s.dq, "f": s.f_meas, "ref": s.ref, "p": s.p, "p_robot": s.p_robot}[name]
    for i in range(size):
        v = nominal.copy()
        v[i] = bad
        tau, x_next, _, status = s(**{name: v})
        assert status & BITS["NONFINITE_INPUT"], (name, i)
        # the sanitizer replaces each bad entry: q by the nominal configuration, dq by 0
        q = np.where(np.arange(3) == i, Q_NOM, s.q) if name == "q" else s.q
        dq = np.where(np.arange(3) == i, 0.0, s.dq) if name == "dq" else s.dq
        np.testing.assert_allclose(tau, s.safe(q, dq), rtol=1e-9, atol=1e-9, err_msg=f"{name}[{i}]")
        # no usable measurement: the path state is held
        for e in ("theta_star", "e_perp", "eta1"):
            np.testing.assert_array_equal(x_next[X.slice(e)], s.x[X.slice(e)])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nonfinite_state_is_reset_and_gives_the_safe_output(at_path, bad):
    s = at_path
    for i in range(X.size):
        x = s.x.copy()
        x[i] = bad
        tau, x_next, _, status = s(x=x)
        assert status & BITS["STATE_RESET"], i
        np.testing.assert_allclose(tau, s.safe(s.q, s.dq), rtol=1e-9, atol=1e-9)
        assert np.all(np.abs(x_next) < 1e3)


def _fk_boundary(robot):
    """Bisection between a configuration with and one without a real forward kinematics."""
    fk = CFunction("fk")
    q_ok, q_bad = Q_NOM, np.array([0.0, 1.5, 1.5])
    assert fk.evaluate(q_bad)[1][0] < 0 <= fk.evaluate(q_ok)[1][0]
    a, b = 0.0, 1.0
    for _ in range(60):
        m = (a + b) / 2
        a, b = (m, b) if fk.evaluate(q_ok + m * (q_bad - q_ok))[1][0] >= 0 else (a, m)
    return q_ok, q_bad, a


def test_fk_without_real_solution_gives_damping_only(robot, at_path):
    q_ok, q_bad, _ = _fk_boundary(robot)
    tau, x_next, _, status = at_path(q=q_bad)
    assert status & FAULT == BITS["FK_NO_SOLUTION"], status_names(status)
    np.testing.assert_allclose(tau, at_path.safe(q_bad, at_path.dq, with_gravity=False), atol=1e-12)
    np.testing.assert_array_equal(x_next[X.slice("theta_star")], at_path.x[X.slice("theta_star")])


def test_singular_jacobian_near_the_fk_boundary(robot, complex_path):
    q_ok, q_bad, t = _fk_boundary(robot)
    q = q_ok + (t - 1e-9) * (q_bad - q_ok)  # h(q) exists, J nearly singular (cond ~ 2e4)
    s = Step(robot, complex_path, 0.15)
    tau, _, diag, status = s(q=q)
    assert diag[D.index("hadamard")] < s.p[P.index("hadamard_min")]
    assert status & BITS["SINGULAR"] and not status & BITS["FK_NO_SOLUTION"], status_names(status)
    np.testing.assert_allclose(tau, s.safe(q, s.dq), rtol=1e-6, atol=1e-6)
    # a little further inside the workspace J is regular again
    q = q_ok + (t - 1e-2) * (q_bad - q_ok)
    _, _, diag, status = s(q=q)
    assert diag[D.index("hadamard")] > s.p[P.index("hadamard_min")] and not status & BITS["SINGULAR"]


def test_singular_threshold_is_a_parameter(at_path):
    p = at_path.p.copy()
    _, _, diag, _ = at_path()
    p[P.index("hadamard_min")] = diag[D.index("hadamard")] * 1.001
    tau, _, _, status = at_path(p=p)
    assert status & BITS["SINGULAR"]
    np.testing.assert_allclose(tau, at_path.safe(at_path.q, at_path.dq), rtol=1e-9)


@pytest.mark.parametrize("depth,outside", [(0.5, False), (0.85, False), (0.95, True), (1.05, True), (1.3, True)])
def test_alpha_near_and_beyond_the_centre_of_curvature(robot, depth, outside):
    """y = sigma + depth rho n (n the principal normal, rho the radius of curvature at theta)
    has alpha = depth (12); depth > 1 lies beyond the centre of curvature. On a circle (nearly
    constant curvature) no other foot point has alpha < alpha_max either."""
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    notch_path = Path.from_points(np.stack([0.1 * np.cos(a), 0.1 * np.sin(a), np.full_like(a, 0.14)], 1), closed=True)
    th = 0.25
    s0, s1, s2 = (notch_path.evaluate(th, k) for k in range(3))
    a_perp = s2 - (s2 @ s1) / (s1 @ s1) * s1
    kappa = np.linalg.norm(a_perp) / (s1 @ s1)
    y = s0 + depth / kappa * a_perp / np.linalg.norm(a_perp)
    s = Step(robot, notch_path, th)
    q = robot.ik(y)
    x = s.x.copy()
    x[X.index("theta_star")] = th
    tau, _, diag, status = s(q=q, x=x)
    if depth < 1:
        assert diag[D.index("alpha")] == pytest.approx(depth, abs=1e-6)
    assert bool(status & BITS["OUTSIDE_NEIGHBOURHOOD"]) == outside
    assert status & FAULT == (BITS["OUTSIDE_NEIGHBOURHOOD"] if outside else 0)
    if outside:
        np.testing.assert_allclose(tau, s.safe(q, s.dq), rtol=1e-9, atol=1e-9)


def test_newton_not_converged_in_its_budget_then_recovers(robot, complex_path):
    s = Step(robot, complex_path, 0.30)
    x = s.x.copy()
    x[X.index("theta_star")] = 0.15  # 0.15 away; 4 iterations of at most theta_step_max = 0.02
    _, x1, diag, status = s(x=x)
    assert status & BITS["NEWTON_NOT_CONVERGED"] and not status & FAULT
    assert x1[X.index("theta_star")] == pytest.approx(0.15 + 4 * 0.02, abs=1e-12)
    for _ in range(3):
        _, x1, diag, status = s(x=x1)
    assert not status & BITS["NEWTON_NOT_CONVERGED"]
    assert x1[X.index("theta_star")] == pytest.approx(0.30, abs=1e-9)


@pytest.mark.parametrize("end", ["start", "end"])
def test_path_end_of_an_open_path_holds_the_integrators(robot, complex_path, end):
    th = complex_path.theta_0 if end == "start" else complex_path.theta_end
    sign = -1.0 if end == "start" else 1.0
    t = complex_path.evaluate(th, 1)
    s = Step(robot, complex_path, th, offset=sign * 0.01 * t / np.linalg.norm(t))
    x = s.x.copy()
    x[X.slice("z")] = (1e-4, 2e-4, 3e-4)
    ref = s.ref.copy()
    ref[0] = complex_path.length / 2  # the reference pulls along the path: e_eta != 0
    _, x1, diag, status = s(x=x, ref=ref)
    assert status & BITS["PATH_END"] and not status & FAULT, status_names(status)
    assert diag[D.index("theta_star")] == th
    np.testing.assert_array_equal(x1[X.slice("z")], x[X.slice("z")])


def test_closed_path_has_no_end(robot, closed_path):
    s = Step(robot, closed_path, closed_path.theta_end - 1e-9)
    _, _, _, status = s()
    assert not status & BITS["PATH_END"]


def test_saturation_limits_every_drive_force(at_path):
    p = at_path.p.copy()
    p[P.index("tau_max")] = 1.0
    x = at_path.x.copy()
    x[X.slice("z")] = (1e-4, 2e-4, 3e-4)
    tau, x1, _, status = at_path(p=p, x=x)
    assert status & BITS["TAU_SATURATED"] and not status & FAULT
    assert np.max(np.abs(tau)) == 1.0
    np.testing.assert_array_equal(x1[X.slice("z")], x[X.slice("z")])  # anti-windup


def test_saturation_of_the_safe_output(at_path):
    dq = np.array([100.0, -100.0, 1e120])  # damping 50 N s/m: far beyond tau_max
    q = at_path.q.copy()
    q[0] = np.nan
    tau, _, _, status = at_path(q=q, dq=dq)
    assert status & BITS["NONFINITE_INPUT"] and status & BITS["TAU_SATURATED"]
    np.testing.assert_array_equal(tau, [-400.0, 400.0, -400.0])


def test_frame_reinit_when_e_perp_is_parallel_to_e_par(at_path):
    _, _, diag, _ = at_path()
    x = at_path.x.copy()
    x[X.slice("e_perp")] = diag[D.slice("e_par")]
    _, x1, diag1, status = at_path(x=x)
    assert status & BITS["FRAME_REINIT"] and not status & FAULT
    e = x1[X.slice("e_perp")]
    assert abs(np.linalg.norm(e) - 1) < 1e-14 and abs(e @ diag1[D.slice("e_par")]) < 1e-14


def test_numerical_breakdown_of_the_law(at_path):
    """v_coulomb = 0 makes tanh(dq / v_coulomb) = 0/0 in n(q, dq): the law is NaN."""
    pr = at_path.p_robot.copy()
    pr[Layout("p_robot").index("v_coulomb")] = 0.0
    tau, _, _, status = at_path(dq=np.zeros(3), p_robot=pr)
    assert status & FAULT == BITS["NUMERICAL"], status_names(status)
    # the safe output n(q, 0) has no friction term: plain gravity compensation
    np.testing.assert_allclose(tau, at_path.safe(at_path.q, np.zeros(3)), rtol=1e-12)


def test_status_bits_are_documented_in_the_header():
    from pfcgen.runtime.library import robot_dir

    header = (robot_dir("delta") / "delta.h").read_text()
    for name, b in meta()["status_bits"].items():
        assert f"#define DELTA_STATUS_{name} (1u << {b['bit']})" in header
    assert f"#define DELTA_STATUS_FAULT_MASK {FAULT}u" in header


# -- runtime policy -----------------------------------------------------------------------------

def _controller_at(robot, path, **kw):
    ctrl = Controller(robot, path, **kw)
    q = robot.ik(path.evaluate(0.15))
    ctrl.reset(q)
    return ctrl, q


def test_controller_raises_on_fault_with_the_reason(robot, complex_path):
    ctrl, q = _controller_at(robot, complex_path, on_fault="raise")
    ctrl.step(q, np.zeros(3))
    with pytest.raises(ControllerFault, match=r"step 2: NONFINITE_INPUT \(NaN or Inf"):
        ctrl.step(q, np.array([np.nan, 0.0, 0.0]))
    assert np.all(np.isfinite(ctrl.diag))


def test_controller_holds_and_warns_once_per_fault_episode(robot, complex_path):
    ctrl, q = _controller_at(robot, complex_path)
    bad = np.array([np.inf, 0.0, 0.0])
    with pytest.warns(ControllerFaultWarning, match="NONFINITE_INPUT"):
        tau = ctrl.step(bad, np.zeros(3)).copy()
    assert ctrl.faulted and "NONFINITE_INPUT" in ctrl.fault_reason
    np.testing.assert_allclose(tau, robot.bias(np.where([True, False, False], Q_NOM, bad), np.zeros(3)), rtol=1e-9)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ctrl.step(bad, np.zeros(3))  # same episode: no second warning
        ctrl.step(q, np.zeros(3))
    assert not ctrl.faulted


def test_simulation_stops_at_a_fault_and_says_why():
    """alpha_max = 0.05 on the built-in free-space run: its second curve (radius 0.05 m) with the
    start offset of 12 mm leaves the (shrunken) feasible neighbourhood."""
    from pfcgen.runtime.simulate import summary

    sim = Simulation({"control": {"alpha_max": 0.05}}, progress=False)
    log = sim.run()
    assert log["stopped"].startswith("t = ") and "OUTSIDE_NEIGHBOURHOOD" in log["stopped"]
    assert len(log["t"]) < 4500 and log["status"][-1] & BITS["OUTSIDE_NEIGHBOURHOOD"]
    assert not np.any(log["status"][:-1] & FAULT)
    assert "OUTSIDE_NEIGHBOURHOOD" in summary(log)["stopped"]
    with pytest.warns(ControllerFaultWarning, match="OUTSIDE_NEIGHBOURHOOD"):
        held = Simulation({"control": {"alpha_max": 0.05}}, progress=False, on_fault="hold").run()
    assert len(held["t"]) == 4500 and held["stopped"] == "" and np.all(np.isfinite(held["tau"]))
