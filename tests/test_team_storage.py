"""The storage of a team audited along runs, and the graph's P+d condition (Nuño et al.).

W = V + Σ W_ij (V: kinetic + the arms' springs + ½ eᵀ a_ij K e per edge; W_ij the Krasovskii
window of each delayed reception) never increases when b_i > (k_c/2) Σ_j (a_ij T̄_ij +
a_ji T̄_ji); V alone may (the delays' cross terms), and V + ∫ dissipation − V(0) is the
delays' supply work.
"""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.exceptions import GainError
from coopreach.team import CouplingGraph, graph_delay_condition, simulate_team, team_loop
from coopreach.team.conditions import largest_rise

RISE_J = 1e-9
"""Largest rise of W allowed when the condition holds [J]: the integration (rtol 1e-8) and
the Simpson window integrals on 0.01 s samples; measured ~1e-14 J against W(0) ≈ 0.01 J."""
BALANCE_J = 1e-6
"""|V(t) + ∫ dissipation − V(0) − ∫ supply| allowed [J]: the supply's Simpson integral on
0.01 s samples of the cubic past (measured 2.6e-7 J over 40 s, 8.5e-9 J over 120 s at the
default tolerances)."""


def ring(n: int, delay: float, enforce: bool = True, Kd: float = 1.0):
    sc = scenarios.get("linear-1dof-ring", n_arms=n, delay=delay, Kd=Kd)
    return sc, sc.closed_loop(enforce)


def test_condition_is_damping_against_degree_gain_delay() -> None:
    _, loop = ring(6, 0.3)  # b = 1 > d k_c T = 2 · 1 · 0.3
    assert loop.proof_applies
    with pytest.raises(GainError, match=r"arm 0 has b = 1 N·m·s/rad <= 1\.2.*enforce_theorem"
                                        r"=False to study the team"):
        ring(6, 0.6)  # d k_c T = 1.2 > 1, although 0.6 < T* = 0.6046: it is sufficient only
    _, waived = ring(6, 0.6, enforce=False)
    assert not waived.proof_applies and "Nuño" in waived.proof_note
    ring(6, 0.6, Kd=1.25)  # raising the damping above 1.2 restores it
    # a star's hub has degree N − 1 = 3: c_0 = 3 · 1 · 0.5 = 1.5 > 1.2, the leaves 0.5 < 1
    sc = scenarios.get("linear-1dof-ring", n_arms=4)
    star = CouplingGraph.named("star", 4)
    loop = team_loop(sc.system, star, "spring", 1.0, [1.2, 1.0, 1.0, 1.0], delay=0.5,
                     enforce_theorem=False)
    (cond,) = graph_delay_condition(loop.terms, star)
    assert not cond.holds and "arm 0 has b = 1.2 N·m·s/rad <= 1.5" in cond.message
    assert "arm 1" not in cond.message


def test_storage_never_increases_when_the_condition_holds() -> None:
    sc, loop = ring(6, 0.3)
    tr = sc.simulate(40.0, rtol=1e-8, atol=1e-10)
    W = tr.lyapunov_krasovskii
    assert largest_rise(W) <= RISE_J
    assert largest_rise(tr.storage) > 1e3 * RISE_J  # V alone rises: the cross terms
    assert tr.info["power_balance_with_supply_max_J"] <= BALANCE_J
    assert W[-1] < 1e-3 * W[0]  # and it decays: the arms agree, at rest
    assert tr.summary()["disagreement_final_rad"] < 1e-4  # rad, from 0.18; measured 2.6e-5


def test_the_audit_fails_where_the_theory_does() -> None:
    """Beyond the exact margin (1.1 T*) the arms' disagreement grows, and so does W."""
    sc, _ = ring(6, 1.1 * 0.6045997880780727, enforce=False)
    tr = sc.simulate(30.0, rtol=1e-7, atol=1e-9, enforce_theorem=False)
    assert largest_rise(tr.lyapunov_krasovskii) > 1e-2  # J; measured 0.09 J over 30 s


def test_undelayed_output_coupling_on_three_arms_is_passive() -> None:
    """Three planar arms, seed 000's gains, output coupling on a ring: dV/dt = −dissipation."""
    sc = scenarios.get("planar2-three-ring")
    loop = team_loop(sc.system, sc.coupling_graph(), "output", 2.0, sc.Kd, law="reaching",
                     Kp=sc.Kp, x_d=sc.x_d, Lambda=5.0)
    tr = simulate_team(loop, sc.q0(), np.zeros(6), 3.0)
    V = tr.storage
    assert largest_rise(V) <= RISE_J
    assert np.abs(V + tr.dissipation - V[0]).max() <= 1e-6 * V[0]  # rtol 1e-10 run


def test_time_varying_delays_per_direction_keep_the_storage_bounded() -> None:
    """Sine and seeded jitter delays, a different profile each direction of every edge, on
    fixed-step RK4: the condition uses T̄ (0.30 s and 0.25 s: b = 1 > 2 · 0.3), and W with
    windows of length T̄ still never increases (the bound holds for any T(t) ≤ T̄)."""
    from coopreach.delays import DelayProfile

    sc = scenarios.get("linear-1dof-ring", n_arms=6)
    graph = sc.coupling_graph()
    delays = {(i, j): DelayProfile.sine(0.25, 0.05, 2.0) if k % 2 == 0
              else DelayProfile.jitter(0.2, 0.05, 0.3, seed=k)
              for k, (i, j, _, _) in enumerate(graph.receptions())}
    loop = team_loop(sc.system, graph, "spring", 1.0, 1.0, delay=delays)
    assert loop.proof_applies and len(loop.delays) == 12  # every direction, none dropped
    tr = simulate_team(loop, sc.q0(), np.zeros(6), 10.0, method="rk4", dt=0.01)
    assert largest_rise(tr.lyapunov_krasovskii) <= RISE_J  # measured 0.0
    assert tr.info["power_balance_with_supply_max_J"] <= BALANCE_J  # measured 1.2e-9 J
    assert tr.summary()["disagreement_final_rad"] < 0.02  # rad, from 0.18; measured 7.5e-3
