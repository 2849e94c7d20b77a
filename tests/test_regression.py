"""Refactors keep the physics: every scenario under every coupling reproduces the end points
recorded on the commit named in tests/data/regression.npz (made by make_regression.py); a
scenario registered later was appended with the commit that added it (``added/NAME``).

- Fixed-step RK4 at 1 ms performs the same floating-point operations whatever the code's
  shape, up to reordered sums: end points within 1e-12 m (FIXED_ATOL_M).
- The default adaptive runs (those of ``coopreach reproduce``) may move an adaptive step when
  round-off is reordered; the step-size controller keeps the local error below rtol 1e-10,
  so end points agree within 1e-9 m (ADAPTIVE_ATOL_M).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coopreach import scenarios

DATA = np.load(Path(__file__).parent / "data" / "regression.npz")
FIXED_ATOL_M = 1e-12
ADAPTIVE_ATOL_M = 1e-9
DT_OUT = 0.1
"""The fixture's sampling [s]."""

RK4 = sorted({tuple(k.split("/")[1:3]) for k in DATA.files if k.startswith("rk4/")})
ADAPTIVE = sorted({tuple(k.split("/")[1:3]) for k in DATA.files if k.startswith("adaptive/")})


def _x(traj):
    return np.hstack([traj.x_left, traj.x_right])


def test_fixture_covers_every_scenario_and_coupling():
    assert {name for name, _ in RK4} == set(scenarios.names())
    assert {label for _, label in RK4} == set(scenarios.COUPLINGS)
    assert len(ADAPTIVE) == 21  # the runs of `coopreach reproduce`: 5 x 3 decks + 3 x 2 robots


@pytest.mark.parametrize("name, label", RK4, ids=[f"{n}-{c}" for n, c in RK4])
def test_rk4_end_points_unchanged(name, label):
    traj = scenarios.get(name).simulate(label, method="rk4", dt=1e-3, dt_out=DT_OUT)
    ref = DATA[f"rk4/{name}/{label}/x"]
    assert _x(traj).shape == ref.shape
    np.testing.assert_allclose(_x(traj), ref, rtol=0, atol=FIXED_ATOL_M)


@pytest.mark.slow
@pytest.mark.parametrize("name, label", ADAPTIVE, ids=[f"{n}-{c}" for n, c in ADAPTIVE])
def test_adaptive_end_points_unchanged(name, label):
    traj = scenarios.get(name).simulate(label, dt_out=DT_OUT)
    ref = DATA[f"adaptive/{name}/{label}/x"]
    assert _x(traj).shape == ref.shape
    np.testing.assert_allclose(_x(traj), ref, rtol=0, atol=ADAPTIVE_ATOL_M)
