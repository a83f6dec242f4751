"""The URDF arm family (urdf_arm.py) as registry entries: its own functions beside the step
(kinematics, dynamics, the plate plant) and the constant data the runtime reads."""
from __future__ import annotations

import casadi as ca

from ..functions import function
from .. import plate_plant, plant
from .arm_plant_fast import plant_step_fast_function
from .spec import RobotSpec
from .urdf_arm import arm_model


def robot_functions(spec: RobotSpec):
    """The arm's own functions beside the step: the plate plant, dynamics, kinematics (ADAM's
    model, spec.plant; the step's is the chain's), and the fast plate plant on the chain's."""
    model, pre = spec.plant, spec.prefix
    q, dq, p = model.q, model.dq, model.params
    extra = []
    if spec.model.h_n is not None:  # a redundant arm's extra output and its Jacobian row (the step's)
        h_n = spec.model.h_n
        extra = [function(f"{pre}redundancy", [q], [h_n, ca.densify(ca.jacobian(h_n, q))], ["q"], ["y_n", "J_n"])]
    return extra + [
        plate_plant.plant_step_function(model, pre),
        plant_step_fast_function(spec.model, pre),
        plant.forward_dynamics_function(model, pre),
        function(f"{pre}fk", [q], [model.h, model.R], ["q"], ["y", "R"]),
        function(f"{pre}jacobian", [q], [model.J], ["q"], ["J"]),
        function(f"{pre}Jdot_dq", [q, dq], [model.Jdot_dq()], ["q", "dq"], ["Jdot_dq"]),
        function(f"{pre}mass_matrix", [q, p], [model.D], ["q", "p_robot"], ["D"]),
        function(f"{pre}bias", [q, dq, p], [model.n], ["q", "dq", "p_robot"], ["n"]),
    ]


def export_robot(urdf, tool, joints=None, name=None, redundancy=None, friction_from_urdf=False) -> RobotSpec:
    arm = arm_model(urdf, tool, joints, name, redundancy, friction_from_urdf)
    units = "rad" if all(j["type"] != "prismatic" for j in arm.joints) else "rad or m"
    return RobotSpec(
        name=arm.name, family="urdf_arm", model=arm.model, plant_model=arm.plant_model, params=arm.params,
        nominal_q=arm.nominal_q, functions=robot_functions,
        info={"description": f"serial arm from {arm.urdf} (tool frame {arm.tool})", "joints": arm.joints,
              "tool": arm.tool, "base": arm.base, "urdf": arm.urdf, "contact": plate_plant.PLATE,
              **({"redundancy": arm.redundancy} if arm.redundancy else {})},
        units={"q": units, "dq": units + "/s", "tau": "N m", "f_meas": "N, N m (sensor frame)"}, f_size=6)
