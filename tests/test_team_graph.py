"""The coupling graph and the team: matrices against hand-computed ones, the Laplacian form
of the torques, and the errors for bad graphs and teams."""

from __future__ import annotations

import numpy as np
import pytest

from coopreach.exceptions import DimensionError, GainError, ModelError, OptionError, WrongTypeError
from coopreach.model.planar import URDF_DIR
from coopreach.system.arm import load_arm
from coopreach.team import CouplingGraph, Edge, Team, TeamLoop, arm_damping, edge_terms

ONE_DOF = URDF_DIR / "linear_1dof.urdf"


def one_dof_team(n: int) -> Team:
    return Team.from_arms([load_arm(ONE_DOF, "end_point", name=f"a{i}") for i in range(n)])


# ---- matrices, by hand ------------------------------------------------------------------------
def test_ring_path_star_complete_laplacians_by_hand() -> None:
    ring4 = np.array([[2, -1, 0, -1], [-1, 2, -1, 0], [0, -1, 2, -1], [-1, 0, -1, 2]])
    path3 = np.array([[1, -1, 0], [-1, 2, -1], [0, -1, 1]])
    star4 = np.array([[3, -1, -1, -1], [-1, 1, 0, 0], [-1, 0, 1, 0], [-1, 0, 0, 1]])
    complete3 = np.array([[2, -1, -1], [-1, 2, -1], [-1, -1, 2]])
    for name, n, L in (("ring", 4, ring4), ("path", 3, path3), ("star", 4, star4),
                       ("complete", 3, complete3)):
        g = CouplingGraph.named(name, n)
        np.testing.assert_array_equal(g.laplacian(), L)  # integers: exact
        np.testing.assert_array_equal(g.adjacency(), np.diag(np.diag(L)) - L)
        np.testing.assert_array_equal(g.degrees(), np.diag(L))
        assert g.balanced and g.undirected


def test_weighted_directed_and_signed_matrices_by_hand() -> None:
    # 0 <- 1 (w 2), 1 <- 2 (w 0.5), 2 <- 0 (w 1): a directed cycle, unbalanced weights
    g = CouplingGraph.from_edges(3, [(0, 1, 2.0), (1, 2, 0.5), (2, 0)], directed=True)
    A = np.array([[0, 2.0, 0], [0, 0, 0.5], [1.0, 0, 0]])
    np.testing.assert_array_equal(g.adjacency(), A)
    np.testing.assert_array_equal(g.laplacian(), np.diag([2.0, 0.5, 1.0]) - A)
    assert not g.balanced and not g.undirected
    assert g.neighbours(0) == [1] and g.neighbours(1) == [2]
    # an undirected mirror edge and a plain one: the signed Laplacian of joint 1 flips one
    s = CouplingGraph.from_edges(3, [(0, 1, 1.0, [1, -1]), (1, 2, 3.0)])
    np.testing.assert_array_equal(s.signed_laplacian(0), [[1, -1, 0], [-1, 4, -3], [0, -3, 3]])
    np.testing.assert_array_equal(s.signed_laplacian(1), [[1, 1, 0], [1, 4, -3], [0, -3, 3]])


def test_spring_edges_give_minus_k_laplacian_q() -> None:
    """Undelayed springs of gain k on every edge: τ = −k L q (1-DOF arms, S = +1), and
    −k L_S q with a sign map; for a directed graph the receivers' rows only."""
    rng = np.random.default_rng(3)
    team = one_dof_team(5)
    q, v = rng.normal(size=5), rng.normal(size=5)
    for g in (CouplingGraph.named("ring", 5, weight=0.7), CouplingGraph.named("star", 5),
              CouplingGraph.from_edges(5, [(0, 1, 1.0, [-1]), (2, 3, 2.0), (4, 2, 0.5)]),
              CouplingGraph.from_edges(5, [(0, 1, 2.0), (1, 2), (3, 4), (4, 0)],
                                       directed=True)):
        loop = TeamLoop(team, g, edge_terms(team, g, "spring", 1.5))
        np.testing.assert_allclose(loop.torques(0.0, q, v), -1.5 * g.signed_laplacian(0) @ q,
                                   rtol=0, atol=1e-14)  # a few products of O(1) numbers
        damper = TeamLoop(team, g, edge_terms(team, g, "damper", 0.4))
        np.testing.assert_allclose(damper.torques(0.0, q, v),
                                   -0.4 * g.signed_laplacian(0) @ v, rtol=0, atol=1e-14)


def test_team_stacks_and_splits_per_arm() -> None:
    arms = [load_arm("planar_2link_a", "end_point", name=f"a{i}",
                     base_placement=[0.5 * i, 0.0, 0.0]) for i in range(3)]
    team = Team.from_arms(arms)
    assert (team.nq, team.nv, team.n_arms, team.task_dim) == (6, 6, 3, 2)
    parts = [np.array([0.1, 0.2]), np.array([0.3, 0.4]), np.array([0.5, 0.6])]
    q = team.join(parts, "q")
    for got, want in zip(team.split(q, "q"), parts, strict=True):
        np.testing.assert_array_equal(got, want)
    for i, x in enumerate(team.end_points(q)):  # each arm at its own base
        np.testing.assert_allclose(x, arms[i].end_point(parts[i]), atol=1e-15)
    M = team.mass_matrix(q)
    np.testing.assert_allclose(M[2:4, 2:4], arms[1].mass_matrix(parts[1]), atol=1e-14)
    assert np.all(M[0:2, 2:6] == 0)  # the arms are apart: block-diagonal, exactly


# ---- errors -----------------------------------------------------------------------------------
@pytest.mark.parametrize(("make", "error", "match"), [
    (lambda: CouplingGraph.from_edges(3, [(0, 3)]), ModelError, "names arm 3.*arms 0 … 2"),
    (lambda: CouplingGraph.from_edges(3, [(1, 1)]), ModelError, "self loop"),
    (lambda: CouplingGraph.from_edges(3, [(0, 1, 0.0)]), GainError, "weight w = 0.0"),
    (lambda: CouplingGraph.from_edges(3, [(0, 1, -2.0)]), GainError, "finite number > 0"),
    (lambda: CouplingGraph.from_edges(3, [(0, 1, float("nan"))]), GainError, "weight"),
    (lambda: CouplingGraph.from_edges(3, [(0, 1), (1, 0)]), ModelError, "repeats"),
    (lambda: CouplingGraph.from_edges(3, []), ModelError, "no edge"),
    (lambda: CouplingGraph.from_edges(1, [(0, 0)]), ModelError, "at least 2 arms"),
    (lambda: CouplingGraph.named("ring", 1), ModelError, "at least 2 arms"),
    (lambda: CouplingGraph.named("ring", 2), OptionError, "use the graph 'path'"),
    (lambda: CouplingGraph.named("lattice", 4), OptionError, "ring, path, star, complete"),
    (lambda: CouplingGraph.from_edges(3, [(0, 1, 1.0, [1, 0.5])]), DimensionError, "±1"),
    (lambda: CouplingGraph.from_edges(3, [(0, "b")]), WrongTypeError, "arm indices"),
    (lambda: CouplingGraph.from_edges(2.5, [(0, 1)]), WrongTypeError, "integer"),
])
def test_bad_graphs_are_refused(make, error, match) -> None:
    with pytest.raises(error, match=match):
        make()


def test_bad_teams_and_edges_are_refused() -> None:
    with pytest.raises(ModelError, match="at least 2 arms; received 1"):
        Team.from_arms([load_arm(ONE_DOF, "end_point")])
    with pytest.raises(WrongTypeError, match="arm 1 is"):
        Team.from_arms([load_arm(ONE_DOF, "end_point"), "arm"])
    team = one_dof_team(3)
    wrong = CouplingGraph.from_edges(3, [(0, 1, 1.0, [1, -1])])
    with pytest.raises(DimensionError, match="sign map of length 2.*expected 1"):
        edge_terms(team, wrong, "spring", 1.0)
    ring = CouplingGraph.named("ring", 3)
    with pytest.raises(OptionError, match="no edge coupling 'wave'"):
        edge_terms(team, ring, "wave", 1.0)
    with pytest.raises(OptionError, match="needs Λ"):
        edge_terms(team, ring, "output", 1.0)
    directed = CouplingGraph.from_edges(3, [(0, 1), (1, 2)], directed=True)
    with pytest.raises(OptionError, match=r"\(1, 0\).*not a direction of the graph"):
        edge_terms(team, directed, "spring", 1.0, delay={(1, 0): 0.1})  # never dropped
    with pytest.raises(OptionError, match="arm index 3"):
        arm_damping(team, 3, 1.0)
    with pytest.raises(OptionError, match="the graph has 4 arms, the team 3"):
        TeamLoop(team, CouplingGraph.named("ring", 4), [])


def test_a_delay_is_given_per_direction() -> None:
    team = one_dof_team(3)
    g = CouplingGraph.from_edges(3, [(0, 1), (1, 2)])
    terms = edge_terms(team, g, "spring", 1.0, delay={(0, 1): 0.2, (2, 1): 0.05})
    T = [(t.inner.delay_left.T0, t.inner.delay_right.T0) for t in terms]
    assert T == [(0.2, 0.0), (0.0, 0.05)]  # (T_ij, T_ji) of edges 0-1 and 1-2
    assert Edge(0, 1).describe() == "0-1" and Edge(0, 1, directed=True).describe() == "0<-1"


def test_a_directed_graph_runs_without_the_proof() -> None:
    team = one_dof_team(3)
    g = CouplingGraph.from_edges(3, [(0, 1), (1, 2), (2, 0)], directed=True)
    loop = TeamLoop(team, g, [arm_damping(team, i, 1.0) for i in range(3)]
                    + edge_terms(team, g, "spring", 1.0))
    assert not loop.proof_applies and "directed edges" in loop.proof_note
    undirected = CouplingGraph.named("ring", 3)
    assert TeamLoop(team, undirected, edge_terms(team, undirected, "spring", 1.0)).proof_applies


def test_an_edge_between_arms_of_unequal_joints_is_refused() -> None:
    arms = [load_arm("planar_2link_a", "end_point", name="two"),
            load_arm("planar_4link", "end_point", name="four", base_placement=[1.0, 0, 0])]
    team = Team.from_arms(arms)
    with pytest.raises(DimensionError, match="arm 0 \\(2 joints\\) and arm 1 \\(4 joints\\)"):
        edge_terms(team, CouplingGraph.named("path", 2), "spring", 1.0)
    seen = []
    loop = TeamLoop(team, CouplingGraph.named("path", 2),
                    [arm_damping(team, 0, [1.0, 1.0]), arm_damping(team, 1, 0.5)])
    from coopreach.team import simulate_team

    simulate_team(loop, np.full(6, 0.1), np.zeros(6), 0.2, progress=seen.append)
    assert seen and seen[-1] == pytest.approx(0.2)  # s: the run reported its progress
