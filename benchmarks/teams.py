"""Per-arm cost of one evaluation of a team on the compiled engine (issue 29, "Compiled").

For N = 2, 3, 4, 6 planar 2-link arms (seed 000's, around one target, a ring of springs;
the path of one edge for N = 2) and for four Pandas against two (the table's ring), the
engine of each team is timed two ways, every option interleaved in the same run:

- ``call``: ``FastLoop.acceleration(q, v)`` called from Python in a loop (what the brief
  names; each call carries ~1 µs of pybind11, which flatters large teams);
- ``step``: fixed-step RK4 in C++ (``FastLoop.run_fixed``), the time per step divided by its
  four evaluations (no Python in the loop: the engine's own cost).

Each prints µs per evaluation, µs per arm, and the ratio of the per-arm cost to the pair's
per-arm cost measured in the same run (the issue asks for at most 1.2). The pair is the team
of two built the same way; the pair scenarios' own DualArm loops (``planar2-shared-base``,
``panda-pair``) are shown beside it. Every option runs on native Pinocchio and on the
generated dynamics (:mod:`coopreach.codegen`, the default), each ratio against the team of
two on the same dynamics. The fastest of ``--repeats`` timings is kept (the machine is
shared: a slower one measures the other load, not the engine).

Run: ``PYTHONPATH=. python benchmarks/teams.py [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from coopreach import scenarios
from coopreach.sim import compile_loop
from coopreach.sim.compiled import dynamics_of
from coopreach.team import CouplingGraph, team_loop
from coopreach.team.mirror import with_mirror_maps

CALLS = 20000
"""Acceleration calls per timing (planar; a Panda team's are ÷ 4)."""
STEPS = 20000
"""RK4 steps per timing (planar; ÷ 4 for Pandas)."""


def team_engine(name: str, n: int, dynamics: str = "pinocchio") -> tuple[Any, np.ndarray]:
    """The engine of ``n`` arms of the team scenario ``name`` and a start state (q, v)."""
    sc = scenarios.get(name)
    team = sc.build_team(n)
    graph = CouplingGraph.named("ring" if n > 2 else "path", n)
    if sc.sign_map == "mirror":
        graph = with_mirror_maps(team, graph)
    loop = team_loop(team, graph, "spring", sc.Kc, sc.Kd, law="reaching", Kp=sc.Kp,
                     x_d=sc.x_d)
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.uniform(-0.5, 0.5, a.nq) for a in team.arms])
    if name == "panda4-table-ring":
        q = np.concatenate([np.asarray(sc.start(4))[:7]] * n) + 0.05 * rng.standard_normal(7 * n)
    return compile_loop(loop, dynamics), q


def pair_engine(name: str, dynamics: str = "pinocchio") -> tuple[Any, np.ndarray]:
    """The pair scenario's own DualArm loop on the engine (mirror coupling)."""
    sc = scenarios.get(name)
    return (compile_loop(sc.closed_loop("mirror"), dynamics),
            np.concatenate([sc.q0_left, sc.q0_right]))


def time_calls(fast: Any, q: np.ndarray, calls: int) -> float:
    """µs per ``acceleration`` call from Python."""
    v = np.full(len(q), 0.1)
    acc = fast.acceleration
    t0 = time.perf_counter()
    for _ in range(calls):
        acc(q, v)
    return (time.perf_counter() - t0) / calls * 1e6


def time_steps(fast: Any, q: np.ndarray, steps: int) -> float:
    """µs per evaluation of C++ RK4 (per step ÷ 4)."""
    v = np.zeros(len(q))
    dt = 1e-4
    t0 = time.perf_counter()
    fast.run_fixed(q, v, dt, steps, 2, dt, steps, True, 1e6)
    return (time.perf_counter() - t0) / steps / 4 * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5,
                    help="timings per option (the fastest is kept: the machine is shared)")
    args = ap.parse_args(argv)
    options: dict[str, tuple[Any, np.ndarray, int, int, str]] = {}
    for dyn, tag in (("pinocchio", ""), ("generated", ", gen")):
        for n in (2, 3, 4, 6):
            fast, q = team_engine("planar2-three-ring", n, dyn)
            options[f"planar team N={n}{tag}"] = (fast, q, n, 1, f"planar team N=2{tag}")
        fast, q = pair_engine("planar2-shared-base", dyn)
        options[f"planar pair (DualArm){tag}"] = (fast, q, 2, 1, f"planar team N=2{tag}")
        for n in (2, 4):
            fast, q = team_engine("panda4-table-ring", n, dyn)
            options[f"Panda team N={n}{tag}"] = (fast, q, n, 4, f"Panda team N=2{tag}")
        fast, q = pair_engine("panda-pair", dyn)
        options[f"Panda pair (DualArm){tag}"] = (fast, q, 2, 4, f"Panda team N=2{tag}")
    for key, (fast, *_rest) in options.items():
        assert dynamics_of(fast) == ("generated" if key.endswith("gen") else "pinocchio"), key
    times: dict[str, dict[str, list[float]]] = {k: {"call": [], "step": []} for k in options}
    for _ in range(args.repeats):  # interleaved: every option sees the same machine load
        for key, (fast, q, _n, slow, _ref) in options.items():
            times[key]["call"].append(time_calls(fast, q, CALLS // slow))
            times[key]["step"].append(time_steps(fast, q, STEPS // slow))
    med = {k: {m: float(np.min(t)) for m, t in d.items()} for k, d in times.items()}
    print(f"{'option':28s} {'call µs':>8s} {'/arm':>7s} {'ratio':>6s}   "
          f"{'step µs':>8s} {'/arm':>7s} {'ratio':>6s}")
    for key, (_f, _q, n, _s, ref) in options.items():
        row = [f"{key:28s}"]
        for m in ("call", "step"):
            per_arm, ref_arm = med[key][m] / n, med[ref][m] / 2
            row.append(f"{med[key][m]:8.2f} {per_arm:7.2f} {per_arm / ref_arm:6.2f}")
        print(" ".join(row[:1]) + " " + "   ".join(row[1:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
