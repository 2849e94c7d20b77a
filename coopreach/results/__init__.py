"""A run's results on disk: ``trajectory.npz``, ``summary.json`` and plots, written atomically.

Modules: :mod:`~.run_folder` (:func:`write_run`, :func:`write_json`, the run's metrics).
"""

from ..files.atomic import (  # noqa: F401  (the old module's names)
    fsync_dir,
    make_folders,
    remove_folders,
    remove_stale_temps,
    temp_sibling,
)
from .run_folder import (  # noqa: F401  (the old module's names)
    RUN_FILES,
    Trajectory,
    atomic_write,
    check_run_folder,
    check_writable,
    json_ready,
    natural_motion_metrics,
    natural_motion_notes,
    run_folder_name,
    run_metrics,
    save_plots,
    trajectory_natural_motion,
    write_json,
    write_run,
)

__all__ = [
    "RUN_FILES",
    "check_run_folder",
    "check_writable",
    "json_ready",
    "run_folder_name",
    "run_metrics",
    "save_plots",
    "write_json",
    "write_run",
]
