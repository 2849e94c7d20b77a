r"""Humanlike natural-motion measures of each end point (SPEC §6.5).

Human reaching is nearly straight, with a bell-shaped, symmetric speed profile close to the
minimum-jerk movement of Flash & Hogan (1985),

.. math:: x(\tau) = x_0 + D\,(10\tau^3 - 15\tau^4 + 6\tau^5), \qquad
          \|\dot x\| = \frac{D}{T}\,30\,\tau^2 (1 - \tau)^2, \quad \tau = t / T,

whose peak speed is 1.875 D/T at τ = ½. Three measures compare an arm's end point with it:

- **straightness** = the largest perpendicular distance of the path from the chord
  x(t_on) → x(t_off), divided by the chord length (0 for a straight movement);
- **speed symmetry** = (t_peak − t_on) / t_move with t_move = t_off − t_on (½ for any
  time-symmetric profile, so ½ for minimum jerk);
- **minimum-jerk distance** = RMS over the samples in [t_on, t_off] of the difference between
  the speed and the minimum-jerk speed of the same distance and duration, divided by the
  minimum-jerk peak speed (0 for a minimum-jerk movement).

Choices (the SPEC leaves them open):

- The speed is ``‖J(q) v‖`` from the stored q and v (:func:`end_point_velocities`,
  Pinocchio's Jacobian in ``LOCAL_WORLD_ALIGNED``), exact at every sample; not a finite
  difference of the sampled end points.
- t_off is the SPEC's t_move rule: the first sample after which the speed stays below
  :data:`SPEED_THRESHOLD` = 5 % of its peak. The onset t_on is the same rule read forwards:
  the first sample at which the speed reaches 5 % of its peak. (Measured from t = 0 with an
  offset at 5 %, a minimum-jerk movement would score 0.532, not the SPEC's 0.5.) A run starts
  at rest and its controller acts at once, so t_on is a few samples.
- Distance and duration are measured the same way on the reference: it is the minimum-jerk
  movement whose own 5 % onset and offset are t_on and t_off and which travels the measured
  chord ``|x(t_off) − x(t_on)|`` between them. A minimum-jerk movement of duration T crosses
  5 % of its peak at τ₅ = 0.0594 and 1 − τ₅, so the reference lasts
  t_move / (1 − 2τ₅) = t_move / 0.8811 and covers D = chord / (1 − 2 s(τ₅)), s the
  minimum-jerk position profile. A sampled minimum-jerk movement then scores 0 to sampling
  error.
- A peak fewer than :data:`MIN_RISE_SAMPLES` samples after the onset is under-resolved:
  the measures are given with a ``warning``.
- An arm that does not move (peak speed below :data:`STILL_SPEED_M_PER_S`), a movement that
  does not settle below 5 % within the run, one that spans fewer than three samples, and a
  path that ends where it began (chord below :data:`MIN_CHORD_RATIO` of its largest
  excursion) give NaN measures and a
  ``note`` that says which.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._checks import Vector, check_matrix, check_vector, row_norms
from ..exceptions import DimensionError

SPEED_THRESHOLD = 0.05
"""Onset and offset of a movement: the speed crosses this fraction of its peak (SPEC §6.5)."""
STILL_SPEED_M_PER_S = 1e-9
"""An end point whose peak speed is below this does not move [m/s] (round-off of a resting
arm is ~1e-16 m/s; the slowest scenario's peak is ~0.1 m/s)."""
MIN_CHORD_RATIO = 0.01
"""A chord shorter than this fraction of the path's largest distance from its onset point
means the path ends where it began (out and back): the measures are undefined."""
MIN_JERK_PEAK_FACTOR = 1.875
"""Peak speed of a minimum-jerk movement in units of D/T (30/16, at τ = ½)."""
MIN_JERK_TAU_ONSET = 0.5 * (1.0 - math.sqrt(1.0 - 4.0 * math.sqrt(
    SPEED_THRESHOLD * MIN_JERK_PEAK_FACTOR / 30.0)))
"""τ₅ = 0.05943: where a minimum-jerk speed 30τ²(1−τ)² reaches 5 % of its peak (and at 1−τ₅)."""
MIN_RISE_SAMPLES = 3
"""Fewer samples than this from onset to peak and the peak is under-resolved: at 10 ms the
redundant pair's speed (``planar4-shoulders``), which peaks 6.3 ms after the start, shows a
peak 21 % low and a t_move 33 % long; at 1 ms, 0.1 % and 0.2 % (0.1 ms samples as the
reference)."""
SIDES = ("left", "right")
MEASURES = ("straightness", "speed_symmetry", "min_jerk_distance")
"""The three measures, the names of the summary keys ``{measure}_{side}``."""


def min_jerk_position(tau: Vector) -> Vector:
    """Fraction of the distance covered by a minimum-jerk movement, 10τ³ − 15τ⁴ + 6τ⁵.

    Parameters
    ----------
    tau : ndarray, shape (N,)
        Normalised time t/T, clipped to [0, 1] (the movement rests outside).
    """
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


_MIN_JERK_CHORD_FRACTION = 1.0 - 2.0 * float(min_jerk_position(np.array([MIN_JERK_TAU_ONSET]))[0])
"""1 − 2 s(τ₅): the fraction of its distance D a minimum-jerk movement covers between its 5 %
onset and offset (computed once, as :func:`natural_motion` computed it for every arm)."""


def min_jerk_speed(t: Vector, distance: float, duration: float, t_start: float = 0.0) -> Vector:
    r"""Speed of the minimum-jerk movement of ``distance`` in ``duration`` (Flash & Hogan 1985).

    .. math:: s(t) = \frac{D}{T}\,(30\tau^2 - 60\tau^3 + 30\tau^4), \quad
              \tau = (t - t_0)/T \in [0, 1], \quad s = 0 \text{ outside}

    Parameters
    ----------
    t : ndarray, shape (N,)
        Times [s].
    distance : float
        D, the distance travelled [m].
    duration : float
        T > 0, the movement's duration [s].
    t_start : float, optional
        t₀, when it starts [s].

    Returns
    -------
    ndarray, shape (N,)
        Speed [m/s]; its peak is 1.875 D/T at t₀ + T/2.
    """
    tau = (np.asarray(t, dtype=float) - t_start) / duration
    inside = (tau >= 0.0) & (tau <= 1.0)
    return np.where(inside, distance / duration * 30.0 * tau**2 * (1.0 - tau)**2, 0.0)


@dataclass(frozen=True)
class NaturalMotion:
    """The natural-motion measures of one end point (SPEC §6.5); NaN ones have a ``note``.

    Attributes
    ----------
    straightness : float
        Largest perpendicular distance from the chord ÷ chord length [-].
    speed_symmetry : float
        (t_peak − t_on) / t_move [-]; 0.5 for minimum jerk.
    min_jerk_distance : float
        RMS(speed − minimum-jerk speed) ÷ minimum-jerk peak speed [-].
    t_on, t_peak, t_off : float
        Onset, peak-speed and offset times [s]; t_move = t_off − t_on.
    peak_speed : float
        Largest end-point speed [m/s].
    chord : float
        ``|x(t_off) − x(t_on)|`` [m].
    min_jerk_start, min_jerk_duration, min_jerk_distance_m : float
        The reference movement: start [s], duration [s] and distance D [m].
    note : str
        Why the measures are NaN; empty when they are not.
    warning : str
        Why finite measures are imprecise (a peak too few samples after the onset); empty
        when they are not.
    """

    straightness: float
    speed_symmetry: float
    min_jerk_distance: float
    t_on: float = math.nan
    t_peak: float = math.nan
    t_off: float = math.nan
    peak_speed: float = math.nan
    chord: float = math.nan
    min_jerk_start: float = math.nan
    min_jerk_duration: float = math.nan
    min_jerk_distance_m: float = math.nan
    note: str = ""
    warning: str = ""

    @property
    def t_move(self) -> float:
        """t_off − t_on [s]."""
        return self.t_off - self.t_on

    def reference_speed(self, t: Vector) -> Vector:
        """The reference minimum-jerk speed at times ``t`` (N,) [m/s]; NaN when undefined."""
        if not math.isfinite(self.min_jerk_duration):
            return np.full(np.shape(t), np.nan)
        return min_jerk_speed(t, self.min_jerk_distance_m, self.min_jerk_duration,
                              self.min_jerk_start)


def _undefined(note: str, **known: float) -> NaturalMotion:
    return NaturalMotion(math.nan, math.nan, math.nan, note=note, **known)


def natural_motion(t: Vector, x: Vector, xdot: Vector) -> NaturalMotion:
    """The three measures of one end point, sampled at times ``t``.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Increasing sample times [s].
    x : ndarray, shape (N, k)
        End point, world frame [m].
    xdot : ndarray, shape (N, k)
        End-point velocity, world frame [m/s].

    Returns
    -------
    NaturalMotion
        Sample-accurate: t_on, t_peak and t_off are sample times, so the symmetry is
        within about 2.5 h / t_move of its continuous value for a sample spacing h.

    Raises
    ------
    DimensionError
        If ``t`` is not 1-D, ``x`` and ``xdot`` not both (N, k), or an entry is not finite.
    """
    if np.ndim(t) != 1:
        raise DimensionError(f"t has shape {np.shape(t)}, expected (N,); pass the sample times")
    t = check_vector(t, len(t), "t")
    if np.ndim(x) != 2:
        raise DimensionError(f"x has shape {np.shape(x)}, expected (N, k) = ({len(t)}, k); "
                             "pass one end-point row per sample time")
    x = check_matrix(x, (len(t), np.shape(x)[1]), "x", diagonal_ok=False)
    xdot = check_matrix(xdot, x.shape, "xdot", diagonal_ok=False)
    speed = row_norms(xdot)
    if len(t) == 0:
        return _undefined("no samples")
    i_peak = int(np.argmax(speed))
    peak = float(speed[i_peak])
    if not peak >= STILL_SPEED_M_PER_S:
        return _undefined(f"the end point does not move (peak speed {peak:.1e} m/s < "
                          f"{STILL_SPEED_M_PER_S:g} m/s)", peak_speed=peak)
    above = np.flatnonzero(speed >= SPEED_THRESHOLD * peak)
    i_on, i_last = int(above[0]), int(above[-1])
    known = dict(peak_speed=peak, t_on=float(t[i_on]), t_peak=float(t[i_peak]))
    if i_last == len(t) - 1:
        return _undefined(f"the speed does not settle below {SPEED_THRESHOLD:.0%} of its peak "
                          f"within the run (t_final = {t[-1]:g} s); run longer", **known)
    i_off = i_last + 1
    if i_off - i_on < 2:
        return _undefined(f"the movement spans fewer than 3 samples ({t[i_on]:g} to "
                          f"{t[i_off]:g} s); sample faster (--dt-out)", **known)
    known["t_off"] = float(t[i_off])
    chord_vec = x[i_off] - x[i_on]
    chord = float(np.linalg.norm(chord_vec))
    known["chord"] = chord
    window = slice(i_on, i_off + 1)
    rel = x[window] - x[i_on]
    excursion = float(row_norms(rel).max())
    if not chord >= MIN_CHORD_RATIO * excursion:
        return _undefined(f"the path ends where it began (chord {chord:.1e} m, under "
                          f"{MIN_CHORD_RATIO:.0%} of its largest excursion {excursion:.3g} m)",
                          **known)
    u = chord_vec / chord
    perpendicular = rel - np.outer(rel @ u, u)
    straightness = float(row_norms(perpendicular).max()) / chord
    t_move = known["t_off"] - known["t_on"]
    symmetry = (known["t_peak"] - known["t_on"]) / t_move
    tau5 = MIN_JERK_TAU_ONSET
    duration = t_move / (1.0 - 2.0 * tau5)
    distance = chord / _MIN_JERK_CHORD_FRACTION
    start = known["t_on"] - tau5 * duration
    ref = min_jerk_speed(t[window], distance, duration, start)
    rms = float(np.sqrt(np.mean((speed[window] - ref) ** 2)))
    ref_peak = MIN_JERK_PEAK_FACTOR * distance / duration
    warning = ""
    if i_peak - i_on < MIN_RISE_SAMPLES:
        warning = (f"the speed peaks {i_peak - i_on} sample(s) after its onset, so the peak, "
                   f"t_move and the symmetry are under-resolved at a sample spacing of "
                   f"{t[i_on] - t[i_on - 1] if i_on else t[1] - t[0]:g} s; sample faster "
                   "(--dt-out)")
    return NaturalMotion(straightness, symmetry, rms / ref_peak, min_jerk_start=start,
                         min_jerk_duration=duration, min_jerk_distance_m=distance,
                         warning=warning, **known)


def end_point_velocities(system: Any, traj: Any) -> tuple[Vector, Vector]:
    """ẋ = J(q) v of both end points at every sample, world frame [m/s], each (N, k).

    Parameters
    ----------
    system : DualArm
        The arms of the run (:meth:`~coopreach.system.dual_arm.DualArm.jacobians`: translational,
        ``LOCAL_WORLD_ALIGNED``).
    traj : Trajectory
        The run: its ``q_left``, ``q_right``, ``v_left``, ``v_right``.
    """
    kept = getattr(traj, "remembered_end_point_velocities", None)
    if kept is not None and (found := kept(system)) is not None:
        return found  # the compiled engine's, computed with the samples (same Jacobians)
    N, k = len(traj.t), system.task_dim
    xdot_left, xdot_right = np.empty((N, k)), np.empty((N, k))
    for j in range(N):
        J_left, J_right = system.jacobians(system.join(traj.q_left[j], traj.q_right[j], "q"))
        xdot_left[j] = J_left @ traj.v_left[j]
        xdot_right[j] = J_right @ traj.v_right[j]
    return xdot_left, xdot_right


def trajectory_natural_motion(system: Any, traj: Any) -> dict[str, NaturalMotion]:
    """:func:`natural_motion` of each arm of ``traj``: ``{"left": ..., "right": ...}``."""
    xdots = end_point_velocities(system, traj)
    return {side: natural_motion(traj.t, getattr(traj, f"x_{side}"), xdot)
            for side, xdot in zip(SIDES, xdots, strict=True)}


def natural_motion_metrics(measures: dict[str, NaturalMotion]) -> dict[str, float]:
    """The summary keys of both arms' measures; NaN where undefined.

    ``{measure}_{side}`` (dimensionless, :data:`MEASURES`), ``move_time_{side}_s`` and
    ``peak_speed_{side}_m_per_s``.
    """
    out: dict[str, float] = {}
    for side in SIDES:
        m = measures[side]
        for name in MEASURES:
            out[f"{name}_{side}"] = float(getattr(m, name))
        out[f"move_time_{side}_s"] = float(m.t_move)
        out[f"peak_speed_{side}_m_per_s"] = float(m.peak_speed)
    return out


def natural_motion_notes(measures: dict[str, NaturalMotion]) -> dict[str, str]:
    """``natural_motion_note_{side}``: why an arm's measures are NaN or imprecise, where so."""
    return {f"natural_motion_note_{side}": m.note or m.warning for side, m in measures.items()
            if m.note or m.warning}


__all__ = ["MEASURES", "NaturalMotion", "end_point_velocities", "min_jerk_position",
           "min_jerk_speed", "natural_motion", "natural_motion_metrics", "natural_motion_notes",
           "trajectory_natural_motion"]
