"""Runs batched across SIMD lanes equal the runs one per call, bit for bit.

``run_many_adaptive_lanes`` (what ``simulate_batch`` and sweep chunks call) evaluates the
right-hand sides of 4 runs of one model per call (``coopreach.codegen.lanes``: the generated
kinematics, gravity and ABA written again over 4-double vectors), each run stepped by its
own ask/tell state machine (``stepper.cpp``'s ``Stepper``, which ``FastLoop::run_adaptive``
drives too). A lane's arithmetic is the scalar function's operation for operation, and the
state machine is the single run's, so every number of every run (samples, step
counts, status, where it stopped) equals ``run_many_adaptive``'s exactly: these tests
compare with ``==``, no tolerance.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import replace

import numpy as np
import pytest
from lanes_helpers import assert_batch_same_with_lanes_off

from coopreach import scenarios
from coopreach.closed_loop import ClosedLoop
from coopreach.codegen import lanes, use_dynamics
from coopreach.sim import available, compile_loop
from coopreach.sim.common import BLOWUP_LIMIT, DEFAULT_ATOL, DEFAULT_RTOL, output_times
from coopreach.sim.compiled import (
    lane_groups,
    lanes_available,
    run_lanes,
    run_many_adaptive,
    run_many_adaptive_lanes,
)

if not available() or not lanes_available():
    if os.environ.get("COOPREACH_REQUIRE_NATIVE") == "1":
        raise RuntimeError("the compiled loop coopreach._fastloop (with run_lanes_adaptive) "
                           "was not built")
    pytest.skip("the compiled loop was not built (no C++ compiler at install)",
                allow_module_level=True)

T_FINAL = 3.0
"""Seconds per run: ~1 500 evaluations of the seed 000 pair (a few ms each in the lanes)."""
PLANAR = "planar2-shared-base"
FIELDS = ("status", "filled", "t_reached", "evaluations", "steps", "rejected", "projected",
          "h_mean")


def _diverging(sc):
    loop = sc.closed_loop("mirror")
    law = replace(loop.laws[0], Kd=-50.0 * np.eye(2))  # negative damping: energy grows
    return ClosedLoop.from_laws(loop.system, law, loop.laws[1], loop.coupling)


def _same(a, b) -> None:
    """Two AdaptiveRuns are equal in every field, bit for bit (NaN equal to NaN)."""
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), f
    assert (math.isnan(a.t_bad) and math.isnan(b.t_bad)) or a.t_bad == b.t_bad
    for f in ("Q", "V", "D"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


def _planar_batch():
    """Seven loops (not a multiple of 4 lanes) of the seed 000 model, every status.

    In order: an ordinary run, one that diverges early (its lane is refilled), a stiff one
    (Kp = 4e6 I), two ordinary runs of other gains and couplings (other lengths of work),
    one with a budget of 400 evaluations, one with a wall-time budget of 0 s.
    """
    rng = np.random.default_rng(3)
    base = scenarios.get(PLANAR)
    loops, q0s, budgets, walls = [], [], [], []

    def add(loop, q0, budget=10**6, wall=math.inf):
        loops.append(loop)
        q0s.append(np.asarray(q0, dtype=float))
        budgets.append(budget)
        walls.append(wall)

    add(base.closed_loop("mirror"), base.q0())
    add(_diverging(base), base.q0())
    stiff = scenarios.get(PLANAR, Kp=np.diag([4e6, 4e6]))
    add(stiff.closed_loop("mirror"), stiff.q0(), budget=100_000)
    for coupling in ("velocity", "output"):
        sc = scenarios.get(PLANAR, lam=float(rng.uniform(0.2, 1.0)),
                           Kd=np.diag(rng.uniform(1.0, 5.0, 2)))  # one model: one group
        add(sc.closed_loop(coupling), sc.q0() + rng.normal(0, 0.05, 4))
    add(base.closed_loop("mirror"), base.q0(), budget=400)
    add(base.closed_loop("none"), base.q0(), wall=0.0)
    fasts = [compile_loop(loop) for loop in loops]
    return fasts, q0s, [np.zeros(4)] * len(fasts), budgets, walls


@pytest.fixture(scope="module")
def planar():
    with use_dynamics("generated"):
        return _planar_batch()


@pytest.mark.parametrize("method", ["DOP853", "RK45"])
def test_lanes_equal_one_run_per_call_in_every_status(planar, method: str) -> None:
    fasts, q0s, v0s, budgets, walls = planar
    t_out = output_times(T_FINAL, 0.01)
    args = (t_out, method, DEFAULT_RTOL, DEFAULT_ATOL, BLOWUP_LIMIT, budgets, walls, 1)
    single = run_many_adaptive(fasts, q0s, v0s, *args)
    groups, rest = lane_groups(fasts)
    assert rest == [] and len(groups) == 1 and groups[0][1] == list(range(len(fasts)))
    batched = run_many_adaptive_lanes(fasts, q0s, v0s, *args)
    statuses = [r.status.name for r in batched]
    assert statuses == ["ok", "diverged", "stiff", "ok", "ok", "over_evaluations",
                        "over_wall_time"]
    # other lengths of work in one batch: each run's own step sequence
    assert len({r.evaluations for r in batched}) == len(batched)
    for a, b in zip(batched, single, strict=True):
        _same(a, b)


def test_lanes_equal_one_run_per_call_on_two_threads(planar) -> None:
    """Each thread its own lane group; runs handed out one at a time."""
    fasts, q0s, v0s, budgets, walls = planar
    t_out = output_times(T_FINAL, 0.01)
    args = (t_out, "DOP853", DEFAULT_RTOL, DEFAULT_ATOL, BLOWUP_LIMIT, budgets, walls)
    single = run_many_adaptive(fasts, q0s, v0s, *args, 1)
    for a, b in zip(run_many_adaptive_lanes(fasts, q0s, v0s, *args, 2), single, strict=True):
        _same(a, b)


def test_the_state_machine_alone_is_run_adaptive(planar) -> None:
    """Without lane functions each lane calls its own engine: run_adaptive's numbers."""
    fasts, q0s, v0s, budgets, walls = planar
    t_out = output_times(T_FINAL, 0.01)
    args = (t_out, "DOP853", DEFAULT_RTOL, DEFAULT_ATOL, BLOWUP_LIMIT, budgets, walls, 1)
    for a, b in zip(run_lanes(fasts, q0s, v0s, *args, lib=None),
                    run_many_adaptive(fasts, q0s, v0s, *args), strict=True):
        _same(a, b)


def test_a_loop_given_twice_shares_nothing_between_its_lanes(planar) -> None:
    """The same engine in two lanes: each lane's torque is read before the next is set."""
    fasts, q0s, v0s, _, _ = planar
    t_out = output_times(1.0, 0.01)
    idx = [0, 3, 0, 4, 3]
    f, q, v = [fasts[i] for i in idx], [q0s[i] for i in idx], [v0s[i] for i in idx]
    args = (t_out, "DOP853", DEFAULT_RTOL, DEFAULT_ATOL, BLOWUP_LIMIT, [10**6] * 5,
            [math.inf] * 5, 2)
    for a, b in zip(run_many_adaptive_lanes(f, q, v, *args), run_many_adaptive(f, q, v, *args),
                    strict=True):
        _same(a, b)


def test_models_are_grouped_and_native_engines_run_one_per_call() -> None:
    """Two models make two lane groups; native Pinocchio engines and lone runs stay out."""
    planar, panda = scenarios.get(PLANAR), scenarios.get("panda-pair")
    loops = [planar.closed_loop("mirror"), panda.closed_loop("mirror"),
             planar.closed_loop("velocity"), panda.closed_loop("none"),
             planar.closed_loop("joint")]
    fasts = [compile_loop(loop, dynamics="generated") for loop in loops]
    fasts.append(compile_loop(loops[0], dynamics="pinocchio"))
    groups, rest = lane_groups(fasts)
    assert sorted(idx for _, idx in groups) == [[0, 2, 4], [1, 3]] and rest == [5]
    assert lane_groups(fasts[:2])[0] == []  # one run per model: nothing to batch
    with lanes.use_lanes(False):
        assert lane_groups(fasts) == ([], list(range(6)))


def test_simulate_batch_with_lanes_equals_it_without(planar) -> None:
    """The trajectories, errors and messages of simulate_batch, lanes on and off."""
    base = scenarios.get(PLANAR)
    loops = [base.closed_loop(c) for c in ("mirror", "velocity", "output", "joint", "none")]
    loops.insert(2, _diverging(base))
    q0s, v0s = [base.q0()] * len(loops), [np.zeros(4)] * len(loops)
    assert_batch_same_with_lanes_off(loops, q0s, v0s, 2.0, threads=1, max_evaluations=5_000)


def test_the_portable_build_gives_the_same_numbers_without_a_notice(
        planar, monkeypatch, caplog, tmp_path) -> None:
    """Without AVX2 (forced) the lanes are compiled portably: same bits, no notice."""
    fasts, q0s, v0s, budgets, walls = planar
    monkeypatch.setenv("COOPREACH_LANES_SIMD", "0")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(lanes, "_BUILT", {})
    assert not lanes.simd_available()
    caplog.set_level(logging.WARNING)
    groups, _ = lane_groups(fasts)
    lib = groups[0][0]
    assert not lib.simd and lib.path.parent == tmp_path / "coopreach" / "dynamics"
    assert [r for r in caplog.records if "lanes" in r.getMessage()] == []
    t_out = output_times(1.0, 0.01)
    args = (t_out, "DOP853", DEFAULT_RTOL, DEFAULT_ATOL, BLOWUP_LIMIT, budgets, walls, 1)
    for a, b in zip(run_lanes(fasts, q0s, v0s, *args, lib=lib),
                    run_many_adaptive(fasts, q0s, v0s, *args), strict=True):
        _same(a, b)
    monkeypatch.setattr(lanes, "_BUILT", {})  # a second process: loaded from the cache
    stamp = lib.path.stat().st_mtime_ns
    assert lane_groups(fasts)[0][0][0].path == lib.path
    assert lib.path.stat().st_mtime_ns == stamp


def test_lanes_off_by_the_environment(monkeypatch, planar) -> None:
    fasts = planar[0]
    monkeypatch.setenv("COOPREACH_LANES", "0")
    assert not lanes.lanes_enabled()
    assert lane_groups(fasts) == ([], list(range(len(fasts))))
    with lanes.use_lanes(True):
        assert lane_groups(fasts)[0]


def test_lanes_with_friction_barrier_saturation_and_gravity() -> None:
    """Terms outside the lanes' plain torque (Coulomb friction, a joint-limit barrier, a
    saturated spring: FastLoop's own torque code) and the Panda pair's gravity and 3-D
    springs, in one batch of two models: equal bit for bit."""
    from coopreach.terms import JointCoulombFriction, JointLimitBarrier, SaturatedTaskSpring

    base = scenarios.get(PLANAR)
    system = base.system
    loop = base.closed_loop("mirror")
    x_d = loop.laws[0].x_d
    loops = [loop.with_terms(JointCoulombFriction.create(system, 0, [0.2, 0.1])),
             loop.with_terms(JointLimitBarrier.create(system, 1, k=[5.0, 5.0],
                                                      lower=[-3.0, -2.0], upper=[3.0, 2.0])),
             loop.with_terms(SaturatedTaskSpring.create(system, 0, 50.0 * np.eye(2), x_d,
                                                        F_max=0.5)),
             loop]
    loops[0] = loops[0].with_terms(JointCoulombFriction.create(system, 1, [0.3, 0.3]))
    q0s = [base.q0()] * 4
    for lam in (0.3, 0.6, 0.9):
        sc = scenarios.get("panda-pair", lam=lam)
        loops.append(sc.closed_loop("mirror"))
        q0s.append(sc.q0())
    v0s = [np.zeros(len(q)) for q in q0s]
    fasts = [compile_loop(loop, dynamics="generated") for loop in loops]
    groups, rest = lane_groups(fasts)
    assert sorted(idx for _, idx in groups) == [[0, 1, 2, 3], [4, 5, 6]] and rest == []
    t_out = output_times(1.0, 0.01)
    args = (t_out, "DOP853", DEFAULT_RTOL, DEFAULT_ATOL, BLOWUP_LIMIT, [10**6] * 7,
            [math.inf] * 7, 1)
    for a, b in zip(run_many_adaptive_lanes(fasts, q0s, v0s, *args),
                    run_many_adaptive(fasts, q0s, v0s, *args), strict=True):
        assert a.status.name == "ok"
        _same(a, b)


def test_a_failed_lane_build_runs_one_per_call_with_one_notice(planar, monkeypatch, caplog,
                                                               tmp_path) -> None:
    """A compiler that fails: one warning, and the batch runs as before (same results)."""
    import subprocess

    def fail(*args, **kwargs):
        raise subprocess.CalledProcessError(1, "cc", stderr=b"cc: error: no space left")

    fasts, q0s, v0s, budgets, walls = planar
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(lanes, "_BUILT", {})
    monkeypatch.setattr(lanes, "_NOTED", set())
    monkeypatch.setattr(lanes, "_build", fail)
    caplog.set_level(logging.WARNING)
    assert lane_groups(fasts) == ([], list(range(len(fasts))))
    t_out = output_times(1.0, 0.01)
    args = (t_out, "DOP853", DEFAULT_RTOL, DEFAULT_ATOL, BLOWUP_LIMIT, budgets, walls, 1)
    for a, b in zip(run_many_adaptive_lanes(fasts, q0s, v0s, *args),
                    run_many_adaptive(fasts, q0s, v0s, *args), strict=True):
        _same(a, b)
    notes = [r.getMessage() for r in caplog.records if "SIMD lanes" in r.getMessage()]
    assert len(notes) == 1 and "no space left" in notes[0]


def test_a_lane_run_over_its_wall_budget_stops_alone() -> None:
    """A run's wall time in the lanes is its share of its group's; the others finish."""
    import time

    base = scenarios.get(PLANAR)
    stiff = scenarios.get(PLANAR, Kp=np.diag([1e7, 1e7]))  # ~1.5e7 evaluations: ~3 s here
    loops = [base.closed_loop("mirror"), stiff.closed_loop("mirror"),
             base.closed_loop("velocity"), base.closed_loop("output")]
    fasts = [compile_loop(loop, dynamics="generated") for loop in loops]
    q0s, v0s = [base.q0(), stiff.q0(), base.q0(), base.q0()], [np.zeros(4)] * 4
    t_out = output_times(T_FINAL, 0.01)
    args = (t_out, "DOP853", DEFAULT_RTOL, DEFAULT_ATOL, BLOWUP_LIMIT, [10**9] * 4,
            [0.05] * 4, 1)
    t0 = time.perf_counter()
    runs = run_many_adaptive_lanes(fasts, q0s, v0s, *args)
    # stops near its 0.05 s share, not after its ~3 s of work (a margin of 20x for load)
    assert time.perf_counter() - t0 < 1.0
    assert [r.status.name for r in runs] == ["ok", "over_wall_time", "ok", "ok"]
    assert runs[1].t_reached < T_FINAL
    single = run_many_adaptive([fasts[0]], [q0s[0]], [v0s[0]], t_out, "DOP853", DEFAULT_RTOL,
                               DEFAULT_ATOL, BLOWUP_LIMIT, [10**9], [math.inf], 1)
    _same(runs[0], single[0])


def test_a_users_energy_terms_run_in_the_lanes_bit_for_bit() -> None:
    """A user's EnergyTerm subclasses (compiled energy blocks, one reading the end points) in
    a batch: the runs share the lanes and equal one run per call."""
    from test_energy_engine import EndPointSpring, HardeningSpring, TanhCoupling, energy_loop

    sc = scenarios.get(PLANAR)
    loops = [energy_loop(sc, (HardeningSpring(k1=10.0 + 5.0 * i), TanhCoupling(),
                              EndPointSpring())) for i in range(5)]
    groups, rest = lane_groups([compile_loop(lp) for lp in loops])
    assert rest == [] and [len(idx) for _, idx in groups] == [5]
    q0s, v0s = [sc.q0() + 0.01 * i for i in range(5)], [np.linspace(-0.8, 0.8, 4)] * 5
    assert_batch_same_with_lanes_off(loops, q0s, v0s, 2.0, threads=1)
