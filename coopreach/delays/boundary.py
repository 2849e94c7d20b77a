r"""The characteristic equation of a linear pair of arms coupled by a delayed spring.

Its exact stability boundary in the damping (SPEC §6.1, §7) follows without simulation.
Each arm, linearised about an equilibrium, obeys M_i δq̈ + s K_d,i δq̇ + K_i δq = τ̄_i, where
s ≥ 0 scales the damping, and the delayed spring (P+d) couples them:
τ̄_L = −K_c (q_L − S q_R(t − T_RL)), τ̄_R = +S K_c (q_L(t − T_LR) − S q_R) (S a diagonal ±1
sign map, K_c symmetric). Its characteristic matrix is

.. math::

    P(\lambda) = \begin{bmatrix}
        \lambda^2 M_L + \lambda s K_{d,L} + K_L + K_c & -K_c S e^{-\lambda T_{RL}} \\
        -S K_c e^{-\lambda T_{LR}} & \lambda^2 M_R + \lambda s K_{d,R} + K_R + S K_c S
    \end{bmatrix}

and the pair is asymptotically stable iff every root of det P(λ) = 0 has Re λ < 0.

The boundary in s is where a root crosses the imaginary axis. At λ = iω,
P(iω) = A₀(ω) + s A₁(ω) with A₁ = iω blockdiag(K_d,L, K_d,R): the scales s at which P(iω) is
singular are the generalised eigenvalues of (A₀, −A₁), and a crossing is an ω at which one of
them is real and positive. A unit x with P(iω) x = 0 has, in the real part of x*P(iω)x,
ω² x*Mx = Re x*Kx + Re x*C(ω)x ≤ max‖K_i‖ + 2‖K_c‖ (C the coupling blocks), so every crossing
has ω ≤ ω_max = √((max‖K_i‖ + 2‖K_c‖) / λ_min(M)). The largest crossing scale is s*; above it
no root crosses, and for s → ∞ the slow roots tend to −eig(K_d⁻¹ P(0))/s, so the pair is stable
for every s > s* iff P(0) is positive definite (the static mode, reported).

:func:`rightmost_roots` is the independent check: the rightmost roots of the delay
differential equation from a Chebyshev collocation of its infinitesimal generator
(D. Breda, S. Maset, R. Vermiglio, "Pseudospectral differencing methods for characteristic
roots of delay differential equations", SIAM J. Sci. Comput. 27(2), 2005), refined by
Newton's method on det P.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq

from .._checks import Matrix, Vector, check_matrix, check_positive_definite, check_positive_float
from ..exceptions import GainError, ModelError
from ..model.mirror import as_sign_map

OMEGA_GRID = 4000
"""Default number of frequencies on (0, ω_max] searched for crossings [-]."""
GRID_PER_RADIAN = 40.0
"""Extra grid points per radian of delay phase ω_max·T [-]: e^{−iωT} turns by < 1/40 rad
between neighbours."""
REAL_TOLERANCE = 1e-8
"""abs(Im s) / abs(s) below which a refined eigenvalue s counts as real [-]."""
NEWTON_STEPS = 50
"""Most Newton steps per root in :func:`rightmost_roots` (it converges in a few) [-]."""
ROOT_TOLERANCE = 1e-10
"""σ_min/σ_max of P(λ) below which a refined λ counts as a root (round-off ~1e-16) [-]."""
COLLOCATION_BASE = 16
"""Chebyshev degree of :func:`rightmost_roots` at τ = 0 [-]; two more per radian of ω_max τ."""


@dataclass(frozen=True)
class DampingBoundary:
    """The critical damping of a delayed spring pair.

    Attributes
    ----------
    critical : float
        s* (or b* [N·m·s/rad] for :func:`exact_damping_boundary_1dof`): the largest damping
        at which a root lies on the imaginary axis; 0 if none does for any s > 0.
    omega : float
        Frequency of that crossing [rad/s]; NaN when ``critical`` is 0.
    static_stable : bool
        P(0) is positive definite: no root at λ = 0 for any s, and stable for s > s*.
    omega_max : float
        Upper end of the searched frequencies [rad/s] (no crossing lies above it).
    mode : str
        ``"difference"`` or ``"sum"`` for the 1-DOF oracle, ``""`` otherwise.
    """

    critical: float
    omega: float
    static_stable: bool
    omega_max: float
    mode: str = ""


@dataclass(frozen=True, eq=False)
class LinearPair:
    """Two arms linearised about an equilibrium, with their delayed-spring coupling.

    Attributes
    ----------
    M_L, M_R : ndarray, shape (n, n)
        Mass matrices at the equilibrium [kg·m²].
    K_L, K_R : ndarray, shape (n, n)
        Stiffness of each arm's own law at the equilibrium [N·m/rad].
    Kd_L, Kd_R : ndarray, shape (n, n)
        Joint damping at scale s = 1 [N·m·s/rad].
    K_c : ndarray, shape (n, n)
        Coupling stiffness [N·m/rad].
    S : ndarray, shape (n,)
        Diagonal of the sign map.
    """

    M_L: Matrix
    M_R: Matrix
    K_L: Matrix
    K_R: Matrix
    Kd_L: Matrix
    Kd_R: Matrix
    K_c: Matrix
    S: Vector

    @property
    def matrices(self) -> tuple[Any, ...]:
        """``(M_L, M_R, K_L, K_R, Kd_L, Kd_R, K_c, S)``: the leading arguments here."""
        return (self.M_L, self.M_R, self.K_L, self.K_R, self.Kd_L, self.Kd_R, self.K_c, self.S)


@dataclass(frozen=True)
class ToleratedDelay:
    """The largest equal delay T = T_LR = T_RL a pair tolerates at one damping scale [s].

    Attributes
    ----------
    exact : float
        The smallest T with s*(T) = s (stable for every smaller delay) [s]; ``inf`` if no
        constant delay puts a root on the imaginary axis.
    sufficient : float
        The T at which the sufficient condition of SPEC §6.1 stops holding [s].
    omega : float
        Frequency of the root on the imaginary axis at T = ``exact`` [rad/s]; NaN if none.
    """

    exact: float
    sufficient: float
    omega: float = float("nan")


# ---- inputs ----------------------------------------------------------------------------
def _pair(M_L: Any, M_R: Any, K_L: Any, K_R: Any, Kd_L: Any, Kd_R: Any, K_c: Any, S: Any
          ) -> LinearPair:
    n = np.atleast_2d(np.asarray(M_L, dtype=float)).shape[0]
    mats = {}
    for name, value in (("M_L", M_L), ("M_R", M_R), ("K_L", K_L), ("K_R", K_R),
                        ("Kd_L", Kd_L), ("Kd_R", Kd_R), ("K_c", K_c)):
        mats[name] = check_matrix(value, (n, n), name)
    for name in ("M_L", "M_R"):
        M = mats[name]
        if not np.allclose(M, M.T) or np.min(np.linalg.eigvalsh(M)) <= 0:
            raise ModelError(f"{name} must be a symmetric positive definite mass matrix; "
                             f"received {np.round(M, 6).tolist()}; linearise at a valid model")
    for name in ("K_L", "K_R", "K_c"):
        check_positive_definite(mats[name], name, semi=True)
    for name in ("Kd_L", "Kd_R"):
        check_positive_definite(mats[name], name)
    return LinearPair(S=as_sign_map(S, n), **mats)


def _delays(T_LR: Any, T_RL: Any) -> tuple[float, float]:
    return (check_positive_float(T_LR, "T_LR [s]", allow_zero=True),
            check_positive_float(T_RL, "T_RL [s]", allow_zero=True))


def _blocks(p: LinearPair) -> tuple[Matrix, Matrix, Matrix, Matrix, Matrix]:
    """M, D = blockdiag(K_d), K̃ and the delayed blocks of P(λ), all (2n, 2n).

    K̃ is P(λ)'s undelayed stiffness; the delayed blocks (right → left, left → right) are
    without their factors e^{−λT}.
    """
    n = len(p.S)
    KcS = p.K_c * p.S[None, :]
    off_RL, off_LR = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, 2 * n))
    off_RL[:n, n:], off_LR[n:, :n] = -KcS, -KcS.T
    K_tilde = sla.block_diag(p.K_L + p.K_c, p.K_R + p.S[:, None] * KcS)
    return (sla.block_diag(p.M_L, p.M_R), sla.block_diag(p.Kd_L, p.Kd_R), K_tilde,
            off_RL, off_LR)


def _omega_max(p: LinearPair) -> float:
    """√((max‖K_i‖ + 2‖K_c‖) / λ_min(M)) [rad/s]: no crossing lies above it (module text)."""
    norm = max(np.linalg.norm(p.K_L, 2), np.linalg.norm(p.K_R, 2))
    m_min = min(np.linalg.eigvalsh(p.M_L)[0], np.linalg.eigvalsh(p.M_R)[0])
    return float(np.sqrt((norm + 2 * np.linalg.norm(p.K_c, 2)) / m_min))


def _characteristic(p: LinearPair, lam: Any, s: float, T_LR: float, T_RL: float,
                    derivative: bool = False) -> Any:
    """P(λ) for λ of any shape (..., 2n, 2n); with ``derivative``, also dP/dλ."""
    lam = np.asarray(lam, dtype=complex)[..., None, None]
    M, D, K_tilde, off_RL, off_LR = _blocks(p)
    e_RL, e_LR = np.exp(-lam * T_RL), np.exp(-lam * T_LR)
    P = lam**2 * M + lam * s * D + K_tilde + e_RL * off_RL + e_LR * off_LR
    if not derivative:
        return P
    return P, 2 * lam * M + s * D - T_RL * e_RL * off_RL - T_LR * e_LR * off_LR


# ---- the exact boundary ----------------------------------------------------------------
def exact_damping_boundary_1dof(k: float, K_c: float, T: float) -> DampingBoundary:
    r"""Critical damping b* of SPEC §7's oracle: two unit inertias, S = +1, delay T each way.

    Its modes are λ² + bλ + k + K_c(1 ± e^{−λT}) = 0 (difference +, sum −). At λ = iω the
    real part −ω² + k + K_c(1 ± cos ωT) = 0 fixes ω ∈ [√k, √(k + 2K_c)] (bracketed on a grid
    and refined by ``brentq``), the imaginary part gives b = ±K_c sin(ωT)/ω, and b* is the
    largest positive such b over both modes.

    Parameters
    ----------
    k : float
        Stiffness of each arm's own law [N·m/rad], > 0.
    K_c : float
        Coupling stiffness [N·m/rad], ≥ 0.
    T : float
        Delay each way [s], ≥ 0.

    Returns
    -------
    DampingBoundary
        ``critical`` = b* [N·m·s/rad] (0 for T = 0 or K_c = 0), its ``omega`` and ``mode``.

    Raises
    ------
    GainError
        k ≤ 0 or K_c < 0 (or not finite).
    DimensionError
        T negative or not finite.
    """
    k, K_c = float(k), float(K_c)
    if not (np.isfinite(k) and k > 0 and np.isfinite(K_c) and K_c >= 0):
        raise GainError(f"the oracle needs k > 0 and K_c >= 0 [N·m/rad]; received k = {k!r}, "
                        f"K_c = {K_c!r}; pass a positive arm stiffness and a non-negative "
                        "coupling stiffness")
    T = check_positive_float(T, "T [s]", allow_zero=True)
    omega_max = float(np.sqrt(k + 2 * K_c))
    best = DampingBoundary(0.0, float("nan"), True, omega_max)
    if T == 0.0 or K_c == 0.0:
        return best
    n = max(OMEGA_GRID, int(GRID_PER_RADIAN * omega_max * T))
    w = np.linspace(0.0, omega_max, n + 1)
    for sigma, mode in ((1.0, "difference"), (-1.0, "sum")):
        def real_part(om: float, sigma: float = sigma) -> float:
            return -(om**2) + k + K_c * (1.0 + sigma * np.cos(om * T))

        f = np.array([real_part(om) for om in w])
        roots = list(w[f == 0.0])
        for i in np.flatnonzero(f[:-1] * f[1:] < 0):
            roots.append(brentq(real_part, w[i], w[i + 1], xtol=1e-15, rtol=1e-15))
        for om in roots:
            b = sigma * K_c * np.sin(om * T) / om
            if b > best.critical:
                best = DampingBoundary(float(b), float(om), True, omega_max, mode)
    return best


def _singular_scales(p: LinearPair, omega: Any, T_LR: float, T_RL: float) -> Any:
    """The s (shape (..., 2n)) at which P(iω) is singular: s = iμ/ω, μ = eig(D⁻¹A₀)."""
    A0 = _characteristic(p, 1j * np.asarray(omega), 0.0, T_LR, T_RL)
    D = sla.block_diag(p.Kd_L, p.Kd_R)
    mu = np.linalg.eigvals(np.linalg.solve(D, A0))
    return 1j * mu / np.asarray(omega)[..., None]


def exact_damping_boundary(M_L: Any, M_R: Any, K_L: Any, K_R: Any, Kd_L: Any, Kd_R: Any,
                           K_c: Any, S: Any, T_LR: float, T_RL: float,
                           n_grid: int = OMEGA_GRID) -> DampingBoundary:
    r"""Critical damping scale s* of a linear pair with a delayed spring (see the module).

    On a grid of ω ∈ (0, ω_max] the singular scales s_j(ω) of P(iω) are computed, and
    F(ω) = Π_j Im s_j / abs(s_j) is tracked: it is symmetric in the eigenvalues (no branch
    matching), and changes sign where one s_j crosses the real axis. Each sign change is
    refined by ``brentq``; the eigenvalue there is checked real with
    ``scipy.linalg.eig(A₀, −A₁)``, and s* is the largest positive one.

    Parameters
    ----------
    M_L, M_R : ndarray, shape (n, n)
        Mass matrices [kg·m²], symmetric positive definite.
    K_L, K_R : ndarray, shape (n, n)
        Arm stiffness [N·m/rad], symmetric positive semi-definite.
    Kd_L, Kd_R : ndarray, shape (n, n)
        Damping at s = 1 [N·m·s/rad], symmetric positive definite.
    K_c : ndarray, shape (n, n)
        Coupling stiffness [N·m/rad], symmetric positive semi-definite (a scalar is × I).
    S : float or ndarray, shape (n,)
        Diagonal of the sign map, entries ±1.
    T_LR, T_RL : float
        Constant delays left → right and right → left [s], ≥ 0.
    n_grid : int
        Grid points on (0, ω_max], raised so that ω T_max turns by < 1/40 rad per step.

    Returns
    -------
    DampingBoundary
        ``critical`` = s* [-] (0 if no positive scale puts a root on the imaginary axis),
        ``omega`` [rad/s], ``static_stable`` (P(0) positive definite), ``omega_max``.

    Raises
    ------
    DimensionError
        A matrix of the wrong shape, a bad sign map, or a negative delay.
    ModelError
        A mass matrix not symmetric positive definite.
    GainError
        A stiffness not positive semi-definite, or a damping not positive definite.
    """
    p = _pair(M_L, M_R, K_L, K_R, Kd_L, Kd_R, K_c, S)
    T_LR, T_RL = _delays(T_LR, T_RL)
    _, _, K_tilde, off_RL, off_LR = _blocks(p)
    P0 = K_tilde + off_RL + off_LR
    static = bool(np.min(np.linalg.eigvalsh(P0)) > 1e-12 * max(np.abs(P0).max(), 1.0))
    omega_max = _omega_max(p)
    n = max(int(n_grid), int(GRID_PER_RADIAN * omega_max * max(T_LR, T_RL)))
    w = np.linspace(omega_max / n, omega_max, n)

    def F(om: Any) -> Any:
        s = _singular_scales(p, om, T_LR, T_RL)
        return np.prod(s.imag / np.maximum(np.abs(s), np.finfo(float).tiny), axis=-1)

    values = F(w)
    best = DampingBoundary(0.0, float("nan"), static, omega_max)
    crossings = list(w[values == 0.0])
    for i in np.flatnonzero(values[:-1] * values[1:] < 0):
        crossings.append(brentq(F, w[i], w[i + 1], xtol=1e-14 * omega_max, rtol=1e-15))
    for om in crossings:
        A0 = _characteristic(p, 1j * om, 0.0, T_LR, T_RL)
        A1 = 1j * om * sla.block_diag(p.Kd_L, p.Kd_R)
        s = sla.eig(A0, -A1, right=False)
        s = s[np.isfinite(s)]
        j = np.argmin(np.abs(s.imag) / np.abs(s))
        if abs(s[j].imag) <= REAL_TOLERANCE * abs(s[j]) and s[j].real > best.critical:
            best = DampingBoundary(float(s[j].real), float(om), static, omega_max)
    return best


def sufficient_damping(k_c: float, T_LR: float, T_RL: float) -> float:
    r"""The damping b that SPEC §6.1's sufficient condition asks of equal arms [N·m·s/rad].

    .. math:: 4 b_L b_R > k_c^2 (\bar T_{LR} + \bar T_{RL})^2
              \;\Rightarrow\; b > k_c (\bar T_{LR} + \bar T_{RL}) / 2

    with b the smallest eigenvalue of K_d and K_c = k_c I. For unequal arms, b is the
    geometric mean √(b_L b_R).

    Parameters
    ----------
    k_c : float
        Coupling stiffness [N·m/rad], ≥ 0.
    T_LR, T_RL : float
        Delay bounds T̄ each way [s], ≥ 0.

    Raises
    ------
    GainError
        k_c negative or not finite.
    DimensionError
        A delay negative or not finite.
    """
    if not (np.isfinite(k_c) and k_c >= 0):
        raise GainError(f"k_c must be a finite stiffness >= 0 [N·m/rad]; received {k_c!r}")
    T_LR, T_RL = _delays(T_LR, T_RL)
    return float(k_c) * (T_LR + T_RL) / 2.0


def sufficient_scale(pair: LinearPair, T_LR: float, T_RL: float) -> float:
    """The damping scale s the sufficient condition asks of ``pair`` [-].

    k_c is the largest eigenvalue of K_c (exact for K_c = k_c I), b_i the smallest
    eigenvalue of K_d,i: s √(b_L b_R) = :func:`sufficient_damping`.
    """
    k_c = float(np.linalg.eigvalsh(pair.K_c)[-1])
    b = np.sqrt(np.linalg.eigvalsh(pair.Kd_L)[0] * np.linalg.eigvalsh(pair.Kd_R)[0])
    return sufficient_damping(k_c, T_LR, T_RL) / float(b)


def largest_tolerated_delay(pair: LinearPair, scale: float = 1.0, n_grid: int = OMEGA_GRID
                            ) -> ToleratedDelay:
    r"""The largest equal delay T = T_LR = T_RL that ``pair`` tolerates at damping ``scale``.

    With equal delays, P(iω) = [[Q_L, −z K_c S], [−z S K_c, Q_R]], z = e^{−iωT}, with
    Q_i = −ω² M_i + iωs K_d,i + K̃_i. Its Schur complement is singular iff w = z² is an
    eigenvalue of W(ω) = S K_c⁻¹ Q_L K_c⁻¹ S Q_R (z itself comes in ± pairs). A root sits on
    the imaginary axis for some T iff abs(w_j(ω)) = 1, at T = (−arg w_j mod 2π)/(2ω) (+ πm/ω).
    The ω ∈ (0, ω_max] where Π_j g_j / (1 + abs(g_j)), g_j = log abs(w_j), changes sign are
    refined by ``brentq``, and the smallest such T is the first delay with s*(T) = ``scale``:
    the undelayed pair is stable (P(0) and K_d positive definite), so every smaller delay is.
    No crossing at all means stability for every constant delay (``exact = inf``).

    Parameters
    ----------
    pair : LinearPair
        The linearised pair, damping at s = 1; K_c positive definite.
    scale : float
        The damping scale s of interest [-], > 0 (1: the gains as given).
    n_grid : int
        Grid points on (0, ω_max].

    Returns
    -------
    ToleratedDelay
        ``exact`` and ``sufficient`` delays [s], and the crossing ``omega`` [rad/s].

    Raises
    ------
    GainError
        K_c not positive definite (R must be invertible).
    DimensionError
        ``scale`` not a positive number.
    """
    p = _pair(*pair.matrices)
    scale = check_positive_float(scale, "scale")
    check_positive_definite(p.K_c, "K_c of largest_tolerated_delay")
    T_suff = scale / sufficient_scale(p, 1.0, 1.0)  # s_suff(T, T) is linear in T
    n = len(p.S)
    M, D, K_tilde, _, _ = _blocks(p)
    Kc_inv_S = np.linalg.inv(p.K_c) * p.S[None, :]  # K_c⁻¹ S
    omega_max = _omega_max(p)
    w = np.linspace(omega_max / n_grid, omega_max, n_grid)

    def eig_w(om: Any) -> Any:
        om = np.asarray(om, dtype=float)[..., None, None]
        Q = -(om**2) * M + 1j * om * scale * D + K_tilde
        Q_L, Q_R = Q[..., :n, :n], Q[..., n:, n:]
        return np.linalg.eigvals(Kc_inv_S.T @ Q_L @ Kc_inv_S @ Q_R)

    def F(om: Any) -> Any:
        g = np.log(np.abs(eig_w(om)))
        return np.prod(g / (1.0 + np.abs(g)), axis=-1)

    values = F(w)
    crossings = list(w[values == 0.0])
    for i in np.flatnonzero(values[:-1] * values[1:] < 0):
        crossings.append(brentq(F, w[i], w[i + 1], xtol=1e-14 * omega_max, rtol=1e-15))
    best = ToleratedDelay(float("inf"), T_suff)
    for om in crossings:
        wj = eig_w(om)
        j = np.argmin(np.abs(np.log(np.abs(wj))))
        if abs(np.log(abs(wj[j]))) > REAL_TOLERANCE:
            continue
        phase = float(np.mod(-np.angle(wj[j]), 2 * np.pi)) or 2 * np.pi
        if phase / (2 * om) < best.exact:
            best = ToleratedDelay(phase / (2 * om), T_suff, float(om))
    return best


def delay_independent_scale(pair: LinearPair, rtol: float = 1e-9) -> float:
    """The smallest damping scale s above which no constant equal delay destabilises [-].

    Bisection on ``largest_tolerated_delay(pair, s).exact == inf`` (the sup over T of
    s*(T, T)); stability above it also needs P(0) positive definite.

    Parameters
    ----------
    pair : LinearPair
        The linearised pair, damping at s = 1; K_c positive definite.
    rtol : float
        Relative width of the final bracket [-].
    """
    lo, hi = 0.0, 1.0
    while np.isfinite(largest_tolerated_delay(pair, hi).exact):
        lo, hi = hi, 2.0 * hi
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if np.isinf(largest_tolerated_delay(pair, mid).exact) else (mid, hi)
    return hi


# ---- the independent check -------------------------------------------------------------
def _chebyshev(N: int) -> tuple[Matrix, Vector]:
    """Differentiation matrix and points x_j = cos(jπ/N) on [−1, 1] (Trefethen's cheb)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.r_[2.0, np.ones(N - 1), 2.0] * (-1.0) ** np.arange(N + 1)
    dX = x[:, None] - x[None, :]
    Dm = np.outer(c, 1.0 / c) / (dX + np.eye(N + 1))
    return Dm - np.diag(Dm.sum(axis=1)), x


def _lagrange_row(x: Vector, at: float) -> Vector:
    """Values at ``at`` of the Lagrange basis on the Chebyshev points ``x`` (barycentric)."""
    hit = np.flatnonzero(np.isclose(x, at, rtol=0.0, atol=1e-14))
    if hit.size:
        return np.eye(len(x))[hit[0]]
    w = (-1.0) ** np.arange(len(x))
    w[0] *= 0.5
    w[-1] *= 0.5
    t = w / (at - x)
    return t / t.sum()


def rightmost_roots(M_L: Any, M_R: Any, K_L: Any, K_R: Any, Kd_L: Any, Kd_R: Any, K_c: Any,
                    S: Any, T_LR: float, T_RL: float, s: float = 1.0, count: int = 6,
                    N: int | None = None) -> Vector:
    r"""The rightmost roots of det P(λ) = 0, without the crossing equations.

    The state x = (q, v) of dimension d = 4n obeys ẋ = A x(t) + B_RL x(t − T_RL) +
    B_LR x(t − T_LR). Its infinitesimal generator on C([−τ, 0]), τ = max(T_LR, T_RL), is
    collocated at the N + 1 Chebyshev points θ_j = τ(cos(jπ/N) − 1)/2: the rows j ≥ 1
    differentiate the interpolant, row 0 applies the equation (Breda, Maset, Vermiglio 2005).
    The eigenvalues of that (N + 1)d matrix with abs(λ) ≤ N/τ are refined by Newton's method
    on det P, λ ← λ − 1/tr(P(λ)⁻¹ P'(λ)).

    Parameters
    ----------
    M_L, M_R, K_L, K_R, Kd_L, Kd_R, K_c, S, T_LR, T_RL :
        As in :func:`exact_damping_boundary`.
    s : float
        Damping scale [-], ≥ 0.
    count : int
        How many roots to return.
    N : int, optional
        Chebyshev degree of the collocation; ``None``: 16 + ⌈2 ω_max τ⌉ (two points per
        radian of delay phase at the largest crossing frequency ω_max).

    Returns
    -------
    ndarray of complex, shape (≤ count,)
        Roots λ [1/s], largest real part first; only those where Newton's method converged
        (σ_min/σ_max of P(λ) ≤ :data:`ROOT_TOLERANCE`).
    """
    p = _pair(M_L, M_R, K_L, K_R, Kd_L, Kd_R, K_c, S)
    T_LR, T_RL = _delays(T_LR, T_RL)
    s = check_positive_float(s, "damping scale s", allow_zero=True)
    M, D, K_tilde, off_RL, off_LR = _blocks(p)
    Minv = np.linalg.inv(M)
    Z, I2 = np.zeros_like(M), np.eye(len(M))
    A = np.block([[Z, I2], [-Minv @ K_tilde, -s * Minv @ D]])
    # P(λ)'s delayed blocks are −(coefficient of the delayed q) in M q̈ = ...
    delayed = [(T, np.block([[Z, Z], [-Minv @ off, Z]]))
               for T, off in ((T_RL, off_RL), (T_LR, off_LR))]
    tau = max(T_LR, T_RL)
    if tau == 0.0:
        guesses = np.linalg.eigvals(A + sum(B for _, B in delayed))
    else:
        if N is None:
            omega_max = _omega_max(p)
            N = COLLOCATION_BASE + int(np.ceil(2.0 * omega_max * tau))
        Dm, x = _chebyshev(N)
        d = 2 * len(M)
        G = np.kron(2.0 / tau * Dm, np.eye(d))
        G[:d, :] = 0.0
        G[:d, :d] = A
        for T, B in delayed:
            G[:d, :] += np.kron(_lagrange_row(x, 1.0 - 2.0 * T / tau)[None, :], B)
        guesses = np.linalg.eigvals(G)
        guesses = guesses[np.abs(guesses) <= N / tau]
    guesses = guesses[np.argsort(-guesses.real)][: 3 * count]
    roots: list[complex] = []
    for lam in guesses:
        for _ in range(NEWTON_STEPS):
            P, dP = _characteristic(p, lam, s, T_LR, T_RL, derivative=True)
            try:
                step = 1.0 / np.trace(np.linalg.solve(P, dP))
            except np.linalg.LinAlgError:  # P(λ) exactly singular: λ is a root
                break
            lam = lam - step
            if abs(step) <= 1e-13 * (1.0 + abs(lam)):
                break
        converged = singular_value_ratio(p, lam, s, T_LR, T_RL) <= ROOT_TOLERANCE
        if converged and all(abs(lam - r) > 1e-8 * (1.0 + abs(r)) for r in roots):
            roots.append(complex(lam))
    out = np.array(roots)
    return out[np.argsort(-out.real)][:count]


def singular_value_ratio(pair: LinearPair, lam: complex, s: float, T_LR: float, T_RL: float
                         ) -> float:
    """σ_min / σ_max of P(λ) [-]: 0 exactly at a characteristic root."""
    sv = np.linalg.svd(_characteristic(pair, lam, s, T_LR, T_RL), compute_uv=False)
    return float(sv[-1] / sv[0])


def linearised_pair(system: Any, q_eq: Any, Kp: Any, Kd: Any, K_c: Any, S: Any,
                    Kp_right: Any = None, Kd_right: Any = None) -> LinearPair:
    r"""Two arms running Arimoto's law, linearised at an equilibrium with x_i(q_eq) = x_d.

    With u = g − K_d v − Jᵀ K_p (x − x_d), the stiffness is K_i = J_iᵀ K_p J_i: the term
    (∂J/∂q)ᵀ K_p (x − x_d) vanishes at x = x_d, g is compensated (or zero), and C(q, v) v is
    quadratic in v. M_i is arm i's block of M(q_eq).

    Parameters
    ----------
    system : DualArm
        The two arms.
    q_eq : ndarray, shape (nq,)
        Stacked equilibrium [rad], e.g. the last sample of an undelayed run.
    Kp : ndarray, shape (k, k)
        Task stiffness [N/m] (a scalar or diagonal is accepted); ``Kp_right`` the right arm's.
    Kd : ndarray, shape (n, n)
        Joint damping at scale 1 [N·m·s/rad]; ``Kd_right`` the right arm's.
    K_c : ndarray, shape (n, n)
        Coupling stiffness [N·m/rad].
    S : float or ndarray, shape (n,)
        Diagonal of the sign map.
    """
    q_eq = system.check_q(q_eq)
    k, sl = system.task_dim, system.v_slices
    n = sl[0].stop - sl[0].start
    M = system.mass_matrix(q_eq)
    J = system.jacobians(q_eq)
    Kps = [check_matrix(g, (k, k), name) for g, name in
           ((Kp, "Kp"), (Kp if Kp_right is None else Kp_right, "Kp_right"))]
    Kds = [check_matrix(g, (n, n), name) for g, name in
           ((Kd, "Kd"), (Kd if Kd_right is None else Kd_right, "Kd_right"))]
    K = [Ji.T @ Kpi @ Ji for Ji, Kpi in zip(J, Kps, strict=True)]
    return LinearPair(M[sl[0], sl[0]], M[sl[1], sl[1]], K[0], K[1], Kds[0], Kds[1],
                      check_matrix(K_c, (n, n), "K_c"), as_sign_map(S, n))
