"""The documentation: every code block of the README and of the tutorial pages runs as written
(collected from the Markdown), the configuration reference is the one the schema generates, and
the MkDocs site builds with --strict and no warning.

Markers in the Markdown, an HTML comment on the line before a block:
`<!-- no-test -->` the block is not run (set-up commands that would recurse, a URDF you bring);
`<!-- in-checkout -->` it runs from the checkout's root (it names shipped files), else from an
empty temporary folder; `<!-- slow -->` it runs only with the slow tests (a robot generated)."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pfcgen.runtime.sim import config as cfgmod
from pfcgen.runtime.tools import docs_config

ROOT = Path(__file__).resolve().parents[1]
TUTORIALS = ("README.md", "docs/getting-started.md", "docs/robots.md")
LANGS = {"python": "python", "bash": "bash", "sh": "bash", "console": "console"}
FENCE = re.compile(r"(?:^[ \t]*<!--\s*([\w\s-]+?)\s*-->\n)?^([ \t]*)```(\w+)\n(.*?)^\2```", re.S | re.M)
BLOCK_TIMEOUT = 900  # s: a block that generates and builds an arm (slow) takes 2-5 minutes on a busy 2-core machine


def code_blocks(rel: str) -> list[tuple[str, int, str, set, str]]:
    """(file, line, language, markers, code) of every python/bash/sh/console block of a page."""
    text = (ROOT / rel).read_text()
    out = []
    for m in FENCE.finditer(text):
        lang = LANGS.get(m.group(3))
        if lang is None:
            continue
        markers = set((m.group(1) or "").split())
        line = text.count("\n", 0, m.start(3)) + 1
        out.append((rel, line, lang, markers, textwrap.dedent(m.group(4))))
    return out


BLOCKS = [b for rel in TUTORIALS for b in code_blocks(rel)]


def _param(block):
    rel, line, lang, markers, _ = block
    marks = [pytest.mark.slow] if "slow" in markers else []
    return pytest.param(block, id=f"{rel}:{line}", marks=marks)


def test_the_pages_have_blocks_to_run():
    """The collector finds the blocks (a changed fence or marker syntax would run nothing)."""
    for rel in TUTORIALS:
        run = [b for b in code_blocks(rel) if "no-test" not in b[3]]
        assert len(run) >= 2, rel
    assert sum("no-test" in b[3] for b in BLOCKS) <= 4  # the few that must not run


def _environment() -> dict:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"  # pfcgen, python
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.mark.parametrize("block", [_param(b) for b in BLOCKS if "no-test" not in b[3]])
def test_code_block_runs(block, tmp_path):
    rel, line, lang, markers, code = block
    cwd = ROOT if "in-checkout" in markers else tmp_path
    if lang == "python":
        script = tmp_path / "block.py"
        script.write_text(code)
        cmd = [sys.executable, str(script)]
    else:
        if lang == "console":  # only the prompt lines run
            code = "\n".join(ln[2:] for ln in code.splitlines() if ln.startswith("$ "))
        script = tmp_path / "block.sh"
        script.write_text("set -euo pipefail\n" + code)
        cmd = ["bash", str(script)]
    r = subprocess.run(cmd, cwd=cwd, env=_environment(), capture_output=True, text=True, timeout=BLOCK_TIMEOUT)
    assert r.returncode == 0, f"{rel}:{line} exited {r.returncode}\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"


def test_configuration_page_is_generated_from_the_schema():
    """docs/configuration.md is what tools/docs_config.py renders from the schema now (rerun
    `python -m pfcgen.runtime.tools.docs_config --write docs/configuration.md` after a change)."""
    page = (ROOT / "docs" / "configuration.md").read_text()
    assert page == docs_config.render(), "docs/configuration.md is out of date: regenerate it"


def test_configuration_page_lists_every_key():
    page = (ROOT / "docs" / "configuration.md").read_text()
    for section, keys in cfgmod.SCHEMA.items():
        body = page.split(f"## [{section}]\n", 1)[1].split("\n## ", 1)[0]
        for key in keys:
            assert f"| `{key}` |" in body, f"[{section}] {key}"
    for section, (what, keys) in cfgmod.SECTIONS.items():
        assert what
        for key, k in keys.items():
            assert k.unit and k.default and k.doc and k.check.__doc__, f"[{section}] {key}"


def test_c_api_page_lists_every_layout_entry():
    """docs/c-api.md names every entry of the step's layouts of every generated robot, with its
    offset and size as the meta JSON (and so the header) has them."""
    from pfcgen.runtime.library import generated_robots, meta

    page = (ROOT / "docs" / "c-api.md").read_text()
    robots = generated_robots()
    assert robots
    for robot in robots:
        for layout in ("x", "ref", "diag", "p_ctrl", "path_info", "p_ref"):
            for e in meta(robot)["layouts"][layout]["entries"]:
                row = page.split(f"### {layout}:", 1)[1].split("\n### ", 1)[0]
                line = next((ln for ln in row.splitlines() if ln.startswith(f"| `{e['name']}` |")), None)
                assert line is not None, f"{robot}: {layout} {e['name']}"
                if robot in ("delta", "ur5"):
                    col = 1 if robot == "delta" else 2
                    assert line.split(" | ")[col] == f"{e['offset']}, {e['size']}", f"{robot}: {layout} {e['name']}"


def test_docs_pages_are_all_in_the_nav():
    """Every page in docs/ is reachable from mkdocs.yml's nav."""
    nav = (ROOT / "mkdocs.yml").read_text()
    for page in sorted((ROOT / "docs").glob("*.md")):
        assert f": {page.name}" in nav, page.name


def test_mkdocs_builds_strict_without_warnings(tmp_path):
    pytest.importorskip("mkdocs", reason="the [docs] extra is not installed (make venv installs it)")
    pytest.importorskip("mkdocstrings")
    env = {**_environment(), "NO_MKDOCS_2_WARNING": "1"}
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-4000:]
    warnings = [ln for ln in out.splitlines() if re.match(r"\s*(WARNING|ERROR)\b", ln)]
    assert not warnings, "\n".join(warnings)
    assert (tmp_path / "site" / "configuration" / "index.html").exists()
    assert "Controller" in (tmp_path / "site" / "python-api" / "index.html").read_text()


def test_readme_is_for_users():
    """The README stays short and holds no history: no issue number, commit hash or optimisation
    round (those are in CHANGELOG.md)."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    assert not re.search(r"\bissues? \d+|#\d+\b", text, re.I)
    assert not re.search(r"`[0-9a-f]{7,40}`", text)
    assert not re.search(r"\b(first|second|third) round\b|\bbefore/after\b", text, re.I)
    for cmd in ("make demo", "make test"):
        assert cmd in text
    assert "make test" in (ROOT / ".ci" / "run").read_text()
