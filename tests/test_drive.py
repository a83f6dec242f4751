"""The encoders and drives between plant and controller (runtime/sim/drive.py, pfc_drive.c):
[sensor] encoder_resolution, velocity, velocity_cutoff; [loop] delay; [actuator] tau_rate_max,
tau_noise, seed. Without them the loop is the exact one; with them each changes the run, does
what it says (counts, difference, low-pass, delay, rate, noise) and the C engine's log equals the
Python loop's bit for bit, on every plant."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pfcgen.runtime.errors import ConfigError
from pfcgen.runtime.library import generated_robots
from pfcgen.runtime.sim import config as cfgmod
from pfcgen.runtime.sim.simulation import Simulation

SHORT = {"simulation": {"duration": 0.4}}
EVERY = {"sensor": {"encoder_resolution": 2e-5, "velocity": "filtered", "velocity_cutoff": 150.0},
         "loop": {"delay": 1}, "actuator": {"tau_rate_max": 2e5, "tau_noise": 0.05, "seed": 4, "tau_ripple": 0.5,
                                            "ripple_period": 0.004}}
OPTIONS = {  # each option alone
    "encoder": {"sensor": {"encoder_resolution": 1e-4}},
    "difference": {"sensor": {"velocity": "difference"}},
    "filtered": {"sensor": {"velocity": "filtered", "velocity_cutoff": 50.0}},
    "delay": {"loop": {"delay": 2}},
    "rate": {"actuator": {"tau_rate_max": 2e4}},
    "noise": {"actuator": {"tau_noise": 0.5}},
    "ripple": {"actuator": {"tau_ripple": [2.0, 0.0, 1.0], "ripple_period": 0.01}},
}


def run(robot, cfg, experiment="free-space", **kw):
    return Simulation(cfgmod.merge(SHORT, cfg), experiment, progress=False, robot=robot, **kw).run()


def need(robot):
    if robot not in generated_robots():
        pytest.skip(f"robot {robot} not generated")


@pytest.fixture(scope="module")
def plain():
    need("delta")
    return run("delta", {})


def test_the_default_keys_leave_the_run_exactly_as_without_them(plain):
    explicit = run("delta", {"sensor": {"velocity": "exact"}, "loop": {"delay": 0}})
    for key in ("q", "dq", "tau", "xi1", "xi3", "eta1", "f_meas"):
        assert np.array_equal(plain[key], explicit[key]), key
    assert np.array_equal(explicit["tau_applied"], explicit["tau"])
    assert np.array_equal(explicit["q_meas"], explicit["q"]) and np.array_equal(explicit["dq_meas"], explicit["dq"])
    assert "tau_applied" not in plain  # without the keys the log is the one it was


@pytest.mark.parametrize("name", OPTIONS)
def test_each_option_changes_the_run_and_does_what_it_says(plain, name):
    log, Ts = run("delta", OPTIONS[name]), 1e-3
    assert not log["stopped"]
    assert np.max(np.abs(log["q"] - plain["q"])) > 1e-9, "the option did not reach the run"
    qm, dqm, tau, applied = log["q_meas"], log["dq_meas"], log["tau"], log["tau_applied"]
    if name == "encoder":
        counts = qm / 1e-4
        assert np.max(np.abs(counts - np.round(counts))) < 1e-6
        assert np.max(np.abs(qm - log["q"])) <= 0.5e-4 * (1 + 1e-9)
    elif name == "difference":
        assert np.allclose(dqm[1:], np.diff(log["q"], axis=0) / Ts, rtol=1e-12, atol=1e-9)
    elif name == "filtered":
        alpha, v = 1 - math.exp(-2 * math.pi * 50.0 * Ts), dqm[0].copy()
        for k in range(1, len(qm)):
            v = v + alpha * ((qm[k] - qm[k - 1]) / Ts - v)
            assert np.allclose(dqm[k], v, rtol=1e-12, atol=1e-9), k
    elif name == "delay":
        assert np.array_equal(applied[2:], tau[:-2]) and np.array_equal(applied[:2], tau[[0, 0]])
    elif name == "rate":
        assert np.max(np.abs(np.diff(applied, axis=0))) <= 2e4 * Ts * (1 + 1e-12)
        assert np.max(np.abs(np.diff(plain["tau"], axis=0))) > 2e4 * Ts  # the limit is active
    elif name == "ripple":  # the plant's q at the sample: cogging
        expected = np.array([2.0, 0.0, 1.0]) * np.sin(2 * np.pi * log["q"] / 0.01)
        assert np.allclose(applied - tau, expected, rtol=0, atol=1e-12)
        assert np.all(applied[:, 1] == tau[:, 1]) and np.max(np.abs(applied[:, 0] - tau[:, 0])) > 1.9
    elif name == "noise":
        n = applied - tau
        assert 0.4 < np.std(n) < 0.6 and abs(np.mean(n)) < 0.05
        again = run("delta", OPTIONS[name])  # seeded: the same draw
        assert np.array_equal(again["tau_applied"], applied)


@pytest.mark.slow
@pytest.mark.parametrize("robot,experiment,plant", [("delta", "free-space", "rk4"), ("delta", "compliance", "fast"),
                                                    ("ur5", "compliance", "rk4")])
def test_c_engine_equals_python_loop_with_every_option(robot, experiment, plant):
    need(robot)
    for cfg in (EVERY, OPTIONS["difference"], OPTIONS["delay"], OPTIONS["rate"]):
        cfg = cfgmod.merge(cfg, {"plant": {"integrator": plant}})
        py, c = run(robot, cfg, experiment), run(robot, cfg, experiment, engine="c")
        assert set(py) == set(c) and "tau_applied" in c
        for key in py:
            if isinstance(py[key], np.ndarray):
                assert np.array_equal(py[key], c[key]), (cfg, key)
        assert py["stopped"] == c["stopped"]


def test_mujoco_plant_runs_with_the_drive():
    need("ur5")
    pytest.importorskip("mujoco")
    cfg = {"plant": {"engine": "mujoco"}, "simulation": {"duration": 0.1}, **EVERY}
    log = Simulation(cfg, "free-space", progress=False, robot="ur5").run()
    assert not log["stopped"]
    assert np.max(np.abs(log["q_meas"] - log["q"])) > 0 and np.max(np.abs(log["tau_applied"] - log["tau"])) > 0


@pytest.mark.parametrize("cfg,message", [
    ({"sensor": {"velocity": "filtered"}}, r'velocity = "filtered" needs velocity_cutoff'),
    ({"sensor": {"velocity_cutoff": 10.0}}, r"velocity_cutoff is the filter's"),
    ({"sensor": {"velocity": "kalman"}}, r'\[sensor\] velocity = \'kalman\' must be "exact" or "difference" or "filtered"'),
    ({"loop": {"delay": 4}}, r"\[loop\] delay = 4 must be an integer number of periods, 0 to 3"),
    ({"loop": {"delay": 1.0}}, r"\[loop\] delay = 1.0 must be an integer"),
    ({"sensor": {"encoder_resolution": [1e-5, 1e-5]}}, r"encoder_resolution has 2 entries; the robot has 3 joints"),
    ({"sensor": {"encoder_resolution": -1e-5}}, r"encoder_resolution = -1e-05 must be a positive number"),
    ({"actuator": {"tau_rate_max": 0.0}}, r"tau_rate_max = 0.0 must be a positive number"),
    ({"actuator": {"tau_noise": float("nan")}}, r"tau_noise = nan must be a non-negative number"),
    ({"actuator": {"tau_ripple": 1.0}}, r"tau_ripple and ripple_period go together"),
    ({"actuator": {"tau_ripple": 1.0, "ripple_period": 0.0}}, r"ripple_period = 0.0 must be a positive number"),
])
def test_bad_drive_keys_are_one_line_errors(cfg, message):
    need("delta")
    with pytest.raises(ConfigError, match=message) as err:
        Simulation(cfg, "free-space", progress=False)
    assert "\n" not in str(err.value)


def test_every_drive_key_has_its_unit_default_and_doc():
    from pfcgen.runtime.sim.drive import KEYS
    for section, keys in KEYS.items():
        for key in keys:
            assert key in cfgmod.SCHEMA[section]
            _, keys_of = cfgmod.SECTIONS[section]
            assert keys_of[key].unit and keys_of[key].default and keys_of[key].doc


# -- one period of delay compensated in the generated step (codegen/predictor.py) -------------------

def test_predictor_is_one_explicit_step_of_the_model_dynamics():
    """pfc_predict against the generated forward dynamics (ddq, the plant's (1a)) at random states."""
    need("delta")
    from pfcgen.runtime.library import CFunction, load
    lib, sim = load("delta"), Simulation(SHORT, "free-space", progress=False)
    robot, q0 = sim.robot, sim.initial_state()[0]
    pred, ddq = CFunction("pfc_predict", lib), CFunction("ddq", lib)
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = q0 + rng.normal(0, 0.02, 3)
        dq, tau, f, dt = rng.normal(0, 0.5, 3), rng.normal(0, 50, 3), rng.normal(0, 5, 3), 1e-3
        q_p, dq_p = pred.evaluate(q, dq, tau, f, robot.p, dt)
        a = ddq.evaluate(q, dq, tau, f, robot.p)[0]
        assert np.allclose(dq_p, dq + dt * a, rtol=1e-9, atol=1e-12)
        assert np.allclose(q_p, q + dt * dq + 0.5 * dt * dt * a, rtol=1e-9, atol=1e-14)


def test_delay_compensation_keeps_its_torque_in_the_state_and_reduces_the_error():
    need("delta")
    base = {"simulation": {"duration": 1.0}, "loop": {"delay": 1}}
    off = run("delta", base)
    on = run("delta", cfgmod.merge(base, {"loop": {"delay_compensation": True}}))
    sim = Simulation(cfgmod.merge(SHORT, {"loop": {"delay_compensation": True}}), "free-space", progress=False)
    n_x = sim.ctrl.state_layout.size
    assert sim.ctrl.state.size == n_x + 3
    log = sim.run()
    assert np.array_equal(sim.ctrl.state[n_x:], log["tau"][-1])  # the last torque sent, as the state's tail
    late = off["t"] >= 0.5
    e_off = np.max(np.abs(off["xi1_true"][late])) + np.max(np.abs(off["xi3_true"][late]))
    e_on = np.max(np.abs(on["xi1_true"][late])) + np.max(np.abs(on["xi3_true"][late]))
    assert e_on < 0.6 * e_off, (e_on, e_off)


@pytest.mark.slow
@pytest.mark.parametrize("robot,plant", [("delta", "rk4"), ("delta", "fast"), ("ur5", "rk4")])
def test_c_engine_equals_python_loop_with_delay_compensation(robot, plant):
    need(robot)
    cfg = cfgmod.merge(EVERY, {"loop": {"delay_compensation": True}, "plant": {"integrator": plant}})
    py, c = run(robot, cfg), run(robot, cfg, engine="c")
    for key in py:
        if isinstance(py[key], np.ndarray):
            assert np.array_equal(py[key], c[key]), key


def test_delay_compensation_is_refused_where_it_does_not_run():
    need("delta")
    from pfcgen.runtime.errors import ControllerError
    with pytest.raises(ControllerError, match="delay_compensation runs pfc_step .parallel transport., not frame"):
        Simulation({"loop": {"delay_compensation": True}, "control": {"frame": "frenet"}}, "free-space", progress=False)


# -- the velocity observer in the generated step (codegen/observer.py) ------------------------------

OBSERVER = {"loop": {"velocity_observer": 100.0}}


def reference(sim, k):
    """The step's ref input at sample k as the Python loop builds it."""
    ref = np.zeros(sim.ctrl.ref_layout.size)
    ref[:3] = sim.tangential.evaluate(k * sim.Ts)
    return ref


def test_velocity_observer_is_the_model_step_and_its_correction():
    """pfc_step_vo's estimate against the same recursion in numpy around pfc_predict, step by
    step over a closed-loop run: gains from r = exp(-2 pi f_o Ts); the step's dq input is read at
    the first call only; the estimate follows the plant's dq."""
    need("delta")
    from pfcgen.runtime.library import CFunction, load
    sim = Simulation(cfgmod.merge(SHORT, OBSERVER), "free-space", progress=False)
    ctrl, m, Ts = sim.ctrl, 3, 1e-3
    assert ctrl.step_function.name == "pfc_step_vo"
    n_x = ctrl.state_layout.size
    assert ctrl.state.size == n_x + 3 * m + 1
    pred = CFunction("pfc_predict", load("delta"))
    r = math.exp(-2 * math.pi * 100.0 * Ts)
    l1, l2 = 1 - r * r, (1 - r) ** 2
    log = sim.run()
    q, dq, tau, f = log["q"], log["dq"], log["tau"], log["f_meas"]
    q_hat, dq_hat = q[0].copy(), dq[0].copy()
    for k in range(1, 200):
        q_pr, dq_pr = pred.evaluate(q_hat, dq_hat, tau[k - 1], f[k], sim.robot.p, Ts)
        e = q[k] - q_pr
        q_hat, dq_hat = q_pr + l1 * e, dq_pr + l2 / Ts * e
    assert 0.1 < l1 < 0.9 and 0.05 < l2 < 0.5
    again = Simulation(cfgmod.merge(SHORT, OBSERVER), "free-space", progress=False)
    again.ctrl.reset(q[0])
    for k in range(200):
        again.ctrl.step(q[k], dq[k] if k == 0 else dq[k] + 1e3, f[k], reference(again, k))
    assert np.array_equal(again.ctrl.tau, tau[199])  # dq after the first call: not read
    x = again.ctrl.state
    assert np.allclose(x[n_x:n_x + m], q_hat, rtol=0, atol=1e-12)
    assert np.allclose(x[n_x + m:n_x + 2 * m], dq_hat, rtol=1e-9, atol=1e-9)
    assert np.array_equal(x[n_x + 2 * m:n_x + 3 * m], tau[199]) and x[-1] == 1.0
    assert np.max(np.abs(dq_hat - dq[199])) < 1e-3 * max(1.0, np.max(np.abs(dq[199])))


def test_velocity_observer_reduces_the_error_with_coarse_encoders():
    """10 um counts, one period of delay: the observer's velocity against the counts' difference."""
    need("delta")
    base = {"simulation": {"duration": 1.0}, "sensor": {"encoder_resolution": 1e-5}, "loop": {"delay": 1}}
    late = None
    errors = {}
    for name, cfg in (("difference", {"sensor": {"velocity": "difference"}}), ("observer", OBSERVER)):
        log = run("delta", cfgmod.merge(base, cfg))
        late = log["t"] >= 0.5
        assert not log["stopped"]
        errors[name] = np.max(np.abs(log["xi1_true"][late])) + np.max(np.abs(log["xi3_true"][late]))
    assert errors["observer"] < 0.7 * errors["difference"], errors


def test_velocity_observer_restarts_after_a_bad_sample():
    """A NaN sample: a finite output with the non-finite input's status bit, the observer's
    entries of the state zero (not started), and the next sample starts it again."""
    need("delta")
    sim = Simulation(cfgmod.merge(SHORT, OBSERVER), "free-space", progress=False)
    ctrl, n_x = sim.ctrl, sim.ctrl.state_layout.size
    q0, dq0 = sim.initial_state()[:2]
    f = np.zeros(3)
    ctrl.on_fault = "hold"  # the simulation's is "raise"
    ctrl.reset(q0)
    with pytest.warns(Warning):
        ctrl.step(q0, dq0, f, reference(sim, 0))
        ctrl.step(np.full(3, np.nan), dq0, f, reference(sim, 1))
    assert np.all(np.isfinite(ctrl.tau)) and ctrl.status != 0
    assert np.all(ctrl.state[n_x:] == 0.0)
    ctrl.step(q0, dq0, f, reference(sim, 2))
    assert ctrl.state[-1] == 1.0 and np.array_equal(ctrl.state[n_x:n_x + 3], q0)


@pytest.mark.slow
@pytest.mark.parametrize("robot,plant,dc", [("delta", "rk4", False), ("delta", "fast", True), ("ur5", "rk4", True)])
def test_c_engine_equals_python_loop_with_the_velocity_observer(robot, plant, dc):
    need(robot)
    cfg = cfgmod.merge(EVERY, {"loop": {"velocity_observer": 80.0, "delay_compensation": dc},
                               "plant": {"integrator": plant}})
    py, c = run(robot, cfg), run(robot, cfg, engine="c")
    for key in py:
        if isinstance(py[key], np.ndarray):
            assert np.array_equal(py[key], c[key]), key


@pytest.mark.parametrize("cfg,message", [
    ({"loop": {"velocity_observer": 0.0}}, r"velocity_observer = 0.0 must be a positive number"),
    ({"loop": {"velocity_observer": 100.0}, "control": {"frame": "frenet"}},
     r"velocity_observer runs pfc_step .parallel transport., not frame"),
])
def test_velocity_observer_is_refused_where_it_does_not_run(cfg, message):
    need("delta")
    from pfcgen.runtime.errors import PfcgenError
    with pytest.raises(PfcgenError, match=message) as err:
        Simulation(cfg, "free-space", progress=False)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("dc", (False, True))
def test_velocity_observer_gives_finite_outputs_on_hostile_inputs(dc):
    """Random NaN, Inf and huge values in q, dq, f_meas, the observer's state entries and its
    bandwidth: tau and x_next stay finite every call; a non-finite q, f_meas or bandwidth gives
    NONFINITE_INPUT or zeroes the observer's entries (its restart)."""
    need("delta")
    sim = Simulation(cfgmod.merge(SHORT, {"loop": {"velocity_observer": 100.0, "delay_compensation": dc}}),
                     "free-space", progress=False)
    ctrl, n_x = sim.ctrl, sim.ctrl.state_layout.size
    step, lay = ctrl.step_function, ctrl.layout
    q0, dq0 = sim.initial_state()[:2]
    ctrl.reset(q0)
    ctrl.step(q0, dq0, np.zeros(3), reference(sim, 0))
    x1, p1 = ctrl.state.copy(), ctrl.p_ctrl.copy()
    rng = np.random.default_rng(7)
    bad_values = np.array([np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0])
    i_bw = lay.index("observer_bandwidth")
    for _ in range(600):
        q, dq, f = q0 + rng.normal(0, 1e-3, 3), rng.normal(0, 0.1, 3), rng.normal(0, 5, 3)
        x, p = x1.copy(), p1.copy()
        for arr in (q, dq, f, x[n_x:]):
            hit = rng.random(arr.size) < 0.15
            arr[hit] = rng.choice(bad_values, hit.sum())
        if rng.random() < 0.1:
            p[i_bw] = rng.choice(bad_values)
        step.input("q")[:], step.input("dq")[:], step.input("f_meas")[:] = q, dq, f
        step.input("x")[:], step.input("p_ctrl")[:] = x, p
        step.input("ref")[:] = reference(sim, 1)
        step()
        tau, x_next = step.output("tau"), step.output("x_next")
        assert np.all(np.isfinite(tau)) and np.all(np.isfinite(x_next))
        obs = x_next[n_x:]
        assert obs[-1] in (0.0, 1.0) and (obs[-1] == 1.0 or np.all(obs == 0.0))
    step.input("p_ctrl")[:] = p1
