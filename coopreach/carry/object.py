r"""The object both hands hold: mass, inertia, shape and grasp points, checked at the boundary.

A :class:`CarriedObject` is a rigid body whose frame sits at its centre of mass. Its two grasp
points (left hand, right hand) are given in that frame and must be symmetric about the centre
of mass, g_R = −g_L: then the midpoint of the hands, the absolute position
x_a = ½ (x_L + x_R) of the cooperative task space (SPEC §6.4), *is* the centre of mass
whenever the grasp holds, and the object's weight is compensated exactly by
½ m (−g) on each hand (:class:`~coopreach.carry.control.ObjectGravityCompensation`).

Two shapes:

- :meth:`CarriedObject.bar`: a cylinder along the object's y axis, held at its two ends (the
  planar bar, pinned at both hands);
- :meth:`CarriedObject.box`: a box held at the centres of its two faces normal to y (welded to
  both hands).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._checks import Matrix, Vector
from ..exceptions import GraspError

SYMMETRY_TOLERANCE = 1e-12
"""Largest ‖g_L + g_R‖ [m] accepted as symmetric grasp points: round-off of typed-in
coordinates of O(1) m is ~1e-16, so 1e-12 only admits intended symmetry."""
INERTIA_PSD_RTOL = 1e-12
"""Smallest eigenvalue of the inertia accepted as ≥ 0, relative to its largest (round-off of
the symmetric eigensolver is ~1e-16 relative)."""
SHAPES = ("bar", "box")
"""The shapes the viewer can draw."""


@dataclass(frozen=True, eq=False)
class CarriedObject:
    """A rigid object held by both hands.

    Attributes
    ----------
    name : str
        Label in messages and in the viewer.
    mass : float
        m [kg], > 0.
    inertia : ndarray, shape (3, 3)
        Rotational inertia about the centre of mass, object frame [kg·m²], symmetric positive
        semi-definite.
    grasp_left, grasp_right : ndarray, shape (3,)
        Where the left and right hands hold it, object frame [m]; ``grasp_right = −grasp_left``.
    shape : str
        ``"bar"`` or ``"box"`` (for the viewer).
    size : ndarray, shape (3,)
        Box edges (x, y, z) or, for a bar, (2 r, length, 2 r) [m] (for the viewer).
    """

    name: str
    mass: float
    inertia: Matrix
    grasp_left: Vector
    grasp_right: Vector
    shape: str = "box"
    size: Vector = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        """Check mass, inertia and grasp points (:class:`GraspError` naming what is wrong)."""
        try:
            mass = float(self.mass)
        except (TypeError, ValueError):
            raise GraspError(f"object {self.name!r}: mass must be a number [kg]; received "
                             f"{self.mass!r}") from None
        if not np.isfinite(mass) or mass <= 0.0:
            raise GraspError(
                f"object {self.name!r} has mass {self.mass!r} kg; expected a finite mass > 0 "
                "(a massless object has no dynamics to carry); give it its mass in kg")
        I_obj = _array(self.inertia, (3, 3), self.name, "inertia [kg·m²]")
        scale = max(float(np.abs(I_obj).max()), 1e-300)
        if not np.allclose(I_obj, I_obj.T, rtol=0.0, atol=INERTIA_PSD_RTOL * scale):
            raise GraspError(f"object {self.name!r}: inertia must be symmetric; received "
                             f"{np.round(I_obj, 9).tolist()}; use the tensor about the centre "
                             "of mass, I = Iᵀ")
        eig = np.linalg.eigvalsh(I_obj)
        if eig.min() < -INERTIA_PSD_RTOL * scale:
            raise GraspError(
                f"object {self.name!r}: inertia is not positive semi-definite (eigenvalues "
                f"{np.round(eig, 9).tolist()} kg·m²); a physical inertia has eigenvalues ≥ 0 "
                "(use CarriedObject.box / .bar, or check the signs of the products of inertia)")
        g_left = _array(self.grasp_left, (3,), self.name, "grasp_left [m]")
        g_right = _array(self.grasp_right, (3,), self.name, "grasp_right [m]")
        if np.linalg.norm(g_left - g_right) <= 0.0:
            raise GraspError(f"object {self.name!r}: both grasp points are at "
                             f"{g_left.tolist()} m; two hands need two points")
        if np.linalg.norm(g_left + g_right) > SYMMETRY_TOLERANCE:
            raise GraspError(
                f"object {self.name!r}: grasp points {g_left.tolist()} and {g_right.tolist()} m "
                "are not symmetric about the centre of mass (the object frame's origin); "
                "expected grasp_right = −grasp_left, so that the hands' midpoint is the "
                "centre of mass")
        if self.shape not in SHAPES:
            raise GraspError(f"object {self.name!r}: shape {self.shape!r}; shapes: "
                             f"{list(SHAPES)}")
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "inertia", 0.5 * (I_obj + I_obj.T))
        object.__setattr__(self, "grasp_left", g_left)
        object.__setattr__(self, "grasp_right", g_right)
        object.__setattr__(self, "size", _array(self.size, (3,), self.name, "size [m]"))

    # ---- the two shapes -------------------------------------------------------------------
    @classmethod
    def bar(cls, length: float, mass: float, radius: float = 0.015, name: str = "bar"
            ) -> CarriedObject:
        """A solid cylinder along y, held at its ends: left at −y, right at +y.

        Parameters
        ----------
        length : float
            Distance between the grasp points [m].
        mass : float
            [kg].
        radius : float
            [m]; sets the inertia about the bar's axis and the drawing.
        """
        length = _positive(length, name, "length [m]")
        radius = _positive(radius, name, "radius [m]")
        m = float(mass)
        I_axis = 0.5 * m * radius**2
        I_perp = m * (3 * radius**2 + length**2) / 12.0
        return cls(name, mass, np.diag([I_perp, I_axis, I_perp]),
                   np.array([0.0, -0.5 * length, 0.0]), np.array([0.0, 0.5 * length, 0.0]),
                   "bar", np.array([2 * radius, length, 2 * radius]))

    @classmethod
    def box(cls, size: Any, mass: float, left_side: float = 1.0, name: str = "box"
            ) -> CarriedObject:
        """A solid box of edges ``size`` (x, y, z) [m], held at the centres of its ±y faces.

        ``left_side`` = +1 puts the left hand on the +y face (robots whose left arm is at +y,
        as Talos and the Panda pair), −1 on the −y face.
        """
        s = _array(size, (3,), name, "size [m]")
        if np.any(s <= 0.0):
            raise GraspError(f"object {name!r}: box edges must be > 0 m; received {s.tolist()}")
        m = float(mass)
        I_box = m / 12.0 * np.diag([s[1]**2 + s[2]**2, s[0]**2 + s[2]**2, s[0]**2 + s[1]**2])
        side = 1.0 if left_side >= 0 else -1.0
        g = np.array([0.0, side * 0.5 * s[1], 0.0])
        return cls(name, mass, I_box, g, -g, "box", s)

    # ---- derived quantities ---------------------------------------------------------------
    @property
    def grasp_distance(self) -> float:
        """‖g_R − g_L‖, the distance the hands must keep [m]."""
        return float(np.linalg.norm(self.grasp_right - self.grasp_left))

    def weight(self, gravity: Vector) -> Vector:
        """m g, the weight in the world frame [N] for the gravity vector ``gravity`` [m/s²]."""
        return self.mass * np.asarray(gravity, dtype=float)


def _array(value: Any, shape: tuple[int, ...], name: str, what: str) -> Vector:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise GraspError(f"object {name!r}: {what} must be numeric; received {value!r}") from None
    if arr.shape != shape:
        raise GraspError(f"object {name!r}: {what} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise GraspError(f"object {name!r}: {what} must be finite; received {arr.tolist()}")
    return arr


def _positive(value: Any, name: str, what: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise GraspError(f"object {name!r}: {what} must be a number; received {value!r}") from None
    if not np.isfinite(x) or x <= 0.0:
        raise GraspError(f"object {name!r}: {what} must be finite and > 0; received {value!r}")
    return x
