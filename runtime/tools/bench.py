"""pfcgen bench: the control step pfc_step timed side by side, in both modes, for each robot, in one run.

`pfcgen bench` times every bundled robot (delta, ur5) side by side; `--robot NAME` (repeatable)
chooses. For each robot and mode (free_space: p_ctrl mode 0 on the robot's free-space
experiment; compliance: mode 1 on its compliance experiment, with the measured contact force)
the inputs of pfc_step are taken from a short closed-loop simulation, so the step runs in its
normal regime. At that state:

  native   the generated C called from runtime/tools/harness_c/bench_harness.c (compiled with the
           library's flags; one input set), clock_gettime(CLOCK_MONOTONIC) around each call (one
           clock read included)
  runtime  Controller.step through ctypes, what the 1 ms loop pays (perf_counter_ns per call)
  vm       the same casadi.Function in CasADi's virtual machine: a plain call with numpy
           arguments, and Function.buffer() (`vm_buffer_us`)
  numpy    the tests' independent implementation: pfcgen.runtime.oracles.delta.NumpyStep (the
           DELTA), oracles.arm.NumpyArmStep (an arm: numpy, with M, h, FK, J, J-dot dq from
           Pinocchio; `pinocchio_us` times those terms alone). Without Pinocchio an arm's
           `numpy_us` is null and `numpy_note` says why
  callgrind_instructions  instructions of one step (valgrind --toggle-collect=<robot>_pfc_step)
  sx_ops   from <robot>_meta.json
  sim_realtime_factor     simulated time / wall time of Simulation.run (progress off)

plus build_s (clean generate + compile of the robot, as `make clean && make build`), -O1/-O2/-O3
and CasADi's cse option against compile time and native step time, and the targets: the DELTA's
of issues 4 and 11 (native median <= 0.6 us, <= 8,000 instructions, Controller.step_packed <= 2 us),
the arms' of issue 8.

JSON: {"command", "quick", "machine", "method", "timer_ns", "robots": {name: per-robot result},
"targets": every robot's targets, named "<robot>.<target>"}; a per-robot result has the same
fields for every robot (free_space, compliance, build_s, generate_s, compile_s, opt_levels,
cse in a full run, targets).
"""
from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path as FsPath

import numpy as np

from ..engine.build import CFLAGS, compile_objects, declare_flags, unit_sources
from ..library import CFunction, Layout, meta, robot_dir
from ..errors import PfcgenError

ROBOTS = ("delta", "ur5")  # timed by default, side by side

HARNESS = FsPath(__file__).resolve().parent / "harness_c" / "bench_harness.c"
MODES = {"free_space": ("free-space", 0.0, 1.5), "compliance": ("compliance", 1.0, 1.2)}  # experiment, mode, t
# the arms' capture times: free space past the start-up, compliance with the face on the plate
MODES_ARM = {"free_space": ("free-space", 0.0, 1.5), "compliance": ("compliance", 1.0, 1.5)}
OPT_LEVELS = ("-O1", "-O2", "-O3")
STAT_KEYS = ("native_us", "runtime_us", "vm_us", "numpy_us")

# per family: (name, what, how to read it, target, True if the value must be at most the target)
TARGETS = {
    "delta": (
        ("native_median_us", "native step median", "us", 0.6, True),  # issue 11 (issue 4: 1 us)
        ("callgrind_instructions", "callgrind instructions per step", "", 8000, True),  # issue 11
        ("runtime_packed_median_us", "Python runtime step_packed median", "us", 2.0, True),  # issue 11
        ("runtime_median_us", "Python runtime step median", "us", 5.0, True),  # issue 4
        ("vm_over_runtime", "VM call / runtime step (medians)", "x", 20.0, False),
        ("sim_realtime_factor", "simulation real-time factor", "x", 100.0, False),
    ),
    "urdf_arm": (  # issue 8
        ("native_median_us", "native step median", "us", 3.0, True),
        ("runtime_median_us", "Python runtime step median", "us", 6.0, True),
    ),
    "urdf_arm_7": (  # a 7-joint arm (issues 18, 20)
        ("native_median_us", "native step median", "us", 3.0, True),
        ("callgrind_instructions", "callgrind instructions per step", "", 20000, True),
        ("runtime_median_us", "Python runtime step median", "us", 6.0, True),
    ),
}
BUILD_TARGET_S = {"delta": 30.0, "urdf_arm": 60.0, "urdf_arm_7": 90.0}


def target_family(result: dict) -> str:
    """The targets a robot's result is held to: its family's, a 7-joint arm's its own."""
    return "urdf_arm_7" if result["family"] == "urdf_arm" and result["m"] == 7 else result["family"]

# call counts (full, quick)
REPEATS = 3  # timings on a shared machine: best of REPEATS runs, by median
NATIVE_REPEATS = 7  # the native step: runs of 0.1 s each, so a burst of the shared machine's load
# (seen here: one run's median 2x another's, minutes apart) spoils fewer of them
COUNTS = {"native": (200_000, 20_000), "runtime": (20_000, 2_000), "vm": (2_000, 200), "vm_buffer": (20_000, 2_000),
          "numpy": (2_000, 200), "callgrind": (1_000, 100), "sim_repeats": (REPEATS, 1), "opt_native": (100_000, 20_000)}


class BenchError(PfcgenError):
    pass


def _stats(ns) -> dict:
    a = np.asarray(ns, dtype=float) / 1e3
    return {"min": round(float(a.min()), 3), "median": round(float(np.median(a)), 3),
            "p99": round(float(np.percentile(a, 99)), 3)}


def _run(cmd, env=None, capture=True) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(cmd, check=True, env=env, text=True, capture_output=capture)
    except subprocess.CalledProcessError as exc:
        raise BenchError(f"command failed ({exc.returncode}): {' '.join(map(str, cmd))}\n{exc.stderr or ''}") from None
    except FileNotFoundError:
        raise BenchError(f"{cmd[0]} not found") from None


def machine_info() -> dict:
    cpu = "unknown"
    try:
        for line in FsPath("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import casadi

    cc = os.environ.get("CC", "gcc")
    try:
        cc_version = _run([cc, "--version"]).stdout.splitlines()[0]
    except BenchError:
        cc_version = None
    vg = shutil.which("valgrind")
    mhz = None
    try:
        mhz = float(next(line.split(":")[1] for line in FsPath("/proc/cpuinfo").read_text().splitlines()
                         if line.startswith("cpu MHz")))
    except (OSError, StopIteration, ValueError):
        pass
    return {
        "cpu": cpu, "cpu_mhz": mhz, "cores": os.cpu_count(), "load_avg": [round(x, 2) for x in os.getloadavg()],
        "kernel": platform.release(), "python": platform.python_version(), "numpy": np.__version__,
        "casadi": casadi.__version__, "cc": cc_version, "cflags": CFLAGS,
        "valgrind": _run([vg, "--version"]).stdout.strip() if vg else None,
    }


# -- the realistic state -------------------------------------------------------------------------

def modes(robot: str) -> dict:
    """The two modes' (experiment, p_ctrl mode, capture time) of a robot."""
    return MODES if meta(robot)["robot"]["family"] == "delta" else MODES_ARM


def capture_state(experiment: str, mode: float, t_capture: float, robot: str = "delta"):
    """Run `experiment` of `robot` in closed loop for t_capture seconds; return the Simulation and
    the inputs of pfc_step at its last sample (plant state, sensor value, controller state,
    reference, path tables: path_quat too for an arm)."""
    from ..sim.simulation import Simulation

    sim = Simulation({"simulation": {"duration": t_capture}}, experiment, progress=False, robot=robot)
    sim.run()
    ctrl = sim.ctrl
    if ctrl.p_ctrl[ctrl.layout.index("mode")] != mode:
        raise BenchError(f"experiment {experiment} of {robot} runs p_ctrl mode "
                         f"{ctrl.p_ctrl[ctrl.layout.index('mode')]}, expected {mode}")
    ref = np.zeros(Layout("ref", robot).size)
    ref[:3] = sim.reference.output("eta1_ref")
    values = {"q": sim.plant.input("q"), "dq": sim.plant.input("dq"), "f_meas": sim.plant.input("f_sensor"),
              "x": ctrl.state, "ref": ref, "p_ctrl": ctrl.p_ctrl, "p_robot": sim.robot.p, **sim.path.table()}
    names = [n for n, _, _ in meta(robot)["functions"]["pfc_step"]["inputs"]]
    inputs = [np.array(values[n], dtype=float).ravel() for n in names]
    # the arm's wrench sensor also reads the payload's weight: contact is the plant's f_contact
    contact = sim.plant.output("f_contact") if "f_contact" in sim.plant.output_names else inputs[names.index("f_meas")]
    if mode > 0.5 and not np.any(contact):
        raise BenchError(f"{robot} {experiment}: no contact force at t = {t_capture} s")
    return sim, names, inputs


# -- native --------------------------------------------------------------------------------------

def compile_harness(gen: FsPath, work: FsPath, opt: str = "-O2", tag: str = "") -> tuple[FsPath, float]:
    """Compile gen/pfcgen_functions.c (timed: the library's compile) and the harness with the
    library's flags, linked as two translation units (no inlining of the step into the loop)."""
    cc = os.environ.get("CC", "gcc")
    flags = [opt if f.startswith("-O") else f for f in CFLAGS]
    hobj, exe = (work / f"{n}{tag}{opt}" for n in ("harness.o", "bench_harness"))
    t0 = time.perf_counter()
    try:
        objs = compile_objects(unit_sources(gen), flags, cc, out_dir=work, tag=f"{tag}{opt}")
    except subprocess.CalledProcessError as e:
        raise BenchError(f"{e.cmd} failed") from None
    compile_s = time.perf_counter() - t0
    _run([cc, *flags, "-I", str(gen), "-c", str(HARNESS), "-o", str(hobj)])
    _run([cc, str(hobj), *map(str, objs), "-o", str(exe), "-lm"])
    return exe, compile_s


def link_harness(gen: FsPath, work: FsPath, function: str, opt: str = "-O2", tag: str = "") -> FsPath:
    """The harness for another generated function, against the objects compile_harness made
    (its unit's header declared: -DPFC_FAST_PLANT for plant_step_fast)."""
    cc = os.environ.get("CC", "gcc")
    flags = [opt if f.startswith("-O") else f for f in CFLAGS]
    sources = unit_sources(gen)
    objs = [work / f"{src.stem}{tag}{opt}.o" for src in sources]
    hobj, exe = (work / f"{n}{tag}{opt}" for n in (f"harness_{function}.o", f"bench_{function}"))
    _run([cc, *flags, *declare_flags(gen, function), f"-DBENCH_FUNCTION={function}", "-I", str(gen), "-c", str(HARNESS), "-o", str(hobj)])
    _run([cc, str(hobj), *map(str, objs), "-o", str(exe), "-lm"])
    return exe


def write_inputs(inputs, path: FsPath) -> FsPath:
    np.concatenate(inputs).astype("<f8").tofile(path)
    return path


def native(exe: FsPath, inputs_file: FsPath, n: int, repeats: int = REPEATS, runs=None) -> dict:
    """The harness run `repeats` times (n timed calls each, or the given `runs`); the run with the
    lowest median is kept."""
    runs = runs or [native_once(exe, inputs_file, n) for _ in range(repeats)]
    out = min(runs, key=lambda r: r["median_ns"])
    out["us"] = {"min": out["min_ns"] / 1e3, "median": out["median_ns"] / 1e3, "p99": out["p99_ns"] / 1e3}
    out["medians_us"] = [r["median_ns"] / 1e3 for r in runs]
    return out


def native_once(exe: FsPath, inputs_file: FsPath, n: int) -> dict:
    return json.loads(_run([str(exe), str(inputs_file), str(n), "time"]).stdout)


def callgrind(exe: FsPath, inputs_file: FsPath, n: int, work: FsPath, function: str = "pfc_step",
              robot: str = "delta") -> float | None:
    """Instructions per call of `function`: callgrind collecting only inside its C symbol
    (<robot>_<function>) and its callees."""
    vg = shutil.which("valgrind")
    if vg is None:
        return None
    out = work / f"callgrind.{exe.name}.{inputs_file.stem}.out"
    symbol = meta(robot)["functions"][function]["symbol"]
    _run([vg, "--tool=callgrind", f"--toggle-collect={symbol}", f"--callgrind-out-file={out}",
          str(exe), str(inputs_file), str(n), "count"])
    total = None
    for line in out.read_text().splitlines():
        if line.startswith(("summary:", "totals:")):
            total = int(line.split()[1])
    out.unlink()
    return None if total is None else total / n


# -- Python-side timings -------------------------------------------------------------------------

def _timer_overhead_ns() -> float:
    clock = time.perf_counter_ns
    t0 = clock()
    for _ in range(10_000):
        clock()
    return (clock() - t0) / 10_000


def runtime(sim, names, inputs, n: int, robot: str = "delta") -> dict:
    """Controller.step as the simulation calls it, reset to the captured state before each call."""
    ctrl = sim.ctrl
    v = dict(zip(names, inputs))
    q, dq, f, x0, ref = v["q"], v["dq"], v["f_meas"], v["x"], v["ref"]
    state, step, clock = ctrl.state, ctrl.step, time.perf_counter_ns
    state[:] = x0
    tau0 = step(q, dq, f, ref).copy()
    for _ in range(min(n, 1000)):
        state[:] = x0
        step(q, dq, f, ref)
    runs = []
    for _ in range(REPEATS):
        dt = np.empty(n, dtype=np.int64)
        for k in range(n):
            state[:] = x0
            t0 = clock()
            step(q, dq, f, ref)
            dt[k] = clock() - t0
        runs.append(dt)
    dt = min(runs, key=np.median)
    # Controller.step_packed: the measurements already in its one input buffer (no numpy per call)
    packed, packed_runs = ctrl.step_packed, []
    for _ in range(REPEATS):
        dt_p = np.empty(n, dtype=np.int64)
        for k in range(n):
            state[:] = x0
            t0 = clock()
            packed()
            dt_p[k] = clock() - t0
        packed_runs.append(dt_p)
    dt_p = min(packed_runs, key=np.median)
    state[:] = x0
    t0 = clock()
    for _ in range(n):  # the state evolves here, as in a loop
        step(q, dq, f, ref)
    batch = (clock() - t0) / n
    state[:] = x0
    # the bare ctypes call, inputs already in place
    fun = CFunction("pfc_step", robot)
    for buf, a in zip(fun.inputs, inputs):
        buf[:] = a
    dt_call = np.empty(n, dtype=np.int64)
    for k in range(n):
        t0 = clock()
        fun()
        dt_call[k] = clock() - t0
    return {"us": _stats(dt), "medians_us": [round(float(np.median(r)) / 1e3, 3) for r in runs],
            "packed_us": _stats(dt_p), "packed_medians_us": [round(float(np.median(r)) / 1e3, 3) for r in packed_runs],
            "batch_mean_us": round(batch / 1e3, 3), "call_only_us": _stats(dt_call),
            "tau": tau0, "outputs": [o.copy() for o in fun.outputs]}


_VM = {}


def vm_function(robot: str = "delta"):
    """The robot's pfc_step as a casadi.Function, built by codegen/ as `pfcgen generate` builds it."""
    if robot not in _VM:
        from pfcgen.codegen import step
        from pfcgen.codegen.robots import get_robot

        spec = get_robot(robot)
        f = step.step_function(spec.model, spec.nominal_q, spec.params.nominal(), prefix=spec.prefix)
        info = meta(robot)["functions"]["pfc_step"]
        sizes = [[f.name_in(i), f.size1_in(i), f.size2_in(i)] for i in range(f.n_in())], \
            [[f.name_out(i), f.size1_out(i), f.size2_out(i)] for i in range(f.n_out())]
        if f.name() != info["symbol"] or sizes != (info["inputs"], info["outputs"]):
            raise BenchError(f"codegen/ and {robot_dir(robot)} disagree on pfc_step's inputs or outputs: "
                             "regenerate and rebuild (`make generate build`)")
        _VM[robot] = f
    return _VM[robot]


def vm(inputs, n: int, n_buffer: int, robot: str = "delta") -> dict:
    f = vm_function(robot)
    clock = time.perf_counter_ns
    out = f(*inputs)
    outputs = [np.asarray(o, dtype=float).ravel(order="F") for o in out]
    dt = np.empty(n, dtype=np.int64)
    for k in range(n):
        t0 = clock()
        f(*inputs)
        dt[k] = clock() - t0
    result = {"us": _stats(dt), "outputs": outputs}
    if hasattr(f, "buffer"):
        buf, evaluate = f.buffer()
        args = [np.array(a, dtype=float) for a in inputs]
        res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a))
        for i, r in enumerate(res):
            buf.set_res(i, memoryview(r))
        dt = np.empty(n_buffer, dtype=np.int64)
        for k in range(n_buffer):
            t0 = clock()
            evaluate()
            dt[k] = clock() - t0
        result["buffer_us"] = _stats(dt)
        result["buffer_outputs"] = [r.copy() for r in res]
    return result


def numpy_note(robot: str) -> str | None:
    """Why a robot has no numpy step timing (None: it has one): an arm's needs Pinocchio, and the
    numpy oracle's extra output of a 7-joint arm is a joint angle (not the arm angle)."""
    info = meta(robot)
    family = info["robot"]["family"]
    if family == "delta":
        return None
    if info.get("redundancy") and info["redundancy"]["kind"] != "joint":
        return f"not available for {robot}: the numpy oracle's extra output is a joint angle, not the arm angle"
    try:
        import pinocchio  # noqa: F401
    except ModuleNotFoundError:
        return f"not available for {family}: the arm's numpy step needs pinocchio (pip install pin)"
    return None


def numpy_step(sim, names, inputs, n: int, robot: str = "delta") -> dict | None:
    """The independent numpy step at the captured inputs: NumpyStep (the DELTA) or NumpyArmStep
    (an arm: numpy with Pinocchio's M, h, FK, J, J-dot dq)."""
    if numpy_note(robot):
        return None
    v = dict(zip(names, inputs))
    if meta(robot)["robot"]["family"] == "delta":
        from ..oracles.delta import NumpyStep

        ns = NumpyStep(sim.path, v["p_ctrl"], v["p_robot"])
    else:
        from ..oracles.arm import NumpyArmStep

        ns = NumpyArmStep(sim.path, v["p_ctrl"], v["p_robot"], robot)
    args = (v["q"], v["dq"], v["f_meas"], v["x"], v["ref"])
    out = ns.step(*(a.copy() for a in args))
    outputs = [np.asarray(o, dtype=float).ravel() for o in out]
    clock = time.perf_counter_ns
    dt = np.empty(n, dtype=np.int64)
    for k in range(n):
        t0 = clock()
        ns.step(*args)
        dt[k] = clock() - t0
    return {"us": _stats(dt), "outputs": outputs}


def pinocchio_terms(names, inputs, n: int, robot: str) -> dict | None:
    """The part of NumpyArmStep.step that Pinocchio computes (NumpyArm.terms: FK, J local world
    aligned, J-dot dq, M by crba, h by nonLinearEffects, g) at the captured state, timed alone.
    None without Pinocchio (a test dependency)."""
    try:
        from ..oracles.arm import NumpyArm
        arm = NumpyArm(dict(zip(names, inputs))["p_robot"], robot)
    except ModuleNotFoundError:
        return None
    v = dict(zip(names, inputs))
    q, dq = v["q"], v["dq"]
    arm.terms(q, dq)
    clock = time.perf_counter_ns
    dt = np.empty(n, dtype=np.int64)
    for k in range(n):
        t0 = clock()
        arm.terms(q, dq)
        dt[k] = clock() - t0
    return {"us": _stats(dt)}


# -- simulation ----------------------------------------------------------------------------------

def _per_call_us(fun, n=2000) -> float:
    clock, best = time.perf_counter_ns, float("inf")
    for _ in range(REPEATS):
        t0 = clock()
        for _ in range(n):
            fun()
        best = min(best, (clock() - t0) / n / 1e3)
    return best


def simulation(experiment: str, repeats: int, plant_exe: FsPath | None = None, work: FsPath | None = None,
               robot: str = "delta", fast_exe: FsPath | None = None) -> dict:
    """Real-time factor of the full experiment, and where a loop iteration's time goes; with
    fast_exe also plant_step_fast's instructions at the same inputs (the same signature)."""
    from ..sim.simulation import Simulation

    walls = []
    for _ in range(repeats):
        sim = Simulation({}, experiment, progress=False, robot=robot)
        t0 = time.perf_counter()
        log = sim.run()
        walls.append(time.perf_counter() - t0)
    n = len(log["t"])
    simulated = n * sim.Ts
    wall = min(walls)
    ctrl, plant, ref = sim.ctrl, sim.plant, sim.reference
    f = plant.input("f_sensor").copy()
    ref_vec = np.zeros(Layout("ref", robot).size)
    ref_vec[:3] = ref.output("eta1_ref")
    q, dq, x0 = plant.input("q").copy(), plant.input("dq").copy(), ctrl.state.copy()

    def step():
        ctrl.step(q, dq, f, ref_vec)
    per_step = {"plant_step": _per_call_us(plant), "pfc_reference": _per_call_us(ref),
                "Controller.step": _per_call_us(step)}
    ctrl.state[:] = x0
    plant_native = {}
    if plant_exe is not None:
        infile = write_inputs([a.copy() for a in plant.inputs], work / f"plant_{experiment}.bin")
        plant_native = {"plant_step_native_us": native(plant_exe, infile, 5000)["us"],
                        "plant_step_callgrind_instructions": callgrind(plant_exe, infile, 10, work, "plant_step", robot),
                        "plant_step_sx_ops": meta(robot)["functions"]["plant_step"]["sx_ops"]}
        if fast_exe is not None:
            plant_native["plant_step_fast_callgrind_instructions"] = callgrind(fast_exe, infile, 10, work,
                                                                               "plant_step_fast", robot)
    loop = wall / n * 1e6
    per_step["rest of the loop (logging, copies, progress)"] = loop - sum(per_step.values())
    return {"realtime_factor": round(simulated / wall, 2), "realtime_factor_median": round(simulated / float(np.median(walls)), 2),
            "simulated_s": simulated, "wall_s": [round(w, 4) for w in walls],
            "loop_us_per_step": round(loop, 3), "profile_us_per_step": {k: round(v, 3) for k, v in per_step.items()},
            **plant_native}


# -- the C engine: a whole run in one call into C (sim/c_engine.py) ------------------------------

def engine_comparison(robot: str = "delta", repeats: int = REPEATS, experiments=None) -> dict:
    """Real-time factor of Simulation.run with the Python loop and with the C engine, per experiment:
    `repeats` runs of each, interleaved (a burst of load hits both); wall time of run() alone (the
    setup excluded, as in simulation()); the largest difference of the two logs. For a robot with
    plant_step_fast also "c_fast": the C engine on the fast plant ([plant] integrator = "fast"), with
    the largest deviation of its q and tool position from the RK4 plant's run."""
    from ..sim.simulation import Simulation

    variants = {"python": ("python", {}), "c": ("c", {})}
    if "plant_step_fast" in meta(robot)["functions"]:
        variants["c_fast"] = ("c", {"plant": {"integrator": "fast"}})
    out = {}
    for key, (experiment, _, _) in (experiments or modes(robot)).items():
        walls = {v: [] for v in variants}
        logs = {}
        for _ in range(repeats):
            for v, (engine, cfg) in variants.items():
                sim = Simulation(cfg, experiment, progress=False, robot=robot, engine=engine)
                t0 = time.perf_counter()
                logs[v] = sim.run()
                walls[v].append(time.perf_counter() - t0)
        simulated = len(logs["c"]["t"]) * sim.Ts
        r = {"simulated_s": simulated, "runs": repeats}
        for engine, w in walls.items():
            w = np.array(w)
            r[engine] = {"realtime_factor": round(simulated / float(w.min()), 2),
                         "realtime_factor_median": round(simulated / float(np.median(w)), 2),
                         "wall_s": {"min": round(float(w.min()), 4), "median": round(float(np.median(w)), 4),
                                    "p99": round(float(np.percentile(w, 99, method="higher")), 4)}}
        r["speedup"] = round(r["c"]["realtime_factor"] / r["python"]["realtime_factor"], 2)
        r["max_abs_log_diff"] = max(float(np.max(np.abs(np.asarray(logs["python"][k], float) -
                                                        np.asarray(logs["c"][k], float))))
                                    for k in ("q", "dq", "tau", "f_meas", "f_contact", "eta1", "xi1", "xi3"))
        if "c_fast" in logs:
            r["fast_vs_rk4_max_abs_q"] = float(np.max(np.abs(logs["c_fast"]["q"] - logs["c"]["q"])))
            tool = {v: np.array([sim.robot.fk(q) for q in logs[v]["q"]]) for v in ("c", "c_fast")}
            r["fast_vs_rk4_max_tool_m"] = float(np.max(np.linalg.norm(tool["c_fast"] - tool["c"], axis=1)))
        out[key] = r
    return out


def sweep_run_split(runs: int = 10, study_file=None) -> dict:
    """Where a sweep run's time goes, per engine: median setup (Simulation(...)) and run() of
    `runs` runs spread over the shipped Monte Carlo study, one after the other in this process."""
    from ..sim.simulation import Simulation
    from .sweep import SHIPPED_MONTE_CARLO, load_study
    from .sweep_metrics import metrics_of

    study = load_study(study_file or SHIPPED_MONTE_CARLO)
    picked = study.runs[::max(1, len(study.runs) // runs)][:runs]
    out = {"runs": len(picked), "load_avg": [round(x, 2) for x in os.getloadavg()]}
    for engine in ("c", "python"):
        setup, run = [], []
        for r in picked:
            t0 = time.perf_counter()
            sim = Simulation(r.cfg, study.experiment, progress=False, engine=engine)
            t1 = time.perf_counter()
            metrics_of(sim.run(), study.metrics)
            setup.append(t1 - t0)
            run.append(time.perf_counter() - t1)
        out[engine] = {"setup_s": round(float(np.median(setup)), 4), "run_s": round(float(np.median(run)), 4)}
    return out


def sweep_line(sw: dict) -> str:
    """The table's line of sweep.throughput (pfcgen bench --sweep)."""
    engine = f", engine {sw['engine']}" if "engine" in sw else ""
    return (f"sweep throughput ({sw['runs']} runs of {FsPath(sw['study']).name}{engine}): " +
            ", ".join(f"{sw['runs_per_s'][n]:.2f} runs/s with {n} worker{'s' if n != '1' else ''}"
                      for n in sw["runs_per_s"]))


def engine_rows(result: dict) -> list[str]:
    """The table's lines of engine_comparison (one robot)."""
    e = result.get("engine")
    if not e:
        return []
    lines = [f"{'whole run (real-time factor, best / median)':44s} {'free_space':>18s} {'compliance':>18s}"]
    for engine, label in (("python", "Python loop (engine python)"), ("c", "C engine (engine c, one call)"),
                          ("c_fast", "C engine, fast plant (integrator fast)")):
        if engine not in e["free_space"]:
            continue
        cells = [f"{e[k][engine]['realtime_factor']:.1f} / {e[k][engine]['realtime_factor_median']:.1f}x"
                 for k in MODES]
        lines.append(f"{'  ' + label:44s} {cells[0]:>18s} {cells[1]:>18s}")
    lines.append(f"{'  C engine / Python loop':44s} {e['free_space']['speedup']:>17.1f}x {e['compliance']['speedup']:>17.1f}x")
    lines.append(f"{'  max |log difference|':44s} {e['free_space']['max_abs_log_diff']:>18.1e} "
                 f"{e['compliance']['max_abs_log_diff']:>18.1e}")
    if "fast_vs_rk4_max_abs_q" in e["free_space"]:
        lines.append(f"{'  fast plant: max |q - q of RK4| (m)':44s} {e['free_space']['fast_vs_rk4_max_abs_q']:>18.1e} "
                     f"{e['compliance']['fast_vs_rk4_max_abs_q']:>18.1e}")
        lines.append(f"{'  fast plant: max |y - y of RK4| (tool, m)':44s} "
                     f"{e['free_space']['fast_vs_rk4_max_tool_m']:>18.1e} {e['compliance']['fast_vs_rk4_max_tool_m']:>18.1e}")
    return lines


# -- build ---------------------------------------------------------------------------------------

def build_time(work: FsPath, robot: str = "delta") -> dict:
    """`make clean && make build` of one robot: `pfcgen generate` and `pfcgen build` as fresh processes."""
    gen = work / "clean_build"
    env = dict(os.environ, PFCGEN_GENERATED=str(gen))
    times = {}
    for cmd in ("generate", "build"):
        t0 = time.perf_counter()
        _run([sys.executable, "-m", "pfcgen.runtime.tools.cli", cmd, "--robot", robot], env=env)
        times[cmd] = time.perf_counter() - t0
    return {"build_s": round(times["generate"] + times["build"], 3), "generate_s": round(times["generate"], 3),
            "compile_s": round(times["build"], 3)}


def generate_without_cse(out: FsPath, robot: str = "delta") -> float:
    """Generate once with CasADi's cse option off (codegen/functions.py OPTIONS patched in-process)."""
    from pfcgen.codegen import functions as cfun
    from pfcgen.codegen.generate import generate
    from pfcgen.codegen.robots import get_robot

    saved = dict(cfun.OPTIONS)
    cfun.OPTIONS["cse"] = False
    try:
        t0 = time.perf_counter()
        generate(out, get_robot(robot), verbose=False)
        return time.perf_counter() - t0
    finally:
        cfun.OPTIONS.clear()
        cfun.OPTIONS.update(saved)


# -- the whole run -------------------------------------------------------------------------------

def _max_diff(a, b) -> float:
    return float(max(np.max(np.abs(np.asarray(x) - np.asarray(y))) for x, y in zip(a, b)))


def run(quick: bool = False, log=print, robots=ROBOTS) -> dict:
    """Every robot in `robots` benchmarked in one run (one after the other, same machine)."""
    robots = list(dict.fromkeys(robots))  # in order, each once
    q = 1 if quick else 0
    count = {k: v[q] for k, v in COUNTS.items()}
    for robot in robots:
        meta(robot)  # a robot that is not generated fails here, before any timing
    command = "pfcgen bench" + "".join(f" --robot {r}" for r in robots if list(robots) != list(ROBOTS)) + \
        (" --quick" if quick else "")
    result = {"command": command, "quick": quick, "machine": machine_info(),
              "method": {
                  "native": f"C harness, clock_gettime(CLOCK_MONOTONIC) around each of {count['native']} calls "
                            "(one clock read included in each sample: timer_ns), best of "
                            f"{NATIVE_REPEATS} runs by median (the modes interleaved); batch_mean_us: one clock "
                            "pair around all calls",
                  "runtime": f"Controller.step, time.perf_counter_ns around each of {count['runtime']} calls "
                             f"(timer overhead included: timer_ns), best of {REPEATS} runs by median",
                  "vm": f"pfc_step(*numpy arrays) in CasADi's VM, {count['vm']} calls; vm_buffer_us: "
                        f"Function.buffer(), {count['vm_buffer']} calls",
                  "numpy": f"NumpyStep.step (the DELTA) or NumpyArmStep.step (an arm), {count['numpy']} calls; "
                           f"pinocchio_us: the arm's FK, J, J-dot dq, M, h in Pinocchio alone, {count['numpy']} calls",
                  "callgrind": f"valgrind --tool=callgrind --toggle-collect=<robot>_pfc_step, {count['callgrind']} calls",
                  "sim": f"Simulation.run of the whole experiment, progress off, best of {count['sim_repeats']}; "
                         "profile: per-call cost of each part at the final state, the rest by difference",
                  "state": "the inputs of pfc_step at the last sample of a closed-loop simulation of the robot's "
                           "experiment (capture time in <mode>.state.t), the same in every call",
              },
              "timer_ns": {"python_perf_counter_ns": round(_timer_overhead_ns(), 1)},
              "robots": {}}
    with tempfile.TemporaryDirectory(prefix="pfcgen_bench_") as tmp:
        for robot in robots:
            work = FsPath(tmp) / robot
            work.mkdir()
            result["robots"][robot] = bench_robot(robot, quick, count, work, result["timer_ns"],
                                                  lambda msg, r=robot: log(f"bench {r}: {msg}"))
    result["machine"]["load_avg_end"] = [round(x, 2) for x in os.getloadavg()]  # a shared machine's load drifts
    result["targets"] = [{**t, "name": f"{robot}.{t['name']}", "robot": robot}
                         for robot, r in result["robots"].items() for t in r["targets"]]
    return result


def bench_robot(robot: str, quick: bool, count: dict, work: FsPath, timer_ns: dict, log=print) -> dict:
    """One robot's fields: free_space, compliance, build_s, opt_levels, cse (full run), targets."""
    gen = robot_dir(robot)
    m = meta(robot)
    result = {"robot": robot, "family": m["robot"]["family"], "m": m["robot"]["m"], "m_r": m["robot"]["m_r"],
              "symbol": m["functions"]["pfc_step"]["symbol"], "generated_dir": str(gen)}
    log("clean generate + build ...")
    result.update(build_time(work, robot))
    captured = {}
    for key, (experiment, mode, t_capture) in modes(robot).items():
        log(f"state of {experiment} at t = {t_capture} s ...")
        sim, names, inputs = capture_state(experiment, mode, t_capture, robot)
        captured[key] = (sim, names, inputs, write_inputs(inputs, work / f"inputs_{key}.bin"))
    log("native (-O2) ...")
    exe, compile_s = compile_harness(gen, work, "-O2")
    plant_exe = link_harness(gen, work, "plant_step")
    fast_exe = link_harness(gen, work, "plant_step_fast") if "plant_step_fast" in m["functions"] else None
    native_runs = {key: [] for key in captured}
    for _ in range(NATIVE_REPEATS):  # the modes interleaved, so that a burst of load hits one run, not all
        for key, c in captured.items():
            native_runs[key].append(native_once(exe, c[3], count["native"]))
    native_outputs = {}
    for key, c in captured.items():
        result[key], native_outputs[key] = _bench_mode(robot, key, c, exe, (plant_exe, fast_exe), native_runs[key],
                                                       count, work, timer_ns, log)
    log("whole runs: Python loop and C engine ...")
    result["engine"] = engine_comparison(robot, count["sim_repeats"])
    for key, e in result["engine"].items():
        result[key]["engine_realtime_factor"] = {k: e[k]["realtime_factor"] for k in ("python", "c", "c_fast") if k in e}
    result["opt_levels"] = _opt_levels(robot, quick, result, captured, exe, compile_s, count, work, log)
    if not quick:
        result["cse"] = _cse_on_off(robot, result, captured, compile_s, native_outputs, count, work, log)
    if "plant_step_fast" in m["functions"] and m["robot"]["family"] == "delta":  # the notch plant's rows
        from .bench_plant import compare

        result["fast_plant"] = compare(work / "fast_plant", robot, quick, log=log)
    result["targets"] = targets(result)
    return result


def _bench_mode(robot, key, captured, exe, plant_exes, native_runs, count, work, timer_ns, log) -> tuple[dict, list]:
    """One mode's fields (free_space or compliance) at its captured state: native, runtime, VM and
    numpy side by side, callgrind, the SX operations, the closed-loop simulation, the differences
    to the native outputs; and the native outputs."""
    sim, names, inputs, infile = captured
    m = meta(robot)
    r = {}
    nat = native(exe, infile, count["native"], runs=native_runs)
    timer_ns["clock_gettime"] = nat["timer_ns"]
    r["native_us"] = nat["us"]
    r["native_batch_mean_us"] = round(nat["batch_mean_ns"] / 1e3, 3)
    r["native_medians_us"] = nat["medians_us"]
    log(f"{key}: runtime, vm, numpy ...")
    rt = runtime(sim, names, inputs, count["runtime"], robot)
    r["runtime_us"] = rt["us"]
    r["runtime_batch_mean_us"] = rt["batch_mean_us"]
    r["runtime_medians_us"] = rt["medians_us"]
    r["runtime_call_only_us"] = rt["call_only_us"]
    r["runtime_packed_us"] = rt["packed_us"]
    r["runtime_packed_medians_us"] = rt["packed_medians_us"]
    v = vm(inputs, count["vm"], count["vm_buffer"], robot)
    r["vm_us"] = v["us"]
    r["vm_buffer_us"] = v.get("buffer_us")
    npy = numpy_step(sim, names, inputs, count["numpy"], robot)
    r["numpy_us"] = npy["us"] if npy else None
    if numpy_note(robot):
        r["numpy_note"] = numpy_note(robot)
    if m["robot"]["family"] != "delta":  # of the arm's numpy step: Pinocchio's part alone
        pin_terms = pinocchio_terms(names, inputs, count["numpy"], robot)
        r["pinocchio_us"] = pin_terms["us"] if pin_terms else None
    log(f"{key}: callgrind ...")
    r["callgrind_instructions"] = callgrind(exe, infile, count["callgrind"], work, robot=robot)
    info = m["functions"]["pfc_step"]  # the branch this mode takes (sx_ops_rare: non-finite input)
    r["sx_ops"] = info.get("sx_ops_compliance", info["sx_ops"]) if modes(robot)[key][1] > 0.5 else info["sx_ops"]
    r["sx_ops_rare"] = info.get("sx_ops_rare")
    log(f"{key}: closed-loop simulation ...")
    s = simulation(modes(robot)[key][0], count["sim_repeats"], plant_exes[0], work, robot, plant_exes[1])
    r["sim_realtime_factor"] = s["realtime_factor"]
    r["sim"] = s
    # every implementation computes the same step at the same inputs
    ref_out = nat["outputs"]
    r["max_abs_diff_vs_native"] = {
        "runtime": _max_diff(rt["outputs"], ref_out), "vm": _max_diff(v["outputs"], ref_out),
        **({"vm_buffer": _max_diff(v["buffer_outputs"], ref_out)} if "buffer_outputs" in v else {}),
        **({"numpy_tau": _max_diff(npy["outputs"][:1], ref_out[:1]),
            "numpy_x_next": _max_diff(npy["outputs"][1:2], ref_out[1:2])} if npy else {})}
    x = Layout("x", robot).as_dict(inputs[names.index("x")])
    r["state"] = {"t": modes(robot)[key][2], "q": inputs[names.index("q")].tolist(),
                  "f_meas": inputs[names.index("f_meas")].tolist(),
                  "theta_star": x["theta_star"], "eta1": x["eta1"], "tau": nat["outputs"][0]}
    if "rot_error" in Layout("diag", robot).entries:
        r["state"]["rot_error"] = float(nat["outputs"][2][Layout("diag", robot).index("rot_error")])
    return r, ref_out


def _opt_levels(robot, quick, result, captured, exe, compile_s, count, work, log) -> dict:
    """Compile time, native time and instructions of the step per optimisation level (-O2 only when quick)."""
    gen = robot_dir(robot)
    levels, opt_exes = {"-O2": compile_s}, {"-O2": exe}
    if not quick:
        for opt in OPT_LEVELS:
            if opt in levels:
                continue
            log(f"{opt} ...")
            opt_exes[opt], levels[opt] = compile_harness(gen, work, opt)
    out = {}
    for opt in sorted(levels):
        entry = {"compile_s": round(levels[opt], 3)}
        for key, (_, _, _, infile) in captured.items():
            if opt == "-O2":
                entry[key] = {"native_us": result[key]["native_us"],
                              "callgrind_instructions": result[key]["callgrind_instructions"]}
            else:
                entry[key] = {"native_us": native(opt_exes[opt], infile, count["opt_native"])["us"],
                              "callgrind_instructions": callgrind(opt_exes[opt], infile, count["callgrind"], work,
                                                                  robot=robot)}
        out[opt] = entry
    return out


def _cse_on_off(robot, result, captured, compile_s, native_outputs, count, work, log) -> dict:
    """Generate time, compile time, C size, native time, SX operations and instructions with
    CasADi's common subexpression elimination on and off."""
    from pfcgen.codegen.generate import generate
    from pfcgen.codegen.robots import get_robot

    log("cse off ...")
    gen = robot_dir(robot)
    t_off = generate_without_cse(work / "no_cse", robot)
    gen_off = work / "no_cse" / robot
    t0 = time.perf_counter()
    generate(work / "with_cse", get_robot(robot), verbose=False)
    t_on = time.perf_counter() - t0
    exe_off, compile_off = compile_harness(gen_off, work, "-O2", tag="_nocse")
    meta_off = json.loads((gen_off / f"{robot}_meta.json").read_text())
    cse = {"on": {"generate_s": round(t_on, 3), "compile_s": round(compile_s, 3),
                  "c_bytes": sum(src.stat().st_size for src in unit_sources(gen))},
           "off": {"generate_s": round(t_off, 3), "compile_s": round(compile_off, 3),
                   "c_bytes": sum(src.stat().st_size for src in unit_sources(gen_off))}}
    for key, (_, _, _, infile) in captured.items():
        cse["on"][key] = {"native_us": result[key]["native_us"], "sx_ops": result[key]["sx_ops"],
                          "callgrind_instructions": result[key]["callgrind_instructions"]}
        nat = native(exe_off, infile, count["opt_native"])
        cse["off"][key] = {"native_us": nat["us"], "sx_ops": meta_off["functions"]["pfc_step"]["sx_ops"],
                           "callgrind_instructions": callgrind(exe_off, infile, count["callgrind"], work,
                                                               robot=robot),
                           "max_abs_diff_vs_cse_on": _max_diff(nat["outputs"], native_outputs[key])}
    return cse


def targets(result: dict) -> list[dict]:
    """One robot's targets (its family's), met or missed."""
    family = target_family(result)
    out = []
    for key in MODES:
        r = result[key]
        values = {"native_median_us": r["native_us"]["median"], "runtime_median_us": r["runtime_us"]["median"],
                  "runtime_packed_median_us": r["runtime_packed_us"]["median"],
                  "callgrind_instructions": r["callgrind_instructions"] or float("inf"),
                  "vm_over_runtime": r["vm_us"]["median"] / r["runtime_us"]["median"],
                  "sim_realtime_factor": r["sim_realtime_factor"]}
        for name, what, unit, target, at_most in TARGETS[family]:
            out.append(_target(f"{key}.{name}", f"{what} ({key})", unit, values[name], target, at_most))
    out.append(_target("build_s", "clean generate + build", "s", result["build_s"], BUILD_TARGET_S[family], True))
    return out


def _target(name, what, unit, value, target, at_most) -> dict:
    met = value <= target if at_most else value >= target
    factor = value / target if at_most else target / value  # > 1: how many times too slow
    return {"name": name, "what": what, "unit": unit, "value": round(value, 3), "target": target,
            "at_most": at_most, "met": met,
            "missed_by": None if met else f"{factor:.2f}x ({'over' if at_most else 'under'} by "
                                          f"{abs(value - target):.3g} {unit})"}


# -- output --------------------------------------------------------------------------------------

def _fmt_stats(s) -> str:
    return "n/a" if s is None else f"{s['min']:.2f} / {s['median']:.2f} / {s['p99']:.2f}"


def _target_text(family: str, name: str) -> str:
    for n, _, unit, target, at_most in TARGETS[family]:
        if n == name:
            what = {"native_median_us": "us median", "runtime_median_us": "us median",
                    "runtime_packed_median_us": "us median", "callgrind_instructions": "instructions",
                    "vm_over_runtime": "x runtime", "sim_realtime_factor": "x"}[name]
            return f"{'<=' if at_most else '>='} {target:g}{'' if what.startswith('x') else ' '}{what}"
    return ""


def table(result: dict) -> str:
    """The text report: one section per robot (the same rows for each), then, for several
    robots, the medians side by side."""
    mach = result["machine"]
    lines = [f"{result['command']}  on {mach['cpu']}, {mach['cores']} cores (load {mach['load_avg'][0]}), "
             f"{mach['cc']}, CasADi {mach['casadi']}, Python {mach['python']}"]
    robots = result["robots"]
    for name, r in robots.items():
        if len(robots) > 1:
            lines += ["", f"== {name}: {r['family']}, m = {r['m']}, m_r = {r['m_r']}, C symbol {r['symbol']} =="]
        lines += robot_table(r)
    if len(robots) > 1:
        lines += ["", *side_by_side(robots)]
    if "sweep" in result:  # pfcgen bench --sweep
        lines += ["", sweep_line(result["sweep"])]
        if "sweep_python" in result:
            lines.append(sweep_line(result["sweep_python"]))
    if load_line(result):
        lines += ["", load_line(result)]
    return "\n".join(lines)


def robot_table(result: dict) -> list[str]:
    fam = target_family(result)
    fs, cp = result["free_space"], result["compliance"]
    lines = ["", f"{'pfc_step':34s} {'free_space':>24s} {'compliance':>24s}   target",
             f"{'  (min / median / p99, us)':34s}"]
    rows = [("native C (-O2)", "native_us", _target_text(fam, "native_median_us")),
            ("runtime Controller.step (ctypes)", "runtime_us", _target_text(fam, "runtime_median_us")),
            ("runtime Controller.step_packed", "runtime_packed_us", _target_text(fam, "runtime_packed_median_us")),
            ("  bare ctypes call", "runtime_call_only_us", ""),
            ("CasADi VM call", "vm_us", _target_text(fam, "vm_over_runtime")),
            ("CasADi VM Function.buffer()", "vm_buffer_us", "")]
    if fs.get("numpy_note"):
        rows += [(f"numpy: {fs['numpy_note']}", None, "")]
    elif fam == "delta":
        rows += [("numpy NumpyStep.step", "numpy_us", "")]
    else:
        rows += [("numpy NumpyArmStep.step", "numpy_us", "")]
    if fs.get("pinocchio_us") is not None:
        rows += [("  of it Pinocchio FK, J, Jdot dq, M, h", "pinocchio_us", "")]
    for label, key, tgt in rows:
        if key is None:
            lines.append(label)
            continue
        lines.append(f"{label:34s} {_fmt_stats(fs.get(key)):>24s} {_fmt_stats(cp.get(key)):>24s}   {tgt}")
    ratio = [r["vm_us"]["median"] / r["runtime_us"]["median"] for r in (fs, cp)]
    lines.append(f"{'VM / runtime (medians)':34s} {ratio[0]:>23.1f}x {ratio[1]:>23.1f}x")

    def num(r, key, fmt):
        return "n/a" if r.get(key) is None else format(r[key], fmt)
    sim_target = _target_text(fam, "sim_realtime_factor")
    instr_target = _target_text(fam, "callgrind_instructions")
    lines += [f"{'callgrind instructions / step':34s} {num(fs, 'callgrind_instructions', ',.0f'):>24s} "
              f"{num(cp, 'callgrind_instructions', ',.0f'):>24s}" + (f"   {instr_target}" if instr_target else ""),
              f"{'SX operations':34s} {fs['sx_ops']:>24,d} {cp['sx_ops']:>24,d}",
              f"{'simulation real-time factor':34s} {fs['sim_realtime_factor']:>23.1f}x "
              f"{cp['sim_realtime_factor']:>23.1f}x" + (f"   {sim_target}" if sim_target else ""),
              f"{'  loop us/step (plant_step)':34s} "
              f"{fs['sim']['loop_us_per_step']:>13.1f} ({fs['sim']['profile_us_per_step']['plant_step']:>6.1f}) "
              f"{cp['sim']['loop_us_per_step']:>15.1f} ({cp['sim']['profile_us_per_step']['plant_step']:>6.1f})",
              *(f"  {key} loop, us/step: " + ", ".join(f"{k} {v:.1f}" for k, v in result[key]["sim"]["profile_us_per_step"].items())
                + (f"; plant_step in C {result[key]['sim']['plant_step_native_us']['median']:.1f} us, "
                   f"{result[key]['sim']['plant_step_callgrind_instructions'] or 0:,.0f} instructions"
                   if "plant_step_native_us" in result[key]["sim"] else "")
                for key in MODES),
              f"clean generate + build: {result['build_s']:.2f} s (generate {result['generate_s']:.2f} s, "
              f"compile {result['compile_s']:.2f} s)   target <= {BUILD_TARGET_S[fam]:g} s"]
    lines += ["", *engine_rows(result)] if result.get("engine") else []
    lines += ["", f"{'flags':14s} {'compile s':>9s} {'native free_space':>22s} {'native compliance':>22s} "
              f"{'instr fs':>9s} {'instr cp':>9s}"]
    for opt, e in result["opt_levels"].items():
        lines.append(f"{opt:14s} {e['compile_s']:>9.2f} {_fmt_stats(e['free_space']['native_us']):>22s} "
                     f"{_fmt_stats(e['compliance']['native_us']):>22s} "
                     f"{num(e['free_space'], 'callgrind_instructions', '.0f'):>9s} "
                     f"{num(e['compliance'], 'callgrind_instructions', '.0f'):>9s}")
    if "cse" in result:
        for k in ("on", "off"):
            e = result["cse"][k]
            lines.append(f"{'-O2 cse ' + k:14s} {e['compile_s']:>9.2f} {_fmt_stats(e['free_space']['native_us']):>22s} "
                         f"{_fmt_stats(e['compliance']['native_us']):>22s} "
                         f"{num(e['free_space'], 'callgrind_instructions', '.0f'):>9s} "
                         f"{num(e['compliance'], 'callgrind_instructions', '.0f'):>9s}"
                         f"   sx_ops {e['free_space']['sx_ops']}, generate {e['generate_s']:.2f} s, "
                         f"C {e['c_bytes'] / 1e3:.0f} kB")
    if "fast_plant" in result:
        from .bench_plant import table as fast_plant_table

        lines += fast_plant_table(result["fast_plant"])
    lines += ["", "targets:"]
    for t in result["targets"]:
        status = "met" if t["met"] else f"MISSED by {t['missed_by']}"
        lines.append(f"  {t['what']:50s} {t['value']:>10.3f} {t['unit']:2s} "
                     f"({'<=' if t['at_most'] else '>='} {t['target']:g})  {status}")
    return lines


def side_by_side(robots: dict) -> list[str]:
    """Medians of every robot and mode in one table (us unless stated)."""
    cols = [(name, key) for name in robots for key in MODES]
    short = {"free_space": "fs", "compliance": "cp"}
    head = "".join(f"{name + ' ' + short[key]:>13s}" for name, key in cols)
    lines = [f"{'side by side (medians, us)':34s}{head}"]

    def row(label, get, fmt):
        cells = []
        for name, key in cols:
            v = get(robots[name], robots[name][key])
            cells.append(f"{'n/a' if v is None else format(v, fmt):>13s}")
        lines.append(f"{label:34s}" + "".join(cells))
    med = lambda k: (lambda R, r: None if r.get(k) is None else r[k]["median"])
    row("native C (-O2)", med("native_us"), ".2f")
    row("runtime Controller.step", med("runtime_us"), ".2f")
    row("CasADi VM call", med("vm_us"), ".1f")
    row("CasADi VM Function.buffer()", med("vm_buffer_us"), ".2f")
    row("numpy step", med("numpy_us"), ".0f")
    row("callgrind instructions / step", lambda R, r: r["callgrind_instructions"], ",.0f")
    row("SX operations", lambda R, r: r["sx_ops"], ",d")
    for role in ("plant_step", "plant_step_fast"):  # at the mode's final state of its simulation
        row(f"{role} callgrind instructions", lambda R, r, k=f"{role}_callgrind_instructions": r["sim"].get(k), ",.0f")
    row("simulation real-time factor (x)", lambda R, r: r["sim_realtime_factor"], ".1f")
    for engine in ("python", "c", "c_fast"):  # engine_comparison: the whole run, each engine
        row(f"  whole run, engine {engine} (x)",
            lambda R, r, e=engine: r.get("engine_realtime_factor", {}).get(e), ".1f")
    row("clean generate + build (s)", lambda R, r: R["build_s"], ".1f")
    missed = [f"{name}.{t['name']}" for name, R in robots.items() for t in R["targets"] if not t["met"]]
    lines.append("targets missed: " + (", ".join(missed) if missed else "none"))
    return lines


def load_line(result: dict) -> str:
    mach = result["machine"]
    end = mach.get("load_avg_end")
    return f"load average (1, 5, 15 min): {mach['load_avg']} at the start, {end} at the end" if end else ""


def _cmd_bench(args):
    robots = args.robot or list(ROBOTS)
    result = run(quick=args.quick, log=(lambda *a: print(*a, file=sys.stderr, flush=True)), robots=robots)
    if args.sweep:
        from .sweep import throughput

        print("bench: sweep throughput with 1 and 2 workers ...", file=sys.stderr, flush=True)
        result["sweep"] = throughput(runs=20 if args.quick else 60)  # the C engine, the sweeps' default
        print("bench: the same with the Python loop ...", file=sys.stderr, flush=True)
        result["sweep_python"] = throughput(runs=20 if args.quick else 60, engine="python")
    if args.json:
        print(json.dumps(result, indent=1, default=_json_default))
    else:
        print(table(result))
    if args.out:
        FsPath(args.out).write_text(json.dumps(result, indent=1, default=_json_default) + "\n")
    return 0


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def add_parser(sub) -> None:
    b = sub.add_parser("bench", help="time the control step (native C, ctypes runtime, CasADi VM, numpy), "
                       "instruction counts, simulation speed and build time")
    b.add_argument("--json", action="store_true", help="print the results as JSON on stdout (progress on stderr)")
    b.add_argument("--quick", action="store_true", help="fewer calls, no -O1/-O3 or cse comparison (a smoke run)")
    b.add_argument("--robot", action="append", metavar="NAME",
                   help=f"a generated robot to time; repeat for several (default: {' '.join(ROBOTS)}, side by side)")
    b.add_argument("--out", help="also write the JSON to this file")
    b.add_argument("--sweep", action="store_true", help="also the sweep's throughput (runs/s) on a local Dask "
                   "cluster of 1 and 2 workers (pfcgen sweep; about a minute)")
    b.set_defaults(func=_cmd_bench)
