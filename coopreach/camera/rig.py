r"""What the cameras measure of a point, and the Jacobian a controller estimates for it.

Three rigs (SPEC §6.3), each giving a feature vector s(x) of a world point x:

==========  ==============================================  ===============  ===
rig         s                                               arms             m
==========  ==============================================  ===============  ===
``top``     p = (u, v) of one camera above the plane        planar (k = 2)   2
``fixed``   (u, v, Z): pixels and the depth Z [m] (RGB-D)   spatial (k = 3)  3
``stereo``  (u₁, v₁, u₂, v₂) of two cameras                 spatial (k = 3)  4
==========  ==============================================  ===============  ===

The controller knows the cameras only as calibrated (:meth:`Camera.with_errors`). Its image
Jacobian Ĵ_s (m, k) is the classic interaction matrix built from the *measured* features and
the believed parameters: normalised coordinates x̂_n = (u − ĉ_u) ρ / f̂, ŷ_n likewise, a
depth estimate Ẑ, and

.. math::

    \hat J_p = \frac{\hat f}{\rho \hat Z}
    \begin{pmatrix} 1 & 0 & -\hat x_n \\ 0 & 1 & -\hat y_n \end{pmatrix} \hat R_c^T

per camera. Ẑ is the known height for ``top``, the measured depth as the controller scales
it for ``fixed`` (whose depth row is ∂Z/∂x = (R̂_c e₃)ᵀ; :attr:`CameraRig.depth_scale`), and
the believed cameras' triangulation of the two pixels for ``stereo``. With exact calibration
Ĵ_s = ∂s/∂x.

Both the hand and the target are measured by the same cameras, so s(x) = s(x_d) holds at
x = x_d whatever the calibration: the final position is unbiased (each s is injective in
front of its cameras).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._checks import Matrix, Vector
from ..exceptions import CameraError
from .pinhole import Camera

RIGS = ("top", "fixed", "stereo")
"""The camera rigs, by the ``camera`` parameter's names."""
FEATURE_DIM = {"top": 2, "fixed": 3, "stereo": 4}
"""m, the length of s, per rig."""
TASK_DIM = {"top": 2, "fixed": 3, "stereo": 3}
"""k, the end points' task dimension each rig serves."""


@dataclass(frozen=True, eq=False)
class CameraRig:
    """The true cameras of a rig and the controller's belief about them.

    Parameters
    ----------
    kind : str
        One of :data:`RIGS`.
    cameras : tuple of Camera
        The true cameras (one, or two for ``stereo``).
    believed : tuple of Camera
        The same cameras as calibrated (same order).
    depth_scale : float
        Ẑ/Z of an RGB-D (``fixed``) rig's depth as the controller takes it, > 0: its scale
        error is in the depth, not the focal length.
    """

    kind: str
    cameras: tuple[Camera, ...]
    believed: tuple[Camera, ...]
    depth_scale: float = 1.0

    @classmethod
    def create(cls, kind: str, cameras: Any, believed: Any = None) -> CameraRig:
        """Check the kind and the number of cameras (``believed`` defaults to exact)."""
        if kind not in RIGS:
            raise CameraError(f"camera rig {kind!r} is unknown; rigs: {', '.join(RIGS)}")
        cams = tuple(cameras)
        need = 2 if kind == "stereo" else 1
        if len(cams) != need:
            raise CameraError(f"a {kind!r} rig has {need} camera(s); received {len(cams)}")
        bel = cams if believed is None else tuple(believed)
        if len(bel) != need:
            raise CameraError(f"a {kind!r} rig has {need} believed camera(s); received "
                              f"{len(bel)}")
        return cls(kind, cams, bel)

    @property
    def m(self) -> int:
        """Length of the feature vector s."""
        return FEATURE_DIM[self.kind]

    @property
    def k(self) -> int:
        """Task dimension of the points it measures."""
        return TASK_DIM[self.kind]

    def with_errors(self, rotation_error_deg: float = 0.0, scale_error: float = 0.0,
                    center_error_px: float = 0.0) -> CameraRig:
        """The rig whose belief has these calibration errors (every camera alike).

        ``scale_error`` e is the focal length's (f̂ = (1 + e) f) for ``top`` and ``stereo``,
        and the depth's for ``fixed`` (an RGB-D camera's depth known approximately:
        Ẑ = (1 + e) Z in the interaction matrix), as SPEC §6.3's "focal length or depth".
        """
        in_depth = self.kind == "fixed"
        believed = tuple(c.with_errors(rotation_error_deg, 0.0 if in_depth else scale_error,
                                       center_error_px) for c in self.cameras)
        if in_depth and not (np.isfinite(scale_error) and scale_error > -1):
            raise CameraError(f"camera_scale_error must be a finite ratio > −1 (Ẑ = (1 + e) Z "
                              f"> 0); received {scale_error!r}")
        return CameraRig(self.kind, self.cameras, believed,
                         1.0 + scale_error if in_depth else 1.0)

    # ---- what the cameras measure -------------------------------------------------------
    def features(self, x: Any) -> Vector:
        """s(x) (m,): the true measurement of the world point x (no noise)."""
        if self.kind == "fixed":
            c = self.cameras[0]
            return np.r_[c.project(x), c.depth(x)]
        return np.concatenate([c.project(x) for c in self.cameras])

    def believed_features(self, x: Any) -> Vector:
        """ŝ(x) (m,): what the believed cameras would measure of x (for predictions)."""
        return CameraRig(self.kind, self.believed, self.believed).features(x) * np.where(
            self.pixel_rows(), 1.0, self.depth_scale)

    def jacobian(self, x: Any) -> Matrix:
        """∂s/∂x at x, shape (m, k): the true image Jacobian."""
        k = self.k
        if self.kind == "fixed":
            c = self.cameras[0]
            return np.vstack([c.jacobian(x, k), c.rotation[:, 2][None, :k]])
        return np.vstack([c.jacobian(x, k) for c in self.cameras])

    def pixel_rows(self) -> Vector:
        """Mask (m,) of the entries of s that are pixels (noise applies to them)."""
        return np.array([True, True, False]) if self.kind == "fixed" else np.ones(self.m, bool)

    def check_visible(self, x: Any, what: str, t: float) -> None:
        """:class:`CameraError` if any camera of the rig cannot see x at time t [s]."""
        for c in self.cameras:
            c.check_visible(x, what, t)

    # ---- what the controller estimates --------------------------------------------------
    def estimated_jacobian(self, s: Vector) -> Matrix:
        """Ĵ_s (m, k) from measured features ``s`` (m,) and the believed cameras."""
        k = self.k
        if self.kind == "top":
            c = self.believed[0]
            return _interaction(c, s[:2], self.cameras[0].position[2])[:, :k]
        if self.kind == "fixed":
            c = self.believed[0]
            return np.vstack([_interaction(c, s[:2], self.depth_scale * s[2]),
                              c.rotation[:, 2][None, :]])
        depths = self.triangulated_depths(s)
        return np.vstack([_interaction(c, s[2 * i: 2 * i + 2], depths[i])
                          for i, c in enumerate(self.believed)])

    def triangulated_depths(self, s: Vector) -> Vector:
        """Ẑ_i of a stereo pair's pixels, by the believed cameras (midpoint of the rays) [m]."""
        origins, dirs = [], []
        for i, c in enumerate(self.believed):
            u, v = s[2 * i: 2 * i + 2]
            ray = c.rotation @ np.array([(u - c.principal_point[0]) / c.scale,
                                         (v - c.principal_point[1]) / c.scale, 1.0])
            origins.append(c.position)
            dirs.append(ray)
        # closest points o_i + λ_i d_i of the two rays: solve for λ
        d0, d1 = dirs
        A = np.array([[d0 @ d0, -d0 @ d1], [d0 @ d1, -d1 @ d1]])
        b = np.array([(origins[1] - origins[0]) @ d0, (origins[1] - origins[0]) @ d1])
        try:
            lam = np.linalg.solve(A, b)
        except np.linalg.LinAlgError:
            raise CameraError("the stereo cameras' rays are parallel: the cameras need a "
                              "baseline across the line of sight") from None
        return lam  # the rays' third component is 1: λ_i is the depth Ẑ_i

    def describe(self) -> dict[str, Any]:
        """The rig, for run metadata."""
        return dict(kind=self.kind, cameras=[c.describe() for c in self.cameras],
                    believed=[c.describe() for c in self.believed],
                    depth_scale=self.depth_scale)


def _interaction(c: Camera, p: Vector, Z: float) -> Matrix:
    """(2, 3) interaction matrix of camera ``c`` at the measured pixel p and depth Z [m]."""
    xn, yn = (p - c.principal_point) / c.scale
    L = (c.scale / Z) * np.array([[1.0, 0.0, -xn], [0.0, 1.0, -yn]])
    return L @ c.rotation.T
