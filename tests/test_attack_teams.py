"""Hostile inputs to the N-arm teams and the generated-dynamics cache (an outside user's probes).

Each test failed before its fix: a raw TypeError, an out-of-memory kill, a silent wrong result
or a crash of the whole process (SIGBUS) on a truncated cached library.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from coopreach.exceptions import CoopreachError, DimensionError, ModelError, WrongTypeError
from coopreach.team import CouplingGraph, Team

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("n_arms", [float("nan"), float("inf"), 2.5, "3", None])
def test_named_graph_refuses_a_non_integer_n_arms(n_arms):
    # before: TypeError "'float' object cannot be interpreted as an integer" from range()
    with pytest.raises(WrongTypeError, match="n_arms must be an integer"):
        CouplingGraph.named("ring", n_arms)


@pytest.mark.parametrize("build", [lambda: CouplingGraph.named("ring", 10**9),
                                   lambda: CouplingGraph(10**9, [(0, 1)])])
def test_a_huge_team_is_refused_before_allocating(build):
    # before: named() built 10**9 edges (the process was killed for memory); __init__
    # accepted it, and its dense (N, N) adjacency would need 8e18 bytes
    with pytest.raises(ModelError, match="at most 1000 arms"):
        build()


@pytest.mark.parametrize("edges", [None, 5, "01", {(0, 1): 1.0}])
def test_edges_that_are_not_a_sequence_of_pairs(edges):
    # before: None and 5 raised a raw TypeError; a str or a dict was iterated silently
    with pytest.raises(WrongTypeError, match="edges must be a sequence"):
        CouplingGraph(3, edges)


def test_with_sign_maps_none():
    # before: TypeError "object of type 'NoneType' has no len()"
    with pytest.raises(DimensionError, match="one sign map per edge"):
        CouplingGraph.named("ring", 3).with_sign_maps(None)


@pytest.mark.parametrize("i", [7, -1, 1.0, True])
def test_neighbours_of_an_arm_that_is_not_in_the_team(i):
    # before: [] (silently: arm 7 of a 3-arm team "has no neighbours")
    with pytest.raises(ModelError, match="not in the team"):
        CouplingGraph.named("ring", 3).neighbours(i)


def test_signed_laplacian_joint_index_is_checked():
    g = CouplingGraph.named("ring", 3)
    # before: 'a' returned the plain Laplacian; 5 raised a raw IndexError with sign maps
    with pytest.raises(WrongTypeError, match="joint index"):
        g.signed_laplacian("a")
    with pytest.raises(DimensionError, match="past edge"):
        g.with_sign_maps([[1.0, -1.0]] * 3).signed_laplacian(5)
    assert np.array_equal(g.signed_laplacian(0), g.laplacian())  # no sign map: plain L


@pytest.mark.parametrize("arms", [None, 3, "ab"])
def test_team_of_something_that_is_not_a_list_of_arms(arms):
    # before: None and 3 raised a raw TypeError ("object is not iterable")
    with pytest.raises(WrongTypeError):
        Team(arms)
    with pytest.raises(CoopreachError):
        Team.from_arms(arms)


EVALUATE = textwrap.dedent("""
    import casadi as ca
    from coopreach.sym import codegen
    x = ca.SX.sym("x", 3)
    ev = codegen.evaluator({"attack_f": ca.Function("attack_f", [x], [ca.sin(x) * 2.5])},
                           folder="attack")
    print(ev.backend, float(ev.functions["attack_f"]([1.0, 0.0, 0.0])[0]))
""")
"""Compile (or load from the cache under $XDG_CACHE_HOME) one small function and call it."""
CACHE_RUN_TIMEOUT_S = 30.0
"""A run of EVALUATE takes ~1 s (one compile of a 3-entry function); 30 s means it hung."""


def _evaluate_in_a_process(cache: Path) -> subprocess.CompletedProcess:
    pytest.importorskip("casadi")
    from coopreach.sym import codegen

    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    env = dict(os.environ, XDG_CACHE_HOME=str(cache), PYTHONPATH=str(ROOT))
    try:
        return subprocess.run([sys.executable, "-c", EVALUATE], env=env, capture_output=True,
                              text=True, timeout=CACHE_RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"loading the cache hung (over {CACHE_RUN_TIMEOUT_S} s)")


def test_a_truncated_cached_library_is_rebuilt_not_a_crash(tmp_path):
    # before: dlopen mapped the cut file and the process died of SIGBUS (exit -7); after: the
    # cut file is caught by its ELF headers, rebuilt once, and the functions are compiled C
    def run():
        return _evaluate_in_a_process(tmp_path)

    first = run()
    assert first.returncode == 0, first.stderr
    (lib,) = (tmp_path / "coopreach" / "attack").glob("*.so")
    whole = lib.stat().st_size
    with open(lib, "r+b") as f:
        f.truncate(whole // 3)
    second = run()
    assert second.returncode == 0, f"exit {second.returncode}: {second.stderr[-300:]}"
    backend, value = second.stdout.split()
    assert backend == "C"
    assert abs(float(value) - 2.5 * np.sin(1.0)) < 1e-12  # double rounding only
    assert lib.stat().st_size == whole  # rebuilt whole
    assert "cut short" in second.stderr


def test_run_team_set_coupling_is_an_edge_kind(tmp_path, capsys):
    # before: --set coupling=damper exited 2 with "coupling 'damper' ... is unknown; couplings:
    # none, joint, mirror, velocity, output, wave" (a pair's), though --coupling damper and a
    # sweep's [grid] coupling = ["damper"] both run it
    from coopreach.cli import main

    out = tmp_path / "r"
    assert main(["run", "linear-1dof-ring", "--set", "coupling=damper", "--set", "t_final=0.5",
                 "--out", str(out), "--no-plots", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "coupling 'damper'" in text
    assert (out / "linear-1dof-ring-damper" / "summary.json").exists()
    html = tmp_path / "v.html"  # and its file replays (the coupling is not a pair's setting)
    assert main(["view", str(out / "linear-1dof-ring-damper" / "trajectory.npz"), "--html",
                 str(html)]) == 0
    assert html.stat().st_size > 0
    assert main(["run", "linear-1dof-ring", "--set", "coupling=wave", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "edge kinds none, spring, damper, output" in err
    assert "received 'wave'" in err


def test_run_team_says_where_it_ran(tmp_path, capsys):
    # before: every team run printed "(Python path)", also when its summary.json said
    # "backend": "compiled"
    import json

    from coopreach.cli import main

    out = tmp_path / "r"
    assert main(["run", "linear-1dof-ring", "--set", "t_final=0.5", "--out", str(out),
                 "--no-plots", "--quiet"]) == 0
    text = capsys.readouterr().out
    backend = json.loads((out / "linear-1dof-ring" / "summary.json").read_text())["backend"]
    assert ("(compiled engine)" if backend == "compiled" else "(Python path)") in text


@pytest.mark.parametrize(("fields", "words"), [
    ({"Dc": float("nan")}, "Dc must be finite"),
    ({"Dc": "x"}, "Dc must be a number"),
    ({"Dc": -5.0}, "Dc must be >= 0"),
    ({"Lambda": float("inf")}, "Lambda must be finite"),
    ({"coupling": "damper", "Kc": float("nan")}, "Kc must be finite"),
    ({"coupling": "none", "Kc": float("nan")}, "Kc must be finite"),
])
def test_a_gain_the_coupling_does_not_use_is_still_checked(fields, words):
    # before: a spring ring with Dc = nan or 'x', or a damper ring with Kc = nan, ran and gave
    # the same numbers as the default: the bad value was silently ignored
    from coopreach import scenarios
    from coopreach.exceptions import GainError

    with pytest.raises(GainError, match=words):
        scenarios.get("linear-1dof-ring", n_arms=3, **fields)


def test_dynamics_choice_of_a_wrong_type(monkeypatch):
    # before: an array raised a raw ValueError (its truth value is ambiguous); the message of
    # a junk COOPREACH_DYNAMICS did not say how to fix it
    from coopreach import codegen
    from coopreach.exceptions import OptionError

    with pytest.raises(OptionError, match="dynamics is array"):
        with codegen.use_dynamics(np.array(["generated", "pinocchio"])):
            pass
    monkeypatch.setenv("COOPREACH_DYNAMICS", "junk")
    with pytest.raises(OptionError, match="COOPREACH_DYNAMICS: dynamics is 'junk'.*unset it"):
        codegen.current_dynamics()


def test_team_loop_checks_its_team_and_graph():
    # before: a 4-arm graph on a 3-arm team raised a raw IndexError; a None team or the str
    # 'ring' as the graph raised a raw AttributeError
    from coopreach import scenarios
    from coopreach.exceptions import OptionError
    from coopreach.team import team_loop

    team = scenarios.get("linear-1dof-ring", n_arms=3).system
    with pytest.raises(OptionError, match="couples 4 arms but the team has 3"):
        team_loop(team, CouplingGraph.named("ring", 4), "spring", 1.0, 1.0)
    with pytest.raises(WrongTypeError, match="needs a Team"):
        team_loop(None, CouplingGraph.named("ring", 3), "spring", 1.0, 1.0)
    with pytest.raises(WrongTypeError, match="needs a CouplingGraph"):
        team_loop(team, "ring", "spring", 1.0, 1.0)


def test_a_fixed_step_team_run_over_its_budget_is_refused_before_it_starts():
    # before: the budget was checked at the output samples only, so rk4 at dt = 1e-12 s (1e10
    # steps between two samples) ran on past max_wall_s = 5 s (killed after 60 s); now the
    # count t_final / dt x 4 stages is refused up front. Here 1 s / 1e-4 s x 4 = 40,000 > 1,000.
    from coopreach import scenarios
    from coopreach.exceptions import BudgetExceeded
    from coopreach.team import simulate_team, team_loop

    team = scenarios.get("linear-1dof-ring", n_arms=3).system
    loop = team_loop(team, CouplingGraph.named("ring", 3), "spring", 1.0, 1.0)
    for backend in ("python", "compiled"):
        with pytest.raises(BudgetExceeded, match="needs 40,000 right-hand-side evaluations"):
            simulate_team(loop, [0.1, 0.0, 0.0], [0.0] * 3, 1.0, method="rk4", dt=1e-4,
                          backend=backend, max_evaluations=1000)


def test_a_fifo_in_place_of_a_cached_library_is_rebuilt_not_a_hang(tmp_path):
    # before: open() of the fifo (checking its headers), or dlopen, blocked for ever
    first = _evaluate_in_a_process(tmp_path)
    assert first.returncode == 0, first.stderr
    (lib,) = (tmp_path / "coopreach" / "attack").glob("*.so")
    lib.unlink()
    os.mkfifo(lib)
    second = _evaluate_in_a_process(tmp_path)
    assert second.returncode == 0, second.stderr
    assert second.stdout.split()[0] == "C" and "not a regular file" in second.stderr
    assert lib.is_file()


@pytest.mark.parametrize(("kwargs", "error", "words"), [
    ({"n_arms": float("nan")}, WrongTypeError, "n_arms must be an integer"),
    ({"n_arms": "3"}, WrongTypeError, "n_arms must be an integer"),
    ({"n_arms": 5000}, ModelError, "at most 1000"),
    ({"n_arms": 3, "Kd": 1e300}, DimensionError, "Kd must be at most 1e\\+12"),
    ({"n_arms": 3, "Kc": 1e300}, DimensionError, "Kc must be at most"),
    ({"n_arms": 3, "weight": 1e300}, DimensionError, "weight must be at most"),
])
def test_ring_delay_margin_of_hostile_values(kwargs, error, words):
    # before: nan -> raw ValueError (arange), '3' -> raw TypeError, 1e300 -> raw OverflowError
    # (its square), 5000 arms -> a 5000-mode Python loop (10**9: 8 GB)
    from coopreach.team import ring_delay_margin

    with pytest.raises(error, match=words):
        ring_delay_margin(**kwargs)
