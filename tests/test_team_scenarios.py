"""The team scenarios beyond the oracle: three planar arms around one target with every edge
kind, and four Pandas around a table with mirror maps derived per edge."""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.robots.catalogue import sign_map
from coopreach.team.conditions import largest_rise
from coopreach.team.mirror import mirror_sign_map

RISE_J = 1e-9
"""Largest rise of V allowed on an undelayed passive team [J]: integration at rtol 1e-10
against V(0) of 25-170 J (measured 0.0: V decreases at every sample)."""


@pytest.mark.parametrize("kind", ["none", "spring", "damper", "output"])
def test_three_planar_arms_with_every_edge_kind(kind: str) -> None:
    sc = scenarios.get("planar2-three-ring", coupling=kind)
    tr = sc.simulate(2.0)
    assert largest_rise(tr.storage) <= RISE_J
    assert np.abs(tr.storage + tr.dissipation - tr.storage[0]).max() <= 1e-7 * tr.storage[0]
    dis = tr.disagreement()
    if kind in ("spring", "output"):  # position feedback between the arms: they agree
        assert dis[-1] < 0.01 * dis[0]  # measured 2.97 rad -> 4.8e-4 / 7.0e-3 rad in 2 s
    else:  # alone, or velocity only: each arm's own elbow, no agreement of positions
        assert dis[-1] > 0.5 * dis[0]  # measured 3.46 (none) and 3.28 rad (damper)


def test_four_pandas_mirror_maps_are_derived_per_edge() -> None:
    sc = scenarios.get("panda4-table-ring")
    graph = sc.coupling_graph()
    for e in graph.edges:  # the neighbours mirror each other about their bisector plane
        np.testing.assert_array_equal(e.sign_map, sign_map("panda_pair"))
    np.testing.assert_array_equal(mirror_sign_map(sc.system, 0, 1), sign_map("panda_pair"))
    tr = sc.simulate(0.3)
    assert largest_rise(tr.storage) <= RISE_J
    assert all(tr.q_arm(i).shape == (31, 7) for i in range(4))
    start = tr.disagreement()[0]
    assert tr.disagreement()[-1] < start  # on its way: 1.32 rad at 0 s


def test_each_arm_has_its_own_law() -> None:
    """Per-arm gains and targets: four 1-DOF arms regulated to their own q_d (no coupling),
    then the same with a ring of springs, which pulls them towards each other."""
    from coopreach.team import simulate_team, team_loop

    sc = scenarios.get("linear-1dof-ring", n_arms=4)
    q_d = [[0.2], [-0.1], [0.05], [0.0]]
    alone = team_loop(sc.system, sc.coupling_graph(), "none", None, [2.0, 3.0, 2.5, 4.0],
                      law="joint", Kp=[10.0, 20.0, 15.0, 30.0], q_d=q_d)
    tr = simulate_team(alone, sc.q0(), np.zeros(4), 10.0)
    # rad: the slowest arm (K_d 2, K_p 10, Re s = −1) decays as e^{−t}; measured 7.9e-7
    np.testing.assert_allclose(tr.q[-1], np.ravel(q_d), rtol=0, atol=2e-6)
    coupled = team_loop(sc.system, sc.coupling_graph(), "spring", 5.0, [2.0, 3.0, 2.5, 4.0],
                        law="joint", Kp=[10.0, 20.0, 15.0, 30.0], q_d=q_d)
    tc = simulate_team(coupled, sc.q0(), np.zeros(4), 10.0)
    assert np.ptp(tc.q[-1]) < 0.5 * np.ptp(np.ravel(q_d))  # narrower spread: 0.14 vs 0.30
