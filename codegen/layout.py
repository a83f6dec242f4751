"""Vector layouts shared by the generated C, its header and the Python runtime.

Every input and output of the generated functions that carries more than one
quantity is a flat vector of doubles; this module names its entries once.
The generator writes these tables into `generated/pfcgen_meta.json` and into
the C header, so the runtime never hard-codes an offset. Pure Python: no
CasADi import, so it can be read anywhere.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import force_layout

NSEG_MAX = 256  # compile-time maximum number of spline segments (47)
NEWTON_ITERS = 4  # fixed Newton iterations (37) per control step
INIT_NEWTON_ITERS = 30  # Newton iterations after the global search in pfc_init
INIT_SAMPLES_PER_SEGMENT = 16  # evenly spread samples per segment for the global search
ARC_GAUSS_POINTS = 8  # Gauss-Legendre points for partial-segment arc length
ARC_SHORT_POINTS = 4  # ... for a step's increment of eta1 (38) over at most ARC_SHORT_FRACTION
ARC_SHORT_FRACTION = 1.0 / 16.0  # of its segment's knot span (error at rounding level: tests/test_path.py)
ZOH_SIZE = 6  # ZOH entries per impedance channel (35): Phi column-major (2x2), then Gamma (2)
CASADI_INT = "long long int"  # one place for the integer type of the generated C
PLANT_SUBSTEPS = 10  # RK4 sub-steps of the plant per control period
REDUNDANCY_FLAG = "redundancy_profile"  # p_ctrl's switch of a 7-joint arm's extra output to its spline table
REDUNDANCY_TABLE = "redundancy_table"  # ... and that table, behind the force profile's
JOINT_LIMIT_MARGIN = math.radians(5.0)  # p_ctrl joint_limit_margin (arms): JOINT_LIMIT within it of a limit
OBSERVER_BANDWIDTH = 100.0  # Hz, p_ctrl observer_bandwidth: the velocity observer's (codegen/observer.py)


@dataclass(frozen=True)
class Entry:
    name: str
    size: int = 1
    nominal: tuple[float, ...] | float = 0.0
    unit: str = "-"
    doc: str = ""


@dataclass
class Layout:
    """An ordered list of named blocks inside one flat vector."""

    name: str
    entries: list[Entry]
    offsets: dict[str, int] = field(init=False)

    def __post_init__(self):
        self.offsets = {}
        off = 0
        for e in self.entries:
            self.offsets[e.name] = off
            off += e.size
        self.size = off

    def slice(self, name: str) -> slice:
        o = self.offsets[name]
        return slice(o, o + self.entry(name).size)

    def index(self, name: str) -> int:
        return self.offsets[name]

    def entry(self, name: str) -> Entry:
        for e in self.entries:
            if e.name == name:
                return e
        raise KeyError(f"{self.name} has no entry {name!r}")

    def names(self) -> list[str]:
        return [e.name for e in self.entries]

    def nominal(self) -> list[float]:
        out: list[float] = []
        for e in self.entries:
            if isinstance(e.nominal, tuple):
                out.extend(float(v) for v in e.nominal)
            else:
                out.extend([float(e.nominal)] * e.size)
        return out

    def to_json(self) -> dict:
        return {
            "size": self.size,
            "entries": [
                {"name": e.name, "offset": self.offsets[e.name], "size": e.size,
                 "nominal": list(e.nominal) if isinstance(e.nominal, tuple) else e.nominal,
                 "unit": e.unit, "doc": e.doc}
                for e in self.entries
            ],
        }


# Rotational default gains: the triple pole of Table I's transversal channel (-50 1/s), and a
# rotational impedance chosen like Table II (m, k, zeta = 5, d = 2 zeta sqrt(m k)).
A_ROT = (125000.0, 7500.0, 150.0)
M_ROT, K_ROT, ZETA_ROT = 0.005, 20.0, 5.0
D_ROT = 2 * ZETA_ROT * (M_ROT * K_ROT) ** 0.5
ROT_ERROR_MAX = 2.6179938779914944  # 150 degrees: there the quaternion error's kinematic matrix has cos(75 deg)


def state_layout(m_r: int = 0, m_n: int = 0) -> Layout:
    """The one explicit controller-state vector, carried from step k-1 to step k."""
    entries = [
        Entry("theta_star", 1, 0.0, "path parameter", "previous optimal path parameter theta*_{k-1} (9), (37)"),
        Entry("e_perp", 3, 0.0, "-", "previous first normal e_perp,{k-1} of the parallel transport frame (46)"),
        Entry("eta1", 1, 0.0, "m", "arc length eta1_{k-1} (13), (38) with the exact increment"),
        Entry("z", 3, 0.0, "m s", "integrators of e_eta^p, e_xi1^p, e_xi3^p for the integral action of (49)"),
        Entry("w", 3, 0.0, "m", "impedance deviations (eta1^p - eta1^d, xi1^p - xi1^d, xi3^p - xi3^d) (35)"),
        Entry("dw", 3, 0.0, "m/s", "time derivatives of w (35)"),
    ]
    if m_r:
        entries += [
            Entry("z_r", m_r, 0.0, "rad s", "integrators of the rotational error e_r^p (49)"),
            Entry("w_r", m_r, 0.0, "rad", "rotational impedance deviation zeta1^p - zeta1^d (35d)"),
            Entry("dw_r", m_r, 0.0, "rad/s", "time derivative of w_r (35d)"),
        ]
    if m_n:
        entries.append(Entry("z_n", m_n, 0.0, "rad s", "integrator of the redundancy output's error for (49)"))
    return Layout("x", entries + force_layout.state_entries(Entry))


def reference_layout(m_r: int = 0) -> Layout:
    """Tangential and transversal references. Position mode: eta1^p, xi1^p, xi3^p of (49).
    Compliance mode: the desired motion eta1^d (and xi^d, normally zero) of (35)."""
    entries = [
        Entry("eta1", 1, 0.0, "m", "tangential reference eta1^p (position) or eta1^d (compliance)"),
        Entry("deta1", 1, 0.0, "m/s", "its first time derivative"),
        Entry("ddeta1", 1, 0.0, "m/s^2", "its second time derivative"),
        Entry("xi1", 1, 0.0, "m", "transversal reference along e_perp"),
        Entry("dxi1", 1, 0.0, "m/s", ""),
        Entry("ddxi1", 1, 0.0, "m/s^2", ""),
        Entry("xi3", 1, 0.0, "m", "transversal reference along e_perp2"),
        Entry("dxi3", 1, 0.0, "m/s", ""),
        Entry("ddxi3", 1, 0.0, "m/s^2", ""),
    ]
    if m_r:
        entries += [
            Entry("zeta", m_r, 0.0, "rad", "rotational reference zeta1^p / zeta1^d relative to sigma_R(theta*), normally 0"),
            Entry("dzeta", m_r, 0.0, "rad/s", ""),
            Entry("ddzeta", m_r, 0.0, "rad/s^2", ""),
        ]
    return Layout("ref", entries)


def control_layout(m_r: int = 0, tau_max=400.0, m_n: int = 0, n_ref: float = 0.0,
                   joint_limits: bool = False) -> Layout:
    """Controller parameters: Table I (gains of (49)) and Table II (impedance (35)) are the defaults;
    joint_limits (arms): the JOINT_LIMIT margin, last, so that every other offset stays."""
    entries = [
        Entry("Ts", 1, 1e-3, "s", "sampling time"),
        Entry("mode", 1, MODE_POSITION, "-", "0: position control (49); 1: compliance control (35), (36); "
                                              "2: force mode (one normal direction tracks f_d)"),
        Entry("a_eta", 3, (42875.0, 3675.0, 105.0), "1/s^3, 1/s^2, 1/s", "a_eta,0..2 of (49), Table I"),
        Entry("a_xi", 3, (125000.0, 7500.0, 150.0), "1/s^3, 1/s^2, 1/s", "a_xi,0..2 of (49), Table I"),
        Entry("m_d", 3, (0.3, 0.3, 0.3), "kg", "m_par^d, m_perp^d, m_perp2^d, Table II"),
        Entry("d_d", 3, (300.0, 122.47448713915891, 122.47448713915891), "N s/m",
              "d^d = 2 zeta sqrt(m k) with zeta = 5, Table II"),
        Entry("k_d", 3, (3000.0, 500.0, 500.0), "N/m", "k_par^d, k_perp^d, k_perp2^d, Table II"),
        Entry("tau_max", len(tau_max) if isinstance(tau_max, tuple) else 1, tau_max, "N (N m)",
              "drive force (torque) limit, one or one per drive; the output is saturated to +-tau_max"),
        Entry("alpha_max", 1, 0.9, "-", "feasible neighbourhood alpha < alpha_max < 1 (12)"),
        Entry("newton_tol", 1, 1e-10, "path parameter", "Newton (37) converged when |step| < newton_tol"),
        Entry("theta_step_max", 1, 0.02, "path parameter", "largest Newton step per iteration"),
        Entry("hadamard_min", 1, 1e-3, "-", "J, J_hat singular when |det| / prod(row norms) < hadamard_min"),
        Entry("d_safe", 1, 50.0, "N s/m", "drive damping of the safe output"),
        Entry("e_ref", 3, (0.0, 0.0, 1.0), "-", "reference direction for the initial e_perp (39)"),
        Entry("inner_integral", 1, 1.0, "-",
              "compliance mode: 1 keeps the integral action of (49) in the inner loop (36), 0 is (36) as printed"),
    ]
    if m_r:
        entries += [
            Entry("a_r", 3, A_ROT, "1/s^3, 1/s^2, 1/s", "a_r,0..2 of the rotational rows of (49), triple pole -50 1/s"),
            Entry("m_r_d", m_r, M_ROT, "kg m^2", "rotational impedance inertia m_r^d (35d)"),
            Entry("d_r_d", m_r, D_ROT, "N m s/rad", "rotational impedance damping d_r^d = 2 zeta sqrt(m k), zeta = 5"),
            Entry("k_r_d", m_r, K_ROT, "N m/rad", "rotational impedance stiffness k_r^d (35d), in the path's frame"),
            Entry("rot_error_max", 1, ROT_ERROR_MAX, "rad",
                  "rotation errors beyond this count as SINGULAR: the local error's kinematics degenerate at 180 deg"),
            Entry("payload_mass", 1, 0.0, "kg", "mass of the tool behind the force/torque sensor (compensated)"),
            Entry("payload_com", 3, 0.0, "m", "its centre of mass in the sensor frame"),
            Entry("torque_interface", 1, TORQUE_FULL, "-", "what the robot adds to tau: 0 nothing (full torque), "
                  "1 gravity g(q) (tau less g), 2 gravity and the modelled friction (tau less g and tau_f)"),
        ]
    if m_n:  # a redundant arm's extra output y_n = h_n(q): stiff position control (49) in both modes
        entries += [
            Entry("a_n", 3, A_ROT, "1/s^3, 1/s^2, 1/s", "a_n,0..2 of the redundancy output's row of (49)"),
            Entry("redundancy_ref", m_n, n_ref, "rad", "constant reference of the redundancy output y_n"),
            Entry(REDUNDANCY_FLAG, 1, 0.0, "-", "1 takes the reference of y_n from redundancy_table at theta* "
                                                "instead of the constant redundancy_ref"),
        ]
    n_ch = 3 + m_r  # impedance channels: translational, then rotational
    entries += [  # last, so that the offsets above stay; zeros: the step computes the ZOH itself
        Entry("zoh", ZOH_SIZE * n_ch, 0.0, "-",
              "Phi (column-major) and Gamma of the exact ZOH of (35) per impedance channel, from pfc_zoh at set-up"),
        Entry("zoh_for", 3 * n_ch + 1, 0.0, "-",
              "the (m_d, d_d, k_d[, m_r_d, d_r_d, k_r_d], Ts) zoh is for; where they differ the step computes it"),
    ]
    if joint_limits:
        entries.append(Entry("joint_limit_margin", 1, JOINT_LIMIT_MARGIN, "rad (m)",
                             "JOINT_LIMIT (a warning) while a joint is within this of a URDF limit (arms)"))
    # force mode's last: its profile table, a 7-joint arm's reference table and the velocity
    # observer's bandwidth end p_ctrl, outside the input guard's sum (step.checked_ctrl_size)
    entries += force_layout.control_entries(Entry, NSEG_MAX)
    if m_n:  # behind the force profile's table: outside the guard's sum too, checked where the step reads it
        entries.append(Entry(REDUNDANCY_TABLE, force_layout.PROFILE_COEF * NSEG_MAX, 0.0, "rad",
                             "the reference of y_n splined along theta (redundancy_profile = 1): per path segment s "
                             "the coefficients of (theta - theta_s)^j at [5 s + j] (from the Controller's "
                             "redundancy_ref given one value per path point)"))
    entries.append(Entry("observer_bandwidth", 1, OBSERVER_BANDWIDTH, "Hz",  # pfc_step does not read it
                         "pfc_step_vo: both eigenvalues of the velocity observer's error at exp(-2 pi f Ts)"))
    return Layout("p_ctrl", entries)


MODE_POSITION = 0.0
MODE_COMPLIANCE = 1.0
MODE_FORCE = force_layout.MODE_FORCE
# p_ctrl torque_interface (arms): what the robot's torque interface adds to the commanded torque
TORQUE_FULL, TORQUE_WITHOUT_GRAVITY, TORQUE_WITHOUT_GRAVITY_FRICTION = 0.0, 1.0, 2.0

PATH_INFO = Layout("path_info", [
    Entry("n_seg", 1, 0.0, "-", "number of used segments l <= NSEG_MAX (a fractional one: its integer part)"),
    Entry("closed", 1, 0.0, "-", "1 for a closed (periodic) path"),
    Entry("theta_0", 1, 0.0, "path parameter", "first knot"),
    Entry("theta_end", 1, 0.0, "path parameter", "last knot theta_l"),
    Entry("length", 1, 0.0, "m", "arc length of the whole path"),
])


def diag_layout(m_r: int = 0, m_n: int = 0) -> Layout:
    """Diagnostics of one step."""
    entries = [
        Entry("theta_star", 1, unit="path parameter", doc="optimal path parameter theta*_k (9)"),
        Entry("eta1", 1, unit="m", doc="arc length (38)"),
        Entry("eta2", 1, unit="m/s", doc="tangential velocity (16)"),
        Entry("xi1", 1, unit="m", doc="(17)"),
        Entry("xi2", 1, unit="m/s", doc="(19)"),
        Entry("xi3", 1, unit="m", doc="(18), along e_perp2"),
        Entry("xi4", 1, unit="m/s", doc="(20)"),
        Entry("alpha", 1, doc="(12)"),
        Entry("beta", 1, doc="(15)"),
        Entry("v", 3, unit="m/s^2", doc="new input v of (31), from (49) or (36)"),
        Entry("f_proj", 3, unit="N", doc="projected forces tau_par, tau_perp, tau_perp2 (34)"),
        Entry("eta1_p", 1, unit="m", doc="tangential reference of the inner loop"),
        Entry("xi1_p", 1, unit="m", doc="transversal reference of the inner loop along e_perp"),
        Entry("xi3_p", 1, unit="m", doc="transversal reference of the inner loop along e_perp2"),
        Entry("y", 3, unit="m", doc="end-effector position h(q)"),
        Entry("e_par", 3, doc="unit tangent (4)"),
        Entry("e_perp2", 3, doc="second normal (8)"),
        Entry("hadamard", 1, doc="|det J_hat| / prod(row norms), 1 for orthogonal rows"),
        Entry("newton_step", 1, unit="path parameter", doc="last Newton step |theta_i - theta_{i-1}|"),
        Entry("status", 1, doc="status bitmask, see STATUS_BITS"),
        Entry("e_perp", 3, doc="first normal e_perp,k of the selected frame (46) or Frenet-Serret"),
        Entry("de_perp", 3, unit="1/s", doc="its time derivative e_perp' theta-dot* used in J_hat-dot (7)"),
    ]
    if m_r:
        entries += [
            Entry("zeta", m_r, unit="rad", doc="rotational output zeta1 = 2 eps(sigma_R(theta*)^T R_e) (21')"),
            Entry("dzeta", m_r, unit="rad/s", doc="its time derivative zeta2 (22')"),
            Entry("zeta_p", m_r, unit="rad", doc="rotational reference of the inner loop"),
            Entry("f_proj_r", m_r, unit="N m", doc="projected torques tau_r (34)"),
            Entry("v_r", m_r, unit="rad/s^2", doc="rotational rows of the new input v (31)"),
            Entry("rot_error", 1, unit="rad", doc="rotation angle of sigma_R(theta*)^T R_e"),
        ]
    if m_n:
        entries += [
            Entry("redundancy", m_n, unit="rad", doc="redundancy output y_n = h_n(q) (a redundant arm's extra row)"),
            Entry("dredundancy", m_n, unit="rad/s", doc="its time derivative J_n dq"),
            Entry("redundancy_ref", m_n, unit="rad", doc="its reference"),
            Entry("v_n", m_n, unit="rad/s^2", doc="its row of the new input v (31), (49)"),
        ]
    return Layout("diag", entries + force_layout.diag_entries(Entry))


# Status bitmask of pfc_step (stored as a double holding an integer < 2^16).
# FAULT bits select the safe output tau_safe = n(q, 0) - d_safe dq (gravity compensation minus
# damping; without gravity where h(q) does not exist), saturated to +-tau_max; with a fault the
# integrators z and impedance states w, dw are held, and where the measured position is unusable
# (NONFINITE_INPUT, FK_NO_SOLUTION, STATE_RESET) also theta*, e_perp and eta1. The other bits
# are informational: the output is the control law's.
STATUS_BITS = {
    "NONFINITE_INPUT": (0, True, "NaN or Inf in q, dq, f_meas, the state, the reference, a parameter "
                                 "or a path table entry the step reads"),
    "FK_NO_SOLUTION": (1, True, "forward kinematics has no real solution for q"),
    "SINGULAR": (2, True, "J or J_hat singular (Hadamard ratio below hadamard_min), or a rotation error beyond "
                          "rot_error_max (m_r = 3: the local error degenerates at 180 degrees)"),
    "OUTSIDE_NEIGHBOURHOOD": (3, True, "alpha >= alpha_max: outside the feasible neighbourhood (12)"),
    "NEWTON_NOT_CONVERGED": (4, False, "Newton (37) not converged within its fixed iteration budget"),
    "PATH_END": (5, False, "theta* at an end of an open path (the integrators z are held)"),
    "TAU_SATURATED": (6, False, "a drive force was saturated to tau_max"),
    "FRAME_REINIT": (7, False, "e_perp was re-initialised from e_ref (previous normal parallel to e_par)"),
    "STATE_RESET": (8, True, "non-finite controller state replaced; the step output is the safe output"),
    "NUMERICAL": (9, True, "the control law gave a non-finite value (numerically singular D, J or J_hat)"),
    **force_layout.STATUS_BITS,
}


# ... and an arm's (a robot with joint limits), after them: not in the DELTA's tables
ARM_STATUS_BITS = {
    "JOINT_LIMIT": (12, False, "a joint within joint_limit_margin of its URDF limit (arms; a warning: the law runs)"),
}


def status_bits(arm: bool = False) -> dict:
    """The status bits of a robot: STATUS_BITS, and for an arm ARM_STATUS_BITS."""
    return {**STATUS_BITS, **(ARM_STATUS_BITS if arm else {})}


def status_bit(name: str) -> int:
    return 1 << status_bits(arm=True)[name][0]


def fault_mask() -> int:
    return sum(1 << b for b, fault, _ in STATUS_BITS.values() if fault)


def decode_status(word: int) -> list[str]:
    return [n for n, (b, _, _) in STATUS_BITS.items() if int(word) >> b & 1]


@dataclass
class Layouts:
    """Every vector layout of one robot's generated code, sized from m_t = 3 and m_r."""

    m_r: int = 0
    tau_max: tuple[float, ...] | float = 400.0  # one limit, or one per drive (an arm's URDF efforts)
    m_n: int = 0  # extra outputs of a redundant arm (0 or 1): J_hat square with m = 3 + m_r + m_n
    n_ref: float = 0.0  # the default reference of the extra output
    # an arm's joint limits (lower, upper per joint; +-inf: none): JOINT_LIMIT and its margin
    q_limits: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    state: Layout = field(init=False)
    ref: Layout = field(init=False)
    ctrl: Layout = field(init=False)
    diag: Layout = field(init=False)
    path_info: Layout = field(init=False)

    def __post_init__(self):
        self.state = state_layout(self.m_r, self.m_n)
        self.ref = reference_layout(self.m_r)
        self.ctrl = control_layout(self.m_r, self.tau_max, self.m_n, self.n_ref, self.q_limits is not None)
        self.diag = diag_layout(self.m_r, self.m_n)
        self.path_info = PATH_INFO

    def status_bits(self) -> dict:
        return status_bits(arm=self.q_limits is not None)
