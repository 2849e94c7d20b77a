"""Energy terms (coopreach.terms.EnergyTerm): the same laws as energy terms and as numpy terms.

A hardening spring between the joints, V = ½ k1 ‖e‖² + ¼ k3 ‖e‖⁴ (e = q_L − S q_R), a tanh
velocity coupling, R = c ε² Σ log cosh(ė/ε) (force c ε tanh(ė/ε): a damper c that saturates at
c ε), and a spring between the end points, V = ½ k ‖x_L − x_R‖², each keep the term contract
(tests/term_contract.py: split, −∂V/∂q by differences, dissipation balance, samples, power
balance along a run), agree with the law written in numpy, and bad definitions are refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from term_contract import check_term

from coopreach import ClosedLoop, scenarios, simulate, sym
from coopreach.exceptions import CoopreachError, DimensionError, GainError
from coopreach.sim.compiled import available
from coopreach.sym import codegen
from coopreach.terms import EnergyTerm, LoopState, Term

TORQUE_ATOL = 1e-12
"""Energy and numpy torques evaluate the same closed form in double precision in a different
order (CasADi's gradient of ½ k1 r² + ¼ k3 r⁴ is (k1 + k3 r²) e, as the numpy law writes it):
round-off of ~10 operations on O(10) N·m is ~1e-14; 1e-12 (relative to max(1, |τ|))."""
RUN_ATOL = 1e-7
"""Two runs of the same law (DOP853, rtol 1e-10, atol 1e-12) whose right-hand sides differ by
round-off (≤ 7e-15 N·m measured) differ by the integrator's error, not the law: its steps
adapt to a right-hand side that differs in the last bits, so the two runs carry different
local errors of ~rtol · |state| each step, grown by the loop's dynamics over 2 s. Measured
(2026-12-24): 7e-12 rad in q, 1.5e-9 rad/s in v, 3e-14 J in V; 1e-7 leaves a factor 60."""
FD_STEP = 1e-6
"""Central-difference step of each joint [rad] (revolute joints: q + h e_i is the exact
perturbation, pin.integrate is not needed)."""
FD_ATOL = 1e-7
"""Central differences err by h²/6 · V''' (1e-12 · O(100) for k = 50 N/m over O(1) m) plus
round-off eps · V / h (2e-16 · 10 J / 1e-6 = 2e-9): 1e-7 N·m is fifty times the larger."""


@dataclass(frozen=True)
class HardeningSpring(EnergyTerm):
    """V = ½ k1 ‖e‖² + ¼ k3 ‖e‖⁴, e = q_L − S q_R [J]; k1 [N·m/rad], k3 [N·m/rad³]."""

    sign_map: tuple[float, ...] = (-1.0, -1.0)
    k1: float = 20.0
    k3: float = 50.0

    def potential(self, a):
        e = a.q_left - np.array(self.sign_map) * a.q_right
        r2 = sym.dot(e, e)
        return 0.5 * self.k1 * r2 + 0.25 * self.k3 * r2**2

    @classmethod
    def example(cls, system):
        return cls(tuple(-np.ones(system.left.nv)))


@dataclass(frozen=True)
class TanhCoupling(EnergyTerm):
    """R = c ε² Σ log cosh(ė/ε), ė = v_L − S v_R; c [N·m·s/rad], ε [rad/s]."""

    sign_map: tuple[float, ...] = (-1.0, -1.0)
    c: float = 3.0
    eps: float = 0.2

    def rayleigh(self, a):
        de = a.v_left - np.array(self.sign_map) * a.v_right
        return self.c * self.eps**2 * sym.sum(sym.log(sym.cosh(de / self.eps)))

    @classmethod
    def example(cls, system):
        return cls(tuple(-np.ones(system.left.nv)))


@dataclass(frozen=True)
class EndPointSpring(EnergyTerm):
    """V = ½ k ‖x_L − x_R‖² [J]; k [N/m]."""

    k: float = 50.0

    def potential(self, a):
        d = a.x_left - a.x_right
        return 0.5 * self.k * sym.dot(d, d)


@dataclass(frozen=True, eq=False)
class NumpyHardeningTanh(Term):
    """Both laws above, written by hand: τ_L = −f − g, τ_R = S (f + g)."""

    sign_map: np.ndarray
    k1: float
    k3: float
    c: float
    eps: float
    kind: ClassVar[str] = "numpy_hardening_tanh"

    def _e(self, s):
        (L, R), S = s.system.v_slices, self.sign_map
        return s.q[L] - S * s.q[R], s.v[L] - S * s.v[R]

    def _pair(self, s, f):
        tau = np.zeros(s.system.nv)
        tau[s.system.v_slices[0]] = -f
        tau[s.system.v_slices[1]] = self.sign_map * f
        return tau

    def conservative(self, s):
        e = self._e(s)[0]
        return self._pair(s, (self.k1 + self.k3 * (e @ e)) * e)

    def dissipative(self, s):
        return self._pair(s, self.c * self.eps * np.tanh(self._e(s)[1] / self.eps))

    def storage(self, s):
        r2 = float(self._e(s)[0] @ self._e(s)[0])
        return 0.5 * self.k1 * r2 + 0.25 * self.k3 * r2**2

    def dissipation(self, s):
        de = self._e(s)[1]
        return float(de @ (self.c * self.eps * np.tanh(de / self.eps)))


@pytest.fixture(scope="module")
def pair():
    return scenarios.get("planar2-shared-base")


def states(system, n=6, seed=3):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-1.2, 1.2, system.nq), rng.uniform(-1.5, 1.5, system.nv))
            for _ in range(n)]


def test_energy_terms_keep_the_contract(pair):
    """Split, −∂V/∂q and −Jᵀ∂V/∂x by differences, dissipation, samples, power balance."""
    system = pair.system
    for term in (HardeningSpring.example(system), TanhCoupling.example(system),
                 EndPointSpring()):
        residuals = check_term(system, term)
        # compiled C is an engine block (tests/test_energy_engine.py): both paths checked
        both = codegen.compiler() is not None and available()
        assert set(residuals) == ({"python", "compiled"} if both else {"python"})


def test_energy_terms_equal_the_numpy_law(pair):
    system = pair.system
    S = -np.ones(system.left.nv)
    hard, damp = HardeningSpring(tuple(S), 20.0, 50.0), TanhCoupling(tuple(S), 3.0, 0.2)
    ref = NumpyHardeningTanh(S, 20.0, 50.0, 3.0, 0.2)
    for q, v in states(system):
        s = LoopState(0.0, q, v, system)
        for mine, theirs in ((hard.conservative(s), ref.conservative(s)),
                             (damp.dissipative(s), ref.dissipative(s))):
            scale = max(1.0, float(np.abs(theirs).max()))
            np.testing.assert_allclose(mine, theirs, rtol=0, atol=TORQUE_ATOL * scale)
        assert np.all(hard.dissipative(s) == 0) and np.all(damp.conservative(s) == 0)
        assert abs(hard.storage(s) - ref.storage(s)) <= TORQUE_ATOL * max(1, ref.storage(s))
        assert abs(damp.dissipation(s) - ref.dissipation(s)) <= TORQUE_ATOL * max(
            1.0, ref.dissipation(s))


def test_a_run_with_energy_terms_follows_the_numpy_run(pair):
    system = pair.system
    S = -np.ones(system.left.nv)
    base = pair.closed_loop("none")
    q0, v0 = pair.q0(), np.zeros(system.nv)
    mine = simulate(base.with_terms(HardeningSpring(tuple(S)), TanhCoupling(tuple(S))),
                    q0, v0, 2.0, sign_map=S)
    theirs = simulate(base.with_terms(NumpyHardeningTanh(S, 20.0, 50.0, 3.0, 0.2)),
                      q0, v0, 2.0, sign_map=S)
    assert float(np.abs(theirs.q_left - theirs.q_left[0]).max()) > 0.1  # it moves
    for a, b in ((mine.q_left, theirs.q_left), (mine.q_right, theirs.q_right),
                 (mine.v_left, theirs.v_left)):
        np.testing.assert_allclose(a, b, rtol=0, atol=RUN_ATOL)
    np.testing.assert_allclose(mine.storage, theirs.storage, rtol=0, atol=RUN_ATOL)
    assert "energy term" in " ".join(mine.info["terms"])


def test_end_point_spring_is_minus_the_gradient_through_the_jacobians(pair):
    system = pair.system
    term = EndPointSpring(50.0)
    loop = ClosedLoop(system, [term])
    assert term.needs == {"x", "J"}
    for q, v in states(system, 4):
        s = loop.state(0.0, q, v)
        grad = np.empty(system.nv)
        for i in range(system.nv):
            dq = np.zeros(system.nq)
            dq[i] = FD_STEP
            up, down = (term.storage(loop.state(0.0, q + sign * dq, v)) for sign in (1, -1))
            grad[i] = (up - down) / (2 * FD_STEP)
        np.testing.assert_allclose(term.conservative(s), -grad, rtol=0, atol=FD_ATOL)
        d = s.x[0] - s.x[1]  # and the law by hand: (−J_Lᵀ k d, +J_Rᵀ k d)
        hand = np.concatenate([-s.J[0].T @ (50.0 * d), s.J[1].T @ (50.0 * d)])
        np.testing.assert_allclose(term.conservative(s), hand, rtol=0, atol=TORQUE_ATOL * 1e2)


@dataclass(frozen=True)
class VectorPotential(EnergyTerm):
    def potential(self, a):
        return a.q_left


@dataclass(frozen=True)
class NegativeRayleigh(EnergyTerm):
    def rayleigh(self, a):
        return -sym.dot(a.v_left, a.v_left)


@dataclass(frozen=True)
class Kinked(EnergyTerm):
    def potential(self, a):
        e = a.q_left + a.q_right
        return 10.0 * sym.sqrt(sym.dot(e, e))


class NotFrozen(EnergyTerm):
    def potential(self, a):
        return sym.dot(a.q_left, a.q_left)


def test_bad_energy_terms_are_refused_in_one_line(pair):
    system = pair.system
    cases = ((VectorPotential(), DimensionError, r"returned an expression of shape \(2, 1\)"),
             (NegativeRayleigh(), GainError, r"is not a Rayleigh function: R = -.* < 0"),
             (Kinked(), DimensionError, r"not finite at q = \[0.0, 0.0, 0.0, 0.0\]"))
    for term, error, match in cases:
        with pytest.raises(error, match=match) as info:
            ClosedLoop(system, [term])
        assert "\n" not in str(info.value)
    with pytest.raises(CoopreachError, match="is not a frozen dataclass"):
        NotFrozen()


def test_compiled_c_is_cached_under_xdg_cache_home_and_equals_the_interpreter(
        pair, tmp_path, monkeypatch):
    system = pair.system
    if codegen.compiler() is None:
        pytest.skip("no C compiler here: the interpreter path is the only one")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    k1 = 20.0 + float(np.random.default_rng().uniform())  # an expression no run has built
    compiled = HardeningSpring(k1=k1)
    compiled.built(system)
    assert compiled.evaluation().startswith(f"compiled C {tmp_path}/coopreach/energy/cr_")
    assert len(list((tmp_path / "coopreach" / "energy").glob("cr_*.so"))) == 1
    monkeypatch.setenv("COOPREACH_ENERGY_C", "0")
    interpreted = HardeningSpring(k1=k1)
    interpreted.built(system)
    assert "CasADi interpreter: COOPREACH_ENERGY_C=0" in interpreted.describe()
    assert interpreted.built(system).direct is None
    for q, v in states(system, 3):
        s = LoopState(0.0, q, v, system)
        for a, b in ((compiled, interpreted), (interpreted, compiled)):
            tau = np.zeros(system.nv)
            a.add_torque(s, tau)
            np.testing.assert_allclose(tau, b.torque(s), rtol=0, atol=TORQUE_ATOL)
        assert abs(compiled.storage(s) - interpreted.storage(s)) <= TORQUE_ATOL


DELAY_RAD = 1e-7
"""An energy spring (k3 = 0) across the channel and the built-in delayed spring solve one
delay-differential equation (DOP853, rtol 1e-10): within the two runs' global errors, 2 × 5e-8
rad (tests/test_delay_any_term.py measured 4.8e-8 rad against rtol 1e-13 on this pair)."""
DELAY_SUPPLY_J = 1e-5
"""The delay's work ∫ supply of the two runs: k_c Δq v ≤ 20 · 1e-7 · 1 W over 2 s, 4e-6 J."""


def test_an_energy_spring_across_the_delay_follows_the_delayed_spring():
    sc = scenarios.get("planar2-shared-base", delay_left=0.03, delay_right=0.05)
    builtin = sc.closed_loop("mirror")
    k = float(builtin.coupling.K_c[0, 0])
    S = sc.checked_sign_map
    user = sc.closed_loop("none").with_terms(HardeningSpring(tuple(S), k, 0.0))
    q0, v0 = sc.q0(), np.zeros(sc.system.nv)
    ref, mine = (simulate(loop, q0, v0, 2.0, sign_map=S) for loop in (builtin, user))
    assert "across the channel" in mine.info["python_only_terms"][0]
    np.testing.assert_allclose(mine.q, ref.q, rtol=0, atol=DELAY_RAD)
    assert abs(mine.info["supply_work_J"] - ref.info["supply_work_J"]) <= DELAY_SUPPLY_J
    assert abs(ref.info["supply_work_J"]) > 100 * DELAY_SUPPLY_J  # the delay injects work
    assert set(mine.info["term_delays"]) == {"hardening_spring"}


def test_a_damaged_cached_library_is_rebuilt(tmp_path):
    """A cached .so that no longer loads (truncated by a full disk, a killed copy) is set
    aside and compiled again, not a permanent fall-back to the interpreter. Each build and
    load happens in a fresh process: a library already mapped here must not be damaged."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    if codegen.compiler() is None:
        pytest.skip("no C compiler here: nothing is cached")
    script = ("import sys; sys.path.insert(0, sys.argv[1])\n"
              "from test_energy_terms import HardeningSpring\n"
              "from coopreach import scenarios\n"
              "t = HardeningSpring(k1=21.25); t.built(scenarios.get('planar2-shared-base')"
              ".system); print(t.evaluation())\n")
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path)}
    tests = str(Path(__file__).resolve().parent)

    def run() -> str:
        proc = subprocess.run([sys.executable, "-c", script, tests], env=env,
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout.strip()

    assert run().startswith("compiled C")
    (so,) = (tmp_path / "coopreach" / "energy").glob("cr_*.so")
    so.write_bytes(so.read_bytes()[:100])  # truncated
    assert run().startswith("compiled C")  # rebuilt, not the interpreter
    assert so.stat().st_size > 100
