"""Fuzz a pfcgen FMU through FMPy: the FMI functions in random order, illegal transitions
included, random values (NaN, +-Inf, huge, outside the declared range, unknown value references)
and random communication steps, for a controller or plant FMU of FMI 2 or 3.

    python -m pfcgen.runtime.tools.fmu_fuzz out/fmu/controller_fmi2.fmu --calls 100000 --seed 1 --json

Checked on every call: it returns an FMI status (FMPy raises FMICallException for discard, error
and fatal, with the status); a call the co-simulation state machine forbids in the state the
instance is in (FMI 2.0.4 sec. 4.2.4, FMI 3.0 sec. 5.1.1: doStep outside step mode, entering or
leaving initialisation mode from elsewhere, setting a variable after terminate or an error) is
refused with error or fatal; every output variable read after any call is finite. A crash ends
the process: run it as a child process and look at its exit code (the tests do). The state the
driver tracks follows the standard's machine from the statuses it gets (error -> the error state,
left by reset or freeInstance; fatal -> the instance is freed).

With --valgrind the same series runs under memcheck (a shorter one: about 5 calls per second)
and every error whose stacks (where it happened, or where an uninitialised value or a lost block
came from) pass through the FMU's binary is counted as a violation; errors inside Python and its
loader alone are counted apart and do not fail the run.

    python -m pfcgen.runtime.tools.fmu_fuzz out/fmu/plant_fmi3.fmu --calls 300 --valgrind
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from collections import Counter, defaultdict

import numpy as np

from ..errors import PfcgenError

OPERATIONS = ("set_real", "get_real", "do_step", "set_integer", "get_integer", "enter_init", "exit_init",
              "terminate", "reset", "reinstantiate", "setup_experiment")
# a walk along the state machine (weights per state), so that instances initialise and step;
# ANY_CALL of the calls are drawn from all operations instead, legal or not
WALK = {
    "instantiated": {"set_real": 4, "get_real": 1, "setup_experiment": 1, "enter_init": 3, "set_integer": 1},
    "init": {"set_real": 4, "get_real": 2, "exit_init": 3, "get_integer": 1},
    "step": {"set_real": 8, "get_real": 4, "do_step": 10, "terminate": 0.3, "reset": 0.2, "set_integer": 0.5},
    "terminated": {"get_real": 1, "reset": 2, "reinstantiate": 1},
}
ANY_CALL = 0.25
# the calls the standard forbids outside these states (both FMI 2 and 3): they must be refused
REQUIRED_STATE = {"do_step": {"step"}, "enter_init": {"instantiated"}, "exit_init": {"init"},
                  "set_real": {"instantiated", "init", "step"}, "set_integer": {"instantiated", "init", "step"}}
BAD_VALUES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, 1e-300)
UNKNOWN_VR = 987654321


class FuzzError(PfcgenError):
    """The FMU or the driver's arguments cannot be used."""


class Instance:
    """One FMU instance in FMPy, FMI 2 or 3, with the state the standard gives it."""

    def __init__(self, unzipdir: str, md, name: str):
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        self.fmi = int(md.fmiVersion[0])
        cls = FMU2Slave if self.fmi == 2 else FMU3Slave
        self.s = cls(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName=name)
        self.messages = Counter()  # the FMU's log messages by status, not printed
        if self.fmi == 2:
            self.s.instantiate(callbacks=self._fmi2_callbacks())
        else:
            self.s.instantiate(logMessage=lambda env, status, category, message: self.messages.update([int(status)]))
        self.state = "instantiated"
        self.t = 0.0

    def _fmi2_callbacks(self):
        import ctypes

        import fmpy
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: self.messages.update([int(status)]))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        addLoggerProxy(ctypes.byref(cb))
        self._callbacks = cb  # alive as long as the instance
        return cb

    def free(self):
        try:
            self.s.freeInstance()
        finally:
            self.s.freeLibrary()


def _variables(md):
    """(real variables, output reals, integer variables) of the model description as
    (value reference, count, declared min, max, causality, name, start values)."""
    reals, ints = [], []
    for v in md.modelVariables:
        count = int(v.dimensions[0].start) if getattr(v, "dimensions", None) else 1
        start = [_num(x) for x in str(v.start).split()] if v.start is not None else []
        start = start if len(start) == count and None not in start else [0.0] * count
        entry = (v.valueReference, count, _num(v.min), _num(v.max), v.causality, v.name, start)
        if v.type in ("Real", "Float64"):
            reals.append(entry)
        elif v.type in ("Integer", "Int32"):
            ints.append(entry)
    return reals, [r for r in reals if r[4] == "output"], ints


def _num(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


class Fuzzer:
    def __init__(self, path: str, seed: int):
        from fmpy import extract, read_model_description

        try:
            self.md = read_model_description(path)
        except Exception as exc:
            raise FuzzError(f"{path}: not an FMU FMPy reads ({type(exc).__name__}: {exc})") from None
        if self.md.coSimulation is None:
            raise FuzzError(f"{path}: no co-simulation interface")
        self.unzipdir = extract(path, unzipdir=tempfile.mkdtemp(prefix="pfcgen-fmu-fuzz-"))
        self.reals, self.outputs, self.ints = _variables(self.md)
        self.ts = float(self.md.defaultExperiment.stepSize) if self.md.defaultExperiment and \
            self.md.defaultExperiment.stepSize else 1e-3
        self.rng = np.random.default_rng(seed)
        self.statuses: dict[str, Counter] = defaultdict(Counter)
        self.violations: list[str] = []
        self.illegal = self.refused = self.nonfinite = self.instances = self.output_reads = 0
        self.messages: Counter = Counter()
        self.inst = None
        self.inst = self._new()

    def _new(self) -> Instance:
        if getattr(self, "inst", None) is not None:
            self.messages.update(self.inst.messages)
        self.instances += 1
        return Instance(self.unzipdir, self.md, f"fuzz{self.instances}")

    def value(self, lo, hi, start: float) -> float:
        """Near the start value mostly (so that instances initialise and step), else a bad value,
        one just outside the declared range or a random one of any size."""
        r = self.rng.random()
        if r < 0.15:
            return float(self.rng.choice(BAD_VALUES))
        if r < 0.22 and (lo is not None or hi is not None):  # just outside the declared range
            edge = hi if hi is not None and (lo is None or self.rng.random() < 0.5) else lo
            return float(edge + (1 if edge == hi else -1) * (1 + abs(edge)) * self.rng.random())
        if r < 0.3:
            return float(self.rng.normal(0.0, 1.0) * 10.0 ** self.rng.integers(-3, 3))
        return float(start * (1 + 1e-3 * self.rng.normal()) + 1e-4 * self.rng.normal())

    def step_size(self) -> float:
        r = self.rng.random()
        if r < 0.6:
            return self.ts * int(self.rng.integers(1, 4))
        return float(self.rng.choice([0.0, -self.ts, math.nan, math.inf, 1.5 * self.ts, 1e12, 1e-300]))

    # -- one call ---------------------------------------------------------------------------------
    def call(self, op: str) -> None:
        inst, s = self.inst, self.inst.s
        required = REQUIRED_STATE.get(op)
        illegal = required is not None and inst.state not in required
        unknown, step_end = False, None
        if op == "set_real":
            vr, count, lo, hi, _, _, start = self.reals[int(self.rng.integers(len(self.reals)))]
            unknown = self.rng.random() < 0.05
            values = [self.value(lo, hi, x) for x in start]
            fn = (lambda: s.setReal([UNKNOWN_VR if unknown else vr] * count, values)) if inst.fmi == 2 else \
                (lambda: s.setFloat64([UNKNOWN_VR if unknown else vr], values))
        elif op == "get_real":
            vr, count, *_ = self.reals[int(self.rng.integers(len(self.reals)))]
            fn = (lambda: s.getReal([vr] * count)) if inst.fmi == 2 else (lambda: s.getFloat64([vr], nValues=count))
        elif op in ("set_integer", "get_integer"):
            if not self.ints:
                return
            vr = self.ints[int(self.rng.integers(len(self.ints)))][0]
            v = int(self.rng.choice([0, 1, -1, 2, 7, 2**31 - 1, -2**31]))
            if op == "set_integer":
                fn = (lambda: s.setInteger([vr], [v])) if inst.fmi == 2 else (lambda: s.setInt32([vr], [v]))
            else:
                fn = (lambda: s.getInteger([vr])) if inst.fmi == 2 else (lambda: s.getInt32([vr]))
        elif op == "do_step":
            h = self.step_size()
            t = inst.t if self.rng.random() < 0.9 else inst.t + self.ts * float(self.rng.choice([-1.0, 1.0, 0.5]))
            fn = lambda: s.doStep(t, h)  # noqa: E731
            step_end = t + h
        elif op == "enter_init":
            fn = s.enterInitializationMode  # FMI 3: startTime 0 by default
        elif op == "setup_experiment":
            if inst.fmi == 3:
                return
            fn = lambda: s.setupExperiment(startTime=float(self.rng.choice([0.0, math.nan, 1.0])))  # noqa: E731
        elif op == "exit_init":
            fn = s.exitInitializationMode
        elif op == "terminate":
            fn = s.terminate
        elif op == "reset":
            fn = s.reset
        elif op == "reinstantiate":
            if self.rng.random() < 0.5 and inst.state not in ("terminated", "error"):
                self._call("terminate", s.terminate)
            inst.free()
            self.inst = self._new()
            return
        status = self._call(op, fn)
        if illegal:  # refused in the state the instance is in (a refused call leaves it there)
            self.illegal += 1
            if status >= 3:
                self.refused += 1
            else:
                self.violations.append(f"{op} in state {inst.state} returned {status}, not error")
        self._advance(op, status, step_end)
        if status < 3 and inst.state not in ("instantiated",):
            self.check_outputs()

    def _call(self, op, fn) -> int:
        from fmpy.fmi1 import FMICallException

        try:
            fn()
            status = 0
        except FMICallException as exc:
            status = int(exc.status)
        if status not in range(5):
            self.violations.append(f"{op} returned {status}, not an FMI status")
        self.statuses[op][status] += 1
        return status

    def _advance(self, op, status, step_end) -> None:
        """The state the standard's machine is in after `op` returned `status`."""
        inst = self.inst
        if status == 4:
            inst.free()
            self.inst = self._new()
            return
        if status == 3:  # the standard's error state, from which only reset and freeInstance are
            # defined; a pfcgen FMU keeps its state after a refused call (a master may correct its
            # call), so the driver goes on from the same state and still expects illegal calls refused
            return
        if status == 2:
            return
        if op == "enter_init":
            inst.state, inst.t = "init", 0.0
        elif op == "exit_init":
            inst.state = "step"
        elif op == "do_step":
            inst.t = step_end
        elif op == "terminate":
            inst.state = "terminated"
        elif op == "reset":
            inst.state, inst.t = "instantiated", 0.0

    def check_outputs(self) -> None:
        s, inst = self.inst.s, self.inst
        for vr, count, _, _, _, name, _ in self.outputs:
            from fmpy.fmi1 import FMICallException

            try:
                vals = s.getReal([vr] * count) if inst.fmi == 2 else s.getFloat64([vr], nValues=count)
            except FMICallException as exc:
                self.statuses["get_output"][int(exc.status)] += 1
                continue
            self.output_reads += 1
            if not all(math.isfinite(v) for v in vals):
                self.nonfinite += 1
                self.violations.append(f"output {name} = {list(vals)} in state {inst.state}")

    def pick(self) -> str:
        walk = WALK.get(self.inst.state)
        if walk is None or self.rng.random() < ANY_CALL:
            return str(self.rng.choice(OPERATIONS))
        ops, weights = zip(*walk.items())
        return str(self.rng.choice(ops, p=np.array(weights, float) / sum(weights)))

    def run(self, calls: int) -> dict:
        for _ in range(calls):
            self.call(self.pick())
        self.inst.free()
        self.messages.update(self.inst.messages)
        shutil.rmtree(self.unzipdir, ignore_errors=True)
        return {"fmi": int(self.md.fmiVersion[0]), "model": self.md.coSimulation.modelIdentifier, "calls": calls,
                "instances": self.instances, "illegal_calls": self.illegal, "illegal_refused": self.refused,
                "output_reads": self.output_reads, "nonfinite_outputs": self.nonfinite,
                "violations": self.violations[:20], "violation_count": len(self.violations),
                "log_messages": {str(k): v for k, v in sorted(self.messages.items())},
                "statuses": {op: {str(k): v for k, v in sorted(c.items())} for op, c in sorted(self.statuses.items())}}


# -- under valgrind ------------------------------------------------------------------------------

VALGRIND = ("valgrind", "--tool=memcheck", "--track-origins=yes", "--leak-check=full",
            "--show-leak-kinds=definite,indirect", "--error-limit=no", "--child-silent-after-fork=yes")


def memcheck_errors(xml_file, model: str) -> dict:
    """Valgrind's XML report: the errors (by kind) with a frame in the FMU's binary
    (`binaries/<platform>/<model>.so`) in any of their stacks, and how many others there were."""
    import xml.etree.ElementTree as ET

    mine, others = Counter(), 0
    for err in ET.parse(xml_file).getroot().iter("error"):
        objs = [f.findtext("obj") or "" for f in err.iter("frame")]
        if any("/binaries/" in o and os.path.basename(o) == f"{model}.so" for o in objs):
            mine[err.findtext("kind")] += 1
        else:
            others += 1
    return {"errors_in_fmu": sum(mine.values()), "errors_in_fmu_by_kind": dict(sorted(mine.items())),
            "errors_elsewhere": others}


def under_valgrind(path: str, calls: int, seed: int) -> dict:
    """The fuzz series in a child process under memcheck: the child's counts plus memcheck's."""
    from fmpy import read_model_description

    if shutil.which("valgrind") is None:
        raise FuzzError("valgrind is not installed (apt install valgrind)")
    model = read_model_description(path).coSimulation.modelIdentifier
    with tempfile.TemporaryDirectory(prefix="pfcgen-fmu-vg-") as tmp:
        xml = os.path.join(tmp, "memcheck.xml")
        env = dict(os.environ, PYTHONMALLOC="malloc")  # Python's own allocator hides blocks from memcheck
        r = subprocess.run([*VALGRIND, "--xml=yes", f"--xml-file={xml}", sys.executable, "-m", __spec__.name,
                            path, "--calls", str(calls), "--seed", str(seed), "--json"],
                           capture_output=True, text=True, env=env)
        if r.returncode not in (0, 1) or not r.stdout.strip():
            raise FuzzError(f"{path}: the run under valgrind ended with exit code {r.returncode}: "
                            + " ".join(r.stderr.split()[-30:]))
        result = json.loads(r.stdout)
        result["valgrind"] = memcheck_errors(xml, model)
    n = result["valgrind"]["errors_in_fmu"]
    if n:
        result["violations"].append(f"memcheck: {n} errors in {model}.so: {result['valgrind']['errors_in_fmu_by_kind']}")
        result["violation_count"] += 1
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pfcgen.runtime.tools.fmu_fuzz", description=__doc__.splitlines()[0],
                                 epilog="Exit code 0: no violation; 1: violations (or a bad argument).")
    ap.add_argument("fmu", help="a pfcgen FMU (pfcgen fmu)")
    ap.add_argument("--calls", type=int, default=10000, help="FMI calls in all (default 10000)")
    ap.add_argument("--seed", type=int, default=0, help="the random sequence (default 0)")
    ap.add_argument("--json", action="store_true", help="print the counts as JSON")
    ap.add_argument("--valgrind", action="store_true", help="run the series under valgrind's memcheck: an error "
                    "in the FMU's binary is a violation (slow: keep --calls to a few hundred)")
    args = ap.parse_args(argv)
    if args.calls < 1:
        ap.error("--calls must be at least 1")
    try:
        import fmpy  # noqa: F401
    except ImportError:
        print("fmu_fuzz: error: FMPy is not installed (pip install fmpy)", file=sys.stderr)
        return 1
    try:
        result = under_valgrind(args.fmu, args.calls, args.seed) if args.valgrind else \
            Fuzzer(args.fmu, args.seed).run(args.calls)
    except FuzzError as exc:
        print(f"fmu_fuzz: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{args.fmu}: {result['calls']} calls on {result['instances']} instances, {result['illegal_calls']} "
              f"illegal ({result['illegal_refused']} refused), {result['output_reads']} output reads, "
              f"{result['nonfinite_outputs']} non-finite, {result['violation_count']} violations")
        if "valgrind" in result:
            vg = result["valgrind"]
            print(f"  memcheck: {vg['errors_in_fmu']} errors in the FMU's binary, {vg['errors_elsewhere']} in "
                  "Python and the loader alone (not counted)")
        for v in result["violations"]:
            print(f"  {v}")
    return 0 if result["violation_count"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
