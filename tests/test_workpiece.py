"""The generated plants' workpieces: a plane, a cylinder (a pipe) and a sphere under the DELTA's
ball and an arm's disc, displaced and tilted as [workpiece] says. The contact force of the
generated plant against a numpy oracle of the signed distance at the plant's end state (the
shapes' geometry rebuilt from p_contact), the touching point where the set-up puts it, and bad
[workpiece] keys as one-line errors."""
from __future__ import annotations

import numpy as np
import pytest

from pfcgen.runtime.errors import PfcgenError
from pfcgen.runtime.library import CFunction, Layout, generated_robots
from pfcgen.runtime.sim.plants import GeneratedPlant
from pfcgen.runtime.sim.simulation import Simulation

TILT = {"delta": [0.02, -0.05, 0.0], "ur5": [0.03, 0.0, -0.04]}  # rad, a few degrees about two axes
SHAPES = [("plane", {}), ("cylinder", {"radius": 0.04}), ("sphere", {"radius": 0.06})]


def need(robot):
    if robot not in generated_robots():
        pytest.skip(f"robot {robot} not generated (make build ROBOTS=\"delta ur5\")")


def sim_with(robot, wp):
    return Simulation({"workpiece": wp}, "polishing", progress=False, robot=robot)


def surface(p, lay, x):
    """numpy: (depth below the surface, outward unit normal) of the points x (rows), from p_contact."""
    P = lambda n: p[lay.slice(n)] if lay.entries[n]["size"] > 1 else p[lay.index(n)]
    point, n = (P("plane_point"), P("plane_normal")) if "plane_point" in lay.entries else \
        (P("plate_point"), P("plate_normal"))
    n = n / np.linalg.norm(n)
    shape = P("shape")
    if shape == 1.0:
        return (point - x) @ n, np.broadcast_to(n, x.shape)
    r = x - (point - P("radius") * n)
    if shape == 2.0:
        a = P("axis") / np.linalg.norm(P("axis"))
        r = r - np.outer(r @ a, a)
    d = np.linalg.norm(r, axis=1)
    return P("radius") - d, r / d[:, None]


def on_surface(p, lay, along):
    """A point on the surface `along` (m) from the touching point, on the shape's line (circle)
    through it in the direction extent_dir, and the normal there."""
    P = lambda n: p[lay.slice(n)]
    point = P("plane_point") if "plane_point" in lay.entries else P("plate_point")
    x = point + along * P("extent_dir")
    for _ in range(50):  # project onto the surface along its normal
        depth, n = surface(p, lay, x[None, :])
        x = x + depth[0] * n[0]
    return x, n[0]


def friction(f_n, v, n, mu, v_eps):
    v_t = v - (v @ n) * n
    return f_n * n - mu * f_n * v_t / np.sqrt(v_t @ v_t + v_eps ** 2)


def ball_force(p, lay, y, v):
    P = lambda n: p[lay.index(n)]
    depth, n = surface(p, lay, y[None, :])
    delta, n = P("r_ball") + depth[0], n[0]  # the shell's penetration
    f_n = max(0.0, P("k_shell") * delta - P("d_shell") * (n @ v)) if delta > 0 else 0.0
    return friction(f_n, v, n, P("mu"), P("v_eps"))


def disc_wrench(p, lay, y, R, v, w):
    from pfcgen.codegen.plate_plant import DISC_POINTS

    P = lambda n: p[lay.index(n)]
    N = len(DISC_POINTS)
    r = np.array([R @ [a * P("r_disc"), b * P("r_disc"), 0.0] for a, b in DISC_POINTS])
    depth, n = surface(p, lay, y + r)
    f, m = np.zeros(3), np.zeros(3)
    for r_i, d_i, n_i in zip(r, depth, n):
        v_i = v + np.cross(w, r_i)
        f_n = max(0.0, P("k_shell") / N * d_i - P("d_shell") / N * (n_i @ v_i)) if d_i > 0 else 0.0
        f_i = friction(f_n, v_i, n_i, P("mu"), P("v_eps"))
        f, m = f + f_i, m + np.cross(r_i, f_i)
    return np.concatenate([f, m])


def plant_period(sim, q, dt=1e-4):
    """One period of the generated plant from q at rest with the gravity held by tau; its end
    state and contact force."""
    fn = CFunction("plant_step", sim.robot.lib)
    plant = GeneratedPlant(fn, sim.p_plant, sim.p_contact, sim.path.table(), dt)
    plant.q[:], plant.dq[:] = q, 0.0
    if "theta_c" in fn.input_names:  # the DELTA's notch warm start (unused by these shapes)
        fn.input("theta_c")[:] = 0.5 * (sim.path.theta_0 + sim.path.theta_end)
    tau = sim.robot.bias(q, np.zeros(len(q)))
    q1, dq1, _, f_c = plant.step(tau)
    return q1.copy(), dq1.copy(), f_c.copy()


@pytest.mark.parametrize("shape, extra", SHAPES)
def test_delta_ball_on_the_shape_feels_its_signed_distance(shape, extra):
    need("delta")
    sim = sim_with("delta", {"shape": shape, "tilt": TILT["delta"], "displacement": [0.001, -0.002, -0.003],
                             **extra})
    lay = Layout("p_contact", sim.robot.lib)
    p = sim.p_contact
    x, n = on_surface(p, lay, 0.01)
    y = x + (p[lay.index("r_ball")] - 5e-4) * n  # the ball's shell 0.5 mm into the surface
    q1, dq1, f_c = plant_period(sim, sim.robot.ik(y))
    y1, v1 = sim.robot.fk(q1), sim.robot.jacobian(q1) @ dq1
    np.testing.assert_allclose(f_c, ball_force(p, lay, y1, v1), rtol=1e-9, atol=1e-9)
    assert abs(np.linalg.norm(f_c) - 5.0) < 0.3 and f_c @ n > 4.7  # k 0.5 mm, along the normal


@pytest.mark.parametrize("shape, extra", SHAPES)
def test_arm_disc_on_the_shape_feels_its_signed_distance(shape, extra):
    need("ur5")
    sim = sim_with("ur5", {"shape": shape, "tilt": TILT["ur5"], "displacement": [0.002, 0.001, -0.003], **extra})
    lay = Layout("p_contact", sim.robot.lib)
    p = sim.p_contact
    x, n = on_surface(p, lay, 0.01)
    R_path = sim.path.orientation(0.5 * (sim.path.theta_0 + sim.path.theta_end))
    z = -n  # the face normal to the surface there, its centre 1 mm into it
    xt = R_path[:, 0] - (R_path[:, 0] @ z) * z
    xt /= np.linalg.norm(xt)
    R = np.column_stack([xt, np.cross(z, xt), z])
    q = sim.robot.ik(x - 1e-3 * n, R, sim.robot.nominal_q)
    q1, dq1, f_c = plant_period(sim, q)
    (y1, R1), tw = sim.robot.pose(q1), sim.robot.jacobian(q1) @ dq1
    np.testing.assert_allclose(f_c, disc_wrench(p, lay, y1, R1, tw[:3], tw[3:]), rtol=1e-9, atol=1e-9)
    assert f_c[:3] @ n > 0.4  # pushed back along the normal (a sphere: by the centre point alone, k/19 1 mm)


def test_shape_entries_leave_the_plane_as_it_was():
    """The plane's p_contact: shape 1 and the plane's own point and normal, whatever radius/axis hold."""
    need("delta")
    sim = sim_with("delta", {"shape": "plane", "tilt": TILT["delta"]})
    lay = Layout("p_contact", sim.robot.lib)
    q1, dq1, f_a = plant_period(sim, sim.robot.ik(on_surface(sim.p_contact, lay, 0.0)[0] + [0, 0, 0.0095]))
    p = sim.p_contact.copy()
    p[lay.index("radius")], p[lay.slice("axis")] = 0.3, [0.0, 0.0, 1.0]
    sim.p_contact[:] = p
    _, _, f_b = plant_period(sim, sim.robot.ik(on_surface(p, lay, 0.0)[0] + [0, 0, 0.0095]))
    assert np.all(f_a == f_b) and np.linalg.norm(f_a) > 4.0


@pytest.mark.parametrize("robot, wp, match", [
    ("delta", {"shape": "cylinder", "radius": -0.01}, r"\[workpiece\] radius = -0.01 must be a positive number"),
    ("delta", {"shape": "cylinder", "axis": [0, 0, 0]}, r"\[workpiece\] axis .* must be a non-zero list"),
    ("delta", {"shape": "cylinder", "axis": [0, 0, 1]}, r"axis = \[0, 0, 1\] lies along the surface normal"),
    ("delta", {"shape": "sphere", "axis": [1, 0, 0]}, r"\[workpiece\] axis: not a parameter of the DELTA's sphere"),
    ("delta", {"shape": "plane", "radius": 0.05}, r"\[workpiece\] radius: not a parameter of the DELTA's plane"),
    ("delta", {"shape": "cylinder", "r_groove": 0.02}, r"r_groove: not a parameter of the DELTA's cylinder"),
    ("ur5", {"shape": "notch"}, r"shape = 'notch': the arm's workpiece is one of 'plane', 'cylinder', 'sphere'"),
    ("ur5", {"shape": "sphere", "axis": [1, 0, 0]}, r"axis: not a parameter of the arm's sphere"),
])
def test_bad_workpiece_keys_are_one_line_errors(robot, wp, match):
    need(robot)
    with pytest.raises(PfcgenError, match=match) as exc:
        sim_with(robot, wp)
    assert "\n" not in str(exc.value)


def test_delta_presses_its_ball_over_a_sphere():
    """Force mode over a dome: a sphere of radius 0.2 m touching 3 mm below the taught straight
    path at its middle (the surface falls 9 mm towards the path's ends). The ball rides on the
    sphere (its centre radius + r_ball - f_n / k_shell from the sphere's centre, within 0.1 mm),
    the force within the DELTA's target (RMS 0.15 N) after the first touch, no status bit."""
    from pfcgen.runtime.sim.force_metrics import force_summary

    need("delta")
    sim = Simulation({"workpiece": {"shape": "sphere", "radius": 0.2, "tilt": [0.0, 0.0, 0.0]},
                      "simulation": {"engine": "c"}}, "polishing", progress=False)
    log = sim.run()
    assert not log["stopped"] and int(np.bitwise_or.reduce(log["status"])) == 0
    lay = Layout("p_contact", sim.robot.lib)
    p = sim.p_contact
    r_ball, k = p[lay.index("r_ball")], p[lay.index("k_shell")]
    centre = p[lay.slice("plane_point")] - p[lay.index("radius")] * np.array([0.0, 0.0, 1.0])
    s = force_summary(log)
    late = log["t"] > s["first_touch_time"] + 0.3
    dist = np.linalg.norm(log["y"][late] - centre, axis=1)
    np.testing.assert_allclose(dist, 0.2 + r_ball - log["f_n"][late] / k, rtol=0, atol=1e-4)
    assert np.ptp(log["xi_f"][late]) > 5e-3  # it followed the dome, not a plane
    assert s["rms_force_error"] <= 0.15 and s["first_touch_peak"] <= 1.5 * 5.0, s
