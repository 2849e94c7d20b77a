r"""A pinhole camera (SPEC §6.3): intrinsics, pose in the world, projection and its Jacobian.

A world point x [m] (a planar arm's (x, y) lies at z = 0) has camera coordinates
(X, Y, Z) = R_cᵀ (x − t_c), R_c the camera's axes in the world (columns: image right, image
down, optical axis), t_c its centre. Its pixel is

.. math::

    p = \frac{f}{\rho} \begin{pmatrix} X/Z \\ Y/Z \end{pmatrix} + c, \qquad
    \frac{\partial p}{\partial x} = \frac{f}{\rho Z}
    \begin{pmatrix} 1 & 0 & -X/Z \\ 0 & 1 & -Y/Z \end{pmatrix} R_c^T

with f the focal length [m], ρ the pixel pitch [m/px] and c the principal point [px]. A point
behind the camera (Z ≤ 0) or outside the image (0 ≤ p < size) is an error
(:class:`~coopreach.exceptions.CameraError`) naming the point, the time and the fix.

:func:`top_camera` is SPEC's planar camera, above the plane looking down: its image is
s R(φ) diag(1, −1) (x − t) + c, a similarity of the plane (s = f/(ρ h)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._checks import Matrix, Vector
from ..exceptions import CameraError

RIGID_TOL = 1e-9
"""How far R_cᵀ R_c may be from I, and det R_c from 1, for a rotation [-] (round-off of a
rotation built from angles is ~1e-16; 1e-9 accepts one typed with 10 digits)."""


def _positive(value: Any, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise CameraError(f"the camera's {name} must be a number; received {value!r}") from None
    if not np.isfinite(x) or x <= 0:
        raise CameraError(f"the camera's {name} must be finite and > 0; received {value!r}")
    return x


def check_rotation(R: Any, what: str = "camera rotation R_c") -> Matrix:
    """``R`` as a (3, 3) rotation matrix, or :class:`CameraError` (a pose must be rigid)."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise CameraError(f"the {what} must be a finite 3x3 matrix; received shape {R.shape}")
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > RIGID_TOL or abs(np.linalg.det(R) - 1.0) > RIGID_TOL:
        raise CameraError(f"the {what} is not a rotation (|RᵀR − I| = {err:.2g}, det R = "
                          f"{np.linalg.det(R):.6g}); a camera pose is a rigid transform: "
                          "give orthonormal axes with det +1")
    return R


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera.

    Parameters
    ----------
    focal_length : float
        f [m], > 0.
    pixel_pitch : float
        ρ [m/px], > 0.
    principal_point : ndarray, shape (2,)
        c [px].
    image_size : tuple of int
        (width, height) [px].
    rotation : ndarray, shape (3, 3)
        R_c: the camera's axes in the world frame (columns: image u, image v, optical axis).
    position : ndarray, shape (3,)
        t_c: the optical centre in the world frame [m].
    name : str
        For messages.
    """

    focal_length: float
    pixel_pitch: float
    principal_point: Vector
    image_size: tuple[int, int]
    rotation: Matrix
    position: Vector
    name: str = "camera"

    @classmethod
    def create(cls, focal_length: Any, pixel_pitch: Any, principal_point: Any,
               image_size: Any, rotation: Any, position: Any, name: str = "camera") -> Camera:
        """Check every parameter (:class:`CameraError` naming what is wrong)."""
        f = _positive(focal_length, "focal length f [m]")
        rho = _positive(pixel_pitch, "pixel pitch ρ [m/px]")
        c = np.asarray(principal_point, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise CameraError(f"the principal point c must be 2 finite numbers [px]; received "
                              f"{principal_point!r}")
        size = tuple(int(_positive(s, "image size [px]")) for s in image_size)
        if len(size) != 2:
            raise CameraError(f"the image size is (width, height) [px]; received {image_size!r}")
        t = np.asarray(position, dtype=float)
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise CameraError(f"the camera position t_c must be 3 finite numbers [m]; received "
                              f"{position!r}")
        return cls(f, rho, c, size, check_rotation(rotation), t, name)  # type: ignore[arg-type]

    @property
    def scale(self) -> float:
        """f/ρ [px per unit of X/Z]."""
        return self.focal_length / self.pixel_pitch

    def camera_point(self, x: Any) -> Vector:
        """(X, Y, Z) = R_cᵀ (x − t_c) [m]; a 2-D x is the point (x, y, 0)."""
        return self.rotation.T @ (_world(x) - self.position)

    def project(self, x: Any) -> Vector:
        """The pixel p (2,) of the world point x [px] (no visibility check)."""
        X, Y, Z = self.camera_point(x)
        return self.scale * np.array([X / Z, Y / Z]) + self.principal_point

    def depth(self, x: Any) -> float:
        """Z of x along the optical axis [m]."""
        return float(self.camera_point(x)[2])

    def jacobian(self, x: Any, k: int | None = None) -> Matrix:
        """∂p/∂x at x, shape (2, k) [px/m]: k = len(x) (the plane's 2 or space's 3 axes)."""
        X, Y, Z = self.camera_point(x)
        L = (self.scale / Z) * np.array([[1.0, 0.0, -X / Z], [0.0, 1.0, -Y / Z]])
        return (L @ self.rotation.T)[:, : (k or len(np.atleast_1d(x)))]

    def check_visible(self, x: Any, what: str, t: float) -> None:
        """:class:`CameraError` if x is behind the camera or off the image at time t [s]."""
        Z = self.depth(x)
        if Z <= 0:
            raise CameraError(f"at t = {t:.6g} s the {what} {np.round(_world(x), 4).tolist()} m "
                              f"is behind {self.name} (depth Z = {Z:.4g} m); place the camera so "
                              "it faces the workspace")
        p = self.project(x)
        w, h = self.image_size
        if not (0 <= p[0] < w and 0 <= p[1] < h):
            raise CameraError(f"at t = {t:.6g} s the {what} {np.round(_world(x), 4).tolist()} m "
                              f"projects to pixel {np.round(p, 1).tolist()}, outside "
                              f"{self.name}'s {w}x{h} image; widen the view (shorter focal "
                              "length, larger image) or move the camera back")

    def with_errors(self, rotation_error_deg: float = 0.0, scale_error: float = 0.0,
                    center_error_px: float = 0.0) -> Camera:
        """The camera as a calibration believes it to be.

        Parameters
        ----------
        rotation_error_deg : float
            Δφ [deg]: the believed axes are the true ones turned about the optical axis.
        scale_error : float
            e [-]: the believed focal length is (1 + e) f (> −1).
        center_error_px : float
            The believed principal point is c + (e, e) [px].
        """
        if not (np.isfinite(scale_error) and scale_error > -1):
            raise CameraError(f"camera_scale_error must be a finite ratio > −1 (f̂ = (1 + e) f "
                              f"> 0); received {scale_error!r}")
        for name, value in (("camera_rotation_error_deg", rotation_error_deg),
                            ("camera_center_error_px", center_error_px)):
            if not np.isfinite(value):
                raise CameraError(f"{name} must be finite; received {value!r}")
        a = np.radians(rotation_error_deg)
        Rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0],
                       [0.0, 0.0, 1.0]])
        return Camera(self.focal_length * (1 + scale_error), self.pixel_pitch,
                      self.principal_point + center_error_px, self.image_size,
                      self.rotation @ Rz, self.position, f"{self.name} (as calibrated)")

    def describe(self) -> dict[str, Any]:
        """The parameters, for run metadata."""
        return dict(name=self.name, focal_length_m=self.focal_length,
                    pixel_pitch_m=self.pixel_pitch,
                    principal_point_px=self.principal_point.tolist(),
                    image_size_px=list(self.image_size), rotation=self.rotation.tolist(),
                    position_m=self.position.tolist())


def _world(x: Any) -> Vector:
    x = np.asarray(x, dtype=float)
    return np.array([x[0], x[1], 0.0]) if x.shape == (2,) else x


def look_at(position: Any, target: Any, up: Any = (0.0, 0.0, 1.0)) -> Matrix:
    """R_c of a camera at ``position`` whose optical axis points at ``target`` (world [m]).

    Image v points along −``up`` projected on the image plane (pictures upright).
    """
    z = np.asarray(target, dtype=float) - np.asarray(position, dtype=float)
    if np.linalg.norm(z) == 0:
        raise CameraError("a camera cannot look at its own position; give distinct points")
    z /= np.linalg.norm(z)
    up = np.asarray(up, dtype=float)
    x = np.cross(z, up)  # image u: right
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)  # image v: down
    return np.column_stack([x, y, z])


def top_camera(center: Any, height: float, phi: float = 0.0, focal_length: float = 4e-3,
               pixel_pitch: float = 5e-6, image_size: tuple[int, int] = (1280, 960),
               name: str = "top camera") -> Camera:
    """A camera ``height`` [m] above the point ``center`` (x, y) of the plane, looking down.

    Its image u axis is the plane's (cos φ, sin φ) [rad]; the principal point is the image's
    centre, so ``center`` is seen there. Defaults: a 4 mm lens on a 5 µm 1280x960 sensor
    (a 77° by 62° view).
    """
    c, s = np.cos(phi), np.sin(phi)
    R = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    t = np.array([center[0], center[1], _positive(height, "height above the plane [m]")])
    return Camera.create(focal_length, pixel_pitch, [image_size[0] / 2, image_size[1] / 2],
                         image_size, R, t, name)


def fixed_camera(position: Any, target: Any, focal_length: float = 4e-3,
                 pixel_pitch: float = 5e-6, image_size: tuple[int, int] = (1280, 960),
                 name: str = "fixed camera") -> Camera:
    """A camera at ``position`` looking at ``target`` (world [m]), principal point centred."""
    return Camera.create(focal_length, pixel_pitch, [image_size[0] / 2, image_size[1] / 2],
                         image_size, look_at(position, target), position, name)
