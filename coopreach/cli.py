"""The ``coopreach`` command line: list, run, reproduce, view.

Bad input exits with status 2 and a one-line message (no traceback, no half-written files).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import scenarios
from .exceptions import CoopreachError, SimulationDiverged, UsageError
from .sweep_cli import add_commands as add_sweep_commands


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number of seconds > 0, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {text!r}")
    return value


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, status 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``coopreach``."""
    p = _Parser(prog="coopreach", description="Cooperative reaching control for dual arms.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="list the scenarios")
    run = sub.add_parser("run", help="simulate one scenario and write its results")
    run.add_argument("name", help="scenario name (see `coopreach list`)")
    run.add_argument("--coupling", default=None, help=f"one of {', '.join(scenarios.COUPLINGS)}")
    run.add_argument("--t-final", type=positive_float, default=None, metavar="SECONDS")
    run.add_argument("--dt-out", type=positive_float, default=0.01, metavar="SECONDS",
                     help="output sampling period (default 0.01 s)")
    run.add_argument("--out", type=Path, default=Path("results"), metavar="DIR")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    rep = sub.add_parser("reproduce", help="run every deck experiment and write a report")
    rep.add_argument("--out", type=Path, default=Path("results"), metavar="DIR")
    rep.add_argument("--t-final", type=positive_float, default=None, metavar="SECONDS",
                     help="override every run's duration (quick check)")
    view = sub.add_parser("view", help="show a scenario or a trajectory.npz in meshcat")
    view.add_argument("target", help="scenario name or PATH/trajectory.npz")
    view.add_argument("--html", type=Path, default=None, metavar="FILE",
                      help="write a self-contained HTML animation instead of serving")
    view.add_argument("--coupling", default=None)
    view.add_argument("--t-final", type=positive_float, default=None, metavar="SECONDS")
    add_sweep_commands(sub)
    return p


def _progress_bar(total: float, desc: str) -> Any:
    """A tqdm bar over simulated seconds on a terminal; ``None`` when not a terminal."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=round(total, 3), desc=desc, unit="s(sim)", leave=False,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s "
                           "[{elapsed}<{remaining}]")


def _scenario(name: str) -> scenarios.Scenario:
    try:
        return scenarios.get(name)
    except CoopreachError as exc:
        raise UsageError(str(exc)) from None


def _check_coupling(label: str | None) -> None:
    if label is not None and label not in scenarios.COUPLINGS:
        raise UsageError(f"no coupling {label!r}; couplings: {', '.join(scenarios.COUPLINGS)}")


def cmd_list(args: argparse.Namespace) -> int:
    """Print the scenarios, one line each."""
    for name in scenarios.names():
        sc = scenarios.get(name)
        print(f"{name:30s} {sc.arms:28s} default coupling {sc.default_coupling:9s} "
              f"[{sc.source.split(' (')[0]}] {sc.description}")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    """Simulate one scenario, print its summary, write its files."""
    from .results import check_writable, run_folder_name, write_run

    sc = _scenario(args.name)
    _check_coupling(args.coupling)
    label = args.coupling or sc.default_coupling
    try:
        check_writable(args.out)
    except CoopreachError as exc:
        raise UsageError(str(exc)) from None
    t_final = args.t_final or sc.t_final
    bar = _progress_bar(t_final, f"{sc.name} [{label}]")
    last = [0.0]

    def progress(t: float) -> None:
        if bar is not None:
            bar.update(round(t - last[0], 3))
            last[0] = t

    try:
        traj = sc.simulate(label, t_final=t_final, dt_out=args.dt_out, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    folder = write_run(args.out / run_folder_name(sc.name, label, sc.default_coupling), traj,
                       sc.system, plots=not args.no_plots)
    print(f"{sc.name} with coupling {label!r} ({sc.source}), {t_final:g} s:")
    for key, value in traj.metrics().items():
        print(f"  {key:40s} {value:.6g}")
    if not traj.info.get("proof_applies", True):
        print(f"  note: the stability proof does not apply: {traj.info.get('proof_note')}")
    print(f"wrote {folder}/")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run every experiment and write the report."""
    from .report import reproduce
    from .results import check_writable

    try:
        check_writable(args.out)
    except CoopreachError as exc:
        raise UsageError(str(exc)) from None
    tty = sys.stderr.isatty()

    def progress(what: str) -> None:
        if tty:
            print(f"running {what} ...", file=sys.stderr)

    report = reproduce(args.out, t_final=args.t_final, progress=progress)
    print(f"wrote {report}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    """Show a scenario's run or a saved trajectory in meshcat."""
    from . import visualization as viz
    from .trajectory import load_trajectory

    target = Path(args.target)
    if target.suffix == ".npz" or target.exists():
        if not target.is_file():
            raise UsageError(f"no trajectory file {str(target)!r}; pass PATH/trajectory.npz")
        traj = load_trajectory(target)
        name = str(traj.info.get("scenario") or "")
        sc = _scenario(name)
    else:
        sc = _scenario(args.target)
        _check_coupling(args.coupling)
        traj = sc.simulate(args.coupling, t_final=args.t_final)
    system = sc.viewer_system()
    if args.html is not None:
        path = viz.export_html(system, traj, args.html)
        print(f"wrote {path}")
        return 0
    viewer = viz.replay(system, traj)
    print("replayed in meshcat; press Ctrl-C to stop the server")
    try:
        import time

        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        viewer.close()
    return 0


COMMANDS = {"list": cmd_list, "run": cmd_run, "reproduce": cmd_reproduce, "view": cmd_view}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``coopreach`` and ``python -m coopreach``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = COMMANDS.get(args.command) or getattr(args, "handler", None)
    try:
        return int(handler(args))
    except UsageError as exc:
        print(f"coopreach {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except SimulationDiverged as exc:
        print(f"coopreach {args.command}: {exc}", file=sys.stderr)
        return 1
    except CoopreachError as exc:
        print(f"coopreach {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"coopreach {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and closed: not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
