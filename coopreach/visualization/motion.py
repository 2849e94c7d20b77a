"""Trajectories as the viewer needs them: :class:`Motion`, built by :func:`as_motion`."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .. import scenarios
from .._checks import Matrix, Vector
from ..dual_arm import DualArm
from ..exceptions import DimensionError, ScenarioError
from ._common import SIDES, ViewerInputError
from .frames import frame_transforms


@dataclass(frozen=True)
class Motion:
    """A trajectory as the viewer needs it.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s], non-decreasing.
    q : ndarray, shape (N, nq)
        Stacked configurations [rad].
    x_left, x_right : ndarray, shape (N, 3)
        End points, world frame [m] (planar ones get the end point's z from the model).
    x_d : ndarray, shape (3,) or None
        Target, world frame [m]; ``None`` when the trajectory has none (NaN).
    """

    t: Vector
    q: Matrix
    x_left: Matrix
    x_right: Matrix
    x_d: Vector | None

    def sample(self, model: pin.Model, t: float) -> Vector:
        """q(t) interpolated on the configuration manifold (``pin.interpolate``)."""
        i = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 1))
        if i == len(self.t) - 1 or self.t[i + 1] <= self.t[i]:
            return self.q[i].copy()
        alpha = float(np.clip((t - self.t[i]) / (self.t[i + 1] - self.t[i]), 0.0, 1.0))
        return pin.interpolate(model, self.q[i], self.q[i + 1], alpha)

    def frames(self, model: pin.Model, fps: float, speed: float) -> Iterator[tuple[float, Vector]]:
        """(playback time [s], q) at ``fps`` frames per second of playback, ``speed`` × real."""
        duration = float(self.t[-1] - self.t[0]) / speed
        for i in range(int(np.floor(duration * fps + 1e-9)) + 1):
            yield i / fps, self.sample(model, float(self.t[0]) + speed * i / fps)


def resolve_system(name: str) -> DualArm:
    """Return the system of the registered scenario ``name`` (``scenarios.get``)."""
    return scenarios.get(name).system


def as_motion(system: DualArm | None, trajectory: Any) -> tuple[DualArm, Motion]:
    """Return the system and the :class:`Motion` of a trajectory or a ``.npz`` path.

    A trajectory object has ``t`` (N,), ``q`` (N, nq) (or ``q_left``/``q_right``), and
    optionally ``x_left``, ``x_right`` (N, k) and ``x_d`` (k,). A ``.npz`` file holds ``t``,
    ``q_left``, ``q_right``, ``x_left``, ``x_right``, ``x_d`` and ``scenario``; when
    ``system`` is ``None`` the scenario's system is used (:func:`resolve_system`).
    """
    if isinstance(trajectory, (str, os.PathLike)):
        with np.load(Path(trajectory), allow_pickle=False) as npz:
            fields = {k: npz[k] for k in npz.files}
        if system is None:
            if "scenario" not in fields or not str(fields["scenario"]):
                raise ScenarioError(f"{os.fspath(trajectory)!r} names no scenario; pass system=")
            system = resolve_system(str(fields["scenario"]))
        get = fields.get
    else:
        if system is None:
            raise ViewerInputError(
                f"cannot tell which arms produced {type(trajectory).__name__!r}: only a "
                "trajectory .npz file names its scenario; pass the system explicitly")
        def get(key: str, default: Any = None) -> Any:  # noqa: E306
            return getattr(trajectory, key, default)
    t = np.asarray(get("t"), dtype=float)
    q = get("q")
    if q is None or np.size(q) == 0:
        q_left, q_right = np.asarray(get("q_left")), np.asarray(get("q_right"))
        q = np.empty((len(t), system.nq))
        q[:, system.q_slices[0]], q[:, system.q_slices[1]] = q_left, q_right
    q = np.asarray(q, dtype=float)
    if t.ndim != 1 or len(t) == 0 or q.shape != (len(t), system.nq):
        raise DimensionError(
            f"trajectory has t of shape {t.shape} and q of shape {q.shape}; expected (N,) and "
            f"(N, {system.nq}) = (N, nq_left + nq_right of {system.model.name!r})"
        )
    ends = [frame_transforms(system, q[0])[f"{side}/ee"][:3, 3] for side in SIDES]
    x = []
    for side, end in zip(SIDES, ends, strict=True):
        xs = get(f"x_{side}")
        xs = np.asarray(xs, dtype=float) if xs is not None else np.empty((len(t), 0))
        if xs.shape != (len(t), system.task_dim):
            xs = np.array([frame_transforms(system, qi)[f"{side}/ee"][:3, 3] for qi in q])
        x.append(_pad_z(xs, end[2]))
    x_d = get("x_d")
    x_d = None if x_d is None or not np.all(np.isfinite(x_d)) else _pad_z(
        np.asarray(x_d, dtype=float), 0.5 * (ends[0][2] + ends[1][2]))
    return system, Motion(t, q, x[0], x[1], x_d)


def _pad_z(x: Any, z: float) -> Any:
    """Planar points (…, 2) get the given z [m]; spatial ones pass through."""
    if x.shape[-1] == 3:
        return x
    return np.concatenate([x, np.full(x.shape[:-1] + (1,), z)], axis=-1)

