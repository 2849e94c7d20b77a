"""Energy terms on the compiled engine (coopreach.terms.EnergyBlock, issue 27).

A compiled energy term is an engine primitive: the engine calls its generated C (torque and
dissipation rate) by address, with the end points and Jacobians of its own kinematics. The
engine's run equals the Python path's run of the same terms, its power balance closes, an
interpreted term still runs on the Python path, and the warm run costs about what the
built-in coupling spring's does (printed, not asserted: a shared machine's timings vary).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
import pytest
from test_energy_terms import HardeningSpring, TanhCoupling  # the same laws

from coopreach import scenarios, simulate, sym
from coopreach.sim import simulate_batch
from coopreach.sim.compiled import available, compile_loop
from coopreach.sim.sampled import simulate_sampled
from coopreach.sym import codegen
from coopreach.terms import CouplingSpring, EnergyBlock, EnergyTerm

if not available():
    if os.environ.get("COOPREACH_REQUIRE_NATIVE") == "1":
        raise RuntimeError("the compiled loop coopreach._fastloop was not built")
    pytest.skip("the compiled loop was not built (no C++ compiler at install)",
                allow_module_level=True)
if codegen.compiler() is None:
    pytest.skip("no C compiler: energy terms are interpreted", allow_module_level=True)

FIELDS = ("q_left", "q_right", "v_left", "v_right", "tau_left", "tau_right", "x_left",
          "x_right", "storage", "storage_coupling", "dissipation")
FIXED_TOL = 1e-12
"""RK4 at the same steps on both paths: the right-hand sides evaluate the same generated C
(the Python path calls the same library's ``total``, the engine its ``engine``) and the same
ABA, and differ by summation order only (~1e-16 per step); over the 1000 steps of a
dissipative 1 s run that stays below 1e-12, as for the built-in terms (tests/test_fast.py).
Measured (2026-12-24): 1e-14."""
ADAPTIVE_TOL = 1e-7
"""DOP853 at rtol 1e-10, atol 1e-12 on both paths: the engine steps as scipy does but a
right-hand side that differs in the last bits moves steps (measured: 3938 against 3803
evaluations over 3 s), so the runs differ by the two integrators' errors, ~rtol · |state|
per step grown by the loop, not by round-off (as tests/test_energy_terms.py's RUN_ATOL).
Measured (2026-12-24) on this fast loop (|v| up to 6.4 rad/s): 1.6e-11 rad in q, 3.4e-9
rad/s in v, 2.3e-8 N·m in τ (the tanh coupling's slope c/ε = 15 N·m·s/rad times v's), 7e-13 J
in V."""
BALANCE_RTOL = 1e-8
"""|V(t) + ∫ dissipation − V(0)| relative to V(0) on a DOP853 run (rtol 1e-10): the storage is
V exactly and the engine integrates the dissipation rate v·∂R/∂v with the state, so the
residual is the integrator's error (~rtol per unit of storage); 1e-8 leaves a factor 100.
Measured (2026-12-24): 1.1e-11 J on V(0) = 26 J (4e-13)."""


@dataclass(frozen=True)
class EndPointSpring(EnergyTerm):
    """V = ½ k ‖x_L − x_R − d‖² [J] (reads the end points); k [N/m], d [m]."""

    k: float = 50.0
    dx: float = 0.1

    def potential(self, a):
        d = a.x_left - a.x_right - np.array([self.dx] + [0.0] * (a.k - 1))
        return 0.5 * self.k * sym.dot(d, d)


@pytest.fixture(scope="module")
def pair():
    return scenarios.get("planar2-shared-base")


def energy_loop(sc, terms=None):
    terms = terms or (HardeningSpring(), TanhCoupling(), EndPointSpring())
    return sc.closed_loop("none").with_terms(*terms, enforce_theorem=False)


def run(sc, loop, t_final, **kw):
    # a moving start, so that the couplings work from the first step
    v0 = np.linspace(-0.8, 0.8, sc.system.nv)
    return simulate(loop, sc.q0(), v0, t_final, **kw)


def max_diff(a, b):
    return max(float(np.abs(getattr(a, f) - getattr(b, f)).max()) for f in FIELDS)


def test_a_compiled_energy_term_is_an_engine_block(pair):
    loop = energy_loop(pair)
    for term in loop.terms[-3:]:
        (block,) = term.primitives(pair.system)
        assert isinstance(block, EnergyBlock) and block.address != 0
        assert block.uses_x == isinstance(term, EndPointSpring)
    assert loop.python_only_terms() == []
    assert compile_loop(loop) is not None


def test_engine_and_python_runs_agree_fixed_step(pair):
    """RK4, same steps: equal to round-off (FIXED_TOL), the same number of evaluations."""
    loop = energy_loop(pair)
    a = run(pair, loop, 1.0, method="rk4", backend="python")
    b = run(pair, loop, 1.0, method="rk4", backend="compiled")
    assert (a.info["backend"], b.info["backend"]) == ("python", "compiled")
    assert a.info["n_evaluations"] == b.info["n_evaluations"]
    assert max_diff(a, b) < FIXED_TOL
    assert float(np.abs(a.q - a.q[0]).max()) > 0.05  # the arms moved: a real comparison


def test_engine_and_python_runs_agree_adaptive(pair):
    """DOP853 (the default): equal to the integrator's tolerance (ADAPTIVE_TOL)."""
    loop = energy_loop(pair)
    a = run(pair, loop, 3.0, backend="python")
    b = run(pair, loop, 3.0, backend="compiled")
    assert (a.info["backend"], b.info["backend"]) == ("python", "compiled")
    assert max_diff(a, b) < ADAPTIVE_TOL


def test_sampled_run_on_the_engine_equals_python(pair):
    """A 1 kHz digital controller of energy terms: the engine's SampledRun (RK4 at the same
    inner steps) equals the Python driver to round-off (FIXED_TOL; measured 4e-15)."""
    loop = energy_loop(pair)
    v0 = np.linspace(-0.8, 0.8, pair.system.nv)
    a = simulate_sampled(loop, pair.q0(), v0, 0.5, rate_hz=1000.0, backend="python")
    b = simulate_sampled(loop, pair.q0(), v0, 0.5, rate_hz=1000.0, backend="compiled")
    assert (a.info["backend"], b.info["backend"]) == ("python", "compiled")
    assert max_diff(a, b) < FIXED_TOL


def test_a_threaded_batch_equals_single_runs(pair):
    """Each loop's engine owns its block's work arrays: two threads give the single runs."""
    loops = [energy_loop(pair, (HardeningSpring(k3=k3), EndPointSpring())) for k3 in (0, 80)]
    q0s, v0s = [pair.q0()] * 2, [np.linspace(-0.8, 0.8, pair.system.nv)] * 2
    batch = simulate_batch(loops, q0s, v0s, 1.0, method="rk4", threads=2)
    for loop, q0, v0, tr in zip(loops, q0s, v0s, batch, strict=True):
        one = simulate(loop, q0, v0, 1.0, method="rk4", backend="compiled")
        assert tr.info["backend"] == one.info["backend"] == "compiled"
        assert max_diff(tr, one) == 0.0  # 0: the same arithmetic in the same order
    assert max_diff(*batch) > 1e-3  # the two laws differ: a real comparison


def test_power_balance_on_the_engine(pair):
    """V(t) + ∫ dissipation = V(0): the engine's dissipation integral has the term's rate."""
    tr = run(pair, energy_loop(pair), 3.0, backend="compiled")
    assert tr.info["backend"] == "compiled"
    V, D = tr.storage, tr.dissipation
    assert D[-1] > 0.1 * V[0]  # the tanh coupling and the arms' damping worked
    assert float(np.abs(V + D - V[0]).max()) <= BALANCE_RTOL * V[0]


def test_storage_rows_equal_one_by_one(pair):
    """The batched storage (one C call over the samples) equals the per-sample call."""
    term = EndPointSpring()
    b = term.built(pair.system)
    rng = np.random.default_rng(4)
    Q, X = rng.uniform(-1, 1, (7, pair.system.nq)), rng.uniform(-1, 1, (7, 4))
    one = [float(b.direct["storage"](Q[j], X[j])[0][0]) for j in range(7)]
    # 0: the same C function on the same doubles
    np.testing.assert_array_equal(b.direct["storage"].rows(Q, X)[0][:, 0], one)


def test_an_interpreted_term_stays_on_the_python_path(pair, monkeypatch):
    monkeypatch.setenv("COOPREACH_ENERGY_C", "0")
    term = HardeningSpring(k1=21.0)  # a fresh term: built (interpreted) here
    assert term.primitives(pair.system) is None
    loop = energy_loop(pair, (term,))
    assert loop.python_only_terms() == [term.describe()]
    assert run(pair, loop, 0.2).info["backend"] == "python"


def best_of(n, fn):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def test_benchmark_energy_term_against_the_built_in_spring(pair):
    """Printed, not asserted: warm 10 s seed-000 run, energy spring ÷ built-in spring."""
    n = pair.system.left.nv
    S = -np.ones(n)
    energy = pair.closed_loop("none").with_terms(HardeningSpring(tuple(S), k1=20.0, k3=0.0))
    spring = pair.closed_loop("none").with_terms(CouplingSpring(S, 20.0 * np.eye(n),
                                                                20.0 * np.eye(n)))
    q0, v0 = pair.q0(), np.zeros(pair.system.nv)
    runs = {name: (lambda lp=lp: simulate(lp, q0, v0, 10.0))
            for name, lp in (("energy", energy), ("spring", spring))}
    a, b = runs["energy"](), runs["spring"]()  # warm: built, compiled and loaded
    assert (a.info["backend"], b.info["backend"]) == ("compiled", "compiled")
    # the same law (k3 = 0: ½ k1 ‖e‖², the built-in spring's): the same run to round-off
    assert max_diff(a, b) < ADAPTIVE_TOL
    te, ts = best_of(3, runs["energy"]), best_of(3, runs["spring"])
    print(f"\nwarm 10 s seed-000 run: energy term {te * 1e3:.2f} ms, built-in spring "
          f"{ts * 1e3:.2f} ms, ratio {te / ts:.2f} (goal ≤ 1.5)")
