"""What a carrying run writes: ``summary.json``, ``trajectory.npz`` and three plots.

The plots (matplotlib, an optional extra) are the object's path against its target, the
internal force against its command, and the hands' forces on the object.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import OptionalDependencyError
from ..files.atomic import atomic_write
from ..results.run_folder import write_json
from .trajectory import CarryTrajectory

PLOTS = ("object_path.png", "internal_force.png", "constraint_forces.png")
"""The plot files of a run folder."""


def summary(traj: CarryTrajectory, scenario: str = "") -> dict[str, Any]:
    """The summary.json payload: the metrics (units in the keys) and the run's settings."""
    return dict(scenario=scenario, **traj.metrics(), x_d_m=traj.x_d.tolist(),
                start=str(traj.info.get("start", "grasped at rest")))


def write_carry_run(folder: Path, traj: CarryTrajectory, scenario: str = "",
                    plots: bool = True) -> list[Path]:
    """Write the run folder; returns the files written."""
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "summary.json", summary(traj, scenario))
    arrays = dict(t=traj.t, q=traj.q, v=traj.v, hand_forces=traj.hand_forces,
                  x_object=traj.x_object, x_d=traj.x_d, storage=traj.storage,
                  dissipated=traj.dissipated, drift_m=traj.drift_m, drift_rad=traj.drift_rad,
                  constraint_power=traj.constraint_power, squeeze=traj.squeeze)
    atomic_write(folder / "trajectory.npz", lambda fh: np.savez(fh, **arrays))
    written = [folder / "summary.json", folder / "trajectory.npz"]
    if plots:
        for name, fig in zip(PLOTS, figures(traj), strict=True):
            atomic_write(folder / name, lambda fh, f=fig: f.savefig(fh, format="png", dpi=110))
            written.append(folder / name)
    return written


def figures(traj: CarryTrajectory) -> list[Any]:
    """(object path, internal force, constraint forces) as matplotlib Figures."""
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise OptionalDependencyError(
            f"carrying plots need matplotlib, which could not be imported ({exc}); install "
            'it with: pip install "coopreach[plot]"') from None
    t = traj.t
    path = Figure(figsize=(9, 4), layout="constrained")
    ax = path.subplots(1, 2)
    for i, axis in enumerate("xyz"):
        ax[0].plot(t, traj.x_object[:, i], label=f"{axis}")
        ax[0].axhline(traj.x_d[i], ls=":", color=f"C{i}")
    ax[0].set(xlabel="t [s]", ylabel="object centre [m]", title="object position (dotted: target)")
    ax[0].legend()
    ax[1].semilogy(t, np.maximum(traj.object_error(), 1e-16))
    ax[1].set(xlabel="t [s]", ylabel="‖x_object − x_d‖ [m]", title="object error")
    squeeze = Figure(figsize=(9, 4), layout="constrained")
    ax = squeeze.subplots(1, 2)
    ax[0].plot(t, traj.squeeze, label="measured")
    ax[0].axhline(traj.squeeze_command, ls=":", color="k", label="command")
    ax[0].set(xlabel="t [s]", ylabel="internal force [N]", title="squeeze along the hands' line")
    ax[0].legend()
    ax[1].semilogy(t, np.maximum(traj.drift_m, 1e-16))
    ax[1].set(xlabel="t [s]", ylabel="drift [m]", title="constraint drift")
    forces = Figure(figsize=(9, 4), layout="constrained")
    ax = forces.subplots(1, 2, sharey=True)
    for k, side in enumerate(("left", "right")):
        for i, axis in enumerate("xyz"):
            ax[k].plot(t, traj.hand_forces[:, k, i], label=f"f_{axis}")
        ax[k].set(xlabel="t [s]", title=f"{side} hand on the object")
        ax[k].legend()
    ax[0].set(ylabel="force [N]")
    return [path, squeeze, forces]
