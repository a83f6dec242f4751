"""The generated C is embeddable: strict C99 with gcc and clang, no writable globals, only libm,
the integer type the runtime expects, a header that documents every input and output, and
byte-identical output from two generator runs."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys

import pytest

from pfcgen.runtime.engine.build import unit_sources
from pfcgen.runtime.library import generated_robots, meta, robot_dir

# slow: strict gcc and clang builds of each robot's generated C, two generator runs (1-6 min each here)
pytestmark = pytest.mark.slow

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
# what the generated code may call: <math.h> and the mem* helpers a compiler emits for loops
ALLOWED_EXTERNALS = {"sqrt", "sin", "cos", "sincos", "tan", "asin", "acos", "atan", "atan2", "exp", "log", "pow",
                     "tanh", "sinh", "cosh", "fabs", "floor", "ceil", "fmin", "fmax", "fmod", "copysign", "erf",
                     "memset", "memcpy", "memmove", "__stack_chk_fail"}


ROBOTS = generated_robots() or ["delta"]


@pytest.fixture(params=ROBOTS, scope="module")
def robot_name(request):
    return request.param


def sources(robot):
    """Every generated translation unit of the robot (<robot>_functions.c, <robot>_fast_plant.c)."""
    src = robot_dir(robot) / f"{robot}_functions.c"
    if not src.exists():
        pytest.skip(f"{src} missing: run `make generate`")
    return unit_sources(robot_dir(robot))


def compile_objects(cc, tmp_path, robot):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} not installed (Debian package {'clang' if cc == 'clang' else 'gcc'})")
    objs = []
    for src in sources(robot):
        obj = tmp_path / f"{src.stem}.{cc}.o"
        r = subprocess.run([cc, *STRICT, "-c", str(src), "-o", str(obj)], capture_output=True, text=True)
        assert r.returncode == 0, f"{src.name}: {cc} -Werror failed:\n{r.stderr[-4000:]}"
        assert r.stderr.strip() == "", f"{src.name}: {cc} printed diagnostics:\n{r.stderr[-4000:]}"
        objs.append(obj)
    return objs


@pytest.fixture(scope="module")
def gcc_objects(tmp_path_factory, robot_name):
    return compile_objects("gcc", tmp_path_factory.mktemp("gcc"), robot_name)


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_generated_c_compiles_with_werror_pedantic(cc, tmp_path, robot_name):
    compile_objects(cc, tmp_path, robot_name)


def _nm(obj):
    if shutil.which("nm") is None:
        pytest.skip("nm not installed (Debian package binutils)")
    out = subprocess.run(["nm", str(obj)], check=True, capture_output=True, text=True).stdout
    return [line.split() for line in out.splitlines() if line.strip()]


def test_generated_c_has_no_writable_globals(gcc_objects):
    # data (D/d), bss (B/b), common (C), small data (G/g/S/s): any of them is state outside the call
    for obj in gcc_objects:
        writable = [row[-1] for row in _nm(obj) if row[-2] in "DdBbCGgSs"]
        assert writable == [], f"writable globals in {obj.name}: {writable}"


def test_generated_c_calls_only_libm(gcc_objects):
    for obj in gcc_objects:
        undefined = {row[-1] for row in _nm(obj) if row[-2] == "U"}
        assert undefined and undefined <= ALLOWED_EXTERNALS, \
            f"{obj.name}: unexpected external calls: {sorted(undefined - ALLOWED_EXTERNALS)}"


def test_generated_c_includes_only_math_h_and_string_h(robot_name):
    """<math.h>, and <string.h> for memmove/memcpy alone (the copies between the MX levels,
    codegen/c_source.copy_by_memmove); no allocation, no I/O."""
    for src in sources(robot_name):
        text = src.read_text()
        includes = set(re.findall(r"^\s*#\s*include\s*[<\"]([^>\"]+)[>\"]", text, re.M))
        assert includes == {"math.h", "string.h"}, (src.name, includes)
        string_calls = set(re.findall(r"\b(mem\w+|str\w+)\(", text))
        assert string_calls <= {"memmove", "memcpy"}, (src.name, string_calls)
        for word in ("malloc", "calloc", "realloc", "free(", "fopen", "printf", "FILE"):
            assert word not in text, f"{word} in {src.name}"


def test_every_function_is_in_the_unit_the_meta_file_names(robot_name):
    """The arm's and the DELTA's fast plant in <robot>_fast_plant.c, everything else in
    <robot>_functions.c, which alone is what embedding and FMUs compile."""
    folder = robot_dir(robot_name)
    units = {src.name: src.read_text() for src in sources(robot_name)}
    for role_name, info in meta(robot_name)["functions"].items():
        expected = f"{robot_name}_fast_plant.c" if role_name == "plant_step_fast" else f"{robot_name}_functions.c"
        assert info["source"] == expected, (role_name, info["source"])
        entry = f"int {info['symbol']}(const casadi_real** arg"
        assert [u for u, text in units.items() if entry in text] == [expected], role_name
    assert sorted(units) == sorted(meta(robot_name)["robot"]["sources"])
    assert (folder / f"{robot_name}_functions.c").name == meta(robot_name)["robot"]["sources"][0]


def test_casadi_int_of_generated_c_is_the_runtimes(robot_name):
    expected = meta(robot_name)["casadi_int"]
    folder = robot_dir(robot_name)
    for name in [n for src in sources(robot_name) for n in (src.name, src.stem + ".h")]:
        text = (folder / name).read_text()
        m = re.search(r"#define casadi_int (.+)", text)
        assert m and m.group(1).strip() == expected, f"{name}: casadi_int is {m and m.group(1)!r}, runtime {expected!r}"
    assert f"casadi_int is `{expected}`" in (folder / f"{robot_name}.h").read_text()


def test_header_documents_every_input_and_output(robot_name):
    header = (robot_dir(robot_name) / f"{robot_name}.h").read_text()
    for fname, info in meta(robot_name)["functions"].items():
        m = re.search(rf"^ \* {fname}\(\n(.*?)^ \* \)", header, re.M | re.S)
        assert m, f"{fname} is not documented in {robot_name}.h"
        doc = m.group(1)
        for kind, args in (("in ", info["inputs"]), ("out", info["outputs"])):
            for name, r, c in args:
                # name [rows x cols], then its unit and what it is
                assert re.search(rf"^ \*     {kind} {re.escape(name)} \[{r}x{c}\] +\S+ +\w", doc, re.M), \
                    f"{fname}: {kind.strip()} {name} [{r}x{c}] with unit and meaning missing from {robot_name}.h"
    for lay, body in meta(robot_name)["layouts"].items():
        for e in body["entries"]:
            assert re.search(rf"^ \*   \[[0-9.]+\]\s+{re.escape(e['name'])}\s", header, re.M), f"{lay}.{e['name']} undocumented"


def test_header_defines_work_sizes_for_static_buffers(robot_name):
    folder = robot_dir(robot_name)
    text = (folder / f"{robot_name}_functions.h").read_text()
    generic = (folder / "pfcgen.h").read_text()
    for fname in ("pfc_step", "pfc_init", "pfc_reference", "plant_step"):
        for what in ("ARG", "RES", "IW", "W"):
            sym = f"{robot_name}_{fname}_SZ_{what}"
            assert re.search(rf"#define {sym} \d+", text), f"{sym} not #defined"
            assert f"#define {fname}_SZ_{what} {sym}" in generic, f"{fname}_SZ_{what} not in pfcgen.h"


def test_regeneration_is_byte_identical(tmp_path, robot_name):
    a, b = tmp_path / "a", tmp_path / "b"
    runs = [subprocess.Popen([sys.executable, "-m", "pfcgen.runtime.tools.cli", "generate", "--out", str(out), "--robot",
                              robot_name], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for out in (a, b)]
    for run in runs:  # the two at once, as two processes
        assert run.wait() == 0, run.stderr.read().decode()[-2000:]
    a, b = a / robot_name, b / robot_name
    files = sorted(p.name for p in a.iterdir())
    assert files == sorted(p.name for p in b.iterdir())
    r = robot_name
    assert {f"{r}_functions.c", f"{r}_functions.h", f"{r}.h", "pfcgen.h", f"{r}_meta.json"} <= set(files)
    differ = [f for f in files if (a / f).read_bytes() != (b / f).read_bytes()]
    assert differ == [], f"two generator runs differ in {differ}"
