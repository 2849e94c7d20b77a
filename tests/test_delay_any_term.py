"""A delay belongs to the channel, not to the term (issue 27): every coupling term crosses it.

A user's numpy term added with ``with_terms`` to a scenario with delays sees the other arm's
state late (it used to run undelayed without a word); a linear one compiles; a term that
cannot cross the channel is refused in one line; the run's info records each term's delays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from coopreach import scenarios, simulate
from coopreach.exceptions import OptionError
from coopreach.terms import (
    ChannelDelayed,
    CouplingSpring,
    DelayedSpring,
    JointSpring,
    LoopState,
    Term,
)

INTEGRATION_RAD = 1e-7
"""Two runs of one delay-differential equation at rtol 1e-10, atol 1e-12 (DOP853) agree
within the sum of their global errors: measured 4.8e-8 rad (planar pair, 2 s) and 2.8e-8 rad
(Panda pair, 0.5 s) against the same runs at rtol 1e-13; 2 × 5e-8 ≈ 1e-7 rad. (The paths
themselves differed by 0 and 3.5e-11 rad: the same steps, summation order aside.)"""
SUPPLY_J = 1e-5
"""The delay's work on two such runs: its power k_c Δq v differs by at most
20 N·m/rad × 1e-7 rad × ~1 rad/s = 2e-6 W, over 2 s: 4e-6 J."""
BALANCE_J = 2e-4
"""|V + ∫ dissipation − V(0) − ∫ supply| from 10 ms samples: Simpson's rule on them and the
past interpolated from them (cubic). Measured 6.0e-5 J (planar, 2 s) and 1.7e-4 J (Panda,
0.5 s), the built-in delayed spring's own residual on the same samples."""
OUTPUT_BALANCE_J = 1e-4
"""The same audit for the output coupling across the delay at 5 ms samples: measured
2.4e-5 J (1.1e-3 J at 10 ms, 2.2e-6 J at 2.5 ms: it falls as the quadrature's h⁴)."""
ROUNDOFF_RAD = 1e-12
"""The same primitives summed in the engine (measured 0) or the two paths' summation order
amplified by the adaptive steps (measured 1.1e-15 rad; test_delays.py allows 1e-9)."""


@dataclass(frozen=True, eq=False)
class HardeningSpring(Term):
    """τ_L = −(k1 e + k3 e³), τ_R = +S (k1 e + k3 e³), e = q_L − S q_R; written in numpy."""

    sign_map: np.ndarray
    k1: float
    k3: float = 0.0
    kind: ClassVar[str] = "hardening_spring"

    def _e(self, s: LoopState) -> np.ndarray:
        L, R = s.system.q_slices
        return s.q[L] - self.sign_map * s.q[R]

    def conservative(self, s: LoopState) -> np.ndarray:
        e = self._e(s)
        f = self.k1 * e + self.k3 * e ** 3
        tau = np.zeros(s.system.nv)
        tau[s.system.v_slices[0]] = -f
        tau[s.system.v_slices[1]] = self.sign_map * f
        return tau

    def storage(self, s: LoopState) -> float:
        e = self._e(s)
        return float(0.5 * self.k1 * e @ e + 0.25 * self.k3 * np.sum(e ** 4))


@dataclass(frozen=True, eq=False)
class CameraCoupling(HardeningSpring):
    """A coupling that reads camera features: the channel does not carry them."""

    kind: ClassVar[str] = "camera_coupling"
    needs: ClassVar[frozenset[str]] = frozenset({"features"})


@dataclass(frozen=True, eq=False)
class OwnSignalCoupling(HardeningSpring):
    """A coupling that says it reads signals the channel does not carry."""

    kind: ClassVar[str] = "own_signal_coupling"
    crosses_delay: ClassVar[bool] = False


def _run(loop, sc, t_final, **kw):
    return simulate(loop, sc.q0(), np.zeros(sc.system.nv), t_final,
                    sign_map=sc.checked_sign_map, **kw)


@pytest.mark.parametrize("name, delays, t_final", [
    ("planar2-shared-base", (0.03, 0.05), 2.0),
    ("panda-pair", (0.04, 0.04), 0.5),  # the case (k_c T = b: 0.04 s keeps the proof)
])
def test_a_user_spring_across_the_delay_follows_the_delayed_spring(name, delays, t_final):
    sc = scenarios.get(name, delay_left=delays[0], delay_right=delays[1])
    builtin = sc.closed_loop("mirror")
    K = builtin.coupling.K_c
    k = float(K[0, 0])
    assert np.array_equal(K, k * np.eye(len(K)))  # a scalar spring: k3 = 0 is the same law
    user = sc.closed_loop("none").with_terms(HardeningSpring(sc.checked_sign_map, k))
    assert isinstance(user.terms[-1], ChannelDelayed) and user.has_delays
    ref, mine = _run(builtin, sc, t_final), _run(user, sc, t_final)
    assert ref.info["backend"] == "compiled"
    # the user's nonlinear-capable term has no compiled form: the Python path, said so
    assert mine.info["backend"] == "python"
    assert mine.info["python_only_terms"] == [user.terms[-1].describe()]
    assert "across the channel" in mine.info["python_only_terms"][0]
    np.testing.assert_allclose(mine.q, ref.q, rtol=0, atol=INTEGRATION_RAD)
    assert abs(mine.info["supply_work_J"] - ref.info["supply_work_J"]) <= SUPPLY_J
    assert abs(ref.info["supply_work_J"]) > 100 * SUPPLY_J  # the delay does inject work
    for traj in (ref, mine):
        assert traj.info["power_balance_with_supply_max_J"] <= BALANCE_J
    words = {"left": f"T = {delays[0]:g} s", "right": f"T = {delays[1]:g} s"}
    assert ref.info["term_delays"] == {"delayed_spring": words}
    assert mine.info["term_delays"] == {"hardening_spring": words}


def test_the_delay_changes_the_user_run():
    """Without the channel the same term runs another motion: the delay is not dropped."""
    delayed = scenarios.get("planar2-shared-base", delay_left=0.03, delay_right=0.05)
    S = delayed.checked_sign_map
    runs = [_run(sc.closed_loop("none").with_terms(HardeningSpring(S, 20.0, 50.0)), sc, 1.0)
            for sc in (delayed, scenarios.get("planar2-shared-base"))]
    assert "term_delays" not in runs[1].info
    assert np.abs(runs[0].q - runs[1].q).max() > 1e3 * INTEGRATION_RAD  # measured 0.46 rad
    assert runs[0].info["power_balance_with_supply_max_J"] <= BALANCE_J


def test_a_linear_coupling_across_the_delay_compiles_as_the_delayed_spring():
    sc = scenarios.get("planar2-shared-base", delay_left=0.03, delay_right=0.05)
    S, n = sc.checked_sign_map, sc.system.left.nv
    spring = CouplingSpring(S, 20.0 * np.eye(n), 20.0 * np.eye(n), ("K_L", "K_R", "K_c"))
    loop = sc.closed_loop("none").with_terms(spring)
    runs = {b: _run(loop, sc, 1.0, backend=b) for b in ("compiled", "python")}
    ref = _run(sc.closed_loop("mirror"), sc, 1.0)
    assert runs["compiled"].info["backend"] == "compiled"
    assert "python_only_terms" not in runs["compiled"].info
    for traj in runs.values():
        np.testing.assert_allclose(traj.q, ref.q, rtol=0, atol=ROUNDOFF_RAD)
        assert abs(traj.info["supply_work_J"] - ref.info["supply_work_J"]) <= SUPPLY_J


def test_the_output_coupling_crosses_the_delay_on_both_paths():
    sc = scenarios.get("planar2-shared-base", delay_left=0.03, delay_right=0.05)
    loop = sc.closed_loop("output")
    assert isinstance(loop.terms[-1], ChannelDelayed)
    # its own theorem does not cover the delay: recorded, not raised
    assert not loop.proof_applies and "does not cover" in loop.proof_note
    runs = {b: _run(loop, sc, 1.0, backend=b, dt_out=0.005) for b in ("python", "compiled")}
    np.testing.assert_allclose(runs["python"].q, runs["compiled"].q, rtol=0, atol=ROUNDOFF_RAD)
    for traj in runs.values():
        assert traj.info["backend"] in ("python", "compiled")
        assert traj.info["power_balance_with_supply_max_J"] <= OUTPUT_BALANCE_J
        assert set(traj.info["term_delays"]) == {"output_coupling"}
    undelayed = _run(scenarios.get("planar2-shared-base").closed_loop("output"), sc, 1.0,
                     dt_out=0.005)
    assert np.abs(undelayed.q - runs["compiled"].q).max() > 1e3 * INTEGRATION_RAD


def _delayed_spring(sc):
    n = sc.system.left.nv
    return DelayedSpring(sc.checked_sign_map, np.eye(n), np.eye(n), ("K_L", "K_R", "K_c"),
                         *sc.delay_profiles())


@pytest.mark.parametrize("make, why", [
    (_delayed_spring, "already crosses a delayed channel of its own"),
    (lambda sc: CameraCoupling(sc.checked_sign_map, 20.0), "reads camera features"),
    (lambda sc: OwnSignalCoupling(sc.checked_sign_map, 20.0), "crosses_delay = False"),
])
def test_a_term_that_cannot_cross_the_channel_is_refused(make, why):
    sc = scenarios.get("planar2-shared-base", delay_left=0.03, delay_right=0.05)
    term = make(sc)
    with pytest.raises(OptionError, match="cannot run across the delayed channel") as err:
        sc.closed_loop("none").with_terms(term)
    message = str(err.value)
    assert why in message and term.describe() in message and "\n" not in message
    # without a delay the same term is added as it is
    plain = scenarios.get("planar2-shared-base").closed_loop("none").with_terms(term)
    assert plain.terms[-1] is term


def test_terms_of_one_arm_are_not_delayed():
    sc = scenarios.get("planar2-shared-base", delay_left=0.03, delay_right=0.05)
    n = sc.system.left.nv
    own = JointSpring(0, 5.0 * np.eye(n), np.zeros(n))
    loop = sc.closed_loop("none").with_terms(own)
    assert loop.terms[-1] is own and not loop.has_delays
