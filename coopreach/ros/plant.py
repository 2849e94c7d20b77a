r"""coopreach as simulated hardware: the plant's side of the sampled-data loop, over a link.

:func:`run_plant` is :func:`coopreach.sim.simulate_sampled` (the Python path: the same RK4
steps, encoders and energy audit) with a :class:`RemoteController` in place of the
controller: at each sample t_k = k T_s it publishes the encoders' readings (q_m, v_m) and the
effort held, and holds the effort the controller sent (zero-order hold) until t_{k+1}.

- **Lockstep** (``lockstep=True``): it waits for the command computed from the state at t_k
  (paired by its stamp, :mod:`~.names`) before integrating [t_k, t_{k+1}); the state is sent
  again every :data:`RESEND_S` until the answer comes (a subscription not yet matched), and
  :class:`~coopreach.exceptions.PeerTimeout` after ``wait_s``. The run does not depend on the
  machine's load and repeats ``coopreach run NAME --set rate_hz=R`` (no computation delay).
- **Real time** (``lockstep=False``): sample k is published at wall time t_0 + t_k; the
  effort held over [t_k, t_{k+1}) is the newest command received by then, so a command whose
  latency is below T_s acts one period after its state (as ``computation_delay = true``).
  The run reports the achieved rate, the command latency (publication of a state to receipt
  of the command computed from it: median, 99th percentile, largest) and the samples that
  started more than a period late. With no new command for :data:`REALTIME_STALE_S` after
  the first one (the controller died), it stops with
  :class:`~coopreach.exceptions.PeerTimeout` rather than hold the last effort to the end.

The link is anything with the methods of :class:`PlantLink` (:class:`coopreach.ros.node.
RosPlantLink` over ROS 2 topics; a test's in-process one without ROS).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from .._checks import Vector
from ..budget import RunBudget
from ..exceptions import BudgetExceeded, OptionError, PeerTimeout
from ..sampled.controller import Encoders, SampledController
from ..sim.sampled import check_rate, inner_steps, sampled_cost, simulate_sampled
from ..trajectory import Trajectory
from .names import check_one_position_per_joint, stamp_ns

RESEND_S = 0.2
"""Lockstep: the state is published again after this long without its command [s] (the
first samples may go out before DDS has matched the controller's subscription)."""
REALTIME_INNER_STEP = 1e-3
"""Real time: the largest default inner RK4 step [s] (the Python plant must integrate a
period within the period; 1e-3 s keeps the built-in loops' RK4 error small, see
:data:`coopreach.sim.sampled.INNER_STEP`)."""
REALTIME_STALE_S = 1.0
"""Real time: with no new command for this long [s] after the first one, the plant stops
(:class:`~coopreach.exceptions.PeerTimeout`, nothing written) rather than hold a dead
controller's last effort to the end of the run (as the controller's own ``--state-timeout``
default)."""


class PlantLink(Protocol):
    """What the plant needs of a transport (ROS 2 topics, or an in-process stand-in)."""

    latencies: dict[int, float]
    """Stamp [ns] → seconds from the state's publication to its command's receipt."""
    received: int
    """Commands accepted so far (real time: a count that stops rising is a dead controller;
    a link without it is not watched)."""
    rejected: int
    """Commands refused (wrong length, not finite)."""

    def wait_for_peer(self, wait_s: float) -> None:
        """Return once a controller listens and publishes; :class:`PeerTimeout` after wait_s."""

    def publish_state(self, stamp: int, q: Vector, v: Vector, effort: Vector) -> None:
        """Publish the state stamped ``stamp`` [ns] (and note the time, for the latency)."""

    def command(self, stamp: int, timeout: float) -> Vector | None:
        """The command computed from the state ``stamp``, waiting up to ``timeout`` [s]."""

    def latest(self) -> Vector | None:
        """The newest command received (by stamp), or ``None``."""


class RemoteController(SampledController):
    """A sampled controller whose torques come over a link from another process.

    Its own law (the loop's controller terms) serves only the energy audit
    (:meth:`continuous_torque`); :meth:`step` publishes the readings and returns the effort
    received.

    Parameters
    ----------
    loop : ClosedLoop
        The scenario's loop (the audit's continuous law).
    period : float
        T_s [s].
    link : PlantLink
        The transport.
    lockstep : bool
        Wait for each sample's command (see the module's docstring).
    wait_s : float
        Lockstep: the longest wait for one command [s].
    """

    def __init__(self, loop: Any, period: float, link: PlantLink, *, lockstep: bool,
                 wait_s: float) -> None:
        super().__init__(loop, period)
        self.link = link
        self.lockstep = bool(lockstep)
        self.wait_s = float(wait_s)

    def reset(self) -> None:
        """Forget the past, and the timing of a previous run."""
        super().reset()
        self._start: float | None = None
        self.published: list[float] = []
        self.late_samples = 0
        self.held_samples = 0
        self.stale_samples = 0
        self._fresh: tuple[int, float] | None = None  # (commands received, at t [s])

    def step(self, t: float, q_measured: Any, v_measured: Any = None) -> Vector:
        """Publish the readings at t [s]; the effort to hold on [t, t + T_s) [N·m]."""
        stamp = stamp_ns(t)
        q_m = np.asarray(q_measured, dtype=float)
        v_m = np.asarray(v_measured, dtype=float)
        if not self.lockstep:
            now = time.perf_counter()
            if self._start is None:
                self._start = now - t
            target = self._start + t
            if now < target:
                time.sleep(target - now)
            elif now - target > self.period:
                self.late_samples += 1
        self.published.append(time.perf_counter())
        self.link.publish_state(stamp, q_m, v_m, self.tau_held)
        if self.lockstep:
            tau = self._answer(stamp, q_m, v_m)
        else:
            tau = self.link.latest()
            if tau is None:
                tau = self.tau_held
                self.held_samples += 1
            else:
                self._watch(t)
        self.n_steps += 1
        self.tau_held = np.array(tau, dtype=float)
        return self.tau_held.copy()

    def _watch(self, t: float) -> None:
        """Real time: count a sample with no new command; stop after REALTIME_STALE_S."""
        count = getattr(self.link, "received", None)
        if count is None:
            return
        if self._fresh is None or count != self._fresh[0]:
            self._fresh = (count, t)
            return
        self.stale_samples += 1
        if t - self._fresh[1] > REALTIME_STALE_S:
            raise PeerTimeout(
                f"real time: no new command since t = {self._fresh[1]:.6g} s (for "
                f"{REALTIME_STALE_S:g} s of the run, at t = {t:.6g} s): the controller "
                "stopped; the run is not written (restart both nodes)")

    def _answer(self, stamp: int, q_m: Vector, v_m: Vector) -> Vector:
        waited = 0.0
        while True:
            got = self.link.command(stamp, min(RESEND_S, self.wait_s - waited))
            if got is not None:
                return got
            waited += RESEND_S
            if waited >= self.wait_s:
                raise PeerTimeout(
                    f"lockstep: no command for the state at t = {stamp * 1e-9:.6g} s within "
                    f"{self.wait_s:g} s; is `coopreach ros controller` running with the same "
                    "scenario, rate_hz and --controller? (or raise --wait)")
            self.link.publish_state(stamp, q_m, v_m, self.tau_held)

    def describe(self) -> dict[str, Any]:
        """Run metadata: rate, and ``ros_mode`` (lockstep or real time)."""
        return dict(rate_hz=1.0 / self.period, computation_delay=False,
                    velocity="remote controller",
                    ros_mode="lockstep" if self.lockstep else "real time")

    def clipping(self) -> dict[str, Any]:
        """Nothing: a remote controller clips its own commands."""
        return {}

    def timing(self) -> dict[str, Any]:
        """The run's timing: achieved rate [Hz], latency [s] median/p99/max, late samples."""
        out: dict[str, Any] = dict(ros_samples=len(self.published),
                                   ros_commands_received=len(self.link.latencies),
                                   ros_commands_rejected=int(self.link.rejected))
        if len(self.published) > 1:
            span = self.published[-1] - self.published[0]
            out["ros_achieved_rate_hz"] = (len(self.published) - 1) / span if span > 0 else 0.0
        lat = np.array(list(self.link.latencies.values()))
        if lat.size:
            out.update(ros_latency_median_s=float(np.median(lat)),
                       ros_latency_p99_s=float(np.percentile(lat, 99)),
                       ros_latency_max_s=float(lat.max()))
        if not self.lockstep:
            out.update(ros_late_samples=self.late_samples,
                       ros_samples_without_command=self.held_samples,
                       ros_samples_without_new_command=self.stale_samples)
        return out


def run_plant(scenario: Any, coupling: str, t_final: float, link: PlantLink, *,
              lockstep: bool, dt_out: float = 0.01, dt: float | None = None,
              wait_s: float = 20.0, enforce_theorem: bool = True,
              info: dict[str, Any] | None = None,
              progress: Callable[[float], Any] | None = None) -> Trajectory:
    """Run ``scenario`` as simulated hardware driven by a remote controller over ``link``.

    Parameters
    ----------
    scenario : Scenario
        With ``rate_hz`` > 0 (the controller's rate).
    coupling : str
        The coupling label (the audit's continuous law).
    t_final, dt_out : float
        Duration and output period [s] (T_s must divide both).
    link : PlantLink
        The transport.
    lockstep : bool
        One period per command received (see the module's docstring), else real time.
    dt : float, optional
        Inner RK4 step [s], dividing T_s; default: as ``coopreach run`` in lockstep, the
        largest T_s/m <= :data:`REALTIME_INNER_STEP` in real time.
    wait_s : float
        Longest wait for the controller to appear, and in lockstep for one command [s].
    enforce_theorem : bool
        As for :meth:`Scenario.closed_loop`.
    info : dict, optional
        Extra metadata (the ``--set`` values).
    progress : callable, optional
        Called with each output time [s].

    Returns
    -------
    Trajectory
        As :func:`~coopreach.sim.simulate_sampled`'s, with the timing of
        :meth:`RemoteController.timing` in ``info``.

    Raises
    ------
    OptionError
        ``rate_hz`` = 0, a camera (its frames need the true end points, which a JointState
        does not carry), arms with nq ≠ nv.
    PeerTimeout
        No controller within ``wait_s``.
    """
    if not scenario.rate_hz > 0:
        raise OptionError(f"the ROS plant runs a sampled-data loop; scenario "
                          f"{scenario.name!r} has rate_hz = {scenario.rate_hz:g}; pass "
                          "--set rate_hz=R (e.g. rate_hz=100)")
    if scenario.camera != "none":
        raise OptionError(f"camera = {scenario.camera!r}: the camera's frames need the true "
                          "end points, which /joint_states does not carry; use camera=none")
    check_one_position_per_joint(scenario.system)
    loop = scenario.closed_loop(coupling, enforce_theorem)
    period = 1.0 / scenario.rate_hz
    if dt is None and not lockstep:
        dt = period / int(np.ceil(period / REALTIME_INNER_STEP * (1 - 1e-9)))
    # Refused before the wait for a peer (no work, no controller kept waiting): a grid the
    # run cannot take, or more evaluations than the budget (as simulate_sampled would).
    n_samples = check_rate(period, dt_out, t_final)[1]
    cost = sampled_cost(period, t_final, n_samples, inner_steps(period, dt))
    limit = RunBudget.create().max_evaluations
    if cost.need > limit:
        raise BudgetExceeded(cost.refusal(limit))
    controller = RemoteController(loop, period, link, lockstep=lockstep, wait_s=wait_s)
    encoders = Encoders(scenario.encoder_resolution_rad, scenario.encoder_noise_rad,
                        scenario.encoder_seed)
    meta = scenario.run_info(coupling)
    meta.update(info or {})
    link.wait_for_peer(wait_s)
    traj = simulate_sampled(loop, scenario.q0(), np.zeros(scenario.system.nv), t_final,
                            controller=controller, encoders=encoders, dt_out=dt_out, dt=dt,
                            info=meta, sign_map=scenario.checked_sign_map, backend="python",
                            progress=progress)
    traj.info.update(controller.timing())
    return traj
