"""The strong oracle: for N = 2 a team on one edge is today's DualArm pair, run for run.

The team is built from the pair's own arms with the team's builders (arm laws, one edge of
the graph ``path``), not from the pair's terms, and run on the same Python driver; the pair
is the scenario's :class:`~coopreach.ClosedLoop`. Same model (both append the arms in
order), same terms, same sums: the runs agree to 1e-9 rad (the brief's bound), and measured
they agree bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.sim import simulate
from coopreach.team import CouplingGraph, Team, simulate_team, team_loop

AGREE_RAD = 1e-9
"""The runs' largest difference in q [rad]: what the oracle promises (measured 0.0)."""


def pair_and_team(label: str, delay: float, t_final: float = 2.0):
    sc = scenarios.get("planar2-shared-base", delay=delay, Lambda=5.0)
    pair = sc.closed_loop(label)
    edge = pair.coupling.terms[0]
    q0, v0 = np.concatenate([sc.q0_left, sc.q0_right]), np.zeros(4)
    tp = simulate(pair, q0, v0, t_final, backend="python")
    team = Team.from_arms([sc.system.left, sc.system.right])
    graph = CouplingGraph.named("path", 2, sign_map=edge.sign_map)
    kind = {"mirror": "spring", "velocity": "damper", "output": "output"}[label]
    loop = team_loop(team, graph, kind, edge.K_left, sc.Kd, law="reaching", Kp=sc.Kp,
                     x_d=sc.x_d, Lambda=getattr(edge, "Lambda", None), delay=delay)
    return tp, simulate_team(loop, q0, v0, t_final)


@pytest.mark.parametrize(("label", "delay"), [("mirror", 0.0), ("velocity", 0.0),
                                              ("output", 0.0), ("mirror", 0.04)])
def test_two_arm_team_reproduces_the_pair(label: str, delay: float) -> None:
    tp, tt = pair_and_team(label, delay)
    assert np.abs(tt.q - tp.q).max() <= AGREE_RAD
    np.testing.assert_allclose(tt.v, np.hstack([tp.v_left, tp.v_right]), rtol=0,
                               atol=AGREE_RAD)  # rad/s, same bound
    np.testing.assert_allclose(tt.storage, tp.storage, rtol=1e-9, atol=0)  # same terms
    np.testing.assert_allclose(tt.dissipation, tp.dissipation, rtol=1e-9, atol=1e-15)
    arrays = tt.arrays()  # the pair's names for N = 2, beside the team's
    np.testing.assert_array_equal(arrays["q_left"], arrays["q_arm0"])
    np.testing.assert_array_equal(arrays["x_right"], tt.x[1])
    np.testing.assert_allclose(tt.disagreement(), np.linalg.norm(
        tp.q_left - tp.sign_map * tp.q_right, axis=1), rtol=0, atol=1e-12)
    if delay:
        assert tt.info["power_balance_with_supply_max_J"] == pytest.approx(
            tp.info["power_balance_with_supply_max_J"], rel=1e-6)


def test_two_pandas_under_gravity_reproduce_the_panda_pair() -> None:
    """In 3-D under gravity: the team adds g(q) as the pair's law does, and its storage has
    the same gravity potentials (7 joints per arm, the mirror map (−, +, −, +, −, +, −))."""
    sc = scenarios.get("panda-pair")
    pair = sc.closed_loop("mirror")
    edge = pair.coupling.terms[0]
    q0, v0 = np.concatenate([sc.q0_left, sc.q0_right]), np.zeros(14)
    tp = simulate(pair, q0, v0, 0.3, backend="python")
    team = Team.from_arms([sc.system.left, sc.system.right])
    loop = team_loop(team, CouplingGraph.named("path", 2, sign_map=edge.sign_map), "spring",
                     edge.K_left, sc.Kd, law="reaching", Kp=sc.Kp, x_d=sc.x_d)
    tt = simulate_team(loop, q0, v0, 0.3)
    assert np.abs(tt.q - tp.q).max() <= AGREE_RAD
    np.testing.assert_allclose(tt.storage, tp.storage, rtol=1e-9, atol=0)
    np.testing.assert_allclose(tt.x[0], tp.x_left, rtol=0, atol=1e-12)  # m
