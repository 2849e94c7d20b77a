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
