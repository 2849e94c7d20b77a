"""``coopreach ros plant`` and ``coopreach ros controller``: the ROS 2 bridge's commands.

``coopreach ros plant NAME [--lockstep] [--set ...] [--t-final S] [--out DIR]`` runs the
scenario as simulated hardware (:mod:`coopreach.ros.plant`) and writes its run folder as
``coopreach run`` does; ``coopreach ros controller NAME [--set ...] [--t-final S]
[--controller NAME]`` runs the scenario's sampled controller as a node
(:mod:`coopreach.ros.node`). Both need the extra (``pip install "coopreach[ros]"``); without
it they exit 2 with that line, before any work. :func:`add_commands` is called by
:func:`coopreach.cli.build_parser`, which routes both to :func:`run_ros` once ``--set`` is
applied.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..exceptions import UsageError
from .argtypes import positive_float

STATE_TIMEOUT_S = 1.0
"""Default ``--state-timeout``: the controller stops (zero effort) after this long without a
state [s]; well above a lockstep period's integration here (~40 ms at 100 Hz)."""
WAIT_S = 20.0
"""Default ``--wait``: the longest wait for the other node [s] (DDS discovery takes ~1 s)."""


def add_commands(sub: Any, add_set: Callable[[argparse.ArgumentParser], None]
                 ) -> list[argparse.ArgumentParser]:
    """Add ``ros plant`` and ``ros controller`` to ``sub``; return their two parsers."""
    from ..ros.names import DEFAULT_CONTROLLER

    ros = sub.add_parser("ros", help="the ROS 2 bridge: the plant or the controller as a node",
                         description="Run a scenario's plant or its sampled controller as a "
                                     "ROS 2 node (needs pip install \"coopreach[ros]\").")
    rsub = ros.add_subparsers(dest="ros_command", required=True, parser_class=type(ros))
    plant = rsub.add_parser("plant", help="simulated hardware: publishes /joint_states, "
                                          "applies /<controller>/commands")
    ctrl = rsub.add_parser("controller", help="the scenario's sampled controller: reads "
                                              "/joint_states, publishes efforts")
    for p in (plant, ctrl):
        p.add_argument("name", help="scenario name (see `coopreach list`)")
        p.add_argument("--coupling", default=None)
        p.add_argument("--t-final", type=positive_float, default=None, metavar="SECONDS")
        p.add_argument("--controller", default=DEFAULT_CONTROLLER, metavar="NAME",
                       help="efforts on /NAME/commands (default effort_controller)")
        p.add_argument("--wait", type=positive_float, default=WAIT_S, metavar="SECONDS",
                       help=f"longest wait for the other node (default {WAIT_S:g} s)")
        add_set(p)
    plant.add_argument("--lockstep", action="store_true",
                       help="advance one control period per command received (the result "
                            "equals `coopreach run`'s); default: real time")
    plant.add_argument("--dt", type=positive_float, default=None, metavar="SECONDS",
                       help="inner RK4 step dividing 1/rate_hz (default: as coopreach run "
                            "with --lockstep, <= 1 ms in real time)")
    plant.add_argument("--out", type=Path, default=Path("results"), metavar="DIR")
    plant.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    plant.set_defaults(dt_out=None, terms=[])
    ctrl.add_argument("--state-timeout", type=positive_float, default=STATE_TIMEOUT_S,
                      metavar="SECONDS",
                      help="with no state for this long, command zero effort once and stop "
                           f"(default {STATE_TIMEOUT_S:g} s)")
    ctrl.set_defaults(dt_out=None, terms=[])
    return [plant, ctrl]


def check_extra() -> None:
    """Exit 2 with the install line when the extra is missing (before any work)."""
    from ..ros.names import require_ros

    require_ros()


def run_ros(args: argparse.Namespace, run: Any) -> int:
    """Run ``ros plant`` or ``ros controller`` on ``run`` (the configured scenario)."""
    if args.ros_command == "plant":
        return _plant(args, run)
    return _controller(args, run)


def _options(run: Any) -> bool:
    """``enforce_theorem`` from the run settings (method, rtol, atol do not apply)."""
    return bool(run.options.get("enforce_theorem", True))


def _plant(args: argparse.Namespace, run: Any) -> int:
    from ..results.run_folder import (
        check_run_folder,
        check_writable,
        run_folder_name,
        run_metrics,
        write_run,
    )
    from ..ros.names import urdf_joint_names
    from ..ros.node import RosPlantLink
    from ..ros.plant import run_plant

    sc = run.scenario
    folder = args.out / run_folder_name(sc.name, run.coupling, sc.default_coupling)
    check_writable(args.out)
    check_run_folder(folder)
    with RosPlantLink(urdf_joint_names(sc.system), args.controller,
                      lockstep=args.lockstep) as link:
        traj = run_plant(sc, run.coupling, run.t_final, link, lockstep=args.lockstep,
                         dt_out=run.dt_out, dt=args.dt, wait_s=args.wait,
                         enforce_theorem=_options(run), info={"settings": run.given})
    try:
        write_run(folder, traj, sc.system, plots=not args.no_plots)
    except OSError as exc:
        raise UsageError(f"cannot write the run folder {str(folder)!r} ({exc.strerror}); "
                         "pass --out with a folder you can write to") from None
    mode = "lockstep" if args.lockstep else "real time"
    print(f"{sc.name} as ROS 2 hardware ({mode}, {sc.rate_hz:g} Hz), {run.t_final:g} s:")
    metrics, _ = run_metrics(traj, sc.system)
    for key in ("final_error_left_m", "final_error_right_m", "sync_error_integral_rad_s"):
        if key in metrics:
            print(f"  {key:40s} {metrics[key]:.6g}")
    for key, value in traj.info.items():
        if key.startswith("ros_"):
            print(f"  {key:40s} {value:.6g}" if isinstance(value, float) else
                  f"  {key:40s} {value}")
    print(f"wrote {folder}/")
    return 0


def _controller(args: argparse.Namespace, run: Any) -> int:
    from ..ros.controller import ControllerCore
    from ..ros.names import command_topic
    from ..ros.node import run_controller

    sc = run.scenario
    if not sc.rate_hz > 0:
        raise UsageError(f"the ROS controller is a sampled controller; scenario {sc.name!r} "
                         f"has rate_hz = {sc.rate_hz:g}; pass --set rate_hz=R (e.g. "
                         "rate_hz=100)")
    command_topic(args.controller)  # a name that is not a ROS name: refused before the banner
    loop = sc.closed_loop(run.coupling, _options(run))
    core = ControllerCore(sc.sampled_controller(loop))
    t_final = args.t_final  # None: until the states stop
    print(f"coopreach ros controller: {sc.name} at {sc.rate_hz:g} Hz, efforts on "
          f"/{args.controller}/commands for joints {core.names}", flush=True)
    out = run_controller(core, args.controller, t_final=t_final,
                         state_timeout=args.state_timeout, wait_s=args.wait,
                         say=lambda line: print(line, file=sys.stderr, flush=True))
    print(f"coopreach ros controller: {out['computed']} states computed on, {out['held']} "
          f"late ones held, at {out['rate_hz']:.1f} Hz; compute time median "
          f"{out['compute_median_s'] * 1e3:.3f} ms, p99 {out['compute_p99_s'] * 1e3:.3f} ms; "
          f"stopped by {out['stopped']}", flush=True)
    return 0
