"""The arm's plant_step_fast (codegen/robots/arm_plant_fast.py): the plate plant of plant_step at a
fraction of its cost, on the UR5.

The same signature and meta role as plant_step; whole runs with [plant] integrator = "fast"
against the default "rk4" (plant_step, 10 RK4 sub-steps of 0.1 ms): the tool position within
1 um on the nominal plant in free space and within 10 um with stronger joint friction, with the
plate's contact and pressing on the pipe (polishing); the C engine on the fast plant gives the Python loop's log bit for bit (and not
plant_step's trajectory); one period from random states close to plant_step's, finite.
"""
from __future__ import annotations

import numpy as np
import pytest

from pfcgen.codegen.robots import arm_plant_fast, get_robot
from pfcgen.runtime.library import CFunction, generated_robots, load, robot_dir
from pfcgen.runtime.sim.simulation import Simulation

pytestmark = [pytest.mark.slow, pytest.mark.skipif("ur5" not in generated_robots(),
                                                    reason="needs the generated ur5 (`make build`)")]

FRICTION = {"d_visc": 2.0, "f_coulomb": 2.0}  # N m s/rad, N m: 4x and 10x the nominal joints' friction
CASES = {"free_space": ("free-space", {}, 1e-6), "free_space_friction": ("free-space", FRICTION, 10e-6),
         "compliance": ("compliance", {}, 10e-6), "compliance_friction": ("compliance", FRICTION, 10e-6),
         "polishing_pipe": ("polishing", {}, 10e-6)}  # force mode on the pipe (a cylinder): 0.55 um measured


def _run(experiment, plant, integrator, engine="c"):
    sim = Simulation({"plant": {**plant, "integrator": integrator}}, experiment, progress=False, robot="ur5",
                     engine=engine)
    return sim, sim.run()


def test_same_signature_and_role_as_plant_step():
    meta = load("ur5").meta
    rk4, fast = meta["functions"]["plant_step"], meta["functions"]["plant_step_fast"]
    assert fast["inputs"] == rk4["inputs"] and fast["outputs"] == rk4["outputs"]
    assert fast["symbol"] == "ur5_plant_step_fast"
    assert "#define plant_step_fast ur5_plant_step_fast" in " ".join((robot_dir("ur5") / "pfcgen.h").read_text().split())
    assert (robot_dir("ur5") / "libpfcloop_ur5_fast.so").is_file()


@pytest.mark.parametrize("case", CASES)
def test_tool_within_bound_of_rk4(case):
    experiment, plant, bound = CASES[case]
    sim, rk4 = _run(experiment, plant, "rk4")
    _, fast = _run(experiment, plant, "fast")
    assert len(fast["t"]) == len(rk4["t"]) > 1000
    y = {k: np.array([sim.robot.fk(q) for q in log["q"]]) for k, log in (("rk4", rk4), ("fast", fast))}
    dev = np.max(np.linalg.norm(y["fast"] - y["rk4"], axis=1))
    assert 0 < dev <= bound, (case, dev)
    if experiment in ("compliance", "polishing"):  # the workpiece is touched in both runs
        assert np.max(np.abs(rk4["f_contact"])) > 1.0 and np.max(np.abs(fast["f_contact"])) > 1.0


@pytest.mark.parametrize("experiment", ["free-space", "compliance"])
def test_c_engine_runs_the_fast_plant_as_the_python_loop(experiment):
    _, py = _run(experiment, FRICTION, "fast", engine="python")
    sim, c = _run(experiment, FRICTION, "fast", engine="c")
    assert sim.plant.name == "plant_step_fast"
    assert set(c) == set(py) and len(c["t"]) == len(py["t"]) > 1000
    for k in ("q", "dq", "tau", "eta1", "xi1", "xi3", "f_meas", "f_contact"):
        assert np.array_equal(np.asarray(c[k]), np.asarray(py[k])), k  # the same C, the same inputs
    _, rk4 = _run(experiment, FRICTION, "rk4")
    assert 0 < np.max(np.abs(rk4["q"] - c["q"])) < 1e-4  # the fast plant, not plant_step


def test_one_period_from_random_states_is_close_to_plant_steps():
    """From random states on the plate and off it, with random torques: one period of each plant."""
    sim = Simulation({"simulation": {"duration": 1.0}}, "compliance", progress=False, robot="ur5")
    sim.run()
    base = {n: sim.plant.input(n).copy() for n in sim.plant.input_names}
    rng = np.random.default_rng(4)
    outs = {}
    for role in ("plant_step", "plant_step_fast"):
        f = CFunction(role, "ur5")
        outs[role] = []
        for k in range(20):
            ins = dict(base, dq=base["dq"] + rng.uniform(-0.5, 0.5, 6), tau=base["tau"] + rng.uniform(-10, 10, 6))
            ins["q"] = base["q"] + (0 if k % 2 else rng.uniform(-0.05, 0.05, 6))
            for n, v in ins.items():
                f.input(n)[:] = v
            f()
            outs[role].append([o.copy() for o in f.outputs])
        rng = np.random.default_rng(4)  # the same states for the other plant
    for a, b in zip(outs["plant_step"], outs["plant_step_fast"]):
        assert all(np.isfinite(x).all() for x in b)
        assert np.max(np.abs(a[0] - b[0])) < 1e-6  # q after 1 ms
        assert np.max(np.abs(a[1] - b[1])) < 1e-3  # dq


@pytest.fixture(scope="module")
def on_plate():
    """The compliance experiment's plant inputs after 1 s (the disc on the plate), the UR5's
    codegen model and its fast plant's CasADi functions (the generated C's expressions)."""
    sim = Simulation({"simulation": {"duration": 1.0}}, "compliance", progress=False, robot="ur5")
    sim.run()
    spec = get_robot("ur5")
    fns = {"stiffness": arm_plant_fast.fast_rhs_function(spec.model, True, True, "plane"),
           "rhs": arm_plant_fast.fast_rhs_function(spec.model, False, True, "plane"),
           "coarse": arm_plant_fast.rk4_fast_function(spec.model, False, True, "plane")}
    return {n: sim.plant.input(n).copy() for n in sim.plant.input_names}, spec.params, fns


def _stiff(base, params, case):
    """Inputs where the velocity-dependent forces are stiff for one 1 ms RK4 step: the joints'
    Coulomb friction at rest with a 1 mrad/s smoothing, or the plate's damping 10 kN s/m."""
    from pfcgen.codegen.plate_plant import PLATE

    ins = {k: v.copy() for k, v in base.items()}
    if case == "friction":
        ins["p_robot"][params.index("v_coulomb")] = 1e-3
        ins["dq"][:] = 0.0
    else:
        ins["p_contact"][PLATE.index("d_shell")] = 1e4
    return ins


def _tool_pose(model):
    """(q, dq, p_robot) -> the tool's h, R and twist [v; omega] by the UR5's codegen model."""
    import casadi as ca

    return ca.Function("pose", [model.q, model.dq, model.params], model.resolve([model.h, model.R, model.J @ model.dq]))


def _rhs_args(ins):
    return [np.r_[ins["q"], ins["dq"]], ins["tau"], ins["f_ext"], ins["p_robot"], ins["p_contact"]]


@pytest.mark.parametrize("case", ["nominal", "friction", "contact"])
def test_stiffness_estimate_against_finite_differences(on_plate, case):
    """lambda = ||D^-1 A||_inf of the generated stiffness test (A by CasADi: the friction's and the
    plate wrench's Jacobians) against central differences of the right-hand side's ddq in dq (which
    also carry the Coriolis terms the test leaves out)."""
    base, params, fns = on_plate
    ins = base if case == "nominal" else _stiff(base, params, case)
    args, m = _rhs_args(ins), 6
    lam = float(fns["stiffness"](*args)[4])
    A = np.zeros((m, m))
    for j in range(m):
        e = np.zeros(2 * m)
        e[m + j] = 1e-7
        A[:, j] = (np.asarray(fns["rhs"](args[0] + e, *args[1:])[0]).ravel()[m:] -
                   np.asarray(fns["rhs"](args[0] - e, *args[1:])[0]).ravel()[m:]) / 2e-7
    lam_fd = np.max(np.sum(np.abs(A), axis=1))
    assert abs(lam - lam_fd) <= 1e-3 * lam_fd + 1.0, (case, lam, lam_fd)  # 1/s; measured 0.35 nominal
    assert (lam * ins["dt"] > 2 * arm_plant_fast.STIFF_LIMIT) == (case != "nominal")


def test_plate_wrench_jacobian_point_by_point(on_plate):
    """The plate wrench's Jacobian in the tool's twist as the fast plant's stiffness test takes it
    (sum_i H_i F_i H_i^T, F_i each point's own 3 x 3 by CasADi) against CasADi's Jacobian of the
    whole wrench, on the plate (the compliance run's pose and contact parameters) at random
    twists; the wrench itself is plate_wrench's without the Jacobian, bit for bit."""
    import casadi as ca
    from pfcgen.codegen.plate_plant import plate_wrench

    base, params, fns = on_plate
    model = get_robot("ur5").model
    pose = _tool_pose(model)
    h, R, V = ca.SX.sym("h", 3), ca.SX.sym("R", 3, 3), ca.SX.sym("V", 6)
    p_c = ca.SX.sym("p_c", base["p_contact"].size)
    w = plate_wrench(h, R, V[:3], V[3:], p_c, "any")
    w_j, W = plate_wrench(h, R, V[:3], V[3:], p_c, "any", with_jacobian=True)
    f = ca.Function("f", [h, R, V, p_c], [w, ca.jacobian(w, V), w_j, W])
    h0, R0, V0 = (np.asarray(x) for x in pose(base["q"], base["dq"], base["p_robot"]))
    rng = np.random.default_rng(5)
    active = 0
    for k in range(20):
        Vk = V0.ravel() + (0 if k == 0 else rng.normal(0, [0.05] * 3 + [0.3] * 3))
        w0, W_ref, w1, W_pt = (np.asarray(x) for x in f(h0, R0, Vk, base["p_contact"]))
        assert np.array_equal(w0, w1)
        assert np.max(np.abs(W_pt - W_ref)) <= 1e-9 * max(1.0, np.max(np.abs(W_ref))), k
        active += np.max(np.abs(W_ref)) > 0
    assert active == 20  # the disc is on the plate at every twist: W is not zero


def test_rotated_trig_against_libm():
    """rotated(): cos(q + delta), sin(q + delta) by angle addition and the increment's Taylor
    series, within 2 ulp of libm's at random angles and increments up to DELTA_MAX (and off by
    more beyond it, where the fast plant refines instead)."""
    import casadi as ca

    rng = np.random.default_rng(7)
    q, d = ca.SX.sym("q", 3), ca.SX.sym("d", 3)
    f = ca.Function("rot", [q, d], [arm_plant_fast.rotated(ca.vertcat(ca.cos(q), ca.sin(q)), d, [0, 1, 2])])
    worst = 0.0
    for _ in range(2000):
        qv, dv = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-1, 1, 3) * arm_plant_fast.DELTA_MAX
        got = np.asarray(f(qv, dv)).ravel()
        worst = max(worst, np.max(np.abs(got - np.r_[np.cos(qv + dv), np.sin(qv + dv)])))
    assert worst <= 4.5e-16, worst  # 2 ulp of 1
    far = np.asarray(f(np.zeros(3), np.full(3, 20 * arm_plant_fast.DELTA_MAX))).ravel()
    assert np.max(np.abs(far - np.r_[np.cos(np.full(3, 1.0)), np.sin(np.full(3, 1.0))])) > 1e-9


def test_coarse_sub_step_with_rotated_trig_equals_libm_stages(on_plate):
    """The coarse (checked) sub-step, which evaluates cos q and sin q at its start only, against
    the same RK4 sub-step with cos q and sin q of every stage from libm: equal to rounding, at the
    state on the plate after 1 s and at four random joint speeds up to 3 rad/s added to it."""
    base, params, fns = on_plate
    spec = get_robot("ur5")
    checked = arm_plant_fast.rk4_fast_function(spec.model, True, True, "plane")
    rng = np.random.default_rng(3)
    for k in range(5):
        ins = {n: v.copy() for n, v in base.items()}
        ins["dq"] = ins["dq"] + (0 if k == 0 else rng.uniform(-3, 3, 6))  # rad/s: the arm's speeds
        args = [*_rhs_args(ins), ins["dt"]]
        a = np.asarray(checked(*args)[0]).ravel()
        b = np.asarray(fns["coarse"](*args)).ravel()
        scale = np.r_[np.ones(6), np.maximum(1.0, np.abs(b[6:]))]
        assert np.max(np.abs(a - b) / scale) < 1e-13, (k, np.max(np.abs(a - b) / scale))  # measured 6.4e-16


def _stiff_or_fast(base, params, case):
    if case != "fast_joint":
        return _stiff(base, params, case)
    ins = {k: v.copy() for k, v in base.items()}
    ins["dq"][5] = 1.5 * arm_plant_fast.DELTA_MAX / float(ins["dt"][0])  # the wrist at 75 rad/s: increments past DELTA_MAX
    return ins


@pytest.mark.parametrize("case", ["friction", "contact", "fast_joint"])
def test_stiff_period_takes_the_fine_sub_steps(on_plate, case):
    """Where h lambda > STIFF_LIMIT, or a joint's increment in a stage exceeds DELTA_MAX, the
    generated fast plant redoes the period in 10 sub-steps of 0.1 ms: then it gives plant_step's
    result (the same sub-steps of the same model) to rounding, where one 1 ms RK4 step is off."""
    base, params, fns = on_plate
    ins = _stiff_or_fast(base, params, case)
    out = {}
    for role in ("plant_step", "plant_step_fast"):
        f = CFunction(role, "ur5")
        for n, v in ins.items():
            f.input(n)[:] = v
        f()
        out[role] = f.output("dq_next").copy()
    coarse = np.asarray(fns["coarse"](*_rhs_args(ins), ins["dt"])).ravel()[6:]
    assert np.max(np.abs(out["plant_step_fast"] - out["plant_step"])) < 1e-12  # measured 6.1e-17
    # measured 1.4e-6 (contact), 1.6e-3 (friction), 1.5e-8 (fast joint)
    assert np.max(np.abs(coarse - out["plant_step"])) > (1e-10 if case == "fast_joint" else 1e-7)


@pytest.mark.parametrize("shape", ["plane", "cylinder"])
def test_period_end_reads_the_workpieces_own_wrench(on_plate, shape):
    """The sensor's wrench at the period's end (sensed_function: the plate's or the curved
    workpiece's expressions alone, a C if on the shape) against plate_wrench with the shape
    chosen per sample point ("any"), at the compliance run's state on the plate and on a pipe
    touching the plate's point there (radius 0.5 m, axis along y): equal to rounding, not zero."""
    import casadi as ca
    from pfcgen.codegen.plate_plant import PLATE, plate_wrench
    from pfcgen.codegen.workpiece import SHAPES

    base, params, fns = on_plate
    model = get_robot("ur5").model
    p_c = base["p_contact"].copy()
    if shape == "cylinder":
        p_c[PLATE.index("shape")] = SHAPES["cylinder"]
        p_c[PLATE.index("radius")] = 0.5
        p_c[PLATE.slice("axis")] = (0.0, 1.0, 0.0)
    s = np.r_[base["q"], base["dq"]]
    trig = arm_plant_fast.trig_function(model)(s)
    w_c, w_load, R = arm_plant_fast.sensed_function(model)(s, trig, base["p_robot"], p_c)
    pose = _tool_pose(model)
    h0, R0, V0 = pose(base["q"], base["dq"], base["p_robot"])
    h, Rs, V, pc = ca.SX.sym("h", 3), ca.SX.sym("R", 3, 3), ca.SX.sym("V", 6), ca.SX.sym("p_c", PLATE.size)
    any_shape = ca.Function("w", [h, Rs, V, pc], [plate_wrench(h, Rs, V[:3], V[3:], pc, "any")])
    ref = np.asarray(any_shape(h0, R0, V0, p_c)).ravel()
    got = np.asarray(w_c).ravel()
    assert np.max(np.abs(ref)) > 1.0  # N: the disc presses on the workpiece
    assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref)), (shape, got, ref)
