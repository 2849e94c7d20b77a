"""A directed graph's condition (Chopra & Spong 2006): damper edges, the coupling of the arms'
passive outputs q̇, keep the proof on a balanced, strongly connected graph, and record why
not on any other; every other edge kind still needs an undirected graph."""

from __future__ import annotations

import numpy as np
import pytest

from coopreach.model.planar import URDF_DIR
from coopreach.system.arm import load_arm
from coopreach.team import CouplingGraph, Team, simulate_team, team_loop
from coopreach.team.conditions import PASSIVE_OUTPUT_GRAPH

ONE_DOF = URDF_DIR / "linear_1dof.urdf"
N = 4
T_RUN = 20.0
"""Long enough for the velocities to synchronise: the slowest mode of the damped directed
ring decays as e^{−0.1 t} or faster (K_d = 0.1, D_c = 2)."""
STORAGE_RISE_J = 1e-9
"""What "never rises" allows: the storage sampled along a DOP853 run (rtol 1e-10) of a
non-increasing function; measured 0.0 J on the balanced ring."""
SYNC_RAD_S = 1e-9
"""Spread of the final velocities that counts as synchronised (measured 4e-13 rad/s; from
velocities of order 1 rad/s, 20 s of decay at rate >= 0.1 gives far below this)."""


def one_dof_team(n: int) -> Team:
    return Team.from_arms([load_arm(ONE_DOF, "end_point", name=f"a{i}") for i in range(n)])


def start() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    return 0.3 * rng.normal(size=N), rng.normal(size=N)


def directed(name: str) -> CouplingGraph:
    edges = {"ring": [(i, (i + 1) % N) for i in range(N)],  # each receives the next: balanced
             "path": [(i, i + 1) for i in range(N - 1)],   # unbalanced at both ends
             "star": [(0, j) for j in range(1, N)]}[name]  # the hub receives all
    return CouplingGraph.from_edges(N, edges, directed=True)


def test_strong_connectivity_of_the_graphs() -> None:
    assert directed("ring").strongly_connected and directed("ring").balanced
    assert not directed("path").strongly_connected and not directed("path").balanced
    assert not directed("star").strongly_connected
    assert CouplingGraph.named("ring", N).strongly_connected
    assert not CouplingGraph.from_edges(N, [(0, 1), (2, 3)]).strongly_connected


def test_damper_edges_on_a_balanced_directed_ring_keep_the_proof_and_synchronise() -> None:
    loop = team_loop(one_dof_team(N), directed("ring"), "damper", 2.0, 0.1)
    assert loop.proof_applies, loop.proof_note
    traj = simulate_team(loop, *start(), T_RUN)
    assert traj.summary()["storage_largest_rise_J"] <= STORAGE_RISE_J
    assert np.ptp(traj.v[-1]) < SYNC_RAD_S  # the outputs q̇_i agree


def test_an_unbalanced_directed_graph_records_why_and_its_storage_rises() -> None:
    loop = team_loop(one_dof_team(N), directed("path"), "damper", 2.0, 0.1)
    assert not loop.proof_applies
    note = loop.proof_note
    assert "not balanced" in note and "arm 0 receives weight 1, sends 0" in note
    assert "not strongly connected" in note
    traj = simulate_team(loop, *start(), T_RUN)
    # no guarantee, and indeed none: Σ E_i rises (measured +0.114 J)
    assert traj.summary()["storage_largest_rise_J"] > 0.05
    star = team_loop(one_dof_team(N), directed("star"), "damper", 2.0, 0.1)
    assert "not balanced" in star.proof_note and "not strongly connected" in star.proof_note


@pytest.mark.parametrize("kind", ["spring", "output"])
def test_other_edge_kinds_on_a_directed_graph_still_need_an_undirected_one(kind: str) -> None:
    loop = team_loop(one_dof_team(N), directed("ring"), kind, 1.0, 0.1, Lambda=5.0)
    assert not loop.proof_applies and "directed edges" in loop.proof_note
    assert PASSIVE_OUTPUT_GRAPH not in loop.proof_note


def test_an_undirected_graph_is_not_asked_for_balance() -> None:
    loop = team_loop(one_dof_team(N), CouplingGraph.named("path", N), "damper", 2.0, 0.1)
    assert loop.proof_applies, loop.proof_note
