"""Budgets and integration settings, checked before any work starts.

A run samples its trajectory every ``dt_out`` seconds for ``t_final`` seconds; its arrays
take :func:`bytes_per_sample` bytes a sample. :func:`check_run_size` refuses a run whose
sample count or memory is above a budget that no sane run meets, with
:class:`~coopreach.exceptions.BudgetExceeded` naming the numbers, the limit and how to raise
it. Each limit is, in order of precedence, the keyword argument, the environment variable
(:data:`ENV_MAX_SAMPLES`, :data:`ENV_MAX_BYTES`, :data:`ENV_MAX_FRAMES`), or the default.

The validators :func:`check_duration`, :func:`check_tolerances` and :func:`check_steps`
refuse settings that today make an integrator spin forever or produce a one-sample run
(``rtol = nan``, ``rtol = atol = 0``, ``t_final = 1e-300``), with
:class:`~coopreach.exceptions.OptionError`.

While a run goes, :class:`RunBudget` bounds its right-hand-side evaluations and wall time
(:data:`DEFAULT_MAX_EVALUATIONS`, :data:`DEFAULT_MAX_WALL_S`), after every step, accepted or
rejected; a fixed-step run's evaluations are counted before it starts
(:func:`check_fixed_evaluations`). :class:`StiffnessWatch` stops an adaptive run within
seconds when its steps have shrunk so far that it would need many times its evaluation
budget (a stiff loop: ``K_d = 1e9``), rather than after the whole budget. The long compiled
runs poll the signals (SIGTERM, SIGINT) every :data:`POLL_S` of wall time.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

from .exceptions import BudgetExceeded, OptionError

DEFAULT_MAX_SAMPLES = 10_000_000
"""Output samples of one run: 28 hours at the default 10 ms, far above any deck run (60 s)."""
DEFAULT_MAX_BYTES = 2 * 1024**3
"""Memory of one run's trajectory arrays [bytes] (2 GiB)."""
DEFAULT_MAX_FRAMES = 18_000
"""Frames of one viewer replay or HTML animation: 10 minutes at 30 frames per second. The
HTML export records ~2.5 kB and ~0.6 ms a frame for the planar pairs, so the cap bounds a
page to ~45 MB and ~11 s of work; the longest deck run (60 s) needs 1,800 frames."""
DEFAULT_MAX_EVALUATIONS = 100_000_000
"""Right-hand-side evaluations of one run: 400× the 240 000 of seed 000's 60 s at RK4 1 ms,
8000× its default adaptive run; fixed-step runs are checked before they start, adaptive
runs as they go (a stiff loop, K_d = 1e9, asks for ~1e10)."""
DEFAULT_MAX_WALL_S = 600
"""Wall time of one run on the Python-stepped paths [s] (the longest shipped run takes under
10 s)."""
POLL_S = 0.05
"""How often the compiled runs (adaptive and sampled) look for a signal [s of wall time]: a
SIGTERM or Ctrl-C stops them within ~50 ms (the poll takes the GIL, ~1 µs: 20 a second cost
nothing)."""
STIFF_CHECKS = 100
"""The stiffness watch measures the run's rate of progress (simulated seconds per
evaluation) over windows of 1/STIFF_CHECKS of the evaluation budget (1e6 evaluations, ~2 s
on the engine, of the default 1e8) or :data:`STIFF_WINDOW_S`, whichever ends first."""
STIFF_WINDOW_S = 1.0
"""Longest window of the stiffness watch [s of wall time] (the Python paths are ~50× slower
per evaluation than the engine: a window of 1e6 evaluations there would last a minute)."""
STIFF_MIN_EVALUATIONS = 20_000
"""Fewest evaluations in a window of the stiffness watch: a run must have used two windows
(40 000 evaluations: ~0.05 s on the engine, ~2 s on the Python paths) before the watch can
stop it, so that a small budget (a test's 20 000) meets its own limit, and a diverging run
its blow-up, rather than the watch."""
STIFF_FACTOR = 10.0
"""A window whose rate projects more than STIFF_FACTOR times the evaluation budget for the
whole run counts against it: a run that only crosses its budget (a long run, a transient)
is left to the budget itself; a stiff loop at ``K_d = 1e9`` projects ~1e11 (1000×)."""
STIFF_STRIKES = 2
"""Windows in a row that must project over :data:`STIFF_FACTOR` × the budget before the run
stops (one slow window, e.g. a fast transient at the start, does not stop it)."""
FIXED_STAGES = {"rk4": 4, "euler": 1}
"""Right-hand-side evaluations per step of the fixed-step methods."""
ENV_MAX_EVALUATIONS = "COOPREACH_MAX_EVALUATIONS"
ENV_MAX_WALL_S = "COOPREACH_MAX_WALL_S"
ENV_MAX_SAMPLES = "COOPREACH_MAX_SAMPLES"
ENV_MAX_BYTES = "COOPREACH_MAX_BYTES"
ENV_MAX_FRAMES = "COOPREACH_MAX_FRAMES"
TASK_DIM_BOUND = 3
"""Coordinates of an end point (3 spatial, 2 planar): the sizes below assume the larger."""


def resolve_limit(value: int | float | None, env: str, default: int, what: str) -> int:
    """Return the limit to use: ``value``, else the variable ``env``, else ``default``.

    The limit is a whole number >= 1; the variable's text may be ``1e7`` or ``10_000_000``.

    Raises
    ------
    OptionError
        If the value (or the variable's text) is not a whole number >= 1.
    """
    source = "argument"
    if value is None:
        text = os.environ.get(env)
        if text is None or not text.strip():
            return default
        source = f"environment variable {env}"
        try:
            value = float(text.replace("_", ""))
        except ValueError:
            raise OptionError(f"{source} = {text!r} is not a number; expected a whole number "
                              f">= 1 of {what} (default {default:,})") from None
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"the {what} limit must be a number; received {value!r}") from None
    if not (math.isfinite(number) and number >= 1 and number == int(number)):
        raise OptionError(f"{source}: the {what} limit must be a whole number >= 1; received "
                          f"{value!r} (default {default:,})")
    return int(number)


def output_sample_count(t_final: float, dt_out: float) -> float:
    """Number of output samples 0, dt_out, ..., and t_final itself (as ``simulate`` takes).

    Returned as a float so that absurd requests (``t_final / dt_out`` beyond 2⁶³, or inf)
    are counted, not overflowed.
    """
    ratio = t_final / dt_out
    if not math.isfinite(ratio) or ratio > 2.0**53:
        return ratio + 1.0
    n = math.floor(ratio + 1e-9) + 1
    return float(n + 1 if (n - 1) * dt_out < t_final - 1e-12 else n)


def bytes_per_sample(nq: int, nv: int) -> int:
    """Bytes a run allocates per output sample [bytes].

    Float64 arrays: the integrator's working copies of q, v and the dissipation integral,
    then the trajectory's t, q (stacked and per arm), v, τ, two end points of at most
    :data:`TASK_DIM_BOUND` coordinates, four storage series and the dissipation.
    """
    working = nq + nv + 1
    trajectory = 1 + 2 * nq + nv + nv + 2 * TASK_DIM_BOUND + 4 + 1
    return 8 * (working + trajectory)


@dataclass(frozen=True)
class RunSize:
    """What a run will hold: its output samples and the bytes of its arrays."""

    samples: int
    bytes: int


def check_run_size(t_final: float, dt_out: float, nq: int, nv: int, *,
                   max_samples: int | None = None, max_bytes: int | None = None) -> RunSize:
    """Return the size of a run of ``t_final`` s sampled every ``dt_out`` s, or refuse it.

    Parameters
    ----------
    t_final, dt_out : float
        Duration and output period [s], finite and > 0 (see :func:`check_duration`).
    nq, nv : int
        Stacked configuration and velocity sizes of the two arms.
    max_samples, max_bytes : int, optional
        Budgets; ``None`` reads :data:`ENV_MAX_SAMPLES` / :data:`ENV_MAX_BYTES`, else uses
        :data:`DEFAULT_MAX_SAMPLES` / :data:`DEFAULT_MAX_BYTES`.

    Raises
    ------
    BudgetExceeded
        If the run needs more samples or bytes than its budget.
    OptionError
        If a duration or limit is not valid.
    """
    t_final, dt_out = check_duration(t_final, dt_out, allow_short=True)
    limit_n = resolve_limit(max_samples, ENV_MAX_SAMPLES, DEFAULT_MAX_SAMPLES, "output samples")
    limit_b = resolve_limit(max_bytes, ENV_MAX_BYTES, DEFAULT_MAX_BYTES, "bytes")
    n = output_sample_count(t_final, dt_out)
    per = bytes_per_sample(int(nq), int(nv))
    need = n * per
    what = f"a run of {t_final:g} s sampled every {dt_out:g} s"
    if n > limit_n:
        shown = f"{n:,.0f}" if n < 1e15 else f"{n:.3g}"  # not 300 digits for 1e300 s
        count = f"{shown} output samples ({_size(need)})" if math.isfinite(need) else \
            "more output samples than a float can count (t_final / dt_out overflows)"
        raise BudgetExceeded(
            f"{what} needs {count}, above the budget of "
            f"{limit_n:,} samples; shorten t_final, raise dt_out, or raise the budget with "
            f"max_samples= or the environment variable {ENV_MAX_SAMPLES}")
    if need > limit_b:
        raise BudgetExceeded(
            f"{what} needs {_size(need)} for its {n:,.0f} samples ({per} bytes each for nq = "
            f"{nq}, nv = {nv}), above the budget of {_size(limit_b)}; shorten t_final, raise "
            f"dt_out, or raise the budget with max_bytes= or the environment variable "
            f"{ENV_MAX_BYTES} (in bytes)")
    return RunSize(int(n), int(need))


def check_frame_count(duration: float, fps: float, speed: float,
                      max_frames: int | None = None) -> int:
    """Return the frames a replay of ``duration`` s at ``fps`` and ``speed`` draws, or refuse.

    Raises
    ------
    BudgetExceeded
        If the frames exceed ``max_frames`` (``None``: :data:`ENV_MAX_FRAMES`, else
        :data:`DEFAULT_MAX_FRAMES`).
    """
    limit = resolve_limit(max_frames, ENV_MAX_FRAMES, DEFAULT_MAX_FRAMES, "viewer frames")
    frames = duration / speed * fps  # as Motion.frames counts them
    count = math.floor(frames + 1e-9) + 1 if math.isfinite(frames) and frames < 2.0**53 \
        else frames + 1.0
    if count > limit:
        raise BudgetExceeded(
            f"replaying {duration:g} s of trajectory at speed {speed:g} and {fps:g} frames/s "
            f"takes {count:,.0f} frames, above the budget of {limit:,}; raise the speed "
            f"(--speed), lower fps, or raise the budget with max_frames= (--max-frames) or the "
            f"environment variable {ENV_MAX_FRAMES}")
    return int(count)


def _size(n_bytes: float) -> str:
    for unit, scale in (("TiB", 1024**4), ("GiB", 1024**3), ("MiB", 1024**2), ("kiB", 1024)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:,.3g} {unit}"
    return f"{n_bytes:,.0f} bytes"


def _positive(value: object, name: str, fix: str) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise OptionError(f"{name} must be a number; received {value!r}; {fix}") from None
    if not (math.isfinite(x) and x > 0):
        raise OptionError(f"{name} must be finite and > 0; received {value!r}; {fix}")
    return x


def check_duration(t_final: float, dt_out: float, allow_short: bool = False
                   ) -> tuple[float, float]:
    """Return ``(t_final, dt_out)`` [s] as floats, or refuse them.

    Both must be finite and > 0, and the run must last at least one output period
    (``t_final >= dt_out``), so that its trajectory has a sample after t = 0; a shorter
    run (e.g. ``t_final = 1e-300``) would "succeed" with the initial state alone.
    ``allow_short=True`` skips that last rule.

    Raises
    ------
    OptionError
        With the values received and what to pass instead.
    """
    t_final = _positive(t_final, "t_final [s]", "pass a duration such as 1.0")
    dt_out = _positive(dt_out, "dt_out [s]", "pass an output period such as 0.01")
    if not allow_short and t_final < dt_out:
        raise OptionError(
            f"t_final = {t_final:g} s is shorter than one output sample (dt_out = {dt_out:g} s), "
            "so the run would hold the initial state only; pass t_final >= dt_out or a "
            "smaller dt_out")
    return t_final, dt_out


def check_tolerances(rtol: float, atol: float) -> tuple[float, float]:
    """Return the adaptive integrator's ``(rtol, atol)``, both finite and > 0, or refuse.

    ``rtol = nan`` or ``rtol = atol = 0`` make the step-size control reject every step, so
    the integrator never leaves t = 0.

    Raises
    ------
    OptionError
        With the value received.
    """
    fix = "the defaults are rtol = 1e-10, atol = 1e-12"
    return _positive(rtol, "rtol", fix), _positive(atol, "atol", fix)


def check_steps(dt: float, dt_out: float) -> tuple[float, float]:
    """Return the fixed step ``dt`` and the output period ``dt_out`` [s], or refuse them.

    Both must be finite and > 0, and ``dt_out >= dt`` (an output sample every step at most).

    Raises
    ------
    OptionError
        With the values received.
    """
    dt = _positive(dt, "dt [s]", "pass a step such as 1e-3")
    dt_out = _positive(dt_out, "dt_out [s]", "pass an output period such as 0.01")
    if dt_out < dt:
        raise OptionError(f"dt_out = {dt_out:g} s is shorter than the step dt = {dt:g} s; "
                          "pass dt_out >= dt (a sample every step at most)")
    return dt, dt_out


@dataclass
class RunBudget:
    """The evaluation and wall-time budget of one run, checked as it goes.

    Attributes
    ----------
    max_evaluations : int
        Right-hand-side evaluations allowed.
    max_wall_s : float
        Wall time allowed [s].
    start : float
        ``time.monotonic()`` when the run started [s].
    """

    max_evaluations: int
    max_wall_s: float
    start: float = 0.0

    @classmethod
    def create(cls, max_evaluations: int | None = None, max_wall_s: float | None = None
               ) -> RunBudget:
        """Limits from the arguments, else the environment, else the defaults."""
        wall: object = max_wall_s
        if wall is None:
            wall = os.environ.get(ENV_MAX_WALL_S) or DEFAULT_MAX_WALL_S
        return cls(resolve_limit(max_evaluations, ENV_MAX_EVALUATIONS, DEFAULT_MAX_EVALUATIONS,
                                 "right-hand-side evaluations"),
                   _positive(wall, "max_wall_s [s]", f"or set ${ENV_MAX_WALL_S}"),
                   time.monotonic())

    def check(self, evaluations: int, t: float) -> str | None:
        """Why the run must stop now (a message), or ``None``."""
        if evaluations > self.max_evaluations:
            return (f"the run used {evaluations} right-hand-side evaluations by t = {t:.6g} s, "
                    f"over its budget of {self.max_evaluations}; the system is stiff or "
                    f"diverging (check the gains), or raise max_evaluations= (or "
                    f"${ENV_MAX_EVALUATIONS})")
        wall = time.monotonic() - self.start
        if wall > self.max_wall_s:
            return (f"the run took {wall:.1f} s of wall time by t = {t:.6g} s, over its budget "
                    f"of {self.max_wall_s:g} s; raise max_wall_s= (or ${ENV_MAX_WALL_S})")
        return None


def check_fixed_evaluations(what: str, steps: float, stages: int,
                            max_evaluations: int) -> float:
    """Return the evaluations of a fixed-step run (``steps`` × ``stages``), or refuse it.

    Parameters
    ----------
    what : str
        The run, for the message (e.g. ``"rk4 at dt = 1e-06 s over 100 s"``).
    steps : float
        Its steps (a float: absurd requests are counted, not overflowed).
    stages : int
        Evaluations a step (:data:`FIXED_STAGES`).
    max_evaluations : int
        The budget (:attr:`RunBudget.max_evaluations`).

    Raises
    ------
    BudgetExceeded
        If the run needs more evaluations than its budget.
    """
    need = float(steps) * stages
    if need > max_evaluations:
        raise BudgetExceeded(fixed_evaluations_message(what, need, max_evaluations))
    return need


def fixed_evaluations_message(what: str, need: float, max_evaluations: int) -> str:
    """The message refusing a fixed-step run of ``need`` evaluations over ``max_evaluations``."""
    shown = f"{need:,.0f}" if need < 1e15 else f"{need:.3g}" if math.isfinite(need) \
        else "more than a float counts of"
    return (f"{what} needs {shown} right-hand-side evaluations, over the budget of "
            f"{max_evaluations:,}; shorten the run, lengthen the step, or raise "
            f"max_evaluations= (or ${ENV_MAX_EVALUATIONS})")


class StiffnessWatch:
    """Stops an adaptive run early when its rate of progress cannot meet its budget.

    Fed after every accepted step, it measures the simulated time per evaluation over
    windows (:data:`STIFF_CHECKS`, :data:`STIFF_WINDOW_S`, :data:`STIFF_MIN_EVALUATIONS`)
    and projects the evaluations the
    whole run would need; :data:`STIFF_STRIKES` windows in a row over :data:`STIFF_FACTOR`
    times the budget stop the run. The compiled engine (coopreach/_native/stepper.cpp)
    does the same with the same constants.

    Parameters
    ----------
    budget : RunBudget
        The run's budget.
    t_final : float
        The run's end [s].
    method : str
        The integrator, for the message.
    """

    def __init__(self, budget: RunBudget, t_final: float, method: str) -> None:
        self.budget, self.t_final, self.method = budget, float(t_final), method
        self._evaluations, self._steps, self._t = 0, 0, 0.0
        self._wall = time.monotonic()
        self._strikes = 0

    def check(self, evaluations: int, steps: int, t: float) -> str | None:
        """The message that stops the run (after ``evaluations``, ``steps``, at t), or None."""
        used = evaluations - self._evaluations
        now = time.monotonic()
        if used < STIFF_MIN_EVALUATIONS or (used < self.budget.max_evaluations // STIFF_CHECKS
                                            and now - self._wall < STIFF_WINDOW_S):
            return None
        span = t - self._t
        projected = evaluations + ((self.t_final - t) * max(1, used) / span if span > 0
                                   else math.inf)
        h_mean = span / (steps - self._steps) if steps > self._steps else 0.0
        self._evaluations, self._steps, self._t, self._wall = evaluations, steps, t, now
        over = projected > STIFF_FACTOR * self.budget.max_evaluations
        self._strikes = self._strikes + 1 if over else 0
        if self._strikes < STIFF_STRIKES:
            return None
        return stiff_message(self.method, t, h_mean, projected, self.budget.max_evaluations,
                             self.t_final)


def stiff_message(method: str, t: float, h_mean: float, projected: float,
                  max_evaluations: int, t_final: float) -> str:
    """The one line of a run stopped by the stiffness watch (both paths say the same)."""
    need = f"~{projected:.2g}" if math.isfinite(projected) else "more than any budget of"
    return (f"the system is too stiff for the explicit integrator {method}: by t = {t:.6g} s "
            f"its steps had shrunk to h ~ {h_mean:.3g} s, so the run to t_final = "
            f"{t_final:g} s would need {need} right-hand-side evaluations, over "
            f"{STIFF_FACTOR:g}x its budget of {max_evaluations:,}; lower the gains (e.g. the "
            f"damping Kd), use an implicit method (method 'Radau'), shorten t_final, or use "
            f"a fixed-step method with a small step (method 'rk4', dt <= "
            f"{max(h_mean, 1e-300):.1g} s: its cost is counted before it starts)")


__all__ = [
    "DEFAULT_MAX_BYTES",
    "DEFAULT_MAX_EVALUATIONS",
    "DEFAULT_MAX_WALL_S",
    "DEFAULT_MAX_FRAMES",
    "DEFAULT_MAX_SAMPLES",
    "ENV_MAX_BYTES",
    "ENV_MAX_EVALUATIONS",
    "ENV_MAX_FRAMES",
    "ENV_MAX_SAMPLES",
    "ENV_MAX_WALL_S",
    "FIXED_STAGES",
    "POLL_S",
    "RunBudget",
    "STIFF_CHECKS",
    "STIFF_FACTOR",
    "STIFF_MIN_EVALUATIONS",
    "STIFF_STRIKES",
    "STIFF_WINDOW_S",
    "StiffnessWatch",
    "RunSize",
    "bytes_per_sample",
    "check_duration",
    "check_fixed_evaluations",
    "check_frame_count",
    "check_run_size",
    "check_steps",
    "check_tolerances",
    "fixed_evaluations_message",
    "output_sample_count",
    "resolve_limit",
    "stiff_message",
]


BLOWUP_LIMIT = 1e4
"""``|q|`` [rad] or ``|v|`` [rad/s] above this is a blow-up: real arm joints stay below ~100 rad/s
and a stable closed loop stays within a few turns of its start. A higher limit only makes an
adaptive integrator resolve thousands of useless turns before it reports."""
