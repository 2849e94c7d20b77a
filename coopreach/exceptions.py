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


class GraspError(ModelError):
    """An object held by both hands is inconsistent (:mod:`coopreach.carry`).

    No mass, an inertia that is not positive semi-definite, or grasp points the hands cannot
    meet at the start.
    """


class UnknownNameError(CoopreachError, LookupError):
    """A name (robot, scenario, coupling kind, term kind, parameter) is not in its registry.

    The message lists the names that are known.
    """


class FrameNotFoundError(UnknownNameError):
    """A frame or joint name does not exist in the model."""


class DimensionError(CoopreachError, ValueError):
    """An array has the wrong shape or contains non-finite values."""


class DataFileError(CoopreachError, ValueError):
    """A data file (a trajectory ``.npz``) is unreadable or holds the wrong arrays.

    Missing, empty, truncated or corrupted; or its arrays have the wrong keys, dtypes or
    shapes, or non-finite values, or times that do not increase.
    """


class GainError(CoopreachError, ValueError):
    """Gains are not positive (semi-)definite or violate a theorem's condition."""


class MirrorMapError(CoopreachError, ValueError):
    """A sign map S does not mirror the right arm onto the left arm."""


class UnreachableTargetError(CoopreachError, ValueError):
    """A target lies outside the workspace of an arm."""


class ScenarioError(UnknownNameError):
    """A scenario or coupling name is unknown, or registered twice."""


class OptionError(CoopreachError, ValueError):
    """An option has a value outside its known set (integration method, backend, ...)."""


class CameraError(CoopreachError, ValueError):
    """A camera's parameters are invalid, or a point it must see is behind it or off its image."""


class WrongTypeError(CoopreachError, TypeError):
    """An argument of the public API has the wrong type.

    ``None`` or a str where a ClosedLoop, a number or a path belongs; the message names what
    was received and what is expected.
    """


class UsageError(CoopreachError, ValueError):
    """Bad command-line input: the command exits with status 2 and one line."""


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


class BudgetExceeded(CoopreachError, RuntimeError):
    """A run or an input is larger than its budget (samples, memory, wall time, evaluations).

    The message says which budget, its value, and how to raise it.

    Attributes
    ----------
    partial : Any
        What was finished before the budget ran out (a Trajectory for a run), or ``None``.
    """

    def __init__(self, message: str, partial: Any = None) -> None:
        super().__init__(message)
        self.partial = partial


class OptionalDependencyError(CoopreachError, ImportError):
    """An optional extra (viewer, plots, sweeps) is not installed."""


class SweepError(CoopreachError, ValueError):
    """A sweep description, results folder or plot request is invalid."""


class SchedulerUnreachable(CoopreachError, ConnectionError):
    """No Dask scheduler answered at the given address."""


class PeerTimeout(CoopreachError, TimeoutError):
    """The other end of a link (a ROS 2 node) did not answer within the time allowed."""


__all__ = [
    "BudgetExceeded",
    "CameraError",
    "CoopreachError",
    "DataFileError",
    "DimensionError",
    "FrameNotFoundError",
    "GainError",
    "MirrorMapError",
    "ModelError",
    "OptionError",
    "OptionalDependencyError",
    "PeerTimeout",
    "ScenarioError",
    "SchedulerUnreachable",
    "SimulationDiverged",
    "SweepError",
    "UnknownNameError",
    "UnreachableTargetError",
    "UsageError",
    "WrongTypeError",
]
