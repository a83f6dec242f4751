"""pfcgen: CasADi-generated path following and compliance control (Bischof, Glueck, Kugi).

    import pfcgen
    path = pfcgen.Path.from_points(points, closed=False)          # the DELTA (m_r = 0)
    robot = pfcgen.DeltaRobot()
    ctrl = pfcgen.Controller(robot, path)
    ctrl.reset(q0)
    tau = ctrl.step(q, dq, f_meas, ref)

    arm = pfcgen.load_robot("ur5")                                # a generated URDF arm (m_r = 3)
    path = pfcgen.Path.from_poses(points, quaternions)            # [x, y, z, w], scalar last
    ctrl = pfcgen.Controller(arm, path, mode="compliance")
"""
from pfcgen.runtime.controller import Controller, ControllerError
from pfcgen.runtime.library import PfcgenError
from pfcgen.runtime.path import Path, PathError
from pfcgen.runtime.robot import ArmRobot, DeltaRobot, load_robot

__all__ = ["ArmRobot", "Controller", "ControllerError", "DeltaRobot", "Path", "PathError", "PfcgenError",
           "load_robot"]
