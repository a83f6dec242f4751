"""The generated C is embeddable: strict C99 with gcc and clang, no writable globals, only libm,
the integer type the runtime expects, a header that documents every input and output, and
byte-identical output from two generator runs."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys

import pytest

from pfcgen.runtime.library import generated_dir, meta

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
# what the generated code may call: <math.h> and the mem* helpers a compiler emits for loops
ALLOWED_EXTERNALS = {"sqrt", "sin", "cos", "sincos", "tan", "asin", "acos", "atan", "atan2", "exp", "log", "pow",
                     "tanh", "sinh", "cosh", "fabs", "floor", "ceil", "fmin", "fmax", "fmod", "copysign", "erf",
                     "memset", "memcpy", "memmove", "__stack_chk_fail"}


def source():
    src = generated_dir() / "pfcgen_functions.c"
    if not src.exists():
        pytest.skip(f"{src} missing: run `make generate`")
    return src


def compile_object(cc, tmp_path):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} not installed (Debian package {'clang' if cc == 'clang' else 'gcc'})")
    obj = tmp_path / f"pfcgen_functions.{cc}.o"
    r = subprocess.run([cc, *STRICT, "-c", str(source()), "-o", str(obj)], capture_output=True, text=True)
    assert r.returncode == 0, f"{cc} -Werror failed:\n{r.stderr[-4000:]}"
    assert r.stderr.strip() == "", f"{cc} printed diagnostics:\n{r.stderr[-4000:]}"
    return obj


@pytest.fixture(scope="module")
def gcc_object(tmp_path_factory):
    return compile_object("gcc", tmp_path_factory.mktemp("gcc"))


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_generated_c_compiles_with_werror_pedantic(cc, tmp_path):
    compile_object(cc, tmp_path)


def _nm(obj):
    if shutil.which("nm") is None:
        pytest.skip("nm not installed (Debian package binutils)")
    out = subprocess.run(["nm", str(obj)], check=True, capture_output=True, text=True).stdout
    return [line.split() for line in out.splitlines() if line.strip()]


def test_generated_c_has_no_writable_globals(gcc_object):
    # data (D/d), bss (B/b), common (C), small data (G/g/S/s): any of them is state outside the call
    writable = [row[-1] for row in _nm(gcc_object) if row[-2] in "DdBbCGgSs"]
    assert writable == [], f"writable globals in the generated code: {writable}"


def test_generated_c_calls_only_libm(gcc_object):
    undefined = {row[-1] for row in _nm(gcc_object) if row[-2] == "U"}
    assert undefined and undefined <= ALLOWED_EXTERNALS, f"unexpected external calls: {sorted(undefined - ALLOWED_EXTERNALS)}"


def test_generated_c_includes_only_math_h():
    text = source().read_text()
    includes = set(re.findall(r"^\s*#\s*include\s*[<\"]([^>\"]+)[>\"]", text, re.M))
    assert includes == {"math.h"}, includes
    for word in ("malloc", "calloc", "realloc", "free(", "fopen", "printf", "FILE"):
        assert word not in text, f"{word} in the generated C"


def test_casadi_int_of_generated_c_is_the_runtimes():
    expected = meta()["casadi_int"]
    for name in ("pfcgen_functions.c", "pfcgen_functions.h"):
        text = (generated_dir() / name).read_text()
        m = re.search(r"#define casadi_int (.+)", text)
        assert m and m.group(1).strip() == expected, f"{name}: casadi_int is {m and m.group(1)!r}, runtime {expected!r}"
    assert f"casadi_int is `{expected}`" in (generated_dir() / "pfcgen.h").read_text()


def test_header_documents_every_input_and_output():
    header = (generated_dir() / "pfcgen.h").read_text()
    for fname, info in meta()["functions"].items():
        m = re.search(rf"^ \* {fname}\(\n(.*?)^ \* \)", header, re.M | re.S)
        assert m, f"{fname} is not documented in pfcgen.h"
        doc = m.group(1)
        for kind, args in (("in ", info["inputs"]), ("out", info["outputs"])):
            for name, r, c in args:
                # name [rows x cols], then its unit and what it is
                assert re.search(rf"^ \*     {kind} {re.escape(name)} \[{r}x{c}\] +\S+ +\w", doc, re.M), \
                    f"{fname}: {kind.strip()} {name} [{r}x{c}] with unit and meaning missing from pfcgen.h"
    for lay, body in meta()["layouts"].items():
        for e in body["entries"]:
            assert re.search(rf"^ \*   \[[0-9.]+\]\s+{re.escape(e['name'])}\s", header, re.M), f"{lay}.{e['name']} undocumented"


def test_header_defines_work_sizes_for_static_buffers():
    text = (generated_dir() / "pfcgen_functions.h").read_text()
    for fname in ("pfc_step", "pfc_init", "pfc_reference", "plant_step"):
        for what in ("ARG", "RES", "IW", "W"):
            assert re.search(rf"#define {fname}_SZ_{what} \d+", text), f"{fname}_SZ_{what} not #defined"


def test_regeneration_is_byte_identical(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        subprocess.run([sys.executable, "-m", "pfcgen.runtime.cli", "generate", "--out", str(out)], check=True,
                       capture_output=True)
    files = sorted(p.name for p in a.iterdir())
    assert files == sorted(p.name for p in b.iterdir())
    assert {"pfcgen_functions.c", "pfcgen_functions.h", "pfcgen.h", "pfcgen_meta.json"} <= set(files)
    differ = [f for f in files if (a / f).read_bytes() != (b / f).read_bytes()]
    assert differ == [], f"two generator runs differ in {differ}"
