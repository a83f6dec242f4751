"""TOML configuration of a simulation run, checked against a schema (unknown keys are errors)."""
from __future__ import annotations

import math
import tomllib
from pathlib import Path as FsPath
from typing import Callable, NamedTuple

from ..errors import ConfigError


def _one_of(*choices):
    def check(v):
        return v in choices
    check.__doc__ = " or ".join(f'"{c}"' for c in choices)
    return check


def _num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _vec(n):
    def check(v):
        return isinstance(v, list) and len(v) == n and all(_num(x) for x in v)
    check.__doc__ = f"a list of {n} finite numbers"
    return check


def _points(v):
    return isinstance(v, list) and all(_vec(3)(p) for p in v)


_points.__doc__ = "a list of [x, y, z] points (metres)"
_points.item = ("point", _vec(3))  # (what one element is, its check): errors name the first bad one


def _number(v):
    return _num(v)


_number.__doc__ = "a finite number"


def _number_or_list(v):
    return _num(v) or isinstance(v, list) and len(v) >= 2 and all(_num(x) for x in v)


_number_or_list.__doc__ = "a finite number, or a list of finite numbers (one per [path] point)"


def _positive(v):
    return _num(v) and v > 0


_positive.__doc__ = "a positive number"


def _bool(v):
    return isinstance(v, bool)


_bool.__doc__ = "true or false"


_mode = _one_of('position', 'compliance', 'force')
_shape = _one_of('notch', 'plane', 'cylinder', 'sphere')


def _nonzero(v):
    return _vec(3)(v) and any(x != 0 for x in v)


_nonzero.__doc__ = "a non-zero list of 3 finite numbers"


def _direction(v):
    return _vec(3)(v) and any(x != 0 for x in v) or v == "tool_z"


_direction.__doc__ = 'a non-zero list of 3 finite numbers or "tool_z"'


def _profile(v):
    return isinstance(v, list) and len(v) >= 2 and all(_num(x) and x > 0 for x in v)


_profile.__doc__ = "a list of at least 2 positive numbers (one per [path] point)"
_frame = _one_of('parallel-transport', 'frenet')
def _nonneg(v):
    return _num(v) and v >= 0


_nonneg.__doc__ = "a non-negative number"


def _quats(v):
    return isinstance(v, list) and all(_vec(4)(p) for p in v)


_quats.__doc__ = "a list of [x, y, z, w] unit quaternions (scalar last)"
_quats.item = ("quaternion", _vec(4))


_engine = _one_of('generated', 'mujoco')
_integrator = _one_of('rk4', 'fast')
_loop_engine = _one_of('python', 'c')
def _num_or_vec(v):
    return _num(v) or (isinstance(v, list) and len(v) > 0 and all(_num(x) for x in v))


_num_or_vec.__doc__ = "a number or a list of numbers (one per joint)"

def _pos_or_vec(v):
    return _num_or_vec(v) and all(x > 0 for x in (v if isinstance(v, list) else [v]))


_pos_or_vec.__doc__ = "a positive number or a list of positive numbers (one per joint)"


def _nonneg_or_vec(v):
    return _num_or_vec(v) and all(x >= 0 for x in (v if isinstance(v, list) else [v]))


_nonneg_or_vec.__doc__ = "a non-negative number or a list of them (one per joint)"
_velocity = _one_of("exact", "difference", "filtered")
_torque_interface = _one_of("full", "without_gravity", "without_gravity_friction")
_external = _one_of("wrench", "estimated_wrench", "joint_torques")


def _delay(v):
    return isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 3


_delay.__doc__ = "an integer number of periods, 0 to 3"


def _changes(v):
    return isinstance(v, list) and all(
        isinstance(c, dict) and _num(c.get("at")) and c["at"] >= 0 and _points(c.get("points"))
        and len(c["points"]) > 0 and ("orientations" not in c or _quats(c["orientations"])
                                      and len(c["orientations"]) == len(c["points"]))
        and ("closed" not in c or _bool(c["closed"])) for c in v)


_changes.__doc__ = ("a list of tables with at (s, >= 0), points, mode (\"swap\" or \"extend\"), optional "
                    "orientations (one per point), policy (\"keep\" or \"reset\"), closed")

class Key(NamedTuple):
    """One config key: its check (whose docstring says the type), unit, default and meaning. The
    configuration reference (docs/configuration.md) is generated from these."""
    check: Callable
    unit: str
    default: str
    doc: str


EXP = "the experiment's"  # a default that the experiment (and the robot family) sets

SECTIONS = {  # section -> (what it is, {key: Key})
    "path": ("The taught path: a quartic C^3 spline through the points (chord-length parameter).", {
        "points": Key(_points, "m", EXP, "taught points [x, y, z] in the robot's base frame"),
        "closed": Key(_bool, "-", "false", "a closed (periodic) path through the points"),
        "orientations": Key(_quats, "-", EXP + " (arms)",
                            "one [x, y, z, w] unit quaternion per point, either sign (arms, m_r = 3 only)"),
        "changes": Key(_changes, "s, m", "none", "paths that change while the robot moves: "
                       "[[path.changes]] tables applied before the first step at or after `at`"),
    }),
    "reference": ("The tangential reference eta1^p(t) (pfc_reference): rest, a smooth start, constant "
                  "speed, a smooth stop, rest.", {
        "start": Key(_number, "m", EXP, "eta1 at rest before the motion (arc length on the path)"),
        "end": Key(_number, "m", EXP, "eta1 at rest after the motion"),
        "v_max": Key(_positive, "m/s", EXP, "largest tangential velocity"),
        "t_acc": Key(_positive, "s", EXP, "duration of the acceleration (and deceleration) phase"),
        "t_start": Key(_nonneg, "s", EXP, "time at which the motion starts"),
    }),
    "initial": ("The robot's state at t = 0: placed at the reference's start on the path.", {
        "offset": Key(_vec(3), "m", EXP + "; with a workpiece: its displacement (seated)",
                      "position offset of the tool from the path point at the reference's start"),
        "velocity": Key(_nonneg, "m/s", "0", "initial speed along the path's tangent"),
        "rotation_offset": Key(_vec(3), "rad", EXP + " (arms)",
                               "initial rotation error of the tool as a rotation vector (arms)"),
        "redundancy_offset": Key(_number, "rad", EXP + " (7-joint arms: 0.3)",
                                 "initial error of the extra output y_n from its reference (7-joint arms)"),
    }),
    "gains": ("Gains of the position control (49): s^3 + a_2 s^2 + a_1 s + a_0 must be Hurwitz.", {
        "a_eta": Key(_vec(3), "1/s^3, 1/s^2, 1/s", "[42875, 3675, 105] (Table I)",
                     "a_eta,0..2 of the tangential channel"),
        "a_xi": Key(_vec(3), "1/s^3, 1/s^2, 1/s", "[125000, 7500, 150] (Table I)",
                    "a_xi,0..2 of the two transversal channels"),
        "a_r": Key(_vec(3), "1/s^3, 1/s^2, 1/s", "[125000, 7500, 150]",
                   "a_r,0..2 of the rotational rows (arms, m_r = 3)"),
        "a_n": Key(_vec(3), "1/s^3, 1/s^2, 1/s", "[125000, 7500, 150]",
                   "a_n,0..2 of the extra output's row (7-joint arms)"),
    }),
    "redundancy": ("The extra output y_n of a 7-joint arm (pfcgen generate --redundancy).", {
        "reference": Key(_number_or_list, "rad", "its value at the robot's nominal configuration",
                         "reference of y_n: one value, or one per [path] point splined along theta (as the "
                         "orientation); within the joint's limits (joint:NAME) or (-pi, pi) (arm-angle)"),
    }),
    "guards": ("The step's warnings (status bits that are not faults: the law's output is sent).", {
        "joint_limit_margin": Key(_nonneg, "rad (m)", "0.0873 (5 degrees)",
                                  "JOINT_LIMIT while a joint is within this of a limit of its URDF (arms)"),
    }),
    "robot": ("The real robot's interface the step is written for (arms); the simulation's plant adds what "
              "that robot adds.", {
        "torque_interface": Key(_torque_interface, "-", '"full"', 'what the robot adds to the commanded torque: '
                                '"full" (nothing), "without_gravity" (g(q): franka_ros2, KUKA FRI) or '
                                '"without_gravity_friction" (g(q) and the joint friction: libfranka); the step '
                                'sends tau less those'),
    }),
    "plant": ("The simulated robot (the controller keeps its nominal model).", {
        "mass_error": Key(_number, "-", "0", "relative mass error of the plant: masses (and an arm's "
                          "inertias) times 1 + mass_error, > -1"),
        "stiction": Key(_bool, "-", "false", "Stribeck friction with static friction in the drives (DELTA)"),
        "engine": Key(_engine, "-", '"generated"', "the generated plant_step, or MuJoCo (arms; the [workpiece] as MuJoCo "
                      "geoms, its contact force MuJoCo's)"),
        "d_visc": Key(_num_or_vec, "N m s/rad", "0.5 per joint (iiwa14: its identified values)",
                      "viscous joint friction of an arm's plant"),
        "f_coulomb": Key(_num_or_vec, "N m", "0.2 per joint (iiwa14: its identified values)",
                         "Coulomb joint friction of an arm's plant"),
        "integrator": Key(_integrator, "-", '"rk4"', "plant_step (RK4, 10 sub-steps) or plant_step_fast "
                          "(DELTA: 2 sub-steps, 8 where stiff)"),
    }),
    "simulation": ("The run.", {
        "duration": Key(_positive, "s", EXP, "simulated time"),
        "Ts": Key(_positive, "s", "0.001", "sampling time of the controller"),
        "engine": Key(_loop_engine, "-", '"python"', "the closed loop in Python (one ctypes call per "
                      "function and period) or the whole run in one call into C (the same log)"),
    }),
    "control": ("The controller.", {
        "mode": Key(_mode, "-", EXP, "position control (49), compliance control (35), (36), or force mode "
                    "(a set contact force along one normal direction: [force])"),
        "tau_max": Key(_num_or_vec, "N (N m)", "400 N (DELTA); the URDF's efforts (arms)",
                       "drive force (torque) limit, one or one per drive; the output is saturated to it"),
        "alpha_max": Key(_positive, "-", "0.9", "feasible neighbourhood alpha < alpha_max < 1 (12)"),
        "frame": Key(_frame, "-", '"parallel-transport"', "the path frame: parallel transport (46), or "
                     "Frenet-Serret as a baseline (Python loop only)"),
    }),
    "impedance": ("The impedance (35), (35d) of compliance mode, per channel (tangent, e_perp, e_perp2; "
                  "rotational: the path frame's axes).", {
        "m": Key(_vec(3), "kg", "[0.3, 0.3, 0.3] (Table II)", "virtual masses"),
        "k": Key(_vec(3), "N/m", "[3000, 500, 500] (Table II)", "virtual stiffnesses"),
        "zeta": Key(_positive, "-", "5", "damping ratio: d = 2 zeta sqrt(m k) where d is not given"),
        "d": Key(_vec(3), "N s/m", "2 zeta sqrt(m k)", "virtual damping"),
        "m_r": Key(_vec(3), "kg m^2", "[0.005, 0.005, 0.005]", "rotational virtual inertias (arms)"),
        "k_r": Key(_vec(3), "N m/rad", "[20, 20, 20]", "rotational virtual stiffnesses (arms)"),
        "d_r": Key(_vec(3), "N m s/rad", "2 zeta_r sqrt(m_r k_r)", "rotational virtual damping (arms)"),
        "zeta_r": Key(_positive, "-", "5", "rotational damping ratio where d_r is not given (arms)"),
    }),
    "force": ("Force mode ([control] mode = \"force\"): the set contact force along one direction of the "
              "path's normal plane; the other normal direction, the progress and the orientation keep "
              "their impedance.", {
        "magnitude": Key(_positive, "N", "5", "the set contact force f_d (not with profile)"),
        "profile": Key(_profile, "N", "none", "the set contact force per [path] point instead of magnitude, splined "
                       "along theta as the points (a ramp at the start and the end); above contact_threshold and "
                       "below limit all along"),
        "direction": Key(_direction, "-", "[0, 0, -1]", "the world direction to press along (projected onto the "
                         "normal plane at theta*; not along the path's tangent), or \"tool_z\": the taught tool "
                         "axis (arms)"),
        "approach_speed": Key(_positive, "m/s", "0.02", "the largest speed towards the surface before the contact"),
        "max_deviation": Key(_positive, "m", "0.02", "how far beyond the taught path the tool may go along the direction"),
        "integral": Key(_nonneg, "1/s", "30", "integral gain on the force error (0: none)"),
        "limit": Key(_positive, "N", "50", "FORCE_LIMIT (a fault: the safe output) above this force"),
        "contact_threshold": Key(_positive, "N", "1", "in contact while the force is at least this"),
        "lost_time": Key(_positive, "s", "0.01", "CONTACT_LOST after this long below the threshold while in contact"),
        "on_contact_lost": Key(_one_of("hold", "stop"), "-", '"hold"', "after CONTACT_LOST: \"hold\" goes on along the "
                               "path with the deviation held (a warning bit), \"stop\" makes it a fault of the run "
                               "(pfcgen simulate stops there)"),
    }),
    "workpiece": ("The simulated workpiece: the DELTA's ball notch, or a plane, a cylinder (a pipe) or a sphere "
                  "(the DELTA's ball or an arm's disc on it). Without this section: free space.", {
        "shape": Key(_shape, "-", '"notch" (DELTA), "plane" (arms)', "the DELTA's ball notch, or a plane, a cylinder "
                     "or a sphere (taught touching the ball or the tool's face at the path's middle, normal "
                     "+z (DELTA) or against the taught tool axis (arms); the contact from the signed distance "
                     "to its surface)"),
        "radius": Key(_positive, "m", "0.05", "radius of the cylinder or the sphere (its axis or centre that far "
                      "behind the touching point)"),
        "axis": Key(_nonzero, "-", "the path's direction at its middle", "direction of the cylinder's axis (its "
                    "component along the surface normal there is removed; not along the normal)"),
        "extent": Key(_positive, "m", "none (no end)", "the plane (cylinder, sphere) ends this far beyond the path's "
                      "middle along the path's direction there"),
        "displacement": Key(_vec(3), "m", EXP, "displacement of the workpiece from the taught path"),
        "r_ball": Key(_positive, "m", "0.01", "radius of the ball on the end-effector (DELTA)"),
        "r_groove": Key(_positive, "m", "0.0105", "radius of the notch's circular profile, > r_ball (DELTA)"),
        "k_shell": Key(_positive, "N/m", "10000", "stiffness of the soft shell"),
        "d_shell": Key(_nonneg, "N s/m", "30", "damping of the soft shell"),
        "mu": Key(_nonneg, "-", "0.2", "Coulomb friction coefficient of the contact"),
        "tilt": Key(_vec(3), "rad", EXP + " (arms); 0 (DELTA's plane)",
                    "tilt of the plate (plane, cylinder, sphere) about its touching point at the path's middle, "
                    "as a rotation vector"),
        "r_disc": Key(_positive, "m", "0.03", "radius of the tool's flat face, a disc (arms)"),
    }),
    "payload": ("The tool behind an arm's force/torque sensor.", {
        "mass": Key(_nonneg, "kg", EXP + " (arms: 0.5)", "payload mass"),
        "com": Key(_vec(3), "m", EXP + " (arms: [0, 0, -0.04])", "its centre of mass in the sensor frame"),
        "compensate": Key(_bool, "-", "true", "the controller subtracts the payload's weight from the "
                          "measured wrench"),
    }),
    "sensor": ("The force (wrench) sensor of the simulation.", {
        "noise": Key(_nonneg, "N", "0", "standard deviation of white noise added to every channel"),
        "cutoff": Key(_positive, "Hz", "200", "cut-off frequency of the sensor's first-order low-pass"),
        "seed": Key(_nonneg, "-", "0", "seed of the noise"),
        "encoder_resolution": Key(_pos_or_vec, "rad or m per count", "none (q exact)",
                                  "one encoder count per joint (or one for all): q is quantised to it"),
        "velocity": Key(_velocity, "-", '"exact"', 'the controller\'s velocity: "exact" (the plant\'s), '
                        '"difference" (backward difference of the counts) or "filtered" (that through a '
                        'first-order low-pass)'),
        "velocity_cutoff": Key(_positive, "Hz", 'none (needed by "filtered")', "the velocity low-pass's cut-off frequency"),
        "external": Key(_external, "-", '"wrench"', 'the external-force input (arms): "wrench" (the sensor at the '
                        'flange, tool axes), "estimated_wrench" (the robot\'s estimate at the tool in base axes, '
                        'libfranka\'s O_F_ext_hat_K sign) or "joint_torques" (estimated external joint torques, '
                        'tau_ext_hat_filtered); the simulation feeds each from the plant\'s contact'),
    }),
    "loop": ("The loop's timing between the sample and the torque it produces.", {
        "delay": Key(_delay, "periods", "0", "periods between the sample and the torque it produces (0 to 3)"),
        "delay_compensation": Key(_bool, "-", "false", "the step on the state predicted one period ahead with "
                                  "the torque already sent (pfc_step_dc)"),
        "velocity_observer": Key(_positive, "Hz", "none", "the generated step estimates dq from q itself (pfc_step_vo: "
                                 "a model-based observer with both error eigenvalues at this bandwidth); the step's "
                                 "dq input is read at the first call only"),
    }),
    "actuator": ("The drives between the commanded and the applied torque.", {
        "tau_rate_max": Key(_pos_or_vec, "N m/s or N/s", "none", "the largest rate of change of the applied torque, per joint"),
        "tau_noise": Key(_nonneg_or_vec, "N m or N", "0", "standard deviation of a torque noise added to the applied torque"),
        "seed": Key(_nonneg, "-", "0", "seed of the torque noise"),
        "tau_ripple": Key(_nonneg_or_vec, "N m or N", "none", "amplitude of a position-dependent torque ripple "
                          "tau_ripple sin(2 pi q / ripple_period) added to the applied torque (a drive's cogging)"),
        "ripple_period": Key(_pos_or_vec, "rad or m", 'none (needed by tau_ripple)',
                             "the ripple's period in the joint's position, per joint"),
    }),
}

SCHEMA = {section: {k: key.check for k, key in keys.items()} for section, (_, keys) in SECTIONS.items()}


def _shown(check, value) -> str:
    """'= value', or for a long list of vectors its length (the bad element is named after it)."""
    if hasattr(check, "item") and isinstance(value, list) and len(value) > 3:
        return f"(a list of {len(value)})"
    return f"= {value!r}"


def _first_bad(check, value) -> str:
    """For a list of vectors: which element fails, and why (e.g. '; quaternion 3 = [nan, 0, 0, 1]
    is not 4 finite numbers')."""
    item = getattr(check, "item", None)
    if item is None or not isinstance(value, list):
        return ""
    what, ok = item
    for i, v in enumerate(value):
        if not ok(v):
            return f": {what} {i} = {v!r} is not {ok.__doc__.removeprefix('a list of ')}"
    return ""


def validate(cfg: dict, where: str = "config") -> dict:
    if not isinstance(cfg, dict):
        raise ConfigError(f"{where}: expected a table")
    for section, body in cfg.items():
        if section not in SCHEMA:
            raise ConfigError(f"{where}: unknown section [{section}]; known: {', '.join(SCHEMA)}")
        if not isinstance(body, dict):
            raise ConfigError(f"{where}: [{section}] must be a table")
        for key, value in body.items():
            check = SCHEMA[section].get(key)
            if check is None:
                raise ConfigError(f"{where}: unknown key {key!r} in [{section}]; known: {', '.join(SCHEMA[section])}")
            if not check(value):
                raise ConfigError(f"{where}: [{section}] {key} {_shown(check, value)} must be {check.__doc__}"
                                  + _first_bad(check, value))
    return cfg


def read_toml(path, what: str = "config file", error=ConfigError) -> dict:
    """The TOML document at `path`; a one-line `error` if it is missing or not TOML."""
    p = FsPath(path)
    if not p.exists():
        raise error(f"{what} {p} not found")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{p}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:  # TOML is UTF-8
        raise error(f"{p}: not valid TOML: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:  # a folder, unreadable
        raise error(f"{what} {p} cannot be read: {exc.strerror}") from None


def load(path) -> dict:
    return validate(read_toml(path), str(path))


def merge(base: dict, override: dict) -> dict:
    out = {k: dict(v) for k, v in base.items()}
    for section, body in override.items():
        out.setdefault(section, {}).update(body)
    return out
