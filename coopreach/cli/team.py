"""``coopreach run`` for a team scenario (tag ``"team"``): N arms on a coupling graph.

``--set`` takes the team's parameters (:data:`coopreach.scenarios.team.SETTABLE`: ``n_arms``,
``delay``, ``Kd``, ``Kc``, ``t_final``) and run settings (``dt_out``, ``method``, ``rtol``,
``atol``, ``enforce_theorem``), each checked as every ``--set`` value is; any other known
parameter exits 2 naming the ones a team takes (never silently ignored). The run is on the
Python path; its folder holds ``trajectory.npz`` (``q_arm0`` …), ``summary.json`` and
``team.png``. Progress goes to stderr as a pair's run reports it (a bar on a terminal, a
line per tenth of the run when redirected, nothing with ``--quiet``).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

from .. import scenarios
from ..exceptions import CoopreachError, GainError, UsageError
from ..scenarios import settings
from ..team import EDGE_KINDS

PRINTED = ("disagreement_max_rad", "disagreement_final_rad", "storage_largest_rise_J",
           "lyapunov_krasovskii_largest_rise_J", "power_balance_with_supply_max_J",
           "supply_work_J", "q_max_abs_rad")
"""The summary entries ``run`` prints for a team."""


def team_names() -> list[str]:
    """The team scenarios (tag ``"team"`` of :mod:`coopreach.scenarios`)."""
    return scenarios.names("team")


def _checked(call: Any) -> Any:
    try:
        return call()
    except UsageError:
        raise
    except GainError as exc:
        raise UsageError(str(exc).replace("pass enforce_theorem=False",
                                          "pass --set enforce_theorem=false")) from None
    except CoopreachError as exc:
        raise UsageError(str(exc)) from None


def configure_team(name: str, args: argparse.Namespace) -> tuple[Any, dict[str, Any],
                                                                  dict[str, Any]]:
    """``(scenario, run settings, given)`` of a team run from ``--set`` and the options."""
    from ..scenarios.team import SETTABLE, SETTABLE_RUN

    kinds = ("none", *EDGE_KINDS)
    coupling = getattr(args, "coupling", None)
    if coupling is not None and coupling not in kinds:
        raise UsageError(f"{name!r} is a team scenario: --coupling is one of its edge kinds "
                         f"{', '.join(kinds)}; received {coupling!r}")
    if getattr(args, "terms", None):
        raise UsageError(f"{name!r} is a team scenario: it takes no --term")
    given = _checked(lambda: settings.parse_assignments(list(args.settings)))
    foreign = [k for k in given if k not in SETTABLE + SETTABLE_RUN]
    if foreign:
        raise UsageError(f"{', '.join(foreign)} does not apply to the team scenario {name!r}; "
                         f"it takes --set {', '.join(SETTABLE + SETTABLE_RUN)}")
    for key, option in (("t_final", "--t-final"), ("dt_out", "--dt-out")):
        if key in given and getattr(args, key, None) is not None:
            raise UsageError(f"{option} and --set {key} both set {key}; give one")
    fields = {k: v for k, v in given.items() if k in SETTABLE and k != "t_final"}
    if coupling is not None:
        fields["coupling"] = coupling
    sc = _checked(lambda: scenarios.get(name, **fields))
    run = {k: v for k, v in given.items() if k in SETTABLE_RUN}
    run["t_final"] = float(given.get("t_final", getattr(args, "t_final", None) or sc.t_final))
    run["dt_out"] = float(run.get("dt_out", getattr(args, "dt_out", None) or 0.01))
    return sc, run, given


def _run_progress(args: argparse.Namespace, name: str, coupling: str, t_final: float
                  ) -> tuple[Callable[[float], None], Callable[[], None]]:
    """``(progress(t), close())`` of a team run, as a pair's run reports its progress.

    On a terminal a tqdm bar over simulated seconds; when stderr is redirected a line per
    tenth of the run (:class:`~coopreach.cli.progress.LineProgress`, unit ``s simulated``);
    with ``--quiet`` nothing.
    """
    from .commands import _RUN_PROGRESS_LINES, _progress_bar
    from .progress import LineProgress, progress_mode

    desc = f"{name} [{coupling}]"
    mode = progress_mode(getattr(args, "quiet", False))
    bar = _progress_bar(t_final, desc) if mode == "bar" else None
    lines = (LineProgress(f"run {desc}", total=t_final, unit="s simulated")
             if mode == "lines" else None)
    last, mark = [0.0], [t_final / _RUN_PROGRESS_LINES]

    def progress(t: float) -> None:
        if bar is not None:
            bar.update(round(t - last[0], 3))
            last[0] = t
        if lines is not None and t >= mark[0] * (1 - 1e-9):
            lines.step(f"{100 * t / t_final:.0f} % simulated", done=round(t, 6))
            mark[0] = (math.floor(t / t_final * _RUN_PROGRESS_LINES + 1e-9) + 1) * (
                t_final / _RUN_PROGRESS_LINES)

    def close() -> None:
        if bar is not None:
            bar.close()

    return progress, close


def cmd_run_team(args: argparse.Namespace) -> int:
    """Simulate one team scenario, print its summary, write its folder."""
    from ..budget import check_duration
    from ..results.run_folder import check_run_folder, check_writable, run_folder_name
    from ..team.results import write_team_run

    sc, run, given = configure_team(args.name, args)
    default = scenarios.get(args.name).coupling
    folder = args.out / run_folder_name(sc.name, sc.coupling, default)
    _checked(lambda: check_writable(args.out))
    _checked(lambda: check_run_folder(folder))
    _checked(lambda: check_duration(run["t_final"], run["dt_out"]))
    enforce = run.pop("enforce_theorem", True)
    t_final = run.pop("t_final")
    progress, close = _run_progress(args, sc.name, sc.coupling, t_final)
    try:
        traj = _checked(lambda: sc.simulate(t_final, enforce_theorem=enforce,
                                            info={"settings": given, "source": sc.source},
                                            progress=progress, **run))
    finally:
        close()
    try:
        write_team_run(folder, traj, plots=not args.no_plots)
    except OSError as exc:
        raise UsageError(f"cannot write the run folder {str(folder)!r} ({exc.strerror}); "
                         "pass --out with a folder you can write to") from None
    summary = traj.summary()
    print(f"{sc.name} ({sc.source}), {sc.n_arms} arms on a {traj.info['graph']} graph, "
          f"coupling {sc.coupling!r}, {t_final:g} s (Python path):")
    if given:
        print("  set: " + ", ".join(f"{k}={v}" for k, v in given.items()))
    for key in PRINTED:
        if summary.get(key) is not None:
            print(f"  {key:40s} {summary[key]:.6g}")
    reach = [e for e in summary["reach_error_final_m"] if e is not None]
    if reach:
        print(f"  {'reach_error_final_m (each arm)':40s} "
              + ", ".join(f"{e:.3g}" for e in reach))
    for key, value in summary["oracle"].items():
        print(f"  {key:40s} {value:.6g}")
    if not summary["proof_applies"]:
        print(f"  note: the stability proof does not apply: {summary['proof_note']}")
    print(f"wrote {folder}/")
    return 0
