"""A team's run on disk: ``trajectory.npz``, ``summary.json`` and the team's plot.

``trajectory.npz`` holds the stacked arrays and each arm's (``q_arm0`` … ``q_arm{N−1}``, the
same for v, x and tau, shape (samples, n_i)), and the pair's names (``q_left``, …) for N = 2;
``summary.json`` the disagreement, each arm's reach error and the storage audit
(:meth:`TeamTrajectory.summary`); ``team.png`` the disagreement and each arm's error over
time (:func:`plot_team`, when matplotlib is installed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import OptionalDependencyError
from ..files import strict_json
from ..files.atomic import (
    atomic_write,
    replace_folder,
)
from ..results.run_folder import check_run_folder
from .trajectory import TeamTrajectory

PLOT_NAME = "team.png"
"""The plot of a team's run."""
ARM_PALETTE = (0x1F77B4, 0xFF7F0E, 0x2CA02C, 0xD62728, 0x9467BD, 0x8C564B, 0xE377C2,
               0x7F7F7F, 0xBCBD22, 0x17BECF, 0x000080, 0xFFD700)
"""Arm i's colour (0xRRGGBB) in the team's plot and in the viewer: matplotlib's C0 … C9
(tableau), then navy and gold, so that the 12 arms of the largest ring are 12 colours."""


def arm_color(i: int) -> str:
    """``"#RRGGBB"`` of arm i (:data:`ARM_PALETTE`, cycled past its length)."""
    return f"#{ARM_PALETTE[i % len(ARM_PALETTE)]:06x}"


def plot_team(traj: TeamTrajectory) -> Any:
    """Disagreement max_edges ‖q_i − S_ij q_j‖ [rad] and each arm's error over time.

    The error is the reach error ‖x_i − x_d‖ [m] for arms with a task target, else ‖q_i‖
    [rad] (the distance from the common rest of a team without targets). Both panels are
    logarithmic.

    Raises
    ------
    OptionalDependencyError
        Without matplotlib.
    """
    from ..plotting.figures import new_figure

    fig, axes = new_figure(2, 1, width=9.0, height=6.5, sharex=True)
    top, bottom = axes[0, 0], axes[1, 0]
    floor = 1e-16
    top.semilogy(traj.t, np.maximum(traj.disagreement(), floor), color="k")
    top.set_ylabel("disagreement [rad]")
    top.set_title(f"{traj.info.get('scenario', 'team')}: {traj.n_arms} arms, "
                  f"{traj.info.get('graph', '')} graph, coupling {traj.info.get('coupling', '')}")
    reach = traj.reach_errors()
    has_target = not np.all(np.isnan(reach))
    for i in range(traj.n_arms):
        err = reach[:, i] if has_target else np.linalg.norm(traj.q_arm(i), axis=1)
        bottom.semilogy(traj.t, np.maximum(err, floor), label=f"arm {i}",
                        color=arm_color(i))
    bottom.set_ylabel("reach error [m]" if has_target else "‖q_i‖ [rad]")
    bottom.set_xlabel("t [s]")
    bottom.legend(loc="upper right", fontsize="small", ncol=min(traj.n_arms, 6))
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.3)
    return fig


def write_team_run(directory: str | Path, traj: TeamTrajectory, plots: bool = True) -> Path:
    """Write ``trajectory.npz``, ``summary.json`` (and ``team.png``) into ``directory``.

    As a pair's run folder (:func:`coopreach.results.run_folder.write_run`), the folder
    appears complete or not at all: built in a hidden sibling, renamed into place; an
    existing run folder is replaced whole.

    Raises
    ------
    CoopreachError
        ``directory`` is a link, a file, or a folder with files coopreach did not write
        (:func:`coopreach.results.run_folder.check_run_folder`).
    """
    directory = Path(directory)
    check_run_folder(directory)
    return replace_folder(directory, lambda tmp: _write_files(tmp, traj, plots))


def _write_files(folder: Path, traj: TeamTrajectory, plots: bool) -> None:
    arrays = traj.arrays()
    info = strict_json.dumps(traj.info, sort_keys=False)
    atomic_write(folder / "trajectory.npz",
                 lambda fh: np.savez(fh, info_json=np.array(info), **arrays))
    summary = {"scenario": traj.info.get("scenario"), "graph": traj.info.get("graph"),
               "coupling": traj.info.get("coupling"), "method": traj.info.get("method"),
               "backend": traj.info.get("backend"), "settings": traj.info.get("settings", {}),
               **traj.summary()}
    for key in ("dynamics", "compiled_note"):  # the engine's dynamics, or why not compiled
        if key in traj.info:
            summary[key] = traj.info[key]
    text = strict_json.dumps(summary, indent=2, sort_keys=False)
    atomic_write(folder / "summary.json", lambda fh: fh.write(text), mode="w")
    if plots:
        try:
            from ..plotting.figures import save_figure

            save_figure(plot_team(traj), folder / PLOT_NAME)
        except OptionalDependencyError:
            pass
