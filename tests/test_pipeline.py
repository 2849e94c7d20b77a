"""The one run pipeline (coopreach.sim.pipeline): every driver checks its budget there, before
any engine is compiled or called; the closed chain's run counts its own evaluations; the
carrying terms are registered term kinds."""

from __future__ import annotations

import importlib
import warnings

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.exceptions import BudgetExceeded
from coopreach.sim import pipeline, simulate, simulate_batch, simulate_carry, simulate_sampled

DRIVERS = ("simulate", "simulate_sampled", "simulate_carry", "simulate_mujoco", "simulate_batch")


class Refused(Exception):
    """Raised by the spy in place of the budget check: nothing after it may run."""


@pytest.fixture
def pair():
    sc = scenarios.get("planar2-shared-base")
    return sc.closed_loop(), sc.q0(), np.zeros(sc.system.nv)


def _no_engine(*args, **kwargs):
    raise AssertionError("an engine was compiled or called before the budget check")


def _module(name):
    """The module coopreach.sim.NAME (``coopreach.sim.simulate`` is also a function's name)."""
    return importlib.import_module(f"coopreach.sim.{name}")


def test_every_driver_checks_its_budget_in_the_pipeline(monkeypatch, pair):
    """The five public drivers hand their run to pipeline.run, which checks the budget first."""
    mujoco_plant = pytest.importorskip("coopreach.sim.mujoco_plant")
    seen = []

    def spy(plan):
        seen.append(plan.driver)
        raise Refused(plan.driver)

    monkeypatch.setattr(pipeline, "check_budget", spy)
    for name in ("compile_loop", "compile_sampled"):  # nothing compiles before the budget
        for module in ("simulate", "sampled", "batch"):
            monkeypatch.setattr(_module(module), name, _no_engine, raising=False)
    monkeypatch.setattr(_module("carry"), "compile_chain", _no_engine)
    monkeypatch.setattr(mujoco_plant.MujocoPlant, "for_loop", _no_engine)
    loop, q0, v0 = pair
    carry = scenarios.get("planar2-shoulders-carry")
    chain, cq = carry.chain_and_start
    panda = scenarios.get("panda-pair", rate_hz=1000.0)
    calls = (
        lambda: simulate(loop, q0, v0, 0.1, method="rk4"),
        lambda: simulate_sampled(loop, q0, v0, 0.1, rate_hz=500.0),
        lambda: simulate_carry(chain, carry.closed_loop(), cq, np.zeros(chain.nv), 0.1),
        lambda: mujoco_plant.simulate_mujoco(panda.closed_loop(), panda.q0(),
                                             np.zeros(panda.system.nv), 0.1,
                                             robot=panda.robot, rate_hz=1000.0),
        lambda: simulate_batch([loop], [q0], [v0], 0.1, method="rk4"),
    )
    for call in calls:
        with pytest.raises(Refused):
            call()
    assert tuple(seen) == DRIVERS


def test_a_long_sampled_run_is_refused_before_any_engine_call(monkeypatch, pair):
    """40 000 s at 1 kHz (1.6e9 plant evaluations) stops at the budget, no C++ called."""
    for name in ("compile_sampled", "run_sampled_compiled"):
        monkeypatch.setattr(_module("sampled"), name, _no_engine)
    loop, q0, v0 = pair
    with pytest.raises(BudgetExceeded, match=r"needs 1,600,000,000 right-hand-side evaluations, "
                                             r"over the budget of 100,000,000"):
        simulate_sampled(loop, q0, v0, 40000.0, rate_hz=1000.0, backend="compiled")


def test_a_long_fixed_step_run_is_refused_before_compiling(monkeypatch, pair):
    """rk4 at 1 ms over 1e5 s (4e8 evaluations) is refused before the engine is built."""
    monkeypatch.setattr(_module("simulate"), "compile_loop", _no_engine)
    loop, q0, v0 = pair
    with pytest.raises(BudgetExceeded, match="rk4 at dt = 0.001 s over 100000 s needs "
                                             "400000000 evaluations"):
        simulate(loop, q0, v0, 1e5, method="rk4", dt_out=1.0, backend="compiled")


def test_an_absurd_carry_run_is_refused_by_its_size_not_an_overflow(pair):
    """t_final = 1e308 s: 1e310 steps overflow a float; the size budget refuses it first."""
    carry = scenarios.get("planar2-shoulders-carry")
    chain, cq = carry.chain_and_start
    with pytest.raises(BudgetExceeded, match="output samples than a float can count"):
        simulate_carry(chain, carry.closed_loop(), cq, np.zeros(chain.nv), 1e308)


def test_the_mujoco_plant_has_a_budget():
    """The MuJoCo run counts its RK4 stages before it starts and checks its wall time."""
    mujoco_plant = pytest.importorskip("coopreach.sim.mujoco_plant")
    pytest.importorskip("mujoco")
    panda = scenarios.get("panda-pair", rate_hz=1000.0)
    args = (panda.closed_loop(), panda.q0(), np.zeros(panda.system.nv))
    with pytest.raises(BudgetExceeded, match=r"needs 400,000 right-hand-side evaluations, "
                                             r"over the budget of 1,000"):
        mujoco_plant.simulate_mujoco(*args, 10.0, robot=panda.robot, rate_hz=1000.0,
                                     max_evaluations=1000)
    # a wall-time budget no run meets (1 ns): stopped at its first sample, which it keeps
    with pytest.raises(BudgetExceeded, match="wall time") as err:
        mujoco_plant.simulate_mujoco(*args, 0.05, robot=panda.robot, rate_hz=1000.0,
                                     max_wall_s=1e-9)
    assert len(err.value.partial.t) == 1


def test_a_chain_run_counts_its_own_evaluations():
    """Two runs on one chain report the same count; the chain itself counts none of them."""
    carry = scenarios.get("planar2-shoulders-carry")
    chain, cq = carry.chain_and_start
    runs = [simulate_carry(chain, carry.closed_loop(), cq, np.zeros(chain.nv), 0.05,
                           backend=backend) for backend in ("python", "python", "auto")]
    counts = [r.info["n_evaluations"] for r in runs]
    # 5 samples after the start, 10 RK4 steps of 4 stages each, and one evaluation at each of
    # the 6 samples (its constraint forces)
    assert counts[:2] == [5 * 10 * 4 + 6] * 2
    assert counts[2] > 0
    with pytest.warns(DeprecationWarning, match="ChainRun.n_evaluations"):
        assert chain.n_evaluations == 0
    chain.acceleration(cq, np.zeros(chain.nv), np.zeros(chain.nv_arms))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        assert chain.n_evaluations == 1  # an evaluation outside a run
    run = chain.start_run()
    chain.acceleration(cq, np.zeros(chain.nv), np.zeros(chain.nv_arms), run=run)
    assert run.n_evaluations == 1


CARRY_KINDS = ("carry_absolute", "carry_relative", "carry_squeeze", "carry_object_gravity",
               "carry_hand_orientation")


def test_the_carrying_terms_are_registered_term_kinds():
    from coopreach.carry import (
        AbsoluteSpringDamper,
        HandOrientation,
        ObjectGravityCompensation,
        RelativeSpringDamper,
        Squeeze,
    )
    from coopreach.cli.user_terms import term_lines
    from coopreach.scenarios.user_terms import term_fields_of_class
    from coopreach.terms import term_class, term_kinds

    classes = (AbsoluteSpringDamper, RelativeSpringDamper, Squeeze, ObjectGravityCompensation,
               HandOrientation)
    assert set(CARRY_KINDS) <= set(term_kinds())
    assert tuple(term_class(k) for k in CARRY_KINDS) == classes
    listed = "\n".join(term_lines())
    for kind in CARRY_KINDS:
        assert kind in listed
    # the orientation term's Pinocchio workspace is not a field a user sets
    assert [f.split(" ")[0] for f in term_fields_of_class(HandOrientation)] == [
        "side", "Ko", "Do", "R_d"]
