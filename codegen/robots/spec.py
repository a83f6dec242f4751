"""The robot spec: what the generator needs of one robot, checked once.

A robot is a plain container (`RobotSpec`) returned by its family's `export_robot`: the
symbolic model (1), its runtime parameter layout, the constant data the runtime needs
(geometry, joints, tool frame) and the robot-specific functions the generator adds beside
the generic control step (kinematics, dynamics, the simulated plant). Sizes come from the
model's symbols and are checked here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from ..layout import Layout, Layouts
from ..model import Model

NAME_OK = "abcdefghijklmnopqrstuvwxyz0123456789_"


class RobotError(ValueError):
    """A robot that cannot be generated: the message names what and where."""


@dataclass
class RobotSpec:
    name: str  # C identifier: prefix of every symbol (<name>_pfc_step) and macro (<NAME>_X_SIZE)
    family: str  # "delta" | "urdf_arm": selects the runtime's robot class
    model: Model
    params: Layout  # p_robot: runtime parameters of the generated functions
    nominal_q: np.ndarray  # the sanitizer's replacement for a non-finite q, a regular configuration
    functions: Callable[["RobotSpec"], list]  # robot-specific casadi.Functions (roles without prefix)
    info: dict = field(default_factory=dict)  # constant data for the meta JSON (geometry, joints, ...)
    units: dict = field(default_factory=dict)  # q, dq, tau, f_meas units
    f_size: int = 3  # entries of the measured force (3) or wrench (6) f_meas
    # the model of the simulated plant and of the robot's own functions (kinematics, dynamics)
    # where it is derived apart from the step's (an arm: ADAM's rigid-body algorithms, the step's
    # the recursions along its chain; the same numbers to rounding); None: the step's model
    plant_model: Model | None = None
    layouts: Layouts = field(init=False)

    def __post_init__(self):
        if not self.name or self.name[0].isdigit() or any(ch not in NAME_OK for ch in self.name):
            raise RobotError(f"robot name {self.name!r} must be a lower-case C identifier (a-z, 0-9, _)")
        m = self.model
        if m.dq.shape != m.q.shape or m.D.shape != (m.m, m.m) or m.n.shape != (m.m, 1):
            raise RobotError(f"{self.name}: model sizes disagree (q {m.q.shape}, dq {m.dq.shape}, "
                             f"D {m.D.shape}, n {m.n.shape})")
        if m.R is not None and (m.m_r != 3 or m.J.shape != (6, m.m) or m.h.shape != (3, 1)):
            raise RobotError(f"{self.name}: a tool rotation needs m = 6, a 6 x m Jacobian and a position h")
        if m.params.numel() != self.params.size or len(self.nominal_q) != m.m:
            raise RobotError(f"{self.name}: p_robot has {m.params.numel()} symbols, its layout {self.params.size}; "
                             f"nominal_q has {len(self.nominal_q)} entries for m = {m.m}")
        efforts = [j.get("effort") for j in self.info.get("joints", [])]
        per_joint = m.R is not None and len(efforts) == m.m and all(e and e > 0 for e in efforts)
        n_ref = 0.0
        if m.h_n is not None:  # the extra output's default reference: its value at nominal_q
            n_ref = float(ca.Function("h_n", [m.q], [m.h_n])(self.nominal_q))
        joints = self.info.get("joints", [])
        q_limits = None
        if m.R is not None and len(joints) == m.m:  # an arm: JOINT_LIMIT near its joints' limits
            q_limits = (tuple(-math.inf if j.get("lower") is None else float(j["lower"]) for j in joints),
                        tuple(math.inf if j.get("upper") is None else float(j["upper"]) for j in joints))
        self.layouts = Layouts(m.m_r, tuple(float(e) for e in efforts) if per_joint else 400.0, m.m_n, n_ref,
                               q_limits)
        m.layouts = self.layouts
        if self.plant_model is not None:
            self.plant_model.layouts = self.layouts

    @property
    def plant(self) -> Model:
        """The model of the simulated plant and of the robot's own functions."""
        return self.plant_model if self.plant_model is not None else self.model

    @property
    def prefix(self) -> str:
        return f"{self.name}_"
