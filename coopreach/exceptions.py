"""The exceptions of coopreach: one base class and a few subclasses.

Every error raised on bad input derives from :class:`CoopreachError` and also from the
natural built-in exception (``ValueError``, ``LookupError``, ...), so callers can catch
either. Messages say what was received, what was expected, and how to fix it.
"""

from __future__ import annotations

from typing import Any


class CoopreachError(Exception):
    """Base class of every error raised by coopreach."""


class ModelError(CoopreachError, ValueError):
    """A robot model (URDF file, inertias, joints to lock) is missing or malformed."""


class FrameNotFoundError(CoopreachError, LookupError):
    """A frame, joint or robot name does not exist in the model or registry."""


class DimensionError(CoopreachError, ValueError):
    """An array has the wrong shape or contains non-finite values."""


class GainError(CoopreachError, ValueError):
    """Gains are not positive (semi-)definite or violate a theorem's condition."""


class MirrorMapError(CoopreachError, ValueError):
    """A sign map S does not mirror the right arm onto the left arm."""


class UnreachableTargetError(CoopreachError, ValueError):
    """A target lies outside the workspace of an arm."""


class ScenarioError(CoopreachError, LookupError):
    """A scenario or coupling name is unknown, or registered twice."""


class SimulationDiverged(CoopreachError, RuntimeError):
    """A simulation produced a non-finite or exploding state.

    Attributes
    ----------
    t : float
        Time at which the divergence was detected [s].
    last_state : tuple of ndarray
        ``(q, v)`` of the last finite state, stacked left then right.
    partial : Any
        The :class:`~coopreach.trajectory.Trajectory` computed up to the last finite state.
    """

    def __init__(self, message: str, t: float, last_state: Any, partial: Any = None) -> None:
        super().__init__(message)
        self.t = t
        self.last_state = last_state
        self.partial = partial


class OptionalDependencyError(CoopreachError, ImportError):
    """An optional extra (viewer, plots, sweeps) is not installed."""


class SweepError(CoopreachError, ValueError):
    """A sweep description, results folder or plot request is invalid."""


class SchedulerUnreachable(CoopreachError, ConnectionError):
    """No Dask scheduler answered at the given address."""


__all__ = [
    "CoopreachError",
    "DimensionError",
    "FrameNotFoundError",
    "GainError",
    "MirrorMapError",
    "ModelError",
    "OptionalDependencyError",
    "ScenarioError",
    "SchedulerUnreachable",
    "SimulationDiverged",
    "SweepError",
    "UnreachableTargetError",
]
