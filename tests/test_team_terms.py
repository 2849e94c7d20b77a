"""Terms written for a pair's state on a team's edges: energy terms (V and R, derived)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from coopreach.delays import DelayProfile
from coopreach.exceptions import OptionError
from coopreach.model.planar import URDF_DIR
from coopreach.system.arm import load_arm
from coopreach.team import (
    CouplingGraph,
    Team,
    TeamLoop,
    arm_damping,
    edge_terms,
    on_edge_compact,
    simulate_team,
)
from coopreach.team.conditions import largest_rise
from coopreach.terms import DelayedSpring, EnergyTerm


@dataclass(frozen=True, eq=False)
class HardeningSpring(EnergyTerm):
    """V = ½ k₁ e² + ¼ k₃ e⁴, e = q_L − q_R (SPEC §8), for 1-DOF arms."""

    k1: float = 1.0  # N·m/rad
    k3: float = 0.0  # N·m/rad³

    def potential(self, a):  # noqa: D102
        e = a.q_left[0] - a.q_right[0]
        return 0.5 * self.k1 * e ** 2 + 0.25 * self.k3 * e ** 4


def ring_team(n: int = 4) -> tuple[Team, CouplingGraph]:
    team = Team.from_arms([load_arm(URDF_DIR / "linear_1dof.urdf", "end_point", name=f"a{i}")
                           for i in range(n)])
    return team, CouplingGraph.named("ring", n)


def test_an_energy_term_on_every_edge_is_the_spring_when_linear() -> None:
    team, g = ring_team()
    damping = [arm_damping(team, i, 1.0) for i in range(4)]
    energy = TeamLoop(team, g, damping + [on_edge_compact(HardeningSpring(1.0), team, e)
                                          for e in g.edges])
    spring = TeamLoop(team, g, damping + edge_terms(team, g, "spring", 1.0))
    q0 = np.array([0.1, -0.05, 0.02, 0.0])
    a = simulate_team(energy, q0, np.zeros(4), 3.0)
    b = simulate_team(spring, q0, np.zeros(4), 3.0)
    # derived derivatives of ½ k e² are exactly k e: same runs to round-off (measured 0.0)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.storage, b.storage, rtol=0, atol=1e-12)
    assert "on edge 3-0" in a.info["terms"][-1]


def test_a_hardening_spring_on_a_ring_is_passive() -> None:
    team, g = ring_team()
    loop = TeamLoop(team, g, [arm_damping(team, i, 1.0) for i in range(4)]
                    + [on_edge_compact(HardeningSpring(1.0, 50.0), team, e) for e in g.edges])
    tr = simulate_team(loop, np.array([0.1, -0.05, 0.02, 0.0]), np.zeros(4), 3.0)
    assert largest_rise(tr.storage) <= 1e-12  # J; V of 0.03 J, rtol 1e-10
    assert np.abs(tr.storage + tr.dissipation - tr.storage[0]).max() <= 1e-10  # J


def test_a_term_that_reads_the_past_is_refused_on_the_pair_state() -> None:
    team, g = ring_team()
    delayed = DelayedSpring(np.ones(1), np.eye(1), np.eye(1),
                            delay_left=DelayProfile.constant(0.1))
    with pytest.raises(OptionError, match="reads the past"):
        on_edge_compact(delayed, team, g.edges[0])
