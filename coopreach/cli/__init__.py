"""The ``coopreach`` command line: ``list``, ``run``, ``reproduce``, ``view``, ``sweep``, ``ros``.

Modules: :mod:`~.commands` (the parser and every command but the sweeps), :mod:`~.sweep`
(``coopreach sweep`` and ``coopreach sweep-plot``), :mod:`~.ros` (``coopreach ros plant`` and
``coopreach ros controller``), :mod:`~.argtypes` (argparse types with
one-line messages).
"""

from .argtypes import (  # noqa: F401  (the old module's names)
    positive_factor,
    positive_float,
    positive_int,
)
from .commands import (  # noqa: F401  (the old module's names)
    COMMANDS,
    SAMPLED_AUDIT,
    VIEW_FPS,
    Terminated,
    add_sweep_commands,
    build_parser,
    carry_names,
    cmd_list,
    cmd_reproduce,
    cmd_ros,
    cmd_run,
    cmd_run_carry,
    cmd_view,
    cmd_view_carry,
    main,
)

__all__ = [
    "COMMANDS",
    "SAMPLED_AUDIT",
    "VIEW_FPS",
    "Terminated",
    "build_parser",
    "carry_names",
    "cmd_list",
    "cmd_reproduce",
    "cmd_ros",
    "cmd_run",
    "cmd_run_carry",
    "cmd_view",
    "cmd_view_carry",
    "main",
]
