"""The real-robot scenarios: they converge, stay within their limits, and keep V decreasing."""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.analysis.limits import limit_report
from coopreach.analysis.storage import decay_rate, redundant_storage

ROBOTS = ("talos-arms", "baxter-arms", "panda-pair")


@pytest.fixture(scope="module", params=ROBOTS)
def runs(request):
    sc = scenarios.get(request.param)
    return sc, {c: sc.simulate(c) for c in ("none", "mirror")}


def test_both_hands_reach_the_target(runs) -> None:
    sc, trajs = runs
    for traj in trajs.values():
        m = traj.metrics()
        # 1 mm: the scenarios run 15 s, about twice the slowest 1 mm settling time measured.
        assert m["final_error_left_m"] < 1e-3 and m["final_error_right_m"] < 1e-3
        assert m["settle_time_1mm_left_s"] < sc.t_final


def test_mirror_coupling_ends_mirrored_and_uncoupled_does_not(runs) -> None:
    _, trajs = runs
    # 1e-5 rad: the coupled runs end at <= 1e-5 rad (Panda, the slowest); the uncoupled
    # redundant arms keep a self-motion offset of 0.3-0.6 rad.
    assert trajs["mirror"].sync_error()[-1] < 1e-5
    assert trajs["none"].sync_error()[-1] > 0.1


def test_storage_never_increases_under_gravity(runs) -> None:
    _, trajs = runs
    for traj in trajs.values():
        # 1e-9 of V(0): DOP853 at rtol 1e-10 (measured 0 increase, residual <= 4e-12 V(0)).
        assert np.diff(traj.storage).max() <= 1e-9 * traj.storage[0]
        assert np.abs(traj.power_balance_residual()).max() <= 1e-9 * traj.storage[0]


def test_within_joint_limits_and_reports_peak_torque(runs) -> None:
    sc, trajs = runs
    rep = limit_report(sc.system, trajs["mirror"])
    assert rep["joint_limit_violation_left_rad"] == 0.0
    assert rep["joint_limit_violation_right_rad"] == 0.0
    assert 0.0 < rep["peak_torque_ratio_left"] < 1.0  # gains chosen to stay under the limits
    assert len(rep["peak_torque_left_Nm"]) == 7


def test_redundant_storage_w(runs) -> None:
    sc, trajs = runs
    traj = trajs["mirror"]
    kp = float(sc.Kp[0, 0])
    WL0, WR0 = redundant_storage(sc.system, traj, kp, 0.0)
    np.testing.assert_allclose(WL0, traj.storage_left, rtol=0, atol=1e-12)  # α = 0: W = V
    WL, WR = redundant_storage(sc.system, traj, kp, 0.05)
    assert min(WL.min(), WR.min()) >= 0.0  # the deck's W >= 0 for small α
    assert decay_rate(traj.t, WL + WR) > 0.0  # W decays (the deck's exponential claim)
