"""Per-edge weights of a team (``edge_weights``): runs, the graph condition, storage, sweeps.

``edge_weights`` is a list of one weight w_ij > 0 per edge of the graph, in the graph's edge
order (ring 0-1, 1-2, …, (N−1)-0); each edge's gain is w_ij K_c (or w_ij D_c).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import InlineExecutor

from coopreach import scenarios
from coopreach.cli import main
from coopreach.exceptions import GainError, OptionError
from coopreach.scenarios.settings import PARAMETERS
from coopreach.sweep import SweepError, run_sweep
from coopreach.team import CouplingGraph

T_RUN = 2.0
"""Run length [s] of the ring's runs: 200 samples, about half a period of its slowest
synchronising mode (ω ≈ 1 rad/s), enough for the weights to change every sample."""
T_PLANAR = 0.3
"""Run length [s] of the three planar arms: 30 samples, about 0.3 s of CPU."""
DOUBLING_TOL = 1e-12
"""Weights 2 against K_c doubled [rad, rad/s]: w K_c and 2 K_c are the same product of
doubles (2 × 20 = 40 exactly), so the runs agree to the bit; 1e-12 is the brief's bound,
far below any physical difference (the runs' states are of order 1)."""
STORAGE_TOL = 1e-12
"""The edges' storage against ½ Σ w k_c (q_i − q_j)² [J]: the same sums in another order,
round-off of values of order 0.1 J."""


def ring(**kw):
    return scenarios.get("linear-1dof-ring", **kw)


def test_the_parameter_is_declared_once_with_the_edge_order() -> None:
    text = PARAMETERS["edge_weights"]
    assert "ring 0-1, 1-2, …, (N−1)-0" in text and "complete 0-1, 0-2, …, 1-2" in text
    g = CouplingGraph.named("ring", 3)
    assert g.edge_order() == "[0-1, 1-2, 2-0]"
    assert [e.weight for e in g.with_weights([1, 2, 0.5]).edges] == [1.0, 2.0, 0.5]


def test_unit_weights_reproduce_the_unweighted_run_to_the_bit() -> None:
    plain = ring(delay=0.2).simulate(T_RUN)
    ones = ring(delay=0.2, edge_weights=[1.0] * 6).simulate(T_RUN)
    for name in ("q", "v", "tau", "storage_parts", "krasovskii", "supply_work"):
        assert np.array_equal(getattr(plain, name), getattr(ones, name)), name
    assert plain.summary()["oracle"] == ones.summary()["oracle"]
    planar = scenarios.get("planar2-three-ring").simulate(T_PLANAR)
    planar1 = scenarios.get("planar2-three-ring", edge_weights=[1, 1, 1]).simulate(T_PLANAR)
    assert np.array_equal(planar.q, planar1.q) and np.array_equal(planar.v, planar1.v)


def test_weights_two_equal_the_gain_doubled() -> None:
    for name, kw in (("planar2-three-ring", {}), ("linear-1dof-ring", {"delay": 0.1})):
        base = scenarios.get(name, **kw)
        weighted = scenarios.get(name, edge_weights=[2.0] * len(base.coupling_graph().edges),
                                 **kw).simulate(T_PLANAR)
        doubled = scenarios.get(name, Kc=2.0 * float(np.ravel(base.Kc)[0]), **kw
                                ).simulate(T_PLANAR)
        assert np.abs(weighted.q - doubled.q).max() <= DOUBLING_TOL, name
        assert np.abs(weighted.v - doubled.v).max() <= DOUBLING_TOL, name
        # and they differ from the unit weights: the weights reached the coupling
        assert np.abs(weighted.q - base.simulate(T_PLANAR).q).max() > 1e-6, name


def test_torques_and_storage_are_the_weighted_laplacian_form() -> None:
    w = [2.0, 1.0, 0.5, 1.0, 3.0, 1.0]
    sc = ring(edge_weights=w)
    loop = sc.closed_loop()
    L = CouplingGraph.named("ring", 6).with_weights(w).laplacian()
    q = np.array([0.3, -0.2, 0.1, 0.05, -0.15, 0.25])
    v = np.array([0.1, 0.0, -0.2, 0.3, 0.0, 0.1])
    tau = loop.torques(0.0, q, v)
    # τ = −K_d v − k_c L_w q (K_d = k_c = 1): the Laplacian form with the weights
    assert np.allclose(tau, -v - L @ q, rtol=0.0, atol=1e-14)  # round-off of O(1) sums
    traj = sc.simulate(T_RUN)
    edges = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0)]
    expected = sum(0.5 * wk * (traj.q[:, i] - traj.q[:, j]) ** 2
                   for wk, (i, j) in zip(w, edges, strict=True))
    assert np.abs(traj.storage_parts[:, 6] - expected).max() <= STORAGE_TOL


def test_the_delay_condition_uses_the_weighted_degree() -> None:
    # b = 1 > d_i k_c T = 2 × 1 × 0.4 = 0.8 on the unit ring: the condition holds
    assert ring(delay=0.4).closed_loop().proof_applies
    # w_01 = 2: arms 0 and 1 have weighted degree 3, c = 3 × 0.4 = 1.2 >= b = 1
    heavy = ring(delay=0.4, edge_weights=[2, 1, 1, 1, 1, 1])
    with pytest.raises(GainError, match=r"arm 0 has b = 1 N·m·s/rad <= 1\.2; arm 1 has"):
        heavy.closed_loop()
    loop = heavy.closed_loop(enforce_theorem=False)
    assert not loop.proof_applies and "arm 2" not in loop.proof_note
    # the oracle follows one common weight (the bound b / (2 w k_c)), none for mixed ones
    assert ring(delay=0.1, edge_weights=[0.5] * 6).oracle(
        ring(delay=0.1, edge_weights=[0.5] * 6))["delay_condition_bound_s"] == 1.0
    assert heavy.oracle(heavy) == {}


def test_a_sweep_over_weight_lists_gives_the_single_runs(tmp_path: Path) -> None:
    lists = [[1.0] * 4, [2.0, 1.0, 0.5, 1.0]]
    raw = {"sweep": {"scenario": "linear-1dof-ring"},
           "grid": {"edge_weights": lists, "delay": [0.1]}, "fixed": {"n_arms": 4},
           "run": {"t_final": T_RUN, "chunk_size": 1}}
    res = run_sweep(raw, tmp_path, executor=InlineExecutor(), progress=False)
    assert res.complete and len(res) == 2 and not res.failed.any(), res["error"]
    rows = res.rows()
    for row, weights in zip(rows, lists, strict=True):
        single = ring(n_arms=4, delay=0.1, edge_weights=weights).simulate(T_RUN).metrics()
        for key, value in single.items():
            # the same run, the same arithmetic: equal to the bit (NaN: no reach target)
            assert row[key] == value or (np.isnan(row[key]) and np.isnan(value)), key
    assert rows[0]["disagreement_final_rad"] != rows[1]["disagreement_final_rad"]


@pytest.mark.parametrize(("weights", "message"), [
    ([1, 2], "edge_weights: expected one weight per edge: the graph 'ring' of 3 arms has 3 "
             "edges, in the order [0-1, 1-2, 2-0]; received 2 weights; give 3 numbers > 0"),
    ([1, -2, 1], "edge_weights must be > 0 each"),
    ([1, 0, 1], "edge_weights must be > 0 each"),
    ("[1, inf, 1]", "must be finite; received inf"),
    ("[1, nan, 1]", "must be finite; received nan"),
    (3, "must be a list of numbers > 0, one per edge"),
])
def test_bad_weights_exit_2_with_one_line(tmp_path, capsys, weights, message) -> None:
    out = tmp_path / "bad"
    text = weights if isinstance(weights, str) else str(weights)
    assert main(["run", "planar2-three-ring", "--set", f"edge_weights={text}", "--t-final",
                 "0.1", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (out / "planar2-three-ring").exists()


def test_bad_weights_in_the_api_and_in_a_sweep() -> None:
    with pytest.raises(OptionError, match=r"has 6 edges, in the order \[0-1, 1-2, 2-3, 3-4, "
                                          r"4-5, 5-0\]; received 4 weights"):
        ring(edge_weights=[1, 1, 1, 1])
    with pytest.raises(OptionError, match="weight w = nan"):
        ring(n_arms=3, edge_weights=[1.0, float("nan"), 1.0])
    with pytest.raises(OptionError, match="weight w = -1.0"):
        ring(n_arms=3, edge_weights=[1.0, -1.0, 1.0])
    # a sweep refuses a count that misses a graph of its grid when it is read
    raw = {"sweep": {"scenario": "linear-1dof-ring"},
           "grid": {"edge_weights": [[1.0, 1.0, 1.0]], "n_arms": [3, 4]}}
    with pytest.raises(SweepError, match=r"\[grid\] edge_weights: .* 4 arms has 4 edges"):
        run_sweep(raw, Path("/nonexistent-never-written"), progress=False)


def test_a_pair_refuses_edge_weights(tmp_path, capsys) -> None:
    assert main(["run", "planar2-shared-base", "--set", "edge_weights=[1]", "--out",
                 str(tmp_path), "--quiet"]) == 2
    assert "edge_weights set a team of arms" in capsys.readouterr().err
