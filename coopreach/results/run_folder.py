"""Writing a run's results: ``trajectory.npz``, ``summary.json`` and the plots, atomically.

A run folder is assembled in a hidden temporary sibling, fsynced, and renamed into place at
the end, so an interrupted or failed run never leaves a half-written folder. The checks here
(:func:`check_writable`, :func:`check_run_folder`) create nothing, so a command can refuse its
output paths before it starts work.
"""

from __future__ import annotations

import errno
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import Any

from ..analysis.natural_motion import (
    natural_motion_metrics,
    natural_motion_notes,
    trajectory_natural_motion,
)
from ..exceptions import CoopreachError
from ..files import strict_json
from ..files.atomic import (
    atomic_write,
    replace_folder,
)
from ..trajectory import Trajectory


def run_metrics(traj: Trajectory, system: Any = None) -> tuple[dict[str, float], dict[str, str]]:
    """A run's figures: SPEC §5's (:meth:`Trajectory.metrics`) and, with ``system``, §6.5's.

    The natural-motion measures (:mod:`coopreach.analysis.natural_motion`) need the arms for the
    end-point velocity J(q) v; without ``system`` they are left out.

    Returns
    -------
    metrics : dict of str to float
        Units in the keys; NaN for an undefined natural-motion measure.
    notes : dict of str to str
        ``natural_motion_note_{side}``: why an arm's measures are NaN.
    """
    out = traj.metrics()
    if system is None:
        return out, {}
    measures = trajectory_natural_motion(system, traj)
    out.update(natural_motion_metrics(measures))
    return out, natural_motion_notes(measures)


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
    """Write ``payload`` as strict JSON atomically: NaN and ±inf are written as ``null``.

    See :mod:`coopreach.files.strict_json` (``Infinity`` is not JSON: strict readers refuse
    the file).
    """
    text = strict_json.dumps(payload, indent=2, sort_keys=False)
    atomic_write(path, lambda fh: fh.write(text), mode="w")


def _nearest_existing(path: Path) -> Path:
    p = path
    while not os.path.lexists(p) and p.parent != p:
        p = p.parent
    return p


def _link_note(path: Path) -> str:
    try:
        return f" (a symbolic link to {os.readlink(path)!r})" if path.is_symlink() else ""
    except OSError:  # pragma: no cover - raced away
        return ""


def check_writable(directory: Path, flag: str = "--out") -> None:
    """Raise :class:`CoopreachError` unless ``directory`` is, or can be made, a writable folder.

    Nothing is created: the nearest existing ancestor must be a folder (a symbolic link to
    one is followed) in which a probe file can be made and removed, and every missing name
    must fit the file system's name limit.
    """
    directory = Path(directory)
    fix = f"pass {flag} with a folder you can write to"
    label = repr(str(directory))
    if os.path.lexists(directory):
        try:
            st = os.stat(directory)
        except OSError as exc:
            why = ("a symbolic link loop" if exc.errno == errno.ELOOP else
                   f"a symbolic link to {os.readlink(directory)!r}, which does not exist"
                   if directory.is_symlink() else exc.strerror)
            raise CoopreachError(f"output folder {label} is {why}; {fix}") from None
        if not stat.S_ISDIR(st.st_mode):
            raise CoopreachError(f"output folder {label} is a file{_link_note(directory)}, "
                                 f"not a folder; {fix}")
        base = directory
    else:
        base = _nearest_existing(directory)
        try:
            st = os.stat(base)
        except OSError as exc:
            raise CoopreachError(f"cannot create output folder {label}: {str(base)!r} is "
                                 f"{exc.strerror}{_link_note(base)}; {fix}") from None
        if not stat.S_ISDIR(st.st_mode):
            raise CoopreachError(f"cannot create output folder {label}: {str(base)!r} is a "
                                 f"file{_link_note(base)}, not a folder; {fix}")
        try:
            name_max = os.pathconf(base, "PC_NAME_MAX")
        except (OSError, ValueError):
            name_max = 255
        for part in directory.relative_to(base).parts:
            if len(os.fsencode(part)) > name_max:
                raise CoopreachError(f"cannot create output folder {label}: the name "
                                     f"{part[:20]!r}... has {len(os.fsencode(part))} bytes, "
                                     f"more than the {name_max} allowed; {fix}")
    try:
        fd, probe = tempfile.mkstemp(prefix=".probe-", dir=base)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise CoopreachError(f"output folder {label} is not writable ({exc.strerror}"
                             f"{' in ' + repr(str(base)) if base != directory else ''}); "
                             f"{fix}") from None


RUN_FILES = ("trajectory.npz", "summary.json")
"""What :func:`write_run` writes into a run folder, besides the ``*.png`` plots."""


def check_run_folder(directory: Path, flag: str = "--out") -> None:
    """Raise :class:`CoopreachError` unless ``directory`` is absent or a run folder.

    A run folder is replaced whole, so :func:`write_run` refuses a symbolic link (it would
    not follow it, nor delete what it points to), a file, and a folder that holds anything
    but ``trajectory.npz``, ``summary.json`` and ``*.png`` files.
    """
    directory = Path(directory)
    label = repr(str(directory))
    fix = f"move it away or pass another {flag}"
    if not os.path.lexists(directory):
        return
    if directory.is_symlink():
        raise CoopreachError(f"run folder {label} is a symbolic link to "
                             f"{os.readlink(directory)!r}; coopreach replaces a run folder "
                             f"whole and will neither follow nor delete a link; {fix}")
    if not directory.is_dir():
        raise CoopreachError(f"run folder {label} is a file, not a folder; {fix}")
    foreign = []
    for entry in sorted(os.scandir(directory), key=lambda e: e.name):
        ours = entry.name in RUN_FILES or entry.name.endswith(".png")
        if not ours or not entry.is_file(follow_symlinks=False):
            kind = "folder" if entry.is_dir(follow_symlinks=False) else (
                "link" if entry.is_symlink() else "file")
            foreign.append(f"{entry.name!r} ({kind})")
    if foreign:
        raise CoopreachError(
            f"run folder {label} holds {', '.join(foreign[:5])}"
            f"{' and more' if len(foreign) > 5 else ''}, which coopreach does not write there "
            f"(it writes the files {list(RUN_FILES)} and *.png); it replaces a run folder "
            f"whole, so {fix}")


def run_folder_name(scenario: str, coupling: str, default: str) -> str:
    """``NAME`` for the default coupling, else ``NAME-COUPLING``."""
    return scenario if coupling == default else f"{scenario}-{coupling}"


def save_plots(trajs: Any, directory: Path, system: Any = None, camera: Any = None
               ) -> list[Path]:
    """Save the standard figures as PNG; without matplotlib, save none and return [].

    ``camera`` (the run's :class:`~coopreach.camera.CameraRig`, or ``None``) adds the
    camera's image of the run, ``camera_image.png`` (:mod:`coopreach.plotting.image_panel`).
    """
    from ..exceptions import OptionalDependencyError

    try:
        from ..plotting.figures import save_figures

        out = list(save_figures(trajs, directory, system=system))
        if camera is not None:
            from ..plotting.image_panel import save_camera_image

            out.append(save_camera_image(trajs, camera, directory))
        return out
    except OptionalDependencyError:
        return []


def write_run(directory: Path, traj: Trajectory, system: Any = None, plots: bool = True,
              camera: Any = None) -> Path:
    """Write ``trajectory.npz``, ``summary.json`` and the PNG plots into ``directory``.

    ``camera``: the run's :class:`~coopreach.camera.CameraRig` (``None``: none), whose
    image of the run is one more plot (:func:`save_plots`).

    The folder appears complete or not at all: it is built in a hidden sibling
    ``.NAME.PID-RANDOM.tmp`` (every file fsynced), renamed into place, and the parent
    fsynced. An existing run folder is first moved aside and removed after the rename; a
    folder that is not a run folder is refused (:func:`check_run_folder`). Folders get the
    umask's permissions, like files. Siblings left by killed runs are removed.

    Raises
    ------
    CoopreachError
        If ``directory`` is a link, a file, or a folder with files coopreach did not write.
    """
    directory = Path(directory)
    check_run_folder(directory)

    def fill(tmp: Path) -> None:
        traj.save(tmp / "trajectory.npz")
        metrics, notes = run_metrics(traj, system)
        summary = {"scenario": traj.info.get("scenario"),
                   "coupling": traj.info.get("coupling_label"),
                   "source": traj.info.get("source"),
                   "proof_applies": traj.info.get("proof_applies"),
                   "method": traj.info.get("method"),
                   "settings": traj.info.get("settings", {}),
                   **json_ready(metrics), **notes}
        if system is not None:
            from ..analysis.limits import limit_report

            summary.update(limit_report(system, traj))
        write_json(tmp / "summary.json", summary)
        if plots:
            save_plots(traj, tmp, system, camera)

    return replace_folder(directory, fill)
