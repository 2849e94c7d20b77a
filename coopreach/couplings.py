"""Couplings τ̄ between the two arms, with a sign map S (SPEC §3.2).

With e = q_L − S q_R the synchronisation error (S = +I: q_L → q_R; S = −I: q_L → −q_R):

- spring:   τ̄_L = −K_L e,               τ̄_R = +S K_R e,              storage ½ eᵀ K_c e
- velocity: τ̄_L = −D_L ė,               τ̄_R = +S D_R ė,              dissipates ėᵀ D_c ė
- output:   τ̄_L = −D_L (ė + Λ e),       τ̄_R = +S D_R (ė + Λ e),      storage ½ eᵀ D_c Λ e
- none:     τ̄ = 0.

The decks give K_L = K_pL λ_LR and K_R = K_pR λ_RL (springs) and D_L = K_dL λ_LR,
D_R = K_dR λ_RL (dampers). The stability theorems need K_L = K_R (=: K_c) and
D_L = D_R (=: D_c); :func:`make_coupling` checks this and raises :class:`GainError`
unless ``enforce_theorem=False``, in which case the coupling records that the proof
does not apply.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import Matrix, Vector, check_matrix, check_positive_definite
from .exceptions import GainError, ScenarioError
from .mirror import as_sign_map

COUPLING_KINDS = ("none", "spring", "velocity", "output")
GAIN_CONDITION_RTOL = 1e-9
"""Relative tolerance of the theorem's gain equality: gains typed as decimals agree to
round-off (1e-16); anything above 1e-9 is a real mismatch."""


@dataclass(frozen=True, eq=False)
class Coupling:
    """A coupling between the arms (see the module docstring for the laws).

    Attributes
    ----------
    kind : str
        One of ``"none"``, ``"spring"``, ``"velocity"``, ``"output"``.
    S : ndarray, shape (n,)
        Diagonal of the sign map (±1).
    K_left, K_right : ndarray, shape (n, n)
        The gain seen by each arm: stiffness [N·m/rad] for springs, damping [N·m·s/rad]
        for velocity and output couplings; zero for ``"none"``.
    Lambda : ndarray, shape (n, n)
        Λ of the output y = q̇ + Λ q [1/s]; zero unless ``kind == "output"``.
    proof_applies : bool
        False when the theorem's gain condition was waived (``enforce_theorem=False``).
    note : str
        Why the proof does not apply, or ``""``.
    """

    kind: str
    S: Vector
    K_left: Matrix
    K_right: Matrix
    Lambda: Matrix
    proof_applies: bool = True
    note: str = ""

    @property
    def n(self) -> int:
        """Number of joints per arm."""
        return self.S.shape[0]

    @property
    def K_c(self) -> Matrix:
        """The common gain K_c (springs) or D_c (dampers) of the theorem."""
        return self.K_left

    def error(self, q_left: Vector, q_right: Vector) -> Vector:
        """e = q_L − S q_R [rad]."""
        return q_left - self.S * q_right

    def torques(self, q_left: Vector, q_right: Vector, v_left: Vector, v_right: Vector
                ) -> tuple[Vector, Vector]:
        """(τ̄_L, τ̄_R), each (n,) [N·m]."""
        if self.kind == "none":
            z = np.zeros(self.n)
            return z, z.copy()
        e = q_left - self.S * q_right
        de = v_left - self.S * v_right
        if self.kind == "spring":
            w = e
        elif self.kind == "velocity":
            w = de
        else:
            w = de + self.Lambda @ e
        return -(self.K_left @ w), self.S * (self.K_right @ w)

    def storage(self, q_left: Vector, q_right: Vector) -> float:
        """Coupling storage [J]: ½ eᵀ K_c e (spring), ½ eᵀ D_c Λ e (output), else 0."""
        if self.kind == "spring":
            e = q_left - self.S * q_right
            return 0.5 * float(e @ self.K_c @ e)
        if self.kind == "output":
            e = q_left - self.S * q_right
            return 0.5 * float(e @ (self.K_c @ self.Lambda) @ e)
        return 0.0

    def dissipation(self, v_left: Vector, v_right: Vector) -> float:
        """Power removed by the coupling [W]: ėᵀ D_c ė for velocity and output, else 0."""
        if self.kind in ("velocity", "output"):
            de = v_left - self.S * v_right
            return float(de @ self.K_c @ de)
        return 0.0


def no_coupling(n: int) -> Coupling:
    """The uncoupled pair ("no information sharing")."""
    z = np.zeros((n, n))
    return Coupling("none", np.ones(n), z, z, z)


def make_coupling(kind: str, law_left: Any, law_right: Any, lam_LR: Any = 0.5,
                  lam_RL: Any = None, S: Any = -1.0, Lambda: Any = None,
                  enforce_theorem: bool = True) -> Coupling:
    """Build a coupling from the gains as the decks write them.

    Parameters
    ----------
    kind : str
        ``"none"``, ``"spring"``, ``"velocity"`` or ``"output"``.
    law_left, law_right :
        The primary laws (they give K_p for springs and K_d for dampers).
    lam_LR, lam_RL : float or ndarray, shape (n,) or (n, n)
        Coupling gains λ_LR and λ_RL (dimensionless); ``lam_RL=None`` means λ_RL = λ_LR.
    S : float or ndarray, shape (n,)
        Sign map diagonal; −1 is the decks' mirror, +1 plain synchronisation.
    Lambda : float or ndarray, shape (n,) or (n, n)
        Λ of the output coupling [1/s] (required for ``"output"``).
    enforce_theorem : bool
        Raise :class:`GainError` when the theorem's condition fails (default). With False
        the coupling is built anyway and marks ``proof_applies = False``.

    Raises
    ------
    ScenarioError
        Unknown kind.
    GainError
        Gains not positive semi-definite, or the theorem's condition violated.
    """
    if kind not in COUPLING_KINDS:
        raise ScenarioError(f"no coupling kind {kind!r}; kinds: {list(COUPLING_KINDS)}")
    n = law_left.n
    if law_right.n != n:
        raise GainError(f"the arms have {n} and {law_right.n} joints; couplings need equal n")
    if kind == "none":
        return no_coupling(n)
    S = as_sign_map(S, n)
    lam_LR = check_matrix(lam_LR, (n, n), "lambda_LR")
    lam_RL = lam_LR if lam_RL is None else check_matrix(lam_RL, (n, n), "lambda_RL")
    check_positive_definite(lam_LR, "lambda_LR", semi=True)
    check_positive_definite(lam_RL, "lambda_RL", semi=True)
    if kind == "spring":
        K_left = law_left.coupling_stiffness(lam_LR)
        K_right = law_right.coupling_stiffness(lam_RL)
        names = ("K_pL λ_LR", "K_pR λ_RL", "K_c")
    else:
        K_left, K_right = law_left.Kd @ lam_LR, law_right.Kd @ lam_RL
        names = ("K_dL λ_LR", "K_dR λ_RL", "D_c")
    Lam = np.zeros((n, n))
    if kind == "output":
        if Lambda is None:
            raise GainError("the output coupling needs Lambda (Λ of y = q̇ + Λ q) [1/s]")
        Lam = check_matrix(Lambda, (n, n), "Lambda")
    notes = []
    scale = max(float(np.max(np.abs(K_left))), float(np.max(np.abs(K_right))), 1e-300)
    if not np.allclose(K_left, K_right, rtol=0.0, atol=GAIN_CONDITION_RTOL * scale):
        notes.append(
            f"the theorem needs {names[0]} = {names[1]}; received "
            f"{np.round(K_left, 6).tolist()} and {np.round(K_right, 6).tolist()}"
        )
    try:
        check_positive_definite(K_left, names[2], semi=True)
        if kind == "output":
            check_positive_definite(K_left @ Lam, "D_c Λ", semi=True)
    except GainError as exc:
        notes.append(str(exc))
    if notes and enforce_theorem:
        raise GainError(
            "; ".join(notes) + "; choose λ_LR, λ_RL so that the gains match (e.g. equal gains "
            "and λ_LR = λ_RL), or pass enforce_theorem=False to study the pair without the proof"
        )
    return Coupling(kind, S, K_left, K_right, Lam, proof_applies=not notes,
                    note="; ".join(notes))
