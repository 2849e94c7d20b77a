"""The exact delay margin of the linear ring (coopreach.team.ring) against a root finder and
against simulation of ``linear-1dof-ring``.

Closed form for unit gains (b = k_c = w = m = 1): the disagreement modes cross at
T_sync = π/(3√3) for even N (the alternating mode μ = −2, ω = √3) and never for N = 3; the
consensus mode crosses at 4π/(3√3), which a constant past at rest never excites.
"""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.team import ring_delay_margin, ring_mode_eigenvalues, simulate_team
from coopreach.team.ring import mode_root

EVEN = np.pi / (3 * np.sqrt(3))
CONSENSUS = 4 * np.pi / (3 * np.sqrt(3))
RUN_S = 30.0
"""Simulated time of a verdict [s]: the least-damped root's |Re s| ≈ 0.02–0.045 1/s at 0.9 and
1.1 T*, so the amplitude changes by a factor e^{±0.3…0.7} between the middle and the end."""


def test_closed_form_margins() -> None:
    np.testing.assert_allclose(ring_mode_eigenvalues(6), [2, 1, -1, -2, -1, 1], atol=1e-15)
    for n in (4, 6, 8, 12):
        m = ring_delay_margin(n)
        assert m.T_sync == pytest.approx(EVEN, rel=1e-12) and m.sync_mode == n // 2
        assert m.omega == pytest.approx(np.sqrt(3), rel=1e-12)
    three = ring_delay_margin(3)
    assert three.T_sync == np.inf and three.sync_mode == -1
    assert three.T_star == three.T_consensus == pytest.approx(CONSENSUS, rel=1e-12)
    five = ring_delay_margin(5)  # odd N: the mode nearest the alternating one, μ = −2cos(π/5)
    assert five.modes[five.sync_mode].mu == pytest.approx(-2 * np.cos(np.pi / 5), rel=1e-12)
    assert EVEN < five.T_sync < CONSENSUS
    slower = ring_delay_margin(6, Kd=2.0)  # more damping, a larger margin
    assert slower.T_sync > EVEN


@pytest.mark.parametrize("n", [3, 5, 6, 9])
def test_the_margin_is_where_a_root_crosses(n: int) -> None:
    """Newton's method on the mode's characteristic equation, from iω: on the axis at T*,
    left of it at 0.9 T*, right of it at 1.1 T* (the crossing destabilises)."""
    m = ring_delay_margin(n)
    mode = m.modes[m.mode]
    on = mode_root(mode.mu, m.T_star, 1j * m.omega)
    assert abs(on.real) < 1e-10 and on.imag == pytest.approx(m.omega, rel=1e-10)
    assert mode_root(mode.mu, 0.9 * m.T_star, 1j * m.omega).real < -0.01  # 1/s
    assert mode_root(mode.mu, 1.1 * m.T_star, 1j * m.omega).real > 0.01


def verdict(n: int, factor: float, T: float, v0: float = 0.0) -> tuple[float, float, float]:
    """Growth of the disagreement and of the common (mean) motion over the run's second half:
    max over the last quarter / max over the second quarter (> 1 grows, < 1 decays); and the
    largest common velocity [rad/s]."""
    sc = scenarios.get("linear-1dof-ring", n_arms=n, delay=factor * T)
    tr = simulate_team(sc.closed_loop(False), sc.q0(), np.full(n, v0), RUN_S, rtol=1e-7,
                       atol=1e-9, dt_out=0.05)
    t = tr.t
    late, mid = t >= 0.75 * RUN_S, (t >= 0.25 * RUN_S) & (t < 0.5 * RUN_S)
    spread = np.abs(tr.v - tr.v.mean(axis=1, keepdims=True)).max(axis=1)
    common = np.abs(tr.v.mean(axis=1))
    return (spread[late].max() / spread[mid].max(), common[late].max() / common[mid].max(),
            float(common.max()))


@pytest.mark.parametrize(("factor", "grows"), [(0.9, False), (1.1, True)])
def test_six_arms_synchronise_below_the_margin_only(factor: float, grows: bool) -> None:
    spread, _, _ = verdict(6, factor, EVEN)  # measured 0.61 (0.9 T*) and 1.41 (1.1 T*)
    assert (spread > 1.1) if grows else (spread < 0.9)


@pytest.mark.parametrize(("factor", "grows"), [(0.9, False), (1.1, True)])
def test_three_arms_the_consensus_mode_decides(factor: float, grows: bool) -> None:
    """N = 3 always synchronises; beyond 4π/(3√3) the agreed motion grows, once kicked."""
    spread, common, _ = verdict(3, factor, CONSENSUS, v0=0.05)  # a common velocity kick
    assert spread < 0.9  # the disagreement decays at either delay (no mode crosses)
    assert (common > 1.1) if grows else (common < 0.9)  # measured ~1.4 and ~0.4
    if grows:  # from the scenario's own start (constant past, at rest) nothing grows
        still, _, common_max = verdict(3, factor, CONSENSUS)
        assert still < 0.9 and common_max < 1e-12  # rad/s: round-off of a mean at rest
