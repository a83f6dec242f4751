"""Every status bit of the generated step: the case that raises it, the bit, a finite output
and the documented safe output (tau_safe = n(q, 0) - d_safe dq, saturated), and the
runtime's fault policy (Controller on_fault, Simulation stops and says why). The generic
properties run for every generated robot (`robot`); the DELTA's forward kinematics
boundary and the arm's singularities, 180 degrees of rotation error and a bad orientation
table are robot-specific."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pfcgen.runtime.controller import Controller
from pfcgen.runtime.errors import ControllerFault, ControllerFaultWarning
from pfcgen.runtime.library import CFunction, Layout, fault_mask, generated_robots, meta, status_names
from pfcgen.runtime.path import Path
from pfcgen.runtime.sim.delta import COMPLEX_PATH
from pfcgen.runtime.sim.simulation import Simulation

X, D, P, R = (Layout(n) for n in ("x", "diag", "p_ctrl", "ref"))  # the DELTA's
BITS = {n: 1 << b["bit"] for n, b in meta()["status_bits"].items()}
FAULT = fault_mask()
Q_NOM = np.full(3, 0.6)  # the sanitizer's replacement for a non-finite q (delta_robot.nominal_q)


@lru_cache(maxsize=None)
def _pose_samples(robot_name, path):
    from pfcgen.runtime.robot import load_robot
    return load_robot(robot_name).path_joints(path, 60)


def configuration(robot, path, theta, offset=(0.0, 0.0, 0.0), rotation=None):
    """q with the tool at path(theta) + offset; an arm's tool in the path's orientation at theta
    (times `rotation`), by IK from the nearest of 60 poses solved along the path."""
    y = path.evaluate(theta) + np.asarray(offset)
    if not robot.lib.m_r:
        return robot.ik(y)
    th, qs = _pose_samples(robot.name, path)
    R_d = path.orientation(theta) @ (np.eye(3) if rotation is None else rotation)
    return robot.ik(y, R_d, qs[int(np.argmin(np.abs(th - theta)))])


class Step:
    """pfc_step of `robot` with a consistent state at a point of `path` (plus an offset)."""

    def __init__(self, robot, path, theta, offset=(0.0, 0.0, 0.0), q=None):
        self.robot, self.path, lib = robot, path, robot.lib
        self.lib = lib
        self.X, self.D, self.P, self.R = (Layout(n, lib) for n in ("x", "diag", "p_ctrl", "ref"))
        self.bits = {n: 1 << b["bit"] for n, b in lib.meta["status_bits"].items()}
        self.fault = lib.fault_mask
        self.q_nom = np.array(lib.meta["robot"]["nominal_q"])
        self.f = CFunction("pfc_step", lib)
        self.init = CFunction("pfc_init", lib)
        self.table = path.table()
        self.p = self.P.nominal()
        self.q = configuration(robot, path, theta, offset) if q is None else np.asarray(q, dtype=float)
        self.dq = np.zeros(lib.m)
        self.f_meas = np.zeros(lib.f_size)
        self.ref = np.zeros(self.R.size)
        ins = {"q": self.q, "p_ctrl": self.p, **self.table}
        x0, st = self.init.evaluate(*[ins[n] for n in self.init.input_names])
        self.x = x0
        self.ref[0] = x0[self.X.index("eta1")]
        self.p_robot = robot.p.copy()

    def __call__(self, q=None, dq=None, f=None, x=None, ref=None, p=None, p_robot=None, table=None):
        given = {"q": q, "dq": dq, "f_meas": f, "x": x, "ref": ref, "p_ctrl": p, "p_robot": p_robot}
        own = {"q": self.q, "dq": self.dq, "f_meas": self.f_meas, "x": self.x, "ref": self.ref, "p_ctrl": self.p,
               "p_robot": self.p_robot, **self.table, **(table or {})}
        args = [own[n] if given.get(n) is None else given[n] for n in self.f.input_names]
        tau, x_next, diag = self.f.evaluate(*args)
        assert np.all(np.isfinite(tau)) and np.all(np.isfinite(x_next)) and np.all(np.isfinite(diag))
        return tau, x_next, diag, int(diag[self.D.index("status")])

    def safe(self, q, dq, with_gravity=True, p=None):
        p = self.p if p is None else p
        g = self.robot.bias(q, np.zeros(self.lib.m)) if with_gravity else np.zeros(self.lib.m)
        tmax = p[self.P.slice("tau_max")]
        return np.clip(g - p[self.P.index("d_safe")] * dq, -tmax, tmax)

    def names(self, status):
        return status_names(status, self.lib)


_PATHS: dict = {}


def main_path(robot):
    """The robot's free-space path: the DELTA's of Sec. V-C, the arm's pose path."""
    if robot.name not in _PATHS:
        if robot.lib.m_r:
            from pfcgen.runtime.sim.arm import arm_free_space_path
            _PATHS[robot.name] = arm_free_space_path(robot)
        else:
            _PATHS[robot.name] = Path.from_points(COMPLEX_PATH)
    return _PATHS[robot.name]


def circle_path(robot, radius=0.1):
    """A closed circle in a horizontal plane: the DELTA's about (0, 0, 0.14), an arm's about its
    nominal tool position with the nominal tool rotation held."""
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    pts = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros_like(a)], 1)
    if not robot.lib.m_r:
        return Path.from_points(pts + [0.0, 0.0, 0.14], closed=True)
    y0, R0 = robot.pose(robot.nominal_q)
    return Path.from_poses(pts + y0, [Rotation.from_matrix(R0).as_quat()] * len(a), closed=True)


DQ = (0.01, -0.02, 0.015, 0.02, -0.01, 0.03)  # joint velocities of the operating point (first m)


@pytest.fixture
def at_path(robot):
    s = Step(robot, main_path(robot), 0.15, offset=(0.0, 0.002, -0.001))
    s.dq = np.array(DQ[: robot.lib.m])
    return s


def test_nominal_step_has_no_status_bit(at_path):
    _, _, _, status = at_path()
    assert status & ~at_path.bits["TAU_SATURATED"] == 0, at_path.names(status)


INPUTS = ["q", "dq", "f", "ref", "p", "p_robot"]  # f: the DELTA's force, an arm's wrench in the sensor frame


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e200])
@pytest.mark.parametrize("name", INPUTS)
def test_nonfinite_input_gives_the_safe_output(at_path, name, bad):
    s = at_path
    nominal = {"q": s.q, "dq": s.dq, "f": s.f_meas, "ref": s.ref, "p": s.p, "p_robot": s.p_robot}[name]
    m = s.lib.m
    # p_ctrl's force profile table is checked where the step reads it (test_profile_entry_read_...)
    n = s.P.index("f_profile") if name == "p" and "f_profile" in s.P.entries else nominal.size
    for i in range(n):
        v = nominal.copy()
        v[i] = bad
        tau, x_next, _, status = s(**{name: v})
        assert status & s.bits["NONFINITE_INPUT"], (name, i)
        # the sanitizer replaces each bad entry: q by the nominal configuration, dq by 0
        q = np.where(np.arange(m) == i, s.q_nom, s.q) if name == "q" else s.q
        dq = np.where(np.arange(m) == i, 0.0, s.dq) if name == "dq" else s.dq
        np.testing.assert_allclose(tau, s.safe(q, dq), rtol=1e-9, atol=1e-9, err_msg=f"{name}[{i}]")
        # no usable measurement: the path state is held
        for e in ("theta_star", "e_perp", "eta1"):
            np.testing.assert_array_equal(x_next[s.X.slice(e)], s.x[s.X.slice(e)])


def test_zoh_in_p_ctrl_is_taken_only_for_the_parameters_it_was_computed_for(at_path):
    """Compliance mode with impedance states and a measured force: p_ctrl's zoh as the
    Controller fills it in (pfc_zoh) gives the step's own ZOH bit for bit; after a change of an
    impedance parameter (a stale zoh), the step computes the ZOH of the new parameters itself."""
    s = at_path
    ctrl = Controller(s.robot, s.path, mode="compliance", check_workspace=False)
    p = ctrl.p_ctrl.copy()
    key = np.concatenate([p[s.P.slice(n)] for n in ("m_d", "d_d", "k_d", "m_r_d", "d_r_d", "k_r_d", "Ts")
                          if n in s.P.entries])
    np.testing.assert_array_equal(p[s.P.slice("zoh_for")], key)
    assert np.any(p[s.P.slice("zoh")] != 0)
    x = s.x.copy()
    x[s.X.slice("w")], x[s.X.slice("dw")] = [1e-4, -2e-4, 3e-4], [1e-3, 2e-3, -1e-3]
    f = np.resize([1.5, -2.0, 0.5, 0.01, -0.02, 0.03], s.lib.f_size)

    def step(p):
        return s(p=p, x=x, f=f)[:3]

    def computed(p):
        p = p.copy()
        p[s.P.slice("zoh_for")] = 0.0
        return step(p)

    for a, b in zip(step(p), computed(p)):
        np.testing.assert_array_equal(a, b)
    stale = p.copy()
    stale[s.P.index("k_d") + 1] *= 2.0  # zoh, zoh_for are now for the old k_d
    for a, b in zip(step(stale), computed(stale)):
        np.testing.assert_array_equal(a, b)
    w_next = s.X.slice("dw")
    assert np.any(step(stale)[1][w_next] != step(p)[1][w_next])  # the new k_d acts


@pytest.mark.parametrize("case", ["gain", "impedance"])
def test_finite_inputs_with_overflowing_outputs_give_the_vms_replaced_outputs(at_path, case):
    """Finite inputs within +-1e150 whose step overflows (a gain of 1e150 on an integrator state
    of 1e150; an impedance state of 1e150 in compliance mode, whose ZOH update of dw goes beyond
    +-1e150 and is replaced by the carried dw): the C guard's rare branch
    (pfc_output_clean after one sum over the outputs) gives the numbers of CasADi's VM, which
    replaces entry by entry, finite, also with x_next written over x (the runtime's aliasing)."""
    from pfcgen.runtime.tools.bench import vm_function

    s = at_path
    x, p = s.x.copy(), s.p.copy()
    if case == "gain":
        x[s.X.slice("z")] = 1e150
        p[s.P.slice("a_eta")] = 1e150
    else:
        x[s.X.slice("w")] = [1e150, 0.0, 0.0]
        x[s.X.slice("dw")] = [0.25, 0.0, 0.0]
        p[s.P.index("mode")] = 1.0
    own = {"q": s.q, "dq": s.dq, "f_meas": s.f_meas, "x": x, "ref": s.ref, "p_ctrl": p, "p_robot": s.p_robot,
           **s.table}
    args = [own[n] for n in s.f.input_names]
    vm = [np.asarray(o, dtype=float).ravel() for o in vm_function(s.robot.name).call(args)]
    aliased = CFunction("pfc_step", s.lib)
    aliased.alias("x_next", "x")
    for f in (s.f, aliased):
        out = f.evaluate(*args)
        for a, b, name in zip(out, vm, ("tau", "x_next", "diag")):
            assert np.all(np.isfinite(a)), name
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=0, err_msg=name)


@pytest.mark.parametrize("entry", ["force", "torque"])
def test_nonfinite_force_in_compliance_mode_holds_integrators_and_impedance(at_path, entry):
    """Compliance mode with non-zero integrator and impedance states: NaN in the measured force
    (the DELTA's f_meas[1]) or wrench (an arm's force f_meas[1], torque f_meas[4], sensor frame)
    gives the safe output and holds every integrator and impedance state (translational and
    rotational); the next clean step moves them again."""
    s = at_path
    if entry == "torque" and s.lib.f_size < 6:
        pytest.skip("the DELTA measures a force only")
    p = s.p.copy()
    p[s.P.index("mode")] = 1.0
    x = s.x.copy()
    held = [e for e in ("z", "w", "dw", "z_r", "w_r", "dw_r") if e in s.X.entries]
    for k, e in enumerate(held):
        x[s.X.slice(e)] = 1e-4 * (k + 1) * np.array([1.0, -2.0, 3.0])
    f = np.zeros(s.lib.f_size)
    f[1 if entry == "force" else 4] = np.nan
    tau, x_next, _, status = s(f=f, x=x, p=p)
    assert status & s.fault == s.bits["NONFINITE_INPUT"], s.names(status)
    np.testing.assert_allclose(tau, s.safe(s.q, s.dq), rtol=1e-9, atol=1e-9)
    for e in held:
        np.testing.assert_array_equal(x_next[s.X.slice(e)], x[s.X.slice(e)], err_msg=e)
    _, x_clean, _, status = s(f=np.zeros(s.lib.f_size), x=x, p=p)
    assert not status & s.fault
    assert all(np.any(x_clean[s.X.slice(e)] != x[s.X.slice(e)]) for e in held)


def test_sanitizer_nominal_q_is_the_meta_one():
    """The DELTA's Q_NOM above is the nominal_q its meta reports (used for every robot)."""
    np.testing.assert_array_equal(meta()["robot"]["nominal_q"], Q_NOM)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nonfinite_state_is_reset_and_gives_the_safe_output(at_path, bad):
    s = at_path
    for i in range(s.X.size):
        x = s.x.copy()
        x[i] = bad
        tau, x_next, _, status = s(x=x)
        assert status & s.bits["STATE_RESET"], i
        np.testing.assert_allclose(tau, s.safe(s.q, s.dq), rtol=1e-9, atol=1e-9)
        assert np.all(np.abs(x_next) < 1e3)


N_COEF = 15  # path_coeffs: 3 axes x 5 powers per segment
TABLE_BAD = [np.nan, np.inf, -np.inf, 1e200]


def _table_case(s, name, i, bad, x=None):
    """One step with entry i of path table `name` replaced by `bad`: (tau, x_next, diag, status)."""
    t = s.table[name].copy()
    t[i] = bad
    return s(table={name: t}, x=x)


def _faulted_safe(s, out, x, what):
    tau, x_next, _, status = out
    assert status & s.bits["NONFINITE_INPUT"], (what, s.names(status))
    np.testing.assert_allclose(tau, s.safe(s.q, s.dq), rtol=1e-9, atol=1e-9, err_msg=str(what))
    for e in ("theta_star", "e_perp", "eta1"):  # no usable path: the path state held
        np.testing.assert_array_equal(x_next[s.X.slice(e)], x[s.X.slice(e)], err_msg=str(what))


@pytest.mark.parametrize("bad", TABLE_BAD)
@pytest.mark.parametrize("name", ["path_knots", "path_coeffs", "path_info", "path_arclen"])
def test_nonfinite_path_table_entry_gives_nonfinite_input_or_changes_nothing(at_path, name, bad):
    """Every entry of the path tables (the used segments and two past them): replaced by NaN,
    +-Inf or beyond +-BIG, either the step reports NONFINITE_INPUT with the safe output and the
    path state held, or (an entry the step does not read) every output is the untouched step's.
    The entries of theta*'s segment (its coefficients, both its knots) and path_info are read by
    every step; the arc-length table only where Newton leaves the segment (the next test)."""
    s = at_path
    base = s()
    seg = int(np.searchsorted(s.table["path_knots"], s.x[s.X.index("theta_star")], side="right") - 1)
    n_seg = int(s.table["path_info"][0])
    size = {"path_knots": n_seg + 3, "path_coeffs": N_COEF * (n_seg + 2), "path_arclen": n_seg + 3}.get(name, 5)
    read = {"path_knots": {seg, seg + 1}, "path_coeffs": set(range(N_COEF * seg, N_COEF * (seg + 1))),
            "path_arclen": set()}.get(name, set(range(5)))
    faulted = 0
    for i in range(min(size, s.table[name].size)):
        out = _table_case(s, name, i, bad)
        if out[3] & s.bits["NONFINITE_INPUT"]:
            _faulted_safe(s, out, s.x, (name, i))
            faulted += 1
        else:
            assert i not in read, (name, i, s.names(out[3]))
            for a, b in zip(out[:3], base[:3]):
                np.testing.assert_array_equal(a, b, err_msg=f"{name}[{i}]")
    assert faulted >= len(read)


@pytest.mark.parametrize("bad", TABLE_BAD)
def test_nonfinite_arc_length_entry_read_after_leaving_the_segment(at_path, bad):
    """theta*_{k-1} in the segment before the tool's: Newton leaves it and (38) reads the arc
    length at both knots; a non-finite one there gives NONFINITE_INPUT and the safe output."""
    s = at_path
    knots = s.table["path_knots"]
    seg = int(np.searchsorted(knots, s.x[s.X.index("theta_star")], side="right") - 1)
    assert seg >= 1
    x = s.x.copy()
    x[s.X.index("theta_star")] = knots[seg] - 0.2 * (knots[seg] - knots[seg - 1])
    base = s(x=x)
    assert not base[3] & s.fault, s.names(base[3])
    for i in (seg - 1, seg):
        _faulted_safe(s, _table_case(s, "path_arclen", i, bad, x=x), x, i)
    other = _table_case(s, "path_arclen", seg + 2, bad, x=x)
    for a, b in zip(other[:3], base[:3]):
        np.testing.assert_array_equal(a, b)


# -- the DELTA: forward kinematics without a real solution --------------------------------------

@pytest.fixture
def at_delta(delta, complex_path):
    s = Step(delta, complex_path, 0.15, offset=(0.0, 0.002, -0.001))
    s.dq = np.array([0.01, -0.02, 0.015])
    return s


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


def test_fk_without_real_solution_gives_damping_only(delta, at_delta):
    q_ok, q_bad, _ = _fk_boundary(delta)
    tau, x_next, _, status = at_delta(q=q_bad)
    assert status & FAULT == BITS["FK_NO_SOLUTION"], status_names(status)
    np.testing.assert_allclose(tau, at_delta.safe(q_bad, at_delta.dq, with_gravity=False), atol=1e-12)
    np.testing.assert_array_equal(x_next[X.slice("theta_star")], at_delta.x[X.slice("theta_star")])


def test_singular_jacobian_near_the_fk_boundary(delta, complex_path):
    q_ok, q_bad, t = _fk_boundary(delta)
    q = q_ok + (t - 1e-9) * (q_bad - q_ok)  # h(q) exists, J nearly singular (cond ~ 2e4)
    s = Step(delta, complex_path, 0.15)
    tau, _, diag, status = s(q=q)
    assert diag[D.index("hadamard")] < s.p[P.index("hadamard_min")]
    assert status & BITS["SINGULAR"] and not status & BITS["FK_NO_SOLUTION"], status_names(status)
    np.testing.assert_allclose(tau, s.safe(q, s.dq), rtol=1e-6, atol=1e-6)
    # a little further inside the workspace J is regular again
    q = q_ok + (t - 1e-2) * (q_bad - q_ok)
    _, _, diag, status = s(q=q)
    assert diag[D.index("hadamard")] > s.p[P.index("hadamard_min")] and not status & BITS["SINGULAR"]


# -- generic properties, every robot -------------------------------------------------------------

def test_singular_threshold_is_a_parameter(at_path):
    s = at_path
    p = s.p.copy()
    _, _, diag, _ = s()
    p[s.P.index("hadamard_min")] = diag[s.D.index("hadamard")] * 1.001
    tau, _, _, status = s(p=p)
    assert status & s.bits["SINGULAR"]
    np.testing.assert_allclose(tau, s.safe(s.q, s.dq), rtol=1e-9)


@pytest.mark.parametrize("depth,outside", [(0.5, False), (0.85, False), (0.95, True), (1.05, True), (1.3, True)])
def test_alpha_near_and_beyond_the_centre_of_curvature(robot, depth, outside):
    """y = sigma + depth rho n (n the principal normal, rho the radius of curvature at theta)
    has alpha = depth (12); depth > 1 lies beyond the centre of curvature. On a circle (nearly
    constant curvature) no other foot point has alpha < alpha_max either."""
    notch_path = circle_path(robot)
    th = 0.25
    s0, s1, s2 = (notch_path.evaluate(th, k) for k in range(3))
    a_perp = s2 - (s2 @ s1) / (s1 @ s1) * s1
    kappa = np.linalg.norm(a_perp) / (s1 @ s1)
    y = s0 + depth / kappa * a_perp / np.linalg.norm(a_perp)
    s = Step(robot, notch_path, th, offset=y - s0)
    q = s.q
    x = s.x.copy()
    x[s.X.index("theta_star")] = th
    tau, _, diag, status = s(q=q, x=x)
    if depth < 1:
        assert diag[s.D.index("alpha")] == pytest.approx(depth, abs=1e-6)
    assert bool(status & s.bits["OUTSIDE_NEIGHBOURHOOD"]) == outside
    assert status & s.fault == (s.bits["OUTSIDE_NEIGHBOURHOOD"] if outside else 0)
    if outside:
        np.testing.assert_allclose(tau, s.safe(q, s.dq), rtol=1e-9, atol=1e-9)


def test_newton_not_converged_in_its_budget_then_recovers(robot):
    s = Step(robot, main_path(robot), 0.30)
    x = s.x.copy()
    x[s.X.index("theta_star")] = 0.15  # 0.15 away; 4 iterations of at most theta_step_max = 0.02
    _, x1, diag, status = s(x=x)
    assert status & s.bits["NEWTON_NOT_CONVERGED"] and not status & s.fault, s.names(status)
    assert x1[s.X.index("theta_star")] == pytest.approx(0.15 + 4 * 0.02, abs=1e-12)
    for _ in range(3):
        _, x1, diag, status = s(x=x1)
    assert not status & s.bits["NEWTON_NOT_CONVERGED"]
    assert x1[s.X.index("theta_star")] == pytest.approx(0.30, abs=1e-9)


@pytest.mark.parametrize("end", ["start", "end"])
def test_path_end_of_an_open_path_holds_the_integrators(robot, end):
    path = main_path(robot)
    th = path.theta_0 if end == "start" else path.theta_end
    sign = -1.0 if end == "start" else 1.0
    t = path.evaluate(th, 1)
    s = Step(robot, path, th, offset=sign * 0.01 * t / np.linalg.norm(t))
    x = s.x.copy()
    x[s.X.slice("z")] = (1e-4, 2e-4, 3e-4)
    ref = s.ref.copy()
    ref[0] = path.length / 2  # the reference pulls along the path: e_eta != 0
    _, x1, diag, status = s(x=x, ref=ref)
    assert status & s.bits["PATH_END"] and not status & s.fault, s.names(status)
    assert diag[s.D.index("theta_star")] == th
    np.testing.assert_array_equal(x1[s.X.slice("z")], x[s.X.slice("z")])


def test_closed_path_has_no_end(robot, closed_path):
    path = closed_path if not robot.lib.m_r else circle_path(robot)
    s = Step(robot, path, path.theta_end - 1e-9)
    _, _, _, status = s()
    assert not status & s.bits["PATH_END"]


def test_saturation_limits_every_drive_force(at_path):
    s = at_path
    p = s.p.copy()
    p[s.P.slice("tau_max")] = 1.0
    x = s.x.copy()
    x[s.X.slice("z")] = (1e-4, 2e-4, 3e-4)
    tau, x1, _, status = s(p=p, x=x)
    assert status & s.bits["TAU_SATURATED"] and not status & s.fault
    assert np.max(np.abs(tau)) == 1.0
    np.testing.assert_array_equal(x1[s.X.slice("z")], x[s.X.slice("z")])  # anti-windup


def test_saturation_of_the_safe_output(at_path):
    s = at_path
    dq = np.resize([100.0, -100.0, 1e120], s.lib.m)  # damping 50 N s/m: far beyond tau_max
    q = s.q.copy()
    q[0] = np.nan
    tau, _, _, status = s(q=q, dq=dq)
    assert status & s.bits["NONFINITE_INPUT"] and status & s.bits["TAU_SATURATED"]
    tau_max = np.broadcast_to(s.p[s.P.slice("tau_max")], tau.shape)
    np.testing.assert_array_equal(tau, -np.sign(dq) * tau_max)  # the DELTA: [-400, 400, -400]


def test_frame_reinit_when_e_perp_is_parallel_to_e_par(at_path):
    s = at_path
    _, _, diag, _ = s()
    x = s.x.copy()
    x[s.X.slice("e_perp")] = diag[s.D.slice("e_par")]
    _, x1, diag1, status = s(x=x)
    assert status & s.bits["FRAME_REINIT"] and not status & s.fault
    e = x1[s.X.slice("e_perp")]
    assert abs(np.linalg.norm(e) - 1) < 1e-14 and abs(e @ diag1[s.D.slice("e_par")]) < 1e-14


def test_numerical_breakdown_of_the_law(at_path):
    """v_coulomb = 0 makes tanh(dq / v_coulomb) = 0/0 in n(q, dq): the law is NaN."""
    s = at_path
    pr = s.p_robot.copy()
    pr[Layout("p_robot", s.lib).index("v_coulomb")] = 0.0
    tau, _, _, status = s(dq=np.zeros(s.lib.m), p_robot=pr)
    assert status & s.fault == s.bits["NUMERICAL"], s.names(status)
    # the safe output n(q, 0) has no friction term: plain gravity compensation (an arm's step derives
    # it by the chain's Newton-Euler, s.safe by ADAM's bias: equal to rounding, 1e-15 N m on a zero)
    np.testing.assert_allclose(tau, s.safe(s.q, np.zeros(s.lib.m)), rtol=1e-12, atol=1e-12)


def test_status_bits_are_documented_in_the_header(robot):
    from pfcgen.runtime.library import robot_dir

    lib = robot.lib
    P_ = lib.meta["robot"]["macro_prefix"]
    header = (robot_dir(lib.name) / f"{lib.name}.h").read_text()
    for name, b in lib.meta["status_bits"].items():
        assert f"#define {P_}STATUS_{name} (1u << {b['bit']})" in header
    assert f"#define {P_}STATUS_FAULT_MASK {lib.fault_mask}u" in header
    assert lib.fault_mask == FAULT  # one status word for every robot


def test_status_bits_are_in_the_status_tables_of_the_docs(robot):
    from pfcgen.runtime.library import REPO

    for page in ("concepts.md", "reliability.md"):
        text = (REPO / "docs" / page).read_text()
        for name, b in robot.lib.meta["status_bits"].items():
            assert f"| {b['bit']} | {name} | {'yes' if b['fault'] else 'no'} |" in text, (page, name)


def test_joint_limit_warns_within_the_margin_of_an_arms_limit(robot):
    """JOINT_LIMIT (arms): clear while every joint is farther than joint_limit_margin from its URDF
    limits, set as soon as one is within it; a warning: no other bit and the output change. The
    DELTA has neither the bit nor the margin."""
    lib = robot.lib
    P = Layout("p_ctrl", lib)
    if not lib.m_r:
        assert "JOINT_LIMIT" not in lib.meta["status_bits"] and "joint_limit_margin" not in P.entries
        return
    assert lib.meta["status_bits"]["JOINT_LIMIT"]["bit"] == 12 and not lib.meta["status_bits"]["JOINT_LIMIT"]["fault"]
    s = Step(robot, main_path(robot), 0.15, offset=(0.0, 0.002, -0.001))
    bit = s.bits["JOINT_LIMIT"]
    lower, upper = np.array(robot.lower), np.array(robot.upper)
    d = min(np.min(s.q - lower), np.min(upper - s.q))  # the nearest limit

    def call(margin=None, q=None):
        p = s.p.copy()
        if margin is not None:
            p[P.index("joint_limit_margin")] = margin
        tau, _, _, status = s(q=q, p=p)
        return tau, status

    tau0, st0 = call()
    assert not st0 & bit and not st0 & s.fault  # the default margin (5 degrees) on the path
    tau_a, st_a = call(d - 1e-3)
    tau_b, st_b = call(d + 1e-3)
    assert not st_a & bit and st_b == st_a | bit
    np.testing.assert_array_equal(tau_a, tau_b)
    np.testing.assert_array_equal(tau0, tau_a)
    for k in (0, len(s.q) - 1):  # a joint moved within the default margin of a limit
        for limit, inward in ((upper[k], -1.0), (lower[k], 1.0)):
            q = s.q.copy()
            q[k] = limit + inward * 0.5 * P.nominal()[P.index("joint_limit_margin")]
            assert call(q=q)[1] & bit and not call(0.0, q=q)[1] & bit, (k, limit)


def test_joint_limit_margin_from_the_config_and_its_errors(robot):
    from pfcgen.runtime.errors import ConfigError, ControllerError
    from pfcgen.runtime.sim.experiment import controller_parameters

    cfg = {"simulation": {}, "guards": {"joint_limit_margin": 0.1}}
    if not robot.lib.m_r:
        with pytest.raises(ConfigError, match=r"^\[guards\] joint_limit_margin: robot 'delta' has no joint limits"):
            controller_parameters(cfg, robot.lib)
        return
    assert controller_parameters(cfg, robot.lib)["joint_limit_margin"] == 0.1
    path = main_path(robot)
    ctrl = Controller(robot, path, joint_limit_margin=0.1, check_workspace=False)
    assert ctrl.p_ctrl[ctrl.layout.index("joint_limit_margin")] == 0.1
    with pytest.raises(ControllerError, match=r"^controller parameter joint_limit_margin = -0.1 must be non-negative$"):
        Controller(robot, path, joint_limit_margin=-0.1, check_workspace=False)


# -- serial arms: singularities, 180 degrees of rotation error, the orientation table -----------

arm_only = pytest.mark.skipif("ur5" not in generated_robots(), reason="ur5 not generated (make ROBOTS=ur5)")


@pytest.fixture(scope="module")
def arm():
    from pfcgen.runtime.robot import load_robot
    return load_robot("ur5")


def _at_configuration(arm, q):
    """A straight pose path (4 cm along world x) through the tool pose at q, the orientation held:
    the tool is on the path (alpha = 0, zeta = 0), so only J_hat can fault."""
    y, R_e = arm.pose(q)
    pts = [y + [0.01 * k, 0.0, 0.0] for k in (-2, -1, 0, 1, 2)]
    path = Path.from_poses(pts, [Rotation.from_matrix(R_e).as_quat()] * 5)
    s = Step(arm, path, 0.0, q=q)
    s.dq = np.array(DQ)
    return s


def _shoulder_singular_q(arm):
    """The UR5's nominal configuration with the shoulder lift moved until det J changes sign
    (bisection in [0.70, 0.79] rad): the wrist centre over the first joint's axis."""
    q = arm.nominal_q.copy()

    def det(t):
        q[1] = t
        return np.linalg.det(arm.jacobian(q))

    a, b = 0.70, 0.79
    assert det(a) * det(b) < 0
    for _ in range(80):
        mid = (a + b) / 2
        a, b = (mid, b) if np.sign(det(mid)) == np.sign(det(a)) else (a, mid)
    q[1] = a
    return q


def singular_configuration(arm, kind):
    q = arm.nominal_q.copy()  # (0, -pi/2, pi/2, -pi/2, -pi/2, 0): elbow up, wrist bent
    if kind == "wrist 0":  # wrist_2 = 0: the wrist_1 and wrist_3 axes are parallel
        q[4] = 0.0
    elif kind == "wrist pi":
        q[4] = np.pi
    elif kind == "elbow":  # elbow = 0: upper arm and forearm in line, the arm stretched
        q[1], q[2] = -1.0, 0.0  # shoulder lift tilted, so that the shoulder stays regular
    elif kind == "shoulder":
        q = _shoulder_singular_q(arm)
    return q


# Hadamard ratio of J_hat (diag hadamard) measured at the singular configuration / 1e-3 / 1e-2 /
# 0.03 rad from it: wrist 0 4.7e-19 / 2.6e-4 / 2.6e-3 / 7.6e-3, wrist pi 1.1e-16 / 2.8e-4 / 2.8e-3 /
# 8.4e-3, elbow 5.4e-17 / 1.0e-4 / 1.0e-3 / 3.1e-3, shoulder 1.2e-16 / 1.5e-3 / 1.4e-2 / 3.9e-2
SINGULAR_CASES = ["wrist 0", "wrist pi", "elbow", "shoulder"]


@arm_only
@pytest.mark.parametrize("kind", SINGULAR_CASES)
def test_arm_singularity_raises_singular_with_the_safe_output(arm, kind):
    q = singular_configuration(arm, kind)
    s = _at_configuration(arm, q)
    tau, x_next, diag, status = s()
    ratio = diag[s.D.index("hadamard")]
    assert ratio < 1e-12, ratio
    assert status & s.fault == s.bits["SINGULAR"], s.names(status)
    np.testing.assert_allclose(tau, s.safe(q, s.dq), rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(x_next[s.X.slice("z")], s.x[s.X.slice("z")])  # integrators held
    # 0.03 rad away along the joint that leaves the singularity, J_hat is regular again
    joint = {"wrist 0": 4, "wrist pi": 4, "elbow": 2, "shoulder": 1}[kind]
    q_off = q.copy()
    q_off[joint] += 0.03
    s = _at_configuration(arm, q_off)
    _, _, diag, status = s()
    assert diag[s.D.index("hadamard")] > s.p[s.P.index("hadamard_min")] and not status & s.fault, s.names(status)
    # README (`pytest tests/test_status.py -k singular`): the ratio 0.03 rad away, a smooth function of
    # q (no rounding residue, unlike the value at the singularity, which the bound above takes as
    # rounding): within 10 % of its measurement
    measured = {"wrist 0": 7.6e-3, "wrist pi": 8.4e-3, "elbow": 3.1e-3, "shoulder": 3.9e-2}[kind]
    assert abs(diag[s.D.index("hadamard")] - measured) < 0.1 * measured, diag[s.D.index("hadamard")]


@arm_only
def test_shoulder_singularity_has_the_wrist_centre_on_the_first_axis(arm):
    """The configuration of the shoulder case, checked geometrically with Pinocchio: the wrist
    centre (origin of wrist_3_link, where the wrist_2 and wrist_3 axes meet) lies in the plane
    through the first joint's axis (z) and the shoulder offset d4 = 0.10915 m: x = 0 for
    shoulder_pan = 0, distance from the axis = d4."""
    import pinocchio as pin

    q = singular_configuration(arm, "shoulder")
    model = pin.buildModelFromUrdf(arm.meta["urdf"])
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    c = data.oMf[model.getFrameId("wrist_3_link")].translation
    assert abs(c[0]) < 1e-9 and abs(np.hypot(c[0], c[1]) - 0.10915) < 1e-9


def _rotated_tool(arm, deg):
    """On the free-space path at theta = 0.15 with the tool turned by `deg` about its own axis
    (wrist_3: the rotation error sigma_R^T R_e is that turn about the tool's z axis)."""
    path = main_path(arm)
    q = configuration(arm, path, 0.15)
    q[5] += np.radians(deg)
    return Step(arm, path, 0.15, q=q)


@arm_only
def test_rotation_error_of_exactly_180_degrees_gives_the_safe_output(arm):
    """At 180 degrees zeta1 = 2 eps is not defined (eta = 0): the step faults (measured:
    SINGULAR and NUMERICAL), its output is the safe output and every output is finite. The
    angle is pi to 1e-7: near pi, R depends on the angle only to second order, so the rounding
    of q (from the inverse kinematics, CPU-dependent in its last bits) moves it by ~1e-8."""
    s = _rotated_tool(arm, 180.0)
    tau, x_next, diag, status = s()
    assert diag[s.D.index("rot_error")] == pytest.approx(np.pi, abs=1e-7)
    assert status & s.bits["SINGULAR"], s.names(status)
    np.testing.assert_allclose(tau, s.safe(s.q, s.dq), rtol=1e-9, atol=1e-9)


@arm_only
@pytest.mark.parametrize("deg", [170.0, 179.0, 179.9, 179.99, 180.01, 180.1, 181.0, 190.0])
def test_rotation_error_near_180_degrees_keeps_every_output_finite(arm, deg):
    s = _rotated_tool(arm, deg)
    tau, _, diag, status = s()  # Step asserts that tau, x_next and diag are finite
    assert np.all(np.abs(tau) <= s.p[s.P.slice("tau_max")])
    assert diag[s.D.index("rot_error")] == pytest.approx(np.radians(180 - abs(180 - deg)), abs=1e-8)


@arm_only
@pytest.mark.parametrize("deg", [151.0, 179.9, 180.1, 209.0])
def test_rotation_error_near_180_degrees_raises_singular(arm, deg):
    """Near 180 degrees the rotational rows of J_hat lose rank (smallest singular value ~ eta =
    cos(angle / 2); cond(J_hat) 3.2e3 at 179.9 deg, 73 at 0 deg) while the row-normalised
    Hadamard ratio stays 0.042: the step's rot_error_max (150 deg) makes it SINGULAR."""
    s = _rotated_tool(arm, deg)
    tau, _, diag, status = s()
    assert status & s.bits["SINGULAR"], (s.names(status), diag[s.D.index("hadamard")])
    np.testing.assert_allclose(tau, s.safe(s.q, s.dq), rtol=1e-9, atol=1e-9)


@arm_only
@pytest.mark.parametrize("bad", [np.nan, np.inf, 1e200, 0.0])
def test_bad_orientation_table_gives_the_safe_output(arm, bad):
    """A non-finite (or overflowing) entry of the quaternion segment at theta* gives
    NONFINITE_INPUT, like the other path tables; a zero segment makes sigma_R 0/0 and the law
    non-finite: NUMERICAL. Both with the safe output. The same entries in another segment
    change nothing."""
    s = Step(arm, main_path(arm), 0.15, offset=(0.0, 0.002, -0.001))
    s.dq = np.array(DQ)
    tau0, _, _, status0 = s()
    n_coef = 20  # 4 components x 5 powers per segment
    seg = int(np.searchsorted(s.path.knots, 0.15, side="right") - 1)
    quat = s.table["path_quat"].copy()
    quat[seg * n_coef: (seg + 1) * n_coef] = bad if bad == 0.0 else quat[seg * n_coef: (seg + 1) * n_coef]
    if bad != 0.0:
        quat[seg * n_coef + 3 * 5] = bad  # the scalar part's constant coefficient
    tau, x_next, _, status = s(table={"path_quat": quat})
    assert status & s.fault, s.names(status)
    assert status & s.bits["NUMERICAL" if bad == 0.0 else "NONFINITE_INPUT"], s.names(status)
    np.testing.assert_allclose(tau, s.safe(s.q, s.dq), rtol=1e-9, atol=1e-9)
    for e in ("z", "w", "dw", "z_r", "w_r", "dw_r"):  # integrators and impedance states held
        np.testing.assert_array_equal(x_next[s.X.slice(e)], s.x[s.X.slice(e)])
    other = s.table["path_quat"].copy()
    other[(seg + 2) * n_coef + 3 * 5] = np.nan
    tau2, _, _, status2 = s(table={"path_quat": other})
    assert status2 == status0
    np.testing.assert_array_equal(tau2, tau0)


# -- runtime policy -----------------------------------------------------------------------------

def _controller_at(robot, path, **kw):
    ctrl = Controller(robot, path, **kw)
    q = configuration(robot, path, 0.15)
    ctrl.reset(q)
    return ctrl, q


def test_controller_raises_on_fault_with_the_reason(robot):
    ctrl, q = _controller_at(robot, main_path(robot), on_fault="raise")
    dq = np.zeros(robot.lib.m)
    ctrl.step(q, dq)
    dq[0] = np.nan
    with pytest.raises(ControllerFault, match=r"step 2: NONFINITE_INPUT \(NaN or Inf"):
        ctrl.step(q, dq)
    assert np.all(np.isfinite(ctrl.diag))


def test_controller_holds_and_warns_once_per_fault_episode(robot):
    m = robot.lib.m
    ctrl, q = _controller_at(robot, main_path(robot))
    bad = np.zeros(m)
    bad[0] = np.inf
    q_nom = np.array(robot.lib.meta["robot"]["nominal_q"])
    with pytest.warns(ControllerFaultWarning, match="NONFINITE_INPUT"):
        tau = ctrl.step(bad, np.zeros(m)).copy()
    assert ctrl.faulted and "NONFINITE_INPUT" in ctrl.fault_reason
    tau_max = ctrl.p_ctrl[ctrl.layout.slice("tau_max")]
    safe = np.clip(robot.bias(np.where(np.arange(m) == 0, q_nom, bad), np.zeros(m)), -tau_max, tau_max)
    np.testing.assert_allclose(tau, safe, rtol=1e-9, atol=1e-12)  # an arm: two derivations of g(q)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ctrl.step(bad, np.zeros(m))  # same episode: no second warning
        ctrl.step(q, np.zeros(m))
    assert not ctrl.faulted


def test_simulation_stops_at_a_fault_and_says_why():
    """alpha_max = 0.05 on the built-in free-space run: its second curve (radius 0.05 m) with the
    start offset of 12 mm leaves the (shrunken) feasible neighbourhood."""
    from pfcgen.runtime.sim.summary import summary

    sim = Simulation({"control": {"alpha_max": 0.05}}, progress=False)
    log = sim.run()
    assert log["stopped"].startswith("t = ") and "OUTSIDE_NEIGHBOURHOOD" in log["stopped"]
    assert len(log["t"]) < 4500 and log["status"][-1] & BITS["OUTSIDE_NEIGHBOURHOOD"]
    assert not np.any(log["status"][:-1] & FAULT)
    assert "OUTSIDE_NEIGHBOURHOOD" in summary(log)["stopped"]
    with pytest.warns(ControllerFaultWarning, match="OUTSIDE_NEIGHBOURHOOD"):
        held = Simulation({"control": {"alpha_max": 0.05}}, progress=False, on_fault="hold").run()
    assert len(held["t"]) == 4500 and held["stopped"] == "" and np.all(np.isfinite(held["tau"]))


@pytest.mark.parametrize("bad", [np.nan, np.inf, 1e200])
def test_nonfinite_profile_entry_read_gives_the_safe_output(at_path, bad):
    """Force mode with a force profile (force_profile = 1): a non-finite coefficient of the
    segment the step reads raises NONFINITE_INPUT with the safe output and f_n_ref = f_d; one
    of another segment, or any with the profile off, changes nothing."""
    s = at_path
    P = s.P
    p = s.p.copy()
    p[P.index("mode")], p[P.index("force_profile")] = 2.0, 1.0
    k0 = P.index("f_profile")
    theta = s.x[s.X.index("theta_star")]
    seg = int(np.clip(np.searchsorted(s.path.knots, theta, side="right") - 1, 0, s.path.n_seg - 1))
    p[k0 + 5 * seg] = 4.0  # a constant 4 N on this segment
    _, _, diag, status = s(p=p)
    assert not status & s.bits["NONFINITE_INPUT"] and diag[s.D.index("f_n_ref")] == 4.0
    for j in (5 * seg + 2, 5 * ((seg + 3) % s.path.n_seg)):
        q = p.copy()
        q[k0 + j] = bad
        tau, _, diag, status = s(p=q)
        here = j // 5 == seg
        assert bool(status & s.bits["NONFINITE_INPUT"]) == here, (j, s.names(status))
        if here:
            np.testing.assert_allclose(tau, s.safe(s.q, s.dq, p=q), rtol=1e-9, atol=1e-9)
            assert diag[s.D.index("f_n_ref")] == q[P.index("f_d")]
    off = p.copy()
    off[P.index("force_profile")], off[k0 + 5 * seg + 2] = 0.0, bad
    _, _, diag, status = s(p=off)
    assert not status & s.bits["NONFINITE_INPUT"] and diag[s.D.index("f_n_ref")] == off[P.index("f_d")]
