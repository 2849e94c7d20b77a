r"""The exact delay margin of N unit 1-DOF arms on a ring with delayed P+d springs (SPEC §9).

Each arm obeys m q̈_i = −b q̇_i − k_c w Σ_{j∈N(i)} (q_i(t) − q_j(t − T)) on a ring (two
neighbours, weight w, degree d = 2w). The adjacency A of the ring is circulant, with
eigenvectors the Fourier modes and eigenvalues μ_k = 2w cos(2πk/N), k = 0 … N−1; in mode k

.. math:: m s^2 + b s + k_c d - k_c \mu_k e^{-sT} = 0 .

At T = 0 every mode but the consensus mode (μ₀ = d, a root s = 0 for every T: the arms agree
on a common value) is stable: m s² + b s + k_c (d − μ_k), d − μ_k > 0. A root reaches the
imaginary axis, s = iω, when abs(k_c d − m ω² + i b ω) = k_c abs(μ_k), i.e. x = ω² solves

.. math:: m^2 x^2 + (b^2 - 2 m k_c d)\, x + k_c^2 (d^2 - \mu_k^2) = 0,

and then e^{−iωT} = (k_c d − m ω² + i b ω)/(k_c μ_k) fixes T modulo 2π/ω. The first crossing
of a stable mode always destabilises it (the sign of d Re s/dT at a crossing is that of the
quadratic's slope, positive at its larger root; Cooke & van den Driessche 1986).

Two margins follow, and the physics tells them apart:

- **T_sync**, the smallest crossing over the disagreement modes k ≠ 0: below it the arms
  synchronise, above it their disagreement grows. For b = k_c = w = m = 1 and even N the
  alternating mode (μ = −2) crosses first, at ω = √3 and T_sync = π/(3√3) ≈ 0.6046 s; for
  N = 3 no disagreement mode ever crosses (μ = −1: the quadratic has no real root), so the
  three arms synchronise for every delay (T_sync = ∞).
- **T_consensus**, the consensus mode's crossing (μ₀ = d: for unit gains ω = √3,
  T = 4π/(3√3) ≈ 2.418 s): above it the arms, in agreement, oscillate together with growing
  amplitude. From a constant past at rest, as the scenarios start, the consensus mode is at
  rest at its mean (a constant solves its equation exactly), so this instability needs a
  disturbance of the mean (a common velocity kick) to show.

T* (``T_star``) is the smaller of the two: the delay margin of the delay-differential equation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import Vector, check_positive_float
from ..exceptions import DimensionError, ModelError, WrongTypeError
from .graph import MAX_ARMS

MAX_MAGNITUDE = 1e12
"""The largest gain, weight or inertia taken (as ``--set`` takes): its square stays
far inside double precision."""

ZERO_FREQUENCY = 1e-9
"""ω below which a magnitude solution is the consensus mode's permanent root s = 0 (not a
crossing) [rad/s]."""


@dataclass(frozen=True)
class ModeCrossing:
    """Where one mode's root crosses the imaginary axis first.

    Attributes
    ----------
    k : int
        Mode index (Fourier mode of the ring).
    mu : float
        Its adjacency eigenvalue μ_k [-].
    omega : float
        Crossing frequency [rad/s] (NaN: the mode never crosses).
    T : float
        Smallest delay of a crossing [s] (inf: never).
    """

    k: int
    mu: float
    omega: float
    T: float


@dataclass(frozen=True)
class RingMargin:
    """The delay margins of the ring and every mode's first crossing.

    Attributes
    ----------
    T_star : float
        The margin [s]: the smallest crossing delay over every mode.
    omega : float
        The frequency of that crossing [rad/s].
    mode : int
        The mode that crosses first.
    T_sync : float
        The smallest crossing over the disagreement modes k ≠ 0 [s] (inf: none crosses).
    sync_mode : int
        That mode (-1 when none crosses).
    T_consensus : float
        The consensus mode's crossing [s].
    modes : tuple of ModeCrossing
    """

    T_star: float
    omega: float
    mode: int
    T_sync: float
    sync_mode: int
    T_consensus: float
    modes: tuple[ModeCrossing, ...]


def ring_mode_eigenvalues(n_arms: int, weight: float = 1.0) -> Vector:
    """μ_k = 2 w cos(2πk/N), k = 0 … N−1: the ring adjacency's eigenvalues [-]."""
    if isinstance(n_arms, bool) or not isinstance(n_arms, (int, np.integer)):
        raise WrongTypeError(f"n_arms must be an integer from 3 to {MAX_ARMS}; received "
                             f"{n_arms!r} ({type(n_arms).__name__}); give a whole number such "
                             "as 6")
    if not 3 <= n_arms <= MAX_ARMS:
        raise ModelError(f"a ring needs at least 3 arms and at most {MAX_ARMS} (a team's "
                         f"bound); received n_arms = {n_arms}")
    check_positive_float(weight, "weight")
    k = np.arange(n_arms)
    return 2.0 * weight * np.cos(2.0 * np.pi * k / n_arms)


def mode_crossing(mu: float, degree: float, Kd: float, Kc: float, inertia: float = 1.0
                  ) -> tuple[float, float]:
    """(ω, T) of the first crossing of m s² + b s + k_c d − k_c μ e^{−sT} = 0; (nan, inf)."""
    if mu == 0.0:
        return np.nan, np.inf
    a, b_, c = inertia ** 2, Kd ** 2 - 2.0 * inertia * Kc * degree, Kc ** 2 * (degree ** 2
                                                                               - mu ** 2)
    best = (np.nan, np.inf)
    for x in np.roots([a, b_, c]):
        if abs(np.imag(x)) > 1e-12 * max(1.0, abs(x)) or np.real(x) <= ZERO_FREQUENCY ** 2:
            continue
        w = float(np.sqrt(np.real(x)))
        z = (Kc * degree - inertia * w * w + 1j * Kd * w) / (Kc * mu)
        phase = float(np.mod(-np.angle(z), 2.0 * np.pi))
        T = phase / w if phase > 0 else 2.0 * np.pi / w
        if T < best[1]:
            best = (w, T)
    return best


def ring_delay_margin(n_arms: int, Kd: float = 1.0, Kc: float = 1.0, weight: float = 1.0,
                      inertia: float = 1.0) -> RingMargin:
    """The exact delay margin T* [s] of the linear ring (see the module).

    Parameters
    ----------
    n_arms : int
        N >= 3.
    Kd : float
        Each arm's damping b [N·m·s/rad], > 0.
    Kc : float
        Each edge's stiffness k_c [N·m/rad], > 0.
    weight : float
        Each edge's weight w [-], > 0.
    inertia : float
        Each arm's inertia m [kg·m²], > 0.
    """
    for name, value in (("Kd", Kd), ("Kc", Kc), ("weight", weight), ("inertia", inertia)):
        if check_positive_float(value, name) > MAX_MAGNITUDE:  # their squares would overflow
            raise DimensionError(f"{name} must be at most {MAX_MAGNITUDE:g}; received "
                                 f"{value!r}; give a physical value (SI units)")
    mus = ring_mode_eigenvalues(n_arms, weight)
    modes = []
    for k, mu in enumerate(mus):
        w, T = mode_crossing(float(mu), 2.0 * weight, Kd, Kc, inertia)
        modes.append(ModeCrossing(k, float(mu), w, T))
    first = min(modes, key=lambda m: m.T)
    sync = min(modes[1:], key=lambda m: m.T)
    return RingMargin(first.T, first.omega, first.k, sync.T,
                      sync.k if np.isfinite(sync.T) else -1, modes[0].T, tuple(modes))


def mode_root(mu: float, T: float, s0: complex, degree: float = 2.0, Kd: float = 1.0,
              Kc: float = 1.0, inertia: float = 1.0, steps: int = 60) -> complex:
    """A root of the mode's characteristic equation near ``s0`` (Newton's method)."""
    s = complex(s0)
    for _ in range(steps):
        E = np.exp(-s * T)
        f = inertia * s * s + Kd * s + Kc * degree - Kc * mu * E
        df = 2 * inertia * s + Kd + Kc * mu * T * E
        step = f / df
        s -= step
        if abs(step) < 1e-14 * max(1.0, abs(s)):
            break
    return s
