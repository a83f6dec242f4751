"""The numbers of a run's log (the README's results): tracking after settling, contact forces,
and for a robot with orientation output the rotation error and the contact torque (a 7-joint
arm: the extra output's error; an arm: the joints' distance to their limits)."""
from __future__ import annotations

import numpy as np

from .force_metrics import force_summary


def summary(log: dict, t_settle: float = 0.5) -> dict:
    """The run's numbers (the README's results): tracking after settling, contact forces."""
    out = rotational_summary(log, t_settle) if "rot_error" in log else translational_summary(log, t_settle)
    if "f_n_ref" in log and np.max(log["f_n_ref"]) > 0:  # force mode
        out["force"] = force_summary(log)
    return out


def translational_summary(log: dict, t_settle: float = 0.5) -> dict:
    late = log["t"] >= min(t_settle, log["t"][-1] / 2)
    out = {
        "steps": int(len(log["t"])),
        "eta1_final": float(log["eta1"][-1]),
        "eta1_ref_final": float(log["eta1_ref"][-1]),
        "max_abs_xi1_after_settle": float(np.max(np.abs(log["xi1"][late]))),
        "max_abs_xi3_after_settle": float(np.max(np.abs(log["xi3"][late]))),
        "max_abs_tau": float(np.max(np.abs(log["tau"]))),
        "status_any": int(np.bitwise_or.reduce(log["status"])),
        **({"stopped": log["stopped"]} if log.get("stopped") else {}),
    }
    if "xi1_true" in log:  # with encoders, velocity estimate, delay: the plant's errors (sim/true_error.py)
        out["max_abs_xi1_true_after_settle"] = float(np.max(np.abs(log["xi1_true"][late])))
        out["max_abs_xi3_true_after_settle"] = float(np.max(np.abs(log["xi3_true"][late])))
    if float(log.get("contact_enabled", 0.0)) > 0.5:
        f = np.linalg.norm(log["f_contact"], axis=1)
        started = np.flatnonzero(np.abs(np.diff(log["eta1_ref"])) > 0)
        moving = log["t"] >= (log["t"][started[0]] if started.size else 0.0)
        out.update({
            "peak_contact_force": float(np.max(f)),
            "final_contact_force": float(f[-1]),
            "max_inner_error_xi1_during_motion": float(np.max(np.abs(log["xi1"] - log["xi1_p"])[moving])),
            "max_inner_error_xi3_during_motion": float(np.max(np.abs(log["xi3"] - log["xi3_p"])[moving])),
            "max_inner_error_eta1_during_motion": float(np.max(np.abs(log["eta1"] - log["eta1_p"])[moving])),
            "final_xi1_p": float(log["xi1_p"][-1]),
            "final_xi3_p": float(log["xi3_p"][-1]),
            "max_eta2": float(np.max(log["eta2"])),
        })
        if "xi1_true" in log:
            out["max_inner_error_xi1_true_during_motion"] = float(np.max(np.abs(log["xi1_true"] - log["xi1_p"])[moving]))
            out["max_inner_error_xi3_true_during_motion"] = float(np.max(np.abs(log["xi3_true"] - log["xi3_p"])[moving]))
    return out


def joint_limit_distance(log: dict) -> np.ndarray:
    """Each joint's distance to its nearer URDF limit, per period (rad; negative: beyond it)."""
    return np.minimum(log["q"] - log["q_lower"], log["q_upper"] - log["q"])


def rotational_summary(log: dict, t_settle: float = 0.5) -> dict:
    """The translational numbers (on the wrench's force part) and the rotation error, the contact
    torque and the face's final misalignment with the plate."""
    out = translational_summary({**log, "f_contact": log["f_contact"][:, :3]}, t_settle)
    late = log["t"] >= min(t_settle, log["t"][-1] / 2)
    out["max_rot_error_after_settle_deg"] = float(np.degrees(np.max(log["rot_error"][late])))
    out["initial_rot_error_deg"] = float(np.degrees(log["rot_error"][0]))
    if "redundancy" in log:  # a 7-joint arm's extra output y_n against its reference
        e_n = log["redundancy"] - log["redundancy_ref"]
        out["max_redundancy_error_after_settle"] = float(np.max(np.abs(e_n[late])))
        out["initial_redundancy_error"] = float(e_n[0])
    if "q_lower" in log:  # the closest any joint came to its URDF limit
        out["min_joint_limit_distance_deg"] = float(np.degrees(np.min(joint_limit_distance(log))))
    if float(log.get("contact_enabled", 0.0)) > 0.5:
        out["peak_contact_torque"] = float(np.max(np.linalg.norm(log["f_contact"][:, 3:], axis=1)))
        out["final_contact_torque"] = float(np.linalg.norm(log["f_contact"][-1, 3:]))
        n = log["plate_normal"] / np.linalg.norm(log["plate_normal"])
        # misalignment of the face with the plate at the end: angle between tool z and -normal
        Rz = log["tool_R"][-1][:, 2]
        out["final_face_misalignment_deg"] = float(np.degrees(np.arccos(np.clip(-Rz @ n, -1, 1))))
    return out
