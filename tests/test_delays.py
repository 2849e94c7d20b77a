"""Couplings across communication delays (SPEC §6.1, issue 13): profiles, the past, the
delay-differential runs, their storage identities and the exact stability boundary."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.delays.boundary import exact_damping_boundary_1dof
from coopreach.delays.history import History
from coopreach.delays.profiles import MIN_DELAY, DelayProfile, breakpoints
from coopreach.exceptions import GainError, OptionError, SimulationDiverged
from coopreach.sim import available

ROUNDOFF = 1e-12
"""Sums of a few O(1) products in double precision."""
FD_STEP = 1e-6
"""Central-difference step for Ṫ [s]; error h² T''' / 6 ≈ 1e-12 · a ω³."""


def seed000(**overrides):
    return replace(scenarios.get("planar2-shared-base"), **overrides)


# ---- profiles ------------------------------------------------------------------------------
@pytest.mark.parametrize("profile", [DelayProfile.constant(0.02),
                                     DelayProfile.sine(0.05, 0.02, 5.0),
                                     DelayProfile.jitter(0.05, 0.02, 0.3, seed=4)])
def test_profiles_keep_their_stated_bounds(profile):
    t = np.linspace(0.0, 60.0, 600001)
    T = profile.T(t)
    assert T.min() >= profile.T_min - ROUNDOFF and T.max() <= profile.T_max + ROUNDOFF
    Td = profile.T_dot(t)
    assert np.abs(Td).max() <= profile.rate_max + ROUNDOFF < 1.0
    fd = (profile.T(t[1:-1] + FD_STEP) - profile.T(t[1:-1] - FD_STEP)) / (2 * FD_STEP)
    np.testing.assert_allclose(Td[1:-1], fd, rtol=0, atol=1e-8)


def test_jitter_is_seeded_and_uses_its_bounds():
    a, b = DelayProfile.jitter(0.05, 0.02, 0.3, seed=1), DelayProfile.jitter(0.05, 0.02, 0.3, 1)
    assert np.array_equal(a.omegas, b.omegas)
    assert abs(a.T_max - 0.07) < ROUNDOFF and a.rate_max <= 0.3 + ROUNDOFF
    assert not np.array_equal(a.phases, DelayProfile.jitter(0.05, 0.02, 0.3, seed=2).phases)


@pytest.mark.parametrize("make, match", [
    (lambda: DelayProfile.constant(-0.01), "finite and >= 0"),
    (lambda: DelayProfile.constant(float("nan")), "finite and >= 0"),
    (lambda: DelayProfile.sine(0.05, 0.02, 60.0), "Ṫ < 1"),
    (lambda: DelayProfile.sine(0.02, 0.02, 1.0), "must stay"),
    (lambda: DelayProfile.jitter(0.05, 0.01, 1.0), "must be < 1"),
    (lambda: DelayProfile.create("pareto", 0.05), "unknown delay profile"),
])
def test_bad_delays_are_refused(make, match):
    with pytest.raises(OptionError, match=match):
        make()


def test_a_delay_longer_than_the_run_is_refused():
    with pytest.raises(OptionError, match="not shorter than the run"):
        seed000(delay_left=2.0, delay_right=2.0, Kd=np.diag([80.0, 80.0])).simulate(
            t_final=1.0)
    # a huge delay: the condition's message, not an OverflowError
    with pytest.raises(GainError, match=r"T̄_LR \+ T̄_RL = 2e\+300 s"):
        seed000(delay_left=1e300, delay_right=1e300).closed_loop()


def test_steps_longer_than_the_delay_and_implicit_methods_are_refused():
    sc = seed000(delay_left=0.02, delay_right=0.02)
    with pytest.raises(OptionError, match="longer than the smallest delay"):
        sc.simulate(t_final=0.1, method="rk4", dt=0.05, dt_out=0.05)
    with pytest.raises(OptionError, match="cannot integrate a delayed coupling"):
        sc.simulate(t_final=0.1, method="Radau")


# ---- the past ------------------------------------------------------------------------------
def test_hermite_history_is_exact_for_cubics_and_constant_before_zero():
    f = lambda t: np.array([1 + 2 * t - t**2 + 0.5 * t**3])  # noqa: E731
    df = lambda t: np.array([2 - 2 * t + 1.5 * t**2])  # noqa: E731
    h = History(f(0.0), order=3)
    for t in np.cumsum(np.r_[0.0, np.random.default_rng(0).uniform(0.01, 0.1, 30)]):
        h.record(t, f(t), df(t))
    for t in np.linspace(0.0, h.t_last, 97):
        np.testing.assert_allclose(h.at(t), f(t), rtol=0, atol=1e-13)
    np.testing.assert_array_equal(h.at(-0.3), f(0.0))


def test_history_drops_what_no_query_reaches():
    h = History(np.zeros(2), order=1, keep=0.05)
    for t in np.arange(0.0, 10.0, 1e-3):
        h.record(t, np.array([t, 0.0]), np.array([1.0, 0.0]))
    assert len(h) < 60
    assert abs(h.at(h.t_last - 0.04)[0] - (h.t_last - 0.04)) < 1e-12


def test_breakpoints_are_the_arrivals_of_earlier_breakpoints():
    b = breakpoints([DelayProfile.constant(0.02), DelayProfile.constant(0.03)], 0.1, depth=3)
    np.testing.assert_allclose(b, [0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09], atol=1e-12)
    p = DelayProfile.sine(0.05, 0.02, 5.0)
    (first, *_), = [breakpoints([p], 1.0, depth=1)]
    assert abs(first - p.T(first)) < 1e-12


# ---- the exact boundary, independently ----------------------------------------------------
BELOW, ABOVE = 0.8, 1.2
"""Damping factors on the exact boundary b*: far enough for the growth or decay to show in
40 s (the crossing root's real part is ≈ ∓0.05 · b*/2 s⁻¹ there)."""


@pytest.mark.parametrize("T", [0.05, 0.2, 0.5])
def test_simulation_agrees_with_the_exact_boundary(T):
    b_star = exact_damping_boundary_1dof(10.0, 20.0, T).critical
    assert b_star < 20.0 * T  # the sufficient condition b > K_c T is stricter
    amplitude = {}
    for factor in (BELOW, ABOVE):
        sc = replace(scenarios.get("linear-1dof-pair"), delay_left=T, delay_right=T,
                     Kd=factor * b_star)
        try:
            tr = sc.simulate(t_final=40.0, enforce_theorem=False)
            amplitude[factor] = float(np.abs(np.r_[tr.q_left[-300:], tr.q_right[-300:]]).max())
        except SimulationDiverged:
            amplitude[factor] = np.inf
    assert amplitude[BELOW] > 0.1, amplitude  # started at 0.1 rad: grows
    assert amplitude[ABOVE] < 0.01, amplitude  # decays


# ---- storage identities -------------------------------------------------------------------
IDENTITY_RTOL = 1e-6
"""Krasovskii identity along a 5 s run, relative to V(0) = 22 J: integration accuracy at the
default rtol 1e-10 (measured 3.4e-7; 2.5e-8 at rtol 1e-12: it shrinks with the tolerance)."""


@pytest.mark.parametrize("profile, modulation, holds", [
    (dict(), False, True),
    (dict(delay_profile="sine", delay_amplitude=0.03, delay_omega=10.0), False, False),
    (dict(delay_profile="sine", delay_amplitude=0.03, delay_omega=10.0), True, True),
])
def test_krasovskii_identity_of_the_delayed_velocity_coupling(profile, modulation, holds):
    sc = replace(scenarios.get("planar2-shoulders"), delay_left=0.05, delay_right=0.05,
                 delay_modulation=modulation, **profile)
    tr = sc.simulate("velocity", t_final=5.0, backend="python", enforce_theorem=False)
    residual = float(np.abs(tr.power_balance_residual()).max())
    tol = IDENTITY_RTOL * tr.storage[0]
    if holds:
        assert residual < tol and tr.info["proof_applies"]
        assert float(np.diff(tr.storage).max()) < tol
    else:
        assert residual > 1e4 * tol and not tr.info["proof_applies"]
        # what is missing is the supply +½ Ṫ |v(t − T)|², reported
        # (integrated from the 10 ms samples: ≈ 1e-3 of it)
        assert tr.info["power_balance_with_supply_max_J"] < 1e-2 * residual


SUPPLY_J = 1e-3
"""The delayed spring's balance with its cross terms [J]: the supply is integrated from the
10 ms samples (Simpson, O(Δt⁴)), measured 3e-4 J over 10 s with V(0) ≈ 9 J."""


def test_delayed_spring_reports_its_cross_terms():
    tr = seed000(delay_left=0.02, delay_right=0.02).simulate(t_final=10.0)
    assert abs(tr.info["supply_work_J"]) > 0.1  # the delay's cross terms do work
    assert tr.info["power_balance_with_supply_max_J"] < SUPPLY_J


# ---- convergence and the two engines ------------------------------------------------------
CONVERGED_M = 1e-6
"""The issue's convergence bound on end points [m]."""


def test_seed000_with_20ms_delays_converges_to_a_tighter_run():
    sc = seed000(delay_left=0.02, delay_right=0.02)
    x = {}
    for name, kw in (("dop853", {}), ("tight", dict(rtol=1e-12, atol=1e-14)),
                     ("rk4", dict(method="rk4", dt=1e-3)),
                     ("rk4/2", dict(method="rk4", dt=5e-4))):
        tr = sc.simulate(t_final=20.0, **kw)
        x[name] = np.r_[tr.x_left[-1], tr.x_right[-1]]
    assert np.abs(x["dop853"] - x["tight"]).max() < CONVERGED_M
    assert np.abs(x["rk4"] - x["rk4/2"]).max() < CONVERGED_M
    assert np.abs(x["rk4"] - x["tight"]).max() < CONVERGED_M


PAST_ORDER_M = 1e-8
"""A delayed DOP853 run against an rtol 1e-13 run, at every sample [m]: its past is the
method's own 7th-order interpolant (measured 6.4e-10 m over 20 s; with a cubic Hermite past
it was 1.5e-5 m at isolated samples, the past's fourth order over 20 ms steps)."""


@pytest.fixture(scope="module")
def delayed_reference():
    """Seed 000 with 20 ms delays each way, 20 s at rtol 1e-13 on the Python path."""
    sc = seed000(delay_left=0.02, delay_right=0.02)
    return sc, sc.simulate(t_final=20.0, rtol=1e-13, atol=1e-15, backend="python")


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_delayed_adaptive_run_is_accurate_at_every_sample(backend, delayed_reference):
    if backend == "compiled" and not available():
        pytest.skip("compiled engine not built")
    sc, ref = delayed_reference
    tr = sc.simulate(t_final=20.0, backend=backend)
    for side in ("x_left", "x_right"):
        assert np.abs(getattr(tr, side) - getattr(ref, side)).max() < PAST_ORDER_M


AGREE_M = 1e-9
"""Compiled and Python paths: the same algorithm, summation order differs (≈ 1e-14 per
step), amplified by adaptive step selection to ≈ 1e-11."""


@pytest.mark.skipif(not available(), reason="compiled engine not built")
@pytest.mark.parametrize("kw", [dict(method="rk4", dt=1e-3), dict(), dict(method="euler",
                                                                          dt=1e-3)])
@pytest.mark.parametrize("coupling", ["mirror", "velocity"])
def test_compiled_and_python_paths_agree(kw, coupling):
    sc = seed000(delay_left=0.03, delay_right=0.02, delay_profile="sine",
                 delay_amplitude=0.01, delay_omega=3.0, delay_modulation=True)
    # 1.5 s: some 40 round trips of the 20-40 ms delays, most of the 3 rad/s sine's period
    runs = [sc.simulate(coupling, t_final=1.5, backend=b, enforce_theorem=False, **kw)
            for b in ("python", "compiled")]
    assert runs[1].info["backend"] == "compiled"
    np.testing.assert_allclose(runs[0].x_left, runs[1].x_left, rtol=0, atol=AGREE_M)
    np.testing.assert_allclose(runs[0].tau_right, runs[1].tau_right, rtol=0, atol=1e-6)
    np.testing.assert_allclose(runs[0].dissipation, runs[1].dissipation, rtol=0, atol=1e-8)


# ---- conditions ---------------------------------------------------------------------------
def test_the_sufficient_condition_raises_or_is_waived():
    sc = seed000(delay_left=0.1, delay_right=0.1)  # k_c (T_LR + T_RL)/2 = 2 > b = 1
    with pytest.raises(GainError, match=r"4 b_L b_R > k_c² \(T̄_LR \+ T̄_RL\)²"):
        sc.closed_loop()
    loop = sc.closed_loop(enforce_theorem=False)
    assert not loop.proof_applies and "4 b_L b_R = 4 <= 16" in loop.proof_note
    assert loop.proof_note.count("the delayed spring needs") == 1
    assert seed000(delay_left=0.02, delay_right=0.02).closed_loop().proof_applies


# (the output coupling crosses a delay as any coupling term: tests/test_delay_any_term.py)


# ---- the command line ---------------------------------------------------------------------
def test_cli_sets_the_delay(tmp_path):
    out = tmp_path / "res"
    r = subprocess.run([sys.executable, "-m", "coopreach", "run", "linear-1dof-pair", "--set",
                        "delay=0.05", "--t-final", "2", "--no-plots", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    summary = json.loads(next(out.rglob("summary.json")).read_text())
    assert summary["settings"]["delay"] == 0.05
    bad = subprocess.run([sys.executable, "-m", "coopreach", "run", "linear-1dof-pair",
                          "--set", "delay=-1", "--out", str(tmp_path / "bad")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "delay" in bad.stderr and not (tmp_path / "bad").exists()


def test_min_delay_is_stated():
    assert MIN_DELAY == 1e-4


# ---- the wave-variable channel ------------------------------------------------------------
WAVE_RTOL = 1e-5
"""Energy balance of the wave channel (lossless) with the arms' damping, relative to V(0),
RK4 at 1 ms: measured 3e-6 over 2 s (and 7e-7 at 0.5 ms: the recorded waves' Hermite past
converges at second order where it meets the round-trip kinks)."""


def test_the_wave_channel_is_passive_for_constant_delays():
    sc = seed000(delay_left=0.02, delay_right=0.03)
    tr = sc.simulate("wave", t_final=2.0)
    assert tr.info["method"] == "rk4" and tr.info["proof_applies"]
    scale = tr.storage[0]
    assert float(np.abs(tr.power_balance_residual()).max()) < WAVE_RTOL * scale
    assert float(np.diff(tr.storage).max()) < WAVE_RTOL * scale
    assert tr.storage_coupling.max() > 1e-3  # energy in transit is part of the storage
    assert np.all(tr.storage_coupling >= -1e-12)  # ½∫|o|² ≥ 0


def test_the_wave_channel_needs_a_delay_and_a_fixed_step():
    with pytest.raises(OptionError, match="needs a delay > 0 both ways"):
        seed000().closed_loop("wave")
    with pytest.raises(OptionError, match="fixed-step methods"):
        seed000(delay_left=0.02, delay_right=0.02).simulate("wave", t_final=0.1,
                                                            method="DOP853")
