r"""Sign maps S that mirror one arm onto the other, checked numerically.

A sign map is a diagonal matrix of ±1, stored as its diagonal ``S`` (shape (n,)). It is a
mirror map of a dual-arm system when, for every configuration q of the right arm,

.. math:: x_L(S q) = \mathrm{reflect}(x_R(q))

about the system's mirror plane (SPEC §3.2). S = +I is plain synchronisation (no mirror);
S = −I is the decks' mirror for the planar pairs.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from .._checks import Vector
from ..exceptions import DimensionError, MirrorMapError

MIRROR_TOLERANCE = 1e-9
"""Largest allowed distance [m] between x_L(S q) and the mirror image of x_R(q): forward
kinematics is exact to ~1e-15 m, URDF joint origins are printed with ~6 digits, so a true
mirror agrees to far below a nanometre and a wrong sign is off by centimetres."""


MIRROR_ORIENTATION_TOLERANCE = 1e-8
"""Largest allowed change of R_R(q)ᵀ P R_L(S q) (Frobenius norm): Baxter's URDF prints π/2 as
1.57079632679 (5e-12 rad off), which leaves 1e-10 for its true S; a wrong sign gives ~2.8."""



def as_sign_map(S: Any, n: int, name: str = "sign map S") -> Vector:
    """Return ``S`` as a vector of ±1 of length n (a scalar ±1 is broadcast)."""
    arr = np.asarray(S, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.shape == (n, n) and np.allclose(arr, np.diag(np.diag(arr))):
        arr = np.diag(arr).copy()
    if arr.shape != (n,) or not np.all(np.isin(arr, (-1.0, 1.0))):
        raise DimensionError(
            f"{name} must be {n} entries of +1 or -1 (the diagonal of S); "
            f"received {np.asarray(S).tolist()}"
        )
    return arr


def mirror_residual(system: Any, S: Vector, samples: int = 64, seed: int = 0) -> float:
    """Largest ‖x_L(S q) − reflect(x_R(q))‖ over random right-arm configurations q [m]."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(samples):
        q = system.right.random_configuration(rng)
        x_left = system.left.end_point(S * q)
        x_right = system.right.end_point(q)
        worst = max(worst, float(np.linalg.norm(x_left - system.mirror_plane.reflect(x_right))))
    return worst


def check_mirror_map(system: Any, S: Any, samples: int = 64, seed: int = 0) -> Vector:
    """Check that ``S`` mirrors the right arm onto the left arm; return it as a vector.

    Parameters
    ----------
    system : DualArm
        The two arms and their mirror plane (world frame).
    S : array_like, shape (n,) or scalar
        Diagonal of the sign map.
    samples : int
        Number of random configurations tried.

    Raises
    ------
    MirrorMapError
        If some configuration breaks the mirror by more than :data:`MIRROR_TOLERANCE`.
    """
    if system.left.nv != system.right.nv:
        raise MirrorMapError(
            f"a sign map needs arms with the same number of joints; left has "
            f"{system.left.nv}, right has {system.right.nv}"
        )
    S = as_sign_map(S, system.left.nv)
    # a system's arms do not change once built (scaled and with_armature copy them), so a
    # sign map found to mirror them is remembered on the system: a sweep builds a scenario
    # per run over a few shared systems, and the check costs ~3 ms (64 configurations)
    memo = system.__dict__.setdefault(_CHECKED, set())
    key = (tuple(S.tolist()), samples, seed)
    if key in memo:
        return S
    worst = mirror_residual(system, S, samples, seed)
    if worst <= MIRROR_TOLERANCE and system.task_dim == 3:
        turn = mirror_orientation_residual(system, S, samples, seed)
        if turn > MIRROR_ORIENTATION_TOLERANCE:
            raise MirrorMapError(
                f"S = {S.astype(int).tolist()} mirrors the end points but not the hand "
                f"orientations (residual {turn:.3g}, tolerance "
                f"{MIRROR_ORIENTATION_TOLERANCE:g}): a sign on a joint whose axis passes "
                "through the end point (a wrist roll) is wrong; derive S with "
                "coopreach.model.mirror.derive_mirror_map"
            )
    if worst > MIRROR_TOLERANCE:
        plane = system.mirror_plane
        raise MirrorMapError(
            f"S = {S.astype(int).tolist()} does not mirror the right arm onto the left arm "
            f"about the plane through {plane.point} with normal {plane.normal}: x_L(S q) misses "
            f"the mirror image of x_R(q) by up to {worst:.3g} m (tolerance "
            f"{MIRROR_TOLERANCE:g} m); derive S from the joint axes (see "
            "coopreach.model.mirror.derive_mirror_map) or use the plain joint coupling (S = +I)"
        )
    memo.add(key)
    return S


_CHECKED = "_checked_sign_maps"
"""Attribute of a DualArm: the (S, samples, seed) that :func:`check_mirror_map` passed."""


def _reflection(plane: Any) -> Any:
    n = np.asarray(plane.normal, dtype=float)
    n = n / np.linalg.norm(n)
    return np.eye(3) - 2.0 * np.outer(n, n)


def _screws(arm: Any) -> tuple[Any, Vector]:
    """World joint screws (v, ω) at q = 0 as columns (6, nv), and the end point x(0)."""
    q0 = np.zeros(arm.nq)
    J = pin.computeJointJacobians(arm.model, arm.data, q0).copy()
    pin.updateFramePlacements(arm.model, arm.data)
    return J, arm.data.oMf[arm.ee_frame_id].translation.copy()


def derive_mirror_map(system: Any, tol: float = MIRROR_TOLERANCE) -> Vector:
    """Derive S from the joint screws at q = 0; shape (n,).

    A reflection P conjugates a rotation by θ about a line into a rotation by −θ about the
    reflected line. So x_L(S q) = reflect(x_R(q)) for all q exactly when, at q = 0, every
    left joint line is the reflected right joint line and x_L(0) = reflect(x_R(0)); then
    S_j = −a_L·P a_R for a revolute joint (an axis in the plane flips its angle, an axis
    normal to it keeps it) and S_j = +d_L·P d_R for a prismatic one.

    Raises
    ------
    MirrorMapError
        If a left joint line is not the mirror image of the right one (to ``tol`` [m, and
        1 − ``|cos|`` of the axes]) or x_L(0) is not the mirror image of x_R(0).
    """
    left, right, plane = system.left, system.right, system.mirror_plane
    if left.nv != right.nv:
        raise MirrorMapError(f"a sign map needs arms with equal joint counts; left has "
                             f"{left.nv}, right has {right.nv}")
    P = _reflection(plane)
    (Jl, xl), (Jr, xr) = _screws(left), _screws(right)
    hint = ("a sign-only mirror needs the left arm to be the mirror image of the right arm "
            "about the plane through {} with normal {}; place the arms symmetrically, or "
            "use a coupling without mirror (S = +I, or none)").format(plane.point, plane.normal)
    S = np.empty(left.nv)
    for j in range(left.nv):
        label = f"joint {j + 1} ({left.model.names[j + 1]!r} / {right.model.names[j + 1]!r})"
        (vl, wl), (vr, wr) = (Jl[:3, j], Jl[3:, j]), (Jr[:3, j], Jr[3:, j])
        revolute = np.linalg.norm(wl) > 0.5
        if revolute != (np.linalg.norm(wr) > 0.5):
            raise MirrorMapError(f"{label}: one side is revolute, the other prismatic; {hint}")
        a_l, a_r = (wl, wr) if revolute else (vl, vr)
        cos = float(a_l @ (P @ a_r))
        gap = 0.0
        if revolute:  # the point of each axis line nearest the world origin is ω × v
            p_mirror = plane.reflect(np.cross(wr, vr))
            gap = float(np.linalg.norm(np.cross(p_mirror - np.cross(wl, vl), wl)))
        if 1.0 - abs(cos) > tol or gap > tol:
            raise MirrorMapError(
                f"no sign-only mirror map: {label} at q = 0 has left axis "
                f"{np.round(a_l, 4).tolist()} but the mirrored right axis is "
                f"{np.round(P @ a_r, 4).tolist()} (|cos| = {abs(cos):.6f}, lines "
                f"{gap:.3g} m apart; tolerance {tol:g}); {hint}")
        S[j] = -np.sign(cos) if revolute else np.sign(cos)
    gap = float(np.linalg.norm(xl - plane.reflect(xr)))
    if gap > tol:
        raise MirrorMapError(f"no sign-only mirror map: at q = 0 the left end point "
                             f"{np.round(xl, 4).tolist()} is {gap:.3g} m from the mirror image "
                             f"of the right one {np.round(plane.reflect(xr), 4).tolist()}; {hint}")
    return S


def mirror_orientation_residual(system: Any, S: Vector, samples: int = 64,
                                seed: int = 0) -> float:
    r"""Largest change of :math:`F(q) = R_R(q)^T P R_L(S q)` over random q (Frobenius norm).

    A true mirror keeps F constant; this catches a wrong sign on a joint whose axis passes
    through the end point (Baxter's w2, the Panda's joint 7), which positions cannot see.
    """
    P = _reflection(system.mirror_plane)
    rng = np.random.default_rng(seed)
    S = np.asarray(S, dtype=float)

    def F(q: Vector) -> Any:
        return system.right.placement(q).rotation.T @ P @ system.left.placement(S * q).rotation

    F0 = F(np.zeros(system.right.nq))
    return max(float(np.linalg.norm(F(system.right.random_configuration(rng)) - F0))
               for _ in range(samples))
