"""The compiled engine (coopreach.sim.compiled, batches) equals the Python reference path."""

from __future__ import annotations

import os

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.closed_loop import ClosedLoop
from coopreach.exceptions import OptionError, SimulationDiverged
from coopreach.sim import available, compile_loop, run_batch, simulate_batch
from coopreach.terms import LinearJointBlock, combine

if not available():
    if os.environ.get("COOPREACH_REQUIRE_NATIVE") == "1":
        raise RuntimeError("the compiled loop coopreach._fastloop was not built")
    pytest.skip("the compiled loop was not built (no C++ compiler at install)",
                allow_module_level=True)

FIXED_TOL = 1e-12
"""Same integrator, same step: the two paths differ only by floating-point summation order
(~1e-16 per step); over a few thousand steps of a dissipative loop that stays below 1e-12
(measured up to 4e-13 on the 4-link pair)."""

FIELDS = ("q_left", "q_right", "v_left", "v_right", "tau_left", "tau_right", "x_left",
          "x_right", "storage", "storage_coupling", "dissipation")
SCENARIOS = ("planar2-shared-base", "planar4-shoulders-heavy-left", "talos-arms", "panda-pair")


def _max_diff(a, b) -> float:
    return max(float(np.abs(getattr(a, f) - getattr(b, f)).max()) for f in FIELDS)


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("coupling", scenarios.COUPLINGS)
def test_accelerations_and_rates_agree(name: str, coupling: str) -> None:
    loop = scenarios.get(name).closed_loop(coupling)
    fast = compile_loop(loop)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(-1.5, 1.5, loop.system.nq)
        v = rng.uniform(-2.0, 2.0, loop.system.nv)
        a = loop.acceleration(0.0, q, v)
        # 1e-12 relative: ABA in both paths, only summation order differs (measured 4e-15).
        np.testing.assert_allclose(fast.acceleration(q, v), a, rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(a).max()))
        np.testing.assert_allclose(fast.torques(q, v), loop.torques(0.0, q, v), rtol=0,
                                   atol=1e-12)
        assert fast.rate(v) == pytest.approx(loop.dissipation_rate(0.0, q, v), rel=1e-13,
                                             abs=1e-13)


@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("method", ["rk4", "euler"])
@pytest.mark.parametrize("coupling", ["none", "mirror", "output"])
def test_fixed_step_runs_agree(name: str, method: str, coupling: str) -> None:
    sc = scenarios.get(name)
    a = sc.simulate(coupling, t_final=0.5, method=method, backend="python")
    b = sc.simulate(coupling, t_final=0.5, method=method, backend="compiled")
    assert b.info["backend"] == "compiled" and a.info["backend"] == "python"
    assert _max_diff(a, b) < FIXED_TOL
    assert a.info["n_evaluations"] == b.info["n_evaluations"]


def test_adaptive_runs_agree_to_the_tolerance() -> None:
    # DOP853 picks its steps from error estimates; a 1e-16 difference in the right-hand side
    # can move one step, so the paths agree to the integrator's tolerance, not to 1e-12.
    sc = scenarios.get("planar2-shared-base")
    a = sc.simulate(t_final=5.0, backend="python")
    b = sc.simulate(t_final=5.0, backend="compiled")
    assert _max_diff(a, b) < 1e-9  # rtol 1e-10 on states of size ~1


def test_linear_blocks_rebuild_the_coupling_torques() -> None:
    loop = scenarios.get("planar4-shoulders").closed_loop("output")
    blocks = [p for t in loop.terms for p in t.primitives(loop.system)
              if isinstance(p, LinearJointBlock)]
    form = combine(blocks, loop.system.nv)
    A, B, c = form.A, form.B, form.c
    rng = np.random.default_rng(1)
    q, v = rng.normal(size=8), rng.normal(size=8)
    ql, qr = loop.system.split(q, "q")
    vl, vr = loop.system.split(v, "v")
    tl, tr = loop.coupling.torques(ql, qr, vl, vr)
    damping = -np.concatenate([loop.laws[0].Kd @ vl, loop.laws[1].Kd @ vr])
    np.testing.assert_allclose(c - A @ q - B @ v, np.concatenate([tl, tr]) + damping,
                               atol=1e-13)  # round-off of 8-term sums of O(1) numbers


def test_batch_equals_one_at_a_time_runs() -> None:
    base = "planar2-shared-base"
    scs = [scenarios.get(base, lam=lam, left_mass_scale=m)
           for lam, m in ((0.2, 1.0), (0.5, 2.0), (0.9, 5.0))]
    labels = ["mirror", "velocity", "output"]
    for method in ("euler", "rk4"):
        batch = run_batch(scs, labels, 0.5, method=method, threads=2)
        for sc, label, res in zip(scs, labels, batch, strict=True):
            single = sc.simulate(label, t_final=0.5, method=method, backend="python")
            assert _max_diff(single, res) < FIXED_TOL
            assert res.info["scenario"] == base and res.info["coupling_label"] == label


def test_batch_keeps_going_past_a_failing_run() -> None:
    good = scenarios.get("planar2-shared-base")
    bad = scenarios.get("planar2-shared-base", Kp=0.0)  # not positive definite
    res = run_batch([good, bad, good], ["mirror", "mirror", "none"], 0.2, method="rk4")
    assert res[0].t[-1] == pytest.approx(0.2) and res[2].t[-1] == pytest.approx(0.2)
    assert "positive definite" in str(res[1])


def test_batch_reports_divergence_with_the_partial_run() -> None:
    sc = scenarios.get("planar2-shared-base")
    loop = sc.closed_loop("mirror")
    from dataclasses import replace

    law = replace(loop.laws[0], Kd=-50.0 * np.eye(2))  # negative damping: energy grows
    loop = ClosedLoop.from_laws(loop.system, law, loop.laws[1], loop.coupling)
    res = simulate_batch([loop], [sc.q0()], [np.zeros(4)], 30.0, method="euler")
    assert isinstance(res[0], SimulationDiverged)
    assert res[0].partial.t[-1] < res[0].t <= 30.0


def test_backend_choice_is_checked() -> None:
    sc = scenarios.get("planar2-shared-base")
    with pytest.raises(OptionError, match="backend must be"):
        sc.simulate(t_final=0.1, backend="gpu")


# ---- DOP853 and RK45 in C++ against scipy's on the Python path ---------------------------
SCIPY_AGREE_M = 1e-8
"""The engine's DOP853 and RK45 step as scipy's do (same initial step, error norm, step control and
dense output); only summation order differs, which can move a step by round-off, so end
points agree to the tolerances' scale (rtol 1e-10), not bitwise (measured below 1e-10 m)."""


def _end_point_gap(a, b) -> float:
    return max(float(np.abs(a.x_left - b.x_left).max()),
               float(np.abs(a.x_right - b.x_right).max()))


@pytest.mark.parametrize("method", ["DOP853", "RK45"])
def test_compiled_adaptive_run_matches_scipy_on_the_python_path(method: str) -> None:
    sc = scenarios.get("planar2-shared-base")
    a = sc.simulate(t_final=20.0, method=method, backend="python")
    b = sc.simulate(t_final=20.0, method=method, backend="compiled")
    assert b.info["backend"] == "compiled" and b.info["method"] == method
    assert _end_point_gap(a, b) < SCIPY_AGREE_M  # measured 4e-13 m (DOP853), 5e-16 m (RK45)


def test_compiled_dop853_with_delays_matches_the_python_path() -> None:
    from dataclasses import replace

    sc = replace(scenarios.get("planar2-shared-base"), delay_left=0.02, delay_right=0.02)
    a = sc.simulate(t_final=5.0, backend="python")
    b = sc.simulate(t_final=5.0, backend="compiled")
    assert b.info["delay_breakpoints"] == a.info["delay_breakpoints"] > 0
    for side in ("x_left", "x_right"):
        end_a, end_b = getattr(a, side)[-1], getattr(b, side)[-1]
        assert np.abs(end_a - end_b).max() < SCIPY_AGREE_M  # measured 5e-12 m
        assert np.abs(getattr(a, side) - getattr(b, side)).max() < DELAYED_SAMPLE_M
    np.testing.assert_allclose(a.tau_left, b.tau_left, rtol=0, atol=DELAYED_TAU_TOL)


DELAYED_SAMPLE_M = 1e-8
"""Samples of a delayed run [m]. A delayed DOP853 run keeps each step's own 7th-order
interpolant as its past, so both paths take the same steps up to round-off (the same
evaluation count, measured) and agree at every sample to round-off amplified by the run;
1e-8 m is the adaptive tolerance's scale. (With a cubic Hermite past they differed by
1.5e-5 m at isolated samples.)"""
DELAYED_TAU_TOL = 1e-4
"""Torques at those samples [N·m]: where a sample's delayed query lands on a recorded step
point, one path reads it from the step's interpolant and the other from the next step's;
the two agree to the interpolants' error (measured 2.1e-5 N·m at one sample of 1002)."""


def test_compiled_dop853_reports_divergence_with_the_partial_run() -> None:
    from dataclasses import replace

    sc = scenarios.get("planar2-shared-base")
    loop = sc.closed_loop("mirror")
    law = replace(loop.laws[0], Kd=-50.0 * np.eye(2))  # negative damping: energy grows
    loop = ClosedLoop.from_laws(loop.system, law, loop.laws[1], loop.coupling)
    from coopreach.sim import simulate

    runs = {}
    for backend in ("python", "compiled"):
        with pytest.raises(SimulationDiverged) as info:
            simulate(loop, sc.q0(), np.zeros(4), 30.0, backend=backend)
        runs[backend] = info.value
    assert runs["compiled"].partial.info["backend"] == "compiled"
    for err in runs.values():
        assert err.partial.t[-1] < err.t <= 30.0 and np.all(np.isfinite(err.partial.q))
    # the same step sequence up to round-off: the same last sample
    assert len(runs["compiled"].partial.t) == len(runs["python"].partial.t)


def test_compiled_dop853_reports_progress_and_passes_errors_back() -> None:
    from coopreach.sim import simulate

    sc = scenarios.get("planar2-shared-base")
    loop = sc.closed_loop()
    times: list[float] = []
    simulate(loop, sc.q0(), np.zeros(4), 1.0, backend="compiled", progress=times.append)
    assert times == sorted(times) and times[-1] == pytest.approx(1.0)

    class Stop(Exception):
        pass

    def stop(t: float) -> None:
        raise Stop(t)

    with pytest.raises(Stop):  # raised inside the C++ run, which hands it back
        simulate(loop, sc.q0(), np.zeros(4), 1.0, backend="compiled", progress=stop)
    # a callback needs each sample in Python: scipy steps those runs, with the compiled rhs
    seen: list[float] = []
    tr = simulate(loop, sc.q0(), np.zeros(4), 1.0, backend="compiled",
                  callback=lambda t, q, v: seen.append(t))
    np.testing.assert_array_equal(seen, tr.t)


def test_the_engine_times_its_floor():
    """benchmarks/run.py's C++ floor (Jacobians, end frames, ABA per right-hand side)."""
    import pytest

    from coopreach import scenarios
    from coopreach.sim import available, compile_loop
    if not available():
        pytest.skip("the compiled engine was not built")
    sc = scenarios.get("planar2-shared-base")
    fast = compile_loop(sc.closed_loop())
    us = fast.floor_us(sc.q0(), np.full(4, 0.1), np.zeros(4), 1000)
    assert 0.0 < us < 1e3  # µs per right-hand side (measured 1.2 µs on this machine)
