"""The ``coopreach`` command line: list, run, reproduce, view.

``run`` and ``view`` take ``--set NAME=VALUE`` (repeatable) for any parameter of
:mod:`coopreach.scenarios.settings` (the names of sweep files) or run setting
(``enforce_theorem``, ``method``, ``rtol``, ``atol``, ``dt_out``); ``list --parameters`` lists
them. The settings used are recorded in ``Trajectory.info["settings"]`` and ``summary.json``.

Bad input exits with status 2 and a one-line message: no traceback, and no files or folders
left behind. Output paths, durations and sizes (:mod:`coopreach.budget`) are checked before
any work starts; a command that fails later removes what it created, never what existed.
SIGTERM and SIGHUP stop a command as Ctrl-C does (``view`` then stops its meshcat server).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import signal
import sys
import textwrap
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import scenarios
from ..exceptions import BudgetExceeded, CoopreachError, GainError, SimulationDiverged, UsageError
from ..scenarios import settings
from .argtypes import positive_factor, positive_float, positive_int
from .ros import add_commands as add_ros_commands
from .sweep import add_commands as add_sweep_commands

VIEW_FPS = 30.0
"""Frames per second of ``coopreach view``'s replay and HTML animation."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, status 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _wrapped(label: str, names: Sequence[str]) -> str:
    return textwrap.fill(", ".join(names), 92, initial_indent=f"  {label}: ",
                         subsequent_indent="    ")


_SET_EPILOG = "\n".join([
    "--set NAME=VALUE (repeatable) sets a parameter as a sweep file does; VALUE is read as",
    "in TOML (0.3, [2, 1], true, \"velocity\" or velocity). Names:",
    _wrapped("parameters", list(settings.PARAMETERS)),
    _wrapped("run settings", list(settings.RUN_SETTINGS)),
    "Meanings and units: coopreach list --parameters. Example:",
    "  coopreach run planar2-shared-base --set lam=0.3 --set Kd=[2,1] --set delay=0.05",
])


def _add_set(parser: argparse.ArgumentParser, when: str = "") -> None:
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        dest="settings",
                        help=f"set a parameter or run setting{when}, e.g. --set lam=0.3, "
                             "--set Kd=[2,1], --set enforce_theorem=false (repeatable; names "
                             "below)")


_QUIET_HELP = ("print no progress (by default: a bar on a terminal, else a line per step with "
               "the time elapsed and an estimate of the time left)")


def _add_term(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--term", action="append", default=[], metavar="FILE.py:CLASS",
                        dest="terms",
                        help="add your own term to the scenario's loop (repeatable; also "
                             "module:CLASS); its fields by --set CLASS.FIELD=VALUE; with "
                             "--coupling none it is the only coupling")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``coopreach``."""
    p = _Parser(prog="coopreach", description="Cooperative reaching control for dual arms.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    lst = sub.add_parser("list", help="list the scenarios (or the settable parameters)")
    lst.add_argument("--parameters", action="store_true",
                     help="list the names --set and sweep files take, with meaning and unit")
    lst.add_argument("--terms", action="store_true",
                     help="list the terms (built-in and installed) with their fields")
    run = sub.add_parser("run", help="simulate one scenario and write its results",
                         epilog=_SET_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("name", help="scenario name (see `coopreach list`)")
    run.add_argument("--coupling", default=None,
                     help=f"one of {', '.join(scenarios.COUPLINGS + scenarios.DELAYED_COUPLINGS)}"
                     " (wave: across a delay only)")
    run.add_argument("--t-final", type=positive_float, default=None, metavar="SECONDS")
    run.add_argument("--dt-out", type=positive_float, default=None, metavar="SECONDS",
                     help="output sampling period (default 0.01 s)")
    _add_set(run)
    _add_term(run)
    run.add_argument("--out", type=Path, default=Path("results"), metavar="DIR")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    run.add_argument("--bag", type=Path, default=None, metavar="DIR",
                     help="also record the run as a ROS 2 bag in the new folder DIR "
                          "(/joint_states; needs pip install \"coopreach[ros]\")")
    run.add_argument("--quiet", action="store_true", help=_QUIET_HELP)
    rep = sub.add_parser("reproduce", help="run every deck experiment and write a report")
    rep.add_argument("--out", type=Path, default=Path("results"), metavar="DIR")
    rep.add_argument("--t-final", type=positive_float, default=None, metavar="SECONDS",
                     help="override every run's duration (quick check)")
    rep.add_argument("--no-plots", action="store_true",
                     help="skip the PNG figures (the report keeps its tables)")
    rep.add_argument("--quiet", action="store_true", help=_QUIET_HELP)
    view = sub.add_parser("view", help="show a scenario or a trajectory.npz in meshcat",
                          epilog=_SET_EPILOG,
                          formatter_class=argparse.RawDescriptionHelpFormatter)
    view.add_argument("target", help="scenario name or PATH/trajectory.npz")
    view.add_argument("--html", type=Path, default=None, metavar="FILE",
                      help="write a self-contained HTML animation instead of serving "
                           "('-': to standard output)")
    view.add_argument("--coupling", default=None)
    view.add_argument("--t-final", type=positive_float, default=None, metavar="SECONDS")
    view.add_argument("--speed", type=positive_factor, default=1.0, metavar="FACTOR",
                      help="playback speed, 1 = real time (default 1)")
    view.add_argument("--frames", action="store_true",
                      help="draw each arm's base and end-point frame triads (off by default)")
    view.add_argument("--max-frames", type=positive_int, default=None, metavar="N",
                      help="most frames to replay, duration / speed x 30 fps + 1 (default "
                           "18000, or $COOPREACH_MAX_FRAMES)")
    _add_set(view, " (when TARGET is a scenario)")
    _add_term(view)
    add_sweep_commands(sub)
    for ros in add_ros_commands(sub, _add_set):
        ros.set_defaults(handler=cmd_ros)
    return p


def _scenario(name: str) -> scenarios.Scenario:
    try:
        return scenarios.get(name)
    except CoopreachError as exc:
        raise UsageError(str(exc)) from None


def _check_coupling(label: str | None) -> None:
    known = scenarios.COUPLINGS + scenarios.DELAYED_COUPLINGS
    if label is not None and label not in known:
        raise UsageError(f"no coupling {label!r}; couplings: {', '.join(known)}")


def cmd_list(args: argparse.Namespace) -> int:
    """Print the scenarios, one line each, or with ``--parameters`` the settable names.

    The carrying scenarios come last.
    """
    if getattr(args, "terms", False):
        from .user_terms import term_lines

        print("\n".join(term_lines()))
        return 0
    if getattr(args, "parameters", False):
        for title, table in (("parameters (--set NAME=VALUE; sweep [grid], [random], [fixed])",
                              settings.PARAMETERS),
                             ("run settings (--set NAME=VALUE; sweep [run])",
                              settings.RUN_SETTINGS)):
            print(f"{title}:")
            for name, meaning in table.items():
                print(f"  {name:18s} {meaning}")
        return 0
    for name in scenarios.names():
        sc = scenarios.get(name)
        print(f"{name:30s} {sc.arms:28s} default coupling {sc.default_coupling:9s} "
              f"[{sc.source.split(' (')[0]}] {sc.description}")
    for name in carry_names():
        cs = scenarios.get(name)
        print(f"{name:30s} {cs.arms:28s} carrying (closed chain)    "
              f"[{cs.source.split(' (')[0]}] {cs.description}")
    for name in scenarios.names("team"):
        ts = scenarios.get(name)
        print(f"{name:30s} {ts.arms:28s} team ({ts.graph} graph)       "
              f"[{ts.source.split(' (')[0]}] {ts.description}")
    return 0


def carry_names() -> list[str]:
    """The carrying scenarios (tag ``"carry"`` of :mod:`coopreach.scenarios`)."""
    return scenarios.names("carry")


def _carry_settings(name: str, args: argparse.Namespace) -> tuple[float, float]:
    """``(t_final, dt_out)`` of a carrying run from ``--set``, --t-final and --dt-out.

    ``--set`` names are checked as for every scenario (an unknown name exits 2 with the
    valid ones); a known parameter that a carrying scenario does not take exits 2 too,
    naming the ones it takes (never silently ignored).
    """
    from ..scenarios.carry import SETTABLE, SETTABLE_RUN

    if args.coupling is not None:
        raise UsageError(f"{name!r} is a carrying scenario: it takes no --coupling")
    given = _usage(settings.parse_assignments, list(args.settings))
    foreign = [k for k in given if k not in SETTABLE + SETTABLE_RUN]
    if foreign:
        raise UsageError(f"{', '.join(foreign)} does not apply to the carrying scenario "
                         f"{name!r} (a closed chain, no coupling); it takes --set "
                         f"{', '.join(SETTABLE + SETTABLE_RUN)}")
    for key, option in _OPTION_OF.items():
        if key in given and getattr(args, key, None) is not None:
            raise UsageError(f"{option} and --set {key} both set {key}; give one")
    sc = scenarios.get(name)
    t_final = given.get("t_final", getattr(args, "t_final", None) or sc.t_final)
    dt_out = given.get("dt_out", getattr(args, "dt_out", None) or 0.01)
    return float(t_final), float(dt_out)


def _usage(call: Callable[..., Any], *args: Any) -> Any:
    """Call ``call(*args)``; re-raise a CoopreachError as a UsageError (exit 2)."""
    try:
        return call(*args)
    except (UsageError, BudgetExceeded):
        raise
    except CoopreachError as exc:
        raise UsageError(str(exc)) from None


def _check_run(sc: scenarios.Scenario, t_final: float, dt_out: float) -> None:
    """Refuse a run too short for one output sample or above the sample/memory budget."""
    from ..budget import check_run_size

    _check_duration(t_final, dt_out)
    check_run_size(t_final, dt_out, sc.system.nq, sc.system.nv)


def _check_duration(t_final: float, dt_out: float) -> None:
    """:func:`coopreach.budget.check_duration`, its message in the options' names."""
    from ..budget import check_duration

    try:
        check_duration(t_final, dt_out)
    except CoopreachError as exc:
        raise UsageError(str(exc).replace("t_final", "--t-final").replace(
            "dt_out", "--dt-out")) from None


@contextmanager
def _undo_on_failure(out: Path, outputs: Sequence[Path] = ()) -> Iterator[None]:
    """Create ``out``; on any failure remove what this command created, never what existed.

    ``outputs`` are the paths the command may write; those absent before are removed on
    failure (whatever else appears in ``out`` meanwhile, e.g. another run's folder, stays),
    then the folders made for ``out`` if they are empty.
    """
    from ..files.atomic import make_folders, remove_folders

    new = [p for p in outputs if not os.path.lexists(p)]
    made = make_folders(out)
    try:
        yield
    except BaseException:
        for path in new:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path, ignore_errors=True)
            elif os.path.lexists(path):
                path.unlink()
        remove_folders(made)
        raise


@dataclass(frozen=True, eq=False)
class _Configured:
    """A scenario with the command line's ``--set`` values applied, ready to simulate.

    Attributes
    ----------
    scenario : Scenario
        The scenario with its parameters replaced.
    coupling : str
        The coupling label.
    t_final, dt_out : float
        Duration and output sampling period [s].
    options : dict
        The run settings given (keyword arguments of :meth:`Scenario.simulate`).
    given : dict
        Every ``--set`` name with its checked value, recorded in ``Trajectory.info``.
    """

    scenario: scenarios.Scenario
    coupling: str
    t_final: float
    dt_out: float
    options: dict[str, Any]
    given: dict[str, Any]
    user_terms: dict[str, Any] = dataclasses.field(default_factory=dict)

    def simulate(self, **kwargs: Any) -> Any:
        """Run it; ``info["settings"]`` records the ``--set`` values.

        A violated gain condition (:class:`GainError`) says how to waive it on the command
        line: ``--set enforce_theorem=false``.
        """
        try:
            info: dict[str, Any] = {"settings": self.given}
            if self.user_terms:
                info["user_terms"] = self.user_terms
            return self.scenario.simulate(self.coupling, t_final=self.t_final,
                                          dt_out=self.dt_out, info=info,
                                          **self.options, **kwargs)
        except GainError as exc:
            raise UsageError(str(exc).replace("pass enforce_theorem=False",
                                              "pass --set enforce_theorem=false")) from None


_OPTION_OF = {"coupling": "--coupling", "t_final": "--t-final", "dt_out": "--dt-out"}


def _configure(sc: scenarios.Scenario, args: argparse.Namespace) -> _Configured:
    """Apply ``--set`` (and --coupling, --t-final, --dt-out, --term) to ``sc``; UsageError if bad.

    ``--term`` classes are loaded first, so that ``--set CLASS.FIELD=VALUE`` is told from a
    scenario's parameter (:mod:`coopreach.cli.user_terms`).
    """
    from .user_terms import build_term, jsonable, load_term_class, split_settings, term_fields

    specs = list(getattr(args, "terms", None) or [])
    classes = [load_term_class(spec) for spec in specs]
    texts, term_sets = split_settings(list(args.settings), classes)
    given = _usage(settings.parse_assignments, texts)
    for name, option in _OPTION_OF.items():
        if name in given and getattr(args, name, None) is not None:
            raise UsageError(f"{option} and --set {name} both set {name}; give one")
    params = {k: v for k, v in given.items() if k in settings.PARAMETERS}
    _usage(settings.check_together, list(params), sc)
    if args.coupling is not None:
        params["coupling"] = args.coupling
    configured, label, t_final = settings.configure(sc, params, t_final=args.t_final)
    options = {k: v for k, v in given.items() if k in settings.RUN_SETTINGS and k != "dt_out"}
    dt_out = given.get("dt_out", getattr(args, "dt_out", None) or 0.01)
    user_terms: dict[str, Any] = {}
    if classes:
        from .user_terms import with_terms

        terms = [build_term(cls, configured.system, term_sets[cls.__name__])
                 for cls in classes]
        for spec, term in zip(specs, terms, strict=True):
            user_terms[spec] = {k: jsonable(v) for k, v in term_fields(term).items()}
        configured = with_terms(configured, terms)
        _usage(configured.closed_loop, label, False)  # an energy term's checks, before work
    return _Configured(configured, label, t_final, dt_out, options, given, user_terms)


SAMPLED_AUDIT = ("sampled_injected_work_J", "sampled_injected_work_max_J",
                 "storage_largest_rise_J", "power_balance_with_injection_max_J")
"""The energy audit of a sampled run (:mod:`coopreach.sim.sampled`), printed by ``run``."""


def cmd_run(args: argparse.Namespace) -> int:
    """Simulate one scenario, print its summary, write its files."""
    from ..results.run_folder import (
        check_run_folder,
        check_writable,
        run_folder_name,
        run_metrics,
        write_run,
    )

    bag = getattr(args, "bag", None)
    if args.name in carry_names():
        if bag is not None:
            raise UsageError("--bag records the free arms' joint states; a carrying scenario "
                             "is a closed chain: leave out --bag")
        return cmd_run_carry(args)
    from .team import cmd_run_team, team_names

    if args.name in team_names():
        if bag is not None:
            raise UsageError(f"--bag records two free arms' joint states; {args.name!r} is "
                             "a team scenario: leave out --bag")
        return cmd_run_team(args)
    sc = _scenario(args.name)
    _check_coupling(args.coupling)
    run = _configure(sc, args)
    if bag is not None:
        from ..ros.bag import check_bag_path

        check_bag_path(bag)
    label, t_final = run.coupling, run.t_final
    from ..scenarios.user_terms import ScenarioWithTerms

    if isinstance(run.scenario, ScenarioWithTerms) and run.scenario.extra_terms:
        label = run.scenario.label(run.coupling)  # --term: named like a built-in coupling
    folder = args.out / run_folder_name(sc.name, label, sc.default_coupling)
    _usage(check_writable, args.out)
    _usage(check_run_folder, folder)
    _check_run(run.scenario, t_final, run.dt_out)
    from .progress import simulated_time_progress

    progress, close = simulated_time_progress(getattr(args, "quiet", False), t_final,
                                              f"{sc.name} [{label}]")
    try:
        traj = run.simulate(progress=progress)
    finally:
        close()
    try:
        with _undo_on_failure(args.out, [folder] if bag is not None else []):
            write_run(folder, traj, run.scenario.system, plots=not args.no_plots,
                      camera=run.scenario.camera_rig())
            if bag is not None:  # a bag that cannot be written takes the new run folder along
                _write_bag(bag, traj, run, sc.name, label)
    except OSError as exc:
        raise UsageError(f"cannot write the run folder {str(folder)!r} ({exc.strerror}: "
                         f"{exc.filename!s}); pass --out with a folder you can write to"
                         ) from None
    print(f"{sc.name} with coupling {label!r} ({sc.source}), {t_final:g} s:")
    if run.given:
        print("  set: " + ", ".join(f"{k}={v}" for k, v in run.given.items()))
    metrics, notes = run_metrics(traj, run.scenario.system)
    for key, value in metrics.items():
        print(f"  {key:40s} {value:.6g}")
        if key == "power_balance_residual_max_J" and "supply_work_J" in traj.info:
            _print_supply(traj.info)
    for key, note in notes.items():
        print(f"  {key:40s} {note}")
    if traj.info.get("sampled"):  # the energy audit of a digital controller (SPEC §6.2)
        print(f"  sampled at {traj.info['rate_hz']:g} Hz: the storage balance is "
              "V + dissipation - V(0) = injected work")
        for key in SAMPLED_AUDIT:
            print(f"  {key:40s} {traj.info[key]:.6g}")
        if "clipped_fraction" in traj.info:  # saturate=clip
            joints = ", ".join(traj.info["clipped_joints"]) or "none"
            print(f"  {'clipped_fraction':40s} {traj.info['clipped_fraction']:.6g} "
                  f"(joints clipped: {joints})")
    if not traj.info.get("proof_applies", True):
        print(f"  note: the stability proof does not apply: {traj.info.get('proof_note')}")
    print(f"wrote {folder}/")
    if bag is not None:
        print(f"wrote the ROS 2 bag {bag}/")
    return 0


def _write_bag(bag: Path, traj: Any, run: _Configured, name: str, label: str) -> None:
    """Record ``traj`` as a ROS 2 bag at ``bag`` (:mod:`coopreach.ros.bag`); all or nothing."""
    from ..ros.bag import write_bag

    try:
        write_bag(bag, traj, run.scenario.system,
                  dict(scenario=name, coupling=label, settings=run.given))
    except BaseException as exc:
        shutil.rmtree(bag, ignore_errors=True)
        if isinstance(exc, OSError):
            raise UsageError(f"cannot write the bag {str(bag)!r} ({exc.strerror}); pass "
                             "--bag with a new folder you can write to") from None
        raise


def cmd_ros(args: argparse.Namespace) -> int:
    """``coopreach ros plant|controller``: the extra checked, ``--set`` applied, then run."""
    from .ros import check_extra, run_ros
    from .team import team_names

    if args.name in carry_names() or args.name in team_names():
        kind = "carrying" if args.name in carry_names() else "team"
        raise UsageError(f"coopreach ros {args.ros_command} {args.name!r}: a {kind} scenario "
                         "cannot be bridged (the bridge carries two free arms' "
                         "/joint_states); pass a two-arm scenario of `coopreach list`")
    check_extra()
    sc = _scenario(args.name)
    _check_coupling(args.coupling)
    run = _configure(sc, args)
    _check_run(run.scenario, run.t_final, run.dt_out)
    return run_ros(args, run)


_SUPPLY_AUDIT = ("supply_work_J", "supply_work_max_abs_J", "power_balance_with_supply_max_J")
"""What accounts for the power-balance residual of a delayed run, printed next to it."""


def _print_supply(info: Mapping[str, Any]) -> None:
    """The supply of a delayed run: V + dissipation - V(0) = ∫ supply (SPEC §6.1)."""
    print("  (delayed: the residual is the work of the delayed cross terms, ∫ supply:)")
    for key in _SUPPLY_AUDIT:
        if key in info:
            print(f"  {key:40s} {info[key]:.6g}")


def cmd_run_carry(args: argparse.Namespace) -> int:
    """Simulate one carrying scenario (:mod:`coopreach.carry`), print and write its summary."""
    from ..carry.results import write_carry_run
    from ..results.run_folder import check_run_folder, check_writable

    t_final, dt_out = _carry_settings(args.name, args)
    sc = scenarios.get(args.name)
    folder = args.out / sc.name
    _usage(check_writable, args.out)
    _usage(check_run_folder, folder)
    _check_duration(t_final, dt_out)
    traj = _usage(lambda: sc.simulate(t_final=t_final, dt_out=dt_out,
                                      info=dict(start=sc.start)))
    try:
        with _undo_on_failure(args.out, [folder]):
            write_carry_run(folder, traj, sc.name, plots=not args.no_plots)
    except OSError as exc:
        raise UsageError(f"cannot write the run folder {str(folder)!r} ({exc.strerror}: "
                         f"{exc.filename!s}); pass --out with a folder you can write to"
                         ) from None
    print(f"{sc.name} ({sc.source}), {t_final:g} s:")
    for key, value in traj.metrics().items():
        print(f"  {key:40s} {value:.6g}")
    print(f"wrote {folder}/")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run every experiment and write the report."""
    from ..results.run_folder import check_writable, run_folder_name
    from ..studies.report import planned_carries, planned_experiments, planned_steps, reproduce
    from .progress import LineProgress, progress_mode

    _usage(check_writable, args.out)
    if args.t_final is not None:  # the scenarios' own durations are all >= 10 ms
        from ..studies.report import DT_OUT

        _check_duration(args.t_final, DT_OUT)
    mode = progress_mode(args.quiet)
    lines = (LineProgress("reproduce", total=planned_steps(t_final=args.t_final), unit="steps")
             if mode == "lines" else None)
    started = [0]

    def progress(what: str) -> None:
        if mode == "bar":
            print(f"running {what} ...", file=sys.stderr)
        elif lines is not None:  # the steps before this one are done
            lines.step(f"running {what}", done=started[0])
        started[0] += 1

    outputs = [args.out / name for name in ("report.md", "report.json")]
    for exp in planned_experiments():
        sc = scenarios.get(exp.scenario)
        outputs += [args.out / run_folder_name(exp.scenario, label, sc.default_coupling)
                    for label in exp.couplings]
        outputs.append(args.out / "figures" / exp.scenario)
    outputs += [args.out / name for name in planned_carries()]
    outputs.append(args.out / "figures")  # last: removed once its new entries are gone
    try:
        with _undo_on_failure(args.out, outputs):
            report = reproduce(args.out, t_final=args.t_final, progress=progress,
                               plots=not args.no_plots)
    except OSError as exc:
        raise UsageError(f"cannot write the report into {str(args.out)!r} ({exc.strerror}: "
                         f"{exc.filename!s}); pass --out with a folder you can write to"
                         ) from None
    print(f"wrote {report}")
    return 0


def _check_html(path: Path) -> None:
    """Refuse an ``--html`` path that is a folder or cannot be created; create nothing.

    ``-`` (standard output) is always accepted; a FIFO, device or socket is refused.
    """
    from ..files.atomic import NotARegularFileError, check_output_path
    from ..results.run_folder import check_writable

    if str(path) == "-":
        return
    if path.is_dir():
        raise UsageError(f"--html {str(path)!r} is a folder; pass the path of an .html file")
    try:
        check_output_path(path)
    except NotARegularFileError as exc:
        raise UsageError(f"--html: {exc}") from None
    try:
        check_writable(path.parent, "--html")
    except CoopreachError as exc:
        raise UsageError(f"cannot write --html {str(path)!r}: {exc}") from None


def cmd_view(args: argparse.Namespace) -> int:
    """Show a scenario's run or a saved trajectory in meshcat (or write it as HTML)."""
    from types import SimpleNamespace

    from .. import visualization as viz
    from ..budget import check_frame_count
    from ..trajectory import read_trajectory_file

    if args.html is not None:
        _check_html(args.html)
    if args.target in carry_names():
        return cmd_view_carry(args)
    if args.target in scenarios.names("team"):
        from .team import cmd_view_team

        return cmd_view_team(args, VIEW_FPS)
    target = Path(args.target)
    from ..ros.bag import is_bag

    if is_bag(target):
        traj, sc = _bag_target(target, args)
    elif target.suffix == ".npz" or os.path.lexists(target):
        if args.settings:
            raise UsageError(f"--set applies to a scenario run; {str(target)!r} is a "
                             "trajectory file, replayed as it was computed")
        found = _usage(read_trajectory_file, target, ("t",))
        if found.scenario in scenarios.names("team"):
            from .team import cmd_view_team_file

            return cmd_view_team_file(found, args, VIEW_FPS)
        traj: Any = SimpleNamespace(**found.arrays)
        if not found.scenario:
            raise UsageError(f"trajectory file {str(target)!r} names no scenario (its "
                             "'scenario' and 'info_json' are empty), so the arms to draw are "
                             "unknown; pass a file written by coopreach run")
        sc = _scenario(found.scenario)
        # Checked as --set values are: the file may have been altered (a list, a string
        # where a number belongs).
        recorded = _usage(settings.check_recorded, found.info.get("settings") or {},
                          f"trajectory file {str(target)[:60]!r}")
        if recorded.get("camera", "none") != "none":  # the run's cameras, as it was set
            _usage(settings.check_together, list(recorded), sc)
            sc = _usage(settings.configure, sc, recorded)[0]
    else:
        sc = _scenario(args.target)
        _check_coupling(args.coupling)
        run = _configure(sc, args)
        sc = run.scenario
        _check_run(sc, run.t_final, run.dt_out)
        check_frame_count(run.t_final, VIEW_FPS, args.speed, args.max_frames)
        traj = run.simulate()
    system = sc.viewer_system()
    _, motion = _usage(viz.as_motion, system, traj)
    motion.frame_count(VIEW_FPS, args.speed, args.max_frames)  # before drawing anything
    return _show(system, traj, args, camera=_usage(sc.camera_rig))


def _bag_target(target: Path, args: argparse.Namespace) -> tuple[Any, scenarios.Scenario]:
    """(t, q) of a ROS 2 bag written by ``run --bag``, and its scenario as it was set."""
    from types import SimpleNamespace

    from ..ros.bag import read_bag

    if args.settings:
        raise UsageError(f"--set applies to a scenario run; {str(target)!r} is a ROS 2 bag, "
                         "replayed as it was recorded")
    found = _usage(read_bag, target)
    name = str(found.info["scenario"])
    if name in carry_names() or name in scenarios.names("team"):
        raise UsageError(f"bag {str(target)[:60]!r} names scenario {name!r}, which is not "
                         "two free arms (run --bag records only those); pass a bag written "
                         "by coopreach run --bag")
    sc = _scenario(name)
    recorded = _usage(settings.check_recorded, found.info.get("settings") or {},
                      f"bag {str(target)[:60]!r}")
    if recorded.get("camera", "none") != "none":  # the run's cameras, as for a .npz file
        _usage(settings.check_together, list(recorded), sc)
        sc = _usage(settings.configure, sc, recorded)[0]
    return SimpleNamespace(t=found.t, q=found.q), sc


def _show(system: Any, run: Any, args: argparse.Namespace, camera: Any = None) -> int:
    """Write ``run`` as an offline HTML page (``--html``) or replay it in meshcat.

    ``camera`` (a :class:`~coopreach.camera.CameraRig`, or ``None``) is drawn as frustums.
    The replay serves until Ctrl-C; the viewer's server is closed on every way out.
    """
    from .. import visualization as viz

    show = viz.PARTS if getattr(args, "frames", False) else viz.WITHOUT_FRAMES
    if args.html is not None and str(args.html) == "-":  # the page on standard output
        text = viz.scene_html(system, run, VIEW_FPS, speed=args.speed,
                              max_frames=args.max_frames, camera=camera, show=show)
        sys.stdout.write(text)
        sys.stdout.flush()
        return 0
    if args.html is not None:
        try:
            path = viz.export_html(system, run, args.html, VIEW_FPS, speed=args.speed,
                                   max_frames=args.max_frames, camera=camera, show=show)
        except OSError as exc:
            raise UsageError(f"cannot write --html {str(args.html)!r} ({exc.strerror})"
                             ) from None
        print(f"wrote {path}")
        return 0
    viewer = viz.Viewer(system, show=show)
    try:
        print(f"meshcat serves {viewer.url}", flush=True)
        viewer.replay(run, speed=args.speed, fps=VIEW_FPS, max_frames=args.max_frames,
                      camera=camera)
        print("replayed in meshcat; press Ctrl-C to stop the server", flush=True)
        import time

        while True:
            time.sleep(1.0)
    except Terminated:
        raise
    except KeyboardInterrupt:  # Ctrl-C is how the viewer is meant to end
        return 0
    finally:
        viewer.close()


def cmd_view_carry(args: argparse.Namespace) -> int:
    """Run a carrying scenario and show it (arms and the object held) or write it as HTML."""
    from .. import visualization as viz
    from ..budget import check_frame_count

    t_final, dt_out = _carry_settings(args.target, args)
    sc = scenarios.get(args.target)
    _check_duration(t_final, dt_out)
    check_frame_count(t_final, VIEW_FPS, args.speed, args.max_frames)
    traj = _usage(lambda: sc.simulate(t_final=t_final, dt_out=dt_out))
    run = viz.carried_run(sc.chain, traj)
    system = sc.viewer_system()
    return _show(system, run, args)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread so that cleanup runs as for Ctrl-C."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated(signum)


@contextmanager
def _stop_on_signals() -> Iterator[None]:
    """While inside, SIGTERM and SIGHUP raise :class:`Terminated` (in the main thread)."""
    import threading

    names = [n for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n)]
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {n: signal.signal(getattr(signal, n), _raise_terminated) for n in names}
    try:
        yield
    finally:
        for n, handler in previous.items():
            signal.signal(getattr(signal, n), handler)


COMMANDS = {"list": cmd_list, "run": cmd_run, "reproduce": cmd_reproduce, "view": cmd_view,
            "ros": cmd_ros}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``coopreach`` and ``python -m coopreach``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = COMMANDS.get(args.command) or getattr(args, "handler", None)
    try:
        if args.command in COMMANDS:
            with _stop_on_signals():
                return int(handler(args))
        return int(handler(args))
    except SimulationDiverged as exc:
        print(f"coopreach {args.command}: {exc}", file=sys.stderr)
        return 1
    except CoopreachError as exc:  # bad input (UsageError), a budget, any of ours: exit 2
        print(f"coopreach {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"coopreach {args.command}: error: out of memory; ask for a smaller run "
              "(--t-final, --dt-out)", file=sys.stderr)
        return 1
    except Terminated as exc:
        print(f"coopreach {args.command}: stopped by {exc}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print(f"coopreach {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and closed: not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
