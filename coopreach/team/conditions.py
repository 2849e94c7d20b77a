r"""Conditions of the theorems on a graph, and the storage that proves them (SPEC §6.1, §9).

**P+d across delays** (Nuño, Ortega, Basañez & Hill, IEEE TAC 56(4), 2011). Arm i receives
arm j's position T_ij(t) ≤ T̄_ij late through a spring of gain a_ij K (K ⪰ 0, k_c = λ_max(K)),
and has joint damping of smallest eigenvalue b_i. With the storage of the present state

.. math::

    V = \sum_i \big(\tfrac12 v_i^T M_i v_i + P_i\big)
        + \sum_{\text{edges}} \tfrac12 e_{ij}^T a_{ij} K e_{ij}
        + \text{(the arms' own springs)}, \qquad e_{ij} = q_i - S_{ij} q_j,

each reception adds the cross term −a_ij v_iᵀ K S_ij ∫_{t−T_ij}^{t} v_j to dV/dt (the
delayed spring's supply). Young's inequality with α = T̄_ij and Jensen's,
‖∫_{t−T}^{t} y‖² ≤ T ∫_{t−T}^{t} ‖y‖², bound it by

.. math::

    \tfrac{\bar T_{ij}}{2} |v_i|^2_{a_{ij}K}
    + \tfrac{1}{2} \int_{t-\bar T_{ij}}^{t} |v_j|^2_{a_{ij} S K S},

and the Krasovskii functional of each reception

.. math:: W_{ij}(t) = \tfrac12 \int_{t-\bar T_{ij}}^{t} (\sigma - t + \bar T_{ij})\,
    v_j(\sigma)^T a_{ij} S_{ij} K S_{ij} v_j(\sigma)\, d\sigma \;\ge 0

has dW_ij/dt = ½ T̄_ij ‖v_j‖² − ½ ∫_{t−T̄_ij}^{t} ‖v_j‖², which cancels the integral. So
W = V + Σ W_ij satisfies dW/dt ≤ −Σ_i v_iᵀ (K_d,i − c_i I) v_i with

.. math:: c_i = \tfrac{k_c}{2} \sum_j \big(a_{ij} \bar T_{ij} + a_{ji} \bar T_{ji}\big),

and W never increases when **b_i > c_i for every arm**: damping against degree × gain ×
delay (for an undirected graph with unit weights and one delay T: b_i > d_i k_c T; for the
pair b > k_c T, SPEC §6.1's condition for equal arms). It is sufficient, not necessary: the
exact margin of the linear ring is in :mod:`coopreach.team.ring`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.integrate import cumulative_simpson
from scipy.interpolate import CubicSpline

from .._checks import Vector
from ..terms import ChannelDelayed, Condition, CouplingDamper, DelayedSpring, JointDamping, Term
from .coupling import OnArms
from .graph import CouplingGraph


def smallest_damping(terms: Sequence[Any], arm: int) -> float:
    """b_i: the smallest eigenvalue of arm ``arm``'s summed joint damping [N·m·s/rad]."""
    total = None
    for t in terms:
        if isinstance(t, OnArms) and isinstance(t.inner, JointDamping) and t.edge is None \
                and t.arm == arm:
            Kd = np.asarray(t.inner.Kd, dtype=float)
            total = Kd if total is None else total + Kd
    if total is None:
        return 0.0
    return float(np.linalg.eigvalsh(0.5 * (total + total.T)).min())


def delayed_springs(terms: Sequence[Any]) -> list[Any]:
    """The edge terms that are delayed springs (P+d)."""
    return [t for t in terms if isinstance(t, OnArms) and t.edge is not None
            and isinstance(t.inner, DelayedSpring)]


def _k_max(K: Any) -> float:
    K = np.asarray(K, dtype=float)
    return float(np.linalg.eigvalsh(0.5 * (K + K.T)).max()) if K.size else 0.0


def delay_load(terms: Sequence[Any], n_arms: int) -> Vector:
    """c_i (N,) [N·m·s/rad]: ½ Σ over the receptions touching arm i of λ_max(a K) T̄."""
    c = np.zeros(n_arms)
    for t in delayed_springs(terms):
        sp, (i, j) = t.inner, t.view.arms
        for recv, send, K, prof in ((i, j, sp.K_left, sp.delay_left),
                                    (j, i, sp.K_right, sp.delay_right)):
            load = 0.5 * _k_max(K) * prof.T_max
            c[recv] += load
            c[send] += load
    return c


def graph_delay_condition(terms: Sequence[Term], graph: CouplingGraph) -> tuple[Condition, ...]:
    """b_i > c_i for every arm (see the module), or nothing for a team without P+d edges."""
    if not delayed_springs(terms):
        return ()
    c = delay_load(terms, graph.n_arms)
    b = np.array([smallest_damping(terms, i) for i in range(graph.n_arms)])
    bad = [i for i in range(graph.n_arms) if not b[i] > c[i]]
    name = "b_i > (k_c/2) Σ_j (a_ij T̄_ij + a_ji T̄_ji) for every arm (Nuño et al. 2011)"
    msg = "" if not bad else (
        "the delayed springs of the graph need " + name + ": " + "; ".join(
            f"arm {i} has b = {b[i]:.6g} N·m·s/rad <= {c[i]:.6g}" for i in bad))
    worst = max(bad, key=lambda i: c[i] - b[i]) if bad else 0
    fix = (f"raise the damping of arm {worst} above {c[worst]:.6g} N·m·s/rad, lower the "
           "edge gains or weights, or shorten the delays (the condition is sufficient: the "
           "exact margin of a linear ring is coopreach.team.ring_delay_margin)")
    return (Condition(name, not bad, msg, fix),)


PASSIVE_OUTPUT_GRAPH = ("a balanced, strongly connected graph for the velocity (passive "
                        "output) coupling (Chopra & Spong 2006)")
"""The name of the directed graph's condition of damper edges."""


def directed_graph_condition(terms: Sequence[Any], graph: CouplingGraph) -> Condition:
    r"""The hypothesis a directed graph needs, recorded (never raised) as the pair's are.

    **Damper edges** couple the arms' passive outputs y_i = q̇_i (each arm, damped, is
    passive from τ_i to q̇_i with its energy E_i as storage): τ_i = −D Σ_j a_ij (q̇_i − S q̇_j).
    Chopra & Spong (output synchronisation of passive systems, 2006): with
    d/dt Σ E_i ≤ −Σ_i q̇_iᵀ D Σ_j a_ij (q̇_i − S q̇_j) and a **balanced** graph (every arm's
    in-weight equals its out-weight) the sum is −½ Σ a_ij ‖q̇_i − S q̇_j‖²_D ≤ 0, so Σ E_i never
    increases; **strongly connected**, the outputs synchronise (q̇_i − S q̇_j → 0). Their
    theorem holds for any constant delays on the edges, with the windows
    Σ a_ij ∫_{t−T}^{t} ‖q̇_j‖²_D added to the storage; coopreach does not audit those windows
    yet, so a delayed damper edge still records its channel's own condition (the proof is
    not claimed for it). On an unbalanced directed graph nothing bounds the cross terms: the
    storage may rise (a directed path of four 1-DOF arms: +0.11 J,
    ``tests/test_team_graph_conditions.py``), so the condition fails.

    **Every other edge kind** (springs, the output coupling q̇ + Λq, whose Λ part is a
    one-way spring) has no storage on a directed graph: the condition is an undirected
    graph, as before (a directed ring of P springs with K_d = 0.1 diverges).
    """
    edges = [t.inner for t in terms if isinstance(t, OnArms) and t.edge is not None]
    passive = bool(edges) and all(type(_undelayed(t)) is CouplingDamper for t in edges)
    if not passive:
        return Condition(
            "an undirected graph", False,
            "the coupling graph has directed edges: the storage Σ ½ eᵀ a_ij K e is no "
            "longer a Lyapunov function (the theorems here are for undirected graphs)",
            "make every edge undirected for the proof", gain=False)
    balanced, connected = graph.balanced, graph.strongly_connected
    why = []
    if not balanced:
        A = graph.adjacency()
        bad = [i for i in range(graph.n_arms)
               if not np.isclose(A[i].sum(), A[:, i].sum())]
        why.append("it is not balanced (" + "; ".join(
            f"arm {i} receives weight {A[i].sum():g}, sends {A[:, i].sum():g}"
            for i in bad) + "): Σ E_i may rise")
    if not connected:
        why.append("it is not strongly connected: some arm's velocity never reaches another, "
                   "so the outputs need not synchronise")
    return Condition(PASSIVE_OUTPUT_GRAPH, not why,
                     "" if not why else "the directed graph of damper edges: "
                     + "; ".join(why),
                     "give every arm equal in- and out-weights (e.g. a directed ring) with "
                     "every arm reachable from every other, or make every edge undirected",
                     gain=False)


def _undelayed(term: Any) -> Any:
    """The coupling inside a delayed channel, or the term itself."""
    return term.inner if isinstance(term, ChannelDelayed) else term


def krasovskii_samples(terms: Sequence[Any], t: Vector, V: Vector) -> Vector:
    """Σ W_ij along the samples (N,) [J] (zero without P+d edges).

    ``V`` (N, nv) are the velocities at the samples ``t``; before t = 0 the arms are at rest
    (the constant past), so the window integrals start at 0. The integrals ∫ u and ∫ σ u are
    Simpson's on the samples, read between them from a cubic spline.
    """
    out = np.zeros(len(t))
    springs = delayed_springs(terms)
    if not springs or len(t) < 3:
        return out
    for term in springs:
        sp, (i, j) = term.inner, term.view.arms
        S = np.asarray(sp.sign_map, dtype=float)
        vs = term.view.team.v_slices
        for send, K, prof in ((j, sp.K_left, sp.delay_left), (i, sp.K_right, sp.delay_right)):
            T_bar = prof.T_max
            if T_bar == 0.0 or not np.any(K):
                continue
            vj = V[:, vs[send]]
            u = np.einsum("ni,ij,nj->n", vj, S[:, None] * K * S[None, :], vj)
            F0 = cumulative_simpson(u, x=t, initial=0.0)
            F1 = cumulative_simpson(t * u, x=t, initial=0.0)
            a = np.maximum(t - T_bar, t[0])
            f0, f1 = CubicSpline(t, F0), CubicSpline(t, F1)
            out += 0.5 * ((F1 - f1(a)) + (T_bar - t) * (F0 - f0(a)))
    return out


def largest_rise(W: Vector) -> float:
    """max over t₂ > t₁ of W(t₂) − W(t₁) [J]: 0 for a storage that never increases."""
    if len(W) == 0:
        return 0.0
    return float(np.max(W - np.minimum.accumulate(W)))
