r"""A held object's run and its statics: :class:`CarryTrajectory` and the grasp's wrenches.

:class:`CarryTrajectory` holds a run of two arms holding one object (made by
:func:`coopreach.sim.simulate_carry`) and audits itself: the energy balance
V(t) + D(t) − V(0) (zero when the constraint forces do no work), the internal force and the
hand forces against the statics (:func:`internal_wrench`, :func:`static_hand_forces`,
:func:`statics_error`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._checks import Matrix, Vector
from .chain import ClosedChain

SETTLE_TOLERANCE = 1e-3
"""Object position error [m] for the settling time in the summary."""


@dataclass(frozen=True, eq=False)
class CarryTrajectory:
    """A run of two arms holding one object, sampled every ``dt_out``.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Times [s].
    q, v : ndarray, shape (N, nq), (N, nv)
        Chain configuration and velocity (arms, then object).
    hand_forces : ndarray, shape (N, 2, 6)
        Wrench of each hand (left, right) on the object, world axes at the hand point:
        force [N], moment [N·m].
    x_object : ndarray, shape (N, 3)
        The object's centre of mass, world frame [m].
    x_d : ndarray, shape (3,)
        Its target, world frame [m] (padded with the plane's constant coordinate).
    storage, dissipated : ndarray, shape (N,)
        V [J] and D = ∫ dissipation [J].
    drift_m, drift_rad : ndarray, shape (N,)
        Largest hand-to-grasp-point distance [m] and weld rotation error [rad].
    constraint_power : ndarray, shape (N,)
        λᵀ J_c v [W].
    squeeze : ndarray, shape (N,)
        Measured internal force along the hands' line, ½ (f_L − f_R)·û [N] (> 0: compressed).
    squeeze_command : float
        The commanded squeeze [N].
    info : dict
        Run settings (step, gains, object) for the summary.
    """

    t: Vector
    q: Matrix
    v: Matrix
    hand_forces: Vector
    x_object: Matrix
    x_d: Vector
    storage: Vector
    dissipated: Vector
    drift_m: Vector
    drift_rad: Vector
    constraint_power: Vector
    squeeze: Vector
    squeeze_command: float
    info: dict[str, Any] = field(default_factory=dict)

    def energy_balance_residual(self) -> Vector:
        """V(t) + D(t) − V(0) [J]: zero when the constraint forces do no work."""
        return self.storage + self.dissipated - self.storage[0]

    def object_error(self) -> Vector:
        """‖x_object − x_d‖ over time [m]."""
        return np.linalg.norm(self.x_object - self.x_d, axis=1)

    def settle_time(self, tol: float = SETTLE_TOLERANCE) -> float:
        """First time after which the object error stays below ``tol`` [s] (nan if never)."""
        err = self.object_error()
        above = np.nonzero(err >= tol)[0]
        if len(above) == 0:
            return float(self.t[0])
        return float(self.t[above[-1] + 1]) if above[-1] + 1 < len(self.t) else float("nan")

    def metrics(self) -> dict[str, float]:
        """The run's summary, units in the keys."""
        rise = np.diff(self.storage)
        scale = max(1.0, float(np.abs(self.storage).max()))
        return dict(
            constraint_drift_max_m=float(self.drift_m.max()),
            constraint_drift_max_rad=float(self.drift_rad.max()),
            object_final_error_m=float(self.object_error()[-1]),
            object_settle_time_1mm_s=self.settle_time(),
            energy_balance_residual_J=float(np.abs(self.energy_balance_residual()).max()),
            energy_balance_residual_over_V=float(
                np.abs(self.energy_balance_residual()).max() / scale),
            constraint_power_max_W=float(np.abs(self.constraint_power).max()),
            storage_initial_J=float(self.storage[0]),
            storage_final_J=float(self.storage[-1]),
            storage_max_increase_J=float(max(0.0, rise.max())) if len(rise) else 0.0,
            internal_force_command_N=float(self.squeeze_command),
            internal_force_final_N=float(self.squeeze[-1]),
            internal_force_error_final_N=float(abs(self.squeeze[-1] - self.squeeze_command)),
            hand_force_peak_N=float(np.linalg.norm(self.hand_forces[:, :, :3], axis=2).max()),
            **{k: float(v) for k, v in self.info.items() if isinstance(v, (int, float))},
        )


def _skew(r: Matrix) -> Matrix:
    """[r]× of each row of r (N, 3): (N, 3, 3)."""
    out = np.zeros((len(r), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
    return out


def _grasp_matrices(r_left: Matrix, r_right: Matrix, weld: bool) -> Matrix:
    """W (N, 6, 12 or 6): the hands' wrenches (at the hands) to the object's at its centre.

    For N pairs of hand-to-centre offsets (N, 3) [m].
    """
    N, n = len(r_left), 6 if weld else 3
    W = np.zeros((N, 6, 2 * n))
    for i, r in enumerate((r_left, r_right)):
        W[:, :3, i * n:i * n + 3] = np.eye(3)
        W[:, 3:, i * n:i * n + 3] = _skew(r)
        if weld:
            W[:, 3:, i * n + 3:i * n + 6] = np.eye(3)
    return W


def internal_wrench_samples(hands: Matrix, x_hands: Matrix, centre: Matrix, weld: bool
                            ) -> Matrix:
    r""":func:`internal_wrench` at N samples at once.

    ``hands`` (N, 2, 6) are the wrenches of each hand on the object, ``x_hands`` (N, 2, 3)
    the hand points and ``centre`` (N, 3) the object's centre [m]; returns (N, 12) for
    welds, (N, 6) for pins.
    """
    hands, x_hands = np.asarray(hands, dtype=float), np.asarray(x_hands, dtype=float)
    centre = np.asarray(centre, dtype=float)
    W = _grasp_matrices(x_hands[:, 0] - centre, x_hands[:, 1] - centre, weld)
    h = hands.reshape(len(hands), 12) if weld else hands[:, :, :3].reshape(len(hands), 6)
    return h - np.einsum("nij,nj->ni", np.linalg.pinv(W), np.einsum("nij,nj->ni", W, h))


def internal_wrench(hands: tuple[Vector, Vector], x_hands: tuple[Vector, Vector],
                    centre: Vector, weld: bool) -> Vector:
    r"""h_int = (I − W⁺W) h: the part of the hands' wrenches that leaves the object at rest.

    ``hands`` are the wrenches (6,) of each hand on the object (world axes, at the hand);
    returns (12,) for welds, (6,) (forces only) for pins. W⁺W projects in the Euclidean
    metric of the stacked N and N·m entries (Caccavale et al. 2008, SPEC §6.4).
    """
    return internal_wrench_samples(np.asarray(hands, dtype=float)[None],
                                   np.asarray(x_hands, dtype=float)[None],
                                   np.asarray(centre, dtype=float)[None], weld)[0]


def squeeze_samples(hands: Matrix, x_hands: Matrix, centre: Matrix, weld: bool) -> Vector:
    """½ (f_L,int − f_R,int)·û [N] at N samples (shapes as :func:`internal_wrench_samples`)."""
    h_int = internal_wrench_samples(hands, x_hands, centre, weld)
    n = 6 if weld else 3
    r = np.asarray(x_hands, dtype=float)[:, 1] - np.asarray(x_hands, dtype=float)[:, 0]
    u = r / np.linalg.norm(r, axis=1, keepdims=True)
    return 0.5 * np.einsum("ni,ni->n", h_int[:, :3] - h_int[:, n:n + 3], u)


def squeeze_of(hands: tuple[Vector, Vector], x_hands: tuple[Vector, Vector],
               centre: Vector, weld: bool) -> float:
    """½ (f_L,int − f_R,int)·û [N]: the internal force along the hands' line (> 0 squeezes)."""
    return float(squeeze_samples(np.asarray(hands, dtype=float)[None],
                                 np.asarray(x_hands, dtype=float)[None],
                                 np.asarray(centre, dtype=float)[None], weld)[0])


def static_hand_forces(mass: float, gravity: Vector, u: Vector, squeeze: float
                       ) -> tuple[Vector, Vector]:
    """The statics of a symmetric hold: f_L = −½ m g + s û, f_R = −½ m g − s û [N].

    With grasp points symmetric about the centre of mass, the weight splits equally and the
    moments balance with no hand moment; the split along û is the commanded squeeze s.
    """
    half = -0.5 * mass * np.asarray(gravity, dtype=float)
    return half + squeeze * u, half - squeeze * u


def statics_error(chain: ClosedChain, q: Vector, hand_forces: tuple[Vector, Vector],
                  squeeze: float) -> float:
    """Largest deviation of the hands' wrenches from the statics of a symmetric hold.

    The expected forces are :func:`static_hand_forces` with û the object's grasp axis at q
    (world frame), the expected moments zero; ``hand_forces`` are the (6,) wrenches of each
    hand on the object (:meth:`ClosedChain.hand_forces_world`). Returns the largest entry of
    the difference [N for forces, N·m for moments].
    """
    obj = chain.object
    axis = chain.object_placement(q).rotation @ (obj.grasp_right - obj.grasp_left)
    expected = static_hand_forces(obj.mass, chain.gravity, axis / np.linalg.norm(axis),
                                  squeeze)
    return max(max(float(np.abs(np.asarray(f[:3]) - e).max()),
                   float(np.abs(np.asarray(f[3:])).max()))
               for f, e in zip(hand_forces, expected, strict=True))
