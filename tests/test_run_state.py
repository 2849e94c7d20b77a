"""Model and data apart (issue 24): a run's state is a RunState, never the ClosedLoop's.

One loop serves several runs, one after the other or in threads, without either seeing the
other's evaluation count or past, and a run leaves the loop as it found it. Nothing outside
closed_loop.py sets attributes on a ClosedLoop, and nothing writes another object's private
fields.
"""

from __future__ import annotations

import ast
import pathlib
import sys
import threading
import warnings
from dataclasses import replace

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.closed_loop import ClosedLoop, RunState
from coopreach.sim import available, simulate, simulate_batch

ROOT = pathlib.Path(__file__).resolve().parents[1] / "coopreach"
DELAYS = dict(delay_left=0.02, delay_right=0.03)
"""Constant channel delays [s] of the delayed runs (as tests/test_wave_compiled.py's)."""
LOOP_NAMES = ("loop", "law", "plant")
"""Names under which coopreach's own code holds a ClosedLoop."""


def planar(**overrides):
    return replace(scenarios.get("planar2-shared-base"), **overrides)


def snapshot(loop: ClosedLoop) -> dict:
    """vars(loop) by identity, and the scratch run's contents by value.

    The scratch run (``_scratch``) is the one documented mutable cache: the workspace of
    calls made without ``run=``. A run passes its own RunState, so it must not touch it.
    """
    s = loop._scratch
    return dict(ids={k: id(v) for k, v in vars(loop).items()}, n=s.n_evaluations,
                history=s.history, live=dict(s.live), signals=list(s.signal_terms),
                hot=(s.hot_state.t, s.hot_state.q.copy(), s.hot_state.v.copy()),
                rate=(s.rate_state.t, s.rate_state.q.copy(), s.rate_state.v.copy()),
                data=(s.data.ddq.copy(), s.data.tau.copy(), s.data.M.copy()))


def assert_same(a: dict, b: dict) -> None:
    assert a["ids"] == b["ids"]  # no attribute added, removed or rebound
    assert (a["n"], a["history"], a["live"], a["signals"]) == (
        b["n"], b["history"], b["live"], b["signals"])
    for key in ("hot", "rate", "data"):
        for x, y in zip(a[key], b[key], strict=True):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(("overrides", "coupling", "method", "backend"), [
    ({}, "mirror", "DOP853", "python"),
    ({}, "mirror", "rk4", "python"),
    ({}, "mirror", "rk4", "compiled"),
    (DELAYS, "mirror", "rk4", "python"),
    (DELAYS, "wave", "rk4", "compiled"),
])
def test_two_runs_of_one_loop_each_count_their_own(overrides, coupling, method, backend):
    """Each run's count and past are its own: the second run on a used loop equals the same
    run on a fresh loop bitwise, and the loop is unchanged by either run."""
    if backend == "compiled" and not available():
        pytest.skip("the compiled engine was not built")
    sc = planar(**overrides)
    q0, v0 = sc.q0(), np.zeros(sc.system.nv)
    q1 = q0 + 0.05
    loop = sc.closed_loop(coupling, enforce_theorem=False)
    before = snapshot(loop)
    first = simulate(loop, q0, v0, 0.4, method=method, backend=backend)
    assert_same(before, snapshot(loop))
    second = simulate(loop, q1, v0, 0.25, method=method, backend=backend)
    assert_same(before, snapshot(loop))
    alone = simulate(sc.closed_loop(coupling, enforce_theorem=False), q1, v0, 0.25,
                     method=method, backend=backend)
    assert second.info["n_evaluations"] == alone.info["n_evaluations"]
    assert first.info["n_evaluations"] > second.info["n_evaluations"] > 0
    np.testing.assert_array_equal(second.q, alone.q)
    np.testing.assert_array_equal(second.storage, alone.storage)
    np.testing.assert_array_equal(second.tau_left, alone.tau_left)


def test_run_states_keep_their_own_counts_and_pasts():
    """Two RunStates of one delayed loop: separate counters, pasts and live storages."""
    sc = planar(**DELAYS)
    loop = sc.closed_loop("wave", enforce_theorem=False)
    q0, v0 = sc.q0(), np.zeros(sc.system.nv)
    a, b = loop.start_run(q0, v0), loop.start_run(q0 + 0.1, v0)
    assert isinstance(a, RunState) and a.history is not b.history
    assert a.data is not b.data and a.live is not b.live
    for _ in range(3):
        loop.acceleration(0.0, q0, v0, run=a)
    loop.acceleration(0.0, q0, v0, run=b)
    assert (a.n_evaluations, b.n_evaluations) == (3, 1)
    assert loop.state(0.0, q0, v0, run=a).history is a.history
    np.testing.assert_array_equal(a.history.at(0.0)[: sc.system.nq], q0)
    np.testing.assert_array_equal(b.history.at(0.0)[: sc.system.nq], q0 + 0.1)
    assert loop.history is None  # the scratch run's past: never started here
    with pytest.warns(DeprecationWarning, match="outside a run"):
        assert loop.n_evaluations == 0


def test_threads_share_one_loop():
    """Two Python threads evaluate one loop, each with its own RunState: the same numbers
    and counts as one after the other (each run its own Pinocchio data)."""
    sc = planar()
    loop = sc.closed_loop("mirror")
    rng = np.random.default_rng(5)
    states = [(sc.q0() + rng.uniform(-0.3, 0.3, sc.system.nq),
               rng.uniform(-1.0, 1.0, sc.system.nv)) for _ in range(500)]
    serial = [loop.acceleration(0.0, q, v, run=loop.start_run()) for q, v in states]
    runs = [loop.start_run(), loop.start_run()]
    got: list[list] = [[], []]

    def work(k: int) -> None:
        for q, v in states:
            got[k].append(loop.acceleration(0.0, q, v, run=runs[k]))

    threads = [threading.Thread(target=work, args=(k,)) for k in (0, 1)]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads inside evaluations, not once in 5 ms
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert [r.n_evaluations for r in runs] == [len(states)] * 2
    for k in (0, 1):
        np.testing.assert_array_equal(np.array(got[k]), np.array(serial))


@pytest.mark.parametrize("method", ["rk4", "DOP853"])
def test_simulate_batch_runs_one_loop_in_two_threads(method):
    """One loop twice in a batch (two C++ threads): each run equals the run alone."""
    if not available():
        pytest.skip("the compiled engine was not built")
    sc = planar()
    loop = sc.closed_loop("mirror")
    q0, v0 = sc.q0(), np.zeros(sc.system.nv)
    before = snapshot(loop)
    one, two = simulate_batch([loop, loop], [q0, q0 + 0.05], [v0, v0], 0.5, method=method,
                              threads=2)
    assert_same(before, snapshot(loop))
    for traj, q in ((one, q0), (two, q0 + 0.05)):
        alone = simulate(sc.closed_loop("mirror"), q, v0, 0.5, method=method)
        assert traj.info["n_evaluations"] == alone.info["n_evaluations"]
        np.testing.assert_array_equal(traj.q, alone.q)
        np.testing.assert_array_equal(traj.storage, alone.storage)


def _writes(tree: ast.AST):
    """(line, target) of every attribute assignment and setattr call in ``tree``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
            targets = [node.target]
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id == "setattr" and node.args):
            yield node.lineno, node.args[0], "<setattr>"
            continue
        else:
            continue
        for target in targets:
            for e in target.elts if isinstance(target, ast.Tuple) else [target]:
                if isinstance(e, ast.Attribute):
                    yield node.lineno, e.value, e.attr


def _holder(value: ast.AST) -> str:
    """The last name of an attribute's owner: ``loop`` in ``loop.x``, ``law`` in
    ``controller.law.x``."""
    if isinstance(value, ast.Name):
        return value.id
    if isinstance(value, ast.Attribute):
        return value.attr
    return ""


def test_nothing_outside_closed_loop_sets_a_loops_attributes():
    """No ``loop.<attr> =`` / ``+=`` / ``setattr(loop, ...)`` in coopreach/ but its own file."""
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        if path.name == "closed_loop.py" and path.parent == ROOT:
            continue
        for line, owner, attr in _writes(ast.parse(path.read_text())):
            name = _holder(owner)
            if name in LOOP_NAMES or name.endswith("_loop"):
                bad.append(f"{path.relative_to(ROOT.parent)}:{line}: {name}.{attr}")
    assert not bad, bad


def test_nothing_writes_another_objects_private_fields():
    """No ``<obj>._name = ...`` in coopreach/ for an object other than self or cls (the
    compiled sampled run wrote SampledController's _pending and _q_prev)."""
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        for line, owner, attr in _writes(ast.parse(path.read_text())):
            if (attr.startswith("_") and not attr.startswith("__")
                    and not (isinstance(owner, ast.Name) and owner.id in ("self", "cls"))):
                bad.append(f"{path.relative_to(ROOT.parent)}:{line}: {ast.unparse(owner)}"
                           f".{attr}")
    assert not bad, bad


def test_a_loop_without_run_still_evaluates_as_before():
    """Calls without run= (outside a run) use the loop's scratch run, as before."""
    sc = planar()
    loop = sc.closed_loop("mirror")
    q, v = sc.q0(), np.full(sc.system.nv, 0.1)
    run = loop.start_run()
    np.testing.assert_array_equal(loop.acceleration(0.0, q, v),
                                  loop.acceleration(0.0, q, v, run=run))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        assert loop.n_evaluations == 1
    assert run.n_evaluations == 1
