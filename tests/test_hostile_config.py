"""Hostile TOML configs (property-based, hypothesis): every schema key of runtime/sim/config.py
given a wrong type, shape or a non-finite number, unknown keys in every section and in the path
changes' tables, unreadable files. `pfcgen simulate` (in this process) must answer with one
line `pfcgen: error: ...` naming the key, exit code 1, no traceback and no output file.
Examples per test: the hypothesis profile (tests/conftest.py: `make test` moderate, `make fuzz` large)."""
from __future__ import annotations

import contextlib
import io
import json
import math

import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from pfcgen.runtime.sim.config import SCHEMA
from pfcgen.runtime.tools import cli

TOML_INT = st.integers(-2 ** 63, 2 ** 63 - 1)
SCALARS = st.one_of(st.floats(), st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, -1.0]),
                    TOML_INT, st.booleans(), st.text(max_size=6))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=5),
    st.dictionaries(st.text("abcxyz_", min_size=1, max_size=4), inner, max_size=3)), max_leaves=12)
NAME = st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=8)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")  # a TOML basic string (DEL escaped)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k, ensure_ascii=False)} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml(cfg: dict) -> str:
    return "\n".join(f"[{json.dumps(sec)}]\n" + "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in body.items())
                     for sec, body in cfg.items())


def simulate(tmp_path, text: str, experiment="free-space"):
    """`pfcgen simulate EXPERIMENT --config` on `text`: (exit code, stderr); asserts no output file."""
    cfg, out = tmp_path / "cfg.toml", tmp_path / "out" / "log.npz"
    cfg.write_text(text)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = cli.main(["simulate", experiment, "--config", str(cfg), "--out", str(out), "--quiet"])
    assert not out.exists()
    return rc, err.getvalue()


def one_line_error(rc, err, *names):
    assert rc == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pfcgen: error: ") and "Traceback" not in err, err
    for n in names:
        assert n in lines[0], (n, lines[0])


KEYS = [(sec, key) for sec, body in SCHEMA.items() for key in body if key != "changes"]
SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                           HealthCheck.filter_too_much])


@SETTINGS
@given(st.sampled_from(KEYS), VALUES)
def test_every_key_with_a_wrong_value_is_named(tmp_path, where, value):
    sec, key = where
    assume(not SCHEMA[sec][key](value))
    one_line_error(*simulate(tmp_path, toml({sec: {key: value}})), f"[{sec}]", key)


@SETTINGS
@given(st.sampled_from(list(SCHEMA)), NAME, VALUES)
def test_unknown_key_in_a_section_is_named(tmp_path, sec, key, value):
    assume(key not in SCHEMA[sec])
    one_line_error(*simulate(tmp_path, toml({sec: {key: value}})), f"unknown key {key!r} in [{sec}]")


@SETTINGS
@given(NAME, st.dictionaries(NAME, VALUES, max_size=2))
def test_unknown_section_is_named(tmp_path, sec, body):
    assume(sec not in SCHEMA)
    one_line_error(*simulate(tmp_path, toml({sec: body})), f"unknown section [{sec}]")


@SETTINGS
@given(st.sampled_from(list(SCHEMA)), VALUES.filter(lambda v: not isinstance(v, dict)))
def test_section_that_is_not_a_table(tmp_path, sec, value):
    one_line_error(*simulate(tmp_path, f"{json.dumps(sec)} = {toml_value(value)}\n"), f"[{sec}] must be a table")


GOOD_CHANGE = {"at": 0.1, "points": [[0.0, 0.0, 0.14], [0.01, 0.0, 0.14]], "mode": "extend"}


@SETTINGS
@given(st.one_of(NAME.filter(lambda k: k not in ("at", "closed", "mode", "orientations", "points", "policy"))
                 .map(lambda k: ("unknown", k)),
                 st.sampled_from(["at", "points", "closed", "mode", "policy", "orientations"]).map(lambda k: ("bad", k))),
       VALUES)
def test_path_change_tables_name_the_bad_key(tmp_path, case, value):
    """[[path.changes]]: the third depth of the schema."""
    kind, key = case
    change = {**GOOD_CHANGE, key: value}
    if kind == "bad" and key == "mode":
        assume(value not in ("swap", "extend"))
    if kind == "bad" and key == "policy":
        assume(value not in ("keep", "reset"))
    if kind == "bad" and key in ("at", "points", "closed", "orientations"):
        assume(not SCHEMA["path"]["changes"]([{**GOOD_CHANGE, key: value}]) or key == "orientations")
    text = "[[path.changes]]\n" + "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in change.items())
    rc, err = simulate(tmp_path, text)
    one_line_error(rc, err, "changes", key)


def test_a_file_that_is_not_utf8_or_a_folder(tmp_path):
    (tmp_path / "cfg.toml").write_bytes(b"\xff\xfe[path]\n")
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = cli.main(["simulate", "free-space", "--config", str(tmp_path / "cfg.toml"), "--quiet"])
    one_line_error(rc, err.getvalue(), "not UTF-8")
    with contextlib.redirect_stderr(err := io.StringIO()):
        rc = cli.main(["simulate", "free-space", "--config", str(tmp_path), "--quiet"])
    one_line_error(rc, err.getvalue(), "cannot be read: Is a directory")


@pytest.mark.parametrize("body", ["duration = 1e12", "Ts = 1e-300", "duration = 1e300"])
def test_a_run_too_long_to_log_is_refused_before_it_allocates(tmp_path, body):
    one_line_error(*simulate(tmp_path, f"[simulation]\n{body}\n"), "[simulation] duration / Ts", "steps")


def test_usage_error_exit_code_is_2(tmp_path):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as info:
        cli.main(["simulate", "free-space", "--no-such-option"])
    assert info.value.code == 2 and "Traceback" not in err.getvalue()


# -- sweep studies (runtime/tools/sweep.py load_study) ------------------------------------------

STUDIES = ["study_notch_displacement.toml", "study_free_space_monte_carlo.toml"]


def _study_doc(name):
    import tomllib

    from pfcgen.runtime import CONFIGS

    return tomllib.loads((CONFIGS / name).read_text())


def _toml_study(doc: dict) -> str:
    """Top-level keys first ([study] and [[axis]] inline), then the [base.<section>] tables."""
    out = [f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in doc.items() if k != "base"]
    for sub, body in doc.get("base", {}).items():
        out.append(f"[base.{json.dumps(sub)}]\n" + "".join(f"{json.dumps(k)} = {toml_value(v)}\n"
                                                          for k, v in body.items()))
    return "".join(out)


def _sweep_cli(path, out) -> tuple[int, str]:
    """`pfcgen sweep` on `path` against an address where no scheduler listens: (exit code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = cli.main(["sweep", str(path), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9",
                       "--timeout", "0.1", "--quiet"])
    return rc, err.getvalue()


@pytest.mark.parametrize("name", STUDIES)
def test_shipped_study_loads_and_stops_at_the_scheduler(tmp_path, name):
    """The unmodified study gets past its check: the one line is the scheduler's, nothing written."""
    path = tmp_path / "study.toml"
    path.write_text(_toml_study(_study_doc(name)))
    rc, err = _sweep_cli(path, tmp_path / "sweep-out")
    one_line_error(rc, err, "cannot reach the Dask scheduler")
    assert not (tmp_path / "sweep-out").exists()


@SETTINGS
@given(st.sampled_from(STUDIES), st.data())
def test_study_with_a_hostile_entry_is_refused_in_one_line_or_loads(tmp_path, name, data):
    """One entry of a shipped study (in [study], an [[axis]] or [base.<section>]) replaced by a
    hostile value, or an unknown key added there or at the top, run by `pfcgen sweep`: exit code 1
    with one line, an unknown key named, and no output folder. A study that loads gets as far as
    the scheduler (an address where none listens), which is refused in one line before anything
    is written; any other exception escapes cli.main and fails the test."""
    doc = _study_doc(name)
    tables = [("study", doc["study"])] + [(f"axis {i + 1}", a) for i, a in enumerate(doc["axis"])] + \
             [(f"base.{k}", v) for k, v in doc.get("base", {}).items()] + [("top", doc)]
    where, table = data.draw(st.sampled_from(tables))
    unknown = data.draw(st.booleans())
    if unknown or where == "top":
        key = data.draw(NAME.filter(lambda k: k not in table and k not in ("study", "base", "axis")))
    else:
        key = data.draw(st.sampled_from(sorted(table)))
    table[key] = data.draw(VALUES)
    path, out = tmp_path / "study.toml", tmp_path / "sweep-out"
    path.write_text(_toml_study(doc))
    rc, err = _sweep_cli(path, out)
    loaded = "cannot reach the Dask scheduler" in err
    event("loaded, refused at the scheduler" if loaded else "refused by the study check")
    one_line_error(rc, err, *([] if loaded else [key] if unknown or where == "top" else []))
    assert not out.exists()
