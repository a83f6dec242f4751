"""plant_step_fast for a serial arm: the plate plant of codegen/plate_plant.py at a fraction of its cost.

The same model (forward dynamics (1a) of the arm with friction, the disc tool on the plate, the
payload's weight, the force/torque sensor's low-pass) and the same signature as plant_step
(inputs, outputs, names, sizes, order); cheaper by
- the recursions along the chain (the controller's model, codegen/robots/chain_dynamics.py: the
  same numbers as ADAM's to rounding): pose, J and the twist by one forward recursion shared by
  the contact and the dynamics, D by the composite rigid bodies, n by Newton-Euler;
- D solved by its factorisation along the chain, D = L^T diag(d) L (chain_dynamics.ltdl: from the
  last joint to the first, no fill) instead of CasADi's symbolic QR;
- FAST_SUBSTEPS RK4 sub-steps per control period instead of PLANT_SUBSTEPS, except where the
  velocity-dependent forces are stiff for them (stiffness(): the joints' smoothed Coulomb friction
  near zero speed on a light wrist, the plate's regularised friction under a large normal force;
  h |lambda| > STIFF_LIMIT at the first or last stage of a coarse sub-step, the plate's part at the
  first alone): that period takes FINE_SUBSTEPS sub-steps from its start (a C if); lambda from the
  friction's and the plate wrench's own Jacobians (a joint-diagonal one and a 6 x 6 one in the
  twist), not from the Jacobian of the whole right-hand side;
- without the plate (p_contact enabled = 0) the stages skip its wrench (zero there; a C if);
- the period's end evaluates only what the sensor reads there (the pose, the plate's and the
  payload's wrenches, the workpiece's surface alone), not the dynamics;
- the coarse sub-step evaluates the revolute joints' cos q, sin q once, at its start: its later
  stages and the period's end take them by angle addition over the stage's increment (rotated(),
  cos and sin of the increment by their Taylor series); where an increment exceeds DELTA_MAX the
  period takes the fine sub-steps, which evaluate cos q and sin q at every stage.
Every derivative by CasADi. Bounded work per call: at most FAST_SUBSTEPS + FINE_SUBSTEPS sub-steps.
"""
from __future__ import annotations

import casadi as ca

from ..functions import function, switch
from ..model import Model
from ..plate_plant import PLATE, curved_shape, payload_wrench, plate_wrench, sensed_plant_function

SURFACE_TAG = {"plane": "", "curved": "_curved", "any": "_any"}  # function names: the plate's as before
from .chain_dynamics import ltdl, ltdl_solve

FAST_SUBSTEPS = 1  # RK4 sub-steps of plant_step_fast per control period (h = dt)
STIFF_LIMIT = 2.0  # h |lambda| (RK4 is stable to 2.78 on the real axis) above which: FINE_SUBSTEPS
FINE_SUBSTEPS = 10  # RK4 sub-steps of a period where the velocity-dependent forces are stiff
DELTA_MAX = 0.05  # rad: the largest joint increment of a coarse stage whose cos, sin are rotated() (50 rad/s)


def revolute(model: Model) -> list[int]:
    """The joints of the chain model's auxiliary cos q, sin q (urdf_arm.revolute_trig), in order."""
    n = model.aux.numel() // 2
    return [next(k for k in range(model.m) if ca.depends_on(model.aux_value[i], model.q[k])) for i in range(n)]


def rotated(trig, delta, rev: list[int]):
    """cos(q + delta), sin(q + delta) of the revolute joints from trig = (cos q, sin q): angle
    addition, cos delta and sin delta by their Taylor series to delta^8 and delta^7 (the first
    terms left out, delta^10 / 10! and delta^9 / 9!, are below 6e-18 for |delta| <= DELTA_MAX)."""
    n = len(rev)
    c, s = trig[:n], trig[n:]
    d = ca.vertcat(*[delta[k] for k in rev])
    d2 = d * d
    sin_d = d * (1 - d2 / 6 * (1 - d2 / 20 * (1 - d2 / 42)))
    cos_d = 1 - d2 / 2 * (1 - d2 / 12 * (1 - d2 / 30 * (1 - d2 / 56)))
    return ca.vertcat(c * cos_d - s * sin_d, s * cos_d + c * sin_d)


def stiffness(model: Model, L, d, W=None):
    """lambda = ||D^-1 A||_inf, 1/s: the stiffness of the velocity-dependent forces, A their
    Jacobian in dq: the joint friction's (tau_f, diagonal) and, with W the plate wrench's Jacobian
    in the tool's twist [v; omega] (6 x 6), the plate's -J^T W J, each by CasADi; D^-1 by its
    factorisation (ltdl). The rigid-body bias's own dq-derivative (Coriolis and centrifugal, of
    the order |dq| 1/s) is left out: it is orders of magnitude below STIFF_LIMIT / h."""
    A = ca.jacobian(model.tau_f, model.dq)
    if W is not None:
        A = A - model.J.T @ W @ model.J
    cols = [ltdl_solve(L, d, A[:, j]) for j in range(A.shape[1])]
    return ca.mmax(ca.sum2(ca.fabs(ca.horzcat(*cols))))


def fast_rhs_function(model: Model, with_stiffness: bool = False, with_contact: bool = True, surface: str = "any",
                      trig_in: bool = False, plate_stiffness: bool = True):
    """d/dt (q, dq) with the plate's and the payload's wrenches, the kinematics shared; also the
    plate's wrench, the payload's and R (for the sensor); with_stiffness: lambda of stiffness(),
    plate_stiffness: with the plate wrench's part (False: the joint friction's alone); surface:
    plate_plant.plate_wrench's ("plane", "curved" or "any"); trig_in: the revolute joints' cos q,
    sin q an input (the second), not evaluated from q."""
    m = model.m
    q, dq, p = model.q, model.dq, model.params
    tau, w_ext = ca.SX.sym("tau", m), ca.SX.sym("f_ext", 6)
    p_c = ca.SX.sym("p_contact", PLATE.size)
    twist = model.J @ dq  # [v; omega], world axes
    w_c, W = ca.SX.zeros(6), None
    if with_contact and with_stiffness and plate_stiffness:  # the wrench and its Jacobian in the twist, point by point
        w_c, W = plate_wrench(model.h, model.R, twist[:3], twist[3:], p_c, surface, with_jacobian=True)
    elif with_contact:
        w_c = plate_wrench(model.h, model.R, twist[:3], twist[3:], p_c, surface)
    w_load = payload_wrench(model.R, p_c, model.g)
    L, d = ltdl(model.D)
    ddq = ltdl_solve(L, d, tau + model.J.T @ (w_ext + w_c + w_load) - model.n)  # (1a)
    out = [ca.vertcat(dq, ddq), w_c, w_load, model.R]
    if with_stiffness:
        out.append(stiffness(model, L, d, W))
    name = f"{model.name}_plate_fast_rhs" + ("_stiffness" if with_stiffness else "") + \
        ("_joints" if with_stiffness and with_contact and not plate_stiffness else "") + \
        ("" if with_contact else "_free_space") + SURFACE_TAG[surface]
    if trig_in:
        return function(name + "_trig", [ca.vertcat(q, dq), model.aux, tau, w_ext, p, p_c], out)
    out = model.resolve(out)  # the chain's cos q, sin q (chain_model)
    return function(name, [ca.vertcat(q, dq), tau, w_ext, p, p_c], out)


def trig_function(model: Model):
    """The revolute joints' cos q, sin q of the state s (the chain model's auxiliary values)."""
    s = ca.SX.sym("s", 2 * model.m)
    return function(f"{model.name}_plate_fast_trig", [s], [ca.substitute(model.aux_value, model.q, s[:model.m])],
                    ["s"], ["trig"])


def rk4_fast_function(model: Model, checked: bool, with_contact: bool, surface: str = "plane"):
    """One RK4 sub-step of length h (tau, f_ext held); checked (the coarse sub-step): also h
    max(lambda) over its first and last stage (the sub-step's start and, to first order, its
    end; the plate wrench's part at the first stage alone), the revolute joints' cos q, sin q at
    its end and the largest |increment| of a stage's joint angle: cos q, sin q evaluated at the
    start only, the other stages' rotated().

    The plate's part of lambda grows with the normal force (its regularised friction: mu f_n /
    v_eps per point), which the shell's spring-damper makes continuous in time: the first stage,
    the period's exact start, sees it, and a rise within the period the next period's start. The
    last stage's state is only as good as the coarse step, poor where the contact is stiff. The
    joint friction's part switches within a period (a joint's speed through zero): it is tested at
    both stages."""
    rhs = fast_rhs_function(model, False, with_contact, surface, trig_in=checked)
    rhs_lam = fast_rhs_function(model, True, with_contact, surface, trig_in=True) if checked else rhs
    rhs_joints = fast_rhs_function(model, True, with_contact, surface, trig_in=True, plate_stiffness=False) \
        if checked and with_contact else rhs_lam  # without the plate: the same function
    m = model.m
    s, h = ca.SX.sym("s", 2 * m), ca.SX.sym("h")
    rest = (ca.SX.sym("tau", m), ca.SX.sym("f_ext", 6), ca.SX.sym("p_robot", model.params.numel()),
            ca.SX.sym("p_contact", PLATE.size))
    rev = revolute(model)
    trig0 = trig_function(model)(s) if checked else None
    trig = (lambda d: [rotated(trig0, d, rev)]) if checked else (lambda d: [])  # the stage's cos q, sin q
    o1 = rhs_lam(s, *([trig0] if checked else []), *rest)
    d2 = h / 2 * o1[0]
    k2 = rhs(s + d2, *trig(d2), *rest)[0]
    d3 = h / 2 * k2
    k3 = rhs(s + d3, *trig(d3), *rest)[0]
    d4 = h * k3
    o4 = rhs_joints(s + d4, *trig(d4), *rest)
    incr = h / 6 * (o1[0] + 2 * k2 + 2 * k3 + o4[0])
    out = [s + incr]
    if checked:
        d_max = ca.mmax(ca.fabs(ca.vertcat(*[d[k] for d in (d2, d3, d4, incr) for k in rev]))) if rev else 0
        out += [h * ca.fmax(o1[4], o4[4]), *trig(incr), d_max]
    name = f"{model.name}_plate_rk4_fast" + ("_checked" if checked else "") + ("" if with_contact else "_free_space") + \
        SURFACE_TAG[surface]
    return function(name, [s, *rest, h], out)


def period_function(model: Model, with_contact: bool, prefix: str, substeps: int, stiff_limit: float,
                    fine_substeps: int, surface: str = "plane"):
    """One control period from s: `substeps` checked sub-steps; where h lambda exceeded
    stiff_limit in any, or a stage's joint increment DELTA_MAX, the period again in
    `fine_substeps` sub-steps from its start (a C if). Also the revolute joints' cos q, sin q at
    the period's end (the coarse sub-step's rotated ones, or the fine end's own)."""
    m, tag = model.m, ("" if with_contact else "_free_space") + SURFACE_TAG[surface]
    s0, dt = ca.MX.sym("s", 2 * m), ca.MX.sym("dt")
    held = [ca.MX.sym("tau", m), ca.MX.sym("f_ext", 6), ca.MX.sym("p_robot", model.params.numel()),
            ca.MX.sym("p_contact", PLATE.size)]
    names = ["s", "tau", "f_ext", "p_robot", "p_contact", "dt"]
    checked = rk4_fast_function(model, True, with_contact, surface)
    plain = rk4_fast_function(model, False, with_contact, surface)
    s, stiff = s0, 0
    for _ in range(substeps):
        s, hl, trig, d_max = checked(s, *held, dt / substeps)
        stiff = ca.logic_or(stiff, ca.logic_or(hl > stiff_limit, d_max > DELTA_MAX))
    fine = s0
    for _ in range(fine_substeps):
        fine = plain(fine, *held, dt / fine_substeps)
    n_trig = model.aux.numel()
    ins, coarse, trig_c = [s0, *held, dt], ca.MX.sym("coarse", 2 * m), ca.MX.sym("trig", n_trig)
    names_b = names + ["coarse", "coarse_trig"]
    keep = function(f"{prefix}plate_fast_keep{tag}", ins + [coarse, trig_c], [coarse, trig_c], names_b, ["end", "trig"])
    refine = function(f"{prefix}plate_fast_fine{tag}", ins + [coarse, trig_c], [fine, trig_function(model)(fine)],
                      names_b, ["end", "trig"])
    branch = switch(f"{prefix}plate_fast_branch{tag}", refine, keep)
    return function(f"{prefix}plate_fast_period{tag}", ins, branch(stiff, *ins, s, trig), names, ["end", "trig"])


def sensed_function(model: Model, prefix: str = ""):
    """What the sensor reads at the period's end: the plate's wrench (where p_contact has it
    enabled: a C if; zero without; the plate's or the curved workpiece's expressions alone,
    by_shape), the payload's and R; the pose by the forward recursion alone, once for both, from
    the revolute joints' cos q, sin q the period gave (period_function)."""
    m, q, dq, p = model.m, model.q, model.dq, model.params
    p_c = ca.SX.sym("p_contact", PLATE.size)
    pose = function(f"{prefix}plate_fast_end_pose", [ca.vertcat(q, dq), model.aux, p, p_c],
                    [model.h, model.R, model.J @ dq, payload_wrench(model.R, p_c, model.g)],
                    ["s", "trig", "p_robot", "p_contact"], ["h", "R", "twist", "w_load"])
    h, R, V = ca.SX.sym("h", 3), ca.SX.sym("R", 3, 3), ca.SX.sym("twist", 6)
    names = ["h", "R", "twist", "p_contact"]
    wrench = {sf: function(f"{prefix}plate_fast_end_wrench{SURFACE_TAG[sf]}", [h, R, V, p_c],
                           [plate_wrench(h, R, V[:3], V[3:], p_c, sf)], names, ["w_c"]) for sf in ("plane", "curved")}
    none = function(f"{prefix}plate_fast_end_free", [h, R, V, p_c], [ca.SX.zeros(6)], names, ["w_c"])
    sm, pm, pcm = ca.MX.sym("s", 2 * m), ca.MX.sym("p_robot", p.numel()), ca.MX.sym("p_contact", PLATE.size)
    tm = ca.MX.sym("trig", model.aux.numel())
    h_m, R_m, V_m, w_load = pose(sm, tm, pm, pcm)
    workpiece = by_shape(f"{prefix}plate_fast_end", wrench["plane"], wrench["curved"], names.index("p_contact"))
    w_c = switch(f"{prefix}plate_fast_end_contact", workpiece, none)(pcm[PLATE.index("enabled")] != 0, h_m, R_m, V_m,
                                                                     pcm)
    return function(f"{prefix}plate_fast_end", [sm, tm, pm, pcm], [w_c, w_load, R_m],
                    ["s", "trig", "p_robot", "p_contact"], ["w_c", "w_load", "R"])


def by_shape(base: str, plane, curved, i_contact: int):
    """base_workpiece: plane's signature, plane's expressions alone or, where the p_contact input
    (number i_contact) has a cylinder or a sphere, curved's (a C if, base_shape)."""
    ins = plane.mx_in()
    surface = switch(f"{base}_shape", curved, plane, kind="shape")
    return function(f"{base}_workpiece", ins, surface.call([curved_shape(ins[i_contact]), *ins]), plane.name_in(),
                    plane.name_out())


def workpiece_period(prefix: str, period: dict):
    """The period with the workpiece: the plate's (its expressions alone) or, where p_contact's
    shape is a cylinder or a sphere, theirs (a C if, as the contact's own branch)."""
    plane = period["plane"]
    return by_shape(f"{prefix}plate_fast", plane, period["curved"], plane.name_in().index("p_contact"))


def plant_step_fast_function(model: Model, prefix: str = "", substeps: int = FAST_SUBSTEPS,
                             stiff_limit: float = STIFF_LIMIT, fine_substeps: int = FINE_SUBSTEPS):
    """plant_step_fast: plant_step's inputs and outputs (plate_plant.plant_step_function), the
    model: the controller's (the chain's recursions). `substeps` checked RK4 sub-steps; where the
    velocity-dependent forces are stiff for them, `fine_substeps` from the period's start."""
    for name, v in (("substeps", substeps), ("fine_substeps", fine_substeps)):
        if not (isinstance(v, int) and v >= 1):
            raise ValueError(f"plant_step_fast: {name} must be a positive integer, got {v!r}")
    m = model.m
    period = {kind: period_function(model, kind != "free", prefix, substeps, stiff_limit, fine_substeps,
                                    "curved" if kind == "curved" else "plane") for kind in ("plane", "curved", "free")}
    qm, dqm = ca.MX.sym("q", m), ca.MX.sym("dq", m)
    taum, wm = ca.MX.sym("tau", m), ca.MX.sym("f_ext", 6)
    pm, pcm = ca.MX.sym("p_robot", model.params.numel()), ca.MX.sym("p_contact", PLATE.size)
    f_sensor, f_noise, dt = ca.MX.sym("f_sensor", 6), ca.MX.sym("f_noise", 6), ca.MX.sym("dt")
    enabled = pcm[PLATE.index("enabled")] != 0
    args = [ca.vertcat(qm, dqm), taum, wm, pm, pcm, dt]
    end, trig = switch(f"{prefix}plate_fast_contact", workpiece_period(prefix, period), period["free"])(enabled, *args)
    q_n, dq_n = end[:m], end[m:]
    w_c_n, w_load_n, R_n = sensed_function(model, prefix)(end, trig, pm, pcm)
    return sensed_plant_function(f"{prefix}plant_step_fast", [qm, dqm, taum, wm, pm, pcm, f_sensor, f_noise, dt],
                                 q_n, dq_n, w_c_n, w_load_n, R_n)
