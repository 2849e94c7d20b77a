r"""Where a scenario's cameras stand, and the feature stiffness its controller designs.

* ``top`` (planar scenarios): one camera :data:`TOP_HEIGHT` above the plane, centred over the
  midpoint of the target and the arms' start end points, image axes along the world's.
* ``fixed`` (spatial): an RGB-D camera :data:`FIXED_OFFSET` from the target (in front of the
  robot, above), looking at it.
* ``stereo`` (spatial): two cameras :data:`STEREO_BASELINE` apart across the line of sight,
  at the same place, both looking at the target.

:func:`feature_stiffness` turns the scenario's task stiffness k̄ [N/m] into the feature
stiffness the controller uses, from its *believed* image Jacobian Ĵ at the target's measured
features: K_s = k̄ (Ĵ⁺)ᵀ Ĵ⁺ + ε k̄ σ̂⁻² I (ε = :data:`REGULARISATION`, σ̂ the believed
pixels per metre), so that Ĵᵀ K_s Ĵ = k̄ I (+ ε): with exact calibration the arm feels the
task spring it would have without a camera. For the planar camera K_s = (k̄/ŝ²) I exactly
(ε = 0 there), and the calibrated stiffness is A = k̄ (s/ŝ) R(∓Δφ): symmetric part
k̄ (s/ŝ) cos Δφ I, skew part k̄ (s/ŝ) sin Δφ.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._checks import Matrix, Vector
from ..exceptions import CameraError, OptionError
from .pinhole import fixed_camera, top_camera
from .rig import RIGS, CameraRig

TOP_HEIGHT = 1.5
"""Height of the planar scenarios' camera above the plane [m]: with the default 77° x 62°
view it sees 2.4 m x 1.8 m of the plane, every built-in planar workspace."""
FIXED_OFFSET = (1.6, 0.0, 0.6)
"""Position of the spatial scenarios' camera relative to the target, world axes [m]: in
front of the robot (which faces +x) and above, 1.7 m away."""
STEREO_BASELINE = 0.3
"""Distance between the two stereo cameras [m], across the line of sight."""
REGULARISATION = 1e-3
"""ε of the feature stiffness on the directions Ĵ does not see (a stereo pair's epipolar
one): small against the designed k̄, large enough to keep K_s positive definite."""


def scenario_rig(kind: str, x_d: Any, start_points: tuple[Vector, Vector],
                 planar: bool) -> CameraRig:
    """The exact rig ``kind`` for a scenario with target x_d and start end points [m].

    Raises
    ------
    OptionError
        An unknown kind, ``top`` on spatial arms or ``fixed``/``stereo`` on planar ones.
    CameraError
        The target or an end point is not seen at t = 0.
    """
    if kind not in RIGS:
        raise OptionError(f"camera {kind!r} is unknown; cameras: none, {', '.join(RIGS)}")
    x_d = np.asarray(x_d, dtype=float)
    if planar != (kind == "top"):
        want = "top" if planar else "fixed or stereo"
        raise OptionError(f"camera {kind!r} does not fit {'planar' if planar else 'spatial'} "
                          f"arms; use camera={want}")
    if kind == "top":
        center = np.mean([x_d, *start_points], axis=0)
        rig = CameraRig.create("top", [top_camera(center, TOP_HEIGHT)])
    else:
        pos = x_d + np.asarray(FIXED_OFFSET)
        if kind == "fixed":
            rig = CameraRig.create("fixed", [fixed_camera(pos, x_d)])
        else:
            view = (x_d - pos) / np.linalg.norm(x_d - pos)
            side = np.cross(view, [0.0, 0.0, 1.0])
            side /= np.linalg.norm(side)
            cams = [fixed_camera(pos + s * 0.5 * STEREO_BASELINE * side, x_d,
                                 name=f"stereo camera {i + 1}")
                    for i, s in enumerate((-1.0, 1.0))]
            rig = CameraRig.create("stereo", cams)
    rig.check_visible(x_d, "target", 0.0)
    for side, x in zip(("left", "right"), start_points, strict=True):
        rig.check_visible(x, f"{side} end point", 0.0)
    return rig


def feature_stiffness(rig: CameraRig, k_bar: float, s_d: Vector) -> Matrix:
    """K_s (m, m) the controller designs for task stiffness k̄ [N/m] (module docstring)."""
    J = rig.estimated_jacobian(s_d)
    Jp = np.linalg.pinv(J)
    Ks = k_bar * Jp.T @ Jp
    if rig.m > rig.k:
        sigma = np.linalg.svd(J, compute_uv=False)[0]
        Ks = Ks + REGULARISATION * k_bar / sigma**2 * np.eye(rig.m)
    if not np.all(np.isfinite(Ks)):
        raise CameraError("the believed image Jacobian at the target is singular; move the "
                          "camera so the target is not on its optical centre's plane")
    return 0.5 * (Ks + Ks.T)
