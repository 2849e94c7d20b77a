"""``coopreach run`` for a team scenario (tag ``"team"``): N arms on a coupling graph.

``--set`` takes the team's parameters (:data:`coopreach.scenarios.team.SETTABLE`: ``n_arms``,
``graph``, ``edge_weights`` (one weight per edge in the graph's edge order, e.g.
``--set "edge_weights=[1, 2, 0.5]"`` for a ring of three: edges 0-1, 1-2, 2-0), ``delay``,
``Kd``, ``Kc``, ``Dc``, ``Lambda``, ``t_final``) and run settings
(``dt_out``, ``method``, ``rtol``, ``atol``, ``enforce_theorem``), each checked as every
``--set`` value is; any other known parameter exits 2 naming the ones a team takes (never
silently ignored). The run is on the compiled engine when it can take the team, else
on the Python path (the line printed says which); its folder holds ``trajectory.npz``
(``q_arm0`` …), ``summary.json`` and ``team.png``. Progress goes to stderr as a pair's run
reports it (a bar on a terminal, a line per tenth of the run when redirected, nothing with
``--quiet``). ``coopreach view`` of a team is :func:`cmd_view_team` (a scenario) and
:func:`cmd_view_team_file` (a run folder's ``trajectory.npz``).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from .. import scenarios
from ..exceptions import CoopreachError, GainError, UsageError
from ..scenarios import settings
from ..team import EDGE_KINDS
from .progress import simulated_time_progress

PRINTED = ("disagreement_max_rad", "disagreement_final_rad", "storage_largest_rise_J",
           "lyapunov_krasovskii_largest_rise_J", "power_balance_with_supply_max_J",
           "supply_work_J", "q_max_abs_rad")
"""The summary entries ``run`` prints for a team."""


def where_run(info: dict[str, Any]) -> str:
    """``"compiled engine"`` or ``"Python path"``: where the run was, from its info."""
    return "compiled engine" if info.get("backend") == "compiled" else "Python path"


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
    # --set coupling=KIND names an edge kind of the team (as a sweep's coupling does), not
    # one of a pair's couplings: read it here, before the pair's value check refuses it
    raw, set_coupling = [], None
    for item in getattr(args, "settings", None) or []:
        key, sep, value = str(item).partition("=")
        if sep and key.strip() == "coupling":
            set_coupling = value.strip().strip("'\"")
            if set_coupling not in kinds:
                raise UsageError(f"{name!r} is a team scenario: --set coupling is one of its "
                                 f"edge kinds {', '.join(kinds)}; received {value.strip()!r}")
        else:
            raw.append(item)
    if set_coupling is not None:
        if coupling is not None and coupling != set_coupling:
            raise UsageError(f"--coupling {coupling} and --set coupling={set_coupling} "
                             "disagree; give one")
        coupling = set_coupling
    # the coupling is the run's (its folder, its summary), not a recorded pair setting
    given = _checked(lambda: settings.parse_assignments(raw))
    foreign = [k for k in given if k not in SETTABLE + SETTABLE_RUN]
    if foreign:
        raise UsageError(f"{', '.join(foreign)} does not apply to the team scenario {name!r}; "
                         f"it takes --set {', '.join(SETTABLE + SETTABLE_RUN)}, coupling")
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
    progress, close = simulated_time_progress(getattr(args, "quiet", False), t_final,
                                              f"{sc.name} [{sc.coupling}]")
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
          f"coupling {sc.coupling!r}, {t_final:g} s ({where_run(traj.info)}):")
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


def cmd_view_team(args: argparse.Namespace, fps: float) -> int:
    """Run a team scenario and show it, every arm in its own colour, or write it as HTML.

    ``--set`` and ``--coupling`` as for ``coopreach run``; ``--html FILE`` (``-``: standard
    output) writes the static page (:func:`coopreach.visualization.team_scene_html`),
    otherwise a local meshcat server replays it until Ctrl-C, at ``fps`` frames per second
    of playback. ``--frames`` is refused (a team's scene has no triads yet).
    """
    from ..budget import check_duration, check_frame_count

    if getattr(args, "frames", False):
        raise UsageError(f"{args.target!r} is a team scenario: its scene has no frame triads; "
                         "leave out --frames")
    args.name = args.target
    sc, run, _ = configure_team(args.target, args)
    _checked(lambda: check_duration(run["t_final"], run["dt_out"]))
    _checked(lambda: check_frame_count(run["t_final"], fps, args.speed, args.max_frames))
    enforce = run.pop("enforce_theorem", True)
    t_final = run.pop("t_final")
    traj = _checked(lambda: sc.simulate(t_final, enforce_theorem=enforce, **run))
    return _write_or_serve(sc.viewer_system(), traj, args, fps)


def cmd_view_team_file(found: Any, args: argparse.Namespace, fps: float) -> int:
    """Replay a team's ``trajectory.npz`` (written by ``coopreach run``) as it was computed.

    The team is rebuilt from the file's scenario, its recorded ``--set`` values (``n_arms``,
    ``graph``, …, checked as ``--set`` checks them) and its coupling; its stacked ``q`` must
    fit that team. The arms' target is the scenario's (reaching law).
    """
    from types import SimpleNamespace

    from ..budget import check_frame_count
    from ..scenarios.team import SETTABLE, TEAM_COUPLINGS
    from ..scenarios.team import configure_team as configure_scenario

    where = f"trajectory file {str(args.target)[:60]!r}"
    if getattr(args, "frames", False):
        raise UsageError(f"{where} is a team's run: its scene has no frame triads; leave out "
                         "--frames")
    recorded = _checked(lambda: settings.check_recorded(found.info.get("settings") or {},
                                                        where))
    values = {k: v for k, v in recorded.items() if k in SETTABLE and k != "t_final"}
    if found.info.get("coupling") in TEAM_COUPLINGS:
        values["coupling"] = found.info["coupling"]
    sc, _, _ = _checked(lambda: configure_scenario(scenarios.get(found.scenario), values))
    t = found.arrays["t"]
    if "q" not in found.arrays:
        raise UsageError(f"{where} holds no stacked q; write it again with coopreach run")
    traj = SimpleNamespace(t=t, q=found.arrays["q"],
                           x_d=[sc.x_d] * sc.n_arms if sc.law == "reaching" else [])
    _checked(lambda: check_frame_count(float(t[-1] - t[0]), fps, args.speed, args.max_frames))
    return _write_or_serve(sc.viewer_system(), traj, args, fps)


def _write_or_serve(team: Any, traj: Any, args: argparse.Namespace, fps: float) -> int:
    """``--html FILE`` (``-``: standard output) writes the page; else a live replay."""
    import sys

    from .. import visualization as viz

    if args.html is not None:
        text = _checked(lambda: viz.team_scene_html(team, traj, fps, speed=args.speed,
                                                    max_frames=args.max_frames))
        if str(args.html) == "-":
            sys.stdout.write(text)
            sys.stdout.flush()
            return 0
        try:
            from ..files.atomic import atomic_write

            atomic_write(args.html, lambda fh: fh.write(text.encode("utf-8")))
        except OSError as exc:
            raise UsageError(f"cannot write --html {str(args.html)!r} ({exc.strerror})"
                             ) from None
        print(f"wrote {args.html}")
        return 0
    return _serve_team(team, traj, args, fps)


def _serve_team(team: Any, traj: Any, args: argparse.Namespace, fps: float) -> int:
    """Replay the team in meshcat on a local server until Ctrl-C; the server always closes.

    SIGTERM and SIGHUP arrive as a ``KeyboardInterrupt`` with a ``signum`` (the command
    line's ``Terminated``) and are raised on, as the pair's viewer does.
    """
    from .. import visualization as viz

    server, url = _checked(lambda: viz.serve_team(team, traj, fps, speed=args.speed,
                                                  max_frames=args.max_frames))
    try:
        print(f"meshcat serves {url}", flush=True)
        print("replayed in meshcat; press Ctrl-C to stop the server", flush=True)
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt as exc:  # Ctrl-C is how the viewer is meant to end
        if getattr(exc, "signum", None) is not None:
            raise
        return 0
    finally:
        server.close()
