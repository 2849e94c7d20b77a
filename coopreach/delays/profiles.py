r"""Communication delays T(t) of a coupling channel, and the breakpoints they create (SPEC §6.1).

Every profile is a sum of sines about a nominal delay,

.. math:: T(t) = T_0 + \sum_k a_k \sin(\omega_k t + \varphi_k),

so its bounds are exact and stated: ``T₀ − Σ|a_k| ≤ T(t) ≤ T₀ + Σ|a_k|`` and
``|Ṫ| ≤ Σ|a_k ω_k|``.

- ``constant``: no sines;
- ``sine``: one sine, T₀ + a sin ωt (needs a ω < 1);
- ``jitter``: eight sines with seeded frequencies and phases (network jitter), scaled so that
  ``|T − T₀| ≤ a`` and ``|Ṫ|`` ≤ the stated rate bound.

The same formula runs in the compiled engine, so both paths see the same delay.

A delay makes the closed loop a delay-differential equation whose solution has derivative
jumps at the :func:`breakpoints` t with t − T(t) = an earlier breakpoint (starting from 0);
adaptive runs restart there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .._checks import Vector
from ..exceptions import OptionError

PROFILES = ("constant", "sine", "jitter")
"""The delay profiles a user can choose."""
JITTER_SINES = 8
"""Number of sines of the jitter profile."""
MIN_DELAY = 1e-4
"""Smallest delay a channel may reach [s]: adaptive steps are bounded by the smallest delay
(so the delayed signal always comes from accepted steps); 0.1 ms keeps that bound sane."""
BREAKPOINT_DEPTH = 8
"""Generations of breakpoints an adaptive run restarts at: a jump in the k-th derivative
at t = 0 reaches the state smoothed k times; after 8 generations it is below DOP853's order."""
MAX_BREAKPOINTS = 20000
"""Cap on the breakpoints of one run (with unequal delays they grow combinatorially)."""
UNSMOOTHED_DEPTH = 100000
"""Generations for channels whose jumps never smooth out (a wave channel re-sends the
derivative jumps it receives): every arrival up to the end of the run."""


@dataclass(frozen=True, eq=False)
class DelayProfile:
    """A delay T(t) = T₀ + Σ a_k sin(ω_k t + φ_k) [s].

    Attributes
    ----------
    T0 : float
        Nominal delay [s].
    amplitudes, omegas, phases : ndarray, shape (m,)
        a_k [s], ω_k [rad/s], φ_k [rad]; empty for a constant delay.
    kind : str
        One of :data:`PROFILES`, for reports.
    """

    T0: float
    amplitudes: Vector
    omegas: Vector
    phases: Vector
    kind: str = "constant"

    # ---- construction ---------------------------------------------------------------------
    @classmethod
    def constant(cls, T0: float) -> DelayProfile:
        """T(t) = T₀ [s]."""
        e = np.zeros(0)
        return cls._checked(cls(_delay(T0, "delay"), e, e.copy(), e.copy(), "constant"))

    @classmethod
    def sine(cls, T0: float, amplitude: float, omega: float) -> DelayProfile:
        """T(t) = T₀ + a sin ωt; needs T₀ − a ≥ :data:`MIN_DELAY` and a ω < 1."""
        a = _delay(amplitude, "delay_amplitude")
        w = _nonneg(omega, "delay_omega [rad/s]")
        return cls._checked(cls(_delay(T0, "delay"), np.array([a]), np.array([w]),
                                np.zeros(1), "sine"))

    @classmethod
    def jitter(cls, T0: float, amplitude: float, rate_max: float, seed: int = 0
               ) -> DelayProfile:
        """Seeded network jitter: ``|T − T₀| ≤ amplitude`` [s], ``|Ṫ| ≤ rate_max`` (< 1).

        Frequencies are drawn around ω_c = rate_max / amplitude, weights and phases uniformly,
        from ``numpy.random.default_rng(seed)``; then the amplitudes are scaled so that
        ``Σ|a_k| = amplitude`` and ``Σ|a_k ω_k| ≤ rate_max``.
        """
        a = _delay(amplitude, "delay_amplitude")
        r = _nonneg(rate_max, "delay_rate_max")
        if r >= 1.0:
            raise OptionError(f"delay_rate_max must be < 1 (Ṫ < 1: the signal must not arrive "
                              f"before it was sent); received {rate_max!r}")
        if a == 0.0 or r == 0.0:
            return cls.constant(T0)
        rng = np.random.default_rng(int(seed))
        w = (r / a) * rng.uniform(0.25, 1.0, JITTER_SINES)
        weights = rng.uniform(0.2, 1.0, JITTER_SINES)
        amp = a * weights / weights.sum()
        rate = float(np.sum(amp * w))
        if rate > r:
            w *= r / rate
        phases = rng.uniform(0.0, 2.0 * np.pi, JITTER_SINES)
        return cls._checked(cls(_delay(T0, "delay"), amp, w, phases, "jitter"))

    @classmethod
    def create(cls, kind: str, T0: float, amplitude: float = 0.0, omega: float = 0.0,
               rate_max: float = 0.0, seed: int = 0) -> DelayProfile:
        """The profile ``kind`` (one of :data:`PROFILES`) with these parameters."""
        if kind == "constant":
            return cls.constant(T0)
        if kind == "sine":
            return cls.sine(T0, amplitude, omega)
        if kind == "jitter":
            return cls.jitter(T0, amplitude, rate_max, seed)
        raise OptionError(f"unknown delay profile {kind!r}; profiles: {', '.join(PROFILES)}")

    @staticmethod
    def _checked(p: DelayProfile) -> DelayProfile:
        if p.T0 > 0 and p.T_min < MIN_DELAY:
            raise OptionError(
                f"the {p.kind} delay reaches T = T₀ − Σa = {p.T_min:.6g} s; delays must stay "
                f">= {MIN_DELAY:g} s (adaptive steps are bounded by the smallest delay); "
                "lower the amplitude or raise the nominal delay")
        if p.rate_max >= 1.0:
            raise OptionError(
                f"the {p.kind} delay has |Ṫ| up to Σ a ω = {p.rate_max:.6g}; the theorems and "
                "causality need Ṫ < 1; lower the amplitude or the frequency")
        return p

    # ---- values ------------------------------------------------------------------------
    @property
    def is_zero(self) -> bool:
        """True for a constant zero delay (the undelayed coupling)."""
        return self.T0 == 0.0 and not len(self.amplitudes)

    @property
    def is_constant(self) -> bool:
        """True when T does not vary."""
        return not len(self.amplitudes) or not np.any(self.amplitudes * self.omegas)

    @property
    def T_max(self) -> float:
        """T̄ = ``T₀ + Σ|a_k|`` [s], the bound of the sufficient condition."""
        return self.T0 + float(np.sum(np.abs(self.amplitudes)))

    @property
    def T_min(self) -> float:
        """``T₀ − Σ|a_k|`` [s]."""
        return self.T0 - float(np.sum(np.abs(self.amplitudes)))

    @property
    def rate_max(self) -> float:
        """Bound ``Σ|a_k ω_k|`` on ``|Ṫ|`` [-]."""
        return float(np.sum(np.abs(self.amplitudes * self.omegas)))

    def T(self, t: float | Vector) -> float | Vector:
        """T(t) [s] (scalar or array)."""
        if not len(self.amplitudes):
            return self.T0 + 0.0 * np.asarray(t) if np.ndim(t) else self.T0
        t_ = np.asarray(t, dtype=float)
        out = self.T0 + np.sin(np.multiply.outer(t_, self.omegas) + self.phases) @ self.amplitudes
        return float(out) if np.ndim(t) == 0 else out

    def T_dot(self, t: float | Vector) -> float | Vector:
        """Ṫ(t) [-]."""
        if not len(self.amplitudes):
            return 0.0 * np.asarray(t) if np.ndim(t) else 0.0
        t_ = np.asarray(t, dtype=float)
        out = np.cos(np.multiply.outer(t_, self.omegas) + self.phases) @ (self.amplitudes
                                                                           * self.omegas)
        return float(out) if np.ndim(t) == 0 else out

    def arrays(self) -> tuple[float, Vector, Vector, Vector]:
        """(T₀, a, ω, φ) for the compiled engine."""
        return (float(self.T0), np.asarray(self.amplitudes, dtype=float),
                np.asarray(self.omegas, dtype=float), np.asarray(self.phases, dtype=float))

    def describe(self) -> str:
        """One line: kind and bounds."""
        if self.is_constant:
            return f"T = {self.T0:g} s"
        return (f"{self.kind}: T in [{self.T_min:.4g}, {self.T_max:.4g}] s, "
                f"|Ṫ| <= {self.rate_max:.3g}")


def _delay(value: float, name: str) -> float:
    x = _nonneg(value, f"{name} [s]")
    return x


def _nonneg(value: float, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"{name} must be a number; received {value!r}") from None
    if not math.isfinite(x) or x < 0:
        raise OptionError(f"{name} must be finite and >= 0; received {value!r}")
    return x


def check_run(profiles: Sequence[DelayProfile], t_final: float) -> None:
    """A delay longer than the run is refused: the coupling would never act."""
    for p in profiles:
        if p.T_min >= t_final:
            raise OptionError(
                f"the delay ({p.describe()}) is not shorter than the run ({t_final:g} s): "
                "the delayed signal would never arrive; shorten the delay or run longer")


def breakpoints(profiles: Sequence[DelayProfile], t_final: float,
                depth: int = BREAKPOINT_DEPTH) -> Vector:
    """Times in (0, t_final) where the delayed solution's derivatives may jump (sorted).

    Generation 0 is t = 0 (the constant history meets the motion); a breakpoint b of one
    generation gives, for each profile, the t solving t − T(t) = b (unique: Ṫ < 1). At most
    ``depth`` generations and :data:`MAX_BREAKPOINTS` times.
    """
    live = [p for p in profiles if not p.is_zero]
    found: dict[int, float] = {}
    current = [0.0]
    for _ in range(depth):
        nxt: list[float] = []
        for b in current:
            for p in live:
                t = _arrival(p, b)
                key = round(t * 1e11)  # times closer than 10 ps are one breakpoint
                if t < t_final and key not in found:
                    found[key] = t
                    nxt.append(t)
                    if len(found) >= MAX_BREAKPOINTS:
                        return np.array(sorted(found.values()))
        current = nxt
        if not current:
            break
    return np.array(sorted(found.values()))


def _arrival(p: DelayProfile, b: float) -> float:
    """The t with t − T(t) = b."""
    if p.is_constant:
        return b + p.T0
    lo, hi = b + p.T_min, b + p.T_max
    f = lambda t: t - p.T(t) - b  # noqa: E731
    if f(lo) >= 0:
        return lo
    if f(hi) <= 0:
        return hi
    return float(brentq(f, lo, hi, xtol=1e-14, rtol=1e-15))
