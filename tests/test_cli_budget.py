"""coopreach.budget: run sizes, their limits, and the integration settings' validators."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopreach import budget, scenarios
from coopreach.exceptions import BudgetExceeded, CoopreachError, OptionError


@pytest.mark.parametrize("t_final, dt_out", [(0.5, 0.01), (0.505, 0.01), (0.2, 0.07),
                                             (0.3, 0.1)])
def test_sample_count_is_what_simulate_produces(t_final, dt_out):
    """0, dt_out, 2 dt_out, ... and t_final itself: counted as the simulator samples."""
    traj = scenarios.get("planar2-shared-base").simulate(t_final=t_final, dt_out=dt_out)
    assert budget.output_sample_count(t_final, dt_out) == len(traj)
    assert budget.check_run_size(t_final, dt_out, 4, 4).samples == len(traj)


def test_bytes_bound_the_arrays_of_a_real_run():
    """The estimate covers the trajectory's arrays and the integrator's working copies
    (q, v and the dissipation integral), k = 3 assumed; planar arms (k = 2) stay below."""
    sc = scenarios.get("planar2-shared-base")
    traj = sc.simulate(t_final=0.5)
    nq, nv = sc.system.nq, sc.system.nv
    held = sum(a.nbytes for a in traj.arrays().values() if a.ndim and a.shape[0] == len(traj))
    working = len(traj) * 8 * (nq + nv + 1)
    size = budget.check_run_size(0.5, 0.01, nq, nv)
    assert held + working <= size.bytes <= 1.1 * (held + working)  # 2 of 37 columns: k = 3
    assert size.bytes == len(traj) * budget.bytes_per_sample(nq, nv)


def test_samples_above_the_budget_are_refused_with_the_numbers():
    with pytest.raises(BudgetExceeded, match=r"a run of 1e\+12 s sampled every 0\.01 s needs "
                       r"100,000,000,000,001 output samples \(2\.69e\+04 TiB\), above the "
                       r"budget of 10,000,000 samples; shorten t_final, raise dt_out, or raise "
                       r"the budget with max_samples= or the environment variable "
                       r"COOPREACH_MAX_SAMPLES") as info:
        budget.check_run_size(1e12, 0.01, 4, 4)
    assert isinstance(info.value, CoopreachError) and isinstance(info.value, RuntimeError)
    assert info.value.partial is None
    with pytest.raises(BudgetExceeded, match="more output samples than a float can count"):
        budget.check_run_size(1e308, 1e-3, 4, 4)


def test_bytes_above_the_budget_are_refused_with_the_numbers():
    """Two 7-joint arms (nq = nv = 14), 776 bytes a sample: 1 MiB holds 1,351 samples."""
    per = budget.bytes_per_sample(14, 14)
    with pytest.raises(BudgetExceeded, match=rf"needs 7\.4 MiB for its 10,001 samples \({per} "
                       r"bytes each for nq = 14, nv = 14\), above the budget of 1 MiB; .*"
                       r"max_bytes= or the environment variable COOPREACH_MAX_BYTES"):
        budget.check_run_size(100.0, 0.01, 14, 14, max_bytes=2**20)


def test_limits_come_from_keyword_then_environment_then_default(monkeypatch):
    assert budget.check_run_size(1.0, 0.01, 4, 4).samples == 101  # default: far below
    monkeypatch.setenv("COOPREACH_MAX_SAMPLES", "100")
    with pytest.raises(BudgetExceeded, match=r"101 output samples .* budget of 100 samples"):
        budget.check_run_size(1.0, 0.01, 4, 4)
    assert budget.check_run_size(1.0, 0.01, 4, 4, max_samples=101).samples == 101
    monkeypatch.setenv("COOPREACH_MAX_SAMPLES", "1e12")  # raised: 1e12 s at 10 ms still not
    with pytest.raises(BudgetExceeded, match=r"budget of 1,000,000,000,000 samples"):
        budget.check_run_size(1e12, 0.01, 4, 4)
    monkeypatch.setenv("COOPREACH_MAX_BYTES", "1_000")
    with pytest.raises(BudgetExceeded, match=r"above the budget of 1,000 bytes"):
        budget.check_run_size(1.0, 0.01, 4, 4)


@pytest.mark.parametrize("text", ["lots", "0", "-5", "1.5", "nan", "inf"])
def test_a_bad_limit_in_the_environment_is_an_option_error(text, monkeypatch):
    monkeypatch.setenv("COOPREACH_MAX_SAMPLES", text)
    with pytest.raises(OptionError, match=r"COOPREACH_MAX_SAMPLES.*(not a number|whole number "
                                          r">= 1)"):
        budget.check_run_size(1.0, 0.01, 4, 4)


def test_frame_count_matches_the_replay_and_is_capped(monkeypatch):
    """0.5 s at 30 fps is frames 0..15 (16); 1e12 s is refused; the cap is configurable."""
    assert budget.check_frame_count(0.5, 30.0, 1.0) == 16
    assert budget.check_frame_count(0.5, 30.0, 2.0) == 8
    with pytest.raises(BudgetExceeded, match=r"takes 30,000,000,000,001 frames, above the "
                       r"budget of 18,000; raise the speed"):
        budget.check_frame_count(1e12, 30.0, 1.0)
    with pytest.raises(BudgetExceeded, match="budget of 15"):
        budget.check_frame_count(0.5, 30.0, 1.0, max_frames=15)
    monkeypatch.setenv("COOPREACH_MAX_FRAMES", "16")
    assert budget.check_frame_count(0.5, 30.0, 1.0) == 16


@pytest.mark.parametrize("rtol, atol, bad", [
    (float("nan"), 1e-12, "rtol"), (0.0, 0.0, "rtol"), (1e-10, 0.0, "atol"),
    (-1e-6, 1e-12, "rtol"), (float("inf"), 1e-12, "rtol"), ("tight", 1e-12, "rtol"),
    (1e-10, None, "atol"),
])
def test_tolerances_must_be_finite_and_positive(rtol, atol, bad):
    """rtol = nan and rtol = atol = 0 spin at t = 0 today; refused with the value."""
    with pytest.raises(OptionError, match=rf"^{bad} must be (finite and > 0|a number); "
                                          rf"received .*; the defaults are rtol = 1e-10"):
        budget.check_tolerances(rtol, atol)
    assert budget.check_tolerances(1e-10, 1e-12) == (1e-10, 1e-12)


@pytest.mark.parametrize("dt, dt_out, pattern", [
    (0.0, 0.01, r"dt \[s\] must be finite and > 0; received 0\.0"),
    (float("nan"), 0.01, r"dt \[s\] must be finite and > 0; received nan"),
    (1e-3, float("inf"), r"dt_out \[s\] must be finite and > 0; received inf"),
    (1e-2, 1e-3, r"dt_out = 0\.001 s is shorter than the step dt = 0\.01 s; pass dt_out >= dt"),
])
def test_steps_must_be_finite_positive_and_ordered(dt, dt_out, pattern):
    with pytest.raises(OptionError, match=pattern):
        budget.check_steps(dt, dt_out)
    assert budget.check_steps(1e-3, 1e-2) == (1e-3, 1e-2)


def test_a_run_shorter_than_one_output_sample_is_refused():
    """t_final = 1e-300 "succeeds" today with the initial state alone."""
    with pytest.raises(OptionError, match=r"t_final = 1e-300 s is shorter than one output "
                       r"sample \(dt_out = 0\.01 s\), so the run would hold the initial state "
                       r"only; pass t_final >= dt_out or a smaller dt_out"):
        budget.check_duration(1e-300, 0.01)
    with pytest.raises(OptionError, match=r"t_final \[s\] must be finite and > 0"):
        budget.check_duration(math.nan, 0.01)
    assert budget.check_duration(0.01, 0.01) == (0.01, 0.01)
    assert isinstance(OptionError("x"), ValueError)


def test_budget_defaults_are_far_above_every_deck_run():
    """Every registered scenario's default run fits the defaults by a factor of 100 or more
    (nq = nv = 14 bounds every pair: the largest arms have 7 joints)."""
    for name in scenarios.names():
        sc = scenarios.get(name)
        n = budget.output_sample_count(sc.t_final, 0.01)
        assert n * 1000 < budget.DEFAULT_MAX_SAMPLES
        assert n * budget.bytes_per_sample(14, 14) * 100 < budget.DEFAULT_MAX_BYTES
    assert np.isclose(budget.DEFAULT_MAX_FRAMES / 30.0, 600.0)  # 10 minutes at 30 fps
