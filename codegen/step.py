"""Assembly of the one control step pfc_step and of its initialisation pfc_init.

pfc_step (MX, around SX building blocks; a "branch" is a CasADi Switch, i.e. a C if/else; the
C guard in front of it is c_source.guard_steps):
  one finiteness test of all inputs and path_info (C guard) -> [rare branch: sanitize inputs]
  -> y = h(q) -> segment lookup at theta*_{k-1} (the segment read is checked: finite and
  theta*_{k-1}'s, segment_ok) -> NEWTON_ITERS - 1 Newton steps (37) in that segment
  [-> the last one only where the step before was not below newton_tol] -> the arc-length
  increment (38) over [theta*_{k-1}, theta*_k] -> [rare branch: an iterate left the segment:
  Newton again with a lookup per iterate, each segment checked, (38) from the knot table at
  both ends]
  -> [compliance mode: the ZOH of (35) from p_ctrl where it was filled in for these
  parameters (pfc_zoh at set-up), else computed] -> pfc_law: frame (46), coordinates
  (13)-(20), controller (49) or impedance (35) + inner loop (36), feedback law (30), guards and
  safe output (a table entry read that was not finite: NONFINITE_INPUT and the safe output, as
  for the other inputs), next state -> one finiteness test of the outputs (C guard) -> [rare branch:
  pfc_output_clean replaces non-finite entries].
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca

from .functions import function, switch

from . import force, frame, impedance, rotational
from .controller import inner_loop, position_control
from .feedback_law import feedback_law
from .force_layout import PROFILE_COEF
from .layout import (ARC_GAUSS_POINTS, ARC_SHORT_FRACTION, ARC_SHORT_POINTS, INIT_NEWTON_ITERS,
                     INIT_SAMPLES_PER_SEGMENT, MODE_COMPLIANCE, MODE_FORCE, NEWTON_ITERS, NSEG_MAX, PATH_INFO,
                     REDUNDANCY_FLAG, REDUNDANCY_TABLE, TORQUE_WITHOUT_GRAVITY, TORQUE_WITHOUT_GRAVITY_FRICTION,
                     Layouts, status_bit)
from .model import Model
from .orientation_path import N_COEF_R, lookup_quat, quat_table_symbol
from .projection import clamp_theta, newton_update
from .spline_path import (N_COEF, info, lookup_segment, segment_block, segment_sigma, sigma_derivatives,
                          table_symbols, wrap_theta)
from .transversal import projected_forces

BIG = 1e150  # |x| <= BIG counts as finite; anything beyond is treated like Inf
def is_finite(x):
    """1 where every entry of x is finite (NaN fails every comparison)."""
    ok = 1
    for i in range(x.numel()):
        ok = ca.logic_and(ok, ca.fabs(x[i]) <= BIG)
    return ok


def layouts_of(model: Model) -> Layouts:
    """The model's layouts (its RobotSpec sets them, e.g. per-joint torque limits), else by m_r."""
    return model.layouts if model.layouts is not None else Layouts(model.m_r)


def f_size(model: Model) -> int:
    """Entries of the measured force f_meas: the rows of J (force, or force and torque)."""
    return model.J.shape[0]


def blk(vec, layout, name):
    sl = layout.slice(name)
    return vec[sl.start:sl.stop]


def _bit(cond, name):
    return ca.if_else(cond, float(status_bit(name)), 0.0)


def step_inputs(kind, model: Model):
    """The measured and carried inputs of a control step: q, dq, f_meas, x, ref, p_ctrl, p_robot."""
    L = layouts_of(model)
    STATE, REFERENCE, CONTROL = L.state, L.ref, L.ctrl
    return (kind.sym("q", model.m), kind.sym("dq", model.m), kind.sym("f_meas", f_size(model)),
            kind.sym("x", STATE.size), kind.sym("ref", REFERENCE.size), kind.sym("p_ctrl", CONTROL.size),
            kind.sym("p_robot", model.params.numel()))


def checked_ctrl_size(model: Model) -> int:
    """p_ctrl's entries in the input guard: all but the force profile's table at its end, which
    the step checks where it reads it (force_profile_at), as the path tables."""
    CONTROL = layouts_of(model).ctrl
    return CONTROL.index(force.PROFILE_TABLE) if force.PROFILE_TABLE in CONTROL.offsets else CONTROL.size


def sanitize_function(model: Model):
    """Replace non-finite inputs by safe values and report which ones were bad: the measured,
    carried and parameter inputs and path_info (the path's size and range, which every lookup
    reads). The other path tables are checked where the step reads them (segment_ok_function):
    summing their NSEG_MAX segments every step would cost more than the step itself."""
    L = layouts_of(model)
    STATE, REFERENCE, CONTROL = L.state, L.ref, L.ctrl
    q, dq, f, x, ref, p_ctrl, p_robot = step_inputs(ca.SX, model)
    p_info = table_symbols(ca.SX)[3]
    q_nom, p_ctrl_nom, p_robot_nom = ca.SX.sym("q_nom", model.m), ca.DM(CONTROL.nominal()), ca.SX.sym("p_robot_nom", model.params.numel())
    n_c = checked_ctrl_size(model)
    ok_meas = ca.logic_and(ca.logic_and(is_finite(q), is_finite(dq)), is_finite(f))
    ok_in = ca.logic_and(ca.logic_and(ok_meas, is_finite(ref)), ca.logic_and(is_finite(p_ctrl[:n_c]), is_finite(p_robot)))
    ok_in = ca.logic_and(ok_in, is_finite(p_info))
    ok_x = is_finite(x)
    clean = lambda v, nominal: ca.vertcat(*[ca.if_else(ca.fabs(v[i]) <= BIG, v[i], nominal[i]) for i in range(v.numel())])
    x_nom = ca.vertcat(0, ca.DM([0, 0, 1]), ca.DM.zeros(STATE.size - 4))
    flags = _bit(1 - ok_in, "NONFINITE_INPUT") + _bit(1 - ok_x, "STATE_RESET")
    outs = [clean(q, q_nom), clean(dq, ca.DM.zeros(model.m)), clean(f, ca.DM.zeros(f_size(model))),
            clean(x, x_nom), clean(ref, ca.DM.zeros(REFERENCE.size)),
            ca.vertcat(clean(p_ctrl[:n_c], p_ctrl_nom[:n_c]), p_ctrl[n_c:]), clean(p_robot, p_robot_nom), clean(p_info, ca.DM(PATH_INFO.nominal())), flags]
    return function(f"{model.name}_sanitize", [q, dq, f, x, ref, p_ctrl, p_robot, p_info, q_nom, p_robot_nom], outs,
                       ["q", "dq", "f_meas", "x", "ref", "p_ctrl", "p_robot", "path_info", "q_nom", "p_robot_nom"],
                       ["q_s", "dq_s", "f_meas_s", "x_s", "ref_s", "p_ctrl_s", "p_robot_s", "path_info_s", "flags"])


def segment_ok(theta, c, theta_s, theta_next, first, last):
    """1 where a segment the step read is finite and is theta's (SX or MX): its coefficients c,
    its first knot theta_s and the next knot within +-BIG (one sum of magnitudes), and theta in
    [theta_s, theta_next) (the first segment also below, the last also above, as the in-segment
    test of the Newton iterations). The binary search of lookup_segment compares theta with
    knots it does not return: a non-finite one there can send it to another segment, which
    this test refuses; where it holds, the segment is the one a finite table gives."""
    total = ca.sum1(ca.fabs(c)) + ca.fabs(theta_s) + ca.fabs(theta_next)
    here = ca.logic_and(ca.logic_or(first, theta >= theta_s), ca.logic_or(last, theta < theta_next))
    return ca.logic_and(total <= BIG, here)


def segment_ok_function():
    """segment_ok as a function, for the rare branch's lookups (MX)."""
    th, c, ths, tn, first, last = (ca.SX.sym(n) for n in ("theta", "c", "theta_s", "theta_next", "first", "last"))
    c = ca.SX.sym("c", N_COEF)
    return function("pfc_segment_ok", [th, c, ths, tn, first, last], [segment_ok(th, c, ths, tn, first, last)],
                    ["theta", "c", "theta_s", "theta_next", "first", "last"], ["ok"])


def quat_ok(c_r):
    """1 where an orientation segment the step read is finite (within +-BIG)."""
    return ca.sum1(ca.fabs(c_r)) <= BIG


def output_function(model: Model):
    """y_t = h(q), valid (>= 0 where h(q) exists) and the auxiliary symbols' values aux(q): the
    step evaluates them once and passes valid and aux on to pfc_law."""
    q = model.q
    return function(f"{model.name}_output", [q], [model.resolve(model.h[: model.m_t]), model.valid, model.aux_value],
                    ["q"], ["y_t", "valid", "aux"])


def newton_function():
    y = ca.SX.sym("y_t", 3)
    c = ca.SX.sym("c", N_COEF)
    ths, th = ca.SX.sym("theta_s"), ca.SX.sym("theta")
    _, _, _, p_info = table_symbols(ca.SX)
    step_max = ca.SX.sym("step_max")
    th_new, step = newton_update(y, c, ths, th, p_info, step_max)
    return function("pfc_newton", [y, c, ths, th, p_info, step_max], [th_new, step],
                       ["y_t", "c", "theta_s", "theta", "path_info", "step_max"], ["theta_next", "step"])


@dataclass
class LawSymbols:
    """pfc_law's inputs (SX symbols; q, dq and p_robot are the model's own) and what every
    section reads from them: entries of p_ctrl, x and ref by name, Ts and the mode."""

    model: Model
    layouts: Layouts
    f_meas: ca.SX
    x: ca.SX
    ref: ca.SX
    p_ctrl: ca.SX
    theta_star: ca.SX
    c: ca.SX
    c_r: ca.SX  # the orientation's segment (m_r = 3 only)
    theta_s: ca.SX
    d_s: ca.SX  # arc length from theta*_{k-1} to theta*_k along the path (38), unwrapped
    path_info: ca.SX
    newton_step: ca.SX
    flags_in: ca.SX
    zoh: ca.SX  # (35) over one period: zoh_function
    valid: ca.SX  # model.valid at q: output_function
    aux: ca.SX  # model.aux_value at q: output_function
    path_ok: ca.SX  # 1 where every path table entry the step read before pfc_law was finite (segment_ok)
    f_set: ca.SX  # force mode's set force at theta* (f_d, or the profile's value: force_profile_at)
    c_n: ca.SX  # a redundant arm's segment of redundancy_table (redundancy_table_at; h_n only)
    with_force: bool = False  # force mode's law (codegen/force.py); else position and compliance mode's
    Ts: ca.SX = field(init=False)
    compliant: ca.SX = field(init=False)  # 1 in compliance mode, 0 in position mode
    flags: ca.SX = field(init=False)  # flags_in, with NONFINITE_INPUT where a table entry read was not finite

    def __post_init__(self):
        self.Ts = self.P("Ts")
        self.compliant = self.P("mode") > MODE_COMPLIANCE - 0.5
        table_ok = ca.logic_and(self.path_ok, quat_ok(self.c_r)) if self.rot else self.path_ok
        bit = float(status_bit("NONFINITE_INPUT"))
        has_bit = ca.fmod(ca.floor(self.flags_in / bit), 2) > 0.5  # the sanitizer raised it already
        self.flags = self.flags_in + ca.if_else(ca.logic_or(table_ok, has_bit), 0.0, bit)

    @property
    def rot(self) -> bool:
        """A tool rotation (m_r = 3): the rotational rows (21'), (22'), (35d)."""
        return self.model.R is not None

    def P(self, name):
        return blk(self.p_ctrl, self.layouts.ctrl, name)

    def state(self, name):
        return blk(self.x, self.layouts.state, name)

    def reference(self, *names):
        """The reference's scalar entries `names`, stacked."""
        return ca.vertcat(*[self.ref[self.layouts.ref.index(n)] for n in names])

    def reference_block(self, name):
        """The reference's three entries from `name` on (zeta, dzeta, ddzeta)."""
        return ca.vertcat(*[self.ref[self.layouts.ref.index(name) + i] for i in range(3)])

    def signature(self):
        """pfc_law's inputs and their names, in the order step_core passes them."""
        m = self.model
        ins = [m.q, m.dq, self.f_meas, self.x, self.ref, self.p_ctrl, m.params, self.theta_star, self.c,
               self.theta_s, self.d_s, self.path_info, self.newton_step, self.flags_in, self.zoh, self.valid,
               self.aux, self.path_ok, self.f_set]
        names = ["q", "dq", "f_meas", "x", "ref", "p_ctrl", "p_robot", "theta_star", "c", "theta_s",
                 "d_s", "path_info", "newton_step", "flags_in", "zoh", "valid", "aux", "path_ok", "f_set"]
        if self.rot:
            ins, names = ins + [self.c_r], names + ["c_r"]
        if m.h_n is not None:
            ins, names = ins + [self.c_n], names + ["c_n"]
        return ins, names

    def redundancy_reference(self):
        """The extra output's reference y_n,ref(theta*): redundancy_ref, or where redundancy_profile
        = 1 the spline of redundancy_table in theta*'s segment (c_n) at theta* - theta_s (Horner)."""
        c, u = self.c_n, self.theta_star - self.theta_s
        value = c[PROFILE_COEF - 1]
        for j in range(PROFILE_COEF - 2, -1, -1):
            value = value * u + c[j]
        return ca.if_else(self.P(REDUNDANCY_FLAG) > 0.5, value, self.P("redundancy_ref"))


def law_symbols(model: Model, with_force: bool = False) -> LawSymbols:
    """pfc_law's input symbols for the model's layouts (with_force: force mode's law)."""
    L = layouts_of(model)
    return LawSymbols(
        model, L, f_meas=ca.SX.sym("f_meas", f_size(model)), x=ca.SX.sym("x", L.state.size),
        ref=ca.SX.sym("ref", L.ref.size), p_ctrl=ca.SX.sym("p_ctrl", L.ctrl.size),
        theta_star=ca.SX.sym("theta_star"), c=ca.SX.sym("c", N_COEF), c_r=ca.SX.sym("c_r", N_COEF_R),
        theta_s=ca.SX.sym("theta_s"), d_s=ca.SX.sym("d_s"), path_info=table_symbols(ca.SX)[3],
        newton_step=ca.SX.sym("newton_step"), flags_in=ca.SX.sym("flags_in"), zoh=ca.SX.sym("zoh", zoh_size(model)),
        valid=ca.SX.sym("valid"), aux=ca.SX.sym("aux", model.aux.numel()), path_ok=ca.SX.sym("path_ok"),
        f_set=ca.SX.sym("f_set"), c_n=ca.SX.sym("c_n", PROFILE_COEF), with_force=with_force)


@dataclass
class Frame:
    """The frame at theta*_k: e_par (4), e_perp's value (46), whether it was re-initialised;
    for the Frenet-Serret baseline also where its normal is used and n'(theta*)."""

    e_par: ca.SX
    e_perp: ca.SX
    reinit: ca.SX
    use_fs: ca.SX | None = None
    dn_fs: ca.SX | None = None


def frame_update(s: LawSymbols, frenet: bool) -> Frame:
    """(46) parallel transport update at theta*_k, or the Frenet-Serret normal (baseline,
    frenet=True) where it is defined."""
    e_par = frame.e_par_of(s.c, s.theta_s, s.theta_star)
    e_perp, reinit = frame.transport(s.state("e_perp"), e_par, s.P("e_ref"))
    if not frenet:
        return Frame(e_par, e_perp, reinit)
    n_fs, dn_fs, k_fs = frame.frenet_normal(s.c, s.theta_s, s.theta_star)
    use_fs = k_fs > frame.FRENET_MIN
    return Frame(e_par, ca.if_else(use_fs, n_fs, e_perp), ca.logic_and(reinit, ca.logic_not(use_fs)), use_fs, dn_fs)


@dataclass
class SymbolicLaw:
    """The feedback law (30) with e_perp and v as symbols (differentiation needs e_perp free):
    feedback_law's terms (tau, J_hat, xi1, alpha, beta, ...), the two symbols, and with a
    tool rotation the contact's share of tau_ext (the wrench without the payload's weight)."""

    terms: dict
    e_perp: ca.SX
    v: ca.SX
    tau_ext_contact: ca.SX | None
    f_contact: ca.SX  # the contact force in world axes (force mode's f_n)
    n_ref: ca.SX | None = None  # a redundant arm's reference of its extra output at theta*


def symbolic_law(s: LawSymbols) -> SymbolicLaw:
    """(30) at the measured tau_ext = J^T f_meas (a tool's sensor: its wrench in world axes)."""
    model = s.model
    e_perp, v = ca.SX.sym("e_perp", 3), ca.SX.sym("v", model.m)
    tau_ext_contact, f_contact = None, s.f_meas
    if s.rot:  # wrench sensor at the tool: (30) takes the whole measured wrench, (35) the contact's
        w_raw, w_contact = rotational.sensor_wrench(model.R, s.f_meas, s.P("payload_mass"), s.P("payload_com"),
                                                    model.g)
        tau_ext, tau_ext_contact, f_contact = model.J.T @ w_raw, model.J.T @ w_contact, w_contact[:3]
    else:
        tau_ext = model.J[:model.m_t, :].T @ s.f_meas  # tau_ext = J^T tau_y
    n_ref = s.redundancy_reference() if model.h_n is not None else None
    terms = feedback_law(model, s.c, s.theta_s, s.theta_star, e_perp, v, tau_ext, s.c_r if s.rot else None, n_ref)
    return SymbolicLaw(terms, e_perp, v, tau_ext_contact, f_contact, n_ref)


def eta1_update(s: LawSymbols):
    """eta1_k = eta1_{k-1} + the arc length from theta*_{k-1} to theta*_k (38)."""
    # (38) with the exact increment: the rectangle rule (theta*_k - theta*_{k-1}) ||sigma_t'(theta*_k)||
    # drifts against the arc length; Gauss-Legendre over [theta*_{k-1}, theta*_k] (one segment) or
    # s(theta) = path_arclen[s] + Gauss-Legendre over [theta_s, theta] at both ends (else) does
    # not. For a closed path the increment is wrapped into [-length/2, length/2).
    length = info(s.path_info, "length")
    d_s = s.d_s
    d_s = ca.if_else(info(s.path_info, "closed") > 0.5,
                     d_s - length * ca.floor(d_s / ca.if_else(length > 0, length, 1.0) + 0.5), d_s)
    return s.state("eta1") + d_s


@dataclass
class Channels:
    """The translational channels (eta1, xi1, xi3): y_hat and its rate (eta2 (16), xi2 (19),
    xi4 (20)), the projected force (34), the impedance's (35) w, dw, the inner loop's
    reference y^p = ref + w and its acceleration, the errors e = y_hat - y^p, de; tau_r: the
    rotational rows of the projected wrench (m_r = 3, else None); force: force mode's channel
    (w[1], w[2] are then the deviations along n_f, n_o: codegen/force.py)."""

    y_hat: ca.SX
    dy_hat: ca.SX
    f_proj: ca.SX
    tau_r: ca.SX | None
    w: ca.SX
    dw: ca.SX
    y_p: ca.SX
    ddy_p: ca.SX
    e: ca.SX
    de: ca.SX
    force: force.ForceChannel


def translational_channels(s: LawSymbols, law: SymbolicLaw, eta1) -> Channels:
    """y_hat = (eta1, xi1, xi3), the projected force (34) and the impedance (35) per channel."""
    t = law.terms
    y_hat = ca.vertcat(eta1, t["xi1"], t["xi3"])
    dy_hat = t["Jhat_dq"][:3]  # eta2 (16), xi2 (19), xi4 (20)
    tau_r = None
    if s.rot:  # (34) J_hat^-T tau_ext of the contact wrench: forces along the frame, torques tau_r
        f_all = t["J_hat_factor"].solve_transposed(law.tau_ext_contact)
        f_proj, tau_r = f_all[:3], f_all[3:3 + s.model.m_r]  # a redundant arm's last row: held stiff
    else:
        f_proj = projected_forces(t, law.e_perp, s.f_meas)  # (34) E^-T tau_y

    # impedance (35): w = inner-loop reference minus desired motion, per channel
    m_d, d_d, k_d = s.P("m_d"), s.P("d_d"), s.P("k_d")
    w, dw = s.state("w"), s.state("dw")
    w = ca.if_else(s.compliant, w, ca.DM.zeros(3))
    dw = ca.if_else(s.compliant, dw, ca.DM.zeros(3))
    ddw = ca.if_else(s.compliant, impedance.impedance_accel(w, dw, f_proj, m_d, d_d, k_d), ca.DM.zeros(3))
    r_pos = s.reference("eta1", "xi1", "xi3")
    r_vel = s.reference("deta1", "dxi1", "dxi3")
    r_acc = s.reference("ddeta1", "ddxi1", "ddxi3")
    fc = force.force_channel(s, t["e_par"], law.e_perp, t["e_perp2"], law.f_contact, f_proj, w[1:], dw[1:],
                             force.tool_axis_of(s.c_r, s.theta_s, s.theta_star) if s.rot else None, s.with_force)
    y_p, dy_p, ddy_p = r_pos + w, r_vel + dw, r_acc + ddw
    if s.with_force:  # the normal rows of w along (n_f, n_o), in the path frame for the inner loop (36)
        in_frame = lambda v, v_force: ca.if_else(fc.force, ca.vertcat(v[0], force.to_path_frame(fc, v_force)), v)
        y_p, dy_p = r_pos + in_frame(w, w[1:]), r_vel + in_frame(dw, dw[1:])
        ddy_p = r_acc + in_frame(ddw, fc.ddw)
    return Channels(y_hat, dy_hat, f_proj, tau_r, w, dw, y_p, ddy_p, y_hat - y_p, dy_hat - dy_p, fc)


@dataclass
class Control:
    """The new input v of (30): (49) in position mode, (36) in compliance mode, with the
    integrator z of e (z_prev the carried one) and whether (36) uses it too (inner_i); rot:
    rotational.rotational_rows' terms (m_r = 3, else None)."""

    v: ca.SX
    z_prev: ca.SX
    z: ca.SX
    inner_i: ca.SX
    rot: dict | None


def control_input(s: LawSymbols, law: SymbolicLaw, ch: Channels) -> Control:
    """v: (49) in position mode, (36) in compliance mode, and the rows of the orientation."""
    model, t = s.model, law.terms
    a_eta, a_xi = s.P("a_eta"), s.P("a_xi")
    a0 = ca.vertcat(a_eta[0], a_xi[0], a_xi[0])
    a1 = ca.vertcat(a_eta[1], a_xi[1], a_xi[1])
    a2 = ca.vertcat(a_eta[2], a_xi[2], a_xi[2])
    z_prev = s.state("z")
    z = z_prev + s.Ts * ch.e  # integral of e^p for (49)
    v_pos = position_control(ch.e, ch.de, ch.ddy_p, z, a0, a1, a2)  # (49)
    # (36); by default with the integral action of (49) too, so that without contact force the
    # compliance mode is exactly position control and the inner loop rejects model errors
    inner_i = s.P("inner_integral") > 0.5
    v_comp = inner_loop(ch.e, ch.de, ch.ddy_p, a1, a2) - ca.if_else(inner_i, a0 * z, ca.DM.zeros(3))
    v = ca.if_else(s.compliant, v_comp, v_pos)
    rr = None
    if s.rot:  # rotational rows of (49) / (35d) + (36) on zeta1 (21'), zeta2 (22')
        rr = rotational.rotational_rows(t["zeta"], t["Jhat_dq"][model.m_t:model.m_t + model.m_r], s.reference_block("zeta"),
                                        s.reference_block("dzeta"), s.reference_block("ddzeta"), s.state("z_r"),
                                        s.state("w_r"), s.state("dw_r"), ch.tau_r, s.P, s.Ts, s.compliant,
                                        s.P("inner_integral") > 0.5)
        v = ca.vertcat(v, rr["v_r"])
        if model.h_n is not None:
            rn = redundancy_row(s, t, law.n_ref)
            v, rr = ca.vertcat(v, rn["v_n"]), {**rr, **rn}
    elif model.m > model.m_t:  # minimal orientation y_r (m_r = 1, 2): hold it (the generated step serves m_r = 0, 3)
        v = ca.vertcat(v, -t["Jhat_dq"][model.m_t:] * a2[1] - a1[1] * model.h[model.m_t:])
    return Control(v, z_prev, z, inner_i, rr)


def redundancy_row(s: LawSymbols, t: dict, ref) -> dict:
    """A redundant arm's extra output y_n = h_n(q): its row of (49) on the error e_n = y_n - ref,
    ref = y_n,ref(theta*) (redundancy_ref, or its spline along the path), in both modes (stiff: no
    impedance on it), with its integrator z_n. e_n-dot is J_hat dq's last row and its second
    derivative the row of v: the reference's rates through theta* are in J_hat (with_redundancy_rows)."""
    model = s.model
    a0, a1, a2 = (s.P("a_n")[i] for i in range(3))
    y_n, de_n = model.h_n, t["Jhat_dq"][model.m - model.m_n:]
    z_n = s.state("z_n") + s.Ts * (y_n - ref)
    v_n = position_control(y_n - ref, de_n, ca.DM.zeros(model.m_n), z_n, a0, a1, a2)  # (49)
    return {"v_n": v_n, "z_n": z_n, "y_n": y_n, "dy_n": t["dy_n"], "y_n_ref": ref}


def frenet_correction(s: LawSymbols, law: SymbolicLaw, fr: Frame):
    """tau of (30) and e_perp-dot; for the Frenet-Serret baseline (fr.use_fs given) corrected
    where its normal is used: e_perp-dot = n'(theta*) theta-dot* instead of (7); J_hat-dot dq is
    linear in e_perp-dot, so (30) is corrected by the difference (derivatives by CasADi)."""
    t = law.terms
    if fr.use_fs is None:
        return t["tau"], t["de_perp"]
    de_perp_fs = fr.dn_fs * t["theta_dot"]
    corr = ca.jtimes(t["Jhat_dq"], law.e_perp, de_perp_fs - t["de_perp"])
    tau_raw = ca.if_else(fr.use_fs, t["tau"] - s.model.D @ t["J_hat_factor"].solve(corr), t["tau"])
    return tau_raw, ca.if_else(fr.use_fs, de_perp_fs, t["de_perp"])


@dataclass
class Guards:
    """The step's checks (status bits) and the output they select: tau of (30), or the safe
    output where any fault is raised, made finite and saturated to +-tau_max."""

    fk_ok: ca.SX  # h(q) exists
    pos_bad: ca.SX  # no usable measured position
    singular: ca.SX  # Hadamard ratio of J_hat below hadamard_min (or the rotation error too large)
    outside: ca.SX  # alpha not below alpha_max: outside the neighbourhood of the path
    numerical: ca.SX  # tau of (30) not finite
    fault: ca.SX
    hadamard: ca.SX
    tau: ca.SX
    saturated: ca.SX
    at_end: ca.SX  # theta* at an end of an open path
    not_conv: ca.SX  # Newton's last step not below newton_tol


def guards(s: LawSymbols, law: SymbolicLaw, tau_raw, force_limit) -> Guards:
    """Status bits, fault -> safe output; comparisons written so that NaN is a fault."""
    model, terms, P = s.model, law.terms, s.P
    had = terms["J_hat_factor"].hadamard()
    fk_ok = s.valid >= 0
    fault_in = s.flags > 0.5  # the sanitizer (and a non-finite table entry) only raise fault bits
    pos_bad = ca.logic_or(fault_in, ca.logic_not(fk_ok))  # no usable measured position
    pos_ok = ca.logic_not(pos_bad)
    regular = had >= P("hadamard_min")
    if s.rot:  # near 180 degrees the rotational rows of J_hat shrink (by eta) without leaving orthogonality
        regular = ca.logic_and(regular, terms["rot_error"] < P("rot_error_max"))
    singular = ca.logic_and(pos_ok, ca.logic_not(regular))
    outside = ca.logic_and(pos_ok, ca.logic_not(terms["alpha"] < P("alpha_max")))
    numerical = ca.logic_and(pos_ok, ca.logic_not(is_finite(tau_raw)))
    fault = ca.logic_or(ca.logic_or(pos_bad, numerical), ca.logic_or(singular, outside))
    if force_limit is not None:  # FORCE_LIMIT (force mode's law)
        fault = ca.logic_or(fault, ca.logic_and(pos_ok, force_limit))
    g_q = ca.substitute(model.n, model.dq, ca.DM.zeros(model.m))  # n(q, 0) = g(q)
    g_ok = ca.logic_and(fk_ok, is_finite(g_q))
    tau_safe = ca.if_else(g_ok, g_q, ca.DM.zeros(model.m)) - P("d_safe") * model.dq
    tau_cmd = ca.if_else(fault, tau_safe, tau_raw)
    tmax = P("tau_max")
    if tmax.numel() == 1:
        tmax = ca.repmat(tmax, model.m, 1)
    # NaN -> 0, beyond +-BIG -> +-tau_max, then saturation
    tau_cmd = ca.vertcat(*[ca.if_else(ca.fabs(t) <= BIG, t, ca.if_else(t > 0, tm, ca.if_else(t < 0, -tm, 0.0)))
                           for t, tm in zip(ca.vertsplit(tau_cmd), ca.vertsplit(tmax))])
    tau = ca.fmin(ca.fmax(tau_cmd, -tmax), tmax)
    saturated = ca.mmax(ca.fabs(tau_cmd) - tmax) > 0
    if "torque_interface" in s.layouts.ctrl.offsets:  # the robot adds g (and tau_f): send tau less them
        tau = tau - interface_torque(model, P("torque_interface"), ca.if_else(g_ok, g_q, ca.DM.zeros(model.m)))

    th0, th1 = info(s.path_info, "theta_0"), info(s.path_info, "theta_end")
    at_end = ca.logic_and(info(s.path_info, "closed") < 0.5,
                          ca.logic_or(s.theta_star <= th0, s.theta_star >= th1))
    not_conv = s.newton_step > P("newton_tol")
    return Guards(fk_ok, pos_bad, singular, outside, numerical, fault, had, tau, saturated, at_end, not_conv)


def interface_torque(model: Model, kind, g_q):
    """What a robot's torque interface adds to the command (layout TORQUE_*): nothing, g(q), or g(q)
    and the modelled friction tau_f(dq) (non-finite entries, e.g. at v_coulomb = 0, as 0); the
    saturation to tau_max applies to the full torque before it is taken off."""
    off = ca.if_else(kind > TORQUE_WITHOUT_GRAVITY - 0.5, g_q, ca.DM.zeros(model.m))
    if model.tau_f is not None:
        tau_f = ca.vertcat(*[ca.if_else(ca.fabs(t) <= BIG, t, 0.0) for t in ca.vertsplit(model.tau_f)])
        off = off + ca.if_else(kind > TORQUE_WITHOUT_GRAVITY_FRICTION - 0.5, tau_f, ca.DM.zeros(model.m))
    return off


def next_state(s: LawSymbols, fr: Frame, eta1, ch: Channels, ctl: Control, g: Guards):
    """x_next: the integrators frozen while saturated or in fault (anti-windup), reset in
    compliance mode (without inner_integral); the impedance's state by its ZOH (35), held in
    fault; without a usable position the path state (theta*, e_perp, eta1) held. x_next leaves
    unreplaced: output_clean_function replaces its non-finite entries."""
    w_next, dw_next = [], []
    for i in range(3):
        xi_next = impedance.zoh_next(s.zoh, i, ch.w[i], ch.dw[i], ch.f_proj[i])
        w_next.append(xi_next[0])
        dw_next.append(xi_next[1])
    fc = ch.force
    w_next, dw_next = ca.vertcat(*w_next), ca.vertcat(*dw_next)
    if s.with_force:  # force mode: the normal rows along (n_f, n_o)
        wf_next, dwf_next = force.next_deviation(s, fc, ch.w[1:], ch.dw[1:])
        w_next = ca.if_else(fc.force, ca.vertcat(w_next[0], wf_next), w_next)
        dw_next = ca.if_else(fc.force, ca.vertcat(dw_next[0], dwf_next), dw_next)
    w_next = ca.if_else(s.compliant, w_next, ca.DM.zeros(3))
    dw_next = ca.if_else(s.compliant, dw_next, ca.DM.zeros(3))
    hold = ca.logic_or(ca.logic_or(g.fault, g.saturated), g.at_end)
    reset = ca.logic_and(s.compliant, ca.logic_not(ctl.inner_i))
    z_next = ca.if_else(reset, ca.DM.zeros(3), ca.if_else(hold, ctl.z_prev, ctl.z))
    w_next = ca.if_else(g.fault, ch.w, w_next)
    dw_next = ca.if_else(g.fault, ch.dw, dw_next)
    hold_path = lambda new, name: ca.if_else(g.pos_bad, s.state(name), new)
    x_next = ca.vertcat(hold_path(s.theta_star, "theta_star"), hold_path(fr.e_perp, "e_perp"),
                        hold_path(eta1, "eta1"), z_next, w_next, dw_next)
    x_force = force.next_state(s, fc, g.fault) if s.with_force else ca.DM.zeros(force.N_STATES)
    if not s.rot:
        return ca.vertcat(x_next, x_force)
    # the rotational integrators and impedance (35d) under the same policy as the translational
    rr = ctl.rot
    wr_next, dwr_next = rotational.impedance_next(rr["w"], rr["dw"], ch.tau_r, s.zoh, 3)
    wr_next = ca.if_else(s.compliant, wr_next, ca.DM.zeros(3))
    dwr_next = ca.if_else(s.compliant, dwr_next, ca.DM.zeros(3))
    zr_next = ca.if_else(ca.logic_and(s.compliant, ca.logic_not(ctl.inner_i)), ca.DM.zeros(3),
                         ca.if_else(hold, s.state("z_r"), rr["z"]))
    x_next = ca.vertcat(x_next, zr_next, ca.if_else(g.fault, rr["w"], wr_next), ca.if_else(g.fault, rr["dw"], dwr_next))
    if s.model.h_n is not None:  # the redundancy output's integrator, frozen like the others
        x_next = ca.vertcat(x_next, ca.if_else(hold, s.state("z_n"), rr["z_n"]))
    return ca.vertcat(x_next, x_force)


def near_joint_limit(q, q_limits, margin):
    """1 while some joint is within margin of a finite limit (a joint without limits: never)."""
    near = ca.SX(0)
    for i, (lo, hi) in enumerate(zip(*q_limits)):
        if math.isfinite(lo):
            near = ca.logic_or(near, q[i] < lo + margin)
        if math.isfinite(hi):
            near = ca.logic_or(near, q[i] > hi - margin)
    return near


def diagnostics(s: LawSymbols, law: SymbolicLaw, fr: Frame, eta1, ch: Channels, ctl: Control, g: Guards, de_perp):
    """diag (layout diag): the status word and the step's quantities, e_perp still a symbol;
    it leaves unreplaced: output_clean_function replaces its non-finite entries."""
    t, mt = law.terms, s.model.m_t
    status = (s.flags + _bit(ca.logic_not(g.fk_ok), "FK_NO_SOLUTION") + _bit(g.singular, "SINGULAR")
              + _bit(g.outside, "OUTSIDE_NEIGHBOURHOOD") + _bit(g.not_conv, "NEWTON_NOT_CONVERGED")
              + _bit(g.at_end, "PATH_END") + _bit(g.saturated, "TAU_SATURATED") + _bit(fr.reinit, "FRAME_REINIT")
              + _bit(g.numerical, "NUMERICAL"))
    if s.with_force:
        status = status + _bit(ch.force.limit, "FORCE_LIMIT") + _bit(ch.force.lost, "CONTACT_LOST")
    if s.layouts.q_limits is not None:  # an arm: JOINT_LIMIT, a warning (the law's output is sent)
        status = status + _bit(near_joint_limit(s.model.q, s.layouts.q_limits, s.P("joint_limit_margin")),
                               "JOINT_LIMIT")
    y_hat, dy_hat, y_p = ch.y_hat, ch.dy_hat, ch.y_p
    diag = {
        "theta_star": s.theta_star, "eta1": eta1, "eta2": dy_hat[0], "xi1": y_hat[1], "xi2": dy_hat[1],
        "xi3": y_hat[2], "xi4": dy_hat[2], "alpha": t["alpha"], "beta": t["beta"], "v": ctl.v[:3],
        "f_proj": ch.f_proj, "eta1_p": y_p[0], "xi1_p": y_p[1], "xi3_p": y_p[2], "y": s.model.h[:mt],
        "e_par": fr.e_par, "e_perp2": t["e_perp2"], "hadamard": g.hadamard, "newton_step": s.newton_step,
        "status": status, "e_perp": law.e_perp, "de_perp": de_perp,
        "f_n": ch.force.f_n, "f_n_ref": ca.if_else(ch.force.force, s.f_set, 0.0) if s.with_force else 0.0,
        "xi_f": force.to_force_frame(ch.force, y_hat[1:])[0], "xi_o": force.to_force_frame(ch.force, y_hat[1:])[1],
    }
    if s.rot:
        rr = ctl.rot
        diag.update({"zeta": t["zeta"], "dzeta": t["Jhat_dq"][mt:mt + s.model.m_r], "zeta_p": rr["zeta_p"],
                     "f_proj_r": ch.tau_r, "v_r": rr["v_r"], "rot_error": t["rot_error"]})
        if s.model.h_n is not None:
            diag.update({"redundancy": rr["y_n"], "dredundancy": rr["dy_n"], "redundancy_ref": rr["y_n_ref"],
                         "v_n": rr["v_n"]})
    DIAG = s.layouts.diag
    diag_vec = ca.vertcat(*[diag[n] for n in DIAG.names()])
    assert diag_vec.numel() == DIAG.size
    return diag_vec


def law_function(model: Model, frenet: bool = False, with_force: bool = False):
    """pfc_law: everything after theta* is known, as one SX function: the frame (46), the arc
    length (38), the coordinates (13)-(20) and the projected force (34), the impedance (35),
    the controller (49) or (36), the feedback law (30), the guards and the safe output, the next
    state and the diagnostics. frenet=True builds the baseline with the Frenet-Serret normal
    instead of the parallel transport frame (Sec. I); with_force=True force mode's law
    (pfc_law_force, codegen/force.py), a branch of its own so that the other modes pay nothing."""
    s = law_symbols(model, with_force)
    fr = frame_update(s, frenet)  # (46) parallel transport update of e_perp at theta*_k
    law = symbolic_law(s)  # (30), e_perp and v free: J_hat (25), xi1 (17), xi3 (18), alpha (12), beta (15)
    eta1 = eta1_update(s)  # (38) arc-length increment
    ch = translational_channels(s, law, eta1)  # y_hat, (34) projected force, (35) impedance
    ctl = control_input(s, law, ch)  # (49) position control or (36) inner loop: v
    tau_raw, de_perp = frenet_correction(s, law, fr)  # the Frenet-Serret baseline's e_perp-dot
    g = guards(s, law, tau_raw, ch.force.limit if s.with_force else None)  # status bits, safe output, saturation
    x_next = next_state(s, fr, eta1, ch, ctl, g)  # anti-windup, the ZOH of (35), the path state
    diag_vec = diagnostics(s, law, fr, eta1, ch, ctl, g, de_perp)
    # e_perp and v were symbols for the differentiation; now they take their values
    syms = ca.vertcat(law.e_perp, law.v)
    vals = ca.vertcat(fr.e_perp, ca.substitute(ctl.v, law.e_perp, fr.e_perp))
    # the auxiliary symbols (the DELTA's y) take the values the step's output_function computed,
    # so pfc_law does not evaluate h(q) a second time
    tau, x_next, diag_vec = (ca.substitute(ca.substitute(ex, syms, vals), model.aux, s.aux)
                             for ex in (g.tau, x_next, diag_vec))
    ins, names = s.signature()
    name = ("pfc_law_frenet" if frenet else "pfc_law") + ("_force" if with_force else "")
    return function(name, ins, [tau, x_next, diag_vec], names, ["tau", "x_next_raw", "diag_raw"])


def output_clean_function(model: Model):
    """pfc_output_clean: the step's outputs made finite, entry by entry: a non-finite (or beyond
    +-BIG) entry of x_next is replaced by the carried state's, of diag by 0 (tau is already
    finite and saturated in pfc_law). The identity where every entry is finite, so the C guard
    in front of the step (c_source.guard_steps) calls it only when one sum of magnitudes over
    the outputs says some entry is not."""
    L = layouts_of(model)
    STATE, DIAG = L.state, L.diag
    x_next, diag, x = ca.SX.sym("x_next_raw", STATE.size), ca.SX.sym("diag_raw", DIAG.size), ca.SX.sym("x", STATE.size)
    x_clean = ca.vertcat(*[ca.if_else(ca.fabs(x_next[i]) <= BIG, x_next[i], x[i]) for i in range(STATE.size)])
    d_clean = ca.vertcat(*[ca.if_else(ca.fabs(diag[i]) <= BIG, diag[i], 0.0) for i in range(DIAG.size)])
    return function("pfc_output_clean", [x_next, diag, x], [x_clean, d_clean], ["x_next_raw", "diag_raw", "x"],
                    ["x_next", "diag"])


def inputs_ok_function(model: Model):
    """1 where every measured, carried and parameter input and path_info is finite and within
    +-BIG: one sum of |entries| (a sum of non-negative doubles is at least each term, and NaN or
    Inf makes it NaN or Inf), so the common case pays one add per entry and no per-entry
    replacement."""
    ins = list(step_inputs(ca.SX, model)) + [table_symbols(ca.SX)[3]]
    total = 0
    for i, v in enumerate(ins):
        total = total + ca.sum1(ca.fabs(v[:checked_ctrl_size(model)] if i == 5 else v))  # 5: p_ctrl
    return function(f"{model.name}_inputs_ok", ins, [total <= BIG],
                    ["q", "dq", "f_meas", "x", "ref", "p_ctrl", "p_robot", "path_info"], ["ok"])


def newton_in_segment_function():
    """Up to NEWTON_ITERS Newton steps (37) in one segment (theta*_{k-1}'s), the same arithmetic
    as pfc_newton: NEWTON_ITERS - 1 steps, then the last one only where the step before it was
    not below newton_tol (a branch: converged, the last step would move theta* by about
    |step|^2 times the path's curvature, below newton_tol^2; NEWTON_NOT_CONVERGED still compares
    the last step taken with newton_tol). in_segment = 1 when every iterate stays in that segment,
    i.e. when a segment lookup at each iterate (knots strictly increasing) would have returned
    the same segment; d_s: the arc length from theta to the last iterate in that segment (38)."""
    y = ca.SX.sym("y_t", 3)
    c = ca.SX.sym("c", N_COEF)
    ths, th = ca.SX.sym("theta_s"), ca.SX.sym("theta")
    _, _, _, p_info = table_symbols(ca.SX)
    step_max, th_next, first, last = ca.SX.sym("step_max"), ca.SX.sym("theta_next_knot"), ca.SX.sym("first"), ca.SX.sym("last")
    tol = ca.SX.sym("newton_tol")
    newton = newton_function()
    ins = [y, c, ths, th, p_info, step_max, th_next, first, last]
    names = ["y_t", "c", "theta_s", "theta", "path_info", "step_max", "theta_next_knot", "first", "last"]

    def iterate(th, in_seg, n):
        step = 0
        for _ in range(n):
            th, step = newton(y, c, ths, th, p_info, step_max)
            in_seg = ca.logic_and(in_seg, ca.logic_and(ca.logic_or(first, th >= ths), ca.logic_or(last, th < th_next)))
        return th, step, in_seg

    th_h, step_h, in_h = iterate(th, 1, NEWTON_ITERS - 1)
    # the segment theta*_{k-1} was looked up in: finite, and theta*_{k-1}'s (segment_ok)
    head = function("pfc_newton_head", ins + [tol], [th_h, step_h, in_h, step_h <= tol,
                                                     segment_ok(th, c, ths, th_next, first, last)],
                    names + ["newton_tol"], ["theta_next", "step", "in_segment", "converged", "segment_ok"])
    th_k, step_k, in_k = ca.SX.sym("theta_k"), ca.SX.sym("step_k"), ca.SX.sym("in_segment_k")
    tail_ins = ins[:3] + [th_k] + ins[4:] + [step_k, in_k]
    tail_names = names[:3] + ["theta"] + names[4:] + ["step_in", "in_segment_in"]
    th_l, step_l, in_l = iterate(th_k, in_k, 1)
    last_step = function("pfc_newton_last", tail_ins, [th_l, step_l, in_l], tail_names, ["theta_next", "step", "in_segment"])
    done = function("pfc_newton_done", tail_ins, [th_k, step_k, in_k], tail_names, ["theta_next", "step", "in_segment"])
    finish = switch("pfc_newton_finish", done, last_step)
    # (38) over [theta*_{k-1}, theta*_k]: ARC_SHORT_POINTS Gauss-Legendre points where the interval
    # is at most ARC_SHORT_FRACTION of the segment's knot span (every step of a run at path speed:
    # the rule's error there is below rounding), else ARC_GAUSS_POINTS
    arc_names = (["c", "theta_s", "theta0", "theta"], ["d_s"])
    arc = switch("pfc_newton_arc_switch",
                 function("pfc_newton_arc_short", [c, ths, th, th_k],
                          [arc_length_between(c, ths, th, th_k, ARC_SHORT_POINTS)], *arc_names),
                 function("pfc_newton_arc", [c, ths, th, th_k], [arc_length_between(c, ths, th, th_k)], *arc_names))



    def in_segment(y_m, c_m, ths_m, th_m, p_m, sm_m, tn_m, f_m, l_m, tol_m):
        """MX: called in the step's common branch itself (a function around the three would
        copy every argument once more, about as much as the skipped step saves)."""
        th_1, step_1, in_1, conv, seg_ok = head(y_m, c_m, ths_m, th_m, p_m, sm_m, tn_m, f_m, l_m, tol_m)
        th_2, step_2, in_2 = finish(conv, y_m, c_m, ths_m, th_1, p_m, sm_m, tn_m, f_m, l_m, step_1, in_1)
        short = ca.fabs(th_2 - th_m) <= ARC_SHORT_FRACTION * (tn_m - ths_m)
        return th_2, step_2, in_2, arc(short, c_m, ths_m, th_m, th_2), seg_ok
    return in_segment


def _newton_branches(newton, arc, name):
    """The two branches after the in-segment Newton iterations: keep their result (the common
    case), or redo (37) with a segment lookup at each iterate (an iterate left the segment) and
    take the arc length (38) as the difference of s(theta) at both ends."""
    y_t, theta0 = ca.MX.sym("y_t", 3), ca.MX.sym("theta0")
    knots, arclen, coeffs, p_info = table_symbols(ca.MX)
    step_max = ca.MX.sym("step_max")
    c0, ths0, idx0 = ca.MX.sym("c0", N_COEF), ca.MX.sym("theta_s0"), ca.MX.sym("idx0")
    th_f, step_f, d_s_f = ca.MX.sym("theta_f"), ca.MX.sym("step_f"), ca.MX.sym("d_s_f")
    ins = [y_t, theta0, knots, arclen, coeffs, p_info, step_max, c0, ths0, idx0, th_f, step_f, d_s_f]
    names = ["y_t", "theta0", "path_knots", "path_arclen", "path_coeffs", "path_info", "step_max", "c0",
             "theta_s0", "idx0", "theta_f", "step_f", "d_s_f"]
    outs = ["theta_star", "step", "c", "theta_s", "idx", "d_s", "path_ok"]
    keep = function("pfc_newton_keep", ins, [th_f, step_f, c0, ths0, idx0, d_s_f, ca.MX(1.0)], names, outs)
    theta, c, ths = theta0, c0, ths0
    step = ca.MX(0)
    checked = segment_ok_function()
    n_last = p_info[PATH_INFO.index("n_seg")] - 1

    def lookup(th):  # a lookup whose segment is checked as theta*_{k-1}'s was (segment_ok)
        i, c_i, ths_i = lookup_segment(th, knots, coeffs, p_info)
        return i, c_i, ths_i, checked(th, c_i, ths_i, knots[i + 1], i <= 0, i >= n_last)

    ok = 1
    for i in range(NEWTON_ITERS):  # (37), fixed budget, segment lookup in each iteration
        if i > 0:  # the first iteration starts in theta*_{k-1}'s segment, looked up before
            _, c, ths, ok_i = lookup(theta)
            ok = ca.logic_and(ok, ok_i)
        theta, step = newton(y_t, c, ths, theta, p_info, step_max)
    idx, c, ths, ok_i = lookup(theta)
    a1, a0 = arclen[idx], arclen[idx0]
    ok = ca.logic_and(ca.logic_and(ok, ok_i), ca.fabs(a1) + ca.fabs(a0) <= BIG)
    d_s = arc(c, ths, a1, theta) - arc(c0, ths0, a0, theta0)
    relookup = function("pfc_newton_lookup", ins, [theta, step, c, ths, idx, d_s, ok], names, outs)
    return switch(name, keep, relookup)


def _zoh_channels(model: Model, P):
    """(m, d, k) of every impedance channel (3 translational, m_r rotational) and Ts."""
    channels = [(P("m_d")[i], P("d_d")[i], P("k_d")[i]) for i in range(3)]
    channels += [(P("m_r_d")[i], P("d_r_d")[i], P("k_r_d")[i]) for i in range(model.m_r)]
    return channels, P("Ts")


def zoh_key(model: Model, P):
    """The parameters the ZOH depends on, in the order of p_ctrl's zoh_for: m_d, d_d, k_d
    (and m_r_d, d_r_d, k_r_d), Ts."""
    names = ["m_d", "d_d", "k_d"] + (["m_r_d", "d_r_d", "k_r_d"] if model.m_r else [])
    return ca.vertcat(*[P(n) for n in names], P("Ts"))


def zoh_compute_function(model: Model):
    """Phi and Gamma of the exact ZOH discretisation of (35) (and (35d)) for every impedance
    channel from m, d, k, Ts: a few exponentials each, and only the overdamped formulas (two
    exponentials) where every channel is overdamped (Table II: zeta = 5) — the numbers the
    general formulas give there. MX: a branch between the two."""
    CONTROL = layouts_of(model).ctrl
    p = ca.SX.sym("p_ctrl", CONTROL.size)
    P = lambda name: blk(p, CONTROL, name)
    channels, Ts = _zoh_channels(model, P)

    def zoh(name, overdamped_only):
        out = sum((impedance.zoh_entries(m, d, k, Ts, overdamped_only) for m, d, k in channels), [])
        return function(f"{model.name}_{name}", [p], [ca.vertcat(*out)], ["p_ctrl"], ["zoh"])

    all_over = 1
    for m, d, k in channels:
        all_over = ca.logic_and(all_over, impedance.overdamped(m, d, k, Ts))
    over = function(f"{model.name}_impedance_overdamped", [p], [all_over], ["p_ctrl"], ["overdamped"])
    general = switch(f"{model.name}_impedance_regime", zoh("impedance_zoh_overdamped", True),
                     zoh("impedance_zoh", False), kind="mode")
    q = ca.MX.sym("p_ctrl", CONTROL.size)
    return function(f"{model.name}_impedance_compliance", [q], [general(over(q), q)], ["p_ctrl"], ["zoh"])


def zoh_setup_function(model: Model, prefix: str = ""):
    """pfc_zoh: the ZOH of (35) for p_ctrl's impedance parameters and Ts, and those parameters
    (p_ctrl's zoh, zoh_for), computed once at set-up by the same generated code the step runs
    where they are not given (so the step's numbers are the same bit for bit either way)."""
    CONTROL = layouts_of(model).ctrl
    q = ca.MX.sym("p_ctrl", CONTROL.size)
    return function(prefix + "pfc_zoh", [q], [zoh_compute_function(model)(q), zoh_key(model, lambda n: blk(q, CONTROL, n))],
                    ["p_ctrl"], ["zoh", "zoh_for"])


def zoh_function(model: Model):
    """The zoh vector of pfc_law: in compliance mode p_ctrl's zoh where p_ctrl's zoh_for equals
    the impedance parameters and Ts (pfc_zoh filled them in at set-up), else computed here
    (zoh_compute_function); in position mode zeros (unused)."""
    CONTROL = layouts_of(model).ctrl
    p = ca.SX.sym("p_ctrl", CONTROL.size)
    P = lambda name: blk(p, CONTROL, name)
    key, given_for = zoh_key(model, P), P("zoh_for")
    same = 1
    for i in range(key.numel()):
        same = ca.logic_and(same, given_for[i] == key[i])
    matches = function(f"{model.name}_impedance_given_for", [p], [same], ["p_ctrl"], ["same"])
    given = function(f"{model.name}_impedance_given", [p], [P("zoh")], ["p_ctrl"], ["zoh"])
    choose = switch(f"{model.name}_impedance_source", given, zoh_compute_function(model))
    q = ca.MX.sym("p_ctrl", CONTROL.size)
    compliance = function(f"{model.name}_impedance_compliance_mode", [q], [choose(matches(q), q)], ["p_ctrl"], ["zoh"])
    position = function(f"{model.name}_impedance_none", [p], [ca.SX.zeros(zoh_size(model))], ["p_ctrl"], ["zoh"])
    return switch(f"{model.name}_impedance_switch", compliance, position, kind="mode")


def zoh_size(model: Model) -> int:
    """Entries of the zoh vector: ZOH_SIZE per impedance channel (3 translational, m_r rotational)."""
    return impedance.ZOH_SIZE * (3 + model.m_r)


class StepParts:
    """The functions a step's branches call, built once so that the C holds each once."""

    def __init__(self, model: Model, frenet: bool):
        tag = "_frenet" if frenet else ""
        self.model = model
        self.output = output_function(model)
        self.newton = newton_function()
        self.newton_in_segment = newton_in_segment_function()
        self.arc = arc_length_function()
        self.newton_branches = _newton_branches(self.newton, self.arc, f"{model.name}_pfc_newton_switch{tag}")
        self.zoh = zoh_function(model)
        # force mode's law and the other modes' (a branch: C if/else on p_ctrl's mode)
        self.law = switch(f"{model.name}_pfc_law_mode{tag}", law_function(model, frenet, True),
                          law_function(model, frenet), kind="force")
        self.clean = output_clean_function(model)


def force_profile_at(p_ctrl, CONTROL, idx, theta, theta_s):
    """Force mode's set force at theta* (MX): f_d, or where force_profile = 1 the profile's
    polynomial of segment idx (the position's, as the orientation's lookup_quat) at theta -
    theta_s; and 1 where the coefficients read are finite (else f_d, and NONFINITE_INPUT)."""
    if force.PROFILE_TABLE not in CONTROL.offsets:  # a layout without force mode (never generated)
        return p_ctrl[CONTROL.index("f_d")], 1
    n = force.PROFILE_COEF
    c = segment_block(p_ctrl, CONTROL.index(force.PROFILE_TABLE), n, idx)
    u = theta - theta_s
    value = c[n - 1]
    for j in range(n - 2, -1, -1):  # Horner
        value = value * u + c[j]
    on = p_ctrl[CONTROL.index(force.PROFILE_FLAG)] > 0.5
    finite = ca.sum1(ca.fabs(c)) <= BIG
    f_set = ca.if_else(ca.logic_and(on, finite), value, p_ctrl[CONTROL.index("f_d")])
    return f_set, ca.logic_or(ca.logic_not(on), finite)


def redundancy_table_at(p_ctrl, CONTROL, idx):
    """A redundant arm's segment idx of redundancy_table (MX): its PROFILE_COEF coefficients (zeros
    where they are not finite), and 0 where redundancy_profile = 1 and they are not (NONFINITE_INPUT)."""
    c = segment_block(p_ctrl, CONTROL.index(REDUNDANCY_TABLE), PROFILE_COEF, idx)
    finite = ca.sum1(ca.fabs(c)) <= BIG
    on = p_ctrl[CONTROL.index(REDUNDANCY_FLAG)] > 0.5
    return ca.if_else(finite, c, ca.MX.zeros(PROFILE_COEF)), ca.logic_or(ca.logic_not(on), finite)


def step_core(parts: StepParts, q, dq, f, x, ref, p_ctrl, p_robot, knots, arclen, coeffs, p_info, path_quat, flags):
    """Everything after the inputs are known to be finite (MX expressions): y = h(q), Newton
    (37), the arc length (38), the impedance's ZOH and pfc_law. flags: the sanitizer's bits."""
    model = parts.model
    L = layouts_of(model)
    STATE, CONTROL = L.state, L.ctrl
    y_t, valid, aux = parts.output(q)
    theta0 = clamp_theta(wrap_theta(x[STATE.index("theta_star")], p_info), p_info)
    idx0, c0, ths0 = lookup_segment(theta0, knots, coeffs, p_info)
    step_max = p_ctrl[CONTROL.index("theta_step_max")]
    # (37) in theta*_{k-1}'s segment, one lookup; only if an iterate leaves it, with a lookup each
    first, last = idx0 <= 0, idx0 >= p_info[PATH_INFO.index("n_seg")] - 1
    th_f, step_f, in_seg, d_s_f, seg_ok = parts.newton_in_segment(y_t, c0, ths0, theta0, p_info, step_max,
                                                                  knots[idx0 + 1], first, last,
                                                                  p_ctrl[CONTROL.index("newton_tol")])
    theta, step, c, ths, idx, d_s, path_ok = parts.newton_branches(in_seg, y_t, theta0, knots, arclen, coeffs,
                                                                   p_info, step_max, c0, ths0, idx0, th_f, step_f,
                                                                   d_s_f)
    compliant = p_ctrl[CONTROL.index("mode")] > MODE_COMPLIANCE - 0.5
    zoh = parts.zoh(compliant, p_ctrl)
    f_set, profile_ok = force_profile_at(p_ctrl, CONTROL, idx, theta, ths)
    tables_ok = ca.logic_and(ca.logic_and(seg_ok, path_ok), profile_ok)
    if model.h_n is not None:  # the extra output's reference table: same knots, same index as the position's
        c_n, table_ok = redundancy_table_at(p_ctrl, CONTROL, idx)
        tables_ok = ca.logic_and(tables_ok, table_ok)
    law_args = [q, dq, f, x, ref, p_ctrl, p_robot, theta, c, ths, d_s, p_info, step, flags, zoh, valid, aux,
                tables_ok, f_set]
    if path_quat is not None:  # the orientation's segment: same knots, same index as the position's
        law_args.append(lookup_quat(idx, path_quat))
    if model.h_n is not None:
        law_args.append(c_n)
    return parts.law(p_ctrl[CONTROL.index("mode")] > MODE_FORCE - 0.5, *law_args)


def step_function(model: Model, q_nominal, p_robot_nominal, frenet: bool = False, prefix: str = ""):
    """pfc_step: one whole 1 ms control step (pfc_step_frenet: the Frenet-Serret baseline, a
    separate entry point so that the production step does not evaluate the baseline).

    One finiteness test of all inputs selects the branch (CasADi's Switch, a C if/else): the
    common one runs the step on the inputs as they are; the rare one replaces every non-finite
    entry first and reports it. Both give the numbers of an always-sanitising step."""
    parts = StepParts(model, frenet)
    sanitize = sanitize_function(model)
    q, dq, f, x, ref, p_ctrl, p_robot = step_inputs(ca.MX, model)
    knots, arclen, coeffs, p_info = table_symbols(ca.MX)
    rot = model.R is not None
    path_quat = quat_table_symbol(ca.MX) if rot else None
    ins = [q, dq, f, x, ref, p_ctrl, p_robot, knots, arclen, coeffs, p_info]
    names = ["q", "dq", "f_meas", "x", "ref", "p_ctrl", "p_robot", "path_knots", "path_arclen", "path_coeffs",
             "path_info"]
    if rot:
        ins.append(path_quat)
        names.append("path_quat")
    tables = (knots, arclen, coeffs, p_info, path_quat)
    outs = ["tau", "x_next", "diag"]
    tag = "_frenet" if frenet else ""
    # the common branch: the step on the inputs as they are (pfc_step_raw: without the output's
    # per-entry replacement, which the C guard runs only where an output is not finite)
    raw = ca.Function("pfc_step_raw" + tag, ins, step_core(parts, q, dq, f, x, ref, p_ctrl, p_robot, *tables,
                                                             ca.MX(0.0)), names, ["tau", "x_next_raw", "diag_raw"],
                      {"cse": True, "never_inline": True})  # its own C function: the guard calls it
    tau_r, x_next_r, diag_r = raw(*ins)
    clean = function("pfc_step_as_is" + tag, ins, [tau_r, *parts.clean(x_next_r, diag_r, x)], names, outs)
    qs, dqs, fs, xs, refs, pcs, prs, infos, flags = sanitize(q, dq, f, x, ref, p_ctrl, p_robot, p_info,
                                                              ca.DM(q_nominal), ca.DM(p_robot_nominal))
    tau_s, x_next_s, diag_s = step_core(parts, qs, dqs, fs, xs, refs, pcs, prs, knots, arclen, coeffs, infos,
                                        path_quat, flags)
    dirty = function("pfc_step_sanitized" + tag, ins, [tau_s, *parts.clean(x_next_s, diag_s, xs)], names, outs)
    branch = switch(prefix + "pfc_step_switch" + tag, clean, dirty)
    ok = inputs_ok_function(model)(q, dq, f, x, ref, p_ctrl, p_robot, p_info)
    return function(prefix + ("pfc_step_frenet" if frenet else "pfc_step"), ins, branch(ok, *ins), names, outs)


def _gauss_legendre(n):
    import numpy as np
    return np.polynomial.legendre.leggauss(n)


def arc_length_in_segment(c, ths, theta):
    """Arc length from the segment's first knot to theta (Gauss-Legendre, ARC_GAUSS_POINTS)."""
    return arc_length_between(c, ths, ths, theta)


def arc_length_between(c, ths, a, b, points=ARC_GAUSS_POINTS):
    """Arc length of the segment (coefficients c, first knot ths) from theta = a to b
    (Gauss-Legendre, `points` points)."""
    xg, wg = _gauss_legendre(points)
    h = b - a
    total = 0
    for xi, wi in zip(xg, wg):
        th = a + 0.5 * h * (xi + 1)
        _, s1, _, _ = sigma_derivatives(c, ths, th)
        total = total + 0.5 * h * wi * ca.norm_2(s1)
    return total


def arc_length_function():
    """pfc_arc_length: s(theta) = path_arclen[s] + arc length from the segment's first knot (13)."""
    c, ths, s0, th = ca.SX.sym("c", N_COEF), ca.SX.sym("theta_s"), ca.SX.sym("arclen_s"), ca.SX.sym("theta")
    return function("pfc_arc_length", [c, ths, s0, th], [s0 + arc_length_in_segment(c, ths, th)],
                    ["c", "theta_s", "arclen_s", "theta"], ["s"])


def init_function(model: Model, prefix: str = ""):
    """pfc_init: global projection by evenly spread samples (V-B 1), Newton refinement,
    initial e_perp from e_ref (39), eta1 from the arc-length table; returns x_0."""
    L = layouts_of(model)
    STATE, CONTROL = L.state, L.ctrl
    # global search: a serial loop over the segments (mapaccum), samples inside each
    acc = ca.SX.sym("acc", 2)  # (best squared distance, best theta)
    y = ca.SX.sym("y_t", 3)
    c = ca.SX.sym("c", N_COEF)
    th_a, th_b, s_idx, n_seg = ca.SX.sym("th_a"), ca.SX.sym("th_b"), ca.SX.sym("s"), ca.SX.sym("n_seg")
    best = acc
    K = INIT_SAMPLES_PER_SEGMENT
    for j in range(K + 1):
        th = th_a + (th_b - th_a) * j / K
        d2 = ca.sumsqr(y - segment_sigma(c, th_a, th))
        better = ca.logic_and(s_idx < n_seg, d2 < best[0])
        best = ca.if_else(better, ca.vertcat(d2, th), best)
    body = function("pfc_init_search", [acc, y, c, th_a, th_b, s_idx, n_seg], [best])
    search = body.mapaccum("pfc_init_scan", NSEG_MAX)

    output = output_function(model)
    newton = newton_function()
    q = ca.MX.sym("q", model.m)
    p_ctrl = ca.MX.sym("p_ctrl", CONTROL.size)
    knots, arclen, coeffs, p_info = table_symbols(ca.MX)
    y_t, valid, _ = output(q)
    C = ca.reshape(coeffs, N_COEF, NSEG_MAX)
    res = search(ca.DM([1e300, 0.0]), y_t, C, knots[:NSEG_MAX].T, knots[1:].T,
                 ca.DM(list(range(NSEG_MAX))).T, p_info[0])
    theta = res[1, -1]
    step = ca.MX(0)
    step_max = p_ctrl[CONTROL.index("theta_step_max")]
    for _ in range(INIT_NEWTON_ITERS):
        _, c_i, ths_i = lookup_segment(theta, knots, coeffs, p_info)
        theta, step = newton(y_t, c_i, ths_i, theta, p_info, step_max)
    idx, c_i, ths_i = lookup_segment(theta, knots, coeffs, p_info)
    e_ref = p_ctrl[CONTROL.slice("e_ref")]
    seg_fun = _init_tail_function()
    x0, eta_local = seg_fun(c_i, ths_i, theta, e_ref)
    eta1 = arclen[idx] + eta_local
    x0 = ca.vertcat(x0[0], x0[1:4], eta1, ca.MX.zeros(STATE.size - 5))
    status = ca.if_else(valid >= 0, 0.0, float(status_bit("FK_NO_SOLUTION"))) + \
        ca.if_else(step > p_ctrl[CONTROL.index("newton_tol")], float(status_bit("NEWTON_NOT_CONVERGED")), 0.0)
    return function(prefix + "pfc_init", [q, p_ctrl, knots, arclen, coeffs, p_info], [x0, status],
                       ["q", "p_ctrl", "path_knots", "path_arclen", "path_coeffs", "path_info"],
                       ["x0", "status"])


def _init_tail_function():
    c = ca.SX.sym("c", N_COEF)
    ths, th = ca.SX.sym("theta_s"), ca.SX.sym("theta")
    e_ref = ca.SX.sym("e_ref", 3)
    e_par = frame.e_par_of(c, ths, th)
    e_perp = frame.initial_e_perp(e_par, e_ref)  # (39)
    return function("pfc_init_frame", [c, ths, th, e_ref],
                       [ca.vertcat(th, e_perp), arc_length_in_segment(c, ths, th)])
