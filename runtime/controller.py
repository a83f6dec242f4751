"""The thin runtime around the generated control step pfc_step.

The controller state x (the one explicit state vector of the generated step) lives
in a numpy buffer; `step` writes the measurements into the preallocated input
buffers, calls the C function once and swaps x_next into x. No allocation per step.
"""
from __future__ import annotations

import ctypes
import functools

import numpy as np

import warnings

from . import force, redundancy
from .library import CFunction, Layout, meta, status_names
from .errors import ControllerError, ControllerFault, ControllerFaultWarning, PfcgenError, WorkspaceError
from .external import EXTERNAL_INPUTS, ExternalInput
from .path import Path
from .robot import DeltaRobot

MODES = {"position": 0.0, "compliance": 1.0, "force": 2.0}
# what the robot's torque interface adds to the command (p_ctrl torque_interface, arms)
TORQUE_INTERFACES = {"full": 0.0, "without_gravity": 1.0, "without_gravity_friction": 2.0}
MEASURED = ("q", "dq", "f_meas", "ref")  # the inputs of one step, first in the packed buffer
FRAMES = {"parallel-transport": "pfc_step", "frenet": "pfc_step_frenet"}  # generated entry points
ON_FAULT = ("hold", "raise")
ON_CONTACT_LOST = ("hold", "stop")  # force mode: CONTACT_LOST a warning (the step holds), or a fault of the run
POLICIES = ("keep", "reset")  # set_path: integrators and impedance states kept or reset
AMBIGUITY_MARGIN = 1e-3  # m: set_path refuses when a second projection is less than this farther
FRAME_KEEP_SIN = 0.5  # sin 30 deg: set_path continues e_perp unless it is closer than 30 deg to the new tangent


def describe_status(word, robot=None) -> str:
    """'NAME (what it means), ...' for every bit set in a status word."""
    bits = meta(robot)["status_bits"]
    return ", ".join(f"{n} ({bits[n]['doc']})" for n in status_names(word, robot)) or "no status bit"


def check_gains(p_ctrl: np.ndarray, layout: Layout) -> None:
    """Reject gains for which (49) or (36) is not exponentially stable, and bad impedances."""
    for name in ("a_eta", "a_xi", "a_r", "a_n"):
        if name not in layout.entries:
            continue
        a0, a1, a2 = p_ctrl[layout.slice(name)]
        # s^3 + a2 s^2 + a1 s + a0 is Hurwitz iff all a > 0 and a2 a1 > a0 (Routh)
        if not (a0 > 0 and a1 > 0 and a2 > 0 and a2 * a1 > a0):
            raise ControllerError(f"gains {name} = ({a0:g}, {a1:g}, {a2:g}) make (49) unstable: need all "
                                  f"{name}_j > 0 and {name}_2 * {name}_1 > {name}_0")
    for name in ("m_d", "d_d", "k_d", "m_r_d", "d_r_d", "k_r_d"):
        if name not in layout.entries:
            continue
        vals = p_ctrl[layout.slice(name)]
        if not np.all(vals > 0):
            raise ControllerError(f"impedance parameters {name} = {vals.tolist()} must all be positive (35)")
    Ts = p_ctrl[layout.index("Ts")]
    if not (0 < Ts <= 0.1):
        raise ControllerError(f"sampling time Ts = {Ts} s must be in (0, 0.1]")
    amax = p_ctrl[layout.index("alpha_max")]
    if not (0 < amax < 1):
        raise ControllerError(f"alpha_max = {amax} must be in (0, 1) (feasible neighbourhood (12))")
    bad = [n for n in layout.names() if not np.all(np.isfinite(p_ctrl[layout.slice(n)]))]
    if bad:
        raise ControllerError(f"controller parameter {bad[0]} = {p_ctrl[layout.slice(bad[0])].tolist()} is not finite")
    for name, ok, need in (("tau_max", lambda v: v > 0, "positive"), ("d_safe", lambda v: v >= 0, "non-negative"),
                           ("newton_tol", lambda v: v > 0, "positive"), ("theta_step_max", lambda v: v > 0, "positive"),
                           ("hadamard_min", lambda v: 0 <= v < 1, "in [0, 1)"),
                           ("joint_limit_margin", lambda v: v >= 0, "non-negative")):
        if name in layout.entries and not np.all(ok(p_ctrl[layout.slice(name)])):
            vals = p_ctrl[layout.slice(name)]
            shown = f"{vals[0]:g}" if vals.size == 1 else str(vals.tolist())
            raise ControllerError(f"controller parameter {name} = {shown} must be {need}")
    if np.linalg.norm(p_ctrl[layout.slice("e_ref")]) == 0:
        raise ControllerError("controller parameter e_ref = [0, 0, 0] must be a non-zero direction (39)")


def check_redundancy_reference(p_ctrl: np.ndarray, layout: Layout, robot_meta: dict) -> None:
    """A redundant arm's extra output: its reference within the joint's limits (joint:NAME), in
    (-pi, pi) (arm-angle)."""
    red = robot_meta.get("redundancy")
    if red is None or "redundancy_ref" not in layout.entries:
        return
    ref = float(p_ctrl[layout.index("redundancy_ref")])
    if red.get("kind") == "arm-angle":  # atan2's range: the error is not wrapped
        if not -np.pi < ref < np.pi:
            raise ControllerError(f"redundancy reference {ref:g} rad: an arm angle's reference must be in (-pi, pi)")
        return
    if not red["lower"] <= ref <= red["upper"]:
        raise ControllerError(f"redundancy reference {ref:g} rad is outside the limits of joint {red['joint']} "
                              f"[{red['lower']:g}, {red['upper']:g}] rad")


def check_extension_reachable(robot, base: Path, new: Path, theta: float, q=None) -> None:
    """The part of `new` (the extension of `base`) that the extension may alter is in the robot's
    workspace (robot.check_path_part; for an arm its IK continuation starts at theta* from q, the
    latest measured configuration, or None before the first step), else a ControllerError."""
    first = base.n_seg - 1  # the first segment the extension may alter
    # an arm's IK continuation starts at theta* from the latest measured q
    start = theta if robot.family != "delta" else new.knots[first]
    try:
        robot.check_path_part(new, max(new.theta_0, min(start, new.knots[first])), new.theta_end, q)
    except WorkspaceError as exc:
        raise ControllerError(f"extend_path refused: {exc}") from None


class Controller:
    """Path following (49) or compliance (35)/(36) control on `path` for `robot`.

    Keyword arguments override entries of the p_ctrl layout by name (e.g. Ts=1e-3,
    a_eta=(...), k_d=(...), mode="compliance", frame="frenet"). An arm's real robot:
    torque_interface="without_gravity" or "without_gravity_friction" (the step sends tau less what
    the robot adds), external="estimated_wrench" or "joint_torques" (step()'s f_meas is the robot's
    estimate, converted to the sensor wrench; docs/robot-interfaces.md). The loop as a robot
    closes it (docs/real-loop.md): delay_compensation=True (pfc_step_dc) and velocity_observer=f_o
    in Hz (pfc_step_vo: the step estimates dq from q itself and reads step()'s dq at the first
    call only); both together run pfc_step_vo_dc.

    Fault policy (status bits with fault = true in pfcgen_meta.json): the generated step has
    already replaced the output by the safe output (gravity compensation minus damping).
    on_fault="hold" (default) keeps stepping and warns once per fault episode with the
    reason (`fault_reason`); on_fault="raise" raises ControllerFault after the step (the
    output buffer holds the safe output). The path must lie in the robot's workspace
    (check_workspace=False skips the check).

    Force mode's lost contact: on_contact_lost="hold" (default) leaves CONTACT_LOST a warning bit
    (the step holds the deviation along the force direction and goes on along the path);
    "stop" makes it a fault of this controller as the fault bits are (`fault_mask`: warned once
    per episode, or ControllerFault with on_fault="raise"), the step's output unchanged.
    """

    def __init__(self, robot: DeltaRobot, path: Path, on_fault: str = "hold", check_workspace: bool = True,
                 on_contact_lost: str = "hold", **params):
        _choice(on_fault, ON_FAULT, "on_fault")
        _choice(on_contact_lost, ON_CONTACT_LOST, "on_contact_lost")
        _flag(check_workspace, "check_workspace")
        _is_path(path)
        if check_workspace:
            robot.check_path(path)
        self.robot, self.path = robot, path
        self.on_fault = on_fault
        self.fault_reason = ""  # why the latest faulted step faulted ("" if none so far)
        self._in_fault = False
        self.steps = 0

        lib = self.lib = robot.lib
        self._init = CFunction("pfc_init", lib)
        self.layout = Layout("p_ctrl", lib)
        self.state_layout = Layout("x", lib)
        self.diag_layout = Layout("diag", lib)
        self.ref_layout = Layout("ref", lib)
        params = dict(params)
        if "mode" in params:
            _choice(params["mode"], sorted(MODES), "mode")
            params["mode"] = MODES[params["mode"]]
        frame = params.pop("frame", "parallel-transport")
        _choice(frame, sorted(FRAMES), "frame")
        self.frame = frame
        params = force.direction_parameters(params, lib.m_r > 0)
        self.delay_compensation = params.pop("delay_compensation", False)
        _flag(self.delay_compensation, "delay_compensation")
        self.velocity_observer = params.pop("velocity_observer", None)
        if self.velocity_observer is not None:
            _bandwidth(self.velocity_observer, "velocity_observer")
        model_step = self.delay_compensation or self.velocity_observer is not None
        self.torque_interface = torque_interface_parameter(params, self.layout, model_step)
        self.external = params.pop("external", "wrench")
        _choice(self.external, EXTERNAL_INPUTS, "external")
        self._external = ExternalInput(robot, self.external)
        role = self._step_role(frame, self.delay_compensation, self.velocity_observer)
        # one buffer for the measured inputs (packed_in starts with q, dq, f_meas, ref), the next
        # state written over the state: step_packed() is the ctypes call and the status check
        self._step = CFunction(role, lib, packed=MEASURED)
        self._step.alias("x_next", "x")
        profile = params.pop("f_profile", None)  # force mode: one set force per path point
        n_profile = redundancy.split_profile(params, self.layout)  # a 7-joint arm's reference per path point
        try:
            p = self.layout.vector(params, "controller parameter")
        except PfcgenError as exc:
            raise ControllerError(str(exc)) from None
        if profile is not None:
            force.set_profile(p, self.layout, path, profile, "f_d" in params)
        if n_profile is not None:
            redundancy.set_profile(p, self.layout, path, n_profile, lib.meta)
        if self.velocity_observer is not None:
            p[self.layout.index("observer_bandwidth")] = self.velocity_observer
        check_gains(p, self.layout)
        check_redundancy_reference(p, self.layout, lib.meta)
        if p[self.layout.index("mode")] == MODES["force"]:
            self._check_force(p, path)
        self._fill_zoh(p)
        self.p_ctrl = p
        s = self._step
        s.input("p_ctrl")[:] = p
        s.input("p_robot")[:] = robot.p
        self.check_path_kind(path)
        self._load_table(path)
        self._init.input("p_ctrl")[:] = p
        self._q, self._dq, self._f = s.input("q"), s.input("dq"), s.input("f_meas")
        self._x, self._ref = s.input("x"), s.input("ref")
        self._tau, self._diag = s.output("tau"), s.output("diag")
        self._status_i = self.diag_layout.index("status")
        self._status = ctypes.c_double.from_buffer(self._diag, 8 * self._status_i)  # no numpy per step
        self._fault = lib.fault_mask
        if on_contact_lost == "stop":
            if "CONTACT_LOST" not in lib.meta["status_bits"]:
                raise ControllerError(f"on_contact_lost: library {lib.name!r} has no force mode: run `pfcgen "
                                      "generate` and `pfcgen build` again")
            self._fault |= 1 << lib.meta["status_bits"]["CONTACT_LOST"]["bit"]
        self.on_contact_lost = on_contact_lost
        self._call = self._packed_call(s)
        n_in = sum(s.input(n).size for n in MEASURED)
        self.inputs = s.packed_in[:n_in]  # q, dq, f_meas, ref of the next step_packed(), one buffer

    def _step_role(self, frame: str, delay_compensation: bool, velocity_observer) -> str:
        """The generated entry point: pfc_step, pfc_step_frenet; with delay_compensation=True
        pfc_step_dc (pfc_step on the state predicted one period ahead with the torque already sent,
        codegen/predictor.py; its state is x followed by that torque); with velocity_observer (Hz)
        pfc_step_vo, or with both pfc_step_vo_dc (dq estimated from q in the step,
        codegen/observer.py; its state is x followed by the estimate, the torques sent and a flag)."""
        if not delay_compensation and velocity_observer is None:
            return FRAMES[frame]
        what = "delay_compensation" if velocity_observer is None else "velocity_observer"
        role = ("pfc_step_vo" if velocity_observer is not None else "pfc_step") + ("_dc" if delay_compensation else "")
        if frame != "parallel-transport":
            raise ControllerError(f"{what} runs pfc_step (parallel transport), not frame = {frame!r}")
        if role not in self.lib.meta["functions"]:
            raise ControllerError(f"robot {self.lib.name!r} was generated without {role}: run "
                                  f"`pfcgen generate --robot {self.lib.name}` and `pfcgen build` again")
        return role

    @staticmethod
    def _packed_call(s: CFunction):
        """The step as a call without arguments to convert: the library's <symbol>_call takes the
        four pointers (arg, res, iw, w) in one array (about 0.2 us less per call through ctypes than
        five arguments); the CFunction's own call for a library generated before it existed."""
        symbol = s.robot.meta["functions"][s.name]["symbol"]
        try:
            raw = s.robot.lib[f"{symbol}_call"]
        except AttributeError:
            return s._call
        raw.restype = ctypes.c_int
        s._packed_ptrs = (ctypes.c_void_p * 4)(ctypes.addressof(s._arg), ctypes.addressof(s._res),
                                               s._iw.ctypes.data, s._w.ctypes.data)  # kept with s
        return functools.partial(raw, s._packed_ptrs)

    def _fill_zoh(self, p: np.ndarray) -> None:
        """p_ctrl's zoh (Phi, Gamma of the ZOH of (35) per impedance channel) and zoh_for (the
        parameters they are for) by the generated pfc_zoh, once: the step then takes them instead
        of computing the exponentials every period, and computes them itself wherever p_ctrl's
        impedance parameters or Ts differ from zoh_for. Left zero where not finite."""
        if "zoh" not in self.layout.entries:  # a library generated before p_ctrl had them
            return
        zoh, zoh_for = CFunction("pfc_zoh", self.lib).evaluate(p)
        if np.all(np.isfinite(zoh)) and np.all(np.isfinite(zoh_for)):
            p[self.layout.slice("zoh")] = zoh
            p[self.layout.slice("zoh_for")] = zoh_for

    @property
    def Ts(self) -> float:
        return float(self.p_ctrl[self.layout.index("Ts")])

    def _check_force(self, p: np.ndarray, path: Path) -> None:
        """Force mode: a library that has it, and force.check_force's checks."""
        if "f_d" not in self.layout.entries:
            raise ControllerError(f"mode = \"force\": robot {self.lib.name!r} was generated without force mode: run "
                                  f"`pfcgen generate --robot {self.lib.name}` and `pfcgen build` again")
        force.check_force(p, self.layout, path)

    @property
    def mode(self) -> str:
        value = self.p_ctrl[self.layout.index("mode")]
        return next((name for name, v in MODES.items() if abs(value - v) < 0.5), "position")

    def reset(self, q) -> np.ndarray:
        """Global initialisation (V-B 1) at configuration q: theta*_0, e_perp_0, eta1_0."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.lib.m,) or not np.all(np.isfinite(q)):
            raise ControllerError(f"reset needs a finite configuration q of {self.lib.m} values, got {q.tolist()}")
        self._init.input("q")[:] = q
        self._init()
        status = int(self._init.output("status")[0])
        if status:
            raise ControllerError(f"initialisation failed at q = {q.tolist()}: "
                                  f"{', '.join(status_names(status, self.lib))}")
        x0 = self._init.output("x0")
        self._q[:] = q  # the configuration of the latest step until there is one (set_path's default q)
        self._x[:x0.size] = x0
        self._x[x0.size:] = 0.0  # pfc_step_dc: no torque sent before the first step; pfc_step_vo: not started
        self._diag[:] = 0.0
        return self._x

    @property
    def estimates_state(self) -> bool:
        """True where the step runs on a state it estimates or predicts (delay_compensation,
        velocity_observer), so its own errors are not those of the measured q."""
        return self.delay_compensation or self.velocity_observer is not None

    @property
    def state(self) -> np.ndarray:
        """The controller state x (STATE layout) the next step starts from (the step's own buffer)."""
        return self._x

    @property
    def tau(self) -> np.ndarray:
        """The drive forces of the latest step (the step's output buffer: copy to keep)."""
        return self._tau

    @property
    def step_function(self) -> CFunction:
        """The generated step this controller calls (pfc_step, pfc_step_frenet, pfc_step_dc, pfc_step_vo,
        pfc_step_vo_dc), its buffers bound."""
        return self._step

    @property
    def fault_mask(self) -> int:
        """The status bits this controller treats as faults: the library's, and CONTACT_LOST with
        on_contact_lost="stop"."""
        return self._fault

    def fault_output(self, status: int) -> str:
        """What the output of a step with this faulted status is: the safe output, or (CONTACT_LOST
        alone, on_contact_lost="stop") the step's own, the deviation along the force direction held."""
        if int(status) & self.lib.fault_mask:
            return "is the safe output (gravity compensation minus damping)"
        return "holds the deviation along the force direction"

    @property
    def in_fault(self) -> bool:
        """The latest step had a fault bit: a fault episode is going on."""
        return self._in_fault

    def take_over(self, x, tau, diag, steps: int, fault_reason: str | None = None) -> None:
        """Continue from where a run of this controller's step outside this object ended (the C
        engine's whole run): its final state x, the latest step's output and diagnostics, the number
        of steps it made; the fault episode follows from diag's status word."""
        self._x[:] = x
        self._tau[:] = tau
        self._diag[:] = diag
        self.steps += int(steps)
        self._in_fault = bool(int(self._diag[self._status_i]) & self._fault)
        if fault_reason is not None:
            self.fault_reason = fault_reason

    def input(self, name: str) -> np.ndarray:
        """The buffer of a measured input of step_packed (q, dq, f_meas, ref): write it in place."""
        if name not in MEASURED:
            raise ControllerError(f"step inputs are {', '.join(MEASURED)}, not {name!r}")
        return self._step.input(name)

    def step(self, q, dq, f_meas=None, ref=None) -> np.ndarray:
        """One control step. `ref` is the REFERENCE layout (eta1, deta1, ddeta1, xi1, ...);
        returns the drive forces (a buffer overwritten by the next step: copy to keep)."""
        try:  # the common case pays a len() per argument; a wrong one raises below
            if len(q) != self._q.size or len(dq) != self._dq.size:
                raise ValueError
            self._q[:] = q
            self._dq[:] = dq
            if f_meas is not None:
                if len(f_meas) != self._external.size:
                    raise ValueError
                self._f[:] = f_meas if self._external.identity else self._external.sensor_wrench(q, f_meas)
            if ref is not None:
                if len(ref) != self._ref.size:
                    raise ValueError
                self._ref[:] = ref
        except (TypeError, ValueError):
            self._step_argument_error(q=q, dq=dq, f_meas=f_meas, ref=ref)
        return self.step_packed()

    def _step_argument_error(self, **given):
        """The first argument of step that is not a sequence of its size of real numbers, named."""
        sizes = {"q": self._q.size, "dq": self._dq.size, "f_meas": self._external.size, "ref": self._ref.size}
        for name, v in given.items():
            if v is None and name in ("f_meas", "ref"):
                continue
            try:
                a = np.asarray(v)
                ok = a.shape == (sizes[name],) and a.dtype.kind in "biuf"
            except (TypeError, ValueError):
                ok = False
            if not ok:
                try:
                    shape = f" of shape {np.shape(v)}"
                except (TypeError, ValueError):  # ragged
                    shape = ""
                raise ControllerError(f"step: {name} must be {sizes[name]} real numbers, got {type(v).__name__}{shape}")
        raise ControllerError("step: the arguments must be sequences of real numbers")

    def step_packed(self) -> np.ndarray:
        """One control step on the inputs already in place: `inputs` (q, dq, f_meas, ref in that
        order, one buffer; also `input("q")` etc.). No numpy work: the ctypes call, the status
        check. Returns the drive forces (a buffer overwritten by the next step: copy to keep)."""
        rc = self._call()
        if rc != 0:
            raise RuntimeError(f"{self._step.name} returned {rc}")
        self.steps += 1
        status = int(self._status.value)
        if status & self._fault:
            if not self._in_fault or self.on_fault == "raise":
                self._in_fault = True
                self.fault_reason = f"step {self.steps}: {describe_status(status & self._fault, self.lib)}"
                if self.on_fault == "raise":
                    raise ControllerFault(f"controller fault at {self.fault_reason}; the output "
                                          f"{self.fault_output(status)}", status)
                warnings.warn(f"controller fault at {self.fault_reason}; the output {self.fault_output(status)}",
                              ControllerFaultWarning, stacklevel=2)
        else:
            self._in_fault = False
        return self._tau

    # -- paths that change while the robot moves ---------------------------------------------------
    def check_path_kind(self, path: Path) -> None:
        """A Path; of points for a robot without orientation output, of poses for one with."""
        _is_path(path)
        lib = self.lib
        if lib.m_r and not path.has_orientation:
            raise ControllerError(f"robot {lib.name} controls the orientation too (m_r = {lib.m_r}): "
                                  "its path needs orientations (Path.from_poses, [path] orientations)")
        if not lib.m_r and path.has_orientation:
            raise ControllerError(f"robot {lib.name} has no orientation output (m_r = 0): use a path of points "
                                  "(Path.from_points); its orientations would be ignored")

    def load_path(self, path: Path) -> None:
        """Follow `path` from the next reset() on (no projection, the state untouched): for a new
        run; while moving use set_path or extend_path."""
        self.check_path_kind(path)
        self._load_table(path)
        self.path = path

    def _load_table(self, path: Path) -> None:
        """The path table into the step's and the init's input buffers (in place)."""
        for name, arr in path.table().items():
            self._step.input(name)[:] = arr
            if name in self._init.input_names:
                self._init.input(name)[:] = arr

    def set_path(self, path: Path, policy: str = "keep", q=None, check_workspace: bool = True,
                 ambiguity: float = AMBIGUITY_MARGIN) -> dict:
        """Swap to another path between two steps; the next step follows `path`.

        At the configuration q (default: the one of the latest step), as pfc_init does: a global
        projection onto the new path (V-B 1) gives theta* and eta1 on it. The frame is continued:
        the old e_perp stays in the state and the next step's (46) projects it onto the new normal
        plane, unless the old e_perp is within 30 deg of the new tangent (FRAME_KEEP_SIN) (then (39) from
        e_ref). Integrators and impedance states: policy="keep" (default) leaves z, w, dw (and
        z_r, w_r, dw_r) as they are, so the integral action keeps compensating what it has learned
        (a mass error, friction) and a compliance deflection is not released; policy="reset" sets
        them to zero, as after reset(). The tangential reference is the caller's: restart it from
        the returned eta1 (pfcgen.runtime.reference.TangentialReference.restart).

        Refused with a ControllerError, the old path and state staying, if the projection is
        ambiguous (another local minimum of the distance less than `ambiguity` farther), if
        pfc_init fails or its Newton refinement does not converge, or if a trial of the generated
        step on the new path reports alpha >= alpha_max or a fault bit.
        Returns {theta_star, eta1, eta1_old, distance, alpha, frame ("continued" or "reinit")}."""
        _choice(policy, POLICIES, "set_path policy")
        _flag(check_workspace, "check_workspace")
        self._no_path_change_with_dc()
        self._no_path_change_with_profile()
        self.check_path_kind(path)
        if check_workspace:
            self.robot.check_path(path)
        q = self._configuration_for_set_path(q)
        distance = self._unambiguous_projection(path, q, ambiguity)
        sl = self.state_layout
        S = self._step
        saved = {n: S.input(n).copy() for n in S.input_names if n.startswith("path_")}
        x_old, q_old = self._x.copy(), self._q.copy()
        out_old = (self._tau.copy(), self._diag.copy())  # x_next is x itself (aliased outputs)

        def restore():
            for n, arr in saved.items():
                S.input(n)[:] = arr
                if n in self._init.input_names:
                    self._init.input(n)[:] = arr
            self._x[:], self._q[:] = x_old, q_old
            self._tau[:], self._diag[:] = out_old

        try:
            x0, x_new, diag = self._trial_on(path, q, x_old)
        except ControllerError:
            restore()
            raise
        e_sl = sl.slice("e_perp")
        e_par, e_old = np.asarray(diag["e_par"]), x_old[e_sl]
        keep_frame = np.linalg.norm(e_old - (e_par @ e_old) * e_par) >= FRAME_KEEP_SIN
        if not keep_frame:
            x_new[e_sl] = x0[e_sl]  # (39)
        if policy == "reset":
            x_new[sl.index("z"):] = 0.0  # z, w, dw (and z_r, w_r, dw_r): the entries after eta1
        self._tau[:], self._diag[:] = out_old
        self._x[:] = x_new
        self._q[:] = q_old
        self.path = path
        i_th, i_eta = sl.index("theta_star"), sl.index("eta1")
        return {"theta_star": float(x0[i_th]), "eta1": float(x0[i_eta]), "eta1_old": float(x_old[i_eta]),
                "distance": distance, "alpha": float(diag["alpha"]), "frame": "continued" if keep_frame else "reinit"}

    def _no_path_change_with_profile(self) -> None:
        for flag, what in (("force_profile", "a force profile (f_profile)"),
                           (redundancy.FLAG, "a redundancy reference per path point (redundancy_ref)")):
            if flag in self.layout.entries and self.p_ctrl[self.layout.index(flag)] > 0.5:
                raise ControllerError(f"a path change with {what} is not supported: the profile is one value per "
                                      "point of the path it was given for")

    def _no_path_change_with_dc(self) -> None:
        if self.delay_compensation or self.velocity_observer is not None:
            raise ControllerError("a path change with delay_compensation or velocity_observer is not supported: "
                                  "its state is x and the observer's or the torque sent; use neither")

    def _configuration_for_set_path(self, q) -> np.ndarray:
        """q as given, or the one of the latest step."""
        if q is None:
            if not self.steps and not np.any(self._x):
                raise ControllerError("set_path needs the robot's configuration: call reset(q) or step first, "
                                      "or pass q")
            q = self._q.copy()
        q = np.asarray(q, dtype=float)
        if q.shape != (self.lib.m,) or not np.all(np.isfinite(q)):
            raise ControllerError(f"set_path needs a finite configuration q of {self.lib.m} values, got {q.tolist()}")
        return q

    def _unambiguous_projection(self, path: Path, q, ambiguity: float) -> float:
        """The distance of the robot at q to `path`; refused where another local minimum of the
        distance is less than `ambiguity` farther (and not next to the nearest one)."""
        y = np.asarray(self.robot.fk(q), dtype=float)[:3]
        cands = path.projection_candidates(y)
        if not cands:
            raise ControllerError("set_path refused: no projection of the robot's position onto the new path")
        d1, th1 = cands[0]
        spacing = 4 * float(np.max(np.diff(path.knots))) / 32
        for d2, th2 in cands[1:]:
            far = abs(th2 - th1) > spacing
            if path.closed:
                period = path.theta_end - path.theta_0
                far = min(abs(th2 - th1), period - abs(th2 - th1)) > spacing
            if far and d2 - d1 < ambiguity:
                raise ControllerError(f"set_path refused: the projection onto the new path is ambiguous, the robot "
                                      f"at {np.round(y, 4).tolist()} is {d1 * 1e3:.2f} mm from theta = {th1:.4f} and "
                                      f"{d2 * 1e3:.2f} mm from theta = {th2:.4f} (margin {ambiguity * 1e3:g} mm); "
                                      f"the old path stays")
        return d1

    def _trial_on(self, path: Path, q, x_old) -> tuple[np.ndarray, np.ndarray, dict]:
        """pfc_init's projection onto `path` at q (its table loaded), then one trial step there:
        (x0 of pfc_init, the state to continue with, the trial's diagnostics). A ControllerError
        where the projection fails or the trial is outside the feasible neighbourhood or faults;
        the caller restores the old path and state."""
        sl = self.state_layout
        self._load_table(path)
        self._init.input("q")[:] = q
        self._init()
        status = int(self._init.output("status")[0])
        if status:
            raise ControllerError(f"set_path refused: the projection onto the new path failed at q = "
                                  f"{q.tolist()} ({', '.join(status_names(status, self.lib))}); the old path stays")
        x0 = self._init.output("x0").copy()
        x_new = x_old.copy()
        i_th, i_eta, e_sl = sl.index("theta_star"), sl.index("eta1"), sl.slice("e_perp")
        x_new[i_th], x_new[i_eta] = x0[i_th], x0[i_eta]
        x_new[e_sl] = x_old[e_sl]
        self._x[:] = x_new
        self._q[:] = q
        self._step()  # trial on the new path: alpha (12), the new tangent, the status word
        diag = self.diag_layout.as_dict(self._diag)
        alpha_max = float(self.p_ctrl[self.layout.index("alpha_max")])
        fault = int(diag["status"]) & self._fault
        if fault or not diag["alpha"] < alpha_max:
            why = f"alpha = {diag['alpha']:.3f}, alpha_max = {alpha_max:g}" + \
                (f"; {describe_status(fault, self.lib)}" if fault else "")
            raise ControllerError(f"set_path refused: the robot is outside the feasible neighbourhood of the new "
                                  f"path ({why}); the old path stays")
        return x0, x_new, diag

    def extend_path(self, points, quaternions=None, drop_passed: bool = True, keep_behind: int = 2,
                    check_workspace: bool = True) -> Path:
        """Append taught points (and quaternions, for poses) behind the end of the open path being
        followed, between two steps (Path.extend): the state (theta*, e_perp, eta1, integrators)
        stays as it is, valid because no segment at or behind theta* changes and theta and the
        arc lengths are absolute. With drop_passed (default) the segments more than keep_behind
        segments behind theta*'s are dropped first (Path.drop_before, a ring buffer), so that an
        endless stream of points fits into the compiled NSEG_MAX; without, or if the window still
        does not fit, a PathError names the limit and the old path stays. The new part is checked
        against the workspace (robot.check_path_part, 8 samples per segment; an arm walks its IK by
        continuation from the latest q at theta* to the new end): a ControllerError names the first
        unreachable sample and the old path stays. Returns the new path."""
        self._no_path_change_with_profile()
        theta = float(self._x[self.state_layout.index("theta_star")])
        base = self.path.drop_before(theta, keep=keep_behind) if drop_passed else self.path
        new = base.extend(points, quaternions, theta_star=theta)
        if check_workspace:
            check_extension_reachable(self.robot, base, new, theta, self._q.copy() if self.steps else None)
        self._load_table(new)
        self.path = new
        return new

    @property
    def diag(self) -> np.ndarray:
        """The diagnostics vector of the last step (DIAG layout)."""
        return self._diag

    def diagnostics(self) -> dict:
        d = self.diag_layout.as_dict(self._diag)
        d["status_names"] = status_names(d["status"], self.lib)
        return d

    @property
    def status(self) -> int:
        return int(self._diag[self._status_i])

    @property
    def faulted(self) -> bool:
        return bool(self.status & self._fault)


def torque_interface_parameter(params: dict, layout: Layout, model_step: bool) -> str:
    """The torque_interface keyword (popped from params) as p_ctrl's number in params; refused on a
    robot without the entry (the DELTA) and with delay_compensation or velocity_observer
    (`model_step`: their model step takes the full torque it sent)."""
    kind = params.pop("torque_interface", "full")
    _choice(kind, tuple(TORQUE_INTERFACES), "torque_interface")
    if kind == "full":
        return kind
    if "torque_interface" not in layout.entries:
        raise ControllerError(f"torque_interface = {kind!r}: this robot's step has no torque_interface "
                              "(arms only; regenerate an arm generated before it)")
    if model_step:
        raise ControllerError(f"torque_interface = {kind!r} runs without delay_compensation and velocity_observer "
                              "(their model step takes the full torque)")
    params["torque_interface"] = TORQUE_INTERFACES[kind]
    return kind


def _choice(value, choices, what: str) -> None:
    """value one of the strings `choices` (an array or another type is refused, not compared)."""
    if not isinstance(value, str) or value not in choices:
        raise ControllerError(f"{what} must be one of {tuple(choices)}, got {' '.join(repr(value).split())[:60]}")


def _is_path(path) -> None:
    if not isinstance(path, Path):
        raise ControllerError(f"path must be a pfcgen Path (Path.from_points, Path.from_poses), got {type(path).__name__}")


def _bandwidth(value, what: str) -> None:
    """A finite positive number of Hz (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
        raise ControllerError(f"{what} = {value!r} must be a positive bandwidth in Hz")


def _flag(value, what: str) -> None:
    if not isinstance(value, (bool, np.bool_)):
        raise ControllerError(f"{what} must be True or False, got {type(value).__name__}")
