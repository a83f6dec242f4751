"""pfcgen: CasADi-generated path following and compliance control (Bischof, Glueck, Kugi).

    import pfcgen
    path = pfcgen.Path.from_points(points, closed=False)
    robot = pfcgen.DeltaRobot()
    ctrl = pfcgen.Controller(robot, path)
    ctrl.reset(q0)
    tau = ctrl.step(q, dq, f_meas, ref)
"""
from pfcgen.runtime.controller import Controller, ControllerError
from pfcgen.runtime.library import PfcgenError
from pfcgen.runtime.path import Path, PathError
from pfcgen.runtime.robot import DeltaRobot

__all__ = ["Controller", "ControllerError", "DeltaRobot", "Path", "PathError", "PfcgenError"]
