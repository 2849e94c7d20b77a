"""Optional matplotlib figures of one trajectory or of a with/without-coupling comparison.

Every ``plot_*`` function takes a :class:`~coopreach.trajectory.Trajectory` or a dict
``{label: Trajectory}`` and returns a :class:`matplotlib.figure.Figure` built without pyplot,
so nothing here touches the global backend, opens a window or calls ``plt.show()``; in
Jupyter the returned figure shows itself as a PNG (its ``_repr_png_``). The left
arm is drawn in blue and the right arm in orange; each label of a comparison has its own line
style. :func:`save_figures` writes all of them as PNG files, atomically.

matplotlib is imported only inside these functions; without it they raise
:class:`~coopreach.exceptions.OptionalDependencyError` naming ``pip install "coopreach[plot]"``.

>>> from coopreach import scenarios, plotting
>>> sc = scenarios.get("planar2-shoulders-heavy-left")
>>> trajs = {c: sc.simulate(c, t_final=20.0) for c in ("none", "velocity")}
>>> fig = plotting.plot_reach_errors(trajs)
>>> plotting.save_figures(trajs, "plots", system=sc.system)  # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.natural_motion import end_point_velocities, natural_motion
from ..exceptions import DimensionError, OptionalDependencyError
from ..files.atomic import atomic_write
from ..trajectory import SETTLING_TOLERANCES_M, Trajectory

PLOT_INSTALL = 'pip install "coopreach[plot]"'
SIDES = ("left", "right")
ARM_COLORS = {"left": "tab:blue", "right": "tab:orange"}
"""Left arm blue-ish, right arm orange-ish, in every figure."""
ARM_WIDTHS = {"left": 2.4, "right": 1.3}
"""The left arm's lines are wider, so it still shows where a mirror run puts both on top."""
STORAGE_COLORS = {"V": "black", "V_L": "tab:blue", "V_R": "tab:orange", "V_c": "tab:green",
                  "diss": "tab:red"}
STORAGE_WIDTHS = {"V": 2.0, "V_L": ARM_WIDTHS["left"], "V_R": ARM_WIDTHS["right"], "V_c": 1.4,
                  "diss": 1.4}
STORAGE_NAMES = {"V": "V (total)", "V_L": "V_L (left arm)", "V_R": "V_R (right arm)",
                 "V_c": "V_c (coupling)", "diss": "∫₀ᵗ dissipation"}
SYNC_COLOR = "tab:purple"
"""The synchronisation error's colour when one trajectory is drawn."""
LABEL_COLORS = ("tab:purple", "tab:green", "tab:brown", "tab:pink", "tab:gray", "tab:olive",
                "tab:cyan")
"""One colour per label where a figure shows one line per label (the synchronisation
errors), in the dict's order (cycled): none is an arm's blue or orange."""
TARGET_COLOR = "tab:red"
LINE_STYLES = ("-", "--", ":", "-.")
"""One line style per label of a comparison, in the dict's order (cycled)."""
DPI = 110
STORAGE_LOG_DECADES = 14
"""Decades below max V shown on the log storage panel (V ~ Kp e², so 14 ~ 7 in the error)."""
REACH_ERROR_FLOOR_M = 1e-10
"""Lower limit of the reach-error axis [m]: below it the curves are integration noise."""
FIGURE_NAMES = ("paths", "reach_error", "sync_error", "storage", "joints", "speed")
"""The figures of :func:`save_figures`; ``speed`` needs the arms (``system``); spatial
trajectories get ``paths_side`` too (:func:`plot_side_paths`), after ``paths``."""
SPEED_TAIL = 1.5
"""The speed plot's time axis ends at this many times the latest movement offset t_off."""

Trajs = Trajectory | Mapping[str, Trajectory]


def new_figure(nrows: int = 1, ncols: int = 1, width: float = 9.0, height: float = 4.5,
            layout: str = "constrained", **kw: Any) -> tuple[Any, Any]:
    """Make a pyplot-free Figure and its axes array, shape (nrows, ncols).

    The Figure shows itself as a PNG at :data:`DPI` in Jupyter (its ``_repr_png_``, see
    ``NotebookFigure`` of ``coopreach/plotting/_figure.py``), so a notebook cell ending in a
    ``plot_*`` call draws the figure without pyplot.
    """
    try:
        import matplotlib  # noqa: F401  (fails on a missing or blocked package)
        import matplotlib.backends.backend_agg  # noqa: F401  (what _figure imports)
    except ImportError as exc:
        raise OptionalDependencyError(
            f"coopreach plots need matplotlib, which could not be imported ({exc}); "
            f"install it with: {PLOT_INSTALL}"
        ) from None
    from ._figure import NotebookFigure

    fig = NotebookFigure(figsize=(width, height), layout=layout)
    fig.png_dpi = DPI
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _as_dict(trajs: Trajs) -> dict[str, Trajectory]:
    """``{label: Trajectory}``; a single trajectory is labelled by its coupling."""
    if isinstance(trajs, Trajectory):
        return {str(trajs.info.get("coupling_label", "trajectory")): trajs}
    if not isinstance(trajs, Mapping) or not all(isinstance(t, Trajectory)
                                                 for t in trajs.values()):
        raise TypeError(f"expected a Trajectory or a dict {{label: Trajectory}}; "
                        f"received {type(trajs).__name__}")
    if not trajs:
        raise DimensionError("received an empty dict of trajectories; pass at least one")
    return {str(k): v for k, v in trajs.items()}


def _styles(d: Mapping[str, Trajectory]) -> dict[str, str]:
    return {label: LINE_STYLES[i % len(LINE_STYLES)] for i, label in enumerate(d)}


def _tag(label: str, d: Mapping[str, Trajectory]) -> str:
    """Legend suffix: the label, only when several trajectories share the figure."""
    return f" ({label})" if len(d) > 1 else ""


def _title(what: str, d: Mapping[str, Trajectory]) -> str:
    """Build ``what / scenario, coupling a vs b`` from each trajectory's ``info``."""
    scen = list(dict.fromkeys(str(t.info.get("scenario", "?")) for t in d.values()))
    cpl = list(dict.fromkeys(str(t.info.get("coupling_label", lbl)) for lbl, t in d.items()))
    word = "coupling" if len(cpl) == 1 else "couplings"
    return f"{what}\n{' / '.join(scen)}, {word} {' vs '.join(cpl)}"


def _legend(ax: Any, **kw: Any) -> None:
    ax.legend(fontsize="small", framealpha=0.85, **kw)


def _grid(ax: Any) -> None:
    ax.grid(True, which="major", alpha=0.3)
    if ax.get_yscale() == "log":
        ax.grid(True, which="minor", axis="y", alpha=0.08)


# ---- paths -----------------------------------------------------------------------------
def _instants(traj: Trajectory, instants: int | Sequence[float]) -> np.ndarray:
    """Sample indices of the stick figures.

    An int spreads that many instants evenly along the travelled end-point distance (so they
    show the motion, not the long settled tail); a sequence gives the times [s] directly.
    """
    if not isinstance(instants, int):
        return np.unique([int(np.argmin(np.abs(traj.t - t))) for t in instants])
    if instants <= 0:
        return np.zeros(0, dtype=int)
    step = sum(np.linalg.norm(np.diff(x, axis=0), axis=1)
               for x in (traj.x_left, traj.x_right))
    s = np.concatenate([[0.0], np.cumsum(step)])
    if s[-1] <= 0.0:
        return np.array([0])
    return np.unique(np.searchsorted(s, np.linspace(0.0, 1.0, instants) * s[-1]).clip(
        0, len(traj) - 1))


def plot_paths(trajs: Trajs, system: Any = None, instants: int | Sequence[float] = 4) -> Any:
    """End-point paths of both arms in the world x-y plane, one panel per trajectory.

    Each panel shows the two paths, the target x_d (a star) and, when ``system`` is given,
    stick figures of both arms (shoulder square, joints, end point) at a few instants, light
    to dark in time; the panel title gives their times. Spatial arms (k = 3) are shown as
    their x-y projection. Both axes are in metres, with equal scales.

    Parameters
    ----------
    trajs : Trajectory or dict of str to Trajectory
        One trajectory or ``{label: Trajectory}`` for a comparison.
    system : DualArm, optional
        The arms that produced the trajectories, for the stick figures. ``None`` (e.g. for a
        trajectory read from a file) draws no stick figures.
    instants : int or sequence of float
        Number of stick figures, spread evenly along the travelled end-point distance, or
        their times [s].

    Raises
    ------
    DimensionError
        If the arms of ``system`` do not match the trajectories' joint count.
    """
    return _paths_figure(trajs, system, instants, (0, 1))


def plot_side_paths(trajs: Trajs, system: Any = None,
                    instants: int | Sequence[float] = 4) -> Any:
    """End-point paths of spatial arms seen from the side: the world x-z plane.

    What :func:`plot_paths` shows in the x-y plane, for the height z it cannot show (a
    robot's reach is in 3-D): the same paths, target and stick figures, x against z.

    Raises
    ------
    DimensionError
        For planar trajectories (k = 2: there is no z), or arms that do not match.
    """
    d = _as_dict(trajs)
    k = next(iter(d.values())).x_left.shape[1]
    if k != 3:
        raise DimensionError(f"a side view needs spatial end points (k = 3); the trajectories "
                             f"have k = {k}: use plot_paths for planar arms")
    return _paths_figure(d, system, instants, (0, 2))


def _sides_in_y(traj: Any) -> dict[str, str]:
    """``{"left": "−y", "right": "+y"}``: the world side each arm works on, from its path.

    The decks' planar pairs put the left arm at −y, the robots' (Panda, Baxter, Talos) at
    +y (their own left); every paths figure states which, so no reader has to guess. Empty
    when both paths share the same mean y (a mirror about another plane).
    """
    yl, yr = float(np.nanmean(traj.x_left[:, 1])), float(np.nanmean(traj.x_right[:, 1]))
    if not np.isfinite(yl - yr) or abs(yl - yr) < 1e-6:
        return {}
    return {"left": "−y", "right": "+y"} if yl < yr else {"left": "+y", "right": "−y"}


def _paths_figure(trajs: Trajs, system: Any, instants: int | Sequence[float],
                  dims: tuple[int, int]) -> Any:
    """The paths figure in the world plane of coordinates ``dims`` ((0, 1): x-y)."""
    d = _as_dict(trajs)
    k = next(iter(d.values())).x_left.shape[1]
    ix = list(dims)
    names = ["x", "y", "z"]
    sticks = {label: _sticks(traj, system, instants, ix) for label, traj in d.items()}
    pts = [getattr(t, f"x_{side}")[:, ix] for t in d.values() for side in SIDES]
    pts += [p for _, figs in sticks.values() for _, _, p in figs]
    pts += [t.x_d[None, ix] for t in d.values() if np.all(np.isfinite(t.x_d))]
    allp = np.vstack(pts)
    lo, hi = np.nanmin(allp, axis=0), np.nanmax(allp, axis=0)
    pad = 0.06 * max(float(np.max(hi - lo)), 1e-3)
    lo, hi = lo - pad, hi + pad
    panel_h = 4.4
    panel_w = float(np.clip(panel_h * (hi[0] - lo[0]) / (hi[1] - lo[1]), 2.5, 8.0)) + 0.9
    fig, axes = new_figure(1, len(d), width=max(panel_w * len(d), 6.2), height=panel_h + 1.6,
                        layout="compressed")
    for ax, (label, traj) in zip(axes[0], d.items(), strict=True):
        where = _sides_in_y(traj) if ix[1] == 1 else {}
        for side in SIDES:
            x = getattr(traj, f"x_{side}")
            name = f"{side} end-point path" + (f" ({where[side]} side)" if where else "")
            ax.plot(x[:, ix[0]], x[:, ix[1]], color=ARM_COLORS[side], lw=ARM_WIDTHS[side] + 0.3,
                    gid=f"path-{side}", label=name, zorder=2)
        if np.all(np.isfinite(traj.x_d)):
            ax.plot([traj.x_d[ix[0]]], [traj.x_d[ix[1]]], ls="none", marker="*", ms=14,
                    mfc=TARGET_COLOR, mec="black", zorder=5, gid="target",
                    label=f"target x_d = {_xy(traj.x_d)} m")
        idx, figs = sticks[label]
        for side, alpha, p in figs:
            ax.plot(p[:, 0], p[:, 1], color=ARM_COLORS[side], alpha=alpha, lw=3.0, marker="o",
                    ms=4, mfc="white", gid=f"stick-{side}", zorder=3)
            ax.plot(p[:1, 0], p[:1, 1], color="black", marker="s", ms=6, ls="none",
                    alpha=alpha, zorder=4, gid=f"shoulder-{side}")
        title = [label] if len(d) > 1 else []
        if len(idx):
            title.append("arms at t = " + ", ".join(f"{traj.t[i]:.3g}" for i in idx) + " s")
        ax.set_title(": ".join(title), fontsize="medium")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(f"{names[ix[0]]} [m]")
        ax.set_ylabel(f"{names[ix[1]]} [m]")
        _grid(ax)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if any(figs for _, figs in sticks.values()):
        handles.append(_proxy(color="gray", lw=3.0, marker="o", mfc="white"))
        labels.append("arm postures, light → dark in time (■ shoulder)")
    fig.legend(handles, labels, loc="outside lower center", ncols=2,
               fontsize="small")
    what = ("End-point paths in the x-y plane" if k == 2 else
            "End-point paths, x-y projection of the 3-D motion (paths_side: x-z)"
            if dims == (0, 1) else "End-point paths seen from the side, x-z projection")
    fig.suptitle(_title(what, d))
    fig.draw_without_rendering()  # settle the fixed-aspect layout once (else labels clip)
    return fig


def _sticks(traj: Trajectory, system: Any, instants: int | Sequence[float],
            dims: Sequence[int] = (0, 1)
            ) -> tuple[np.ndarray, list[tuple[str, float, np.ndarray]]]:
    """Sample indices and ``(side, alpha, points)`` of the stick figures of ``traj``."""
    if system is None:
        return np.zeros(0, dtype=int), []
    idx = _instants(traj, instants)
    out = []
    for side in SIDES:
        arm = getattr(system, side)
        q = getattr(traj, f"q_{side}")
        if q.shape[1] != arm.nq:
            raise DimensionError(
                f"q_{side} of the trajectory has {q.shape[1]} columns, but the {side} arm of "
                f"`system` has nq = {arm.nq}; pass the system that produced the trajectory")
        for n, i in enumerate(idx):
            alpha = 0.25 + 0.75 * n / max(len(idx) - 1, 1)
            out.append((side, alpha, arm.joint_positions(q[i])[:, list(dims)]))
    return idx, out


def _proxy(**kw: Any) -> Any:
    from matplotlib.lines import Line2D

    return Line2D([], [], **kw)


def _xy(x: Any) -> str:
    """Every coordinate of a point: a spatial target's z too (it is not in the x-y view)."""
    return "(" + ", ".join(f"{v:.3g}" for v in np.asarray(x)) + ")"


# ---- time series -----------------------------------------------------------------------
def plot_reach_errors(trajs: Trajs) -> Any:
    """‖x_i − x_d‖ of both arms against time, log scale, with the 1 mm and 0.1 mm lines.

    The axis stops at :data:`REACH_ERROR_FLOOR_M` (the curves go on below it, in noise).
    """
    d = _as_dict(trajs)
    st = _styles(d)
    fig, axes = new_figure()
    ax = axes[0, 0]
    for label, traj in d.items():
        for side in SIDES:
            ax.plot(traj.t, traj.reach_error(side), color=ARM_COLORS[side], ls=st[label],
                    lw=ARM_WIDTHS[side],
                    gid=f"reach-{side}", label=f"{side}{_tag(label, d)}")
    for tol in SETTLING_TOLERANCES_M:
        ax.axhline(tol, color="gray", ls=(0, (1, 2)), lw=1.0, gid="threshold")
        ax.annotate(f"{tol * 1e3:g} mm", (1.0, tol), xycoords=("axes fraction", "data"),
                    xytext=(-4, 3), textcoords="offset points", ha="right", va="bottom",
                    color="gray", fontsize="small", annotation_clip=True)  # none off the axis
    ax.set_yscale("log")
    err = np.concatenate([t.reach_error(side) for t in d.values() for side in SIDES])
    err = err[np.isfinite(err) & (err > 0)]
    if err.size:
        top = max(float(err.max()), 2 * SETTLING_TOLERANCES_M[0])
        ax.set_ylim(max(float(err.min()), REACH_ERROR_FLOOR_M) / 2, top * 2)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖x − x_d‖ [m]")
    _grid(ax)
    _legend(ax, loc="upper right")
    fig.suptitle(_title("Reach error ‖x_i − x_d‖ of each end point", d))
    return fig


def plot_sync_errors(trajs: Trajs) -> Any:
    """‖q_L − S q_R‖ (top) and ‖v_L − S v_R‖ (bottom) against time, S from each trajectory.

    One colour and line style per label (:data:`LABEL_COLORS`, :data:`LINE_STYLES`), the
    legend naming the labels. S is the scenario's sign map, what the error measures, and is
    stated once in the title when every trajectory shares it (the joint coupling of a mirror
    scenario couples with S = +I but is measured against the mirror map, like the others);
    otherwise each legend entry gives its own S.
    """
    d = _as_dict(trajs)
    st = _styles(d)
    fig, axes = new_figure(2, 1, height=6.0, sharex=True)
    maps = {label: _sign_map(traj) for label, traj in d.items()}
    shared = len(set(maps.values())) == 1
    for i, (label, traj) in enumerate(d.items()):
        color = SYNC_COLOR if len(d) == 1 else LABEL_COLORS[i % len(LABEL_COLORS)]
        name = label if shared else f"{label}, S = {maps[label]}"
        axes[0, 0].plot(traj.t, traj.sync_error(), color=color, ls=st[label],
                        gid="sync-q", label=name)
        axes[1, 0].plot(traj.t, traj.sync_velocity_error(), color=color, ls=st[label],
                        gid="sync-v", label=name)
    axes[0, 0].set_ylabel("‖q_L − S q_R‖ [rad]")
    axes[1, 0].set_ylabel("‖v_L − S v_R‖ [rad/s]")
    axes[1, 0].set_xlabel("t [s]")
    for ax in axes[:, 0]:
        _grid(ax)
        _legend(ax, loc="upper right")
    what = "Synchronisation errors of joint positions and velocities"
    if shared:
        what += f"\nmeasured with S = {next(iter(maps.values()))}, the scenario's sign map"
    fig.suptitle(_title(what, d))
    return fig


def _sign_map(traj: Trajectory) -> str:
    return "diag(" + ", ".join(f"{v:g}" for v in np.asarray(traj.sign_map).ravel()) + ")"


def plot_storage(trajs: Trajs) -> Any:
    """Storage V, its parts and the dissipation integral, and the power-balance residual.

    Three panels share the time axis: V, V_L, V_R, V_c and ∫₀ᵗ diss on a linear scale (the
    energy flow); V and its parts on a log scale (the decay over the whole run, down to
    :data:`STORAGE_LOG_DECADES` decades below V(0)); and ``|V(t) + ∫₀ᵗ diss − V(0)|`` on a log
    scale, zero along exact trajectories, so its size is the integration error [J]. Exact
    zeros are not drawn on the log panels.
    """
    d = _as_dict(trajs)
    st = _styles(d)
    fig, axes = new_figure(3, 1, height=8.0, sharex=True, height_ratios=[2.0, 1.5, 1.0])
    top, mid, bot = axes[:, 0]
    for label, traj in d.items():
        tag = _tag(label, d)
        for key, y in (("V", traj.storage), ("V_L", traj.storage_left),
                       ("V_R", traj.storage_right), ("V_c", traj.storage_coupling),
                       ("diss", traj.dissipation)):
            kw = dict(color=STORAGE_COLORS[key], ls=st[label], lw=STORAGE_WIDTHS[key])
            top.plot(traj.t, y, gid=f"storage-{key}", label=f"{STORAGE_NAMES[key]}{tag}", **kw)
            if key != "diss":
                mid.plot(traj.t, y, gid=f"storage-log-{key}", **kw)
        bot.plot(traj.t, np.abs(traj.power_balance_residual()), color="black", ls=st[label],
                 lw=1.0, gid="residual", label=label)
    top.set_ylabel("energy [J]")
    mid.set_ylabel("V and parts [J]")
    bot.set_ylabel("|V + ∫diss − V(0)| [J]")
    bot.set_xlabel("t [s]")
    V = np.concatenate([t.storage for t in d.values()])
    if np.any(V > 0):
        mid.set_yscale("log")
        v_max = float(V.max())
        mid.set_ylim(max(float(V[V > 0].min()), v_max * 10.0**-STORAGE_LOG_DECADES) / 3,
                     3 * v_max)
    res = np.concatenate([np.abs(t.power_balance_residual()) for t in d.values()])
    if np.any(res > 0):
        bot.set_yscale("log")
    for ax in (top, mid, bot):
        _grid(ax)
    if len(d) > 1:  # colour = quantity, line style = label: 5 + n entries instead of 5 n
        handles = [_proxy(color=STORAGE_COLORS[k], lw=1.6) for k in STORAGE_NAMES]
        handles += [_proxy(color="black", ls=st[label], lw=1.4) for label in d]
        top.legend(handles, [*STORAGE_NAMES.values(), *d], loc="center right",
                   fontsize="small", framealpha=0.85)
        bot.legend([_proxy(color="black", ls=st[label]) for label in d], list(d),
                   loc="lower right", fontsize="small", framealpha=0.85)
    else:
        _legend(top, loc="center right")
    fig.suptitle(_title("Storage V = V_L + V_R + V_c, dissipation and power-balance residual",
                        d))
    return fig


def plot_joints(trajs: Trajs) -> Any:
    """Joint angles of both arms against time, one panel per joint, in degrees."""
    d = _as_dict(trajs)
    st = _styles(d)
    n = next(iter(d.values())).q_left.shape[1]
    fig, axes = new_figure(n, 1, height=1.2 + 2.0 * n, sharex=True)
    for label, traj in d.items():
        for j in range(n):
            for side in SIDES:
                q_deg = np.degrees(getattr(traj, f"q_{side}")[:, j])
                axes[j, 0].plot(traj.t, q_deg, color=ARM_COLORS[side], ls=st[label],
                                lw=ARM_WIDTHS[side],
                                gid=f"joint-{side}", label=f"{side}{_tag(label, d)}")
    for j in range(n):
        axes[j, 0].set_ylabel(f"q_{j + 1} [deg]")
        _grid(axes[j, 0])
    axes[-1, 0].set_xlabel("t [s]")
    _legend(axes[0, 0], loc="best", ncols=2 if len(d) > 1 else 1)
    fig.suptitle(_title("Joint angles of both arms", d))
    return fig


def plot_speed(trajs: Trajs, system: Any) -> Any:
    """End-point speed of both arms against time, with the minimum-jerk profile dashed.

    One panel per trajectory. Each arm's speed ``‖J(q) v‖`` is a solid line; the dashed line
    of its colour is the minimum-jerk speed of the same distance and duration (SPEC §6.5,
    :mod:`coopreach.analysis.natural_motion`), a dotted vertical line its offset t_off, and the
    legend gives the arm's three measures. An arm whose measures are undefined gets no
    dashed line; the legend says why. The time axis ends at :data:`SPEED_TAIL` times the
    latest offset (the whole run when an arm has none), so that the long settled tail does
    not squeeze the movement.

    Parameters
    ----------
    trajs : Trajectory or dict of str to Trajectory
        One trajectory or ``{label: Trajectory}`` for a comparison.
    system : DualArm
        The arms that produced the trajectories, for the end-point velocity J(q) v.
    """
    d = _as_dict(trajs)
    speeds, measures = {}, {}
    t_end = 0.0
    for label, traj in d.items():
        xdots = end_point_velocities(system, traj)
        speeds[label] = [np.linalg.norm(xdot, axis=1) for xdot in xdots]
        measures[label] = [natural_motion(traj.t, getattr(traj, f"x_{side}"), xdot)
                           for side, xdot in zip(SIDES, xdots, strict=True)]
        ends = [float(traj.t[-1]) if m.note else min(SPEED_TAIL * m.t_off, float(traj.t[-1]))
                for m in measures[label]]
        t_end = max(t_end, *ends)
    fig, axes = new_figure(len(d), 1, height=1.4 + 2.3 * len(d), sharex=True)
    for ax, (label, traj) in zip(axes[:, 0], d.items(), strict=True):
        shown = slice(0, int(np.searchsorted(traj.t, t_end, side="right")) + 1)
        t = traj.t[shown]
        for side, speed, m in zip(SIDES, speeds[label], measures[label], strict=True):
            kw = dict(color=ARM_COLORS[side], lw=ARM_WIDTHS[side], gid=f"speed-{side}")
            if m.note:
                ax.plot(t, speed[shown], label=f"{side}: measures undefined ({m.note})", **kw)
                continue
            flag = " (under-resolved: sample faster)" if m.warning else ""
            ax.plot(t, speed[shown], label=f"{side}: straightness {m.straightness:.3f}, "
                    f"symmetry {m.speed_symmetry:.3f}, min-jerk distance "
                    f"{m.min_jerk_distance:.3f}{flag}", **kw)
            ax.plot(t, m.reference_speed(t), color=ARM_COLORS[side], lw=1.3, ls="--",
                    gid=f"min-jerk-{side}",
                    label=f"{side}: minimum jerk, D = {m.min_jerk_distance_m:.3g} m, "
                          f"T = {m.min_jerk_duration:.3g} s; offset t_off = {m.t_off:.3g} s "
                          "(dotted)")
            ax.axvline(m.t_off, color=ARM_COLORS[side], ls=(0, (1, 2)), lw=1.0, gid="t-off")
        if len(d) > 1:
            ax.set_title(label, fontsize="medium", loc="left")
        ax.set_ylabel("‖ẋ‖ [m/s]")
        _grid(ax)
        _legend(ax, loc="upper right")
    axes[-1, 0].set_xlim(0.0, t_end)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(_title("End-point speed ‖J(q) v‖ (solid) and the minimum-jerk speed of the "
                        "same distance and duration (dashed)", d))
    return fig


# ---- files -----------------------------------------------------------------------------
def save_figures(trajs: Trajs, directory: str | os.PathLike[str], system: Any = None,
                 prefix: str = "") -> list[Path]:
    """Save every figure as ``{prefix}{name}.png`` in ``directory``; return the paths.

    Names are :data:`FIGURE_NAMES` (``paths``, ``reach_error``, ``sync_error``, ``storage``,
    ``joints``, ``speed``). Each file is written to a temporary sibling and moved into place
    with ``os.replace``, so a file is either complete or absent. ``system`` is passed to
    :func:`plot_paths` for the stick figures; without it there is no ``speed`` figure
    (:func:`plot_speed` needs the arms for the end-point velocity).
    """
    directory = Path(directory)
    makers: dict[str, Callable[[], Any]] = {
        "paths": lambda: plot_paths(trajs, system=system),
        "paths_side": lambda: plot_side_paths(trajs, system=system),
        "reach_error": lambda: plot_reach_errors(trajs),
        "sync_error": lambda: plot_sync_errors(trajs),
        "storage": lambda: plot_storage(trajs),
        "joints": lambda: plot_joints(trajs),
        "speed": lambda: plot_speed(trajs, system),
    }
    spatial = next(iter(_as_dict(trajs).values())).x_left.shape[1] == 3
    names = [n for name in FIGURE_NAMES
             for n in ((name, "paths_side") if name == "paths" and spatial else (name,))]
    out = []
    for name in names:
        if name == "speed" and system is None:
            continue
        fig = makers[name]()
        path = directory / f"{prefix}{name}.png"
        try:
            atomic_savefig(fig, path)
        finally:
            fig.clear()  # pyplot never knew this figure: clearing it frees its artists
        out.append(path)
    return out


def save_figure(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as PNG at ``path`` atomically (its folder must exist), then clear it."""
    path = Path(path)
    try:
        atomic_savefig(fig, path)
    finally:
        fig.clear()  # pyplot never knew this figure: clearing it frees its artists
    return path


def atomic_savefig(fig: Any, path: Path) -> None:
    """``fig`` as PNG at ``path``, written atomically.

    A figure with fixed-aspect axes gets a second layout pass first, which settles them (a
    draw costs about 0.3 s on a 2-core machine, so the others go without).
    """
    if any(ax.get_aspect() != "auto" for ax in fig.axes):
        fig.draw_without_rendering()
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=DPI))


__all__ = ["plot_joints", "plot_paths", "plot_reach_errors", "plot_side_paths", "plot_speed",
           "plot_storage", "plot_sync_errors", "save_figure", "save_figures"]
