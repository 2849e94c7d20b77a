r"""The camera's image of a run: both hands' pixel tracks, the target and the calibration's view.

:func:`plot_camera_image` draws, for each camera of a :class:`~coopreach.camera.CameraRig`
(one panel per camera: one for ``top`` and ``fixed``, two for ``stereo``), the image
rectangle (0 ≤ u < w, 0 ≤ v < h [px], u to the right, v down, as on a screen) and

- solid: each hand's pixels p(x(t)) through the true camera, s(x) of
  :meth:`CameraRig.features <coopreach.camera.CameraRig.features>`, over the run, with a
  circle at the start;
- a red star: the target's pixels s(x_d), where both hands' tracks end (the image law's
  equilibrium, unbiased whatever the calibration);
- dashed, and a hollow star: the same points through the cameras *as calibrated*,
  ŝ(x) of :meth:`CameraRig.believed_features
  <coopreach.camera.CameraRig.believed_features>`: where the controller's model of the
  camera puts the hands and the target. The gap between solid and dashed is the calibration
  error in pixels (ŝ(x) − s(x)); the solid tracks still end on the red star.

For the RGB-D rig (``fixed``) the pixel part (u, v) of s is drawn, not the depth Z. The
tracks are the continuous end points (``traj.x_left``, ``traj.x_right``) projected without
pixel noise: a sampled run's frames (rate, latency, noise) are not in the trajectory.

matplotlib is imported only inside :func:`plot_camera_image` (through
:func:`coopreach.plotting`'s figure helper); ``coopreach run`` writes the figure as
``camera_image.png`` (:func:`save_camera_image`) beside the run's other figures.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..camera import Camera, CameraRig
from ..exceptions import DimensionError
from ..trajectory import Trajectory
from .figures import ARM_COLORS, SIDES, TARGET_COLOR, _proxy, new_figure, save_figure

MAX_TRACK_POINTS = 4000
"""Samples projected per hand: longer runs are strided evenly (ends kept)."""
IMAGE_MARGIN = 0.04
"""Space around the image rectangle, as a fraction of its larger side [-]."""
ROUND_OFF = 1e-9
"""Calibration errors below this (deg, -, px) are round-off of the rotations' products, ~1e-16,
and shown as 0."""
FIGURE_NAME = "camera_image"
"""The file name (``camera_image.png``) :func:`save_camera_image` writes."""


def pixel_tracks(rig: CameraRig, x: Any, believed: bool = False) -> np.ndarray:
    """Pixels (n_cameras, N, 2) [px] of the world points x (N, k) [m], per camera.

    Through the true cameras (``believed=False``: s(x)) or as calibrated (ŝ(x)); the pixel
    rows of s only (:meth:`CameraRig.pixel_rows <coopreach.camera.CameraRig.pixel_rows>`).
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    measure = rig.believed_features if believed else rig.features
    rows = rig.pixel_rows()
    s = np.array([measure(xi)[rows] for xi in x])  # (N, 2 n_cameras)
    return s.reshape(len(x), -1, 2).transpose(1, 0, 2)


def calibration_errors(true: Camera, believed: Camera) -> tuple[float, float, float]:
    """(Δφ [deg], f̂/f − 1 [-], ``|ĉ − c|`` [px]) of a camera as calibrated against the truth.

    Δφ is the turn about the optical axis taking the true image axes to the believed ones.
    """
    M = true.rotation.T @ believed.rotation
    errors = (float(np.degrees(np.arctan2(M[1, 0], M[0, 0]))),
              believed.focal_length / true.focal_length - 1.0,
              float(np.linalg.norm(believed.principal_point - true.principal_point)))
    # round-off of the axes' products (~1e-16) is no calibration error: shown as 0
    return tuple(0.0 if abs(e) < ROUND_OFF else e for e in errors)  # type: ignore[return-value]


def _stride(n: int) -> np.ndarray:
    if n <= MAX_TRACK_POINTS:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, MAX_TRACK_POINTS).round().astype(np.intp))


def plot_camera_image(traj: Trajectory, rig: CameraRig, title: str | None = None) -> Any:
    """The run as each camera of ``rig`` sees it (module docstring), one panel per camera.

    Parameters
    ----------
    traj : Trajectory
        The run; its ``x_left``, ``x_right`` (N, k) and ``x_d`` (k,) [m], world frame.
    rig : CameraRig
        The run's cameras, true and as calibrated (:meth:`Scenario.camera_rig
        <coopreach.scenarios.Scenario.camera_rig>`).
    title : str, optional
        The figure's title; ``None``: the scenario and coupling from ``traj.info``.

    Returns
    -------
    matplotlib.figure.Figure
        Axes in pixels (u right, v down). Artists carry ``gid``: ``image``,
        ``track-left``, ``track-right``, ``believed-left``, ``believed-right``,
        ``start-left``, ``start-right``, ``target``, ``believed-target``.

    Raises
    ------
    DimensionError
        The end points are not (N, k) with k the task dimension the rig serves.
    """
    idx = _stride(len(traj.t))
    x = {side: np.asarray(getattr(traj, f"x_{side}"), dtype=float)[idx] for side in SIDES}
    for side, xs in x.items():
        if xs.ndim != 2 or xs.shape[1] != rig.k:
            raise DimensionError(f"x_{side} of the trajectory has shape {xs.shape}; a "
                                 f"{rig.kind!r} rig sees end points (N, {rig.k})")
    tracks = {side: (pixel_tracks(rig, xs), pixel_tracks(rig, xs, believed=True))
              for side, xs in x.items()}
    x_d = np.asarray(traj.x_d, dtype=float)
    target = None
    if x_d.shape == (rig.k,) and np.all(np.isfinite(x_d)):
        target = (pixel_tracks(rig, x_d)[:, 0], pixel_tracks(rig, x_d, believed=True)[:, 0])
    n = len(rig.cameras)
    w, h = rig.cameras[0].image_size
    fig, axes = new_figure(1, n, width=5.6 * n + 0.6, height=5.6 * h / w + 1.9,
                        layout="compressed")
    from matplotlib.patches import Rectangle  # after new_figure's guard

    pad = IMAGE_MARGIN * max(w, h)
    for i, (ax, cam) in enumerate(zip(axes[0], rig.cameras, strict=True)):
        ax.add_patch(Rectangle((0, 0), w, h, fill=True, fc="0.97", ec="black", lw=1.2,
                               gid="image", zorder=0))
        ax.plot(*cam.principal_point, marker="+", ms=9, color="0.5", ls="none", zorder=1)
        for side in SIDES:
            true, believed = tracks[side][0][i], tracks[side][1][i]
            ax.plot(true[:, 0], true[:, 1], color=ARM_COLORS[side], lw=2.0, gid=f"track-{side}",
                    zorder=3)
            ax.plot(believed[:, 0], believed[:, 1], color=ARM_COLORS[side], lw=1.3, ls="--",
                    alpha=0.8, gid=f"believed-{side}", zorder=2)
            ax.plot(*true[0], marker="o", ms=7, mfc="white", mec=ARM_COLORS[side], ls="none",
                    gid=f"start-{side}", zorder=4)
        if target is not None:
            ax.plot(*target[0][i], marker="*", ms=15, mfc=TARGET_COLOR, mec="black", ls="none",
                    gid="target", zorder=5)
            ax.plot(*target[1][i], marker="*", ms=15, mfc="none", mec=TARGET_COLOR, ls="none",
                    gid="believed-target", zorder=5)
        dphi, e, dc = calibration_errors(cam, rig.believed[i])
        scale = (f"Ẑ/Z − 1 = {rig.depth_scale - 1.0:.3g}" if rig.kind == "fixed"
                 else f"f̂/f − 1 = {e:.3g}")
        ax.set_title(f"{cam.name}, {w}x{h} px\ncalibrated with Δφ = {dphi:.3g}°, "
                     f"{scale}, |ĉ − c| = {dc:.3g} px", fontsize="medium")
        ax.set_xlim(-pad, w + pad)
        ax.set_ylim(h + pad, -pad)  # v down, as the image's rows
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("u [px]")
        ax.set_ylabel("v [px]")
        ax.grid(True, alpha=0.3)
    handles = [_proxy(color=ARM_COLORS[s], lw=2.0) for s in SIDES]
    labels = [f"{s} hand, true camera s(x(t))" for s in SIDES]
    handles += [_proxy(color="gray", lw=1.3, ls="--"), _proxy(color="gray", marker="o",
                                                              mfc="white", ls="none")]
    labels += ["the same through the calibrated camera ŝ(x(t))", "start"]
    if target is not None:
        handles += [_proxy(marker="*", ms=12, mfc=TARGET_COLOR, mec="black", ls="none"),
                    _proxy(marker="*", ms=12, mfc="none", mec=TARGET_COLOR, ls="none")]
        labels += ["target s(x_d)", "target as calibrated ŝ(x_d)"]
    fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize="small")
    if title is None:
        kind = {"top": "a camera above the plane", "fixed": "an RGB-D camera, pixels (u, v) "
                "(depth not drawn)", "stereo": "a stereo pair"}[rig.kind]
        title = (f"Camera image: {kind}\n{traj.info.get('scenario', '?')}, coupling "
                 f"{traj.info.get('coupling_label', '?')}")
    fig.suptitle(title)
    return fig


def save_camera_image(traj: Trajectory, rig: CameraRig, directory: str | os.PathLike[str],
                      prefix: str = "") -> Path:
    """Write :func:`plot_camera_image` as ``{prefix}camera_image.png`` (atomically)."""
    return save_figure(plot_camera_image(traj, rig), Path(directory) / f"{prefix}"
                       f"{FIGURE_NAME}.png")
