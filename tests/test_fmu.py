"""`pfcgen fmu`: the controller and the plant as FMI 2.0 / 3.0 co-simulation FMUs, imported in FMPy.

A closed loop of the two FMUs, stepped manually at 1 ms (controller first, its tau into the plant
in the same communication step), reproduces `Simulation(...).run()` of runtime/simulate.py; so does
a source FMU compiled by FMPy's own build. Refused calls (steps, fixed parameters, GUID), NaN
inputs, two instances in one process, and memcheck over a C host that dlopens the binaries.
"""
from __future__ import annotations

import ctypes
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE  # noqa: E402
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from pfcgen.runtime import fmu as fmumod  # noqa: E402
from pfcgen.runtime.cli import main as cli_main  # noqa: E402
from pfcgen.runtime.library import Layout, meta  # noqa: E402
from pfcgen.runtime.simulate import Simulation  # noqa: E402

TOL = 1e-9
EXPERIMENTS = ("free-space", "compliance")
M = fmumod.sizes()["NQ"]
NF = fmumod.sizes()["NF"]
BIT = {n: 1 << b["bit"] for n, b in meta()["status_bits"].items()}


@pytest.fixture(scope="module")
def inputs():
    return {e: fmumod.export_inputs(e) for e in EXPERIMENTS}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, inputs):
    """{(experiment, fmi, kind): path} of binary FMUs."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not installed")
    d = tmp_path_factory.mktemp("fmu")
    out = {}
    for e in EXPERIMENTS:
        for fmi in (2, 3):
            for kind in ("controller", "plant"):
                p = d / f"{e}_{kind}_fmi{fmi}.fmu"
                fmumod.export_fmu(p, fmi=fmi, plant=kind == "plant", inputs=inputs[e])
                out[(e, fmi, kind)] = p
    return out


@pytest.fixture(scope="module")
def reference_logs():
    return {e: Simulation({}, e, progress=False).run() for e in EXPERIMENTS}


class Logger:
    """Collects the messages of one FMU instance."""

    def __init__(self):
        self.messages = []

    def fmi3(self, env, status, category, message):
        self.messages.append((int(status), message.decode() if isinstance(message, bytes) else str(message)))

    def fmi2_callbacks(self):
        from fmpy.logging import addLoggerProxy

        def log(env, name, status, category, message):
            self.messages.append((int(status), message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        addLoggerProxy(ctypes.byref(cb))
        self._keep = (cb, log)
        return cb

    def text(self):
        return "\n".join(m for _, m in self.messages)


class Instance:
    """One FMU instance in FMPy, FMI 2 or 3 behind one interface (arrays by base name)."""

    def __init__(self, path=None, unzipdir=None, name="inst", guid=None, logger=None):
        unzipdir = unzipdir or extract(str(path))
        md = read_model_description(str(path or unzipdir))
        self.fmi = int(md.fmiVersion[0])
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.var = {v.name: v for v in md.modelVariables}
        self.log = logger or Logger()
        self.t = 0.0
        cls = FMU2Slave if self.fmi == 2 else FMU3Slave
        self.s = cls(guid=guid or md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName=name)
        if self.fmi == 2:
            self.s.instantiate(callbacks=self.log.fmi2_callbacks())
        else:
            self.s.instantiate(logMessage=self.log.fmi3)

    def refs(self, base):
        if self.fmi == 3 or base in self.vr:
            return [self.vr[base]]
        return [self.vr[k] for k in self.vr if k.startswith(base + "[")]

    def count(self, base):
        if base in self.vr and self.fmi == 3 and self.var[base].dimensions:
            return int(self.var[base].dimensions[0].start)
        return len(self.refs(base)) if self.fmi == 2 else 1

    def get(self, base):
        if self.fmi == 2:
            return np.array(self.s.getReal(self.refs(base)))
        return np.array(self.s.getFloat64(self.refs(base), nValues=self.count(base)))

    def set(self, base, values):
        values = [float(v) for v in np.atleast_1d(values)]
        if self.fmi == 2:
            self.s.setReal(self.refs(base), values)
        else:
            self.s.setFloat64(self.refs(base), values)

    def get_int(self, name):
        return int((self.s.getInteger if self.fmi == 2 else self.s.getInt32)([self.vr[name]])[0])

    def set_int(self, name, value):
        (self.s.setInteger if self.fmi == 2 else self.s.setInt32)([self.vr[name]], [int(value)])

    def enter(self, t0=0.0):
        if self.fmi == 2:
            self.s.setupExperiment(startTime=t0)
            self.s.enterInitializationMode()
        else:
            self.s.enterInitializationMode(startTime=t0)

    def exit(self):
        self.s.exitInitializationMode()

    def step(self, t, h):
        self.s.doStep(t, h)
        self.t = t + h

    def close(self):
        self.s.terminate()
        self.s.freeInstance()


def closed_loop(ctrl: Instance, plant: Instance, n: int, h: float = 1e-3):
    """The loop of Simulation.run with the two FMUs: q, tau, eta1 of every step."""
    ctrl.enter()
    plant.enter()
    plant.exit()
    q, dq, f = plant.get("q"), plant.get("dq"), plant.get("f_meas")
    ctrl.set("q", q)
    ctrl.set("dq", dq)
    ctrl.set("f_meas", f)
    ctrl.exit()
    Q, T, E = np.zeros((n, M)), np.zeros((n, M)), np.zeros(n)
    for k in range(n):
        ctrl.set("q", q)
        ctrl.set("dq", dq)
        ctrl.set("f_meas", f)
        ctrl.step(k * h, h)
        tau = ctrl.get("tau")
        Q[k], T[k], E[k] = q, tau, ctrl.get("eta1")[0]
        plant.set("tau", tau)
        plant.step(k * h, h)
        q, dq, f = plant.get("q"), plant.get("dq"), plant.get("f_meas")
    return Q, T, E


def agreement(log, Q, T, E):
    assert len(log["t"]) == len(Q)
    return max(float(np.max(np.abs(Q - log["q"]))), float(np.max(np.abs(T - log["tau"]))),
               float(np.max(np.abs(E - log["eta1"]))))


# -- the four FMUs ---------------------------------------------------------------------------

@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("kind", ("controller", "plant"))
@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_validate_reports_nothing(fmus, experiment, fmi, kind):
    assert validate_fmu(str(fmus[(experiment, fmi, kind)])) == []


@pytest.mark.parametrize("fmi", (2, 3))
def test_plant_outputs_follow_q0_before_the_first_step(fmus, fmi):
    plant = Instance(fmus[("free-space", fmi, "plant")])
    q0 = plant.get("q0") + 0.001
    plant.set("q0", q0)
    plant.enter()
    assert np.array_equal(plant.get("q"), q0)  # in initialization mode already
    plant.exit()
    assert np.array_equal(plant.get("q"), q0)
    plant.step(0.0, 1e-3)
    assert not np.array_equal(plant.get("q"), q0)  # it falls under gravity with tau = 0
    plant.close()


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_closed_loop_reproduces_simulate(fmus, reference_logs, experiment, fmi):
    log = reference_logs[experiment]
    ctrl = Instance(fmus[(experiment, fmi, "controller")], name="ctrl")
    plant = Instance(fmus[(experiment, fmi, "plant")], name="plant")
    Q, T, E = closed_loop(ctrl, plant, len(log["t"]))
    assert ctrl.get_int("status") & meta()["fault_mask"] == 0
    ctrl.close()
    plant.close()
    assert agreement(log, Q, T, E) <= TOL
    assert np.max(np.abs(T)) > 1.0  # the run moved the robot


@pytest.mark.parametrize("fmi", (2, 3))
def test_source_fmu_built_by_fmpy(tmp_path, fmus, reference_logs, inputs, fmi):
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    src = tmp_path / "source.fmu"
    fmumod.export_fmu(src, fmi=fmi, source_only=True, inputs=inputs["free-space"])
    with zipfile.ZipFile(src) as z:
        names = z.namelist()
        assert not any(n.startswith("binaries/") for n in names)
        assert "sources/buildDescription.xml" in names and "resources/path.txt" in names
        z.extractall(tmp_path / "unzipped")
    build_platform_binary(str(tmp_path / "unzipped"))
    ctrl = Instance(unzipdir=str(tmp_path / "unzipped"), name="built")
    plant = Instance(fmus[("free-space", fmi, "plant")], name="plant")
    log = reference_logs["free-space"]
    n = len(log["t"]) if fmi == 2 else 1500
    Q, T, E = closed_loop(ctrl, plant, n)
    ctrl.close()
    plant.close()
    assert agreement({k: v[:n] for k, v in log.items() if k in ("t", "q", "tau", "eta1")}, Q, T, E) <= TOL


def test_reference_from_inputs(fmus, reference_logs, inputs):
    """reference_source = 1 with pfc_reference's values fed as inputs gives the same run."""
    from pfcgen.runtime.library import CFunction

    ref = CFunction("pfc_reference")
    ref.input("p_ref")[:] = inputs["free-space"]["p_ref"]
    log = reference_logs["free-space"]
    n = 1200
    ctrl = Instance(fmus[("free-space", 2, "controller")])
    plant = Instance(fmus[("free-space", 2, "plant")])
    ctrl.set_int("reference_source", 1)
    ctrl.enter()
    plant.enter()
    plant.exit()
    q, dq, f = plant.get("q"), plant.get("dq"), plant.get("f_meas")
    ctrl.set("q", q)
    ctrl.exit()
    T = np.zeros((n, M))
    for k in range(n):
        ref.input("t")[0] = k * 1e-3
        ref()
        r = ref.output("eta1_ref")
        for name, v in zip(("eta1_ref", "eta1_ref_dot", "eta1_ref_ddot"), r):
            ctrl.set(name, v)
        ctrl.set("q", q)
        ctrl.set("dq", dq)
        ctrl.set("f_meas", f)
        ctrl.step(k * 1e-3, 1e-3)
        T[k] = ctrl.get("tau")
        plant.set("tau", T[k])
        plant.step(k * 1e-3, 1e-3)
        q, dq, f = plant.get("q"), plant.get("dq"), plant.get("f_meas")
    assert np.max(np.abs(T - log["tau"][:n])) <= TOL


# -- refused calls -------------------------------------------------------------------------------

def started(path, **ints):
    inst = Instance(path)
    for k, v in ints.items():
        inst.set_int(k, v)
    inst.enter()
    inst.exit()
    return inst


@pytest.mark.parametrize("fmi", (2, 3))
def test_refused_steps(fmus, fmi):
    ctrl = started(fmus[("free-space", fmi, "controller")])
    for t, h in ((0.0, 1.5e-3), (0.0, 0.0), (0.0, -1e-3), (0.0, 2.5e-4), (0.002, 1e-3), (5e-4, 1e-3)):
        with pytest.raises(FMICallException):
            ctrl.step(t, h)
    text = ctrl.log.text()
    assert "not a whole multiple of the fixed internal step" in text and "but the FMU is at" in text
    ctrl.step(0.0, 1e-3)  # a refused step changed nothing: the next valid step works
    t = 1e-3
    for _ in range(3000):  # a master that accumulates t += h: its rounding is accepted
        ctrl.step(t, 1e-3)
        t += 1e-3
    assert t != 3001 * 1e-3  # (it did drift)
    ctrl.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_multiple_of_ts_runs_that_many_steps(fmus, fmi):
    """doStep(t, 5 ms) = five 1 ms steps on the held inputs."""
    path = fmus[("free-space", fmi, "controller")]
    a, b = started(path), started(path)
    for inst in (a, b):
        inst.set("q", inst.get("q") + 1e-3)
    a.step(0.0, 5e-3)
    for k in range(5):
        b.step(k * 1e-3, 1e-3)
    assert np.array_equal(a.get("tau"), b.get("tau")) and np.array_equal(a.get("eta1"), b.get("eta1"))
    assert np.array_equal(a.get("theta_star"), b.get("theta_star"))
    b.step(5e-3, 1e-3)
    a.step(5e-3, 1e-3)  # a continues at t = 5 ms
    a.close()
    b.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_fixed_parameters_refused_after_initialisation(fmus, fmi):
    ctrl = Instance(fmus[("free-space", fmi, "controller")])
    ctrl.set("robot.m_plate", 1.0)  # before initialisation: fine
    ctrl.set_int("mode", 0)
    assert ctrl.var["robot.m_plate"].variability == "fixed" and ctrl.var["mode"].variability == "fixed"
    ctrl.enter()
    ctrl.exit()
    with pytest.raises(FMICallException):
        ctrl.set("robot.m_plate", 2.0)
    with pytest.raises(FMICallException):
        ctrl.set_int("mode", 1)
    with pytest.raises(FMICallException):
        ctrl.set("reference.v_max", 0.2)
    assert ctrl.get("robot.m_plate")[0] == 1.0 and ctrl.get_int("mode") == 0
    assert "fixed parameter and cannot change after initialisation" in ctrl.log.text()
    # tunable: accepted online, and it acts (tau_max saturates the output)
    tau_max = "tau_max"
    assert ctrl.var[tau_max].variability == "tunable"
    ctrl.set("q", ctrl.get("q") + 0.01)
    ctrl.set(tau_max, 0.5)
    ctrl.step(0.0, 1e-3)
    assert np.max(np.abs(ctrl.get("tau"))) <= 0.5 + 1e-12
    assert ctrl.get_int("status") & BIT["TAU_SATURATED"]
    # an unstable tunable gain is refused and the old value kept
    a_eta = "a_eta" if fmi == 3 else "a_eta[1]"
    old = ctrl.get(a_eta).copy()
    bad = old.copy()
    bad[0] = 1e9  # a_eta,2 a_eta,1 < a_eta,0: (49) unstable
    with pytest.raises(FMICallException):
        ctrl.set(a_eta, bad)
    assert np.array_equal(ctrl.get(a_eta), old) and "unstable" in ctrl.log.text()
    if fmi == 2:  # one call with all three coefficients: checked together (each alone would be unstable)
        new = [16 * old[0], 4 * ctrl.get("a_eta[2]")[0], 4 * ctrl.get("a_eta[3]")[0]]
        ctrl.s.setReal([ctrl.vr[f"a_eta[{i}]"] for i in (1, 2, 3)], new)
        assert ctrl.get("a_eta[1]")[0] == new[0]
        with pytest.raises(FMICallException):  # alone, a large a_eta[1] is unstable
            ctrl.set("a_eta[1]", 100 * new[0])
    with pytest.raises(FMICallException):  # outputs are not settable
        ctrl.set("tau", np.zeros(M))
    ctrl.step(1e-3, 1e-3)
    ctrl.close()


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("kind", ("controller", "plant"))
def test_guid_mismatch_refused(fmus, fmi, kind):
    log = Logger()
    with pytest.raises(Exception, match="nstantiate"):
        Instance(fmus[("free-space", fmi, kind)], guid="{00000000-0000-0000-0000-000000000000}", logger=log)
    assert "wrong GUID / instantiation token {00000000-0000-0000-0000-000000000000}" in log.text()
    Instance(fmus[("free-space", fmi, kind)]).s.freeInstance()  # the right one instantiates


def test_guid_is_deterministic_and_changes_with_the_export(tmp_path, fmus, inputs):
    a = read_model_description(str(fmus[("free-space", 2, "controller")])).guid
    p = tmp_path / "again.fmu"
    fmumod.export_fmu(p, fmi=2, inputs=inputs["free-space"], source_only=True)
    assert read_model_description(str(p)).guid == a
    q = tmp_path / "other.fmu"
    fmumod.export_fmu(q, fmi=2, experiment="free-space", cfg={"reference": {"v_max": 0.05}}, source_only=True)
    assert read_model_description(str(q)).guid != a


# -- NaN inputs, two instances -----------------------------------------------------------------------

@pytest.mark.parametrize("fmi", (2, 3))
def test_nan_inputs_give_status_and_safe_output(fmus, fmi):
    ctrl = started(fmus[("free-space", fmi, "controller")])
    ctrl.step(0.0, 1e-3)
    for name in ("q", "dq", "f_meas"):
        v = ctrl.get(name)
        bad = v.copy()
        bad[0] = np.nan
        ctrl.set(name, bad)
        ctrl.step(ctrl.t, 1e-3)
        assert np.all(np.isfinite(ctrl.get("tau")))
        assert ctrl.get_int("status") & BIT["NONFINITE_INPUT"]
        ctrl.set(name, v)
    ctrl.step(ctrl.t, 1e-3)
    assert ctrl.get_int("status") & meta()["fault_mask"] == 0  # recovers on finite inputs
    ctrl.close()
    ext = started(fmus[("free-space", fmi, "controller")], reference_source=1)
    ext.set("eta1_ref", np.nan)
    ext.step(0.0, 1e-3)
    assert np.all(np.isfinite(ext.get("tau"))) and ext.get_int("status") & BIT["NONFINITE_INPUT"]
    ext.close()
    plant = started(fmus[("compliance", fmi, "plant")])
    plant.set("tau", np.full(M, np.nan))
    plant.step(0.0, 1e-3)
    assert plant.get_int("status") == 1
    for name in ("q", "dq", "f_meas", "f_contact"):
        assert np.all(np.isfinite(plant.get(name)))
    plant.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_two_instances_in_one_process(fmus, reference_logs, fmi):
    """Two controllers of the same binary, and a third of another export, interleaved with a
    disturbing instance: each reproduces its own run (no global state)."""
    log = reference_logs["free-space"]
    n = 800
    ctrl = Instance(fmus[("free-space", fmi, "controller")], name="a")
    other = started(fmus[("free-space", fmi, "controller")])
    third = started(fmus[("compliance", fmi, "controller")])
    plant = Instance(fmus[("free-space", fmi, "plant")], name="p")
    ctrl.enter()
    plant.enter()
    plant.exit()
    q, dq, f = plant.get("q"), plant.get("dq"), plant.get("f_meas")
    ctrl.set("q", q)
    ctrl.exit()
    T = np.zeros((n, M))
    for k in range(n):
        other.set("q", q + 0.003)  # a different state in the other instances
        other.step(k * 1e-3, 1e-3)
        third.step(k * 1e-3, 1e-3)
        ctrl.set("q", q)
        ctrl.set("dq", dq)
        ctrl.set("f_meas", f)
        ctrl.step(k * 1e-3, 1e-3)
        T[k] = ctrl.get("tau")
        assert not np.array_equal(other.get("tau"), T[k])
        plant.set("tau", T[k])
        plant.step(k * 1e-3, 1e-3)
        q, dq, f = plant.get("q"), plant.get("dq"), plant.get("f_meas")
    for inst in (ctrl, other, third, plant):
        inst.close()
    assert np.max(np.abs(T - log["tau"][:n])) <= TOL


# -- the model description comes from the layout tables -------------------------------------------------

@pytest.mark.parametrize("fmi", (2, 3))
def test_parameters_from_the_layouts(fmus, inputs, fmi):
    md = read_model_description(str(fmus[("compliance", fmi, "controller")]))
    var = {v.name: v for v in md.modelVariables}
    lay = Layout("p_ctrl")
    p = inputs["compliance"]["p_ctrl"]
    for name, e in lay.entries.items():
        if name in fmumod.HIDDEN:
            assert name not in var
            continue
        first = name if (fmi == 3 or e["size"] == 1) else f"{name}[1]"
        v = var[first]
        assert v.causality == "parameter" and v.description
        assert v.variability == ("tunable" if name in fmumod.TUNABLE else "fixed")
        start = [float(x) for x in str(v.start).split()]
        assert start[0] == p[e["offset"]]
    assert int(var["mode"].start) == 1  # compliance
    for name in Layout("diag").names():
        if name != "status":
            assert var[name if fmi == 3 or Layout("diag").entries[name]["size"] == 1 else f"{name}[1]"].causality == "output"
    assert var["status"].type == ("Integer" if fmi == 2 else "Int32")
    if fmi == 3:
        assert int(var["path.coeffs"].dimensions[0].start) == fmumod.sizes()["NCOEF"] * meta()["nseg_max"]
        assert float(md.coSimulation.fixedInternalStepSize) == 1e-3
    else:
        assert md.coSimulation.canHandleVariableCommunicationStepSize is False


def test_cli_writes_a_source_fmu(tmp_path, capsys):
    out = tmp_path / "c.fmu"
    assert cli_main(["fmu", str(out), "--fmi", "3", "--plant", "--source-only", "--json"]) == 0
    assert '"kind": "plant"' in capsys.readouterr().out
    assert validate_fmu(str(out)) == []
    assert cli_main(["fmu", str(out), "--robot", "no-such-robot", "--source-only"]) == 1


# -- memcheck over a C host -------------------------------------------------------------------------------

def _host_args(fmus, tmp_path, experiment="compliance"):
    args = []
    vrs = []
    for kind in ("controller", "plant"):
        path = fmus[(experiment, 2, kind)]
        d = tmp_path / kind
        with zipfile.ZipFile(path) as z:
            z.extractall(d)
        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        so = d / "binaries" / fmumod.platform_folder(2) / f"{md.coSimulation.modelIdentifier}.so"
        args += [str(so), md.guid, (d / "resources").as_uri()]
        vrs += [",".join(str(vr[f"{b}[{i + 1}]"]) for i in range(NF if b == "f_meas" else M))
                for b in ("q", "dq", "f_meas", "tau")]
    return args, vrs


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("gcc not installed")
    exe = tmp_path_factory.mktemp("host") / "fmu_host"
    subprocess.run(["gcc", "-O2", "-g", "-std=c99", "-Wall", "-Wextra", "-Werror", "-o", str(exe),
                    str(fmumod.TEMPLATE / "fmu_host.c"), "-ldl"], check=True)
    return exe


def test_c_host_dlopen_runs_the_loop(fmus, tmp_path, host, reference_logs):
    """The binaries load with dlopen(RTLD_NOW) in a plain C host (libm linked) and give the same run."""
    args, vrs = _host_args(fmus, tmp_path)
    log = reference_logs["compliance"]
    n = len(log["t"]) - 1
    r = subprocess.run([str(host), *args[:3], *args[3:], str(n), "0.001", *vrs], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    print(r.stdout.strip())
    q = np.array([float(x) for x in r.stdout.split(" q ")[1].split()])
    assert np.max(np.abs(q - log["q"][n])) <= TOL  # q after n plant steps = the log's row n


def test_valgrind_clean(fmus, tmp_path, host):
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind not installed")
    args, vrs = _host_args(fmus, tmp_path)
    cmd = ["valgrind", "--error-exitcode=9", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
           "--track-origins=yes", "-q", str(host), *args, "300", "0.001", *vrs]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-4000:]
    assert "ERROR SUMMARY" not in r.stderr or "ERROR SUMMARY: 0" in r.stderr


def test_readme_fmpy_script_runs(tmp_path, fmus, reference_logs):
    """The minimal FMPy script of the README section runs on the FMUs of `make fmu` and ends where
    `pfcgen simulate free-space` ends."""
    import re
    import sys

    text = (fmumod.TEMPLATE.parents[1] / "README.md").read_text()
    section = text.split("## In Simulink, dSPACE, OpenModelica: FMI", 1)[1].split("\n## ", 1)[0]
    script = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    (tmp_path / "out" / "fmu").mkdir(parents=True)
    for kind in ("controller", "plant"):
        shutil.copyfile(fmus[("free-space", 2, kind)], tmp_path / "out" / "fmu" / f"{kind}_fmi2.fmu")
    (tmp_path / "script.py").write_text(script)
    r = subprocess.run([sys.executable, "script.py"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    eta1 = float(r.stdout.split("eta1 =")[1].split()[0])
    assert abs(eta1 - reference_logs["free-space"]["eta1"][-1]) <= TOL and "status = 0" in r.stdout


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("kind", ("controller", "plant"))
def test_c_starts_from_the_xml_start_values(fmus, inputs, fmi, kind):
    """Importers do not apply start values: the instance must hold every XML start value itself
    (FMI 3.0: including the path arrays, read from resources/path.txt)."""
    inst = Instance(fmus[("compliance", fmi, kind)])
    checked = 0
    for name, v in inst.var.items():
        if v.start is None:
            continue
        start = np.array([float(x) for x in str(v.start).split()])
        if v.type in ("Integer", "Int32"):
            got = np.array([inst.get_int(name)])
        else:
            got = inst.get(name) if fmi == 3 else np.array(inst.s.getReal([inst.vr[name]]))
        assert np.array_equal(got, start), name
        checked += 1
    assert checked >= 20
    if fmi == 3:
        for name, _, key, _ in fmumod.PATH_VARS:
            assert np.array_equal(inst.get(name), inputs["compliance"]["path"][key])
    inst.s.freeInstance()


CONFIG = """# a run unlike the defaults: another path, the Frenet-Serret frame, other gains and tau_max,
# a plant with 20 % more mass and Stribeck friction
[control]
frame = "frenet"
tau_max = 300.0
[plant]
mass_error = 0.2
stiction = true
[gains]
a_xi = [64000.0, 4800.0, 120.0]
[simulation]
duration = 2.0
"""


@pytest.mark.parametrize("fmi", (2, 3))
def test_config_file_export_reproduces_simulate_with_the_config(tmp_path, fmi):
    from pfcgen.runtime import config as cfgmod
    from pfcgen.runtime.simulate import COMPLEX_PATH

    points = [[x, y, z - 0.01] for x, y, z in COMPLEX_PATH]
    toml = tmp_path / "run.toml"
    toml.write_text(CONFIG + "[path]\npoints = [" + ", ".join(f"[{x!r}, {y!r}, {z!r}]" for x, y, z in points) + "]\n")
    paths = {}
    for kind in ("controller", "plant"):
        paths[kind] = tmp_path / f"{kind}.fmu"
        extra = ["--plant"] if kind == "plant" else []
        assert cli_main(["fmu", str(paths[kind]), "--fmi", str(fmi), "--config", str(toml), *extra]) == 0
    log = Simulation(cfgmod.load(toml), "free-space", progress=False).run()
    assert not log["stopped"]
    ctrl, plant = Instance(paths["controller"]), Instance(paths["plant"])
    assert float(str(plant.var["robot.m_plate"].start)) == pytest.approx(1.2 * Layout("p_robot").nominal()[
        Layout("p_robot").index("m_plate")])
    Q, T, E = closed_loop(ctrl, plant, len(log["t"]))
    ctrl.close()
    plant.close()
    assert agreement(log, Q, T, E) <= TOL


TOOLCHAIN_OBJECTS = {"completed.0", "__dso_handle", "__TMC_END__"}  # crtstuff's, not pfcgen's


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("kind", ("controller", "plant"))
def test_binary_has_no_writable_global(tmp_path, fmus, fmi, kind):
    """No object of pfcgen in .data or .bss: every instance's state lives in its own allocation."""
    if shutil.which("objdump") is None:
        pytest.skip("objdump not installed")
    with zipfile.ZipFile(fmus[("free-space", fmi, kind)]) as z:
        so = next(n for n in z.namelist() if n.startswith("binaries/") and n.endswith(".so"))
        z.extract(so, tmp_path)
    table = subprocess.run(["objdump", "-t", str(tmp_path / so)], capture_output=True, text=True, check=True).stdout
    writable = {line.split()[-1] for line in table.splitlines()
                if len(line.split()) >= 5 and line.split()[-3] in (".data", ".bss")}
    assert writable <= TOOLCHAIN_OBJECTS, writable - TOOLCHAIN_OBJECTS


def test_fmi3_path_is_an_array_parameter(fmus):
    """FMI 3.0: another path set into path.* before initialisation (no re-export) gives the run of
    `pfcgen simulate` on that path; after initialisation the path is fixed."""
    from pfcgen.runtime.path import Path
    from pfcgen.runtime.simulate import COMPLEX_PATH

    points = [[x, y, z - 0.01] for x, y, z in COMPLEX_PATH]
    cfg = {"path": {"points": points}, "simulation": {"duration": 1.5}}
    sim = Simulation(cfg, "free-space", progress=False)
    q0, dq0 = sim.initial_state()
    log = sim.run()
    table = Path.from_points(points).table()
    ctrl = Instance(fmus[("free-space", 3, "controller")])
    plant = Instance(fmus[("free-space", 3, "plant")])
    for name, _, key, _ in fmumod.PATH_VARS:
        ctrl.set(name, table[key])
        plant.set(name, table[key])
    plant.set("q0", q0)
    plant.set("dq0", dq0)
    Q, T, E = closed_loop(ctrl, plant, len(log["t"]))
    with pytest.raises(FMICallException):
        ctrl.set("path.info", table["path_info"])
    ctrl.close()
    plant.close()
    assert agreement(log, Q, T, E) <= TOL
