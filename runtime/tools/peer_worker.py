"""The peer's demo loop as a worker of peer_compare.py, run by the Python of the peer's own
requirements (its package needs a NumPy that converts size-1 arrays by float(): NumPy 1.x).
Standalone: imports NumPy and the peer's package only, never pfcgen.

    PYTHON peer_worker.py CHECKOUT IN.json OUT.npz

IN.json: the robot's numbers, the path (points, rotations), the start q0, dt, duration, gains,
u_clip. OUT.npz: per step t, xi_1, xi_3, |e_rot|, q_3, max(|q| - range); and each step's time.
"""
import json
import sys
import time

import numpy as np


def reference(t, length):
    """The peer's open-path profile (rest 10 s, L/10 m/s for 10 s, rest 10 s, back in 10 s)."""
    v = length / 10.0
    if t < 10.0:
        return 0.0, 0.0, 0.0
    if t < 20.0:
        return v * (t - 10.0), v, 0.0
    if t < 30.0:
        return length, 0.0, 0.0
    if t < 40.0:
        return length - v * (t - 30.0), -v, 0.0
    return 0.0, 0.0, 0.0


def run(pkg, c):
    """Its path frame, robot model and control module, driven as its demo loop drives them: the 7th
    row q_3 (v_7 = 100 (0 - q_3) + 50 (0 - dq_3)), u = J_H^-1 (v - J_H-dot dq) clipped, the computed
    torque on its own model, semi-implicit Euler, q wrapped to [-pi, pi)."""
    r = c["robot"]
    robot = pkg.Robot(7, *(np.array(r[k]) for k in ("alpha", "a", "d", "offset", "mass", "com", "inertia", "fv", "fc",
                                                    "gravity")),
                      End_effector_transformation=np.eye(4), convention="MDH", joint_types=["R"] * 7)
    frame = pkg.Frame_Path([np.array(p) for p in c["points"]], [np.array(R) for R in c["rotations"]], False, 4)
    ctrl = pkg.Virtal_Task_Space_Control_Module(**c["gains"])
    dt, rng = c["dt"], np.radians(r["range_deg"])
    q, dq, ddq = np.array(c["q0"]), np.zeros(7), np.zeros(7)
    rows, times = [], []
    for k in range(int(round(c["duration"] / dt))):
        t0 = time.perf_counter()
        v6, var = ctrl.Get_Control_Input(robot, frame, q, dq, ddq, reference(k * dt, frame.total_length), True, 10)
        J = np.vstack([var["J_H"], np.eye(7)[[2]]])
        Jd = np.vstack([var["J_H_dot"], np.zeros((1, 7))])
        v = np.append(v6, 100.0 * (0.0 - q[2]) + 50.0 * (0.0 - dq[2]))
        u = np.clip(np.linalg.solve(J, v - Jd @ dq), -c["u_clip"], c["u_clip"])
        M, C, Fv, Fc, G = robot.dynamics(q, dq)
        tau = M @ u + C @ dq + Fv @ dq + Fc @ np.sign(dq) + G
        times.append(time.perf_counter() - t0)
        rows.append((k * dt, float(np.ravel(var["xi_1"])[0]), float(np.ravel(var["xi_3"])[0]),
                     float(np.linalg.norm(var["e_rot"])), q[2], float(np.max(np.abs(q) - rng))))
        ddq = robot.forward_dynamics(q, dq, tau)
        dq = dq + ddq * dt
        q = (q + dq * dt + np.pi) % (2 * np.pi) - np.pi
    return np.array(rows), np.array(times)


def main():
    checkout, cfg, out = sys.argv[1:4]
    sys.path.insert(0, checkout)
    import Path_Following_Package as pkg

    with open(cfg) as fh:
        c = json.load(fh)
    rows, times = run(pkg, c)
    np.savez(out, rows=rows, times=times)


if __name__ == "__main__":
    main()
