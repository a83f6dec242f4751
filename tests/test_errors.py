"""Clear errors before the motion: a ValueError subclass (PfcgenError) whose message names what
and where, and through the CLI a one-line message with exit code 1 and no traceback."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from pfcgen.runtime.config import ConfigError, validate
from pfcgen.runtime.controller import Controller, ControllerError
from pfcgen.runtime.library import PfcgenError, meta
from pfcgen.runtime.path import Path, PathError
from pfcgen.runtime.robot import WorkspaceError
from pfcgen.runtime.simulate import Simulation


def test_every_error_is_a_value_error():
    for cls in (PfcgenError, PathError, ControllerError, ConfigError, WorkspaceError):
        assert issubclass(cls, ValueError)


@pytest.mark.parametrize("points,closed,message", [
    ([[0, 0, 0.1], [0.05, 0, 0.1]], False, "at least 3"),
    ([[0, 0, 0.1], [0.05, 0, 0.1], [0.05, 0, 0.1], [0.1, 0.02, 0.1]], False, r"points 1 and 2 are repeated"),
    ([[0, 0, 0.1], [0.05, 0, 0.1], [0.1, 0.02, 0.1], [0, 0, 0.1 + 1e-9]], True, r"points 3 and 0 are repeated"),
    ([[0, 0, 0.1], [0.05, np.nan, 0.1], [0.1, 0.02, 0.1]], False, r"point 1 has a non-finite coordinate y"),
    ([[0, 0, 0.1], [0.05, 0, 0.1], [0.1, 0.02, -np.inf]], False, r"point 2 has a non-finite coordinate z"),
    ([[0, 0, 0.1], [0.05, 0, 0.1], [0.1, 0.02, 1e200]], False, r"point 2 has coordinate z = 1e\+200"),
    ([[0, 0, 0.1], [0.1, 0, 0.1], [0, 0, 0.1]], False, r"not regular.*segment [01]"),  # reversal: a cusp
    ([["a", 0, 0], [1, 1, 1], [2, 2, 2]], False, "must be numbers"),
])
def test_bad_paths(points, closed, message):
    with pytest.raises(PathError, match=message):
        Path.from_points(points, closed)


def test_more_segments_than_compiled():
    n = meta()["nseg_max"] + 2
    a = np.linspace(0, 1.5 * np.pi, n)
    with pytest.raises(PathError, match=rf"{n - 1} segments, more than the compiled maximum of {n - 2}"):
        Path.from_points(np.stack([0.1 * np.cos(a), 0.1 * np.sin(a), np.full(n, 0.14)], 1))


def test_controller_rejects_a_path_outside_the_workspace(robot):
    ws = robot.workspace()
    z = ws["centre"][2]
    pts = [[0.0, 0.0, z], [0.05, 0.01, z], [ws["radius"] + 0.02, 0.02, z], [0.05, 0.08, z]]
    with pytest.raises(WorkspaceError, match=r"path point 2 = \[.*\] is outside the workspace"):
        Controller(robot, Path.from_points(pts))
    Controller(robot, Path.from_points(pts), check_workspace=False)  # explicitly skipped


@pytest.mark.parametrize("params,message", [
    ({"a_eta": (42875.0, 3675.0, 10.0)}, r"gains a_eta = \(42875, 3675, 10\) make \(49\) unstable"),
    ({"a_xi": (1.0, -1.0, 1.0)}, r"a_xi.*unstable"),
    ({"a_xi": (1.0, 1.0, np.nan)}, r"a_xi.*unstable"),
    ({"m_d": (0.3, 0.0, 0.3)}, r"impedance parameters m_d = \[0.3, 0.0, 0.3\] must all be positive"),
    ({"k_d": (3000.0, 500.0, -1.0)}, r"k_d.*positive"),
    ({"d_d": (300.0, 0.0, 122.0)}, r"d_d.*positive"),
    ({"Ts": 0.0}, r"sampling time Ts = 0.0"),
    ({"alpha_max": 1.0}, r"alpha_max = 1.0 must be in \(0, 1\)"),
    ({"tau_max": -5.0}, r"tau_max = -5 must be positive"),
    ({"tau_max": np.inf}, r"tau_max = \[inf\] is not finite"),
    ({"d_safe": -1.0}, r"d_safe = -1 must be non-negative"),
    ({"e_ref": (0.0, 0.0, 0.0)}, r"e_ref"),
    ({"mode": "stiff"}, r"mode must be one of"),
    ({"frame": "bishop"}, r"frame must be one of"),
    ({"a_eta": (1.0, 2.0)}, r"a_eta' needs 3 values"),
    ({"gain": 1.0}, r"unknown controller parameter 'gain'"),
])
def test_bad_controller_parameters(robot, complex_path, params, message):
    with pytest.raises(ControllerError, match=message):
        Controller(robot, complex_path, **params)


def test_reset_needs_a_finite_configuration(robot, complex_path):
    ctrl = Controller(robot, complex_path)
    with pytest.raises(ControllerError, match="finite configuration"):
        ctrl.reset([0.6, np.nan, 0.6])


@pytest.mark.parametrize("cfg,message", [
    ({"path": {"points": [[0, 0, 0.1]], "closd": True}}, r"unknown key 'closd' in \[path\]"),
    ({"gainz": {}}, r"unknown section \[gainz\]"),
    ({"reference": {"v_max": "fast"}}, r"\[reference\] v_max = 'fast' must be a positive number"),
    ({"reference": {"v_max": float("nan")}}, r"v_max = nan must be a positive number"),
    ({"gains": {"a_eta": [1, 2]}}, r"a_eta = \[1, 2\] must be a list of 3 finite numbers"),
    ({"plant": {"stiction": 1}}, r"stiction = 1 must be true or false"),
    ({"control": {"frame": "bishop"}}, r'frame = .bishop. must be "parallel-transport" or "frenet"'),
])
def test_bad_config(cfg, message):
    with pytest.raises(ConfigError, match=message):
        validate(cfg)


def test_reference_beyond_the_end_of_an_open_path():
    with pytest.raises(PfcgenError, match=r"\[reference\] end = 5.0 m is outside the open path"):
        Simulation({"reference": {"end": 5.0}}, progress=False)


CLI_CASES = {
    "unknown key": ("[path]\nclosd = true\n", "unknown key 'closd'"),
    "wrong type": ("[simulation]\nduration = \"long\"\n", "duration = 'long' must be a positive number"),
    "nan in config": ("[reference]\nv_max = nan\n", "v_max = nan"),
    "not toml": ("[path\n", "not valid TOML"),
    "nan point": ("[path]\npoints = [[0.0, 0.0, 0.1], [0.05, nan, 0.1], [0.1, 0.02, 0.1]]\n",
                  "must be a list of [x, y, z] points"),
    "repeated point": ("[path]\npoints = [[0.0, 0.0, 0.1], [0.05, 0.0, 0.1], [0.05, 0.0, 0.1], [0.1, 0.02, 0.1]]\n",
                       "points 1 and 2 are repeated"),
    "outside": ("[path]\npoints = [[0.0, 0.0, 0.14], [0.1, 0.0, 0.14], [0.3, 0.05, 0.14]]\n[reference]\nend = 0.2\n",
                "path point 2 = [0.3, 0.05, 0.14] is outside the workspace"),
    "unstable": ("[gains]\na_eta = [42875.0, 3675.0, 10.0]\n", "make (49) unstable"),
    "beyond end": ("[reference]\nend = 5.0\n", "end = 5.0 m is outside the open path"),
}


@pytest.mark.parametrize("case", sorted(CLI_CASES))
def test_cli_one_line_error_and_exit_1(tmp_path, case):
    text, message = CLI_CASES[case]
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    r = subprocess.run([sys.executable, "-m", "pfcgen.runtime.cli", "simulate", "free-space", "--config", str(cfg),
                        "--quiet"], capture_output=True, text=True)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pfcgen: error: ") and message in lines[0], r.stderr
