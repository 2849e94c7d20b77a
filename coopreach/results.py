"""Writing a run's results: ``trajectory.npz``, ``summary.json`` and the plots, atomically.

A run folder is assembled in a hidden temporary sibling and renamed into place at the end, so
an interrupted or failed run never leaves a half-written folder.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from ._io import atomic_write
from .exceptions import CoopreachError
from .trajectory import Trajectory


def json_ready(metrics: dict[str, Any]) -> dict[str, Any]:
    """Metrics with inf/NaN replaced by None (strict JSON)."""
    out = {}
    for k, v in metrics.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
        else:
            out[k] = v
    return out


def write_json(path: Path, payload: Any) -> None:
    """Write JSON atomically."""
    text = json.dumps(payload, indent=2, sort_keys=False)
    atomic_write(path, lambda fh: fh.write(text), mode="w")


def check_writable(directory: Path) -> None:
    """Raise :class:`CoopreachError` unless ``directory`` can be created and written to."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".probe-", dir=directory)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise CoopreachError(
            f"output folder {str(directory)!r} is not writable ({exc.strerror}); "
            "pass --out with a folder you can write to"
        ) from None


def run_folder_name(scenario: str, coupling: str, default: str) -> str:
    """``NAME`` for the default coupling, else ``NAME-COUPLING``."""
    return scenario if coupling == default else f"{scenario}-{coupling}"


def save_plots(trajs: Any, directory: Path, system: Any = None) -> list[Path]:
    """Save the standard figures as PNG; without matplotlib, save none and return []."""
    from .exceptions import OptionalDependencyError

    try:
        from .plotting import save_figures

        return list(save_figures(trajs, directory, system=system))
    except OptionalDependencyError:
        return []


def write_run(directory: Path, traj: Trajectory, system: Any = None, plots: bool = True
              ) -> Path:
    """Write ``trajectory.npz``, ``summary.json`` and the PNG plots into ``directory``.

    The folder appears complete or not at all (built in a temporary sibling).
    """
    directory.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{directory.name}.", dir=directory.parent))
    try:
        traj.save(tmp / "trajectory.npz")
        summary = {"scenario": traj.info.get("scenario"),
                   "coupling": traj.info.get("coupling_label"),
                   "source": traj.info.get("source"),
                   "proof_applies": traj.info.get("proof_applies"),
                   "method": traj.info.get("method"),
                   **json_ready(traj.metrics())}
        if system is not None:
            from .limits import limit_report

            summary.update(limit_report(system, traj))
        write_json(tmp / "summary.json", summary)
        if plots:
            save_plots(traj, tmp, system)
        if directory.exists():
            shutil.rmtree(directory)
        os.replace(tmp, directory)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return directory
