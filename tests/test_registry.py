"""The robot registry: the DELTA's per-robot library is the one before the registry, number for number."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pfcgen.runtime.library import CFunction, load, robot_dir

GOLDEN = Path(__file__).parent / "data" / "delta_golden.npz"
ROLES = ("pfc_step", "pfc_step_frenet", "pfc_init", "plant_step", "pfc_reference")


@pytest.fixture(scope="module")
def golden():
    return np.load(GOLDEN)


@pytest.mark.parametrize("role", ROLES)
def test_delta_functions_equal_the_pre_registry_library(golden, role):
    """Recorded from the single-robot library (tests/data/delta_golden.npz, 40 input sets each,
    faults included): the per-robot library gives the same numbers to the last bit or 1e-15."""
    f = CFunction(role, "delta")
    n = golden[f"{role}/in/{f.input_names[0]}"].shape[0]
    for k in range(n):
        outs = f.evaluate(*[golden[f"{role}/in/{name}"][k] for name in f.input_names])
        for name, out in zip(f.output_names, outs):
            ref = golden[f"{role}/out/{name}"][k]
            np.testing.assert_allclose(out, ref, rtol=1e-15, atol=1e-300, err_msg=f"{role} {name} set {k}")


@pytest.mark.parametrize("experiment", ["free-space", "compliance"])
def test_delta_experiments_equal_the_pre_registry_runs(golden, experiment):
    from pfcgen.runtime.simulate import EXPERIMENTS, Simulation
    import copy

    log = Simulation(copy.deepcopy(EXPERIMENTS[experiment]), experiment=experiment, progress=False).run()
    for key in ("q", "tau", "eta1", "xi1", "xi3"):
        np.testing.assert_allclose(log[key], golden[f"run/{experiment}/{key}"], rtol=0, atol=1e-12, err_msg=key)


def test_symbols_and_macros_carry_the_robot_name():
    lib = load("delta")
    folder = robot_dir("delta")
    header = (folder / "delta.h").read_text()
    generic = (folder / "pfcgen.h").read_text()
    assert "#define DELTA_X_SIZE " in header and "#define PFC_X_SIZE DELTA_X_SIZE" in generic
    assert "#define pfc_step delta_pfc_step" in generic
    for role, info in lib.meta["functions"].items():
        assert info["symbol"] == f"delta_{role}"
        assert hasattr(lib.lib, info["symbol"])
    assert lib.meta["robot"]["m"] == 3 and lib.meta["robot"]["m_r"] == 0
