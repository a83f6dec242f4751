"""A run's set-up in one place: a config is validated and turned into an experiment (robot,
path, controller, plant, reference, schedule of path changes); the loop (sim/simulation.py) and
the C engine (sim/c_engine.py) only run it.

What differs between robot families is in one module per family, picked by the robot's meta
(`FAMILIES`): sim/delta.py (the paper's DELTA: notch plant, Sec. V) and sim/arm.py (serial arms
from URDF: plate plant, orientation, MuJoCo). Each gives its experiments' defaults, its config
checks, the plant's and the workpiece's parameters, the initial state and its log's extra keys.
"""
from __future__ import annotations

import numpy as np

from ..controller import Controller
from ..errors import ConfigError, PfcgenError
from ..library import CFunction, Layout, load
from ..path import Path
from ..reference import TangentialReference
from . import arm, c_engine, delta
from . import config as cfgmod
from .drive import Drive
from .path_changes import check_changes, final_length

MAX_STEPS = 10_000_000  # a Simulation's steps: 1e7 (2.8 h at 1 ms); the logs of 1e7 steps are a few GB

FAMILIES = {"delta": delta, "urdf_arm": arm}  # the meta's family -> its module
ON_FAULT = ("stop", "hold")
PLANT_INTEGRATORS = {"rk4": "plant_step", "fast": "plant_step_fast"}  # [plant] integrator -> role
PLANT_ENGINES = ("generated", "mujoco")  # [plant] engine
CONTROL_KEYS = ("mode", "tau_max", "alpha_max", "frame")  # [control] keys that are Controller parameters


def plant_role(plant_cfg: dict, lib) -> str:
    """The generated plant function of `[plant] integrator`: "rk4" (default, plant_step: the
    reference, PLANT_SUBSTEPS RK4 sub-steps) or "fast" (plant_step_fast: the DELTA's notch plant,
    an arm's plate plant)."""
    integrator = plant_cfg.get("integrator", "rk4")
    if integrator not in PLANT_INTEGRATORS:
        raise ConfigError(f"[plant] integrator = {integrator!r} must be one of {', '.join(PLANT_INTEGRATORS)}")
    role = PLANT_INTEGRATORS[integrator]
    if role not in lib.meta["functions"]:
        raise PfcgenError(f"[plant] integrator = {integrator!r}: robot {lib.name!r} has no {role} "
                          f"(the fast plant exists for the DELTA's notch plant and the arms' plate plant); use \"rk4\"")
    return role


def impedance_parameters(imp: dict, lay: Layout) -> dict:
    """The Controller's impedance parameters from [impedance]: m, k, d per channel, d from the
    damping ratio zeta where not given, d = 2 zeta sqrt(m k) (Table II); the rotational m_r, k_r,
    d_r, zeta_r likewise where the robot has an orientation output."""
    nom = lay.nominal()
    out = {}
    for key, (m_name, d_name, k_name, z_name) in (("", ("m_d", "d_d", "k_d", "zeta")),
                                                 ("_r", ("m_r_d", "d_r_d", "k_r_d", "zeta_r"))):
        m_key, k_key, d_key = f"m{key}", f"k{key}", f"d{key}"
        given = [k for k in (m_key, k_key, d_key, z_name) if k in imp]
        if m_name not in lay.entries:
            if given:
                raise ConfigError(f"[impedance] {given[0]}: this robot has no orientation output (m_r = 0)")
            continue
        if m_key in imp:
            out[m_name] = tuple(imp[m_key])
        if k_key in imp:
            out[k_name] = tuple(imp[k_key])
        if d_key in imp:
            out[d_name] = tuple(imp[d_key])
        elif z_name in imp or m_key in imp or k_key in imp:
            m = np.array(out.get(m_name, nom[lay.slice(m_name)]))
            k = np.array(out.get(k_name, nom[lay.slice(k_name)]))
            out[d_name] = tuple(2 * imp.get(z_name, 5.0) * np.sqrt(np.abs(m * k)))  # d = 2 zeta sqrt(m k)
    return out


FORCE_KEYS = {"magnitude": "f_d", "profile": "f_profile", "direction": "force_dir", "approach_speed": "approach_speed",  # [force] -> p_ctrl
              "max_deviation": "max_deviation", "integral": "force_ki", "limit": "f_max",
              "contact_threshold": "f_contact", "lost_time": "t_lost",
              "on_contact_lost": "on_contact_lost"}  # the Controller's policy, not a parameter of the step


def controller_parameters(c: dict, lib) -> dict:
    """The Controller's keyword parameters from a merged config: Ts, [gains], [control],
    [impedance] and, where the tool's payload is compensated, [payload] mass and com."""
    params = {"Ts": c["simulation"].get("Ts", 1e-3), **{k: tuple(v) for k, v in c.get("gains", {}).items()}}
    for key in CONTROL_KEYS:
        if key in c.get("control", {}):
            params[key] = c["control"][key]
    params.update(impedance_parameters(c.get("impedance", {}), Layout("p_ctrl", lib)))
    if "reference" in c.get("redundancy", {}):  # a 7-joint arm's extra output
        if "redundancy_ref" not in Layout("p_ctrl", lib).entries:
            raise ConfigError(f"[redundancy] reference: robot {lib.name!r} has no extra output (not a 7-joint arm)")
        params["redundancy_ref"] = c["redundancy"]["reference"]
    if "joint_limit_margin" in c.get("guards", {}):  # an arm's JOINT_LIMIT warning
        if "joint_limit_margin" not in Layout("p_ctrl", lib).entries:
            raise ConfigError(f"[guards] joint_limit_margin: robot {lib.name!r} has no joint limits (not an arm)")
        params["joint_limit_margin"] = c["guards"]["joint_limit_margin"]
    if "torque_interface" in c.get("robot", {}):  # what the real robot adds to the command
        params["torque_interface"] = c["robot"]["torque_interface"]
    if "external" in c.get("sensor", {}):  # the external-force input as the robot gives it
        params["external"] = c["sensor"]["external"]
    for key, value in c.get("force", {}).items():
        params[FORCE_KEYS[key]] = tuple(value) if isinstance(value, list) else value
    if c.get("loop", {}).get("delay_compensation", False):  # pfc_step_dc (codegen/predictor.py)
        params["delay_compensation"] = True
    if "velocity_observer" in c.get("loop", {}):  # pfc_step_vo (codegen/observer.py)
        params["velocity_observer"] = c["loop"]["velocity_observer"]
    payload = c.get("payload")
    if payload is not None and payload.get("compensate", True):
        params["payload_mass"] = payload.get("mass", 0.0)
        params["payload_com"] = tuple(payload.get("com", (0.0, 0.0, 0.0)))
    return params


def merge_force(defaults: dict, cfg: dict) -> dict:
    """The experiment's defaults merged with cfg; a [force] profile given replaces the defaults'
    magnitude (the two are mutually exclusive: both given in cfg is a one-line error)."""
    given = cfg.get("force", {}) if isinstance(cfg.get("force"), dict) else {}
    if "profile" in given and "magnitude" in given:
        raise ConfigError("[force] magnitude and profile are mutually exclusive: the set force is one value or "
                          "one per path point")
    c = cfgmod.merge(defaults, cfg)
    if "profile" in given:
        c["force"].pop("magnitude", None)
    return c


def check_profile_length(c: dict, path: Path) -> None:
    """[force] profile and a list [redundancy] reference: one value per [path] point, and one path."""
    for section, key in (("force", "profile"), ("redundancy", "reference")):
        profile = c.get(section, {}).get(key)
        if not isinstance(profile, list):
            continue
        if len(profile) != len(path.points):
            raise ConfigError(f"[{section}] {key} has {len(profile)} values, the path has {len(path.points)} points "
                              "([path] points): one value per path point")
        if section == "redundancy" and c["path"].get("changes"):
            raise ConfigError("[redundancy] reference per path point and [[path.changes]]: the values are for the "
                              "one path's points; give one reference")


def check_reference_on_path(reference: dict, path: Path, changes: list) -> None:
    """An open path ends: the tangential reference must stay within [0, length] (at its end, of
    the path the run ends on)."""
    if path.closed:
        return
    length = path.length
    end_length = final_length(path, changes) if changes else length
    for key, top in (("start", length), ("end", end_length)):
        v = reference.get(key)
        if v is not None and not 0.0 <= v <= top:
            raise PfcgenError(f"[reference] {key} = {v} m is outside the open path, whose arc length is "
                              f"{top:.4f} m" + (" after its changes" if top != length else ""))


class Experiment:
    """One closed-loop run, set up from a config: `cfg` (the experiment's defaults merged with the
    given config, validated), `robot`, `path`, `changes` ([[path.changes]]), `ctrl` (the
    Controller), `tangential` (the reference eta1^p(t), `reference` its generated function), the
    plant (`plant_engine`, `plant`: the generated plant function, None for MuJoCo; `p_plant`,
    `p_contact`), `Ts`, `steps`, the fault policy and the loop's engine."""

    def __init__(self, cfg: dict | None = None, experiment: str = "free-space", on_fault: str = "stop",
                 robot: str = "delta", engine: str | None = None):
        if on_fault not in ON_FAULT:
            raise PfcgenError(f"on_fault must be 'stop' or 'hold', got {on_fault!r}")
        lib = load(robot)
        self.family = FAMILIES[lib.family]
        self.robot = self.family.make_robot(robot)
        defaults = self.family.experiments(self.robot)
        if experiment not in defaults:
            raise PfcgenError(f"unknown experiment {experiment!r}; known: {', '.join(defaults)}")
        cfg = cfg or {}
        self.family.check_config(cfg, robot)
        self.cfg = c = merge_force(defaults[experiment], cfg)
        cfgmod.validate(c)
        self.experiment, self.on_fault = experiment, on_fault
        self.loop_engine = c_engine.check_engine(engine or c["simulation"].get("engine", c_engine.DEFAULT_ENGINE))
        p = c["path"]
        orientations = p.get("orientations") if self.robot.lib.m_r else None
        self.path = Path.from_poses(p["points"], orientations, p.get("closed", False)) if orientations is not None \
            else Path.from_points(p["points"], p.get("closed", False))
        self.robot.check_path(self.path)
        check_profile_length(c, self.path)
        self.changes = check_changes(p.get("changes", []), has_orientation=bool(self.robot.lib.m_r))
        check_reference_on_path(c["reference"], self.path, self.changes)
        self.ctrl = Controller(self.robot, self.path, on_fault="raise" if on_fault == "stop" else "hold",
                               check_workspace=False, **controller_parameters(c, lib))
        self.Ts = self.ctrl.Ts
        steps = c["simulation"]["duration"] / self.Ts
        if not steps <= MAX_STEPS:  # the log holds every step: a bound before anything is allocated
            raise ConfigError(f"[simulation] duration / Ts = {steps:.3g} steps, more than the {MAX_STEPS:.0e} a "
                              "simulation may have (its log holds every step)")
        self.steps = int(round(steps))
        self._set_up_plant(c.get("plant", {}))
        self.drive = Drive(c, lib.m, self.Ts, self.steps)  # encoders and drives ([sensor], [loop], [actuator])
        if (self.drive.active or self.ctrl.estimates_state) and self.changes:
            raise ConfigError("[[path.changes]] run with the exact measurement only: drop the encoder, velocity, "
                              "delay, delay_compensation, velocity_observer and actuator keys of [sensor], [loop], "
                              "[actuator]")
        self.tangential = TangentialReference(lib, c["reference"])  # pfc_reference with a restart offset
        self.reference = self.tangential.fn
        if self.loop_engine == "c":
            c_engine.check_supported(self)

    def _set_up_plant(self, plant_cfg: dict) -> None:
        lib = self.robot.lib
        self.plant_engine = plant_cfg.get("engine", "generated")
        if self.plant_engine not in PLANT_ENGINES:
            raise ConfigError(f"[plant] engine = {self.plant_engine!r} must be one of {', '.join(PLANT_ENGINES)}")
        role = plant_role(plant_cfg, lib)
        self.p_plant = self.family.plant_parameters(self.robot, plant_cfg)
        self.p_contact = self.family.contact_parameters(self.cfg, self.robot, self.path)
        if self.plant_engine == "mujoco":
            self.family.check_mujoco(self)
            self.plant = None
        else:
            self.plant = CFunction(role, lib)

    @property
    def contact_enabled(self) -> bool:
        return self.p_contact[Layout("p_contact", self.robot.lib).index("enabled")] > 0.5

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """q0, dq0 of the run: the robot placed by the family's rule (the reference's start on the
        path plus [initial] offset, a workpiece's contact, [initial] velocity along the path)."""
        return self.family.initial_state(self)

    def noise(self) -> np.ndarray | None:
        """The sensor noise of every period ([sensor] noise, seed), None without noise: one draw
        for the Python loop, the C engine and an embedded folder alike."""
        sensor = self.cfg.get("sensor", {})
        std = float(sensor.get("noise", 0.0))
        if not std > 0:
            return None
        return np.random.default_rng(int(sensor.get("seed", 0))).normal(0.0, std, (self.steps, self.robot.lib.f_size))
