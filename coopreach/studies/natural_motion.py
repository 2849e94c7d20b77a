"""The report's "Humanlike motion" section: SPEC §6.5's measures compared across couplings.

Every deck scenario of the report (the planar pairs; the robots' 3-D runs are left out) is
run with every coupling of :data:`coopreach.scenarios.COUPLINGS` for :data:`T_FINAL`,
sampled every :data:`DT_OUT` (finer than the report's 10 ms: the redundant pair's speed
peaks 6 ms after the start). :func:`measure_couplings` gives each run's
:class:`~coopreach.analysis.natural_motion.NaturalMotion` of both arms, :func:`table` the Markdown
table, and :func:`report_section` the section with one speed figure per scenario
(:func:`coopreach.plotting.plot_speed`: the speeds and their minimum-jerk profiles).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .. import scenarios
from ..analysis.natural_motion import (
    SPEED_THRESHOLD,
    NaturalMotion,
    natural_motion_metrics,
    trajectory_natural_motion,
)
from ..exceptions import OptionalDependencyError
from ..trajectory import Trajectory

DT_OUT = 1e-3
"""Output period of the section's runs [s]: at 10 ms the redundant pair's early speed peak
is under-resolved (:data:`coopreach.analysis.natural_motion.MIN_RISE_SAMPLES`)."""
T_FINAL = 5.0
"""Duration of the section's runs [s]: every deck movement settles below 5 % of its peak
speed within 2.5 s (the longest, the heavy left arm under the joint spring, at 2.44 s)."""
FIGURE = "speed_couplings.png"
TIE = 0.01
"""Couplings whose worse-arm minimum-jerk distance is within this fraction of the best tie."""
"""The section's figure in ``figures/SCENARIO/``: one speed panel per coupling."""

Measured = dict[str, tuple[Trajectory, dict[str, NaturalMotion]]]
"""``{coupling: (trajectory, {"left": ..., "right": ...})}`` of one scenario."""


def deck_scenarios(names: Sequence[str]) -> list[str]:
    """The planar deck scenarios among ``names``, in order, each once."""
    return [n for n in dict.fromkeys(names) if not scenarios.get(n).robot]


def measure_couplings(name: str, t_final: float = T_FINAL, dt_out: float = DT_OUT,
                      progress: Callable[[str], Any] | None = None) -> Measured:
    """Run scenario ``name`` with every coupling and measure both arms.

    Parameters
    ----------
    t_final : float
        Duration [s].
    dt_out : float
        Output period [s]; the measures' times are sample times.
    """
    sc = scenarios.get(name)
    out: Measured = {}
    for coupling in scenarios.COUPLINGS:
        if progress:
            progress(f"{name} [{coupling}] (humanlike motion)")
        traj = sc.simulate(coupling, t_final=t_final, dt_out=dt_out)
        out[coupling] = (traj, trajectory_natural_motion(sc.system, traj))
    return out


def _pair(a: float, b: float, fmt: str) -> str:
    return " / ".join("undefined" if not math.isfinite(v) else fmt.format(v) for v in (a, b))


def table(measured: Mapping[str, Measured]) -> str:
    """A Markdown table: one row per scenario and coupling, left / right in each cell."""
    lines = ["| scenario | coupling | straightness L / R | speed symmetry L / R | "
             "min-jerk distance L / R | t_move L / R [s] | peak speed L / R [m/s] |",
             "|---|---|---|---|---|---|---|"]
    for name, runs in measured.items():
        for coupling, (_, m) in runs.items():
            left, right = m["left"], m["right"]
            cells = [_pair(left.straightness, right.straightness, "{:.3f}"),
                     _pair(left.speed_symmetry, right.speed_symmetry, "{:.3f}"),
                     _pair(left.min_jerk_distance, right.min_jerk_distance, "{:.2f}"),
                     _pair(left.t_move, right.t_move, "{:.2f}"),
                     _pair(left.peak_speed, right.peak_speed, "{:.2f}")]
            lines.append(f"| `{name}` | {coupling} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _notes(measured: Mapping[str, Measured]) -> list[str]:
    """One line per arm whose measures are undefined or imprecise, saying why."""
    return [f"- `{name}` [{coupling}], {side} arm: undefined, {m.note}."
            for name, runs in measured.items() for coupling, (_, ms) in runs.items()
            for side, m in ms.items() if m.note] + [
        f"- `{name}` [{coupling}], {side} arm: {m.warning}."
        for name, runs in measured.items() for coupling, (_, ms) in runs.items()
        for side, m in ms.items() if m.warning]


def _findings(measured: Mapping[str, Measured]) -> list[str]:
    """Per scenario: the range of each measure over couplings and the closest coupling."""
    out = []
    for name, runs in measured.items():
        ms = [(c, m) for c, (_, arms) in runs.items() for m in arms.values() if not m.note]
        if not ms:
            continue
        sym = [m.speed_symmetry for _, m in ms]
        straight = [m.straightness for _, m in ms]
        worse = {c: max((m.min_jerk_distance for m in arms.values() if not m.note),
                        default=math.inf) for c, (_, arms) in runs.items()}
        low = min(worse.values())
        best = [f"`{c}`" for c, v in worse.items() if v <= low * (1 + TIE) + 1e-12]
        out.append(f"- `{name}`: speed symmetry {min(sym):.3f} to {max(sym):.3f} and "
                   f"straightness {min(straight):.3f} to {max(straight):.3f} over the "
                   f"couplings and arms; closest to minimum jerk (smallest worse-arm "
                   f"distance, {low:.2f}): {', '.join(best)}"
                   f"{' (equal to 1 %)' if len(best) > 1 else ''}.")
    return out


def _earliest_peak(measured: Mapping[str, Measured]) -> float:
    """The earliest t_peak of all runs and arms [s]."""
    return min((m.t_peak for runs in measured.values() for _, ms in runs.values()
                for m in ms.values() if math.isfinite(m.t_peak)), default=math.nan)


def _early_peak(measured: Mapping[str, Measured]) -> list[str]:
    """A sentence on the largest symmetry of all runs, when every run peaks early."""
    sym = [m.speed_symmetry for runs in measured.values() for _, ms in runs.values()
           for m in ms.values() if not m.note]
    if not sym or max(sym) >= 0.4:
        return []
    return [f"- Every measured movement peaks early (largest speed symmetry {max(sym):.3f}, "
            "minimum jerk 0.5): the task-space PD law started at rest applies its full spring "
            "force at t = 0, so the acceleration jumps there, the speed rises at once to an "
            "early peak and then decays slowly, unlike a human reach's bell; no coupling "
            "changes that."]


def _figures(out: Path, measured: Mapping[str, Measured]) -> list[str]:
    """Write one speed figure per scenario; the Markdown image lines (none without mpl)."""
    from ..plotting.figures import plot_speed, save_figure

    lines = []
    for name, runs in measured.items():
        path = out / "figures" / name / FIGURE
        try:
            fig = plot_speed({c: traj for c, (traj, _) in runs.items()},
                             scenarios.get(name).system)
        except OptionalDependencyError:
            return []
        path.parent.mkdir(parents=True, exist_ok=True)
        save_figure(fig, path)
        lines.append(f"![{name} speed]({path.relative_to(out).as_posix()})")
    return lines


def report_section(out: str | os.PathLike[str], names: Sequence[str],
                   t_final: float | None = None,
                   progress: Callable[[str], Any] | None = None, plots: bool = True
                   ) -> tuple[list[str], dict[str, dict[str, float]]]:
    """The section's Markdown lines and its summary ``{"SCENARIO [COUPLING]": metrics}``.

    Parameters
    ----------
    out : path
        The report's folder; figures go to ``out/figures/SCENARIO/`` (:data:`FIGURE`).
    names : sequence of str
        Scenarios; only the planar deck ones are measured (:func:`deck_scenarios`).
    t_final : float, optional
        Duration of every run [s] (a quick check); ``None`` runs :data:`T_FINAL`.
    plots : bool
        Write the speed figures (default) or none.
    """
    out = Path(out)
    duration = T_FINAL if t_final is None else t_final
    measured = {name: measure_couplings(name, duration, DT_OUT, progress)
                for name in deck_scenarios(names)}
    if not measured:
        return [], {}
    summary = {f"{name} [{c}]": natural_motion_metrics(m)
               for name, runs in measured.items() for c, (_, m) in runs.items()}
    lines = [
        "## Humanlike motion (SPEC §6.5)", "",
        "How natural is each end point's movement? A minimum-jerk reach (Flash & Hogan 1985) "
        "scores straightness 0, speed symmetry 0.5 and minimum-jerk distance 0. The movement "
        f"runs from its onset t_on to its offset t_off, where the speed ‖J(q) v‖ rises above "
        f"and finally stays below {SPEED_THRESHOLD:.0%} of its peak; t_move = t_off − t_on. "
        "Straightness: largest distance from the chord x(t_on) → x(t_off) ÷ chord; speed "
        "symmetry: (t_peak − t_on) / t_move; minimum-jerk distance: RMS(speed − minimum-jerk "
        "speed) ÷ minimum-jerk peak, the reference being the minimum-jerk movement with the "
        f"same {SPEED_THRESHOLD:.0%} onset and offset and the same chord "
        f"(`coopreach.analysis.natural_motion`). Each run lasts {duration:g} s and is sampled "
        f"every {DT_OUT * 1e3:g} ms (the runs above record the same measures in their "
        "summary.json at 10 ms, less precisely); times are sample times, so the symmetry "
        f"is good to about 2.5 · {DT_OUT:g} s / t_move. The earliest speed peak comes "
        f"{_earliest_peak(measured) * 1e3:.1f} ms after the start.",
        "", table(measured), "", *_notes(measured), *_findings(measured),
        *_early_peak(measured), "",
        *(_figures(out, measured) if plots else []), ""]
    return lines, summary


__all__ = ["deck_scenarios", "measure_couplings", "report_section", "table"]
