"""What every viewer module shares: the meshcat import guard, the scene's parts, its error.

meshcat is imported only inside :func:`_meshcat`, called by the functions that draw;
importing :mod:`coopreach.visualization` never imports it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import CoopreachError, OptionalDependencyError

VIZ_INSTALL = 'pip install "coopreach[viz]"'
SIDES = ("left", "right")
PARTS = ("robot", "target", "paths", "frames", "object", "camera")
"""What a scene can show: arm geometry, target sphere, end-point paths, base/end triads, the
object both hands hold (a carrying run only, :mod:`coopreach.visualization.carried`) and the
scenario's cameras (a run with a camera only, :mod:`coopreach.visualization.frustums`)."""
WITHOUT_FRAMES = tuple(p for p in PARTS if p != "frames")
"""Every part but the base and end-point triads: what ``coopreach view`` shows unless given
``--frames`` (the triads clutter a robot's picture)."""
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
"""Rotation about x by +90°: three.js cylinders lie along y, URDF cylinders along z."""


class ViewerInputError(CoopreachError, ValueError):
    """A viewer argument is invalid: an unknown part to show, or a missing system.

    (Kept here rather than in :mod:`coopreach.exceptions` while the viewer is the only user.)
    """


def _meshcat() -> Any:
    """Import meshcat and the submodules used here, or raise OptionalDependencyError."""
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    except ImportError as exc:
        raise OptionalDependencyError(
            f"the coopreach viewer needs meshcat, which could not be imported ({exc}); "
            f"install it with: {VIZ_INSTALL}"
        ) from None
    return meshcat
