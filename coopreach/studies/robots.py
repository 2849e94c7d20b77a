r"""Each robot scenario "as the robot would see it" (SPEC §6.2), beside its ideal run.

The ideal run is the continuous law on a frictionless plant with unlimited torque. The
robot's run has everything a real arm adds, each at a stated value:

* a digital controller at :data:`RATE_HZ` (and, as a second variant, at
  :data:`SLOW_RATE_HZ`) with zero-order hold;
* 16-bit absolute encoders, δ = 2π/2¹⁶ = :data:`ENCODER_RESOLUTION_RAD` (no noise beyond
  the quantisation: the quantisation error is already a ±δ/2 uniform noise);
* the velocity a drive would estimate: a backward difference of the encoder readings
  through a first-order low-pass at :data:`VELOCITY_FILTER_HZ`;
* the URDF's own joint friction (``<dynamics damping friction>``, viscous and Coulomb);
* the command clipped at the URDF effort limits, as drives do.

:func:`robot_variant` builds the variant of any scenario, :func:`compare` runs both and
:func:`report_section` writes the table of ``coopreach reproduce``.

>>> from coopreach import robot_study
>>> rows = robot_study.compare(["panda-pair"], t_final=2.0)  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .. import scenarios
from ..analysis.limits import limit_report
from ..exceptions import SimulationDiverged

ROBOTS = ("talos-arms", "baxter-arms", "panda-pair")
"""The robot scenarios the report compares."""
RATE_HZ = 1000.0
"""The controller rate of the robot variant [Hz]: the torque loop of a Panda (FCI) or
Talos (ros_control) runs at 1 kHz."""
SLOW_RATE_HZ = 100.0
"""The second variant's rate [Hz]: a controller behind a 10 ms middleware cycle."""
ENCODER_RESOLUTION_RAD = 2 * np.pi / 2**16
"""δ [rad] of a 16-bit absolute joint encoder (9.6e-5 rad; a Panda's are finer)."""
VELOCITY_FILTER_HZ = 50.0
"""f_c [Hz] of the velocity estimate. At 1 kHz a one-count step δ is a velocity spike of
δ/T_s = 0.096 rad/s; the filter passes 1 - exp(-2π f_c T_s) = 27 % of it and keeps the
estimate's lag, 1/(2π f_c) = 3 ms, a tenth of the arms' fastest closed-loop time constant."""
RISE_NOTE_J = 0.1
"""A storage rise above which the report says the controller fed energy in [J] (the 1 kHz
runs measure ≤ 2e-6 J)."""


def robot_variant(sc: Any, rate_hz: float = RATE_HZ) -> Any:
    """The scenario ``sc`` with everything a real arm adds (module docstring), at ``rate_hz``.

    Parameters
    ----------
    sc : Scenario
    rate_hz : float
        Controller rate [Hz], > 0; the output period 10 ms must be a whole number of
        periods.
    """
    return dataclasses.replace(
        sc, rate_hz=float(rate_hz), encoder_resolution_rad=ENCODER_RESOLUTION_RAD,
        encoder_noise_rad=0.0, velocity_filter_hz=VELOCITY_FILTER_HZ, joint_damping="urdf",
        joint_friction="urdf", saturate="clip")


def _row(sc: Any, traj: Any, wall: float) -> dict[str, Any]:
    m = traj.metrics()
    lim = limit_report(sc.system, traj)
    info = traj.info
    return {
        "settle_1mm_left_s": m["settle_time_1mm_left_s"],
        "settle_1mm_right_s": m["settle_time_1mm_right_s"],
        "final_error_left_m": m["final_error_left_m"],
        "final_error_right_m": m["final_error_right_m"],
        "sync_error_max_rad": m["sync_error_max_rad"],
        "sync_error_final_rad": m["sync_error_final_rad"],
        "peak_torque_ratio": max(lim["peak_torque_ratio_left"], lim["peak_torque_ratio_right"]),
        "clipped_fraction": float(info.get("clipped_fraction", 0.0)),
        "storage_largest_rise_J": float(info.get("storage_largest_rise_J", 0.0)),
        "injected_work_J": float(info.get("sampled_injected_work_J", 0.0)),
        "backend": info.get("backend", ""),
        "wall_s": wall,
    }


def compare(names: Sequence[str] = ROBOTS, t_final: float | None = None,
            rates: Sequence[float] = (RATE_HZ, SLOW_RATE_HZ),
            progress: Callable[[str], Any] | None = None) -> list[dict[str, Any]]:
    """Run each scenario ideal and as the robot would see it at each rate.

    Returns
    -------
    list of dict
        One row per (scenario, variant): ``scenario``, ``variant`` (``"ideal"`` or
        ``"robot @ f Hz"``) and the figures of :func:`_row` (settling [s], final errors [m],
        synchronisation [rad], peak ``|τ|``/limit [-], clipped fraction of the samples,
        the storage's largest rise and the injected work [J], the backend, wall time [s]).
        A diverged run's row has ``diverged`` = its time [s] and no figures.
    """
    rows: list[dict[str, Any]] = []
    for name in names:
        base = scenarios.get(name)
        for label, sc in [("ideal", base)] + [(f"robot @ {r:g} Hz", robot_variant(base, r))
                                              for r in rates]:
            if progress:
                progress(f"{name} [{label}]")
            start = time.perf_counter()
            try:
                traj = sc.simulate(t_final=t_final)
            except SimulationDiverged as e:
                rows.append({"scenario": name, "variant": label, "diverged": e.t})
                continue
            rows.append({"scenario": name, "variant": label,
                         **_row(sc, traj, time.perf_counter() - start)})
    return rows


def _fmt(x: float, spec: str) -> str:
    return "never" if x == float("inf") else format(x, spec)


def report_section(out: str | os.PathLike[str], t_final: float | None = None,
                   progress: Callable[[str], Any] | None = None) -> tuple[list[str], list[dict]]:
    """The report's "As the robot would see it" section (Markdown lines) and its rows.

    Runs :func:`compare` on :data:`ROBOTS` (about 25 s of CPU with the compiled engine).
    """
    del out  # the section has a table only
    rows = compare(t_final=t_final, progress=progress)
    return section_lines(rows), rows


def summary(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The rows keyed ``"scenario [variant]"``, as ``report.json`` holds them."""
    return {f"{r['scenario']} [{r['variant']}]": r for r in rows}


def section_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The section's Markdown lines for the rows of :func:`compare`."""
    lines = ["## As the robot would see it (SPEC §6.2)", "",
             f"Each robot scenario ideal (continuous law, no friction, unlimited torque) and "
             f"with everything a real arm adds: a digital controller at {RATE_HZ:g} Hz (and "
             f"{SLOW_RATE_HZ:g} Hz) with zero-order hold, 16-bit encoders (δ = "
             f"{ENCODER_RESOLUTION_RAD:.2e} rad), velocity by a filtered difference at "
             f"{VELOCITY_FILTER_HZ:g} Hz, the URDF's joint friction, and the command clipped at "
             "the URDF effort limits (`coopreach.studies.robots`).", "",
             "| scenario | variant | settle 1 mm L / R [s] | final error L / R [m] | "
             "max sync [rad] | peak τ / limit | clipped | storage rise [J] | injected [J] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "diverged" in r:
            lines.append(f"| {r['scenario']} | {r['variant']} | diverged at "
                         f"{r['diverged']:.3g} s | | | | | | |")
            continue
        lines.append(
            f"| {r['scenario']} | {r['variant']} | {_fmt(r['settle_1mm_left_s'], '.2f')} / "
            f"{_fmt(r['settle_1mm_right_s'], '.2f')} | {r['final_error_left_m']:.2e} / "
            f"{r['final_error_right_m']:.2e} | {r['sync_error_max_rad']:.3f} | "
            f"{r['peak_torque_ratio']:.2f} | {100 * r['clipped_fraction']:.1f} % | "
            f"{r['storage_largest_rise_J']:.2e} | {r['injected_work_J']:.2e} |")
    lines += ["", "A peak τ / limit above 1 in an ideal run is a torque no drive could give; "
              "the robot's run clips it. A robot's final error is set by the encoders' "
              "quantisation and by Coulomb friction, which the law (no integral action) "
              "cannot overcome once Jᵀ K_p Δx falls inside the friction band f: the hand "
              "stops short.", ""]
    for r in rows:
        if r.get("storage_largest_rise_J", 0.0) > RISE_NOTE_J:
            lines.append(f"- {r['scenario']} {r['variant']}: the storage rose by "
                         f"{r['storage_largest_rise_J']:.3g} J and the controller injected "
                         f"{r['injected_work_J']:.3g} J: at this rate the held torque "
                         "feeds energy into the arms (SPEC §6.2's sampled-data effect).")
    return lines + [""]
