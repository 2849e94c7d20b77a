"""A user's own terms, in a file outside the package (examples/custom_coupling.py), keep the
term contract, run on a scenario, and compile when they are built from primitives."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
from term_contract import check_term

from coopreach import scenarios

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "custom_coupling.py"
SYSTEMS = ("planar2-shared-base", "planar4-shoulders", "panda-pair")


@pytest.fixture(scope="module")
def example():
    # loaded once per process: its terms register their kinds, and a kind registered twice
    # is an error (tests/test_term_declarations.py loads the same file)
    if "custom_coupling" in sys.modules:
        return sys.modules["custom_coupling"]
    spec = importlib.util.spec_from_file_location("custom_coupling", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["custom_coupling"] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", SYSTEMS)
@pytest.mark.parametrize("cls", ["SpringDamperCoupling", "SaturatedSpringCoupling"])
def test_user_terms_keep_the_contract(example, cls, name):
    system = scenarios.get(name).system
    term = getattr(example, cls).example(system)
    residuals = check_term(system, term)
    assert set(residuals) == ({"python", "compiled"} if cls == "SpringDamperCoupling"
                              else {"python"})


def test_example_runs_and_reports(example):
    runs = example.main(t_final=10.0)
    spring_damper, saturated = runs["spring-damper"], runs["saturated spring"]
    assert spring_damper.info["backend"] == "compiled"
    assert saturated.info["backend"] == "python"
    assert saturated.info["python_only_terms"] == ["saturated_spring_coupling(coupling)"]
    for traj in runs.values():
        m = traj.metrics()
        V0 = float(traj.storage[0])
        assert m["storage_max_increase_J"] <= 1e-9 * V0  # ENERGY_RTOL of the contract
        assert m["power_balance_residual_max_J"] <= 1e-9 * V0
        assert m["sync_error_final_rad"] < 1e-6  # mirror-symmetric start and target
        assert max(m["final_error_left_m"], m["final_error_right_m"]) < 1e-2  # 10 s of 60


def test_example_runs_as_a_script():
    proc = subprocess.run([sys.executable, str(EXAMPLE)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "spring-damper: backend compiled" in proc.stdout
    assert "saturated spring: backend python" in proc.stdout
