"""Teams on the compiled engine (issue 29, "Compiled"): the engine agrees with the Python path.

An undelayed team compiles (every arm's law and every edge's spring, damper or output
coupling have compiled primitives) and runs in C++ by default; a delayed team keeps the
Python path and says why in its info. The engine's DOP853 steps as scipy's does but not
bitwise (its evaluation count differs by a few per cent), so the two runs are compared at
rtol = atol = 1e-12, where each is within ~1e-11 of the exact solution over a few seconds:
their end points must then agree to 1e-9 m (the brief's bound; measured ~5e-15 m).
"""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.codegen import use_dynamics
from coopreach.exceptions import OptionError
from coopreach.sim import available, compile_loop, simulate
from coopreach.team import (
    CouplingGraph,
    Team,
    TeamLoop,
    arm_damping,
    on_edge_compact,
    simulate_team,
    team_loop,
)
from coopreach.team.simulate import why_not_compiled_team
from coopreach.terms import CouplingSpring

pytestmark = pytest.mark.skipif(not available(), reason="the compiled engine was not built")

TIGHT = dict(rtol=1e-12, atol=1e-12)
"""Tolerances at which the engine's and scipy's DOP853 both sit ~1e-11 from the solution."""
AGREE_M = 1e-9
"""The brief's bound on the end points' difference, compiled vs Python [m]."""


def end_point_gap(a, b) -> float:
    """The largest difference between two team runs' end points over every arm [m]."""
    return max(float(np.abs(xa - xb).max()) for xa, xb in zip(a.x, b.x, strict=True))


@pytest.mark.parametrize(("name", "coupling", "t_final", "dynamics"), [
    ("planar2-three-ring", "spring", 3.0, "generated"),
    ("planar2-three-ring", "spring", 3.0, "pinocchio"),
    ("planar2-three-ring", "damper", 3.0, "pinocchio"),
    ("planar2-three-ring", "output", 3.0, "generated"),
    ("panda4-table-ring", "spring", 1.0, "pinocchio"),
    ("panda4-table-ring", "spring", 1.0, "generated")])
def test_compiled_team_agrees_with_the_python_path(name: str, coupling: str, t_final: float,
                                                   dynamics: str) -> None:
    sc = scenarios.get(name, coupling=coupling)
    tc = sc.simulate(t_final, dynamics=dynamics, **TIGHT)
    tp = sc.simulate(t_final, backend="python", **TIGHT)
    assert tc.info["backend"] == "compiled" and tp.info["backend"] == "python"
    assert tc.info["dynamics"] == dynamics  # N-arm generated dynamics: every arm's frame
    assert end_point_gap(tc, tp) <= AGREE_M
    assert np.abs(tc.q - tp.q).max() <= AGREE_M  # rad, the same bound
    # the torques at the samples come from the same Python formula at nearly the same state
    np.testing.assert_allclose(tc.tau, tp.tau, rtol=0, atol=1e-7)  # N·m: ≤ 1e-9 × gains
    assert tc.info["power_balance_with_supply_max_J"] < 1e-6  # J, rtol 1e-12 over seconds


def test_fixed_step_team_on_the_engine_matches_the_python_rk4() -> None:
    """RK4 is the same arithmetic on both paths: agreement to rounding (1e-12 m)."""
    sc = scenarios.get("planar2-three-ring")
    tc = sc.simulate(0.5, method="rk4", dt=1e-3, dynamics="pinocchio")
    tp = sc.simulate(0.5, method="rk4", dt=1e-3, backend="python")
    assert tc.info["backend"] == "compiled"
    assert end_point_gap(tc, tp) <= 1e-12  # m: same steps, sums in another order


def pair_and_team(t_final: float = 2.0):
    sc = scenarios.get("planar2-shared-base")
    pair = sc.closed_loop("mirror")
    edge = pair.coupling.terms[0]
    q0, v0 = np.concatenate([sc.q0_left, sc.q0_right]), np.zeros(4)
    team = Team.from_arms([sc.system.left, sc.system.right])
    graph = CouplingGraph.named("path", 2, sign_map=edge.sign_map)
    loop = team_loop(team, graph, "spring", edge.K_left, sc.Kd, law="reaching", Kp=sc.Kp,
                     x_d=sc.x_d)
    return (simulate(pair, q0, v0, t_final, backend="compiled"),
            simulate_team(loop, q0, v0, t_final, backend="compiled"))


@pytest.mark.parametrize("dynamics", ["pinocchio", "generated"])
def test_two_arm_team_on_the_engine_is_the_pairs_compiled_run(dynamics: str) -> None:
    """Same model, same summed blocks, same engine: the runs agree to 1e-12 rad (measured
    bit for bit)."""
    with use_dynamics(dynamics):
        tp, tt = pair_and_team()
    assert tt.info["backend"] == "compiled" and tt.info["dynamics"] == tp.info["dynamics"]
    assert np.abs(tt.q - tp.q).max() <= 1e-12  # rad
    assert tt.info["n_evaluations"] == tp.info["n_evaluations"]


def test_delayed_team_keeps_the_python_path_and_says_why() -> None:
    sc = scenarios.get("planar2-three-ring", delay=0.01)
    loop = sc.closed_loop()
    why = why_not_compiled_team(loop)
    assert why is not None and "delay" in why
    traj = sc.simulate(0.2)
    assert traj.info["backend"] == "python"
    assert traj.info["compiled_note"] == why
    with pytest.raises(OptionError, match="compiled engine cannot run this team"):
        sc.simulate(0.2, backend="compiled")


def test_undelayed_team_compiles() -> None:
    assert why_not_compiled_team(scenarios.get("panda4-table-ring").closed_loop()) is None


def test_a_compact_edge_term_keeps_the_python_path() -> None:
    """A term on an edge's pair-shaped state is shaped for the pair's arrays: never compiled
    on the team's, even when the inner term has blocks of its own."""
    sc = scenarios.get("planar2-three-ring")
    team, graph = sc.system, sc.coupling_graph()
    terms = [arm_damping(team, i, [4.0, 1.0]) for i in range(3)]
    terms += [on_edge_compact(CouplingSpring(np.ones(2), 20 * np.eye(2), 20 * np.eye(2)),
                              team, e) for e in graph.edges]
    loop = TeamLoop(team, graph, terms)
    why = why_not_compiled_team(loop)
    assert why is not None and "no compiled form" in why
    traj = simulate_team(loop, sc.q0(), np.zeros(6), 0.1)
    assert traj.info["backend"] == "python" and traj.info["compiled_note"] == why


@pytest.mark.parametrize("dynamics", ["pinocchio", "generated"])
def test_engine_diagnostics_of_three_arms(dynamics: str) -> None:
    """The engine's per-sample end points and kinetic energies have one block per arm (they
    were sized for two)."""
    sc = scenarios.get("planar2-three-ring")
    loop, team = sc.closed_loop(), sc.system
    traj = sc.simulate(0.5, dynamics=dynamics)
    fast = compile_loop(loop, dynamics)
    X, _T, K, _P, _Xdot = fast.diagnostics(traj.q, traj.v)
    assert X.shape == (len(traj.t), 3 * team.task_dim) and K.shape == (len(traj.t), 3)
    for i in range(3):
        np.testing.assert_allclose(X[:, 2 * i: 2 * i + 2], traj.x[i], rtol=0,
                                   atol=1e-12)  # m, the same kinematics up to round-off
    M = team.mass_matrix(traj.q[-1])
    for i, sl in enumerate(team.v_slices):
        w = traj.v[-1, sl]
        assert K[-1, i] == pytest.approx(0.5 * w @ M[sl, sl] @ w, rel=1e-12, abs=1e-15)
