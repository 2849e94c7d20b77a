"""Files on disk: durable atomic writes, untrusted ``.npz`` archives, trajectory files.

Modules: :mod:`~.atomic` (:func:`atomic_write`: a temporary sibling, fsync, rename),
:mod:`~.npz` (:class:`NpzArchive`: an ``.npz`` opened without numpy's guessing),
:mod:`~.trajectory_file` (:func:`read_trajectory_file`: a trajectory file checked before use).
"""

from .atomic import atomic_write
from .npz import NpzArchive
from .trajectory_file import TrajectoryFile, read_trajectory_file

__all__ = ["NpzArchive", "TrajectoryFile", "atomic_write", "read_trajectory_file"]
