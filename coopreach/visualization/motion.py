"""Trajectories as the viewer needs them: :class:`Motion`, built by :func:`as_motion`."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .. import scenarios
from .._checks import Matrix, Vector
from ..budget import check_frame_count
from ..exceptions import DataFileError, DimensionError, ScenarioError
from ..system.dual_arm import DualArm
from ..trajectory import check_finite, check_sample_times, read_trajectory_file
from ._common import SIDES, ViewerInputError
from .carried import CarriedBody
from .frames import frame_transforms

MAX_PATH_POINTS = 20_000
"""End-point path points drawn per arm: longer paths are strided (a 10-million-sample path
would be a 240 MB message to the browser). Computed paths (no ``x_left``) have this many."""


@dataclass(frozen=True)
class Motion:
    """A trajectory as the viewer needs it.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s], strictly increasing.
    q : ndarray, shape (N, nq)
        Stacked configurations [rad].
    x_left, x_right : ndarray, shape (M, 3)
        End points, world frame [m] (planar ones get the end point's z from the model);
        M = N, or at most :data:`MAX_PATH_POINTS` when computed from q.
    x_d : ndarray, shape (3,) or None
        Target, world frame [m]; ``None`` when the trajectory has none (NaN).
    carried : CarriedBody or None
        The object both hands hold, for a carrying run
        (:func:`~coopreach.visualization.carried_run`); ``None`` otherwise.
    """

    t: Vector
    q: Matrix
    x_left: Matrix
    x_right: Matrix
    x_d: Vector | None
    carried: CarriedBody | None = None

    def sample(self, model: pin.Model, t: float) -> Vector:
        """q(t) interpolated on the configuration manifold (``pin.interpolate``)."""
        i = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 1))
        if i == len(self.t) - 1 or self.t[i + 1] <= self.t[i]:
            return self.q[i].copy()
        alpha = float(np.clip((t - self.t[i]) / (self.t[i + 1] - self.t[i]), 0.0, 1.0))
        return pin.interpolate(model, self.q[i], self.q[i + 1], alpha)

    def frame_count(self, fps: float, speed: float, max_frames: int | None = None) -> int:
        """Frames :meth:`frames` yields at ``fps`` and ``speed``, or refuse above the budget.

        Raises
        ------
        BudgetExceeded
            Above ``max_frames`` (``None``: ``COOPREACH_MAX_FRAMES``, else
            :data:`coopreach.budget.DEFAULT_MAX_FRAMES`).
        """
        return check_frame_count(float(self.t[-1] - self.t[0]), fps, speed, max_frames)

    def frames(self, model: pin.Model, fps: float, speed: float, max_frames: int | None = None
               ) -> Iterator[tuple[float, Vector]]:
        """(playback time [s], q) at ``fps`` frames per second of playback, ``speed`` × real.

        At most ``max_frames`` (see :meth:`frame_count`, checked before the first frame).
        """
        count = self.frame_count(fps, speed, max_frames)
        for i in range(count):
            yield i / fps, self.sample(model, float(self.t[0]) + speed * i / fps)


def resolve_system(name: str) -> DualArm:
    """Return the system of the registered scenario ``name`` (``scenarios.get``)."""
    return scenarios.get(name).system


def as_motion(system: DualArm | None, trajectory: Any) -> tuple[DualArm, Motion]:
    """Return the system and the :class:`Motion` of a trajectory or a ``.npz`` path.

    A trajectory object has ``t`` (N,), ``q`` (N, nq) (or ``q_left``/``q_right``), and
    optionally ``x_left``, ``x_right`` (N, k), ``x_d`` (k,) and ``carried`` (a
    :class:`~coopreach.visualization.carried.CarriedBody`, as
    :func:`~coopreach.visualization.carried_run` gives). A ``.npz`` file holds ``t``,
    ``q_left``, ``q_right``, ``x_left``, ``x_right``, ``x_d`` and ``scenario``; when
    ``system`` is ``None`` the scenario's system is used (:func:`resolve_system`).

    The file is checked first (:func:`~coopreach.trajectory.read_trajectory_file`: keys,
    dtypes, shapes, sizes, finite values, increasing t); then, file or object, q must be
    (N, nq) of ``system``, finite, with strictly increasing t, and x (N, k).

    Raises
    ------
    DataFileError
        For a file that is unreadable or inconsistent.
    DimensionError
        For arrays that do not fit ``system``, or an object's non-finite values.
    BudgetExceeded
        For a file above the sample or byte budget.
    """
    if isinstance(trajectory, (str, os.PathLike)):
        found = read_trajectory_file(trajectory, required=("t",))
        error: type[Exception] = DataFileError
        label = f"trajectory file {os.fspath(trajectory)!r}"
        if "q" not in found.arrays and not {"q_left", "q_right"} <= set(found.arrays):
            raise DataFileError(f"{label} holds no configurations: it needs 'q' (N, nq) or "
                                f"'q_left' and 'q_right'; it holds {sorted(found.arrays)}")
        if system is None:
            if not found.scenario:
                raise ScenarioError(f"{os.fspath(trajectory)!r} names no scenario; pass system=")
            system = resolve_system(found.scenario)
        get = found.arrays.get
    else:
        if system is None:
            raise ViewerInputError(
                f"cannot tell which arms produced {type(trajectory).__name__!r}: only a "
                "trajectory .npz file names its scenario; pass the system explicitly")
        error, label = DimensionError, "trajectory"
        def get(key: str, default: Any = None) -> Any:  # noqa: E306
            return getattr(trajectory, key, default)
    t = np.asarray(get("t"), dtype=float)
    q = get("q")
    if q is None or np.size(q) == 0:
        q_left, q_right = np.asarray(get("q_left")), np.asarray(get("q_right"))
        if q_left.shape != (len(t), system.left.nq) or q_right.shape != (len(t),
                                                                          system.right.nq):
            raise DimensionError(
                f"{label} has q_left of shape {q_left.shape} and q_right of shape "
                f"{q_right.shape}; expected ({len(t)}, {system.left.nq}) and ({len(t)}, "
                f"{system.right.nq}) = (N, nq of each arm of {system.model.name!r})")
        q = np.empty((len(t), system.nq))
        q[:, system.q_slices[0]], q[:, system.q_slices[1]] = q_left, q_right
    q = np.asarray(q, dtype=float)
    if t.ndim != 1 or len(t) == 0 or q.shape != (len(t), system.nq):
        raise DimensionError(
            f"trajectory has t of shape {t.shape} and q of shape {q.shape}; expected (N,) and "
            f"(N, {system.nq}) = (N, nq_left + nq_right of {system.model.name!r})"
        )
    check_sample_times(t, label, error)
    check_finite(q, "q", label, error)
    ends = [frame_transforms(system, q[0])[f"{side}/ee"][:3, 3] for side in SIDES]
    x = []
    computed: list[dict[str, Matrix]] = []
    for side, end in zip(SIDES, ends, strict=True):
        xs = get(f"x_{side}")
        if xs is None:  # computed, at most MAX_PATH_POINTS of them
            computed = computed or [frame_transforms(system, q[i]) for i in path_indices(len(t))]
            xs = np.array([frames[f"{side}/ee"][:3, 3] for frames in computed])
        else:
            xs = np.asarray(xs, dtype=float)
            if xs.ndim != 2 or xs.shape[0] != len(t) or xs.shape[1] not in (system.task_dim, 3):
                raise DimensionError(
                    f"{label} has x_{side} of shape {xs.shape}; expected ({len(t)}, "
                    f"{system.task_dim}) = (N, task dimension of {system.model.name!r})")
        check_finite(xs, f"x_{side}", label, error)
        x.append(_pad_z(xs, end[2]))
    x_d = get("x_d")
    x_d = None if x_d is None or not np.all(np.isfinite(x_d)) else _pad_z(
        np.asarray(x_d, dtype=float), 0.5 * (ends[0][2] + ends[1][2]))
    carried = get("carried")
    if carried is not None and not isinstance(carried, CarriedBody):
        raise ViewerInputError(f"{label} has 'carried' of type {type(carried).__name__}; "
                               "expected a CarriedBody (coopreach.visualization.carried_run)")
    return system, Motion(t, q, x[0], x[1], x_d, carried)


def path_indices(n: int) -> Any:
    """At most :data:`MAX_PATH_POINTS` evenly spread sample indices of ``n``, ends included."""
    if n <= MAX_PATH_POINTS:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, MAX_PATH_POINTS).round().astype(np.intp))


def _pad_z(x: Any, z: float) -> Any:
    """Planar points (…, 2) get the given z [m]; spatial ones pass through."""
    if x.shape[-1] == 3:
        return x
    return np.concatenate([x, np.full(x.shape[:-1] + (1,), z)], axis=-1)

