"""The object both hands hold, in the scene: its shape, and its placement over a run.

A carrying run (:mod:`coopreach.carry`) has a third body. :func:`carried_run` turns the
closed chain and its :class:`~coopreach.carry.trajectory.CarryTrajectory` into what the viewer
draws: the arms' configurations (the first ``nq_arms`` columns of the chain's q) and a
:class:`CarriedBody`, the object's shape, size and world placement at every sample. Every
way of showing a scene (:func:`~coopreach.visualization.export_html`,
:class:`~coopreach.visualization.Viewer`) draws it at the meshcat path ``object``:

- a bar (``CarriedObject.shape == "bar"``) as a cylinder along the object's y axis, of length
  ``size[1]`` and radius ``size[0] / 2``;
- a box as a box of edges ``size`` (x, y, z).

This module reads the chain and the object by their attributes only (duck typing); it
imports nothing from :mod:`coopreach.carry`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .._checks import Matrix, Vector
from ..exceptions import DimensionError
from ._common import ViewerInputError

OBJECT_PATH = "object"
"""The meshcat path of the carried object (under ``/meshcat``)."""
OBJECT_COLOR = 0x8C564B
"""Brown: apart from the grey links, the blue and orange paths and the red target."""
SHAPES = ("bar", "box")
"""The shapes drawn (those of :class:`~coopreach.carry.object.CarriedObject`)."""


@dataclass(frozen=True, eq=False)
class CarriedBody:
    """The held object as the viewer draws it.

    Attributes
    ----------
    name : str
        The object's name.
    shape : str
        ``"bar"`` or ``"box"``.
    size : ndarray, shape (3,)
        Box edges (x, y, z) or, for a bar, (2 r, length, 2 r) [m].
    t : ndarray, shape (N,)
        Sample times [s].
    placements : ndarray, shape (N, 4, 4)
        The object frame's world transform at each sample (translation in metres).
    """

    name: str
    shape: str
    size: Vector
    t: Vector
    placements: Matrix

    def at(self, t: float) -> Matrix:
        """The placement at time ``t`` [s]: on SE(3) between the samples, clamped at the ends."""
        i = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 1))
        if i == len(self.t) - 1 or self.t[i + 1] <= self.t[i]:
            return self.placements[i].copy()
        alpha = float(np.clip((t - self.t[i]) / (self.t[i + 1] - self.t[i]), 0.0, 1.0))
        M0, M1 = pin.SE3(self.placements[i]), pin.SE3(self.placements[i + 1])
        return (M0 * pin.exp6(alpha * pin.log6(M0.actInv(M1)))).homogeneous.copy()

    @property
    def centres(self) -> Matrix:
        """The object's centre at every sample (N, 3), world frame [m]."""
        return self.placements[:, :3, 3].copy()

    def geometry(self, mg: Any) -> Any:
        """The meshcat geometry in the object's frame (``mg`` is ``meshcat.geometry``).

        three.js cylinders lie along y, as the bar does: no extra rotation is needed.
        """
        if self.shape == "bar":
            return mg.Cylinder(float(self.size[1]), 0.5 * float(self.size[0]))
        return mg.Box([float(s) for s in self.size])


def carried_body(obj: Any, t: Any, placements: Any) -> CarriedBody:
    """Check and build a :class:`CarriedBody` from an object with ``name``, ``shape``, ``size``.

    Raises
    ------
    ViewerInputError
        An unknown shape.
    DimensionError
        ``size`` not 3 finite numbers > 0, ``t`` not (N,) with N ≥ 1, or ``placements`` not
        (N, 4, 4) finite.
    """
    shape = str(getattr(obj, "shape", ""))
    if shape not in SHAPES:
        raise ViewerInputError(f"cannot draw an object of shape {shape!r}; shapes: "
                               f"{list(SHAPES)}")
    size = np.asarray(getattr(obj, "size", None), dtype=float)
    if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0.0):
        raise DimensionError(f"object {getattr(obj, 'name', '?')!r} has size {size.tolist()}; "
                             "expected 3 finite edges > 0 m (box x, y, z or bar 2r, length, "
                             "2r)")
    t = np.asarray(t, dtype=float)
    M = np.asarray(placements, dtype=float)
    if t.ndim != 1 or len(t) == 0 or M.shape != (len(t), 4, 4):
        raise DimensionError(f"object placements of shape {M.shape} for times of shape "
                             f"{t.shape}; expected (N, 4, 4) and (N,), N ≥ 1")
    if not np.all(np.isfinite(M)):
        raise DimensionError("object placements must be finite")
    return CarriedBody(str(getattr(obj, "name", "object")), shape, size, t, M)


@dataclass(frozen=True, eq=False)
class CarriedRun:
    """A carrying run as :func:`~coopreach.visualization.as_motion` reads it.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    q : ndarray, shape (N, nq_arms)
        The arms' stacked configurations (the chain's q without the object's coordinates).
    x_d : ndarray, shape (3,)
        The object's target, world frame [m].
    carried : CarriedBody
        The object and its placements.
    """

    t: Vector
    q: Matrix
    x_d: Vector
    carried: CarriedBody


def carried_run(chain: Any, trajectory: Any) -> CarriedRun:
    """The viewer's view of a carrying run: arms' q, target, object placements.

    Parameters
    ----------
    chain : ClosedChain
        The chain that was simulated (its ``nq_arms``, ``object`` and ``object_placement``).
    trajectory : CarryTrajectory
        Its run (``t``, chain ``q`` (N, nq), ``x_d``).

    Raises
    ------
    DimensionError
        ``trajectory.q`` is not (N, nq) of the chain.
    """
    t = np.asarray(trajectory.t, dtype=float)
    q = np.asarray(trajectory.q, dtype=float)
    if q.ndim != 2 or q.shape != (len(t), int(chain.nq)):
        raise DimensionError(f"carrying trajectory has q of shape {q.shape}; expected "
                             f"({len(t)}, {int(chain.nq)}) = (N, nq of the chain: arms + "
                             "object)")
    placements = np.array([chain.object_placement(qi).homogeneous for qi in q])
    body = carried_body(chain.object, t, placements)
    return CarriedRun(t, q[:, : int(chain.nq_arms)].copy(),
                      np.asarray(trajectory.x_d, dtype=float).copy(), body)
