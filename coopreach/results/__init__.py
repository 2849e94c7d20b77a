"""A run's results on disk: ``trajectory.npz``, ``summary.json`` and plots, written atomically.

Modules: :mod:`~.run_folder` (:func:`write_run`, :func:`write_json`, the run's metrics).
"""

from .run_folder import (
    RUN_FILES,
    check_run_folder,
    check_writable,
    json_ready,
    run_folder_name,
    run_metrics,
    save_plots,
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
