"""Sign maps S that mirror one arm onto the other, checked numerically.

A sign map is a diagonal matrix of ±1, stored as its diagonal ``S`` (shape (n,)). It is a
mirror map of a dual-arm system when, for every configuration q of the right arm,

.. math:: x_L(S q) = \\mathrm{reflect}(x_R(q))

about the system's mirror plane (SPEC §3.2). S = +I is plain synchronisation (no mirror);
S = −I is the decks' mirror for the planar pairs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._checks import Vector
from .exceptions import DimensionError, MirrorMapError

MIRROR_TOLERANCE = 1e-9
"""Largest allowed distance [m] between x_L(S q) and the mirror image of x_R(q): forward
kinematics is exact to ~1e-15 m, URDF joint origins are printed with ~6 digits, so a true
mirror agrees to far below a nanometre and a wrong sign is off by centimetres."""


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
    worst = mirror_residual(system, S, samples, seed)
    if worst > MIRROR_TOLERANCE:
        plane = system.mirror_plane
        raise MirrorMapError(
            f"S = {S.astype(int).tolist()} does not mirror the right arm onto the left arm "
            f"about the plane through {plane.point} with normal {plane.normal}: x_L(S q) misses "
            f"the mirror image of x_R(q) by up to {worst:.3g} m (tolerance "
            f"{MIRROR_TOLERANCE:g} m); derive S from the joint axes (see "
            "coopreach.mirror.find_mirror_map) or use the plain joint coupling (S = +I)"
        )
    return S


def find_mirror_map(system: Any, samples: int = 64, seed: int = 0) -> Vector:
    """Search the 2ⁿ sign patterns for a mirror map, joint by joint.

    Each joint's sign is chosen by testing configurations that move only that joint (plus
    the joints already fixed), then the whole pattern is verified with
    :func:`check_mirror_map`.

    Raises
    ------
    MirrorMapError
        If no sign-only mirror exists for this pair of arms.
    """
    n = system.left.nv
    rng = np.random.default_rng(seed)
    base_r = np.zeros(n)
    S = np.ones(n)
    for j in range(n):
        best, best_err = 1.0, np.inf
        for sign in (1.0, -1.0):
            S[j] = sign
            err = 0.0
            for _ in range(8):
                q = base_r.copy()
                q[: j + 1] = system.right.random_configuration(rng)[: j + 1]
                xl = system.left.end_point(S * q)
                err = max(err, float(np.linalg.norm(
                    xl - system.mirror_plane.reflect(system.right.end_point(q)))))
            if err < best_err:
                best, best_err = sign, err
        S[j] = best
    return check_mirror_map(system, S, samples, seed)
