"""simulate(): accuracy of every integrator option on seed 000's 60 s run, sampling at dt_out,
divergence, and bad input (STYLE §5-6)."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from report_table import print_table

from coopreach import (
    ClosedLoop,
    DimensionError,
    GainError,
    JointRegulation,
    SimulationDiverged,
    Trajectory,
    make_coupling,
    no_coupling,
    reaching_loop,
    scenarios,
    simulate,
)
from coopreach.exceptions import OptionError
from coopreach.sim import BLOWUP_LIMIT, DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL
from coopreach.sim import available as compiled_available

needs_compiled = pytest.mark.skipif(not compiled_available(),
                                    reason="coopreach._fastloop was not built")
BACKENDS = ["python", pytest.param("compiled", marks=needs_compiled)]
"""simulate's two implementations: the Python reference and the compiled loop ("auto"
picks the compiled one whenever it applies)."""


@pytest.fixture(scope="module")
def seed000():
    """Seed 000's scenario: two 2-link arms A, mirror spring, 60 s (SPEC §4)."""
    return scenarios.get("planar2-shared-base")


@pytest.fixture(scope="module")
def accuracy_table(request):
    """Rows of the accuracy table, printed after the module (docs/guide/performance.rst)."""
    rows: list[str] = []
    yield rows
    print_table(request, "test_simulation.py: seed 000, 60 s, max end-point deviation from "
                          "DOP853 rtol 1e-13 atol 1e-15", rows)


@pytest.fixture(scope="module")
def reference60(seed000, accuracy_table):
    """The converged reference: DOP853 at rtol 1e-13, atol 1e-15 over the whole 60 s."""
    t0 = time.perf_counter()
    ref = seed000.simulate(rtol=1e-13, atol=1e-15)
    wall = time.perf_counter() - t0
    accuracy_table.append(f"{'reference DOP853 rtol 1e-13 atol 1e-15':52s} {'-':>9s}    "
                          f"evals={ref.info['n_evaluations']:7d}  wall={wall:5.2f} s")
    return ref


# option id -> (simulate kwargs, bound on the end-point deviation [m], why)
ACCURACY_OPTIONS = {
    "default DOP853 rtol 1e-10 atol 1e-12": (
        {}, 1e-6, "the documented default accuracy; measured 4.5e-12 m"),
    "RK45 rtol 1e-10 atol 1e-12": (
        dict(method="RK45"), 1e-6, "same tolerances as the default; measured 6.1e-13 m "
                                   "(an independent method: the reference is converged)"),
    "RK45 scipy defaults rtol 1e-3 atol 1e-6": (
        dict(method="RK45", rtol=1e-3, atol=1e-6), 1e-4, "measured 8.7e-6 m; 11x margin"),
    "rk4 dt 1 ms": (dict(method="rk4", dt=1e-3), 1e-9, "measured 7.9e-11 m; 12x margin"),
    "rk4 dt 10 ms": (dict(method="rk4", dt=1e-2), 1e-5, "measured 1.0e-6 m (10^4 x the 1 ms "
                                                        "error: fourth order); 10x margin"),
    "euler dt 1 ms": (dict(method="euler", dt=1e-3), 2e-3, "measured 8.4e-4 m; first order, "
                                                           "2.4x margin"),
    "default DOP853, backend python": (dict(backend="python"), 1e-6, "measured 4.5e-12 m"),
    # (rk4 at 1 ms with backend python: 7.9e-11 m too, but 240 000 Python evaluations take
    # 7-18 s; the 10 ms run exercises the same code.)
    "rk4 dt 10 ms, backend python": (dict(method="rk4", dt=1e-2, backend="python"), 1e-5,
                                     "measured 1.0e-6 m; 10x margin"),
}
"""The options of the table; all but the last two use backend "auto" (compiled)."""


@pytest.mark.parametrize("option", list(ACCURACY_OPTIONS))
def test_accuracy_of_each_integrator_on_seed000(seed000, reference60, accuracy_table, option,
                                                record_property):
    """Over the whole 60 s of seed 000, each integrator option reproduces the converged
    reference to its bound in end-point position (the default: 1e-6 m)."""
    kwargs, bound, why = ACCURACY_OPTIONS[option]
    t0 = time.perf_counter()
    traj = seed000.simulate(**kwargs)
    wall = time.perf_counter() - t0
    np.testing.assert_array_equal(traj.t, reference60.t)
    dev = max(np.linalg.norm(traj.x_left - reference60.x_left, axis=1).max(),
              np.linalg.norm(traj.x_right - reference60.x_right, axis=1).max())
    m = traj.metrics()
    for key, value in dict(max_end_point_deviation_m=dev, wall_s=wall,
                           evaluations=traj.info["n_evaluations"],
                           power_balance_residual_max_J=m["power_balance_residual_max_J"],
                           final_error_left_m=m["final_error_left_m"]).items():
        record_property(key, value)
    label = f"{option} [{traj.info['backend']}]"
    accuracy_table.append(f"{label:52s} {dev:9.2e} m  evals={traj.info['n_evaluations']:7d}  "
                          f"wall={wall:5.2f} s  max|power residual|="
                          f"{m['power_balance_residual_max_J']:.1e} J  final error="
                          f"{m['final_error_left_m']:.2e} m")
    assert dev < bound, f"{option}: {dev:.3g} m > {bound:g} m ({why})"


def test_defaults_are_the_documented_ones():
    """DOP853 at rtol 1e-10, atol 1e-12 (test_accuracy_of_each_integrator_on_seed000)."""
    assert (DEFAULT_METHOD, DEFAULT_RTOL, DEFAULT_ATOL) == ("DOP853", 1e-10, 1e-12)


# ---- sampling ---------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs", [dict(), dict(rtol=1e-13, atol=1e-15),
                                    dict(method="RK23", rtol=1e-8),
                                    dict(method="rk4", dt=1e-3), dict(method="euler", dt=5e-4)],
                         ids=["DOP853", "DOP853-tight", "RK23", "rk4", "euler"])
def test_outputs_are_sampled_at_dt_out(seed000, kwargs):
    """N = t_final/dt_out + 1 samples at k·dt_out, however many internal steps were taken;
    the callback sees exactly those samples."""
    seen = []
    t_final, dt_out = 0.5, 0.05
    traj = simulate(seed000.closed_loop(), seed000.q0(), np.zeros(4), t_final, dt_out=dt_out,
                    callback=lambda t, q, v: seen.append(t), **kwargs)
    N = round(t_final / dt_out) + 1
    assert len(traj) == N == 11
    np.testing.assert_allclose(traj.t, np.arange(N) * dt_out, rtol=0, atol=1e-15)
    np.testing.assert_allclose(seen, traj.t, rtol=0, atol=1e-15)
    assert traj.info["n_evaluations"] > 4 * N  # many internal evaluations, N samples only
    for name, arr in traj.arrays().items():
        if name not in ("x_d", "sign_map"):
            assert arr.shape[0] == N, name
    # without a callback, "auto" takes the compiled loop (when built): the same samples
    fast = simulate(seed000.closed_loop(), seed000.q0(), np.zeros(4), t_final, dt_out=dt_out,
                    **kwargs)
    assert traj.info["backend"] == "python"
    np.testing.assert_array_equal(fast.t, traj.t)
    assert fast.storage.shape == (N,) and fast.tau_left.shape == (N, 2)


@pytest.mark.parametrize("method", ["DOP853", "rk4"])
def test_sampling_edge_cases(seed000, method):
    """t_final = 0.3 with dt_out = 0.1 gives 4 samples (0.3/0.1 = 2.999...); a t_final that is
    not a multiple of dt_out ends with an extra sample at t_final."""
    loop, q0, v0 = seed000.closed_loop(), seed000.q0(), np.zeros(4)
    traj = simulate(loop, q0, v0, 0.3, dt_out=0.1, method=method, dt=1e-3)
    assert len(traj) == 4
    assert traj.t[-1] == pytest.approx(0.3, abs=1e-15)
    traj = simulate(loop, q0, v0, 0.25, dt_out=0.1, method=method, dt=1e-3)
    np.testing.assert_allclose(traj.t, [0.0, 0.1, 0.2, 0.25], rtol=0, atol=1e-15)
    assert np.all(np.isfinite(traj.q))


def test_progress_reports_increasing_times(seed000):
    """progress(t) is called with non-decreasing times that end at t_final."""
    times = []
    simulate(seed000.closed_loop(), seed000.q0(), np.zeros(4), 0.5, progress=times.append)
    assert times and np.all(np.diff(times) >= 0) and times[-1] == pytest.approx(0.5)


def test_run_is_reproducible_and_records_info(seed000):
    """Two runs are bitwise equal; info records the integrator and the scenario."""
    a = seed000.simulate(t_final=0.5, info={"note": "x"})
    b = seed000.simulate(t_final=0.5, info={"note": "x"})
    for name, arr in a.arrays().items():
        np.testing.assert_array_equal(arr, getattr(b, name), err_msg=name)
    assert a.info == b.info
    assert a.info["method"] == "DOP853" and a.info["rtol"] == 1e-10 and a.info["atol"] == 1e-12
    assert a.info["scenario"] == "planar2-shared-base" and a.info["note"] == "x"
    assert a.info["coupling"] == "spring" and a.info["coupling_label"] == "mirror"


# ---- divergence -------------------------------------------------------------------------------
def _unstable_loop(system, damping):
    """Negative joint damping K_d = −|damping| I on the left arm: the dataclass is built
    directly, bypassing create()'s definiteness check, so u = +|damping| v pumps energy in."""
    bad = JointRegulation(np.eye(2), -abs(damping) * np.eye(2), np.zeros(2))
    good = JointRegulation.create(np.eye(2), 5.0 * np.eye(2), np.zeros(2), 2)
    return ClosedLoop.from_laws(system, bad, good, no_coupling(2))


DIVERGENCE_CASES = {
    # K_d = −200 I: v grows ~e^{5700 t}; the run diverges within ~3 ms, before the arm has
    # spun more than a few turns (a slower blow-up costs DOP853 ~10^6 evaluations, because
    # it resolves every turn of the spinning arm on the way to |v| = 1e6 rad/s).
    "DOP853": (200.0, 1e-3, dict(method="DOP853", dt_out=1e-4)),
    "RK45": (200.0, 1e-3, dict(method="RK45", dt_out=1e-4)),
    # fixed steps of 10 µs (0.06 of the growth time), checked at every step (dt_out = dt)
    "rk4": (200.0, 1e-3, dict(method="rk4", dt=1e-5, dt_out=1e-5)),
    # semi-implicit Euler saturates near |v| ~ 2e5 rad/s at K_d = −200 I (its map aliases the
    # spin, h v ~ 2 rad per step) and never reaches 1e6; K_d = −5 I diverges at ~0.07 s.
    "euler": (5.0, 0.1, dict(method="euler", dt=1e-3, dt_out=1e-3)),
}
"""method -> (negative damping |K_d| [N·m·s/rad], initial left speed [rad/s], simulate kw)."""


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("method", DIVERGENCE_CASES)
def test_divergence_is_reported_with_the_partial_trajectory(seed000, method, backend):
    """SimulationDiverged names the time and the last finite state; .partial is a Trajectory
    that ends before .t, at .last_state."""
    system = seed000.system
    q0 = system.join([0.1, 0.2], [0.1, 0.2], "q")
    damping, speed, kwargs = DIVERGENCE_CASES[method]
    v0 = system.join([speed, speed], [0.0, 0.0], "v")
    with pytest.raises(SimulationDiverged, match=r"simulation diverged at t = [0-9.e-]+ s "
                       r"\(state non-finite or beyond 10000\); last finite state at t = "
                       r"[0-9.e-]+ s: q = \[.*\], v = \[.*\]; check the gains") as info:
        simulate(_unstable_loop(system, damping), q0, v0, 1.0, backend=backend, **kwargs)
    exc = info.value
    msg = str(exc)
    partial = exc.partial
    assert isinstance(partial, Trajectory)
    assert 0.0 < exc.t < 0.1  # measured 2-3 ms (K_d = −200 I) and 0.07 s (euler)
    assert len(partial) >= 3 and partial.t[-1] < exc.t
    assert f"diverged at t = {exc.t:.6g} s" in msg
    assert f"last finite state at t = {partial.t[-1]:.6g} s" in msg
    q_last, v_last = exc.last_state
    np.testing.assert_array_equal(q_last, partial.q[-1])
    np.testing.assert_array_equal(system.split(v_last, "v")[0], partial.v_left[-1])
    assert partial.info["backend"] == backend
    assert f"q = {np.round(q_last, 6).tolist()}" in msg
    assert f"v = {np.round(v_last, 6).tolist()}" in msg
    assert np.all(np.isfinite(partial.q)) and np.all(np.isfinite(partial.storage))
    assert np.max(np.abs(v_last)) < BLOWUP_LIMIT
    # the energy grew, which no loop that satisfies the theorem allows
    assert partial.storage[-1] > 1e3 * partial.storage[0]
    # the partial trajectory is still sampled on the dt_out grid
    dt_out = kwargs["dt_out"]
    np.testing.assert_allclose(partial.t, np.arange(len(partial)) * dt_out, rtol=0, atol=1e-12)


def _blow_up_between_samples(seed000, method, backend):
    system = seed000.system
    q0 = system.join([0.1, 0.2], [0.1, 0.2], "q")
    v0 = system.join([0.1, 0.1], [0.0, 0.0], "v")
    with pytest.raises(SimulationDiverged) as info:
        simulate(_unstable_loop(system, 5.0), q0, v0, 5.0, method=method, dt=1e-3,
                 dt_out=0.05 if method == "rk4" else 0.01, backend=backend)
    assert info.value.partial.t[-1] < info.value.t
    assert info.value.partial.info["backend"] == backend


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize("method", ["rk4", "euler"])
def test_fixed_step_divergence_between_output_samples_python(seed000, method):
    """A blow-up between two output samples (1 ms steps, 10 or 50 per sample) must still
    raise SimulationDiverged with the partial trajectory."""
    _blow_up_between_samples(seed000, method, "python")


@needs_compiled
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize("method", ["rk4", "euler"])
def test_fixed_step_divergence_between_output_samples_compiled(seed000, method):
    """The compiled fixed-step loop checks every step: SimulationDiverged."""
    _blow_up_between_samples(seed000, method, "compiled")


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_divergence_of_a_waived_coupling(seed000):
    """An output coupling with Λ = −50 I (D_cΛ not PSD: a waived condition of the theorem)
    on two valid reaching laws is a negative joint stiffness −2 D_c·50 ≈ −200 N·m/rad on
    q_L + q_R, far above the task stiffness (~Jᵀ K_p J ≈ 6 N·m/rad): it blows up, and the
    partial trajectory records that the proof did not apply. (rk4 only: DOP853 needs 3·10^6
    evaluations, 130 s, to reach |v| = 1e6 rad/s on this slower blow-up.)"""
    law_l, law_r = seed000.closed_loop("none").laws
    with pytest.raises(GainError, match=r"D_c Λ must be positive semi-definite"):
        make_coupling("output", law_l, law_r, 0.5, None, -1.0, Lambda=-50.0)
    cpl = make_coupling("output", law_l, law_r, 0.5, None, -1.0, Lambda=-50.0,
                        enforce_theorem=False)
    assert not cpl.proof_applies
    loop = ClosedLoop.from_laws(seed000.system, law_l, law_r, cpl)
    with pytest.raises(SimulationDiverged, match=r"simulation diverged at t = ") as info:
        simulate(loop, seed000.q0(), np.zeros(4), 10.0, method="rk4", dt=1e-3, dt_out=1e-3)
    exc = info.value
    assert exc.partial.info["proof_applies"] is False
    assert "D_c Λ must be positive semi-definite" in exc.partial.info["proof_note"]
    assert exc.partial.t[-1] < exc.t < 10.0
    # the mirror error q_L + q_R grew from its initial 10° by orders of magnitude
    assert exc.partial.sync_error()[-1] > 1e3 * exc.partial.sync_error()[0]


# ---- bad input --------------------------------------------------------------------------------
def test_bad_input_to_simulate(seed000):
    """Wrong shapes, non-positive durations, incompatible steps, unknown methods."""
    loop, q0, v0 = seed000.closed_loop(), seed000.q0(), np.zeros(4)
    cases = [
        (dict(q0=np.zeros(3)), r"stacked q has shape \(3,\), expected \(4,\) = nq_left \+ "
                               r"nq_right of .*; pass a 1-D array of 4 numbers"),
        (dict(q0=np.zeros((2, 2))), r"stacked q has shape \(2, 2\), expected \(4,\)"),
        (dict(v0=np.zeros(5)), r"stacked v0 has shape \(5,\), expected \(4,\)"),
        (dict(q0=[0.0, np.nan, 0.0, 0.0]), r"stacked q must be finite"),
        (dict(t_final=-1.0), r"t_final \[s\] must be finite and > 0; received -1.0"),
        (dict(t_final=0.0), r"t_final \[s\] must be finite and > 0; received 0.0"),
        (dict(t_final=np.inf), r"t_final \[s\] must be finite and > 0"),
        (dict(t_final="long"), r"t_final \[s\] must be a number; received 'long'"),
        (dict(dt_out=-0.01), r"dt_out \[s\] must be finite and > 0"),
        (dict(method="rk4", dt=0.003), r"dt_out = 0.01 s must be a multiple of dt = 0.003 s"),
        (dict(method="rk4", dt=0.0), r"dt \[s\] must be finite and > 0"),
    ]
    for overrides, match in cases:
        kw = dict(q0=q0, v0=v0, t_final=1.0)
        kw.update(overrides)
        with pytest.raises(DimensionError, match=match):
            simulate(loop, kw.pop("q0"), kw.pop("v0"), kw.pop("t_final"), **kw)
    # unknown names of options are value errors of their own kind
    for overrides, match in [
        (dict(method="leapfrog"), r"unknown integration method 'leapfrog'; use one of "
                                  r"\['DOP853', 'RK45', 'RK23', 'Radau', 'BDF', 'LSODA', 'rk4', "
                                  r"'euler'\]"),
        (dict(backend="gpu"), r"backend must be 'auto', 'python' or 'compiled'; got 'gpu'"),
        (dict(rtol=float("nan")), r"rtol must be finite and > 0; received nan"),
        (dict(atol=0.0), r"atol must be finite and > 0; received 0.0"),
        (dict(rtol=0.0, atol=0.0), r"rtol must be finite and > 0; received 0.0"),
    ]:
        with pytest.raises(OptionError, match=match) as info:
            simulate(loop, q0, v0, 1.0, **overrides)
        assert isinstance(info.value, ValueError)


def test_reaching_loop_runs_under_simulate(seed000):
    """reaching_loop + simulate is the scenario's loop: identical trajectories."""
    loop = reaching_loop(seed000.system, [0.3, 0.0], np.diag([40.0, 40.0]), [4.0, 1.0],
                         coupling="spring", lam=0.5, sign_map=-1.0)
    a = simulate(loop, seed000.q0(), np.zeros(4), 0.5)
    b = simulate(seed000.closed_loop("mirror"), seed000.q0(), np.zeros(4), 0.5)
    np.testing.assert_array_equal(a.q, b.q)
    assert re.fullmatch(r"Trajectory\(N=51, t=\[0, 0.5\] s, n=2, k=2\)", repr(a))


# ---- the two backends -------------------------------------------------------------------------
BACKEND_ATOL_RAD = 1e-10
"""Compiled vs Python run of the same loop [rad]: the same physics, evaluated in another
order; measured 2.8e-12 rad over seed 000's whole 60 s, ≤ 1e-13 rad over 2 s."""


@needs_compiled
@pytest.mark.parametrize("coupling", scenarios.COUPLINGS)
@pytest.mark.parametrize("method", ["DOP853", "rk4"])
def test_backends_agree(seed000, coupling, method):
    """backend='compiled' (what 'auto' picks) and backend='python' give the same run."""
    a = seed000.simulate(coupling, t_final=2.0, method=method, backend="python")
    b = seed000.simulate(coupling, t_final=2.0, method=method, backend="auto")
    assert (a.info["backend"], b.info["backend"]) == ("python", "compiled")
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=BACKEND_ATOL_RAD)
    np.testing.assert_allclose(b.storage, a.storage, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.dissipation, a.dissipation, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.tau_left, a.tau_left, rtol=0, atol=1e-8)  # K·1e-10 rad


@needs_compiled
def test_backends_agree_with_mixed_gravity_compensation():
    """Panda pair under gravity, right law without gravity compensation: both backends must
    give the same run (they differ by 0.41 rad after 0.2 s)."""
    from coopreach import TaskSpaceReaching

    sc = scenarios.get("panda-pair")
    system = sc.system
    n, k = system.left.nv, system.task_dim
    law_l = TaskSpaceReaching.create(sc.Kp, sc.Kd, sc.x_d, n, k)
    law_r = TaskSpaceReaching.create(sc.Kp, sc.Kd, sc.x_d, n, k, gravity_compensation=False)
    loop = ClosedLoop.from_laws(system, law_l, law_r, no_coupling(n))
    a = simulate(loop, sc.q0(), np.zeros(system.nv), 0.2, backend="python")
    b = simulate(loop, sc.q0(), np.zeros(system.nv), 0.2, backend="compiled")
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=BACKEND_ATOL_RAD)


# ---- budgets (issue: runs that never end) ----------------------------------------------
def _stiff_loop(seed000):
    """K_d = 1e9 N·m·s/rad: the adaptive integrator needs ~1e-10 s steps (it used to crawl)."""
    from coopreach import reaching_loop

    return reaching_loop(seed000.system, seed000.x_d, seed000.Kp, 1e9, coupling="spring",
                         sign_map=-1.0)


@pytest.mark.parametrize("backend", ["python", "auto"])
def test_stiff_run_stops_at_its_evaluation_budget(seed000, backend):
    from coopreach.exceptions import BudgetExceeded

    loop = _stiff_loop(seed000)
    with pytest.raises(BudgetExceeded, match=r"the run used \d+ right-hand-side evaluations "
                       r"by t = .* s, over its budget of 5000; the system is stiff") as info:
        simulate(loop, seed000.q0(), np.zeros(4), 60.0, max_evaluations=5000, backend=backend)
    partial = info.value.partial
    assert len(partial.t) >= 1 and partial.t[-1] < 60.0 and np.all(np.isfinite(partial.q))


def test_wall_time_budget_and_fixed_step_budget(seed000, monkeypatch):
    from coopreach.exceptions import BudgetExceeded, OptionError

    loop = _stiff_loop(seed000)
    with pytest.raises(BudgetExceeded, match=r"took .* s of wall time .* over its budget of "
                                             r"0.2 s; raise max_wall_s="):
        simulate(loop, seed000.q0(), np.zeros(4), 60.0, max_wall_s=0.2)
    # fixed steps: the count is known, so the budget is checked before any work
    with pytest.raises(BudgetExceeded, match=r"rk4 at dt = 1e-09 s over 10 s needs 40000000000 "
                                             r"evaluations, over the budget of 100000000"):
        simulate(seed000.closed_loop(), seed000.q0(), np.zeros(4), 10.0, method="rk4",
                 dt=1e-9, dt_out=0.01)
    monkeypatch.setenv("COOPREACH_MAX_EVALUATIONS", "100")
    with pytest.raises(BudgetExceeded, match="over the budget of 100"):
        simulate(seed000.closed_loop(), seed000.q0(), np.zeros(4), 1.0, method="rk4")
    monkeypatch.setenv("COOPREACH_MAX_EVALUATIONS", "lots")
    with pytest.raises(OptionError, match=r"environment variable COOPREACH_MAX_EVALUATIONS = "
                                          r"'lots' is not a number"):
        simulate(seed000.closed_loop(), seed000.q0(), np.zeros(4), 1.0)


def test_sample_and_memory_budgets_are_checked_before_the_run(seed000):
    """t_final = 1e12 s used to allocate 728 TiB (MemoryError); now a clear error at once."""
    from coopreach.exceptions import BudgetExceeded

    with pytest.raises(BudgetExceeded, match=r"a run of 1e\+12 s sampled every 0.01 s needs "
                                             r"100,000,000,000,001 output samples"):
        simulate(seed000.closed_loop(), seed000.q0(), np.zeros(4), 1e12)
    with pytest.raises(BudgetExceeded, match=r"above the budget of 10 samples"):
        simulate(seed000.closed_loop(), seed000.q0(), np.zeros(4), 1.0, max_samples=10)
