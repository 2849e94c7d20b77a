"""Fixed-step batches (RK4, semi-implicit Euler) in SIMD lanes equal ``run_many``, bit for bit.

``run_many_lanes`` (what ``simulate_batch`` calls for ``"rk4"`` and ``"euler"``) steps each
run with ``FastLoop::run_fixed``'s statements (``stepper.cpp``'s ``FixedStepper``) and
evaluates 4 runs' dynamics per call, as the adaptive lanes do (``tests/test_lanes_batch.py``):
every number equals ``run_many``'s exactly, compared with ``==``.
"""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest
from lanes_helpers import assert_batch_same_with_lanes_off

from coopreach import scenarios
from coopreach.closed_loop import ClosedLoop
from coopreach.sim import available, compile_loop, compiled
from coopreach.sim.common import BLOWUP_LIMIT, last_interval, output_times, steps_per_sample
from coopreach.sim.compiled import lane_groups, lanes_available, run_many, run_many_lanes

if not available() or not lanes_available():
    if os.environ.get("COOPREACH_REQUIRE_NATIVE") == "1":
        raise RuntimeError("the compiled loop coopreach._fastloop (with run_lanes_fixed) "
                           "was not built")
    pytest.skip("the compiled loop was not built (no C++ compiler at install)",
                allow_module_level=True)

PLANAR = "planar2-shared-base"
DT = 1e-3
T_FINAL = 0.505
"""Seconds per run: 505 steps at 1 ms, the last sample interval short (0.005 s)."""


def _diverging(sc):
    loop = sc.closed_loop("mirror")
    law = replace(loop.laws[0], Kd=-2000.0 * np.eye(2))  # negative damping: blows up
    return ClosedLoop.from_laws(loop.system, law, loop.laws[1], loop.coupling)


def _settings(t_final: float = T_FINAL, dt: float = DT):
    t_out = output_times(t_final, 0.01)
    every = steps_per_sample(0.01, dt)
    last_steps, last_dt = last_interval(t_out, every, dt)
    return dt, every, len(t_out), last_dt, last_steps


def _same(a, b) -> None:
    assert (a.filled, a.status) == (b.filled, b.status)
    for f in ("Q", "V", "D"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@pytest.fixture(scope="module")
def batch():
    """Six seed 000 loops (not a multiple of 4): one diverging early (its lane refilled)."""
    rng = np.random.default_rng(5)
    base = scenarios.get(PLANAR)
    loops = [base.closed_loop("mirror"), _diverging(base)]
    for coupling in ("velocity", "output", "joint", "none"):
        sc = scenarios.get(PLANAR, lam=float(rng.uniform(0.2, 1.0)),
                           Kd=np.diag(rng.uniform(1.0, 5.0, 2)))
        loops.append(sc.closed_loop(coupling))
    q0s = [base.q0() + rng.normal(0, 0.05, 4) for _ in loops]
    return loops, [compile_loop(loop, dynamics="generated") for loop in loops], q0s


@pytest.mark.parametrize("rk4", [True, False], ids=["rk4", "euler"])
@pytest.mark.parametrize("threads", [1, 2])
def test_fixed_step_lanes_equal_run_many(batch, rk4: bool, threads: int,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(compiled, "EULER_LANES_MIN_NV", 0)  # the planar pair's Euler too
    _, fasts, q0s = batch
    v0s = [np.zeros(4)] * len(fasts)
    groups, rest = lane_groups(fasts)
    assert rest == [] and len(groups) == 1
    args = (*_settings(), rk4, BLOWUP_LIMIT, threads)
    lanes_runs = run_many_lanes(fasts, q0s, v0s, *args)
    single = run_many(fasts, q0s, v0s, *args)
    assert [r.status.name for r in lanes_runs] == ["ok", "diverged", "ok", "ok", "ok", "ok"]
    assert lanes_runs[1].filled < len(lanes_runs[0].D)
    for a, b in zip(lanes_runs, single, strict=True):
        _same(a, b)


def test_fixed_step_lanes_with_gravity_and_friction() -> None:
    """The Panda pair (gravity, 3-D springs) and a planar loop with Coulomb friction."""
    from coopreach.terms import JointCoulombFriction

    base = scenarios.get(PLANAR)
    loop = base.closed_loop("mirror")
    loops = [loop.with_terms(JointCoulombFriction.create(base.system, 0, [0.2, 0.1])), loop]
    q0s = [base.q0(), base.q0()]
    for lam in (0.3, 0.7):
        sc = scenarios.get("panda-pair", lam=lam)
        loops.append(sc.closed_loop("mirror"))
        q0s.append(sc.q0())
    fasts = [compile_loop(lp, dynamics="generated") for lp in loops]
    v0s = [np.zeros(len(q)) for q in q0s]
    for rk4 in (True, False):
        args = (*_settings(0.2), rk4, BLOWUP_LIMIT, 1)
        for a, b in zip(run_many_lanes(fasts, q0s, v0s, *args), run_many(fasts, q0s, v0s, *args),
                        strict=True):
            assert a.status.name == "ok"
            _same(a, b)


def test_simulate_batch_fixed_step_with_lanes_equals_it_without(batch) -> None:
    loops, _, q0s = batch
    v0s = [np.zeros(4)] * len(loops)
    assert_batch_same_with_lanes_off(loops, q0s, v0s, 0.3, method="rk4", dt=DT, threads=1)


def test_the_fixed_state_machine_alone_is_run_fixed(batch) -> None:
    """Without lane functions each lane calls its own engine (Euler's torques_at too)."""
    from coopreach.sim.compiled import run_lanes_fixed

    _, fasts, q0s = batch
    v0s = [np.zeros(4)] * len(fasts)
    for rk4 in (True, False):
        args = (*_settings(), rk4, BLOWUP_LIMIT, 1)
        for a, b in zip(run_lanes_fixed(fasts, q0s, v0s, *args, lib=None),
                        run_many(fasts, q0s, v0s, *args), strict=True):
            _same(a, b)


@pytest.mark.parametrize("rk4", [True, False], ids=["rk4", "euler"])
def test_euler_batches_of_small_models_skip_the_lanes(batch, rk4: bool,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """seed 000's pair (nv = 4 < EULER_LANES_MIN_NV): Euler one run per call, RK4 in lanes."""
    _, fasts, q0s = batch
    calls: list[int] = []
    real = compiled.run_lanes_fixed

    def spy(fasts_: list, *args: object, **kw: object) -> list:
        calls.append(len(fasts_))
        return real(fasts_, *args, **kw)

    monkeypatch.setattr(compiled, "run_lanes_fixed", spy)
    v0s = [np.zeros(4)] * len(fasts)
    args = (*_settings(), rk4, BLOWUP_LIMIT, 1)
    for a, b in zip(run_many_lanes(fasts, q0s, v0s, *args), run_many(fasts, q0s, v0s, *args),
                    strict=True):
        _same(a, b)
    assert calls == ([len(fasts)] if rk4 else [])
