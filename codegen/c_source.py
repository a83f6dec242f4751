"""Post-processing of CasADi's C for one robot: every parameter marked used (-Wall -Wextra
-Werror), fmax/fmin as comparisons, casadi_copy by memmove, and the small C guard in front of
the entry points pfc_step and pfc_step_frenet."""
from __future__ import annotations

import re

from . import step
from .meta import role
from .robots.spec import RobotSpec

_DEF = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )?[A-Za-z_][\w \*]*?\b(\w+)\(([^()]*)\) \{$")


def silence_unused_parameters(src: str) -> str:
    """CasADi's C passes every function the same arguments whether it uses them or not;
    mark each parameter used so the sources compile with -Wall -Wextra -Werror."""
    out = []
    for line in src.splitlines():
        out.append(line)
        m = _DEF.match(line)
        if not m or m.group(2).strip() in ("", "void"):
            continue
        names = [re.findall(r"\w+", a)[-1] for a in m.group(2).split(",")]
        out.append("  " + " ".join(f"(void){n};" for n in names))
    return "\n".join(out) + "\n"


def inline_min_max(src: str) -> str:
    """CasADi's casadi_fmax/casadi_fmin call C99 fmax/fmin, which gcc leaves to libm (about 20
    calls a step); written as comparisons with the same results: the other argument where one
    is NaN, else the larger (smaller), the first where both are equal (glibc's choice for +0
    and -0, so the numbers stay the same bit for bit)."""
    for name, op in (("fmax", ">="), ("fmin", "<=")):
        body = re.compile(r"(static )?casadi_real casadi_%s\(casadi_real x, casadi_real y\) \{\n.*?\n\}\n" % name, re.S)
        if f"casadi_real casadi_{name}(casadi_real x" not in src:  # a unit that does not use it
            continue
        m = body.search(src)
        if m is None or f"return {name}(x, y);" not in m.group(0):
            raise RuntimeError(f"inline_min_max: CasADi's casadi_{name} is not laid out as expected")
        src = src[:m.start()] + (f"{m.group(1) or ''}casadi_real casadi_{name}(casadi_real x, casadi_real y) {{\n"
                                 f"  return (x {op} y || y != y) ? x : y;\n}}\n") + src[m.end():]
    return src


_COPY = ("static void casadi_copy(const casadi_real* x, casadi_int n, casadi_real* y) {\n"
         "  (void)x; (void)n; (void)y;\n"
         "  casadi_int i;\n"
         "  if (y) {\n"
         "    if (x) {\n"
         "      for (i=0; i<n; ++i) *y++ = *x++;\n")


def copy_by_memmove(src: str) -> str:
    """CasADi's casadi_copy moves one double per loop turn (about 6 instructions an entry: some
    800 instructions of an arm's step go to the copies between its MX levels); the C library's
    memmove moves the same bytes in vector registers (x and y may be the same array). The
    numbers are the same bit for bit: a copy is a copy."""
    if "static void casadi_copy(" not in src:  # a unit that does not use it
        return src
    if _COPY not in src:
        raise RuntimeError("copy_by_memmove: CasADi's casadi_copy is not laid out as expected")
    return _with_string_h(src.replace(_COPY, _COPY.replace("for (i=0; i<n; ++i) *y++ = *x++;",
                                                           "memmove(y, x, (size_t)n * sizeof(casadi_real));"), 1))


def _with_string_h(src: str) -> str:
    """<string.h> included (once) after CasADi's <math.h>: for memmove and memcpy."""
    if "#include <string.h>\n" in src:
        return src
    return src.replace("#include <math.h>\n", "#include <math.h>\n#include <string.h>\n", 1)


_SIGNATURE = "(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem){"


def _static_symbol(src: str, name: str, before: int | None = None) -> str:
    """The C symbol (casadi_fN) of CasADi's nested function `name`: the last definition before
    `before` (every exported function carries its own copies of the functions it calls)."""
    hits = [m for m in re.finditer(r"^/\* %s:\(.*\n(?:.*\n)?static int (casadi_f\d+)\(" % re.escape(name), src, re.M)
            if before is None or m.start() < before]
    if not hits:
        raise RuntimeError(f"guard_steps: CasADi's C has no function {name}")
    return hits[-1].group(1)


def _abs_sum_lines(arrays) -> list[str]:
    """C lines: 1 where the sum of |entries| of the arrays (name, size; a NULL array counts as
    zeros) is within +-BIG. A sum of non-negative doubles is at least each term, and NaN or Inf
    makes it NaN or Inf, so one comparison tests every entry; two partial sums, written out."""
    lines = ["  casadi_real s0 = 0., s1 = 0.;", "  const casadi_real* v;"]
    for name, n in arrays:
        lines.append(f"  if ((v = {name})) {{")
        lines += [f"    s0 += fabs(v[{j}]); s1 += fabs(v[{j + 1}]);" for j in range(0, n - 1, 2)]
        if n % 2:
            lines.append(f"    s0 += fabs(v[{n - 1}]);")
        lines.append("  }")
    return lines + [f"  return s0 + s1 <= {step.BIG!r};"]


def guard_steps(src: str, spec: RobotSpec, functions) -> str:
    """The entry points pfc_step and pfc_step_frenet with a small C guard in front of CasADi's
    code: where every measured, carried and parameter input and path_info is finite and within +-BIG (one
    sum of magnitudes), the common branch without the output's per-entry replacement
    (pfc_step_raw) is called directly, without the outer MX level that tests and branches (its
    argument copies cost about 600 instructions); then one sum of magnitudes over the outputs,
    and only where it is not within +-BIG the per-entry replacement (pfc_output_clean, on
    copies in the work vector, with the carried state x as it came in: x_next may be x itself). Where an input is
    not finite, the whole generated step runs, tests again and sanitises. Each test only chooses
    between two paths that give the same numbers, so its summation order does not matter. The
    branches use the entry point's argument, result and work arrays, which are sized for them
    (they are nested in the entry point)."""
    for f in functions:
        r = role(spec, f)
        if r not in ("pfc_step", "pfc_step_frenet"):
            continue
        tag = r[len("pfc_step"):]
        sym = f.name()
        entry = re.search(r"^CASADI_SYMBOL_EXPORT int " + re.escape(sym + _SIGNATURE)
                          + r"\n  return (casadi_f\d+)\(arg, res, iw, w, mem\);\n\}\n", src, re.M)
        if entry is None:
            raise RuntimeError(f"guard_steps: CasADi's C for {sym} is not laid out as expected")
        common = _static_symbol(src, "pfc_step_raw" + tag)
        clean = _static_symbol(src, "pfc_output_clean", entry.start())
        n_x, n_diag = f.nnz_in(3), f.nnz_out(2)
        assert f.name_in(3) == "x" and f.name_out(1) == "x_next" and f.nnz_out(1) == n_x
        # the rare replacement's copies of the raw outputs go to the work vector behind what
        # pfc_output_clean uses of it (after the common branch w is free), not onto the stack
        w_clean = step.output_clean_function(spec.model).sz_w()
        assert f.sz_w() >= w_clean + n_x + n_diag, (f.sz_w(), w_clean)
        # q, dq, f_meas, x, ref, p_ctrl, p_robot and path_info: their sizes are known here, so the
        # sums are written out (about 3.5 instructions per entry on x86-64 against 7 for a loop).
        # The other path tables are checked where the step reads them (step.segment_ok)
        # p_ctrl (5) without the force profile's table, which the step checks where it reads it
        ins = [(f"arg[{i}]", step.checked_ctrl_size(spec.model) if i == 5 else f.nnz_in(i))
               for i in [*range(7), f.index_in("path_info")]]
        guard = "\n".join([
            f"/* {sym}: the common branch without the outer MX level where every input is finite (pfcgen) */",
            f"static int {sym}_inputs_finite(const casadi_real** arg) {{",
            *_abs_sum_lines(ins),
            "}",
            "",
            f"static int {sym}_outputs_finite(casadi_real** res) {{",
            *_abs_sum_lines([("res[1]", n_x), ("res[2]", n_diag)]),
            "}",
            "",
            f"CASADI_SYMBOL_EXPORT int {sym}{_SIGNATURE}",
            f"  casadi_real x0[{n_x}], *x_raw = w + {w_clean}, *diag_raw = w + {w_clean + n_x};",
            "  const casadi_real* a[3];",
            "  casadi_real* r[2];",
            "  casadi_int j;",
            f"  if (!{sym}_inputs_finite(arg)) return {entry.group(1)}(arg, res, iw, w, mem);",
            f"  if (arg[3]) memcpy(x0, arg[3], sizeof x0);  /* x_next may be x */",
            f"  else for (j = 0; j < {n_x}; ++j) x0[j] = 0.;",
            f"  if ({common}(arg, res, iw, w, mem)) return 1;",
            f"  if ({sym}_outputs_finite(res)) return 0;",
            "  /* rare: some output entry is not finite; replace it (pfc_output_clean) */",
            f"  for (j = 0; j < {n_x}; ++j) x_raw[j] = res[1] ? res[1][j] : 0.;",
            f"  for (j = 0; j < {n_diag}; ++j) diag_raw[j] = res[2] ? res[2][j] : 0.;",
            "  a[0] = x_raw; a[1] = diag_raw; a[2] = x0;",
            "  r[0] = res[1]; r[1] = res[2];",
            f"  return {clean}(a, r, iw, w, 0);",
            "}",
            "",
            f"/* {sym} with its four work pointers in one array p = {{arg, res, iw, w}} and mem = 0: one",
            " * argument for a foreign-function call (the Python runtime's step_packed) (pfcgen) */",
            f"CASADI_SYMBOL_EXPORT int {sym}_call(void* const* p) {{",
            f"  return {sym}((const casadi_real**)p[0], (casadi_real**)p[1], (casadi_int*)p[2], (casadi_real*)p[3], 0);",
            "}",
            ""])
        src = _with_string_h(src[:entry.start()] + guard + src[entry.end():])  # the guard's memcpy
    return src
