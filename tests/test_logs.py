"""Run logs in the robotics tools' formats: `pfcgen simulate --out run.npz --out run.mcap --out
run.parquet` writes one run three times; the MCAP is read back by rosbags (its own MCAP reader,
message-definition parser and CDR deserialiser, independent of mcap-ros2-support's writer) and
the Parquet table by pandas, and every channel and column is compared with the .npz. The numbers
are the same float64s serialised, so the comparisons are exact, except where a channel holds a
rotation as a quaternion (compared as rotation matrices to rounding) and the projection, which is
checked against the path evaluated at theta* (to the Newton tolerance of (9))."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation

from pfcgen.runtime.library import load
from pfcgen.runtime.robot import load_robot
from pfcgen.runtime.sim import config as cfgmod
from pfcgen.runtime.sim.simulation import Simulation
from pfcgen.runtime.tools import cli, log_keys, log_mcap

# (robot, experiment, config): the DELTA in contact with the workpiece, its drive forces limited so
# that status bits are set (TAU_SATURATED); the UR5 with its tool rotation
RUNS = [("delta", "compliance", "[control]\ntau_max = 60.0\n"), ("ur5", "free-space", ""),
        # encoders, a filtered velocity and one period of delay: the measured joints and the true errors
        ("delta", "free-space", "[sensor]\nencoder_resolution = 1e-5\nvelocity = \"filtered\"\n"
                                "velocity_cutoff = 200.0\n[loop]\ndelay = 1\n")]
DURATION = 0.3  # s: 300 periods


@pytest.fixture(scope="module", params=RUNS, ids=lambda r: f"{r[0]}-{r[1]}")
def run(request, tmp_path_factory):
    robot, experiment, extra = request.param
    d = tmp_path_factory.mktemp(f"{robot}_{experiment}")
    cfg = d / "run.toml"
    cfg.write_text(f"[simulation]\nduration = {DURATION}\n{extra}")
    files = {ext: d / f"run.{ext}" for ext in ("npz", "mcap", "parquet")}
    args = ["simulate", experiment, "--robot", robot, "--config", str(cfg), "--quiet"]
    assert cli.main([*args, *[a for f in files.values() for a in ("--out", str(f))]]) == 0
    log = dict(np.load(files["npz"]))
    path = Simulation(cfgmod.load(cfg), experiment, progress=False, robot=robot).path
    return {"robot": robot, "experiment": experiment, "files": files, "log": log, "path": path, "config": extra}


def read_mcap(path: Path) -> dict:
    """topic -> (message type, [(log time, message)]) with rosbags."""
    out = {}
    with AnyReader([path]) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, (conn.msgtype, []))[1].append((t, reader.deserialize(raw, conn.msgtype)))
    return out


@pytest.fixture(scope="module")
def mcap(run):
    return read_mcap(run["files"]["mcap"])


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def xyz(v) -> list[float]:
    return [v.x, v.y, v.z]


def quat_matrix(q) -> np.ndarray:
    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()


def test_every_channel_has_one_message_per_period_at_the_simulated_time(run, mcap):
    log, n = run["log"], len(run["log"]["t"])
    expected = {"/joint_states", "/wrench/measured", "/wrench/contact", "/tool/pose", "/path/projection", "/tf",
                "/diagnostics", "/pfc/tangential", "/pfc/transversal", "/pfc/input", "/pfc/projected_force",
                "/pfc/frame", "/pfc/force", *(["/pfc/rotational"] if "zeta" in log else []),
                *(["/joint_states/measured", "/pfc/true_error"] if "q_meas" in log else [])}
    assert set(mcap) == expected | {"/path/taught"}
    ns = np.round(log["t"] * 1e9).astype(np.int64)
    for topic in expected:
        times = np.array([t for t, _ in mcap[topic][1]])
        assert len(times) == n and np.array_equal(times, ns), topic
        msgs = [m for _, m in mcap[topic][1]]
        heads = [m.transforms[0].header for m in msgs] if topic == "/tf" else [m.header for m in msgs if hasattr(m, "header")]
        assert all(stamp_ns(h) == t for h, t in zip(heads, ns)), topic


def test_every_per_period_log_key_is_in_a_channel(run):
    """No key of the .npz with one row per period is left out (eta1_d is eta1_ref under its other name)."""
    log = run["log"]
    in_arrays = {k for keys in log_mcap.ARRAYS.values() for k in keys}
    covered = {"t", "q", "dq", "tau", "f_meas", "f_contact", "y", "status", "e_par", "e_perp", "e_perp2",
               *log_keys.DRIVE_KEYS} | in_arrays
    assert set(log_keys.per_step_keys(log)) - covered == {"eta1_d"}
    assert np.array_equal(log["eta1_d"], log["eta1_ref"])


def test_joint_states_and_wrenches_equal_the_npz(run, mcap):
    log, f_size = run["log"], load(run["robot"]).f_size
    js = [m for _, m in mcap["/joint_states"][1]]
    assert all(list(m.name) == [j["name"] for j in load(run["robot"]).meta["joints"]] for m in js)
    for field, key in (("position", "q"), ("velocity", "dq"), ("effort", "tau")):
        assert np.array_equal(np.array([getattr(m, field) for m in js]), log[key]), key
    for topic, key, frame in (("/wrench/measured", "f_meas", "tool"), ("/wrench/contact", "f_contact", "tool_origin")):
        ws = [m for _, m in mcap[topic][1]]
        got = np.array([xyz(m.wrench.force) + xyz(m.wrench.torque) for m in ws])
        assert np.array_equal(got[:, :f_size], log[key]) and not got[:, f_size:].any(), key
        assert all(m.header.frame_id == frame for m in ws)
    if run["experiment"] == "compliance":  # the comparison saw forces, not only zeros
        assert np.abs(log["f_contact"]).max() > 1.0
    if "q_meas" in log:  # what the step read and what the plant got, beside the plant's q, dq
        js = [m for _, m in mcap["/joint_states/measured"][1]]
        for field, key in (("position", "q_meas"), ("velocity", "dq_meas"), ("effort", "tau_applied")):
            assert np.array_equal(np.array([getattr(m, field) for m in js]), log[key]), key
        assert not np.array_equal(log["q_meas"], log["q"]) and not np.array_equal(log["tau_applied"], log["tau"])


def test_tool_pose_and_tf_equal_the_npz_and_the_kinematics(run, mcap):
    log, robot = run["log"], run["robot"]
    poses = [m.pose for _, m in mcap["/tool/pose"][1]]
    assert np.array_equal(np.array([xyz(p.position) for p in poses]), log["y"])
    R = np.array([quat_matrix(p.orientation) for p in poses])
    if load(robot).family == "delta":  # no tool rotation: the identity
        assert all([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w] == [0, 0, 0, 1] for p in poses)
    else:
        arm = load_robot(robot)
        assert np.allclose(R, [arm.pose(q)[1] for q in log["q"]], rtol=0, atol=1e-12)
    tfs = [m.transforms for _, m in mcap["/tf"][1]]
    assert all([t.child_frame_id for t in ts] == ["path", "tool", "tool_origin"] for ts in tfs)
    assert all(t.header.frame_id == "world" for ts in tfs for t in ts)
    assert np.array_equal(np.array([xyz(ts[1].transform.translation) for ts in tfs]), log["y"])
    assert np.allclose([quat_matrix(ts[1].transform.rotation) for ts in tfs], R, rtol=0, atol=1e-15)
    frame = np.array([quat_matrix(ts[0].transform.rotation) for ts in tfs])
    for i, key in enumerate(("e_par", "e_perp", "e_perp2")):  # the path frame's axes (8)
        assert np.allclose(frame[:, :, i], log[key], rtol=0, atol=1e-12), key


def test_projection_is_the_path_at_theta_star(run, mcap):
    log, path = run["log"], run["path"]
    proj = [m.pose for _, m in mcap["/path/projection"][1]]
    sigma = np.array([xyz(p.position) for p in proj])
    assert np.allclose(sigma, path.evaluate(log["theta"]), rtol=0, atol=1e-9)
    tf_path = np.array([xyz(m.transforms[0].transform.translation) for _, m in mcap["/tf"][1]])
    assert np.array_equal(tf_path, sigma)
    if path.has_orientation:
        R = np.array([quat_matrix(p.orientation) for p in proj])
        assert np.allclose(R, [path.orientation(th) for th in log["theta"]], rtol=0, atol=1e-9)


def test_taught_path_equals_the_npz(run, mcap):
    log = run["log"]
    (t, msg), = mcap["/path/taught"][1]
    assert t == 0 and msg.header.frame_id == "world"
    assert np.array_equal(np.array([xyz(p.pose.position) for p in msg.poses]), log["path_samples"])
    if "path_rotations" in log:
        assert np.allclose([quat_matrix(p.pose.orientation) for p in msg.poses], log["path_rotations"], atol=1e-15)


def test_diagnostics_name_every_status_bit(run, mcap):
    log, lib = run["log"], load(run["robot"])
    bits = {n: b["bit"] for n, b in lib.meta["status_bits"].items()}
    for word, (_, msg) in zip(log["status"], mcap["/diagnostics"][1]):
        (st,) = msg.status
        values = {kv.key: kv.value for kv in st.values}
        assert int(values.pop("status")) == word
        assert values == {n: str(int(word) >> b & 1) for n, b in bits.items()}
        assert st.level == (2 if word & lib.fault_mask else 1 if word else 0)
    if "tau_max" in run["config"]:  # bits were set, so the values were compared with ones too
        assert log["status"].any()


def test_a_fault_word_is_an_error_naming_its_bits():
    bits, fault_mask = log_mcap.status_levels("delta")
    word = 1 << bits["SINGULAR"] | 1 << bits["TAU_SATURATED"]
    (st,) = log_mcap._diagnostic(5, word, bits, fault_mask, "delta")["status"]
    assert st["level"] == log_mcap.ERROR and st["message"] == "SINGULAR, TAU_SATURATED"
    word = 1 << bits["PATH_END"]
    (st,) = log_mcap._diagnostic(5, word, bits, fault_mask, "delta")["status"]
    assert st["level"] == log_mcap.WARN and st["message"] == "PATH_END"


def test_arrays_equal_the_npz_with_their_labels(run, mcap):
    log = run["log"]
    for topic, keys in log_mcap.ARRAYS.items():
        keys = [k for k in keys if k in log]
        if not keys:
            continue
        msgs = [m for _, m in mcap[topic][1]]
        want = np.column_stack([log[k].reshape(len(log["t"]), -1) for k in keys])
        assert np.array_equal(np.array([m.data for m in msgs]), want), topic
        (dim,) = msgs[0].layout.dim
        assert dim.label.split(",") == [lab for k in keys for lab in log_keys.labels(log, k)] and dim.size == want.shape[1]


def test_mcap_metadata_holds_the_rest_of_the_log(run):
    with open(run["files"]["mcap"], "rb") as f:
        (meta,) = [m for m in make_reader(f).iter_metadata() if m.name == "pfcgen"]
    m, log = meta.metadata, run["log"]
    assert (m["robot"], m["experiment"], m["stopped"]) == (run["robot"], run["experiment"], "")
    rest = json.loads(m["log"])
    assert np.array_equal(rest["path_points"], log["path_points"])
    assert json.loads(m["units"])["tau"] == load(run["robot"]).meta["robot"]["units"]["tau"]


def test_parquet_equals_the_npz(run):
    log = run["log"]
    df = pd.read_parquet(run["files"]["parquet"])
    keys = log_keys.per_step_keys(log)
    assert list(df.columns) == [lab for k in keys for lab in log_keys.labels(log, k)]
    assert len(df) == len(log["t"])
    for k in keys:
        cols = log_keys.labels(log, k)
        assert np.array_equal(df[cols].to_numpy().reshape(log[k].shape), log[k]), k
    assert df["status"].dtype == np.int64
    meta = df.attrs["pfcgen"]
    assert meta["robot"] == run["robot"] and meta["units"]["t"] == "s"
    assert np.array_equal(meta["log"]["path_samples"], log["path_samples"])


DOCS = Path(__file__).resolve().parents[1] / "docs"


def resolve(msg, fields: list[str]):
    """msg.a.b[i]... of a rosbags message; fields like "data[1]" index."""
    for f in fields:
        name, _, idx = f.partition("[")
        msg = getattr(msg, name)
        if idx:
            msg = msg[int(idx.rstrip("]"))]
    return msg


def test_foxglove_layout_plots_channels_that_exist(run, mcap):
    """Every message path of the shipped layout resolves in the run's MCAP; where a path's label
    names a log entry (q_0, xi1, ...), the plotted values are that entry of the .npz."""
    layout = json.loads((DOCS / "logs" / "foxglove_layout.json").read_text())
    cols = log_keys.columns(run["log"])
    paths = [p for cfg in layout["configById"].values() for p in cfg.get("paths", [])]
    assert len(paths) >= 10
    for p in paths:
        topic, *fields = p["value"].split(".")
        assert topic in mcap, p["value"]
        values = [resolve(m, fields) for _, m in mcap[topic][1]]
        if p.get("label") in cols:
            assert np.array_equal(np.array(values, dtype=float), cols[p["label"]]), p["value"]
    topics = {t for cfg in layout["configById"].values() for t in cfg.get("topics", {})}
    assert topics <= set(mcap)


def test_plotjuggler_layout_plots_channels_that_exist(run, mcap):
    import xml.etree.ElementTree as ET

    root = ET.parse(DOCS / "logs" / "plotjuggler_layout.xml").getroot()
    names = []
    for c in root.iter("curve"):
        names += [c.get("curve_x"), c.get("curve_y")] if c.get("curve_x") else [c.get("name")]
    assert len(names) >= 10
    for name in names:
        topic = max((t for t in mcap if name.startswith(t + "/")), key=len, default=None)
        assert topic, name
        value = resolve(mcap[topic][1][-1][1], name[len(topic) + 1:].split("/"))
        assert np.isscalar(value), name


def test_docs_list_every_channel_frame_and_array_entry():
    text = (DOCS / "logs.md").read_text()
    topics = ["/joint_states", "/joint_states/measured", "/wrench/measured", "/wrench/contact", "/tool/pose", "/path/projection",
              "/path/taught", "/tf", "/diagnostics", *log_mcap.ARRAYS]
    for word in [*topics, *log_mcap.TYPES, "world", "tool_origin", *[k for ks in log_mcap.ARRAYS.values() for k in ks]]:
        assert f"`{word}`" in text, word
    for name, b in load("delta").meta["status_bits"].items():
        assert f"| {b['bit']} | `{name}` | {'yes' if b['fault'] else 'no'} |" in text, name


def test_docs_python_examples_run(run, tmp_path, monkeypatch, capsys):
    """The page's Python blocks, in a folder whose out/ holds this run's files."""
    (tmp_path / "out").mkdir()
    for ext in ("mcap", "parquet"):
        (tmp_path / "out" / f"run.{ext}").symlink_to(run["files"][ext])
    monkeypatch.chdir(tmp_path)
    blocks = (DOCS / "logs.md").read_text().split("```python\n")[1:]
    assert len(blocks) == 2
    for block in blocks:
        exec(compile(block.split("```", 1)[0], "docs/logs.md", "exec"), {})
    out = capsys.readouterr().out
    assert "xi1" in out and "'xi3'" in out


def test_without_the_logs_extra_the_error_is_one_line_naming_it(monkeypatch, tmp_path):
    import sys

    from pfcgen.runtime.errors import PfcgenError

    monkeypatch.setitem(sys.modules, "mcap_ros2.writer", None)  # import fails as if not installed
    with pytest.raises(PfcgenError, match=r"pip install 'pfcgen\[logs\]'"):
        log_mcap.write({"t": np.zeros(1)}, tmp_path / "run.mcap", "delta", "free-space")
    assert not (tmp_path / "run.mcap").exists()
