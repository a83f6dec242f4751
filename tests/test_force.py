"""Force mode: a set contact force along one normal direction while following the path, on a
workpiece the controller does not know (displaced 3 mm and tilted 5 degrees: the DELTA's ball on
a plane, the UR5's disc on a pipe, and on a plate with runtime/configs/polishing_plate.toml): the
targets, the integral term, the status bits FORCE_LIMIT and CONTACT_LOST, bad input, and the C
engine against the Python loop."""
from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest

from pfcgen.runtime.controller import Controller
from pfcgen.runtime.errors import ConfigError, ControllerError
from pfcgen.runtime.library import CFunction, Layout, generated_robots
from pfcgen.runtime.path import Path
from pfcgen.runtime.robot import load_robot
from pfcgen.runtime.sim import config as cfgmod
from pfcgen.runtime.sim.delta import POLISHING_PATH
from pfcgen.runtime.sim.force_metrics import force_summary
from pfcgen.runtime.sim.simulation import Simulation

C = {"simulation": {"engine": "c"}}
CONFIGS = FsPath(__file__).resolve().parents[1] / "runtime" / "configs"
TARGETS = {"delta": (5.0, 0.15), "ur5": (10.0, 0.3)}  # set force (N), RMS |f_n - f_n_ref| after settling (N)


def need(robot):
    if robot not in generated_robots():
        pytest.skip(f"robot {robot} not generated (make build ROBOTS=\"delta ur5\")")


def run(robot, cfg=None, engine="c"):
    sim = Simulation(cfgmod.merge(cfg or {}, {"simulation": {"engine": engine}}), "polishing", progress=False,
                     robot=robot)
    return sim, sim.run()


_RUNS: dict = {}


def polishing(robot, mode="force", shape=None):
    """The polishing run of `robot` (C engine), once per mode and [workpiece] shape (None: the
    experiment's own)."""
    if (robot, mode, shape) not in _RUNS:
        cfg = {"control": {"mode": mode}, **({"workpiece": {"shape": shape}} if shape else {})}
        _RUNS[robot, mode, shape] = run(robot, cfg)[1]
    return _RUNS[robot, mode, shape]


@pytest.mark.parametrize("robot, shape", [("delta", None), ("ur5", None), ("ur5", "plane")])
def test_force_tracks_its_set_point_on_an_unknown_tilted_workpiece(robot, shape):
    """The DELTA's plane, the UR5's pipe (its plate: shape = "plane", polishing_plate.toml), 3 mm
    beyond the taught path, tilted 5 degrees (rising along it): after the first touch has settled
    the force error's RMS is within the target, the first touch below 1.5 x the set force, the
    other normal direction within 0.1 mm, the progress as commanded."""
    need(robot)
    f_d, rms_max = TARGETS[robot]
    log = polishing(robot, shape=shape)
    assert not log["stopped"] and np.all(log["f_n_ref"] == f_d)
    s = force_summary(log)
    assert s["rms_force_error"] <= rms_max, s
    assert s["first_touch_peak"] <= 1.5 * f_d, s
    assert s["max_abs_xi_o"] <= 1e-4, s
    assert abs(log["eta1"][-1] - log["eta1_ref"][-1]) < 1e-3 and s["max_eta1_error"] < 2e-3, s
    assert s["first_touch_time"] < 0.8  # the contact before the motion starts (t_start)
    # the approach: towards the plane at approach_speed (0.02 m/s), not faster (the arm: within 5 %
    # while it settles from its start)
    approach = (log["t"] > 0.1) & (log["t"] < s["first_touch_time"] - 0.1)
    speed = np.gradient(log["xi_f"], log["t"])[approach]
    assert np.all(speed < 0.021) and np.all(speed > 0.019), (speed.min(), speed.max())  # 5 %: the arm settles


def test_the_arms_polishing_run_is_on_a_pipe_along_the_seam():
    """A cylinder (shape 2) whose axis is the seam's direction, radius 50 mm; the shipped plate
    config makes it a plane (shape 1)."""
    need("ur5")
    sim = Simulation({}, "polishing", progress=False, robot="ur5")
    P = Layout("p_contact", sim.robot.lib)
    assert sim.p_contact[P.index("shape")] == 2.0 and sim.p_contact[P.index("radius")] == 0.05
    a = sim.p_contact[P.slice("axis")]
    assert abs(abs(a[1]) - np.cos(np.radians(5.0))) < 1e-9  # the seam's direction (y), tilted 5 degrees
    plate = Simulation(cfgmod.load(CONFIGS / "polishing_plate.toml"), "polishing", progress=False, robot="ur5")
    assert plate.p_contact[P.index("shape")] == 1.0


@pytest.mark.parametrize("robot", ["delta", "ur5"])
def test_compliance_mode_on_the_same_workpiece_spreads_its_force(robot):
    """The impedance alone: its force follows the plane's distance from the taught path (from no
    contact to several newtons), far from any set point."""
    need(robot)
    log = polishing(robot, "compliance")
    f = log["f_n"][log["t"] > 0.8]
    assert np.all(log["f_n_ref"] == 0) and f.min() < 0.5 and f.max() - f.min() > 1.0


def test_integral_term_is_needed_on_the_rising_plane():
    """Without the integral (force_ki = 0) the plane rising under the moving ball leaves the
    damping's force d v tan(5 deg) as an error: beyond the DELTA's target; with it, within."""
    need("delta")
    _, log = run("delta", {"force": {"integral": 0.0}})
    without = force_summary(log)["rms_force_error"]
    assert without > TARGETS["delta"][1] > force_summary(polishing("delta"))["rms_force_error"]


def test_contact_lost_where_the_plane_ends_is_raised_in_time_without_a_fault():
    """A plane that ends 20 mm beyond the path's middle: CONTACT_LOST within 20 ms of the force
    falling below the threshold, no fault, the deviation along n_f held within max_deviation."""
    need("delta")
    sim, log = run("delta", {"workpiece": {"extent": 0.02}})
    bits = {n: 1 << b["bit"] for n, b in sim.robot.lib.meta["status_bits"].items()}
    lost = (log["status"] & bits["CONTACT_LOST"]) != 0
    assert not log["stopped"] and not np.any(log["status"] & sim.robot.lib.fault_mask)
    t_touch = log["t"][np.argmax(log["f_n"] > 2.5)]
    below = (log["t"] > t_touch + 0.3) & (log["f_n"] < 1.0)
    t_below, t_lost = log["t"][np.argmax(below)], log["t"][np.argmax(lost)]
    assert np.any(below) and np.any(lost) and 0 < t_lost - t_below <= 0.02
    assert np.all(lost[log["t"] >= t_lost])  # it stays lost: the plane does not come back
    k = int(np.argmax(lost))
    xi_f = log["xi_f"][k:]
    assert np.ptp(xi_f) < 1e-3 and np.max(xi_f) <= sim.ctrl.p_ctrl[sim.ctrl.layout.index("max_deviation")] + 1e-3


def test_on_contact_lost_stop_ends_the_run_where_the_contact_is_lost():
    """[force] on_contact_lost = "stop" on the plane that ends: the run stops at the first step
    with CONTACT_LOST, naming it; the C engine and the Python loop at the same step with the same
    log (bit for bit); until then the run is the "hold" run's."""
    need("delta")
    cfg = {"workpiece": {"extent": 0.02}, "force": {"on_contact_lost": "stop"}}
    (sim, log), (_, py) = run("delta", cfg), run("delta", cfg, "python")
    _, hold = run("delta", {"workpiece": {"extent": 0.02}})
    bit = 1 << sim.robot.lib.meta["status_bits"]["CONTACT_LOST"]["bit"]
    k = int(np.argmax((hold["status"].astype(np.int64) & bit) != 0))
    assert k > 0 and not hold["stopped"] and len(hold["t"]) == 3900
    assert len(log["t"]) == len(py["t"]) == k + 1 and "CONTACT_LOST" in log["stopped"] and log["stopped"] == py["stopped"]
    for key in ("q", "dq", "tau", "f_n", "status"):
        assert np.array_equal(log[key], py[key]) and np.array_equal(log[key], hold[key][: k + 1]), key
    assert sim.ctrl.fault_mask == sim.robot.lib.fault_mask | bit


def test_on_contact_lost_is_checked_and_not_embedded(tmp_path):
    from pfcgen.runtime.errors import PfcgenError
    from pfcgen.runtime.tools import embed

    need("delta")
    with pytest.raises(ConfigError, match="on_contact_lost"):
        Simulation({"force": {"on_contact_lost": "retract"}}, "polishing", progress=False)
    with pytest.raises(PfcgenError, match="on_contact_lost") as e:
        embed.embed(tmp_path / "e", "polishing", {"force": {"on_contact_lost": "stop"}}, verbose=False)
    assert "\n" not in str(e.value) and not (tmp_path / "e").exists()


class ForceStep:
    """pfc_step of `robot` in force mode on the DELTA's polishing path (an arm's: its own)."""

    def __init__(self, robot_name):
        self.robot = load_robot(robot_name)
        lib = self.lib = self.robot.lib
        cfg = Simulation({}, "polishing", progress=False, robot=robot_name).cfg
        self.path = Path.from_poses(cfg["path"]["points"], cfg["path"]["orientations"]) if lib.m_r \
            else Path.from_points(cfg["path"]["points"])
        self.X, self.D, self.P = (Layout(n, lib) for n in ("x", "diag", "p_ctrl"))
        self.bits = {n: 1 << b["bit"] for n, b in lib.meta["status_bits"].items()}
        self.ctrl = Controller(self.robot, self.path, mode="force", force_dir=tuple(cfg["force"]["direction"]))
        theta = 0.5 * (self.path.theta_0 + self.path.theta_end)
        th, qs = self.robot.path_joints(self.path, 20) if lib.m_r else (None, None)
        self.q = self.robot.ik(self.path.evaluate(theta), self.path.orientation(theta), qs[10]) if lib.m_r \
            else self.robot.ik(self.path.evaluate(theta))
        self.ctrl.reset(self.q)
        self.n_f = np.asarray(cfg["force"]["direction"], float)

    def step(self, f_n, x=None):
        """One step with a contact force f_n along -n_f (the surface pushing back); an arm's
        sensor reads it in its own axes (no payload)."""
        f = -f_n * self.n_f
        if self.lib.m_r:
            R = self.robot.pose(self.q)[1]
            f = np.concatenate([R.T @ f, np.zeros(3)])
        if x is not None:
            self.ctrl.state[:] = x
        tau = self.ctrl.step(self.q, np.zeros(self.lib.m), f, np.r_[self.ctrl.state[self.X.index("eta1")],
                                                                    np.zeros(self.ctrl.ref_layout.size - 1)])
        return tau.copy(), int(self.ctrl.diag[self.D.index("status")])


@pytest.mark.parametrize("robot", ["delta", "ur5"])
def test_force_above_its_limit_is_a_fault_with_the_safe_output(robot):
    need(robot)
    s = ForceStep(robot)
    f_max = s.ctrl.p_ctrl[s.P.index("f_max")]
    _, status = s.step(0.9 * f_max)
    assert not status & s.bits["FORCE_LIMIT"]
    with pytest.warns(Warning, match="FORCE_LIMIT"):
        tau, status = s.step(1.1 * f_max)
    assert status & s.bits["FORCE_LIMIT"] and status & s.lib.fault_mask
    p = s.ctrl.p_ctrl
    safe = np.clip(s.robot.bias(s.q, np.zeros(s.lib.m)), -p[s.P.slice("tau_max")], p[s.P.slice("tau_max")])
    np.testing.assert_allclose(tau, safe, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("robot", ["delta", "ur5"])
def test_contact_lost_after_t_lost_below_the_threshold_holds_the_deviation(robot):
    need(robot)
    s = ForceStep(robot)
    X, Ts = s.X, s.ctrl.Ts
    n_low = int(round(s.ctrl.p_ctrl[s.P.index("t_lost")] / Ts))
    s.step(0.0)
    for k in range(n_low):  # the contact begins after t_lost at least f_contact
        assert s.ctrl.state[X.index("contact")] == 0.0, k
        s.step(5.0)
    assert s.ctrl.state[X.index("contact")] == 1.0
    for k in range(n_low - 1):
        _, status = s.step(0.0)
        assert not status & s.bits["CONTACT_LOST"], k
    w_f = s.ctrl.state[X.index("w") + 1]
    _, status = s.step(0.0)
    assert status & s.bits["CONTACT_LOST"] and not status & s.lib.fault_mask
    for _ in range(5):  # held: the deviation along n_f no longer moves towards the surface
        _, status = s.step(0.0)
        assert status & s.bits["CONTACT_LOST"]
        assert s.ctrl.state[X.index("w") + 1] == w_f and s.ctrl.state[X.index("dw") + 1] == 0.0
    _, status = s.step(5.0)  # the force is back: in contact again
    assert not status & s.bits["CONTACT_LOST"] and s.ctrl.state[X.index("contact")] == 1.0


def test_bad_force_input_is_a_one_line_error():
    need("delta")
    robot = load_robot("delta")
    path = Path.from_points(POLISHING_PATH)
    for kwargs, match in (({"f_d": -5.0}, "f_d = -5 must be positive"),
                          ({"force_dir": (1.0, 0.0, 0.0)}, "lies along the path's tangent"),
                          ({"force_dir": "tool_z"}, "no tool orientation"),
                          ({"f_d": 60.0}, "f_contact < f_d < f_max")):
        with pytest.raises(ControllerError, match=match) as exc:
            Controller(robot, path, mode="force", **kwargs)
        assert "\n" not in str(exc.value)
    for cfg, match in (({"force": {"magnitude": -5.0}}, r"\[force\] magnitude = -5.0 must be a positive number"),
                       ({"force": {"direction": [0, 0, 0]}}, r"\[force\] direction"),
                       ({"workpiece": {"shape": "cube"}}, r"\[workpiece\] shape")):
        with pytest.raises(ConfigError, match=match):
            Simulation(cfg, "polishing", progress=False)
    with pytest.raises(ControllerError, match="no tool orientation"):
        Simulation({"force": {"direction": "tool_z"}}, "polishing", progress=False)


def test_tool_z_presses_along_the_taught_tool_axis():
    """The UR5's polishing path holds one tool orientation: "tool_z" is the world vector of its
    axis (the experiment's direction), the same run to rounding."""
    need("ur5")
    short = {"simulation": {"duration": 1.0}}
    _, world = run("ur5", short)
    _, tool = run("ur5", cfgmod.merge(short, {"force": {"direction": "tool_z"}}))
    np.testing.assert_allclose(tool["f_n"], world["f_n"], atol=1e-6)
    assert world["f_n"].max() > 5.0


@pytest.mark.parametrize("robot, duration", [("delta", 1.2), ("ur5", 0.4)])
def test_c_engine_equals_the_python_loop_in_force_mode(robot, duration):
    need(robot)
    cfg = {"simulation": {"duration": duration}, "initial": {"offset": [0.0, 0.0, -0.0075]}}  # touching soon
    _, py = run(robot, cfg, engine="python")
    _, c = run(robot, cfg, engine="c")
    assert py["f_n"].max() > 1.0  # the contact happened within the short run
    for key in ("q", "dq", "tau", "f_meas", "f_n", "xi_f", "status"):
        np.testing.assert_allclose(c[key], py[key], rtol=0, atol=1e-12, err_msg=key)


PROFILE = [2.0, 3.5, 5.0, 5.0, 5.0, 3.5, 2.0]  # N at the DELTA's 7 polishing path points: up, hold, down


def test_force_follows_its_profile_along_the_path():
    """[force] profile: the set force splined along theta* (the path's own spline of one value per
    point), ramping up at the start and down at the end. f_n_ref is the profile's spline at the
    step's theta* (numpy: Path.profile), and the measured force tracks it within the DELTA's
    target after the first touch has settled."""
    need("delta")
    sim, log = run("delta", {"force": {"profile": PROFILE}})
    assert not log["stopped"] and not np.any(log["status"] & sim.robot.lib.fault_mask)
    path = sim.path
    expected = path.profile_value(path.profile(PROFILE), path.knots, log["theta"])
    np.testing.assert_allclose(log["f_n_ref"], expected, rtol=0, atol=1e-9)
    assert np.ptp(log["f_n_ref"]) > 2.0  # it ramps: the spline at the reference's start and end ~ 2.6 N
    s = force_summary(log)
    assert s["rms_force_error"] <= TARGETS["delta"][1] and s["first_touch_peak"] <= 1.5 * np.max(PROFILE), s
    moving = np.abs(np.gradient(log["eta1_ref"])) > 0
    assert np.max(np.abs(log["f_n"] - log["f_n_ref"])[moving]) < 0.3  # along the ramps too


def test_bad_profile_is_a_one_line_error():
    need("delta")
    for cfg, match in (({"force": {"profile": [5.0, 5.0]}}, r"\[force\] profile has 2 values, the path has 7 points"),
                       ({"force": {"profile": PROFILE, "magnitude": 5.0}}, r"magnitude and profile are mutually exclusive"),
                       ({"force": {"profile": [5.0, -1.0]}}, r"\[force\] profile .* must be a list of at least 2 positive"),
                       ({"force": {"profile": [0.5] + PROFILE[1:]}}, r"f_profile falls to .* not above f_contact = 1 N")):
        with pytest.raises((ConfigError, ControllerError), match=match) as exc:
            Simulation(cfg, "polishing", progress=False)
        assert "\n" not in str(exc.value)
    robot, path = load_robot("delta"), Path.from_points(POLISHING_PATH)
    with pytest.raises(ControllerError, match="f_d and f_profile are mutually exclusive"):
        Controller(robot, path, mode="force", f_d=5.0, f_profile=PROFILE)
    with pytest.raises(ControllerError, match=r"f_profile: 3 values for a path of 7 points"):
        Controller(robot, path, mode="force", f_profile=PROFILE[:3])
    ctrl = Controller(robot, path, mode="force", f_profile=PROFILE)
    with pytest.raises(ControllerError, match="a path change with a force profile"):
        ctrl.set_path(path)


FORCES = [0.0, 0.4, 3.0, 5.0, 20.0, 49.0, 51.0, 1e3]  # N along n_f: none, below f_contact, ..., beyond f_max


@pytest.mark.parametrize("robot", ["delta", "ur5"])
def test_contact_bits_follow_any_force_sequence(robot):
    """Random force sequences (hypothesis, derandomized) into the generated step in force mode:
    every step's CONTACT_LOST and FORCE_LIMIT and the contact state are those of the contact
    logic (codegen/force.py) from the state before the step and the step's own f_n: a contact
    after t_lost at least f_contact, CONTACT_LOST after t_lost below it while in contact,
    FORCE_LIMIT (a fault, the safe output, the contact state held) above f_max; outputs finite."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    need(robot)
    s = ForceStep(robot)
    X, D, p = s.X, s.D, s.ctrl.p_ctrl
    Ts, t_lost = s.ctrl.Ts, p[s.P.index("t_lost")]
    f_c, f_max = p[s.P.index("f_contact")], p[s.P.index("f_max")]
    seen = {"lost": 0, "limit": 0, "contact": 0}

    @settings(max_examples=25, deadline=None, derandomize=True)
    @given(st.lists(st.tuples(st.sampled_from(FORCES), st.integers(1, 25)), min_size=1, max_size=8))
    def check(runs):
        s.ctrl.reset(s.q)
        for f_n, n in runs:
            for _ in range(n):
                x = s.ctrl.state.copy()
                import warnings
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    tau, status = s.step(f_n)
                assert np.all(np.isfinite(tau)) and np.all(np.isfinite(s.ctrl.state))
                f = s.ctrl.diag[D.index("f_n")]
                touching, was = f >= f_c, x[X.index("contact")] > 0.5
                t_high = x[X.index("t_high")] + Ts if (not was and touching) else 0.0
                contact = was or t_high >= t_lost - 0.5 * Ts
                t_low = x[X.index("t_low")] + Ts if (was and not touching) else 0.0
                lost, limit = contact and t_low >= t_lost - 0.5 * Ts, not f <= f_max
                assert bool(status & s.bits["FORCE_LIMIT"]) == limit, (f, s.lib.meta and status)
                assert bool(status & s.bits["CONTACT_LOST"]) == lost, (f, x[X.index("t_low")], status)
                if limit:  # a fault: the safe output, the state held
                    assert status & s.lib.fault_mask
                    assert s.ctrl.state[X.index("contact")] == x[X.index("contact")]
                else:
                    assert s.ctrl.state[X.index("contact")] == float(contact)
                seen["lost"] += lost
                seen["limit"] += limit
                seen["contact"] += contact

    check()
    assert min(seen.values()) > 10, seen  # every branch was taken
