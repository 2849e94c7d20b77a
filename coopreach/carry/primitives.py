r"""The compiled forms of the carrying terms: the primitives the closed-chain engine runs.

Each cooperative term of :mod:`coopreach.carry.control` returns one of these from
``Term.primitives`` (one term, one definition: the engine runs the primitive, the term's
Python methods are its reference), beside the joint-space primitives of
:mod:`coopreach.terms.primitives` (linear joint block, task springs, gravity blocks) that the
arms' own terms give:

- :class:`HandForceBlock`: hand forces linear in the stacked hand points x = (x_L, x_R)
  and their rates, f = c − K x − D ẋ, τ_i = J_iᵀ f_i; it dissipates ẋᵀ D ẋ (the absolute
  and relative spring-dampers, the object's gravity compensation);
- :class:`HandSqueezeBlock`: f_L = +s û, f_R = −s û, û = x_r / ‖x_r‖ (the squeeze);
- :class:`HandOrientationBlock`: one hand's moment μ = −K_o log(R R_dᵀ) − D_o ω, τ = J_ωᵀ μ.

The engine is ``CarryChain`` (coopreach/_native/carry.cpp), driven by
:mod:`coopreach.sim.carry_engine`. These blocks act on hands: the free arms' engine
(``FastLoop``) does not run them, and :func:`coopreach.sim.compiled.why_not_compiled` says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .._checks import Matrix, Vector
from ..terms.primitives import Block, GravityBlock, LinearJointBlock, TaskSpringBlock


@dataclass(frozen=True, eq=False)
class HandForceBlock(Block):
    """f = c − K x − D ẋ on the stacked hand points x = (x_L, x_R) (2k,), world frame.

    Attributes
    ----------
    K : ndarray, shape (2k, 2k)
        Stiffness [N/m].
    D : ndarray, shape (2k, 2k)
        Damping [N·s/m] (symmetric PSD); the dissipation rate is ẋᵀ D ẋ [W].
    c : ndarray, shape (2k,)
        Constant force [N].
    """

    closed_chain_only: ClassVar[bool] = True
    K: Matrix
    D: Matrix
    c: Vector


@dataclass(frozen=True, eq=False)
class HandSqueezeBlock(Block):
    """f_L = +s û, f_R = −s û with û = x_r / max(‖x_r‖, 1e-9 m), x_r = x_R − x_L.

    Attributes
    ----------
    force : float
        s [N] (> 0 compresses the object).
    """

    closed_chain_only: ClassVar[bool] = True
    force: float


@dataclass(frozen=True, eq=False)
class HandOrientationBlock(Block):
    """μ = −K_o φ − D_o ω on one hand, φ = log(R R_dᵀ), ω world-frame; τ = J_ωᵀ μ.

    Attributes
    ----------
    side : int
        0 left, 1 right.
    Ko : float
        [N·m/rad].
    Do : float
        [N·m·s/rad]; the dissipation rate is D_o ‖ω‖² [W].
    R_d : ndarray, shape (3, 3)
        Desired hand orientation, world frame.
    """

    closed_chain_only: ClassVar[bool] = True
    side: int
    Ko: float
    Do: float
    R_d: Matrix


CHAIN_PRIMITIVES = (HandForceBlock, HandSqueezeBlock, HandOrientationBlock)
"""The primitives only the closed-chain engine runs."""
CHAIN_ENGINE_RUNS = (*CHAIN_PRIMITIVES, LinearJointBlock, TaskSpringBlock, GravityBlock)
"""Every primitive the closed-chain engine runs."""


def hand_pattern(k: int, left: Matrix, right: Matrix) -> Matrix:
    """The (2k, 2k) matrix P with P x = (left @ (x_L, x_R), right @ (x_L, x_R)) rows.

    ``left`` and ``right`` are (k, 2k): the rows of the left hand's force and the right's.
    """
    out = np.zeros((2 * k, 2 * k))
    out[:k], out[k:] = left, right
    return out


@dataclass(eq=False)
class ChainForm:
    """Everything the closed-chain engine runs: the summed blocks, springs, flags."""

    A: Matrix
    B: Matrix
    c: Vector
    D: Matrix
    K_hands: Matrix
    D_hands: Matrix
    c_hands: Vector
    hands: bool = False
    squeeze: float = 0.0
    springs: list[TaskSpringBlock] = field(default_factory=list)
    gravity: list[bool] = field(default_factory=lambda: [False, False])
    orientations: list[HandOrientationBlock] = field(default_factory=list)


def combine_chain(primitives: Sequence[Any], nv: int, k: int) -> ChainForm:
    """Sum the linear and hand blocks, collect the rest, in order.

    Raises
    ------
    TypeError
        A primitive the closed-chain engine does not run (check with
        :data:`CHAIN_ENGINE_RUNS` first).
    """
    n = 2 * k
    form = ChainForm(np.zeros((nv, nv)), np.zeros((nv, nv)), np.zeros(nv), np.zeros((nv, nv)),
                     np.zeros((n, n)), np.zeros((n, n)), np.zeros(n))
    for p in primitives:
        if isinstance(p, LinearJointBlock):
            form.A += p.A
            form.B += p.B
            form.c += p.c
            form.D += p.D
        elif isinstance(p, HandForceBlock):
            form.K_hands += p.K
            form.D_hands += p.D
            form.c_hands += p.c
            form.hands = True
        elif isinstance(p, HandSqueezeBlock):
            form.squeeze += float(p.force)
        elif isinstance(p, HandOrientationBlock):
            form.orientations.append(p)
        elif isinstance(p, TaskSpringBlock):
            form.springs.append(p)
        elif isinstance(p, GravityBlock):
            form.gravity[p.side] = True
        else:
            raise TypeError(f"the closed-chain engine does not run {type(p).__name__}; it "
                            f"runs {[c.__name__ for c in CHAIN_ENGINE_RUNS]}")
    return form
