r"""The delay results of issue 13: where seed 000's delayed spring is stable, in simulation.

Seed 000's mirror spring (P+d) is run across a constant delay T each way with the joint
damping scaled, K_d = s·diag(4, 1) N·m·s/rad, and each run is classified (:func:`classify`).
The verdicts are set beside two boundaries in s:

* the exact one, s*(T) of :func:`coopreach.delays.boundary.exact_damping_boundary` on the pair
  linearised at the undelayed equilibrium (:func:`seed000_pair`);
* the sufficient one of SPEC §6.1, 4 b_L b_R > k_c² (2T)², i.e. s > k_c·2T / (2 b) = 20 T
  with k_c = 20 N·m/rad and b = 1 N·m·s/rad the smallest damping at s = 1.

:func:`stability_map` and :func:`plot_stability_map` give the map,
:func:`tolerated_delay_table` the largest delay the deck's gains (s = 1) tolerate, and
:func:`velocity_delay_table` the cost of a delay on the velocity coupling of seed 001's
heavy-left pair.

>>> from coopreach import delay_study
>>> record = delay_study.stability_map([0.05], [0.5, 1.0], t_final=10.0)  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import scenarios
from ..delays import boundary as delay_boundary
from ..exceptions import SimulationDiverged

SEED000 = "planar2-shared-base"
"""Seed 000's scenario (mirror spring, K_p = 40 I, K_d = diag(4, 1), K_c = 20 I)."""
SEED001_HEAVY_LEFT = "planar2-shoulders-heavy-left"
"""Seed 001's heavy-left pair, run with the velocity coupling."""
KC = 20.0
"""Seed 000's coupling stiffness K_c = K_p λ = 40 · 0.5 [N·m/rad]."""
SIGN = -1.0
"""Seed 000's sign map S = −I (mirror)."""
KD_UNIT = np.diag([4.0, 1.0])
"""Seed 000's joint damping at scale s = 1 [N·m·s/rad]."""

CONVERGED_SYNC = 0.05
"""Final ``‖q_L + q_R‖`` below which a decaying run counts as converged [rad]: under a third
of the initial 0.17 rad, so a run still far from synchrony is not called converged."""
CONVERGED_REACH = 0.05
"""Final reach error below which a decaying run counts as converged [m] (initial ≈ 0.5 m)."""
FLOOR_SYNC = 1e-6
"""Sync error below which its trend is not judged [rad]: at ~1e-9 the integrator's
tolerances, not the dynamics, set the wiggles."""
FLOOR_REACH = 1e-6
"""Reach error below which its trend is not judged [m] (as :data:`FLOOR_SYNC`)."""
DECAY_RATIO = 0.9
"""Peak over the last window / peak over the window before it, below which an error is
decreasing [-]: the slowest converged runs of the map decay at Re λ ≈ −0.09 1/s, a factor
0.8 over a 2.5 s window."""
GROWTH_RATIO = 1.0
"""Peak ratio (as :data:`DECAY_RATIO`) above which an error is growing [-]."""
WINDOW_FRACTION = 0.25
"""Each of the two compared windows is this fraction of ``t_final`` [-]."""

VERDICTS = ("converged", "undecided", "growing", "diverged")
"""The classes of :func:`classify`, from best to worst."""


@dataclass(frozen=True, eq=False)
class StabilityMap:
    """Verdicts of seed 000's delayed spring over delays and damping scales.

    Attributes
    ----------
    delays : ndarray, shape (m,)
        Delay T each way [s].
    scales : ndarray, shape (k,)
        Damping scales s [-]: K_d = s·diag(4, 1) N·m·s/rad.
    verdicts : ndarray of str, shape (m, k)
        One of :data:`VERDICTS` per (T, s).
    final_sync : ndarray, shape (m, k)
        Final ``‖q_L + q_R‖`` [rad]; NaN where the run diverged.
    final_reach : ndarray, shape (m, k)
        Final reach error, the larger of the two arms [m]; NaN where the run diverged.
    rate : ndarray, shape (m, k)
        Real part of the rightmost root of the linearised pair [1/s]: the linear prediction
        (> 0 unstable).
    exact : ndarray, shape (m,)
        The exact boundary s*(T) [-].
    sufficient : ndarray, shape (m,)
        The sufficient scale 20 T of SPEC §6.1 [-].
    t_final : float
        Length of each run [s].
    """

    delays: np.ndarray
    scales: np.ndarray
    verdicts: np.ndarray
    final_sync: np.ndarray
    final_reach: np.ndarray
    rate: np.ndarray
    exact: np.ndarray
    sufficient: np.ndarray
    t_final: float

    def agrees_with_exact(self) -> np.ndarray:
        """Boolean (m, k): converged above s*(T), growing or diverged below it."""
        above = self.scales[None, :] > self.exact[:, None]
        good = self.verdicts == "converged"
        bad = (self.verdicts == "growing") | (self.verdicts == "diverged")
        return np.where(above, good, bad)

    def rows(self) -> list[tuple[float, float, str, float, float]]:
        """``(T, s, verdict, s*(T), sufficient s)`` for every cell, delay-major."""
        return [(float(T), float(s), str(self.verdicts[i, j]), float(self.exact[i]),
                 float(self.sufficient[i]))
                for i, T in enumerate(self.delays) for j, s in enumerate(self.scales)]


def seed000_pair() -> tuple[Any, delay_boundary.LinearPair]:
    """Seed 000's scenario and its pair linearised at the undelayed mirror run's end.

    Returns
    -------
    tuple
        ``(scenario, LinearPair)``; the pair's damping is K_d at s = 1, K_c = 20 I, S = −I.
    """
    sc = scenarios.get(SEED000)
    traj = sc.simulate("mirror")
    q_eq = sc.system.join(traj.q_left[-1], traj.q_right[-1], "q")
    return sc, delay_boundary.linearised_pair(sc.system, q_eq, sc.Kp, sc.Kd, KC, SIGN)


def _window_peaks(t: np.ndarray, e: np.ndarray, t_final: float) -> tuple[float, float]:
    w = WINDOW_FRACTION * t_final
    last = e[t >= t_final - w]
    before = e[(t >= t_final - 2 * w) & (t < t_final - w)]
    return float(np.max(before)), float(np.max(last))


def classify(traj: Any, t_final: float) -> str:
    """The verdict of one run: ``converged``, ``growing`` or ``undecided``.

    ``growing``: the peak sync error ``‖q_L − S q_R‖`` or reach error over the last
    ``WINDOW_FRACTION · t_final`` exceeds :data:`GROWTH_RATIO` × its peak over the window
    before (errors under their floors excepted). ``converged``: both are decreasing
    (ratio below :data:`DECAY_RATIO`, or under their floors) and end below
    :data:`CONVERGED_SYNC` and :data:`CONVERGED_REACH`. Anything else is ``undecided``.
    A run that raised :class:`~coopreach.exceptions.SimulationDiverged` is ``diverged``
    (decided by the caller).

    Parameters
    ----------
    traj : Trajectory
        The run.
    t_final : float
        Its length [s].

    Returns
    -------
    str
        One of :data:`VERDICTS`.
    """
    t = np.asarray(traj.t)
    sync = traj.sync_error()
    reach = np.maximum(traj.reach_error("left"), traj.reach_error("right"))
    if not (np.all(np.isfinite(sync)) and np.all(np.isfinite(reach))):
        return "diverged"
    trends = []
    for e, floor in ((sync, FLOOR_SYNC), (reach, FLOOR_REACH)):
        before, last = _window_peaks(t, e, t_final)
        if last < floor:
            trends.append("decreasing")
        elif last > GROWTH_RATIO * before:
            trends.append("growing")
        elif last < DECAY_RATIO * before:
            trends.append("decreasing")
        else:
            trends.append("flat")
    if "growing" in trends:
        return "growing"
    if (trends == ["decreasing", "decreasing"] and sync[-1] < CONVERGED_SYNC
            and reach[-1] < CONVERGED_REACH):
        return "converged"
    return "undecided"


def run_delayed(sc: Any, T: float, scale: float, t_final: float,
                coupling: str = "mirror") -> tuple[str, Any]:
    """Run ``sc`` with delay ``T`` each way and K_d = ``scale`` × ``sc.Kd``; classify it.

    Returns
    -------
    tuple
        ``(verdict, trajectory or None)``; None when the run diverged.
    """
    sc2 = dataclasses.replace(sc, delay_left=T, delay_right=T, Kd=scale * np.asarray(sc.Kd))
    try:
        traj = sc2.simulate(coupling, t_final=t_final, enforce_theorem=False)
    except SimulationDiverged:
        return "diverged", None
    return classify(traj, t_final), traj


def stability_map(delays: Sequence[float], scales: Sequence[float], t_final: float = 20.0,
                  pair: delay_boundary.LinearPair | None = None) -> StabilityMap:
    """Simulate seed 000's delayed mirror spring on a grid of delays and damping scales.

    Parameters
    ----------
    delays : sequence of float
        Delays T each way [s], > 0.
    scales : sequence of float
        Damping scales s [-], > 0: K_d = s·diag(4, 1) N·m·s/rad.
    t_final : float
        Length of each run [s] (~1 s of computing per 20 s run; diverging runs cost more).
    pair : LinearPair, optional
        Seed 000's linearised pair (:func:`seed000_pair`), if already at hand.

    Returns
    -------
    StabilityMap
        Verdicts, final errors, linear rates and both boundaries.
    """
    if pair is None:
        sc, pair = seed000_pair()
    else:
        sc = scenarios.get(SEED000)
    delays = np.asarray(delays, dtype=float)
    scales = np.asarray(scales, dtype=float)
    shape = (len(delays), len(scales))
    verdicts = np.empty(shape, dtype=object)
    final_sync, final_reach, rate = (np.full(shape, np.nan) for _ in range(3))
    exact = np.array([delay_boundary.exact_damping_boundary(*pair.matrices, T, T).critical
                      for T in delays])
    sufficient = np.array([delay_boundary.sufficient_scale(pair, T, T) for T in delays])
    for i, T in enumerate(delays):
        for j, s in enumerate(scales):
            verdict, traj = run_delayed(sc, float(T), float(s), t_final)
            verdicts[i, j] = verdict
            if traj is not None:
                final_sync[i, j] = traj.sync_error()[-1]
                final_reach[i, j] = max(traj.final_reach_error("left"),
                                        traj.final_reach_error("right"))
            root = delay_boundary.rightmost_roots(*pair.matrices, T, T, s=s, count=1)[0]
            rate[i, j] = float(np.real(root))
    return StabilityMap(delays, scales, verdicts.astype(str), final_sync, final_reach, rate,
                        exact, sufficient, float(t_final))


def cell_edges(v: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres ``v`` (midpoints; the ends mirrored)."""
    if len(v) == 1:
        return np.array([v[0] * 0.5, v[0] * 1.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def plot_stability_map(record: StabilityMap, path: str | os.PathLike[str],
                       pair: delay_boundary.LinearPair | None = None) -> Path:
    """Draw the verdicts (delay × damping scale) with the exact and sufficient boundaries.

    Parameters
    ----------
    record : StabilityMap
        From :func:`stability_map`; its delays and scales sorted ascending.
    path : str or os.PathLike
        The PNG to write.
    pair : LinearPair, optional
        Seed 000's linearised pair: with it, s*(T) is drawn on a fine grid of T; without it,
        through the record's delays.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    from ..plotting.figures import atomic_savefig, new_figure

    fig, axes = new_figure(width=9.5, height=5.0)
    ax = axes[0, 0]
    colours = ["#4daf4a", "#bdbdbd", "#ff7f00", "#e41a1c"]
    code = np.vectorize(VERDICTS.index)(record.verdicts).astype(float)
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(len(VERDICTS) + 1) - 0.5, cmap.N)
    ax.pcolormesh(cell_edges(record.delays), cell_edges(record.scales), code.T, cmap=cmap,
                  norm=norm, edgecolors="white", linewidth=0.5)
    lo, hi = cell_edges(record.delays)[[0, -1]]
    if pair is not None:
        T_fine = np.linspace(max(lo, 1e-3), hi, 60)
        s_fine = [delay_boundary.exact_damping_boundary(*pair.matrices, T, T).critical
                  for T in T_fine]
    else:
        T_fine, s_fine = record.delays, record.exact
    ax.plot(T_fine, s_fine, "k-", lw=2, label="exact boundary s*(T)")
    T_line = np.linspace(lo, hi, 2)
    slope = record.sufficient[0] / record.delays[0]
    ax.plot(T_line, slope * T_line, "k--", lw=1.5, label=f"sufficient s = {slope:g} T")
    ax.set_ylim(*cell_edges(record.scales)[[0, -1]])
    ax.set_xlim(lo, hi)
    ax.set_xlabel("delay T each way [s]")
    ax.set_ylabel("damping scale s [-]  (K_d = s·diag(4, 1) N·m·s/rad)")
    ax.set_title(f"Seed 000 mirror spring across a delay: {record.t_final:g} s runs")
    handles = [Patch(color=c, label=v) for c, v in zip(colours, VERDICTS, strict=True)]
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    path = Path(path)
    atomic_savefig(fig, path)
    return path


def tolerated_delay_table(delays: Sequence[float] = (0.05, 0.1, 0.2, 0.5, 1.0),
                          t_final: float = 60.0,
                          pair: delay_boundary.LinearPair | None = None) -> dict[str, Any]:
    """The largest delay seed 000's gains as given (s = 1) tolerate, three ways.

    Parameters
    ----------
    delays : sequence of float
        Delays each way simulated at s = 1 [s].
    t_final : float
        Length of each run [s]: at T = 1 s the slowest root is Re λ = −0.025 1/s, so 20 s
        leaves the trend undecided and 60 s shows it.
    pair : LinearPair, optional
        Seed 000's linearised pair (:func:`seed000_pair`).

    Returns
    -------
    dict
        ``sufficient_s`` (SPEC §6.1's limit b/k_c [s]), ``exact_s`` (the smallest T with
        s*(T) = 1 [s]; ``inf`` if none), ``max_exact_scale`` (sup over T of s*(T),
        :func:`~coopreach.delays.boundary.delay_independent_scale` [-]),
        ``max_exact_scale_grid`` (the largest s*(T) on ``delays`` [-]) and ``simulated``
        (``[(T, verdict), ...]`` at s = 1).
    """
    if pair is None:
        sc, pair = seed000_pair()
    else:
        sc = scenarios.get(SEED000)
    tolerated = delay_boundary.largest_tolerated_delay(pair, 1.0)
    s_grid = [delay_boundary.exact_damping_boundary(*pair.matrices, T, T).critical
              for T in delays]
    simulated = [(float(T), run_delayed(sc, float(T), 1.0, t_final)[0]) for T in delays]
    return {"sufficient_s": tolerated.sufficient, "exact_s": tolerated.exact,
            "max_exact_scale": delay_boundary.delay_independent_scale(pair),
            "max_exact_scale_grid": float(max(s_grid)), "simulated": simulated}


VELOCITY_METRICS = ("sync_error_max_rad", "sync_error_integral_rad_s",
                    "settle_time_1mm_left_s", "settle_time_1mm_right_s")
"""The :meth:`~coopreach.trajectory.Trajectory.metrics` keys of :func:`velocity_delay_table`."""


def velocity_delay_table(delays: Sequence[float] = (0.0, 0.05, 0.2, 1.0),
                         t_final: float | None = None) -> list[dict[str, Any]]:
    """Velocity coupling on seed 001's heavy-left pair across a delay T each way.

    Parameters
    ----------
    delays : sequence of float
        Delays each way [s], ≥ 0.
    t_final : float, optional
        Length of each run [s]; the scenario's own by default.

    Returns
    -------
    list of dict
        Per delay: ``delay_s``, ``verdict`` (as :func:`classify`) and the
        :data:`VELOCITY_METRICS` (NaN where the run diverged).
    """
    sc = scenarios.get(SEED001_HEAVY_LEFT)
    t_final = float(sc.t_final if t_final is None else t_final)
    rows = []
    for T in delays:
        sc2 = dataclasses.replace(sc, delay_left=float(T), delay_right=float(T))
        row: dict[str, Any] = {"delay_s": float(T)}
        try:
            traj = sc2.simulate("velocity", t_final=t_final, enforce_theorem=False)
        except SimulationDiverged:
            row["verdict"] = "diverged"
            row.update({k: float("nan") for k in VELOCITY_METRICS})
        else:
            row["verdict"] = classify(traj, t_final)
            m = traj.metrics()
            row.update({k: float(m[k]) for k in VELOCITY_METRICS})
        rows.append(row)
    return rows


SWEEP_METRIC = "sync_error_final_rad"
"""What the sweep's heat map shows: the final ‖q_L + q_R‖ [rad] (small where the pair
converged; diverged runs are blank cells labelled with their error)."""


def sweep_spec(delays: Sequence[float], scales: Sequence[float], t_final: float = 20.0
               ) -> dict[str, Any]:
    """The sweep description of the stability map.

    Seed 000's mirror spring over ``delay`` (each way) × ``Kd_scale``, with the theorem's
    condition waived.
    """
    return {"sweep": {"scenario": SEED000, "mode": "grid",
                      "description": "seed 000 mirror spring: delay each way x damping scale"},
            "grid": {"delay": [float(T) for T in delays],
                     "Kd_scale": [float(s) for s in scales]},
            "fixed": {"coupling": "mirror"},
            "run": {"t_final": float(t_final), "enforce_theorem": False, "chunk_size": 4}}


def sweep_stability_map(out: str | os.PathLike[str], delays: Sequence[float],
                        scales: Sequence[float], t_final: float = 20.0,
                        workers: int | None = None, pair: Any = None) -> Path:
    """Run the stability map as a sweep into ``out``; return its heat map's PNG path.

    The sweep is :func:`coopreach.sweep.run_sweep`'s; the heat map of :data:`SWEEP_METRIC`
    has the exact boundary s*(T) and the sufficient bound s = 20 T drawn on it.

    Resuming reuses finished chunks, as every sweep does.
    """
    import matplotlib

    if "matplotlib.pyplot" not in __import__("sys").modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..files.atomic import atomic_write
    from ..sweep import run_sweep
    from ..sweep.heatmap import plot_heatmap

    out = Path(out)
    results = run_sweep(sweep_spec(delays, scales, t_final), out, workers=workers,
                        progress=False)
    if pair is None:
        _, pair = seed000_pair()
    fig = plot_heatmap(results, SWEEP_METRIC, "delay", "Kd_scale")
    ax = fig.axes[0]
    xs, ys = np.asarray(sorted(delays), float), np.asarray(sorted(scales), float)
    T_fine = np.linspace(xs[0], xs[-1], 60)
    s_exact = np.array([delay_boundary.exact_damping_boundary(*pair.matrices, T, T).critical
                        for T in T_fine])
    # the heat map's axes are grid indices: map values onto them
    ix = np.interp(T_fine, xs, np.arange(len(xs)))
    ax.plot(ix, np.interp(s_exact, ys, np.arange(len(ys))), "w-", lw=2.5,
            label="exact boundary s*(T)")
    ax.plot(ix, np.interp(20.0 * T_fine, ys, np.arange(len(ys)), right=np.nan), "w--",
            lw=2, label="sufficient s = 20 T")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.6)
    path = out / f"stability-map-{SWEEP_METRIC}.png"
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=130)
    plt.close(fig)
    atomic_write(path, lambda fh: fh.write(buf.getvalue()))
    return path


REPORT_DELAYS = (0.02, 0.05, 0.1, 0.2)
"""Delays each way of the report's stability map [s]."""
REPORT_SCALES = (0.2, 0.3, 0.4, 0.6, 0.75, 0.9, 1.2)
"""Damping scales of the report's map [-]: both sides of s*(T) at every delay."""


def report_section(out: str | os.PathLike[str],
                   progress: Callable[[str], Any] | None = None, plots: bool = True
                   ) -> list[str]:
    """The report's "Coupling across a delay" section (Markdown lines); writes its figure.

    ``plots=False``: no figure, and no image line.
    Runs the stability map on :data:`REPORT_DELAYS` × :data:`REPORT_SCALES` (20 s runs), the
    tolerated-delay table and the velocity table; about 2 minutes on one core.
    """
    out = Path(out)
    if progress:
        progress("delays: stability map")
    record = stability_map(REPORT_DELAYS, REPORT_SCALES)
    png = (plot_stability_map(record, out / "figures" / "delays" / "stability_map.png")
           if plots else None)
    if progress:
        progress("delays: tolerated delay, velocity coupling")
    tol = tolerated_delay_table()
    vel = velocity_delay_table()
    agree = record.agrees_with_exact()
    lines = ["## Coupling across a delay (SPEC §6.1)", "",
             "Seed 000's mirror spring as P+d across a constant delay T each way, K_d = "
             "s·diag(4, 1) N·m·s/rad: each cell is a 20 s run; the exact boundary s*(T) comes "
             "from the linearised pair's characteristic equation (imaginary-axis crossings, "
             "no simulation, `coopreach.delays.boundary`), the sufficient bound from "
             "4 b_L b_R > k_c² (T_LR + T_RL)², i.e. s > 20 T.", "",
             f"Simulated verdicts agree with the exact boundary in {int(agree.sum())} of "
             f"{agree.size} cells.", "",
             "| T [s] | exact s* | sufficient s | converged at s | diverged or growing at s |",
             "|---|---|---|---|---|"]
    for i, T in enumerate(record.delays):
        conv = [f"{s:g}" for j, s in enumerate(record.scales)
                if record.verdicts[i, j] == "converged"]
        bad = [f"{s:g}" for j, s in enumerate(record.scales)
               if record.verdicts[i, j] in ("diverged", "growing")]
        lines.append(f"| {T:g} | {record.exact[i]:.4f} | {record.sufficient[i]:.2f} | "
                     f"{', '.join(conv) or '-'} | {', '.join(bad) or '-'} |")
    exact = tol["exact_s"]
    lines += ["", *([f"![stability map]({png.relative_to(out).as_posix()})", ""] if png else []),
              f"**The deck's own gains (s = 1)** tolerate a delay of {tol['sufficient_s']:g} s "
              f"by the sufficient condition, and "
              f"{'any constant delay' if not np.isfinite(exact) else f'{exact:.4g} s'} "
              f"exactly (the largest s*(T) over all T is {tol['max_exact_scale']:.4f} < 1); "
              "simulated at s = 1: " + ", ".join(f"T = {T:g} s {v}" for T, v in
                                               tol["simulated"]) + ".", "",
              "**Velocity coupling across a delay** (seed 001, left arm x5):", "",
              "| T [s] | verdict | max sync error [rad] | ∫ sync error [rad·s] | "
              "settle 1 mm L / R [s] |", "|---|---|---|---|---|"]
    for r in vel:
        lines.append(f"| {r['delay_s']:g} | {r['verdict']} | {r['sync_error_max_rad']:.4f} | "
                     f"{r['sync_error_integral_rad_s']:.4f} | "
                     f"{r['settle_time_1mm_left_s']:.2f} / {r['settle_time_1mm_right_s']:.2f} |")
    return lines + [""]


__all__ = ["StabilityMap", "classify", "plot_stability_map", "report_section", "run_delayed",
           "seed000_pair", "stability_map", "sweep_spec", "sweep_stability_map",
           "tolerated_delay_table", "velocity_delay_table"]
