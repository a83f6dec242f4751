"""The simulated arm with a flat tool on a plate: forward dynamics (1a) with the contact wrench,
RK4 sub-steps, the force/torque sensor with the tool's weight (for models with a tool rotation).

The tool is a disc of radius r_disc in the tool frame's x-y plane, centred on its origin (the
controlled point; the sensor frame coincides with it). The workpiece is a plate: its top surface
passes through `plate_point` with outward normal `plate_normal` (any length), i.e. the plate may
be displaced and tilted against the taught poses; with `shape` 2 or 3 the workpiece is a cylinder
or a sphere touching there instead (codegen/workpiece.py: each sample point's penetration and
normal from its signed distance to that surface). The disc's face is sampled at DISC_POINTS
points (the centre, a ring at half radius, the rim); each penetrating point carries an equal share
of the shell's stiffness and damping and a smoothed Coulomb friction, so that a tilted face
touches on its edge (a force and a torque) until it aligns. The contact wrench acts on the arm at
the tool origin: J^T [f; mu]. The tool's weight (payload_mass at payload_com in the tool frame)
acts on the arm quasi-statically and is seen by the sensor, which measures the whole wrench on the
flange in its own axes through a first-order low-pass (plus optional noise).
"""
from __future__ import annotations

import math

import casadi as ca

from .functions import function, switch
from .layout import PLANT_SUBSTEPS, Entry, Layout
from .model import Model
from .workpiece import ARM_SHAPE_ENTRY, CURVED_ENTRIES, EXTENT_ENTRIES, SHAPES, curved_surface, in_extent, select_surface

PLATE = Layout("p_contact", [
    Entry("enabled", 1, 0.0, "-", "1: the plate is there; 0: free space"),
    Entry("plate_point", 3, (0.0, 0.0, 0.0), "m", "a point on the plate's top surface (world)"),
    Entry("plate_normal", 3, (0.0, 0.0, 1.0), "-", "outward normal of the plate's top surface (normalised here)"),
    Entry("r_disc", 1, 0.03, "m", "radius of the tool's flat face"),
    Entry("k_shell", 1, 10000.0, "N/m", "stiffness of the face's soft shell (whole face)"),
    Entry("d_shell", 1, 30.0, "N s/m", "damping of the soft shell (whole face)"),
    Entry("mu", 1, 0.2, "-", "Coulomb friction coefficient face / plate"),
    Entry("v_eps", 1, 0.002, "m/s", "smoothing velocity of the Coulomb friction"),
    Entry("cutoff", 1, 200.0, "Hz", "cut-off frequency of the force/torque sensor's first-order low-pass"),
    Entry("payload_mass", 1, 0.0, "kg", "mass of the tool behind the sensor (its weight acts on the arm)"),
    Entry("payload_com", 3, 0.0, "m", "centre of mass of the tool in the tool (sensor) frame"),
] + EXTENT_ENTRIES + [ARM_SHAPE_ENTRY] + CURVED_ENTRIES)  # the plate ends, or a cylinder / sphere
# (codegen/workpiece.py)

RING = 6  # points on the half-radius ring; the rim has 2 RING
DISC_POINTS = [(0.0, 0.0)] + [(0.5 * math.cos(2 * math.pi * k / RING), 0.5 * math.sin(2 * math.pi * k / RING))
                              for k in range(RING)] + \
    [(math.cos(math.pi * k / RING), math.sin(math.pi * k / RING)) for k in range(2 * RING)]


def _p(p, name):
    return p[PLATE.slice(name)] if PLATE.entry(name).size > 1 else p[PLATE.index(name)]


def curved_shape(p):
    """1 where p_contact's workpiece is a cylinder or a sphere (curved_surface's), 0 for the plate."""
    return p[PLATE.index("shape")] > SHAPES["plane"] + 0.5


def _point_force(pos, r, v_i, n, p, surface):
    """The force on the disc at its sample point pos + r moving at v_i (world axes): the shell's
    spring-damper along the surface normal and the regularised Coulomb friction."""
    N = len(DISC_POINTS)
    k_i, d_i = _p(p, "k_shell") / N, _p(p, "d_shell") / N
    delta = ca.dot(n, _p(p, "plate_point") - pos - r)  # penetration below the top surface
    n_i = n
    if surface != "plane":
        curved = curved_surface(pos + r, _p(p, "shape"), _p(p, "plate_point"), n, _p(p, "radius"), _p(p, "axis"))
        delta, n_i = curved if surface == "curved" else select_surface(_p(p, "shape"), (delta, n), curved)
    inside = in_extent(pos + r, _p(p, "plate_point"), _p(p, "extent_dir"), _p(p, "extent"))
    f_n = ca.if_else(ca.logic_and(delta > 0, inside), ca.fmax(0.0, k_i * delta - d_i * ca.dot(n_i, v_i)), 0.0)
    v_t = v_i - ca.dot(n_i, v_i) * n_i
    return f_n * n_i - _p(p, "mu") * f_n * v_t / ca.sqrt(ca.sumsqr(v_t) + _p(p, "v_eps") ** 2)


def plate_wrench(pos, R, v, omega, p, surface="any", with_jacobian=False):
    """Contact wrench [f; mu] of the workpiece on the disc, at the tool origin, world axes.
    surface: "plane" (the plate's expressions alone), "curved" (the cylinder's or sphere's alone)
    or "any" (the one p_contact's shape selects). with_jacobian: also W = d[f; mu]/d[v; omega]
    (6 x 6), point by point: each point's force f_i depends on the twist only through its
    velocity v_i = H_i^T [v; omega], H_i = [I; [r_i]x], and adds H_i f_i to the wrench, so W =
    sum_i H_i F_i H_i^T with F_i = df_i/dv_i (3 x 3) by CasADi."""
    n = _p(p, "plate_normal") / ca.norm_2(_p(p, "plate_normal"))
    f, mu, W = ca.SX.zeros(3), ca.SX.zeros(3), ca.SX.zeros(6, 6)
    for a, b in DISC_POINTS:
        r = R @ ca.vertcat(a * _p(p, "r_disc"), b * _p(p, "r_disc"), 0)  # tool origin -> sample point
        v_i = v + ca.cross(omega, r)
        if with_jacobian:
            u = ca.SX.sym("v_i", 3)
            f_u = _point_force(pos, r, u, n, p, surface)
            f_i, F_i = ca.substitute([f_u, ca.jacobian(f_u, u)], [u], [v_i])
            H = ca.vertcat(ca.SX.eye(3), ca.skew(r))
            W = W + H @ F_i @ H.T
        else:
            f_i = _point_force(pos, r, v_i, n, p, surface)
        f, mu = f + f_i, mu + ca.cross(r, f_i)
    w = _p(p, "enabled") * ca.vertcat(f, mu)
    return (w, _p(p, "enabled") * W) if with_jacobian else w


def payload_wrench(R, p, g):
    """The tool's weight as a wrench at the tool origin (world axes)."""
    weight = _p(p, "payload_mass") * ca.vertcat(0, 0, -g)
    return ca.vertcat(weight, ca.cross(R @ _p(p, "payload_com"), weight))


def _kinematics(model: Model):
    q, dq = model.q, model.dq
    tw = model.J @ dq  # [v; omega], world axes
    return function(f"{model.name}_tool_motion", [q, dq], [model.h, model.R, tw[:3], tw[3:], model.J])


def plant_step_function(model: Model, prefix: str = ""):
    """plant_step: (q, dq) over one period dt in PLANT_SUBSTEPS RK4 sub-steps, tau held, the
    contact and payload wrenches inside every stage; the sensor's filtered reading at the end."""
    m = model.m
    kin = _kinematics(model)
    q, dq = ca.SX.sym("q", m), ca.SX.sym("dq", m)
    tau, w_ext = ca.SX.sym("tau", m), ca.SX.sym("f_ext", 6)
    p, p_c = ca.SX.sym("p_robot", model.params.numel()), ca.SX.sym("p_contact", PLATE.size)
    pos, R, v, omega, J = kin(q, dq)
    g = ca.substitute(model.g, model.params, p)
    w_load = payload_wrench(R, p_c, g)
    sub = dict(zip(["q", "dq", "p"], [model.q, model.dq, model.params]))
    D = ca.substitute(model.D, ca.vertcat(sub["q"], sub["p"]), ca.vertcat(q, p))
    n = ca.substitute(model.n, ca.vertcat(sub["q"], sub["dq"], sub["p"]), ca.vertcat(q, dq, p))
    rhs = {}
    for surface, tag in (("plane", ""), ("curved", "_curved"), ("any", "_any")):
        w_c = plate_wrench(pos, R, v, omega, p_c, surface)
        ddq = ca.solve(D, tau + J.T @ (w_ext + w_c + w_load) - n)  # (1a)
        rhs[surface] = function(f"{model.name}_plate_rhs{tag}", [q, dq, tau, w_ext, p, p_c], [ddq, w_c, w_load, R])
    rk4 = switch(f"{model.name}_plate_rk4_shape", _rk4_function(model, rhs["curved"], "_curved"),
                 _rk4_function(model, rhs["plane"], ""), kind="shape")  # a C if: the plate's alone

    qm, dqm = ca.MX.sym("q", m), ca.MX.sym("dq", m)
    taum, wm = ca.MX.sym("tau", m), ca.MX.sym("f_ext", 6)
    pm, pcm = ca.MX.sym("p_robot", model.params.numel()), ca.MX.sym("p_contact", PLATE.size)
    f_sensor, f_noise, dt = ca.MX.sym("f_sensor", 6), ca.MX.sym("f_noise", 6), ca.MX.sym("dt")
    st = ca.vertcat(qm, dqm)
    curved = curved_shape(pcm)
    for _ in range(PLANT_SUBSTEPS):
        st = rk4(curved, st, taum, wm, pm, pcm, dt / PLANT_SUBSTEPS)
    q_n, dq_n = st[:m], st[m:]
    _, w_c_n, w_load_n, R_n = rhs["any"](q_n, dq_n, taum, wm, pm, pcm)
    return sensed_plant_function(f"{prefix}plant_step", [qm, dqm, taum, wm, pm, pcm, f_sensor, f_noise, dt],
                                 q_n, dq_n, w_c_n, w_load_n, R_n)


def _rk4_function(model: Model, rhs, tag: str):
    """One RK4 sub-step of length h of (q, dq) with tau and f_ext held (rhs: plate_rhs)."""
    m = model.m
    h, s = ca.SX.sym("h"), ca.SX.sym("s", 2 * m)
    tau, w_ext = ca.SX.sym("tau", m), ca.SX.sym("f_ext", 6)
    p, p_c = ca.SX.sym("p_robot", model.params.numel()), ca.SX.sym("p_contact", PLATE.size)
    stage = lambda st: ca.vertcat(st[m:], rhs(st[:m], st[m:], tau, w_ext, p, p_c)[0])
    k1 = stage(s)
    k2 = stage(s + h / 2 * k1)
    k3 = stage(s + h / 2 * k2)
    k4 = stage(s + h * k3)
    return function(f"{model.name}_plate_rk4{tag}", [s, tau, w_ext, p, p_c, h], [s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])


def sensed_plant_function(name, inputs, q_n, dq_n, w_c_n, w_load_n, R_n):
    """An arm plant's Function from its state at the period's end: the flange's wrench (contact and
    payload) read in the sensor's axes with its noise, through the sensor's first-order low-pass.
    `inputs` = q, dq, tau, f_ext, p_robot, p_contact, f_sensor, f_noise, dt (the plant_step signature)."""
    pcm, f_sensor, f_noise, dt = inputs[5:]
    w_flange = w_c_n + w_load_n  # what the sensor carries, in its own axes below
    reading = ca.vertcat(R_n.T @ w_flange[:3], R_n.T @ w_flange[3:]) + f_noise
    a = ca.exp(-2 * ca.pi * _p(pcm, "cutoff") * dt)
    f_meas = a * f_sensor + (1 - a) * reading
    return function(name, inputs, [q_n, dq_n, f_meas, w_c_n],
                    ["q", "dq", "tau", "f_ext", "p_robot", "p_contact", "f_sensor", "f_noise", "dt"],
                    ["q_next", "dq_next", "f_sensor_next", "f_contact"])
