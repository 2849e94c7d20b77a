r"""The primitives the compiled engine executes, and how terms' primitives are combined.

A term compiles when it can be written with these (``Term.primitives``):

- :class:`LinearJointBlock`: τ = c − A q − B v across both arms, dissipating vᵀ D v;
- :class:`TaskSpringBlock`: τ_i = −J_iᵀ K_p (x_i − x_d) on one arm's end frame;
- :class:`GravityBlock`: τ_i = g_i(q) on one arm;
- :class:`DelayedJointBlock`: τ_i = G μ z_j(t − T(t)), the other arm's q or v as it arrives
  over a delayed channel (μ = √(1 − Ṫ) if modulated, else 1);
- :class:`JointTanhBlock`: τ_j = −f_j tanh(v_j/ε_j), smoothed Coulomb friction, dissipating
  f_j v_j tanh(v_j/ε_j);
- :class:`JointBarrierBlock`: the joint-limit barrier's −∂P/∂q_j (conservative);
- :class:`ImageSpringBlock`: τ_i = −J_iᵀ Ĵ_sᵀ K_s (s − s_d), the image-space spring on what a
  camera rig measures (coopreach/_native/camera.cpp repeats coopreach/camera/'s formulas).
- :class:`EnergyBlock`: an energy term's torque and dissipation rate from its generated C
  (:mod:`coopreach.terms.energy`), called by the engine through the function's address;
- :class:`WaveBlock`: the wave-variable channel, τ_i = −b v_i + √(2b) S_i r_i with its
  outgoing waves recorded in the engine's past and its energy in transit computed during the
  run (coopreach/_native/wave.cpp repeats coopreach/terms/wave_channel.py's formulas).

A :class:`TaskSpringBlock` may carry a saturation radius r₀ (the saturated task spring).

:func:`combine` sums the linear blocks (every spring, damper and coupling that is linear in
q and v) and lists the task springs and gravity blocks per arm: that is all the engine in
``coopreach/_native/fastloop.cpp`` runs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .._checks import Matrix, Vector


class Block:
    """What every engine primitive declares to the engine (the classes below derive from it).

    Attributes
    ----------
    closed_chain_only : bool
        True for a block that acts on hands holding one object (the carrying terms'); the
        free arms' engine refuses such a loop and names the closed chain's run instead.
    """

    closed_chain_only: ClassVar[bool] = False


@dataclass(frozen=True, eq=False)
class LinearJointBlock(Block):
    """τ = c − A q − B v over the stacked state; dissipation rate vᵀ D v [W].

    Attributes
    ----------
    A : ndarray, shape (nv, nv)
        Stiffness [N·m/rad].
    B : ndarray, shape (nv, nv)
        Damping [N·m·s/rad].
    c : ndarray, shape (nv,)
        Constant torque [N·m].
    D : ndarray, shape (nv, nv)
        The dissipation rate's quadratic form [N·m·s/rad] (symmetric PSD).
    """

    A: Matrix
    B: Matrix
    c: Vector
    D: Matrix


@dataclass(frozen=True, eq=False)
class TaskSpringBlock(Block):
    """τ_side = −J_sideᵀ K_p (x_side − x_d), J and x at the arm's end frame (world axes).

    Attributes
    ----------
    side : int
        0 left, 1 right.
    Kp : ndarray, shape (k, k)
        Task stiffness [N/m].
    x_d : ndarray, shape (k,)
        Target, world frame [m].
    """

    side: int
    Kp: Matrix
    x_d: Vector
    r0: float = float("inf")


@dataclass(frozen=True, eq=False)
class JointTanhBlock(Block):
    """τ_j = −f_j tanh(v_j/ε_j) over the stacked joints; dissipation Σ f_j v_j tanh(v_j/ε_j).

    Attributes
    ----------
    f : ndarray, shape (nv,)
        Coulomb torque [N·m] (0: none on that joint).
    eps : ndarray, shape (nv,)
        Smoothing velocity [rad/s], > 0.
    """

    f: Vector
    eps: Vector


@dataclass(frozen=True, eq=False)
class JointBarrierBlock(Block):
    """The joint-limit barrier of :mod:`~coopreach.terms.joint_limit_barrier`, per joint.

    Attributes
    ----------
    lower, upper : ndarray, shape (nv,)
        Limits [rad] (±inf: none).
    k : ndarray, shape (nv,)
        Stiffness at the onset [N·m/rad] (0: none on that joint).
    margin : ndarray, shape (nv,)
        δ [rad] of each joint's band.
    """

    lower: Vector
    upper: Vector
    k: Vector
    margin: Vector


@dataclass(frozen=True, eq=False)
class ImageSpringBlock(Block):
    """τ_side = −J_sideᵀ Ĵ_s(s)ᵀ K_s (s − s_d) for the features s of a camera rig.

    Attributes
    ----------
    side : int
        0 left, 1 right.
    rig : CameraRig
        The true and believed cameras (:mod:`coopreach.camera.rig`).
    Ks : ndarray, shape (m, m)
        Feature stiffness.
    s_d : ndarray, shape (m,)
        The target's measured features.
    """

    side: int
    rig: Any
    Ks: Matrix
    s_d: Vector


@dataclass(frozen=True)
class GravityBlock(Block):
    """τ_side = g_side(q): gravity compensation of one arm."""

    side: int


@dataclass(frozen=True, eq=False)
class DelayedJointBlock(Block):
    r"""τ_receiver += G ẑ with ẑ = μ z_source(t − T(t)), z = q or v of the source arm.

    If ``H`` is given the block also dissipates (a delayed damper's completed square):
    the dissipation rate gains −v_receiverᵀ G ẑ + ½ ẑᵀ H ẑ (the undelayed ½ vᵀ D v part is
    in the linear block's D).

    Attributes
    ----------
    receiver, source : int
        0 left, 1 right: the arm the torque acts on, the arm whose signal travels.
    signal : str
        ``"q"`` [rad] or ``"v"`` [rad/s].
    G : ndarray, shape (n, n)
        Gain [N·m/rad or N·m·s/rad].
    profile : DelayProfile
        T(t) of the channel.
    modulate : bool
        Scale the received signal by μ = √(1 − Ṫ).
    H : ndarray, shape (n, n), optional
        Dissipation quadratic form on ẑ, or ``None`` for a block that does not dissipate.
    """

    receiver: int
    source: int
    signal: str
    G: Matrix
    profile: Any
    modulate: bool = False
    H: Matrix | None = None


@dataclass(frozen=True, eq=False)
class WaveBlock(Block):
    r"""The wave channel of :class:`~coopreach.terms.wave_channel.WaveChannel` on the engine.

    .. math:: \tau_L = -b\,v_L + \sqrt{2b}\,r_L, \qquad \tau_R = -b\,v_R + \sqrt{2b}\,S\,r_R,

    with r_L(t) = o_R(t − T_RL(t)), r_R(t) = o_L(t − T_LR(t)) and o_L = √(2b) v_L − r_L,
    o_R = √(2b) S v_R − r_R recorded in the engine's past at every step. The engine also
    computes the channel's storage (energy in transit, Gauss–Legendre on each recorded step,
    as :func:`~coopreach.terms.delayed_base.window_integral`) and supply at the samples.
    Fixed-step runs only.

    Attributes
    ----------
    b : ndarray, shape (n,)
        Wave impedance per joint [N·m·s/rad], > 0.
    sign_map : ndarray, shape (n,)
        S (±1).
    delay_left, delay_right : DelayProfile
        T_RL(t) (what the left arm receives) and T_LR(t) [s].
    """

    b: Vector
    sign_map: Vector
    delay_left: Any
    delay_right: Any


@dataclass(frozen=True, eq=False)
class EnergyBlock(Block):
    r"""An energy term on the engine: its generated C function, called by address.

    The function (CasADi's C calling convention, ``casadi_int`` of 64 bits) maps
    (q, v, x, J_left, J_right) to (τ (nv,), the dissipation rate v·∂R/∂v (1,)): x the end
    points (2k,) [m] and J each end frame's translational Jacobian (k, n_i), column-major,
    LOCAL_WORLD_ALIGNED, which the engine fills from its kinematics when ``uses_x`` (else
    zeros). The engine adds τ to the torque and the rate to the loop's dissipation rate
    (coopreach/_native/dynamics.cpp, ``FastLoop::energy_torques``).

    Attributes
    ----------
    address : int
        The function's address in its loaded library.
    work : tuple of int
        ``(sz_arg, sz_res, sz_iw, sz_w)`` from the generated ``f_work``.
    uses_x : bool
        The term reads the end points (and so the engine its Jacobians).
    keep : object
        What owns the loaded library (kept alive as long as the block).
    """

    address: int
    work: tuple[int, int, int, int]
    uses_x: bool
    keep: Any = None


Primitive = (LinearJointBlock | TaskSpringBlock | GravityBlock | DelayedJointBlock
             | JointTanhBlock | JointBarrierBlock | ImageSpringBlock | WaveBlock | EnergyBlock)


@dataclass(eq=False)
class CompiledForm:
    """Everything the engine runs: the summed linear block, task springs, gravity flags."""

    A: Matrix
    B: Matrix
    c: Vector
    D: Matrix
    springs: list[TaskSpringBlock] = field(default_factory=list)
    gravity: list[bool] = field(default_factory=lambda: [False, False])
    delayed: list[DelayedJointBlock] = field(default_factory=list)
    coulomb: JointTanhBlock | None = None
    barrier: JointBarrierBlock | None = None
    images: list[ImageSpringBlock] = field(default_factory=list)
    waves: list[WaveBlock] = field(default_factory=list)
    energies: list[EnergyBlock] = field(default_factory=list)


def _merge_joints(old: Any, new: Any, names: tuple[str, ...], what: str) -> Any:
    """Two per-joint blocks as one: on joints both set, the same shape parameters add."""
    if old is None:
        return new
    first = getattr(old, names[0])
    both = (first != 0) & (getattr(new, names[0]) != 0)
    for n in names[1:]:
        if np.any(both & (getattr(old, n) != getattr(new, n))):
            raise TypeError(f"two {what} act on one joint with different {n}: give one term "
                            "per joint")
    merged = {names[0]: first + getattr(new, names[0])}
    for n in names[1:]:
        merged[n] = np.where(first != 0, getattr(old, n), getattr(new, n))
    return type(old)(**merged)


def combine(primitives: Sequence[Primitive], nv: int) -> CompiledForm:
    """Sum the linear blocks and collect the springs and gravity blocks, in order."""
    form = CompiledForm(np.zeros((nv, nv)), np.zeros((nv, nv)), np.zeros(nv),
                        np.zeros((nv, nv)))
    for p in primitives:
        if isinstance(p, LinearJointBlock):
            form.A += p.A
            form.B += p.B
            form.c += p.c
            form.D += p.D
        elif isinstance(p, TaskSpringBlock):
            form.springs.append(p)
        elif isinstance(p, GravityBlock):
            form.gravity += [False] * (p.side + 1 - len(form.gravity))  # a team's arm i
            form.gravity[p.side] = True
        elif isinstance(p, DelayedJointBlock):
            form.delayed.append(p)
        elif isinstance(p, JointTanhBlock):
            form.coulomb = _merge_joints(form.coulomb, p, ("f", "eps"), "Coulomb frictions")
        elif isinstance(p, ImageSpringBlock):
            form.images.append(p)
        elif isinstance(p, WaveBlock):
            form.waves.append(p)
        elif isinstance(p, EnergyBlock):
            form.energies.append(p)
        elif isinstance(p, JointBarrierBlock):
            form.barrier = _merge_joints(form.barrier, p, ("k", "lower", "upper", "margin"),
                                         "joint-limit barriers")
        else:
            raise TypeError(f"not a compiled primitive: {p!r}; primitives are "
                            "LinearJointBlock, TaskSpringBlock, GravityBlock, "
                            "DelayedJointBlock, JointTanhBlock, JointBarrierBlock, "
                            "ImageSpringBlock, WaveBlock and EnergyBlock")
    return form


def coupling_pattern(nv: int, slices: tuple[slice, slice], S: Vector, K_left: Matrix,
                     K_right: Matrix) -> Matrix:
    r"""The (nv, nv) matrix P with −P z = (−K_L (z_L − S z_R), +S K_R (z_L − S z_R)).

    Every coupling through e = q_L − S q_R (or ė) is linear in this pattern.
    """
    L, R = slices
    Sm = np.diag(S)
    P = np.zeros((nv, nv))
    P[L, L] += K_left
    P[L, R] -= K_left @ Sm
    P[R, L] -= Sm @ K_right
    P[R, R] += Sm @ K_right @ Sm
    return P


def arm_block(nv: int, sl: slice, K: Matrix) -> Matrix:
    """The (nv, nv) matrix with K on one arm's diagonal block."""
    P = np.zeros((nv, nv))
    P[sl, sl] = K
    return P
