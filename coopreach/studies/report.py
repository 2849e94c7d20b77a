"""``coopreach reproduce``: every experiment of both decks, and a Markdown report.

Each experiment runs one scenario with several couplings, writes every run's results, a
comparison figure set, and a table; the report answers the decks' claims in numbers: does
coupling help when the arms differ, and does the redundant pair end mirror-symmetric?
A section "Humanlike motion" compares the natural-motion measures of SPEC §6.5 across every
coupling of the deck scenarios (:mod:`coopreach.studies.natural_motion`). The full report also
has "Coupling across a delay" (:mod:`coopreach.studies.delay`), "As the robot would see it"
(:mod:`coopreach.studies.robots`) and the camera study (:mod:`coopreach.studies.camera`: the
miscalibrated camera's stability bound, its convergence map, pixel noise and latency). A
last section,
"Carrying together", runs every carrying scenario (:mod:`coopreach.carry`) and tabulates its
constraint drift, energy balance, statics, tracking and internal force. Every run's row in
``report.json`` holds SPEC §5's metrics and the natural-motion measures.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import scenarios
from ..budget import check_duration, check_run_size
from ..exceptions import CoopreachError
from ..files.atomic import atomic_write
from ..results.run_folder import (
    check_run_folder,
    run_folder_name,
    run_metrics,
    save_plots,
    write_json,
    write_run,
)
from ..trajectory import Trajectory

DT_OUT = 0.01
"""Output period of every run of the report [s] (the text says "samples every 10 ms")."""
MIRROR_SYMMETRY_TOLERANCE_RAD = 1e-6
"""The pair ends mirror-symmetric when ‖q_L − S q_R‖ at the end is below this: the runs
settle to 1e-9 m and integrate to rtol 1e-10, so a symmetric end state is far below it."""


@dataclass(frozen=True)
class Experiment:
    """One deck experiment: a scenario run with several couplings."""

    title: str
    scenario: str
    couplings: tuple[str, ...]
    question: str


EXPERIMENTS = (
    Experiment("Seed 000: cooperative reaching on a shared base", "planar2-shared-base",
               ("mirror", "joint", "none"),
               "Does the mirror spring bring both arms to the target with q_L = -q_R?"),
    Experiment("Seed 001: non-redundant pair, equal arms", "planar2-shoulders",
               ("none", "velocity", "output"),
               "With equal arms and mirrored starts, coupling has nothing to correct."),
    Experiment("Seed 001: non-redundant pair, left arm x5", "planar2-shoulders-heavy-left",
               ("none", "velocity", "output"),
               "Does coupling help when the arms differ, and by how much?"),
    Experiment("Seed 001: redundant pair, equal arms", "planar4-shoulders",
               ("none", "velocity", "output"),
               "With equal arms and mirrored starts, coupling has nothing to correct."),
    Experiment("Seed 001: redundant pair, left arm x2", "planar4-shoulders-heavy-left",
               ("none", "velocity", "output"),
               "Does coupling help, and does the redundant pair end mirror-symmetric?"),
)

COLUMNS = (
    ("coupling", "coupling", "{}"),
    ("final error L / R [m]", ("final_error_left_m", "final_error_right_m"), "{:.2e}"),
    ("settle 1 mm L / R [s]", ("settle_time_1mm_left_s", "settle_time_1mm_right_s"), "{:.2f}"),
    ("settle 0.1 mm L / R [s]", ("settle_time_0p1mm_left_s", "settle_time_0p1mm_right_s"),
     "{:.2f}"),
    ("sync max [rad]", "sync_error_max_rad", "{:.4f}"),
    ("sync integral [rad s]", "sync_error_integral_rad_s", "{:.4f}"),
    ("sync final [rad]", "sync_error_final_rad", "{:.1e}"),
    ("max ΔV [J]", "storage_max_increase_J", "{:.1e}"),
    ("power balance [J]", "power_balance_residual_max_J", "{:.1e}"),
)


def _fmt(fmt: str, value: Any) -> str:
    if isinstance(value, float) and math.isinf(value):
        return "never"
    return fmt.format(value)


def table(rows: list[tuple[str, dict[str, float]]]) -> str:
    """A Markdown table of metrics, one row per coupling."""
    head = "| " + " | ".join(c[0] for c in COLUMNS) + " |"
    sep = "|" + "---|" * len(COLUMNS)
    lines = [head, sep]
    for label, m in rows:
        cells = []
        for _, key, fmt in COLUMNS:
            if key == "coupling":
                cells.append(label)
            elif isinstance(key, tuple):
                cells.append(" / ".join(_fmt(fmt, m[k]) for k in key))
            else:
                cells.append(_fmt(fmt, m[key]))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _change_words(before: float, after: float, what: str) -> str:
    """``lowers WHAT by 35 %``, ``raises WHAT by 40 %``, past doubling ``multiplies WHAT by 200``.

    A rise of 19934 % reads better as a factor (200); a fall is at most 100 %.
    """
    if after >= 2.0 * before:
        return f"multiplies {what} by {after / before:.3g}"
    change = 100.0 * (after - before) / before
    return f"{'lowers' if change < 0 else 'raises'} {what} by {abs(change):.0f} %"


def _maximum_words(base: dict[str, float], m: dict[str, float]) -> str:
    """The maximum's change, or that it is unchanged to the 4 decimals shown."""
    a, b = f"{base['sync_error_max_rad']:.4f}", f"{m['sync_error_max_rad']:.4f}"
    if a == b:
        return f"its maximum unchanged at {a} rad"
    return f"its maximum from {a} to {b} rad"


def verdict(exp: Experiment, rows: dict[str, dict[str, float]], default: str) -> list[str]:
    """Sentences answering the experiment's question from the measured numbers."""
    out = []
    base = rows.get("none")
    for label, m in rows.items():
        if label == "none" or base is None:
            continue
        b_int, c_int = base["sync_error_integral_rad_s"], m["sync_error_integral_rad_s"]
        if b_int > 1e-9:
            out.append(
                f"- `{label}` {_change_words(b_int, c_int, 'the synchronisation-error integral')} "
                f"({b_int:.4f} → {c_int:.4f} rad·s), {_maximum_words(base, m)}; "
                f"final reaching errors {m['final_error_left_m']:.1e} / "
                f"{m['final_error_right_m']:.1e} m (without: {base['final_error_left_m']:.1e} / "
                f"{base['final_error_right_m']:.1e} m); settling to 1 mm "
                f"{_fmt('{:.2f}', m['settle_time_1mm_left_s'])} / "
                f"{_fmt('{:.2f}', m['settle_time_1mm_right_s'])} s (without: "
                f"{_fmt('{:.2f}', base['settle_time_1mm_left_s'])} / "
                f"{_fmt('{:.2f}', base['settle_time_1mm_right_s'])} s)."
            )
        else:
            out.append(f"- without coupling the arms already stay synchronised "
                       f"(integral {b_int:.1e} rad·s); `{label}` changes nothing measurable.")
    for label, m in rows.items():
        sym = m["sync_error_final_rad"] < MIRROR_SYMMETRY_TOLERANCE_RAD
        out.append(f"- `{label}`: the pair ends {'mirror-symmetric' if sym else 'NOT mirrored'}"
                   f" (‖q_L − S q_R‖ = {m['sync_error_final_rad']:.1e} rad at the end, S the "
                   "scenario's mirror map).")
    return out


REDUNDANT_ALPHA = 0.05
"""α of the redundant storage W (001-eq9): small, as the deck asks, so that W ≥ 0."""


def redundancy_lines(sc: Any, trajs: dict[str, Trajectory]) -> list[str]:
    """Final postures, W with α, joint limits and peak torques for redundant arms."""
    import numpy as np

    from ..analysis.limits import limit_report
    from ..analysis.storage import decay_rate, redundant_storage

    system = sc.system
    n, k = system.left.nv, system.task_dim
    if n <= k:
        return []
    kp = float(np.asarray(sc.Kp)[0, 0])
    lines = [f"Redundancy ({n} joints for {k} task coordinates): final postures, the "
             f"storage W = V + α √k_p Δxᵀ (J⁺)ᵀ M q̇ with α = {REDUNDANT_ALPHA} (001-eq9), "
             "and the URDF's limits.", "",
             "| coupling | final q_L [deg] | final q_R [deg] | min W [J] | fitted γ [1/s] | "
             "max W increase [J] | joint-limit violation L / R [rad] | peak abs(τ)/limit L / R |",
             "|---|---|---|---|---|---|---|---|"]
    for label, traj in trajs.items():
        WL, WR = redundant_storage(system, traj, kp, REDUNDANT_ALPHA)
        W = WL + WR + traj.storage_coupling
        lim = limit_report(system, traj)
        lines.append(
            f"| {label} | {np.round(np.degrees(traj.q_left[-1]), 1).tolist()} | "
            f"{np.round(np.degrees(traj.q_right[-1]), 1).tolist()} | {W.min():.3g} | "
            f"{decay_rate(traj.t, W):.3g} | {max(np.diff(W).max(), 0.0):.2e} | "
            f"{lim['joint_limit_violation_left_rad']:.3g} / "
            f"{lim['joint_limit_violation_right_rad']:.3g} | "
            f"{lim['peak_torque_ratio_left']:.2f} / {lim['peak_torque_ratio_right']:.2f} |")
    return lines + [""]


CARRY_COLUMNS = (
    ("drift max [m]", "constraint_drift_max_m", "{:.1e}"),
    ("energy residual [J]", "energy_balance_residual_J", "{:.1e}"),
    ("statics at the hold [N]", "statics_error_hold_N", "{:.1e}"),
    ("statics at the end [N]", "statics_error_final_N", "{:.1e}"),
    ("object final error [m]", "object_final_error_m", "{:.1e}"),
    ("settle 1 mm [s]", "object_settle_time_1mm_s", "{:.2f}"),
    ("internal-force error [N]", "internal_force_error_final_N", "{:.1e}"),
)
"""The carrying table: one row per scenario (keys of its summary.json)."""


def planned_carries(experiments: tuple[Experiment, ...] | None = None,
                    carrying: tuple[str, ...] | None = None) -> list[str]:
    """The carrying scenarios :func:`reproduce` runs.

    ``carrying`` if given; else every registered one when ``experiments`` is ``None`` too,
    and none when only ``experiments`` is given.
    """
    if carrying is not None:
        return list(carrying)
    return scenarios.names("carry") if experiments is None else []


def carry_table(rows: list[tuple[str, dict[str, Any]]]) -> str:
    """A Markdown table of the carrying runs, one row per scenario."""
    lines = ["| scenario | " + " | ".join(c[0] for c in CARRY_COLUMNS) + " |",
             "|" + "---|" * (len(CARRY_COLUMNS) + 1)]
    for name, m in rows:
        cells = []
        for _, key, fmt in CARRY_COLUMNS:
            value = m[key]
            cells.append("not within the run" if isinstance(value, float) and math.isnan(value)
                         else _fmt(fmt, value))
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def carry_section(out: Path, names: list[str], t_final: float | None = None,
                  progress: Callable[[str], Any] | None = None, plots: bool = True
                  ) -> tuple[list[str], dict[str, Any]]:
    """Run the carrying scenarios, write their run folders; the report's lines and summaries.

    Each run folder is ``out/NAME`` (as ``coopreach run NAME`` writes it), with its three
    plots (``plots=False``: none), which the section links.
    """
    from ..carry.results import PLOTS, summary, write_carry_run

    if not names:
        return [], {}
    rows, summaries, images = [], {}, []
    durations = set()
    for name in names:
        sc = scenarios.get(name)
        if progress:
            progress(f"{name} [carrying]")
        traj = sc.simulate(t_final=t_final, dt_out=DT_OUT, info=dict(start=sc.start))
        write_carry_run(out / name, traj, name, plots=plots)
        m = dict(summary(traj, name), statics_error_hold_N=sc.hold_statics_error(),
                 statics_error_final_N=sc.final_statics_error(traj))
        rows.append((name, m))
        summaries[name] = m
        durations.add(round(float(traj.t[-1]), 6))
        images += [f"![{name} {Path(p).stem}]({name}/{p})" for p in PLOTS] if plots else []
    duration = ", ".join(f"{d:g}" for d in sorted(durations))
    lines = [
        "## Carrying together", "",
        "Both hands hold one object: the arms and the object form a closed kinematic chain, "
        "integrated with RK4 at 1 ms (constraint dynamics with Baumgarte correction, "
        f"`coopreach.carry`), {duration} s, sampled every 10 ms. Every run starts grasped at "
        "rest; the cooperative controller lifts and moves the object and squeezes it.", "",
        carry_table(rows), "",
        "- drift: the largest distance between a hand and its grasp point over the run; "
        "energy residual: max abs(V(t) + D(t) − V(0)), zero when the constraint forces do no "
        "work (both are integration error).",
        "- statics: the largest difference between the hands' forces on the object and the "
        "statics of a symmetric hold (half the weight on each hand, ± the squeeze along the "
        "grasp axis, no moment), at the grasp with the target where the object is, and at "
        "the run's last sample.",
        "- object final error: distance of the object's centre of mass to its target at the "
        "end; settle: the time after which it stays within 1 mm; internal-force error: the "
        "measured squeeze against its command at the end.", "",
        *images, ""]
    return lines, summaries


def planned_steps(t_final: float | None = None,
                  experiments: tuple[Experiment, ...] | None = None,
                  carrying: tuple[str, ...] | None = None) -> int:
    """Count the calls :func:`reproduce` (same arguments) makes to its ``progress``.

    One per run or per step of a study, for the command line's estimate of the time left:
    the reaching runs (one per experiment and coupling), the humanlike-motion runs (each
    deck scenario with every coupling), and, in the full report, the delay study's two
    steps, the robots' runs (ideal and at each robot rate) and the camera study's steps
    (the bound, a map row per Δφ, a noise level per σ, the latency), then the carrying runs.
    """
    from .natural_motion import deck_scenarios

    exps = planned_experiments(experiments)
    steps = sum(len(exp.couplings) for exp in exps)
    steps += len(deck_scenarios([e.scenario for e in exps])) * len(scenarios.COUPLINGS)
    if t_final is None and experiments is None:
        from .camera import REPORT_DPHI, REPORT_SIGMAS
        from .robots import RATE_HZ, ROBOTS, SLOW_RATE_HZ

        steps += 2  # delays: the stability map; the tolerated delay and velocity tables
        steps += len(ROBOTS) * (1 + len((RATE_HZ, SLOW_RATE_HZ)))
        steps += 1 + len(REPORT_DPHI) + len(REPORT_SIGMAS) + 1
    return steps + len(planned_carries(experiments, carrying))


def reproduce(out: Path, t_final: float | None = None,
              progress: Callable[[str], Any] | None = None,
              experiments: tuple[Experiment, ...] | None = None,
              carrying: tuple[str, ...] | None = None, plots: bool = True) -> Path:
    """Run every experiment, write its results and ``report.md``; return the report's path.

    Parameters
    ----------
    out : Path
        Output folder (created).
    t_final : float, optional
        Override every run's duration [s] (for quick checks); ``None`` uses each scenario's.
    experiments : tuple of Experiment, optional
        The reaching experiments; ``None`` runs the decks' and the robots'.
    carrying : tuple of str, optional
        The carrying scenarios of the "Carrying together" section
        (:func:`planned_carries`); ``None`` runs all of them unless ``experiments`` is given.
    plots : bool
        Write the figures (default) or none: the runs' folders then hold their trajectories
        and summaries, and the report its tables (on 2 cores the figures are most of a quick
        check's time).

    Raises
    ------
    CoopreachError
        Before any run starts, if an output path is taken by something coopreach would not
        overwrite (:func:`check_outputs`), a duration is invalid, or a run is above its
        budget (:func:`coopreach.budget.check_run_size`).
    """
    exps = planned_experiments(experiments)
    carries = planned_carries(experiments, carrying)
    check_outputs(out, exps, carries)
    for exp in exps:  # every run's size, before the first starts
        sc = scenarios.get(exp.scenario)
        duration = sc.t_final if t_final is None else t_final
        check_duration(duration, DT_OUT)
        check_run_size(duration, DT_OUT, sc.system.nq, sc.system.nv)
    for name in carries:
        cs = scenarios.get(name)
        check_duration(cs.t_final if t_final is None else t_final, DT_OUT)
    lines = ["# coopreach: the decks' experiments reproduced", "",
             f"Generated {time.strftime('%Y-%m-%d %H:%M')} by `coopreach reproduce`. Each run "
             "integrates with DOP853 (rtol 1e-10, atol 1e-12) and samples every 10 ms.", ""]
    summary: dict[str, Any] = {}
    for exp in exps:
        sc = scenarios.get(exp.scenario)
        trajs: dict[str, Trajectory] = {}
        rows = {}
        for label in exp.couplings:
            if progress:
                progress(f"{exp.scenario} [{label}]")
            traj = sc.simulate(label, t_final=t_final, dt_out=DT_OUT)
            trajs[label] = traj
            rows[label] = run_metrics(traj, sc.system)[0]
            write_run(out / run_folder_name(exp.scenario, label, sc.default_coupling), traj,
                      sc.system, plots=plots)
        fig_dir = out / "figures" / exp.scenario
        pngs = save_plots(trajs, fig_dir, sc.system) if plots else []
        lines += [f"## {exp.title}", "", f"Scenario `{exp.scenario}`: {sc.description} "
                  f"({sc.source}); {sc.arms}; {trajs[exp.couplings[0]].t[-1]:.0f} s.", "",
                  f"**Question.** {exp.question}", "", table(list(rows.items())), ""]
        lines += verdict(exp, rows, sc.default_coupling) + [""]
        lines += redundancy_lines(sc, trajs)
        lines += [f"![{p.stem}]({p.relative_to(out).as_posix()})" for p in pngs] + [""]
        summary[exp.scenario] = rows
    from .natural_motion import report_section as humanlike_section

    humanlike_lines, humanlike = humanlike_section(out, [e.scenario for e in exps], t_final,
                                                   progress, plots)
    lines += humanlike_lines
    if humanlike:
        summary["natural_motion"] = humanlike
    if t_final is None and experiments is None:  # the full report (not a quick check)
        from .camera import report_section as camera_section
        from .delay import report_section
        from .robots import report_section as robot_section
        from .robots import summary as robot_summary

        lines += report_section(out, progress, plots)
        robot_lines, robot_rows = robot_section(out, progress=progress)
        lines += robot_lines
        summary["as_the_robot_sees_it"] = robot_summary(robot_rows)
        lines += camera_section(out, progress, plots)
    carry_lines, carry_summaries = carry_section(out, carries, t_final, progress, plots)
    lines += carry_lines
    if carry_summaries:
        summary["carrying"] = carry_summaries
    lines += ["## Notes", "",
              "- `joint` is plain synchronisation q_L → q_R (S = +I). On mirrored pairs it "
              "pulls the arms towards the same joint angles, which cannot both reach a target "
              "on the mirror line: the arms stop at a stretched equilibrium where Jᵀ K_p Δx "
              "balances the spring (SPEC §3.3, LaSalle's set). The storage still never "
              "increases; the theorem only promises local stability.",
              "- max ΔV is the largest increase of the storage function between samples; the "
              "power balance is max |V(t) + ∫ dissipation − V(0)|. Both are integration error.",
              ""]
    text = "\n".join(lines)
    report = out / "report.md"
    atomic_write(report, lambda fh: fh.write(text), mode="w")
    write_json(out / "report.json", _jsonable(summary))
    return report


def planned_experiments(experiments: tuple[Experiment, ...] | None = None
                        ) -> list[Experiment]:
    """The experiments :func:`reproduce` runs: ``experiments``, or the decks' and robots'."""
    exps = list(EXPERIMENTS if experiments is None else experiments)
    return exps + [e for e in _robot_experiments() if experiments is None]


def check_outputs(out: Path, experiments: list[Experiment], carrying: Sequence[str] = ()
                  ) -> None:
    """Raise :class:`CoopreachError` if a path :func:`reproduce` writes is taken.

    Each run folder (the carrying runs' ``out/NAME`` too) must be absent or a run folder
    (:func:`check_run_folder`);
    ``figures`` and ``figures/SCENARIO`` absent or folders; ``report.md`` and
    ``report.json`` absent or files. Nothing is created.
    """
    for exp in experiments:
        sc = scenarios.get(exp.scenario)
        for label in exp.couplings:
            check_run_folder(out / run_folder_name(exp.scenario, label, sc.default_coupling))
    for name in carrying:
        check_run_folder(out / name)
    for folder in [out / "figures", *(out / "figures" / e.scenario for e in experiments)]:
        if os.path.lexists(folder) and not folder.is_dir():
            raise CoopreachError(f"{str(folder)!r} is a file, where coopreach reproduce writes "
                                 "a folder of figures; move it away or pass another --out")
    for name in ("report.md", "report.json"):
        if (out / name).is_dir():
            raise CoopreachError(f"{str(out / name)!r} is a folder, where coopreach reproduce "
                                 "writes a file; move it away or pass another --out")


def _robot_experiments() -> list[Experiment]:
    extra = []
    for name in scenarios.names():
        sc = scenarios.get(name)
        if sc.robot:
            extra.append(Experiment(f"{sc.arms}: cooperative reaching in 3-D", name,
                                    ("none", sc.default_coupling),
                                    sc.question or "Does coupling keep the arms mirrored?"))
    return extra


def _jsonable(summary: dict[str, Any]) -> dict[str, Any]:
    from ..results.run_folder import json_ready

    return {k: {c: json_ready(m) for c, m in v.items()} for k, v in summary.items()}
