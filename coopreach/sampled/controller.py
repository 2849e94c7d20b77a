r"""A digital controller at a fixed rate (SPEC §6.2): encoders, velocity estimate, held torque.

:class:`SampledController` is the object a robot's control thread calls once a period T_s:
``tau = controller.step(t, q_measured, v_measured)``. It evaluates the controller terms of a
:class:`~coopreach.ClosedLoop` (every term with ``plant = False``) at the measured state and
returns the torque to hold until the next call (zero-order hold); with a computation delay
it returns the torque computed one sample earlier (zero at the first sample: nothing was
computed yet). Velocity is either the measured one or estimated from encoder readings by a
backward difference through a first-order low-pass filter at f_c (exact discretisation):

.. math::

    d_k = (q_k - q_{k-1}) / T_s, \qquad
    \hat v_k = \alpha \hat v_{k-1} + (1 - \alpha) d_k, \qquad \alpha = e^{-2\pi f_c T_s}

with q_{−1} = q_0 and v̂_{−1} = 0 (the arms start at rest). With ``effort_limit`` the command
is clipped to [−τ_max, τ_max] joint by joint before it is held, as drives do (SPEC §6.2 (a)).
:class:`Encoders` models the sensors of a simulation: q_m = δ round((q + n)/δ), n ~ N(0, σ²)
seeded.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._checks import Vector, check_positive_float
from ..budget import BLOWUP_LIMIT
from ..closed_loop import ClosedLoop
from ..exceptions import GainError, OptionError

MIN_RESOLUTION = 1e-11
"""Smallest encoder step δ > 0 [rad]: q / δ stays below 2^53 (numpy.round then rounds it
exactly) for every ``|q|`` below the blow-up limit (1e4 rad: 1e4 / 1e-11 = 1e15 < 9.007e15);
a 32-bit absolute encoder's step is 2π / 2^32 = 1.5e-9 rad. A smaller δ (1e-308) made
q / δ overflow to inf, a divergence the encoder caused."""


class Encoders:
    """Joint encoders with resolution δ [rad] and seeded Gaussian noise σ [rad].

    Parameters
    ----------
    resolution : float
        δ >= 0 [rad]; 0 reads q exactly (no quantisation).
    noise : float
        σ >= 0 [rad] of the noise added before quantisation (0: none).
    seed : int
        Seed of the noise (``numpy.random.default_rng(seed)``).

    Notes
    -----
    The velocity a drive reports (``read`` returns it as ``v_m``) is taken exact: a sampled
    controller with ``velocity_filter_hz`` set ignores it and differentiates q_m.
    """

    def __init__(self, resolution: float = 0.0, noise: float = 0.0, seed: int = 0) -> None:
        for name, value in (("encoder resolution δ [rad]", resolution),
                            ("encoder noise σ [rad]", noise)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
                raise OptionError(f"{name} must be a finite number >= 0; received {value!r}; "
                                  "use 0 for an exact reading")
        if 0 < resolution < MIN_RESOLUTION:
            raise OptionError(
                f"encoder resolution δ = {resolution!r} rad is below the smallest step "
                f"{MIN_RESOLUTION:g} rad that quantises q exactly (q / δ must stay below 2^53 "
                f"for |q| up to {BLOWUP_LIMIT:g} rad); use 0 for an exact reading, or a real "
                "encoder's step (a 32-bit encoder: 1.5e-9 rad)")
        self.resolution = float(resolution)
        self.noise = float(noise)
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        """Restart the noise stream from the seed."""
        self._rng = np.random.default_rng(self.seed)

    def draws(self, n: int, nq: int) -> Vector | None:
        """The noise of the next ``n`` readings, σ n_k, shape (n, nq) [rad], or ``None``.

        The same numbers, in the same order, as ``n`` calls of :meth:`read` draw (one
        ``standard_normal`` stream, read row after row): the compiled sampled run adds them
        in C++. The stream advances as those calls would advance it.
        """
        if self.noise <= 0:
            return None
        return self.noise * self._rng.standard_normal((n, nq))

    def read(self, q: Vector, v: Vector) -> tuple[Vector, Vector]:
        """(q_m, v_m): quantised noisy positions [rad] and the exact velocity [rad/s]."""
        q_m = np.array(q, dtype=float)
        if self.noise > 0:
            q_m = q_m + self.noise * self._rng.standard_normal(q_m.shape)
        if self.resolution > 0:
            q_m = self.resolution * np.round(q_m / self.resolution)
        return q_m, np.array(v, dtype=float)


class SampledController:
    """The controller terms of a loop, run at a fixed rate with a zero-order hold.

    Parameters
    ----------
    loop : ClosedLoop
        Its terms with ``plant = False`` are the controller (plant terms such as joint
        friction are the plant's and act continuously).
    period : float
        T_s > 0 [s], the sampling period (1 / rate).
    computation_delay : bool
        Apply each torque one sample late (the torque computed at t_k acts on
        [t_{k+1}, t_{k+2})).
    velocity_filter_hz : float, optional
        f_c > 0 [Hz]: estimate v by a filtered backward difference of q_measured. ``None``:
        use ``v_measured``.
    effort_limit : array_like, shape (nv,), optional
        τ_max > 0 per joint [N·m] (stacked, left then right; e.g. the arms'
        :attr:`~coopreach.system.arm.Arm.effort_limit`): the command is clipped to [−τ_max, τ_max]
        before it is held. ``None``: no clipping.
    visual : VisualFeedback, optional
        The camera pipeline its image terms read (:mod:`coopreach.camera.feedback`); its
        frame period must be a whole number of T_s. ``None``: ideal cameras (image terms
        project the encoders' end points).

    Attributes
    ----------
    clipped : ndarray of int, shape (nv,)
        Calls of :meth:`step` that clipped each joint.
    clipped_samples : int
        Calls that clipped at least one joint.

    Raises
    ------
    OptionError
        A period or cut-off <= 0, effort limits of the wrong shape or not > 0, or a loop
        whose controller reads a delayed channel (its past is the continuous run's, which a
        sampled controller does not keep).
    """

    def __init__(self, loop: Any, period: float, *, computation_delay: bool = False,
                 velocity_filter_hz: float | None = None, effort_limit: Any = None,
                 visual: Any = None) -> None:
        self.period = check_positive_float(period, "sampling period T_s [s]")
        self.computation_delay = bool(computation_delay)
        if velocity_filter_hz is not None:
            velocity_filter_hz = check_positive_float(velocity_filter_hz,
                                                      "velocity_filter_hz [Hz]")
        self.velocity_filter_hz = velocity_filter_hz
        self.system = loop.system
        self.effort_limit = _effort(effort_limit, self.system.nv)
        self.visual = visual
        self.frames_every = visual.frames_per(self.period) if visual is not None else 0
        self.terms = tuple(t for t in loop.terms if not t.plant)
        delayed = [t.describe() for t in self.terms if t.delays()]
        if delayed:
            raise OptionError(f"a sampled controller cannot run delayed terms {delayed} (they "
                              "read the continuous run's past); use an undelayed coupling "
                              "or rate_hz = 0 (continuous control)")
        self.law = ClosedLoop(self.system, self.terms, enforce_theorem=False)
        self.alpha = (0.0 if velocity_filter_hz is None
                      else float(np.exp(-2 * np.pi * velocity_filter_hz * self.period)))
        self.reset()

    def reset(self) -> None:
        """Forget the past: no torque computed, no previous reading, filter at rest."""
        nv = self.system.nv
        self.tau_held = np.zeros(nv)
        self._pending = np.zeros(nv)
        self._q_prev: Vector | None = None
        self.v_estimate = np.zeros(nv)
        self.n_steps = 0
        self.clipped = np.zeros(nv, dtype=int)
        self.clipped_samples = 0
        if getattr(self, "visual", None) is not None:
            self.visual.reset()

    def restore(self, *, held: Vector, pending: Vector, v_estimate: Vector, n_steps: int,
                q_prev: Vector | None, clipped: Vector, clipped_samples: int) -> None:
        """Take the state that :meth:`step` calls would have left (a compiled run's).

        Parameters
        ----------
        held, pending : ndarray, shape (nv,)
            The torque held now and the one computed for the next period [N·m].
        v_estimate : ndarray, shape (nv,)
            The filtered velocity estimate [rad/s].
        n_steps : int
            Calls of :meth:`step`.
        q_prev : ndarray, shape (nq,), or None
            The last encoder reading [rad] (``None``: no reading yet).
        clipped : ndarray of int, shape (nv,)
            Calls that clipped each joint.
        clipped_samples : int
            Calls that clipped at least one joint.
        """
        self.tau_held, self._pending = held, pending
        self.v_estimate, self.n_steps = v_estimate, int(n_steps)
        self._q_prev = q_prev
        self.clipped = np.asarray(clipped, dtype=int)
        self.clipped_samples = int(clipped_samples)

    def velocity(self, q_measured: Vector, v_measured: Vector | None) -> Vector:
        """The velocity the law reads [rad/s] (and the filter's update when it estimates)."""
        if self.velocity_filter_hz is None:
            if v_measured is None:
                raise OptionError("this sampled controller reads the measured velocity; pass "
                                  "v_measured, or build it with velocity_filter_hz")
            return np.asarray(v_measured, dtype=float)
        q_prev = q_measured if self._q_prev is None else self._q_prev
        d = (q_measured - q_prev) / self.period
        self.v_estimate = self.alpha * self.v_estimate + (1.0 - self.alpha) * d
        return self.v_estimate

    def step(self, t: float, q_measured: Any, v_measured: Any = None) -> Vector:
        """The torque to hold on [t, t + T_s) (nv,) [N·m].

        Parameters
        ----------
        t : float
            Sample time [s].
        q_measured : array_like, shape (nq,)
            Encoder readings [rad] (stacked, left then right).
        v_measured : array_like, shape (nv,), optional
            Measured velocity [rad/s]; unused with ``velocity_filter_hz``.
        """
        q_m = np.array(q_measured, dtype=float)
        v_m = self.velocity(q_m, v_measured)
        self._q_prev = q_m
        features = None
        if self.visual is not None:
            self.visual.note_reading(float(t), q_m)
            features = self.visual.features(float(t), self.system, q_m)
        tau = self.law.torques(float(t), q_m, v_m, features)
        if self.effort_limit is not None:
            over = np.abs(tau) > self.effort_limit
            if over.any():
                self.clipped += over
                self.clipped_samples += 1
                tau = np.clip(tau, -self.effort_limit, self.effort_limit)
        self.n_steps += 1
        if self.computation_delay:
            self.tau_held, self._pending = self._pending, tau
        else:
            self.tau_held = tau
        return self.tau_held.copy()

    def continuous_torque(self, t: float, q: Vector, v: Vector) -> Vector:
        """The continuous law's torque at the true state (nv,) [N·m] (for the energy audit)."""
        return self.law.torques(t, q, v)

    def describe(self) -> dict[str, Any]:
        """Run metadata: rate, delay, velocity source, effort limits [N·m] (or ``None``)."""
        return dict(rate_hz=1.0 / self.period, computation_delay=self.computation_delay,
                    velocity=("measured" if self.velocity_filter_hz is None else
                              f"filtered difference at {self.velocity_filter_hz:g} Hz"),
                    effort_limit_Nm=(None if self.effort_limit is None
                                     else self.effort_limit.tolist()),
                    **(self.visual.describe() if self.visual is not None else {}))

    def clipping(self) -> dict[str, Any]:
        """What clipping did: ``clipped_samples``, ``clipped_fraction``, ``clipped_joints``.

        ``clipped_samples`` counts the calls that clipped at least one joint,
        ``clipped_fraction`` is their share of the calls [-], and ``clipped_joints`` maps each
        joint that was clipped at least once (the model's joint name) to the share of the
        calls that clipped it. Empty without effort limits.
        """
        if self.effort_limit is None:
            return {}
        calls = max(self.n_steps, 1)
        names = [*self.system.joint_names[0], *self.system.joint_names[1]]
        return dict(clipped_samples=int(self.clipped_samples),
                    clipped_fraction=self.clipped_samples / calls,
                    clipped_joints={names[j]: int(c) / calls
                                    for j, c in enumerate(self.clipped) if c})


def _effort(limit: Any, nv: int) -> Vector | None:
    """Effort limits (nv,) [N·m], each finite and > 0, or ``None``."""
    if limit is None:
        return None
    out = np.array(limit, dtype=float)
    if out.shape != (nv,) or not np.all(np.isfinite(out)) or np.any(out <= 0):
        raise OptionError(f"effort_limit must be {nv} finite numbers > 0 [N·m] (one per joint "
                          f"of both arms); received {np.asarray(limit).tolist()!r}")
    return out


def check_effort_covers_gravity(system: Any, effort_limit: Any,
                                postures: dict[str, Vector]) -> None:
    """Refuse effort limits below gravity's need at the given postures (SPEC §6.2 (a)).

    A clipped drive holds a posture only if τ_max,j > ``|g_j(q)|`` there: below it the target
    is no longer an equilibrium (nor the start one the arms can leave under control).

    Parameters
    ----------
    system : DualArm
        The two arms.
    effort_limit : array_like, shape (nv,)
        τ_max [N·m], stacked.
    postures : dict of str to ndarray, shape (nq,)
        Postures [rad] by what they are (``"the start posture"``, ...).

    Raises
    ------
    GainError
        The first joint whose limit is at or below ``|g_j|`` at a posture: its name, g, τ_max
        and the fix.
    """
    limit = np.asarray(effort_limit, dtype=float)
    names = [*system.joint_names[0], *system.joint_names[1]]
    for where, q in postures.items():
        g = np.abs(system.gravity(q))
        over = np.flatnonzero(g >= limit)
        if over.size:
            j = int(over[np.argmax(g[over] / limit[over])])
            raise GainError(
                f"saturation below gravity's need: joint {names[j]} needs |g| = {g[j]:.4g} "
                f"N·m at {where}, above its effort limit τ_max = {limit[j]:.4g} N·m, so a "
                "clipped drive cannot hold it; use saturate=none, a start posture or target "
                "the arm can hold, or a robot with higher limits")
