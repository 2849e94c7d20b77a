r"""The sampled oracle of SPEC §6.2/§7: a unit inertia, a held spring, physical damping.

The plant q̈ = −b q̇ + u (inertia 1 kg·m², physical damping b [N·m·s/rad]) is driven by a
digital spring u_k = −k q_k [N·m] held over each period T_s (zero-order hold), with no
controller damping. Over one period, exactly (x = (q, v)),

.. math::

    x_{k+1} = \Phi x_k + \Gamma u_k, \qquad
    \Phi = e^{A T_s}, \quad \Gamma = \int_0^{T_s} e^{A s} B\,ds, \quad
    A = \begin{bmatrix} 0 & 1 \\ 0 & -b \end{bmatrix}, \; B = \begin{bmatrix} 0 \\ 1 \end{bmatrix}

(both from one matrix exponential of [[A, B], [0, 0]] T_s), so x_{k+1} = (Φ − Γ [k 0]) x_k.
With a one-sample computation delay, u_k = −k q_{k−1}: the state (q, v, u_{k−1}) evolves by
[[Φ, Γ], [−[k 0], 0]]. The loop is asymptotically stable iff the spectral radius ρ of that
map is < 1. At b = 0 it is unstable for every k > 0 (det = 1 + k T_s²/2 > 1 without delay);
ρ falls through 1 at the threshold b*, found here by a scan and Brent's method, without
simulation. Colgate & Schenkel's passivity bound is b > k T_s/2; the exact b* is slightly
below it (≈ k T_s/2 · (1 − k T_s²/12) for small k T_s²), and about three times it with a
computation delay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq

from .._checks import Matrix, check_positive_float

SCAN_POINTS = 400
"""Grid points of the scan for the first stable damping (then refined by Brent's method)."""
BRENT_XTOL = 1e-14
"""Absolute tolerance of b* [N·m·s/rad]: ρ is smooth in b, so Brent reaches round-off."""


def sampled_map(k: float, b: float, period: float, computation_delay: bool = False) -> Matrix:
    """The exact one-period map of the unit inertia under the held spring.

    Parameters
    ----------
    k : float
        Spring of the digital controller [N·m/rad], > 0.
    b : float
        Physical damping [N·m·s/rad], >= 0.
    period : float
        T_s [s], > 0.
    computation_delay : bool
        Apply u_k one sample late.

    Returns
    -------
    ndarray, shape (2, 2) or (3, 3)
        The map of (q, v), or of (q, v, u_{k−1}) with the delay.
    """
    AB = np.zeros((3, 3))
    AB[0, 1], AB[1, 1], AB[1, 2] = 1.0, -b, 1.0
    E = sla.expm(AB * period)
    Phi, Gamma = E[:2, :2], E[:2, 2:]
    K = np.array([[k, 0.0]])
    if not computation_delay:
        return Phi - Gamma @ K
    return np.block([[Phi, Gamma], [-K, np.zeros((1, 1))]])


def spectral_radius(k: float, b: float, period: float, computation_delay: bool = False
                    ) -> float:
    """ρ of :func:`sampled_map` [-]: < 1 iff the sampled loop is asymptotically stable."""
    return float(np.max(np.abs(np.linalg.eigvals(sampled_map(k, b, period,
                                                             computation_delay)))))


@dataclass(frozen=True)
class SampledBoundary:
    """The exact damping threshold of the sampled unit inertia.

    Attributes
    ----------
    k : float
        Spring [N·m/rad].
    period : float
        T_s [s].
    computation_delay : bool
    b_star : float
        Physical damping at which ρ = 1 [N·m·s/rad]: unstable below, stable above.
    colgate : float
        Colgate & Schenkel's passivity bound k T_s / 2 [N·m·s/rad].
    stable_above : bool
        True if ρ < 1 on every scanned b in (b*, b_max] (a single crossing).
    """

    k: float
    period: float
    computation_delay: bool
    b_star: float
    colgate: float
    stable_above: bool

    @property
    def ratio(self) -> float:
        """b* / (k T_s/2) [-]."""
        return self.b_star / self.colgate


def damping_threshold(k: float, period: float, computation_delay: bool = False
                      ) -> SampledBoundary:
    """The exact b* (ρ = 1) of a spring k held at period T_s, no controller damping.

    The scan runs over b in [0, b_max], b_max = 10 k T_s (doubled until ρ(b_max) < 1); the
    first sign change of ρ − 1 is refined by Brent's method.
    """
    k = check_positive_float(k, "spring k [N·m/rad]")
    period = check_positive_float(period, "sampling period T_s [s]")
    b_max = 10.0 * k * period
    for _ in range(60):
        if spectral_radius(k, b_max, period, computation_delay) < 1.0:
            break
        b_max *= 2.0
    grid = np.linspace(0.0, b_max, SCAN_POINTS + 1)
    excess = np.array([spectral_radius(k, b, period, computation_delay) - 1.0 for b in grid])
    first = int(np.argmax(excess < 0))
    b_star = float(brentq(lambda b: spectral_radius(k, b, period, computation_delay) - 1.0,
                          grid[first - 1], grid[first], xtol=BRENT_XTOL))
    return SampledBoundary(k, period, computation_delay, b_star, 0.5 * k * period,
                           bool(np.all(excess[first:] < 0)))
