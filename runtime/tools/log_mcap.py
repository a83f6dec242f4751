"""A run's log as ROS 2 messages in MCAP (`pfcgen simulate ... --out run.mcap`), for Foxglove,
PlotJuggler and `ros2 bag`. The channels (docs/logs.md lists their fields, units and frames):

    /joint_states           sensor_msgs/msg/JointState            q, dq, tau
    /joint_states/measured  sensor_msgs/msg/JointState            q_meas, dq_meas, tau_applied (with encoders
                                                                  and drives: what the step read, what the
                                                                  plant got)
    /wrench/measured        geometry_msgs/msg/WrenchStamped       f_meas (frame "tool")
    /wrench/contact         geometry_msgs/msg/WrenchStamped       f_contact (frame "tool_origin")
    /tool/pose              geometry_msgs/msg/PoseStamped         y and the tool's rotation R_e(q)
    /path/projection        geometry_msgs/msg/PoseStamped         sigma(theta*) and sigma_R(theta*)
    /path/taught            nav_msgs/msg/Path                     the taught path's samples (once, at t = 0)
    /tf                     tf2_msgs/msg/TFMessage                world -> path, tool, tool_origin
    /diagnostics            diagnostic_msgs/msg/DiagnosticArray   the status word, one value per bit
    /pfc/<group>            std_msgs/msg/Float64MultiArray        the other per-period keys (ARRAYS)

Every message of period k is stamped (header and log time) with the simulated time t_k. The
DELTA has no tool rotation: its poses carry the identity. The projection is the controller's own:
sigma(theta*) = y - xi1 e_perp - xi3 e_perp2 (17), (18) (its tangential offset is zero at the
optimum (9)), and for an arm sigma_R(theta*) = R_e R_de^T with R_de the rotation of the
quaternion (cos(rot_error / 2), zeta / 2) of (21'); so it follows the path the controller
followed, path changes included. The message definitions are those of ROS 2 Humble (rosbags'
type store); the serialisation is mcap-ros2-support's.
"""
from __future__ import annotations

import json

import numpy as np

from ..errors import PfcgenError
from ..library import load
from . import log_keys

WORLD, TOOL, TOOL_ORIGIN, PATH = "world", "tool", "tool_origin", "path"
# Float64MultiArray channels: topic -> the log keys in its data (those the robot has), in order;
# its layout's one dimension is labelled with the entries, comma separated (log_keys.labels)
ARRAYS = {
    "/pfc/tangential": ("theta", "eta1", "eta2", "eta1_ref", "eta1_p"),
    "/pfc/transversal": ("xi1", "xi2", "xi3", "xi4", "xi1_p", "xi3_p", "alpha"),
    "/pfc/rotational": ("zeta", "dzeta", "zeta_p", "rot_error"),
    "/pfc/input": ("v", "v_r"),
    "/pfc/projected_force": ("f_proj", "f_proj_r"),
    "/pfc/frame": ("e_par", "e_perp", "e_perp2", "de_perp"),
    "/pfc/force": ("f_n", "f_n_ref", "xi_f", "xi_o"),
    "/pfc/true_error": log_keys.TRUE_ERROR_KEYS,  # with encoders, drives or the delay compensation
}
TYPES = ("sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/PoseStamped",
         "nav_msgs/msg/Path", "tf2_msgs/msg/TFMessage", "diagnostic_msgs/msg/DiagnosticArray",
         "std_msgs/msg/Float64MultiArray")
OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels: no bit, informational bits, a fault bit


def _quat(R) -> np.ndarray:
    """Unit quaternions [x, y, z, w] of rotation matrices (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()


def tool_poses(log: dict, robot: str) -> tuple[np.ndarray, np.ndarray]:
    """Tool position y (the log's) and orientation [x, y, z, w] per period: R_e(q) of the
    forward kinematics for an arm, the identity for the DELTA (no tool rotation)."""
    y = np.asarray(log["y"])
    if load(robot).family == "delta":
        return y, np.tile([0.0, 0.0, 0.0, 1.0], (len(y), 1))
    from ..robot import load_robot

    arm = load_robot(robot)
    return y, _quat(np.array([arm.pose(q)[1] for q in log["q"]]))


def projections(log: dict, tool_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sigma(theta*) from the log's y, xi1, xi3, e_perp, e_perp2 ((17), (18)), and sigma_R(theta*)
    = R_e R_de^T with R_de = quat(cos(rot_error / 2), zeta / 2) (21') for an arm; identity else."""
    sigma = log["y"] - log["xi1"][:, None] * log["e_perp"] - log["xi3"][:, None] * log["e_perp2"]
    if "zeta" not in log:
        return sigma, tool_quat
    from scipy.spatial.transform import Rotation

    R_de = Rotation.from_quat(np.column_stack([log["zeta"] / 2, np.cos(log["rot_error"] / 2)]))
    return sigma, (Rotation.from_quat(tool_quat) * R_de.inv()).as_quat()


def path_frames(log: dict) -> np.ndarray:
    """Orientation [x, y, z, w] of the path frame [e_par, e_perp, e_perp2] (columns; (8): e_perp2 =
    e_par x e_perp) per period."""
    return _quat(np.stack([log["e_par"], log["e_perp"], log["e_perp2"]], axis=2))


def _stamp(ns: int) -> dict:
    return {"sec": int(ns // 1_000_000_000), "nanosec": int(ns % 1_000_000_000)}


def _header(ns: int, frame: str) -> dict:
    return {"stamp": _stamp(ns), "frame_id": frame}


def _pose(p, q) -> dict:
    return {"position": dict(zip("xyz", map(float, p))), "orientation": dict(zip("xyzw", map(float, q)))}


def _transform(ns: int, child: str, p, q) -> dict:
    return {"header": _header(ns, WORLD), "child_frame_id": child,
            "transform": {"translation": dict(zip("xyz", map(float, p))), "rotation": dict(zip("xyzw", map(float, q)))}}


def _wrench(ns: int, frame: str, f) -> dict:
    f = np.concatenate([f, np.zeros(6 - len(f))])  # the DELTA's sensor measures a force only
    return {"header": _header(ns, frame), "wrench": {"force": dict(zip("xyz", map(float, f[:3]))),
                                                     "torque": dict(zip("xyz", map(float, f[3:])))}}


def status_levels(robot: str) -> tuple[dict[str, int], int]:
    """(bit name -> bit, the fault mask) of the robot's status word."""
    lib = load(robot)
    return {n: b["bit"] for n, b in lib.meta["status_bits"].items()}, lib.fault_mask


def _diagnostic(ns: int, word: int, bits: dict, fault_mask: int, robot: str) -> dict:
    names = [n for n, b in bits.items() if word >> b & 1]
    level = ERROR if word & fault_mask else (WARN if word else OK)
    values = [{"key": "status", "value": str(word)}] + [{"key": n, "value": str(word >> b & 1)} for n, b in bits.items()]
    return {"header": _header(ns, ""), "status": [{
        "level": level, "name": "pfc_step", "message": ", ".join(names) or "OK",
        "hardware_id": robot, "values": values}]}


def array_channels(log: dict) -> dict[str, tuple[list[str], np.ndarray]]:
    """topic -> (its entries' labels, data (n, entries)) of the Float64MultiArray channels."""
    out = {}
    for topic, keys in ARRAYS.items():
        keys = [k for k in keys if k in log]
        if keys:
            cols = log_keys.columns(log, keys)
            out[topic] = (list(cols), np.column_stack(list(cols.values())).astype(float))
    return out


def _array(label: str, row) -> dict:
    return {"layout": {"dim": [{"label": label, "size": len(row), "stride": len(row)}], "data_offset": 0},
            "data": [float(x) for x in row]}


def _taught_path(log: dict, quats) -> dict:
    pts = np.asarray(log["path_samples"])
    Q = np.tile([0.0, 0.0, 0.0, 1.0], (len(pts), 1)) if quats is None else quats
    return {"header": _header(0, WORLD), "poses": [{"header": _header(0, WORLD), "pose": _pose(p, q)}
                                                   for p, q in zip(pts, Q)]}


def joint_names(robot: str) -> list[str]:
    return [j["name"] for j in load(robot).meta["joints"]]


def libraries():
    """(mcap-ros2-support's Writer, {message type: its ROS 2 Humble definition, dependencies
    included}); a PfcgenError naming the extra where they are not installed."""
    try:
        from mcap_ros2.writer import Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise PfcgenError(f"writing MCAP needs the logs extra (pip install 'pfcgen[logs]'): {exc}") from None
    store = get_typestore(Stores.ROS2_HUMBLE)
    return Writer, {t: store.generate_msgdef(t, ros_version=2)[0] for t in TYPES}


def derived(log: dict, robot: str) -> dict:
    """What the channels need beyond the log's own arrays: stamps (ns), the tool's and the
    projection's poses, the path frame, the array channels, the status bits, the joint names."""
    y, R_tool = tool_poses(log, robot)
    sigma, R_path = projections(log, R_tool)
    bits, fault_mask = status_levels(robot)
    return {"stamps": np.round(np.asarray(log["t"]) * 1e9).astype(np.int64), "y": y, "R_tool": R_tool,
            "sigma": sigma, "R_path": R_path, "frames": path_frames(log), "arrays": array_channels(log),
            "bits": bits, "fault_mask": fault_mask, "names": joint_names(robot), "robot": robot,
            "taught": _quat(log["path_rotations"]) if "path_rotations" in log else None}


def write(log: dict, out, robot: str, experiment: str) -> None:
    """Write the log (sim/simulation.py's, one row per period) into the MCAP file `out`."""
    Writer, msgdefs = libraries()  # before the file is opened: no empty file where they are missing
    d = derived(log, robot)
    with open(out, "wb") as stream:
        writer = Writer(stream)
        schemas = {t: writer.register_msgdef(t, text) for t, text in msgdefs.items()}
        _write_messages(writer, schemas, log, d)
        meta = log_keys.metadata(log, robot, experiment)
        meta["arrays"] = json.dumps({t: lab for t, (lab, _) in d["arrays"].items()})
        meta["joint_names"] = json.dumps(d["names"])
        writer.add_metadata("pfcgen", meta)
        writer.finish()


def _write_messages(writer, S: dict, log: dict, d: dict) -> None:
    writer.write_message("/path/taught", S["nav_msgs/msg/Path"], _taught_path(log, d["taught"]), 0, 0)
    y, R_tool, sigma, R_path = d["y"], d["R_tool"], d["sigma"], d["R_path"]
    for k, ns in enumerate(map(int, d["stamps"])):
        def put(topic, typ, msg):
            writer.write_message(topic, S[typ], msg, ns, ns, k)

        put("/joint_states", "sensor_msgs/msg/JointState", {
            "header": _header(ns, ""), "name": d["names"], "position": [float(x) for x in log["q"][k]],
            "velocity": [float(x) for x in log["dq"][k]], "effort": [float(x) for x in log["tau"][k]]})
        if "q_meas" in log:
            put("/joint_states/measured", "sensor_msgs/msg/JointState", {
                "header": _header(ns, ""), "name": d["names"], "position": [float(x) for x in log["q_meas"][k]],
                "velocity": [float(x) for x in log["dq_meas"][k]],
                "effort": [float(x) for x in log["tau_applied"][k]]})
        put("/wrench/measured", "geometry_msgs/msg/WrenchStamped", _wrench(ns, TOOL, log["f_meas"][k]))
        put("/wrench/contact", "geometry_msgs/msg/WrenchStamped", _wrench(ns, TOOL_ORIGIN, log["f_contact"][k]))
        put("/tool/pose", "geometry_msgs/msg/PoseStamped", {"header": _header(ns, WORLD), "pose": _pose(y[k], R_tool[k])})
        put("/path/projection", "geometry_msgs/msg/PoseStamped",
            {"header": _header(ns, WORLD), "pose": _pose(sigma[k], R_path[k])})
        put("/tf", "tf2_msgs/msg/TFMessage", {"transforms": [
            _transform(ns, PATH, sigma[k], d["frames"][k]), _transform(ns, TOOL, y[k], R_tool[k]),
            _transform(ns, TOOL_ORIGIN, y[k], (0.0, 0.0, 0.0, 1.0))]})
        put("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray",
            _diagnostic(ns, int(log["status"][k]), d["bits"], d["fault_mask"], d["robot"]))
        for topic, (labels, data) in d["arrays"].items():
            put(topic, "std_msgs/msg/Float64MultiArray", _array(",".join(labels), data[k]))
