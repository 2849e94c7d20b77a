"""The engine on generated dynamics (coopreach.codegen) against the engine on native Pinocchio.

The same loop is compiled twice, ``dynamics="generated"`` and ``dynamics="pinocchio"``:
every quantity the engine returns agrees. Tolerances: the accelerations and torques at a
state to 1e-12 relative (the two evaluate the same algorithms in a different order; the
round-off measured is ~1e-15 on the planar pair and ~2e-14 on the Panda pair, whose
accelerations reach 1e2-1e3); whole runs' end points to 1e-9 m (the issue's bound: the
round-off differences at each step are carried by the adaptive step-size control, and the
measured gap over 10 s of seed 000 is ~1e-15 m, on the Panda pair ~1e-13 m).
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.codegen import current_dynamics, generated, use_dynamics
from coopreach.exceptions import OptionError
from coopreach.sim import available
from coopreach.sim.compiled import compile_loop

pytestmark = pytest.mark.skipif(not available(), reason="the compiled engine was not built")

REL = 1e-12
"""Accelerations and torques at one state, relative (module docstring)."""
PATH_M = 1e-9
"""End points of whole runs [m] (module docstring)."""


def _twins(name: str) -> tuple:
    loop = scenarios.get(name).closed_loop()
    gen, nat = compile_loop(loop, "generated"), compile_loop(loop, "pinocchio")
    if not getattr(gen, "generated", lambda: False)():
        pytest.skip("no generated dynamics here (no C compiler, or an older engine)")
    assert not nat.generated()
    return loop, gen, nat


@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair", "talos-arms",
                                  "baxter-arms"])
def test_accelerations_and_torques_agree_with_pinocchio(name: str) -> None:
    loop, gen, nat = _twins(name)
    rng = np.random.default_rng(11)
    nv = loop.system.nv
    # q over [-4, 4] meets the four quadrants of the engine's sin_cos (generated.cpp); the
    # last states its large-angle branch (the C library's sincos beyond 1e6 rad)
    states = [rng.uniform(-4.0, 4.0, nv) for _ in range(6)] + [np.full(nv, 2.0e6 + 0.3),
                                                                 np.full(nv, -1e12)]
    for q in states:
        v = rng.uniform(-1.0, 1.0, nv)
        for f in ("acceleration", "torques"):
            mine, ref = getattr(gen, f)(q, v), getattr(nat, f)(q, v)
            assert np.abs(mine - ref).max() <= REL * max(1.0, np.abs(ref).max()), (f, q[0])


@pytest.mark.parametrize("name, t_final, method", [
    ("planar2-shared-base", 10.0, "DOP853"),  # seed 000, the default run
    ("panda-pair", 1.0, "DOP853"),            # gravity compensation
    ("planar2-shared-base", 1.0, "rk4"),      # the fixed-step driver
])
def test_runs_agree_with_pinocchio(name: str, t_final: float, method: str) -> None:
    _twins(name)
    sc = scenarios.get(name)
    runs = {}
    for dyn in ("pinocchio", "generated"):
        kw = {"dt": 1e-3} if method == "rk4" else {}
        runs[dyn] = sc.simulate(t_final=t_final, method=method, backend="compiled",
                                dynamics=dyn, **kw)
        assert runs[dyn].info["dynamics"] == dyn
    a, b = runs["pinocchio"], runs["generated"]
    assert a.x_left.shape == b.x_left.shape
    assert np.abs(a.x_left - b.x_left).max() < PATH_M
    assert np.abs(a.x_right - b.x_right).max() < PATH_M
    # the diagnostics at the samples: the storages (kinetic energy and gravity potential
    # per arm [J]; ~1 J here, so 1e-9 J is the paths' bound again) and the torques [N m]
    for field in ("storage_left", "storage_right", "storage", "tau_left", "tau_right"):
        assert np.abs(getattr(a, field) - getattr(b, field)).max() < 1e-9, field


def test_the_check_can_fail() -> None:
    """Another model's dynamics disagree: the comparisons above would see a wrong term."""
    loop, gen, nat = _twins("planar2-shared-base")
    other = scenarios.get("planar2-shoulders").closed_loop()
    wrong = compile_loop(other, "generated")
    q, v = np.full(loop.system.nv, 0.4), np.full(loop.system.nv, 0.3)
    assert np.abs(wrong.acceleration(q, v) - nat.acceleration(q, v)).max() > 1e-6


def test_the_choice_of_dynamics() -> None:
    assert current_dynamics() in ("generated", "pinocchio")
    with use_dynamics("pinocchio"):
        assert current_dynamics() == "pinocchio"
        loop = scenarios.get("planar2-shared-base").closed_loop()
        assert not compile_loop(loop).generated()
    with pytest.raises(OptionError, match="dynamics is 'fast'.*'generated', 'pinocchio'"):
        with use_dynamics("fast"):
            pass
    with pytest.raises(OptionError, match="dynamics is 'native'"):
        scenarios.get("planar2-shared-base").simulate(t_final=0.1, dynamics="native")
    with use_dynamics("pinocchio"):  # the context's choice reaches simulate
        assert scenarios.get("planar2-shared-base").simulate(
            t_final=0.1, backend="compiled").info["dynamics"] == "pinocchio"


def test_the_environment_variable_chooses(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COOPREACH_DYNAMICS", "pinocchio")
    assert current_dynamics() == "pinocchio"
    monkeypatch.setenv("COOPREACH_DYNAMICS", "nope")
    with pytest.raises(OptionError, match="COOPREACH_DYNAMICS"):
        current_dynamics()


def test_without_a_compiler_the_engine_falls_back_with_one_notice(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setenv("COOPREACH_ENERGY_C", "0")
    monkeypatch.setattr(generated, "_BUILT", {})
    monkeypatch.setattr(generated, "_NOTED", set())
    loop = scenarios.get("planar2-shared-base").closed_loop()
    with caplog.at_level(logging.WARNING, logger="coopreach.codegen.generated"):
        fasts = [compile_loop(loop, "generated") for _ in range(2)]
    assert not any(f.generated() for f in fasts)
    notes = [r.getMessage() for r in caplog.records if "native Pinocchio" in r.getMessage()]
    assert len(notes) == 1 and "COOPREACH_ENERGY_C=0" in notes[0]


def test_a_model_changed_in_place_gets_new_dynamics() -> None:
    """The armature (and gravity) of a model object are checked again at each compile."""
    loop = scenarios.get("planar2-shared-base").closed_loop()
    compile_loop(loop, "generated")  # remembered by identity
    model = loop.system.model  # the scenario's (cached): restored below
    before = np.array(model.armature)
    try:
        model.armature[:] = 0.05  # in place, on the same object
        gen, nat = compile_loop(loop, "generated"), compile_loop(loop, "pinocchio")
    finally:
        model.armature[:] = before
    q, v = np.full(loop.system.nv, 0.4), np.full(loop.system.nv, 0.3)
    ref = nat.acceleration(q, v)
    assert np.abs(gen.acceleration(q, v) - ref).max() <= REL * max(1.0, np.abs(ref).max())


def test_importing_the_package_does_not_import_casadi() -> None:
    """CasADi (~0.15 s) is imported at the first generation, not by ``import coopreach``."""
    import subprocess
    import sys

    code = ("import sys, coopreach, coopreach.sim, coopreach.scenarios, coopreach.codegen; "
            "assert 'casadi' not in sys.modules, 'casadi imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
