"""Robot families and the registry from names to robots.

A robot is a RobotSpec (spec.py) returned by its family's `export_robot`. Per family, one
module for the model (1) and one for its RobotSpec (the functions the generator adds beside
the step, the constant data the runtime reads):
  delta.py, delta_spec.py          the DELTA robot of Sec. V-A; delta_plant_fast.py its fast plant
  urdf_arm.py, urdf_arm_spec.py    a serial arm from a URDF (ADAM; the controller's model by the
                                   recursions along its chain, urdf_chain.py, chain_dynamics.py),
                                   the bundled ones by name; arm_plant_fast.py its fast plate plant
Imports point one way: this registry -> the *_spec modules -> the models (delta.py, urdf_arm.py),
delta_plant_fast.py, arm_plant_fast.py and codegen's plants; spec.py (RobotSpec, RobotError) below all of them.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from . import delta_spec, urdf_arm_spec
from .spec import RobotError, RobotSpec
from .urdf_arm import BUNDLED_REDUNDANCY, bundled_urdf, is_own

__all__ = ["REGISTRY", "RobotError", "RobotSpec", "get_robot"]


def _delta(**_):
    return delta_spec.export_robot()


def _bundled_arm(bundled):
    def make(name=None, redundancy=None, tool=None, **_):
        urdf, default_tool, joints = bundled_urdf(bundled)
        if tool not in (None, default_tool):  # another frame of the same URDF (e.g. the iiwa14's wrist centre)
            if not name or name == bundled:
                raise RobotError(f"--robot {bundled} --tool {tool}: give the robot its own --name (not {bundled!r})")
            joints = None  # the chain to that frame
        tool = tool or default_tool
        redundancy = redundancy or BUNDLED_REDUNDANCY.get(bundled)
        return urdf_arm_spec.export_robot(urdf, tool, joints, name=name or bundled, redundancy=redundancy,
                                          friction_from_urdf=is_own(bundled))
    return make


REGISTRY: dict[str, Callable[..., RobotSpec]] = {
    "delta": _delta,
    "ur5": _bundled_arm("ur5"),
    "panda": _bundled_arm("panda"),  # 7 joints, extra output joint:panda_joint3 (urdf_arm.BUNDLED_REDUNDANCY)
    "iiwa14": _bundled_arm("iiwa14"),  # 7 joints, pfcgen's own URDF (iiwa14.py), extra output joint 3
}


def get_robot(robot: str = "delta", tool: str | None = None, joints: list[str] | None = None,
              name: str | None = None, redundancy: str | None = None) -> RobotSpec:
    """A bundled robot by name, or any arm from a URDF file (`robot` ends in .urdf); redundancy:
    a 7-joint arm's extra output (codegen/robots/redundancy.py), e.g. "joint:panda_joint3"; tool:
    a bundled arm's output frame other than its own (then under its own `name`)."""
    if robot.endswith(".urdf") or Path(robot).suffix == ".urdf":
        if not tool:
            raise RobotError(f"{robot}: a URDF robot needs its tool frame (--tool FRAME)")
        return urdf_arm_spec.export_robot(robot, tool, joints, name=name, redundancy=redundancy)
    if robot not in REGISTRY:
        raise RobotError(f"unknown robot {robot!r}; bundled: {', '.join(REGISTRY)}, or a FILE.urdf with --tool")
    if redundancy is not None and robot not in BUNDLED_REDUNDANCY:
        raise RobotError(f"--redundancy {redundancy!r}: robot {robot!r} is not a redundant (7-joint) arm")
    return REGISTRY[robot](name=name, redundancy=redundancy, tool=tool)
