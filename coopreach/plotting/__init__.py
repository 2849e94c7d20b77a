"""Optional matplotlib figures of a trajectory, a comparison, or a camera's image.

Modules: :mod:`~.figures` (``plot_*`` of one trajectory or of a with/without-coupling
comparison, and :func:`save_figures`), :mod:`~.image_panel` (the camera's image of a run).
Importing this package does not import matplotlib; each ``plot_*`` does.
"""

from .figures import (
    ARM_COLORS,
    ARM_WIDTHS,
    DPI,
    FIGURE_NAMES,
    LINE_STYLES,
    PLOT_INSTALL,
    REACH_ERROR_FLOOR_M,
    SIDES,
    SPEED_TAIL,
    STORAGE_COLORS,
    STORAGE_LOG_DECADES,
    STORAGE_NAMES,
    STORAGE_WIDTHS,
    SYNC_COLOR,
    TARGET_COLOR,
    Trajs,
    atomic_savefig,
    new_figure,
    plot_joints,
    plot_paths,
    plot_reach_errors,
    plot_speed,
    plot_storage,
    plot_sync_errors,
    save_figure,
    save_figures,
)

__all__ = [
    "ARM_COLORS",
    "ARM_WIDTHS",
    "DPI",
    "FIGURE_NAMES",
    "LINE_STYLES",
    "PLOT_INSTALL",
    "REACH_ERROR_FLOOR_M",
    "SIDES",
    "SPEED_TAIL",
    "STORAGE_COLORS",
    "STORAGE_LOG_DECADES",
    "STORAGE_NAMES",
    "STORAGE_WIDTHS",
    "SYNC_COLOR",
    "TARGET_COLOR",
    "Trajs",
    "atomic_savefig",
    "new_figure",
    "plot_joints",
    "plot_paths",
    "plot_reach_errors",
    "plot_speed",
    "plot_storage",
    "plot_sync_errors",
    "save_figure",
    "save_figures",
]
