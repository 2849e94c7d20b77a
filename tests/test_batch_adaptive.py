"""Batches of adaptive runs (DOP853, RK45) in the engine's C++ threads equal single runs.

``simulate_batch`` hands undelayed compiled loops under an engine method to
``_fastloop.run_many_adaptive``, which calls each loop's own ``run_adaptive``: the same
arithmetic in the same order as the single compiled run of :func:`coopreach.simulate`. A
run that diverges or goes over its budget reports that in its own slot; the others finish.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.closed_loop import ClosedLoop
from coopreach.codegen import use_dynamics
from coopreach.exceptions import BudgetExceeded, CoopreachError, SimulationDiverged
from coopreach.sim import available, simulate, simulate_batch
from coopreach.sim.compiled import run_many_adaptive

if not available() or run_many_adaptive is None:
    if os.environ.get("COOPREACH_REQUIRE_NATIVE") == "1":
        raise RuntimeError("the compiled loop coopreach._fastloop (with run_many_adaptive) "
                           "was not built")
    pytest.skip("the compiled loop was not built (no C++ compiler at install)",
                allow_module_level=True)

SAME_TOL = 1e-12
"""Batched and single runs do the same floating-point operations in the same order (one
``FastLoop::run_adaptive`` per loop, each on its own model), so they agree bitwise; 1e-12
on states of size ~1 only leaves room for round-off, never for a different step sequence
(a moved DOP853 step shows as ~1e-11 or more at rtol 1e-10)."""

FIELDS = ("t", "q", "v_left", "v_right", "tau_left", "tau_right", "x_left", "x_right",
          "storage", "storage_coupling", "dissipation")
T_FINAL = 5.0
MAX_EVALUATIONS = 20_000
"""Between the 5 s runs of the seed 000 pair (~2 800 evaluations) and the stiff one
(Kp = 4e4 I: ~53 000), so that only the stiff run goes over it."""


def _diverging(sc):
    loop = sc.closed_loop("mirror")
    law = replace(loop.laws[0], Kd=-50.0 * np.eye(2))  # negative damping: energy grows
    return ClosedLoop.from_laws(loop.system, law, loop.laws[1], loop.coupling)


def _batch():
    """Loops and start states: three ordinary runs, one diverging, one stiff (over budget)."""
    base = scenarios.get("planar2-shared-base")
    scs = [scenarios.get("planar2-shared-base", lam=0.3),
           scenarios.get("planar2-shared-base", lam=0.8, left_mass_scale=2.0,
                         q0_left=np.radians([-80.0, 10.0])),
           scenarios.get("planar2-shared-base", lam=0.5, Kd=np.diag([1.5, 4.0]))]
    loops = [sc.closed_loop(c) for sc, c in zip(scs, ("mirror", "velocity", "output"),
                                                 strict=True)]
    q0s = [sc.q0() for sc in scs]
    loops.insert(1, _diverging(base))
    q0s.insert(1, base.q0())
    stiff = scenarios.get("planar2-shared-base", Kp=np.diag([4e4, 4e4]))
    loops.insert(3, stiff.closed_loop("mirror"))
    q0s.insert(3, stiff.q0())
    return loops, q0s, [np.zeros(4) for _ in loops]


def _single(loop, q0, v0, method, **budget):
    try:
        return simulate(loop, q0, v0, T_FINAL, method=method, backend="compiled", **budget)
    except CoopreachError as exc:
        return exc


def _trajectory(res):
    return res.partial if isinstance(res, CoopreachError) else res


def _gap(a, b) -> float:
    return max(float(np.abs(getattr(a, f) - getattr(b, f)).max()) for f in FIELDS)


@pytest.mark.parametrize("method", ["DOP853", "RK45"])
def test_batched_adaptive_runs_equal_single_compiled_runs(method: str) -> None:
    loops, q0s, v0s = _batch()
    batch = simulate_batch(loops, q0s, v0s, T_FINAL, method=method, threads=2,
                           max_evaluations=MAX_EVALUATIONS)
    singles = [_single(*args, method, max_evaluations=MAX_EVALUATIONS)
               for args in zip(loops, q0s, v0s, strict=True)]
    kinds = [type(r).__name__ for r in batch]
    assert kinds == [type(r).__name__ for r in singles]
    assert kinds == ["Trajectory", "SimulationDiverged", "Trajectory", "BudgetExceeded",
                     "Trajectory"]
    for b, s in zip(batch, singles, strict=True):
        tb, ts = _trajectory(b), _trajectory(s)
        assert len(tb.t) == len(ts.t) and _gap(tb, ts) <= SAME_TOL
        assert tb.info == ts.info  # evaluations, tolerances, backend, terms
        assert tb.info["backend"] == "compiled"
        if isinstance(b, CoopreachError):
            assert str(b) == str(s)  # where it stopped, the last state, the budget
    assert batch[1].t == singles[1].t < T_FINAL
    assert batch[3].partial.t[-1] < T_FINAL
    assert "right-hand-side evaluations" in str(batch[3])
    for res in (batch[0], batch[2], batch[4]):
        assert res.t[-1] == pytest.approx(T_FINAL)


def test_natural_motion_velocities_are_the_jacobians() -> None:
    """The engine's J(q) v kept with a batched run equals DualArm.jacobians' (Python)."""
    from coopreach.analysis.natural_motion import end_point_velocities

    sc = scenarios.get("planar2-shared-base")
    (traj,) = simulate_batch([sc.closed_loop("mirror")], [sc.q0()], [np.zeros(4)], 2.0)
    kept = end_point_velocities(sc.system, traj)
    del traj.__dict__["_end_point_velocities_of"]
    again = end_point_velocities(sc.system, traj)  # sample by sample, in Python
    for a, b in zip(kept, again, strict=True):
        # the same Pinocchio Jacobian; only J v's summation order differs (measured 1e-16)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14)


def test_a_run_over_its_wall_budget_stops_alone() -> None:
    """Each run's wall time counts from its own start; the fast run finishes untouched."""
    ok = scenarios.get("planar2-shared-base")
    stiff = scenarios.get("planar2-shared-base", Kp=np.diag([4e6, 4e6]))  # ~10^6 evaluations
    loops = [ok.closed_loop("mirror"), stiff.closed_loop("mirror")]
    t0 = time.perf_counter()
    # native Pinocchio: ~1.5 s of work here (the generated dynamics, ~4x quicker, could finish
    # the stiff run inside the budget on a fast machine)
    with use_dynamics("pinocchio"):
        res = simulate_batch(loops, [ok.q0(), stiff.q0()], [np.zeros(4)] * 2, T_FINAL,
                             threads=2, max_wall_s=0.2)
    # the stiff run stops at its 0.2 s budget, not after its ~1.5 s of work (margin for load)
    assert time.perf_counter() - t0 < 1.0
    assert isinstance(res[1], BudgetExceeded) and "wall-time budget of 0.2 s" in str(res[1])
    assert res[1].partial.t[-1] < T_FINAL
    single = simulate(loops[0], ok.q0(), np.zeros(4), T_FINAL, backend="compiled",
                      dynamics="pinocchio")
    assert _gap(res[0], single) <= SAME_TOL


def test_delayed_and_python_only_loops_run_one_at_a_time() -> None:
    """A delayed loop keeps the single-run driver (its past, breakpoints) inside a batch."""
    sc = scenarios.get("planar2-shared-base")
    delayed = replace(sc, delay_left=0.02, delay_right=0.02)
    loops = [sc.closed_loop("mirror"), delayed.closed_loop("mirror")]
    res = simulate_batch(loops, [sc.q0()] * 2, [np.zeros(4)] * 2, 1.0)
    for loop, r in zip(loops, res, strict=True):
        single = simulate(loop, sc.q0(), np.zeros(4), 1.0)
        assert _gap(r, single) <= SAME_TOL


def test_divergence_is_reported_with_its_partial_run() -> None:
    base = scenarios.get("planar2-shared-base")
    (res,) = simulate_batch([_diverging(base)], [base.q0()], [np.zeros(4)], 30.0)
    assert isinstance(res, SimulationDiverged)
    assert res.partial.t[-1] < res.t <= 30.0
