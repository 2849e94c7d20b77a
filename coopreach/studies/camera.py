r"""The camera results of issue 15: where a miscalibrated camera's reaching law is stable.

**The closed form (unit mass).** A unit task-space inertia with isotropic damping d and the
planar camera's calibrated stiffness c R(θ) (θ = ±Δφ, c = k̄ s/ŝ;
:mod:`coopreach.camera.placement`) obeys ẍ + d ẋ + c R(θ) x = 0. In the complex coordinate
z = x₁ + i x₂, R(θ) x is e^{iθ} z, so each mode solves λ² + d λ + c e^{±iθ} = 0. A root
crosses the imaginary axis at λ = iω only if −ω² + c cos θ = 0 and d ω + c sin θ = 0, i.e.
on d² cos θ = c sin² θ; for d → ∞ the roots tend to −d and −c e^{±iθ}/d, stable iff
cos θ > 0. Hence (the Hurwitz condition for complex coefficients, a_r > 0 and
a_r² b_r > b_i² for λ² + a_r λ + b_r + i b_i):

.. math::

    \text{stable} \iff \cos\theta > 0 \ \text{and}\ d^2 > c \sin\theta \tan\theta,

so ``|Δφ|`` < 90° is needed for the symmetric part, and d* = √(c sin θ tan θ) for the skew
part (:func:`closed_form_damping`). For an arm with task-space inertia m I and damping
κ d₁ I, κ* = √(c m sin θ tan θ) / d₁ (:func:`closed_form_scale`).

**The exact local bound.** The closed loop of a scenario with the camera (continuous
control) is linearised at its equilibrium q* by central differences of
:meth:`coopreach.ClosedLoop.acceleration` in q (through ``system.integrate``) and v
(:func:`linearise`); it is locally stable iff the 2nv × 2nv first-order matrix has
max Re λ < 0. :func:`damping_boundary` finds the smallest scale κ of both arms' K_d that
makes it so, κ*(Δφ) (∞ if none up to :data:`KAPPA_MAX`).

**The map.** :func:`convergence_map` simulates seed 001's pair (``planar2-shoulders``,
velocity coupling) over rotation errors × damping scales and classifies each run by its
reach error (:func:`classify`); :func:`plot_convergence_map` draws it with κ*
and the 90° line.

**Noise and latency** (a sampled controller at 1 kHz, :data:`CAMERA_RATE_HZ` frames):
:func:`noise_table` gives the final reach error over seeded runs per pixel noise σ; the noise
on the target's features s_d biases the end point by J_s⁻¹ n_d, ‖n_d‖ / :data:`PIXELS_PER_M`
for the top camera. :func:`latency_bound` bisects the latency at which the held image loses
the default gains, and sets it beside the linearised loop whose stiffness acts on a delayed
position, τ = L + T_cam/2 + T_s/2 (:func:`predicted_latency`). An image predicted from the
encoders leaves only Ĵᵀ K_s (J_s − Ĵ) acting late (:func:`predicted_stiffness`): nothing with
an exact calibration; :func:`local_latency_verdict` runs a loop started near q*, apart from
the scenario's start.

>>> from coopreach import camera_study
>>> camera_study.closed_form_damping(100.0, 60.0)  # d* for c = 100, Δφ = 60°  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import scenarios
from ..exceptions import CoopreachError, SimulationDiverged
from .delay import DECAY_RATIO, GROWTH_RATIO, VERDICTS, WINDOW_FRACTION, cell_edges

SEED001 = "planar2-shoulders"
"""Seed 001's equal pair (K_p = 100 I, K_d = diag(1.5, 0.6), velocity coupling Λ = 5)."""
SEED000 = "planar2-shared-base"
"""Seed 000's pair (K_p = 40 I, K_d = diag(4, 1), mirror spring K_c = 20 I)."""
PIXELS_PER_M = 4e-3 / (5e-6 * 1.5)
"""f/(ρ Z) of the planar top camera (4 mm lens, 5 µm pixels, 1.5 m up): 533.3 px/m."""
FD_STEP = 1e-6
"""Central-difference step of :func:`linearise` [rad, rad/s]: the loop's acceleration is
smooth (O(1e2) 1/s² per rad), so the truncation h²·a''' ~ 1e-10 and the round-off
eps·a/h ~ 1e-8 both stay far below the rates compared (~1e-2 1/s)."""
EQUILIBRIUM_TOL = 1e-9
"""Largest ``|a(q*, 0)|`` [rad/s²] at which Newton's method stops (round-off ~1e-12)."""
KAPPA_MAX = 1e3
"""Largest damping scale searched [-]: past it the bound counts as infinite."""
KAPPA_RTOL = 1e-4
"""Relative width at which the bisection of κ* stops [-]."""
STABLE_MARGIN = 1e-6
"""max Re λ below −1e-6 1/s counts as stable [1/s]: the differences err by ~1e-8 1/s
(:data:`FD_STEP`), and a marginal loop (Δφ = 90°, cos Δφ ≈ 6e-17) must not pass."""
SCAN = np.geomspace(1e-3, KAPPA_MAX, 61)
"""Scales scanned for the first stable one before the bisection [-]."""
CAMERA_RATE_HZ = 50.0
"""Frame rate of the noise and latency runs [Hz] (tests/test_camera.py's)."""
RATE_HZ = 1000.0
"""Controller rate of the noise and latency runs [Hz]."""
SAMPLED_DT = 1e-3
"""RK4 step of the sampled runs [s]: the planar arms' fastest mode is ~60 1/s at κ = 1
(h·``|λ|`` = 0.06)."""


# ---- the closed form ------------------------------------------------------------------------
def unit_mass_roots(c: float, d: float, dphi_deg: float) -> np.ndarray:
    """The four roots of ẍ + d ẋ + c R(θ) x = 0 (θ = Δφ): λ² + dλ + c e^{±iθ} = 0."""
    th = np.radians(dphi_deg)
    return np.concatenate([np.roots([1.0, d, c * np.exp(1j * sgn * th)]) for sgn in (1, -1)])


def closed_form_stable(c: float, d: float, dphi_deg: float) -> bool:
    """cos θ > 0 and d² > c sin θ tan θ (module docstring), for c > 0 and d > 0."""
    th = np.radians(dphi_deg)
    return bool(np.cos(th) > 0 and d**2 > c * np.sin(th) * np.tan(th))


def closed_form_damping(c: float, dphi_deg: float) -> float:
    """d* = √(c sin θ tan θ) of the unit mass [1/s]; ∞ for ``|Δφ|`` ≥ 90°."""
    th = np.radians(abs(dphi_deg))
    if np.cos(th) <= 1e-12:
        return float("inf")
    return float(np.sqrt(c * np.sin(th) * np.tan(th)))


def closed_form_scale(dphi_deg: float, c: float, m: float, d1: float) -> float:
    """κ* = √(c m sin θ tan θ) / d₁ of a mass m [kg] damped by κ d₁ [N·s/m] under c R(θ)."""
    return float(closed_form_damping(c / m, dphi_deg) * m / d1)


# ---- the exact local bound ------------------------------------------------------------------
def camera_scenario(name: str, dphi_deg: float = 0.0, kappa: float = 1.0, **fields: Any
                    ) -> Any:
    """Scenario ``name`` with the top camera, rotation error Δφ [deg] and K_d → κ K_d."""
    base = scenarios.get(name)
    kd = {"Kd": kappa * np.asarray(base.Kd, dtype=float)}
    if base.Kd_right is not None:
        kd["Kd_right"] = kappa * np.asarray(base.Kd_right, dtype=float)
    return dataclasses.replace(base, camera="top", camera_rotation_error_deg=float(dphi_deg),
                               **kd, **fields)


def linearise(loop: Any, q: np.ndarray, h: float = FD_STEP) -> np.ndarray:
    """The first-order matrix (2nv, 2nv) of the loop at (q, 0) by central differences.

    δq̇ = δv, δv̇ = ∂a/∂q δq + ∂a/∂v δv, with q perturbed through ``system.integrate``.
    """
    system = loop.system
    nv = system.nv
    zero = np.zeros(nv)
    A = np.zeros((2 * nv, 2 * nv))
    A[:nv, nv:] = np.eye(nv)
    for i in range(nv):
        e = np.zeros(nv)
        e[i] = h
        A[nv:, i] = (loop.acceleration(0.0, system.integrate(q, e), zero)
                     - loop.acceleration(0.0, system.integrate(q, -e), zero)) / (2 * h)
        A[nv:, nv + i] = (loop.acceleration(0.0, q, e) - loop.acceleration(0.0, q, -e)) / (2 * h)
    return A


def equilibrium(name: str, t_final: float = 20.0) -> np.ndarray:
    """q* of scenario ``name`` with the exact top camera: a run's end, refined by Newton.

    The target posture is where the run settles (for seed 000 the mirror pair of postures
    reaching x_d, not the one nearest each start); the rotation error does not move it
    (both points are seen by the same camera, and seed 000's mirror spring is zero there).

    Raises
    ------
    CoopreachError
        Newton's method does not reach :data:`EQUILIBRIUM_TOL`.
    """
    sc = camera_scenario(name)
    traj = sc.simulate(t_final=t_final)
    system = sc.system
    q = system.join(traj.q_left[-1], traj.q_right[-1], "q")
    loop = sc.closed_loop()
    nv = system.nv
    for _ in range(20):
        a = loop.acceleration(0.0, q, np.zeros(nv))
        if np.abs(a).max() < EQUILIBRIUM_TOL:
            return q
        K = linearise(loop, q)[nv:, :nv]
        q = system.integrate(q, -np.linalg.solve(K, a))
    raise CoopreachError(f"no equilibrium of {name} with the top camera near its run's end: "
                         f"|a(q, 0)| = {np.abs(a).max():.3g} rad/s² after 20 Newton steps")


def rate(name: str, q_eq: np.ndarray, dphi_deg: float, kappa: float,
         coupling: str | None = None) -> float:
    """max Re λ [1/s] of ``name``'s loop linearised at q*, rotation error Δφ, K_d → κ K_d.

    ``coupling`` is a coupling label (default: the scenario's; ``"none"``: uncoupled arms).
    """
    loop = camera_scenario(name, dphi_deg, kappa).closed_loop(coupling, enforce_theorem=False)
    return float(np.linalg.eigvals(linearise(loop, q_eq)).real.max())


def damping_boundary(name: str, q_eq: np.ndarray, dphi_deg: float,
                     coupling: str | None = None) -> float:
    """κ*(Δφ): the smallest damping scale with max Re λ < −:data:`STABLE_MARGIN`.

    0 if already stable at 1e-3; ∞ if none up to :data:`KAPPA_MAX`.

    A scan of :data:`SCAN` finds the first stable scale, bisection refines it to
    :data:`KAPPA_RTOL`.
    """
    prev = None
    for k in SCAN:
        if rate(name, q_eq, dphi_deg, float(k), coupling) < -STABLE_MARGIN:
            if prev is None:
                return 0.0
            lo, hi = prev, float(k)
            while hi - lo > KAPPA_RTOL * hi:
                mid = 0.5 * (lo + hi)
                stable = rate(name, q_eq, dphi_deg, mid, coupling) < -STABLE_MARGIN
                lo, hi = (lo, mid) if stable else (mid, hi)
            return hi
        prev = float(k)
    return float("inf")


def task_space(name: str, q_eq: np.ndarray) -> dict[str, float]:
    """The left arm's task-space inertia and damping at q* (isotropic approximations).

    Returns
    -------
    dict
        ``m`` = ½ tr M_x [kg], ``d1`` = ½ tr D_x [N·s/m] (M_x = J⁻ᵀ M J⁻¹, D_x = J⁻ᵀ K_d J⁻¹),
        their eigenvalues ``m_eig``, ``d_eig``, and ``c`` = k̄ [N/m].
    """
    sc = scenarios.get(name)
    system = sc.system
    J = system.jacobians(q_eq)[0]
    M = system.mass_matrix(q_eq)[system.v_slices[0], system.v_slices[0]]
    Ji = np.linalg.inv(J)
    Mx = Ji.T @ M @ Ji
    Dx = Ji.T @ np.asarray(sc.Kd, dtype=float) @ Ji
    Mx, Dx = 0.5 * (Mx + Mx.T), 0.5 * (Dx + Dx.T)
    return {"m": float(np.trace(Mx) / 2), "d1": float(np.trace(Dx) / 2),
            "m_eig": np.linalg.eigvalsh(Mx).tolist(), "d_eig": np.linalg.eigvalsh(Dx).tolist(),
            "c": float(np.trace(np.asarray(sc.Kp, dtype=float)) / 2)}


@dataclass(frozen=True)
class BoundTable:
    """κ*(Δφ) of one scenario, exact (linearised loop) and closed form (unit-mass model).

    Attributes
    ----------
    name : str
        The scenario.
    dphi : ndarray
        Rotation errors Δφ [deg].
    exact : ndarray
        κ*(Δφ) of the linearised loop [-] (∞: none).
    uncoupled : ndarray
        κ*(Δφ) of the same arms without their coupling (label ``"none"``) [-].
    closed_form : ndarray
        √(c m sin θ tan θ) / d₁ with the left arm's ½ tr M_x and ½ tr D_x at q* [-].
    arm : dict
        :func:`task_space`.
    q_eq : ndarray
        q* [rad].
    """

    name: str
    dphi: np.ndarray
    exact: np.ndarray
    uncoupled: np.ndarray
    closed_form: np.ndarray
    arm: dict[str, Any]
    q_eq: np.ndarray


def bound_table(name: str = SEED001, dphi: Sequence[float] = (0, 15, 30, 45, 60, 75, 85, 89,
                                                             90, 100, 120),
                q_eq: np.ndarray | None = None, with_uncoupled: bool = True) -> BoundTable:
    """κ*(Δφ) exact (coupled and not) and closed form (no simulation but the run to q*).

    ``uncoupled`` is computed only if ``with_uncoupled`` (else NaN).
    """
    q_eq = equilibrium(name) if q_eq is None else q_eq
    arm = task_space(name, q_eq)
    dphi = np.asarray(dphi, dtype=float)
    exact = np.array([damping_boundary(name, q_eq, a) for a in dphi])
    free = np.array([damping_boundary(name, q_eq, a, "none") if with_uncoupled else np.nan
                     for a in dphi])
    closed = np.array([closed_form_scale(a, arm["c"], arm["m"], arm["d1"]) for a in dphi])
    return BoundTable(name, dphi, exact, free, closed, arm, q_eq)


# ---- the map --------------------------------------------------------------------------------
MAP_RTOL = 1e-6
"""Relative tolerance of the map's runs (DOP853; atol :data:`MAP_ATOL`): the runs that do
not converge whirl for the whole horizon, 2.4 s of computing per 10 s at this tolerance
against 5.9 s at the default 1e-10, and a verdict needs no more."""
MAP_ATOL = 1e-8
"""Absolute tolerance of the map's runs [rad, rad/s]."""
CONVERGED_REACH = 0.05
"""Final reach error below which a decreasing run counts as converged [m] (initial ≈ 0.5 m),
as :data:`coopreach.studies.delay.CONVERGED_REACH`."""
FLOOR_REACH = 1e-5
"""Reach error below which its trend is not judged [m]: at :data:`MAP_RTOL` the integration
error of a decayed run is ~1e-6 m, with margin."""
DECIDABLE_RATE = 0.5
"""``|max Re λ|`` [1/s] below which a cell counts as too close to the boundary for its run
to decide (with ``|κ − κ*|`` < :data:`BOUNDARY_MARGIN` κ*): a 10 s run at 0.5 1/s has
decayed or grown by e⁵ ≈ 150, at 0.25 1/s only by 12 and through a nonlinear transient."""
BOUNDARY_MARGIN = 0.25
"""Relative distance of κ from κ*(Δφ) inside which a cell is on the boundary [-]."""


def classify(traj: Any, t_final: float) -> str:
    """The verdict of one camera run from its reach error alone.

    As :func:`coopreach.studies.delay.classify` without the synchronisation error (a camera
    run may end with an arm turned by 2π, ``‖q_L + q_R‖`` ≈ 2π at the target): over the last
    two windows of ``WINDOW_FRACTION · t_final``, the larger arm's peak reach error is
    ``growing`` above :data:`~coopreach.studies.delay.GROWTH_RATIO` × the window before,
    decreasing below :data:`~coopreach.studies.delay.DECAY_RATIO` × it or under
    :data:`FLOOR_REACH`; ``converged`` if decreasing and the final error is below
    :data:`CONVERGED_REACH`; ``diverged`` if not finite; otherwise ``undecided``.
    """
    t = np.asarray(traj.t)
    e = np.maximum(traj.reach_error("left"), traj.reach_error("right"))
    if not np.all(np.isfinite(e)):
        return "diverged"
    w = WINDOW_FRACTION * t_final
    last = float(np.max(e[t >= t_final - w]))
    before = float(np.max(e[(t >= t_final - 2 * w) & (t < t_final - w)]))
    if last < FLOOR_REACH or (last < DECAY_RATIO * before):
        return "converged" if e[-1] < CONVERGED_REACH else "undecided"
    return "growing" if last > GROWTH_RATIO * before else "undecided"


@dataclass(frozen=True, eq=False)
class ConvergenceMap:
    """Verdicts of seed 001's pair over rotation errors and damping scales.

    Attributes
    ----------
    dphi : ndarray, shape (m,)
        Rotation errors Δφ [deg].
    kappa : ndarray, shape (k,)
        Damping scales κ [-].
    verdicts : ndarray of str, shape (m, k)
        One of :data:`coopreach.studies.delay.VERDICTS`.
    final_reach : ndarray, shape (m, k)
        Final reach error, the larger arm's [m] (NaN if diverged).
    rate : ndarray, shape (m, k)
        max Re λ of the linearised loop [1/s] (> 0 unstable).
    exact : ndarray, shape (m,)
        κ*(Δφ) [-].
    t_final : float
        Length of each run [s].
    """

    dphi: np.ndarray
    kappa: np.ndarray
    verdicts: np.ndarray
    final_reach: np.ndarray
    rate: np.ndarray
    exact: np.ndarray
    t_final: float

    def away_from_boundary(self) -> np.ndarray:
        """Boolean (m, k): cells off the boundary, whose run can decide.

        κ farther than :data:`BOUNDARY_MARGIN` κ* from κ*(Δφ) (every κ where κ* is 0 or ∞)
        and ``|max Re λ|`` ≥ :data:`DECIDABLE_RATE`.
        """
        k, ks = self.kappa[None, :], self.exact[:, None]
        with np.errstate(invalid="ignore"):
            far = ~np.isfinite(ks) | (np.abs(k - ks) > BOUNDARY_MARGIN * ks)
        return far & (np.abs(self.rate) >= DECIDABLE_RATE)

    def agrees_with_exact(self) -> np.ndarray:
        """Boolean (m, k): converged above κ*, not converged (growing, undecided...) below."""
        above = self.kappa[None, :] > self.exact[:, None]
        good = self.verdicts == "converged"
        return np.where(above, good, ~good)


def convergence_map(dphi: Sequence[float], kappa: Sequence[float], t_final: float = 10.0,
                    q_eq: np.ndarray | None = None,
                    progress: Callable[[str], Any] | None = None) -> ConvergenceMap:
    """Simulate seed 001's pair with the top camera on a grid of Δφ × κ (continuous control).

    The theorem's gain condition fails beyond 90° and is waived (``enforce_theorem=False``).
    """
    q_eq = equilibrium(SEED001) if q_eq is None else q_eq
    dphi, kappa = np.asarray(dphi, dtype=float), np.asarray(kappa, dtype=float)
    shape = (len(dphi), len(kappa))
    verdicts = np.empty(shape, dtype=object)
    final, rates = np.full(shape, np.nan), np.full(shape, np.nan)
    exact = np.array([damping_boundary(SEED001, q_eq, a) for a in dphi])
    for i, a in enumerate(dphi):
        if progress:
            progress(f"camera: map row Δφ = {a:g}°")
        for j, k in enumerate(kappa):
            rates[i, j] = rate(SEED001, q_eq, a, k)
            sc = camera_scenario(SEED001, a, k)
            try:
                traj = sc.simulate(t_final=t_final, enforce_theorem=False, rtol=MAP_RTOL,
                                   atol=MAP_ATOL)
            except (SimulationDiverged, CoopreachError):
                verdicts[i, j] = "diverged"
                continue
            verdicts[i, j] = classify(traj, t_final)
            final[i, j] = max(traj.final_reach_error("left"), traj.final_reach_error("right"))
    return ConvergenceMap(dphi, kappa, verdicts.astype(str), final, rates, exact,
                          float(t_final))


def plot_convergence_map(record: ConvergenceMap, path: str | os.PathLike[str],
                         bound: BoundTable | None = None) -> Path:
    """Draw the verdicts (Δφ × κ, log κ) with κ*(Δφ) and the 90° line; returns ``path``."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    from ..plotting.figures import atomic_savefig, new_figure

    fig, axes = new_figure(width=9.5, height=5.0)
    ax = axes[0, 0]
    colours = ["#4daf4a", "#bdbdbd", "#ff7f00", "#e41a1c"]
    code = np.vectorize(VERDICTS.index)(record.verdicts).astype(float)
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(len(VERDICTS) + 1) - 0.5, cmap.N)
    ky = np.exp(cell_edges(np.log(record.kappa)))
    ax.pcolormesh(cell_edges(record.dphi), ky, code.T, cmap=cmap, norm=norm, edgecolors="white",
                  linewidth=0.5)
    ax.set_yscale("log")
    src = bound if bound is not None else None
    a_line = src.dphi if src is not None else record.dphi
    k_line = src.exact if src is not None else record.exact
    k_line = np.where(k_line > 0, k_line, ky[0])  # κ* < 0.001: drawn on the bottom edge
    fin = np.isfinite(k_line)
    ax.plot(a_line[fin], k_line[fin], "k-o", lw=2, ms=3, label="exact κ*(Δφ) (linearised)")
    if src is not None:
        fin = np.isfinite(src.closed_form) & (src.closed_form > 0)
        ax.plot(src.dphi[fin], src.closed_form[fin], "k--", lw=1.5,
                label="closed form √(c m sinΔφ tanΔφ)/d₁")
    ax.axvline(90.0, color="k", ls=":", lw=2, label="Δφ = 90°")
    ax.set_xlim(*cell_edges(record.dphi)[[0, -1]])
    ax.set_ylim(ky[0], ky[-1])
    ax.set_xlabel("camera rotation error Δφ [deg]")
    ax.set_ylabel("damping scale κ [-]  (K_d = κ·diag(1.5, 0.6) N·m·s/rad)")
    ax.set_title(f"Seed 001 pair seen by a miscalibrated top camera: {record.t_final:g} s runs")
    handles = [Patch(color=c, label=v) for c, v in zip(colours, VERDICTS, strict=True)]
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    path = Path(path)
    atomic_savefig(fig, path)
    return path


# ---- pixel noise ----------------------------------------------------------------------------
def sampled_scenario(dphi_deg: float = 0.0, **fields: Any) -> Any:
    """Seed 001's pair seen by the top camera through a 1 kHz controller, 50 Hz frames."""
    fields.setdefault("camera_rate_hz", CAMERA_RATE_HZ)
    return camera_scenario(SEED001, dphi_deg, rate_hz=RATE_HZ, **fields)


def target_noise(sigma: float, seed: int) -> np.ndarray:
    """n_d [px]: the noise a scenario adds to the target's features (its seeded stream)."""
    rng = np.random.default_rng([int(seed), 1])  # as Scenario._seen_by_camera draws it
    return float(sigma) * rng.standard_normal(2)


BIAS_WINDOW = 3.0
"""The final end point is the mean over the run's last 3 s [s]: 150 frames, so the frame
noise's jitter (σ/533 m per frame, low-passed by the loop) mostly averages out of the bias
(over 1 s the measured bias still differed from ‖n_d‖/533 by ~0.25 mm at σ = 1 px)."""


def noise_runs(sigmas: Sequence[float] = (0.0, 0.5, 1.0, 2.0), seeds: Sequence[int] = range(4),
               t_final: float = 9.0, progress: Callable[[str], Any] | None = None
               ) -> list[dict[str, Any]]:
    """Final reach errors over seeded runs per pixel noise σ [px] (hold, no latency).

    The noise on s_d moves the equilibrium to s(x) = s_d, i.e. x = x_d + J_s⁻¹ n_d: an end
    point bias of ‖n_d‖ / :data:`PIXELS_PER_M` for the top camera (both arms alike), whose
    mean over seeds is σ √(π/2) / 533 m (‖n_d‖ is Rayleigh). With ``t_final`` = 9 s the
    averaging window starts at 6 s, where the transient is e^{−1.5·6}·0.5 m ≈ 6e-5 m
    (slowest rate 1.5 1/s at κ = 1), below the bias at σ = 0.5 px (~1e-3 m).

    Returns
    -------
    list of dict
        Per σ: ``sigma_px``, ``final`` (per seed: the larger arm's final reach error [m]),
        ``bias`` (per seed: ‖mean end point over :data:`BIAS_WINDOW` − x_d‖, larger arm [m]),
        ``predicted`` (per seed: ‖n_d‖ / 533 [m]), ``rayleigh_mean`` (σ √(π/2) / 533 [m]).
    """
    rows = []
    for sigma in sigmas:
        if progress:
            progress(f"camera: pixel noise σ = {sigma:g} px")
        use = [0] if sigma == 0 else list(seeds)
        final, bias, pred = [], [], []
        for seed in use:
            sc = sampled_scenario(pixel_noise_px=float(sigma), camera_seed=int(seed))
            traj = sc.simulate(t_final=t_final, dt=SAMPLED_DT)
            late = np.asarray(traj.t) >= t_final - BIAS_WINDOW
            x_d = np.asarray(sc.x_d, dtype=float)
            final.append(max(traj.final_reach_error("left"), traj.final_reach_error("right")))
            bias.append(max(float(np.linalg.norm(np.asarray(x)[late].mean(axis=0) - x_d))
                            for x in (traj.x_left, traj.x_right)))
            pred.append(float(np.linalg.norm(target_noise(sigma, seed))) / PIXELS_PER_M)
        rows.append({"sigma_px": float(sigma), "final": np.array(final), "bias": np.array(bias),
                     "predicted": np.array(pred),
                     "rayleigh_mean": float(sigma) * np.sqrt(np.pi / 2) / PIXELS_PER_M})
    return rows


# ---- latency --------------------------------------------------------------------------------
DELAYED_ZERO = 1e-6
"""Relative size of the delayed stiffness A_τ below which it counts as none [-]: with an
exact calibration the predicted image's A_τ is the differences' error, ~1e-8 relative."""


def delayed_stiffness_boundary(A: np.ndarray, A_now: np.ndarray | None = None,
                               omega_max: float = 200.0, n: int = 4000) -> tuple[float, float]:
    """The smallest delay τ [s] at which δq̈ = A_v δq̇ + A_n δq + A_τ δq(t − τ) has a root on iω.

    ``A`` is :func:`linearise`'s matrix; its lower blocks are A_q = A_n + A_τ (the
    stiffness, here the image springs' alone) and A_v (the damping, read without delay);
    ``A_now`` is A_n, the part of the stiffness acting on the present position (default 0:
    all of it delayed). At λ = iω, det(P₀ − z A_τ) = 0 with P₀ = −ω² I − iω A_v − A_n and
    z = e^{−iωτ}: the z are the eigenvalues of A_τ⁻¹ P₀, and a crossing is an ω with
    ``|z|`` = 1, at τ = (−arg z mod 2π)/ω.
    The ω grid is ``n`` points on (0, ``omega_max``]; each change in the count of
    ``|z|`` < 1 is refined by bisection.

    Returns
    -------
    tuple
        ``(τ*, ω*)``; ``(inf, nan)`` if no crossing.
    """
    nv = A.shape[0] // 2
    Aq, Av = A[nv:, :nv], A[nv:, nv:]
    An = np.zeros_like(Aq) if A_now is None else np.asarray(A_now, dtype=float)
    if np.abs(Aq - An).max() <= DELAYED_ZERO * np.abs(Aq).max():
        return float("inf"), float("nan")  # nothing acts late: the delay cannot destabilise
    Adi = np.linalg.inv(Aq - An)
    eye = np.eye(nv)

    def zs(w: float) -> np.ndarray:
        return np.linalg.eigvals(Adi @ (-w * w * eye - 1j * w * Av - An))

    def inside(w: float) -> int:
        return int(np.sum(np.abs(zs(w)) < 1.0))

    grid = np.linspace(omega_max / n, omega_max, n)
    counts = [inside(w) for w in grid]
    best = (float("inf"), float("nan"))
    for a, b, ca, cb in zip(grid[:-1], grid[1:], counts[:-1], counts[1:], strict=True):
        if ca == cb:
            continue
        lo, hi = a, b
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if inside(mid) == ca else (lo, mid)
        w = 0.5 * (lo + hi)
        z = zs(w)
        zk = z[np.argmin(np.abs(np.abs(z) - 1.0))]
        tau = float(np.mod(-np.angle(zk), 2 * np.pi) / w)
        if tau < best[0]:
            best = (tau, float(w))
    return best


def predicted_stiffness(loop: Any, q_eq: np.ndarray) -> np.ndarray:
    """A_n (nv, nv): the part of ∂a/∂q that a prediction from the encoders keeps undelayed.

    The predicted image s(x(t − τ)) + ŝ(x(t)) − ŝ(x(t − τ)) linearises to
    Ĵ δx(t) + (J_s − Ĵ) δx(t − τ): the force Ĵᵀ K_s Ĵ δx acts on the present position,
    Ĵᵀ K_s (J_s − Ĵ) δx on the delayed one. A_n = −M⁻¹ blockdiag(J_iᵀ Ĵᵀ K_s Ĵ J_i).
    """
    from ..terms import ImageSpaceSpring

    system = loop.system
    K = np.zeros((system.nv, system.nv))
    springs = [t for t in loop.terms if isinstance(t, ImageSpaceSpring)]
    for term, J in zip(springs, system.jacobians(q_eq), strict=True):
        Jh = term.rig.estimated_jacobian(term.rig.features(term.x_d))
        sl = system.v_slices[term.side]
        K[sl, sl] = J.T @ Jh.T @ term.Ks @ Jh @ J
    return -np.linalg.solve(system.mass_matrix(q_eq), K)


def predicted_latency(camera_rate_hz: float = CAMERA_RATE_HZ, q_eq: np.ndarray | None = None,
                      prediction: str = "hold", dphi_deg: float = 0.0) -> dict[str, float]:
    """The critical latency of the held or predicted image by the linearised loop.

    The frame is the position delayed by L plus, on average, half a frame period, and the
    controller's hold adds half a sample: τ = L + T_cam/2 + T_s/2. Held, the whole image
    stiffness acts on the delayed position; predicted, only Ĵᵀ K_s (J_s − Ĵ)
    (:func:`predicted_stiffness`), zero with an exact calibration. With τ* from
    :func:`delayed_stiffness_boundary` at the default gains (κ = 1),
    L* = τ* − T_cam/2 − T_s/2 (no simulation).

    Returns
    -------
    dict
        ``tau_s`` (τ*), ``omega_rad_s`` (ω*), ``latency_s`` (L*).
    """
    q_eq = equilibrium(SEED001) if q_eq is None else q_eq
    loop = camera_scenario(SEED001, dphi_deg).closed_loop(enforce_theorem=False)
    A_now = predicted_stiffness(loop, q_eq) if prediction == "predict" else None
    tau, w = delayed_stiffness_boundary(linearise(loop, q_eq), A_now)
    return {"tau_s": tau, "omega_rad_s": w,
            "latency_s": tau - 0.5 / camera_rate_hz - 0.5 / RATE_HZ}


LATENCY_REACH = 1e-3
"""Final reach error [m] a latency run must also end below to count as converged: a held
image near its critical latency swings the arms through large, erratic excursions (0.06 s:
0.8 m at 3 s, 0.07 m at 5 s, 0.27 m at 8 s) that a reach-error trend alone can misread."""
LATENCY_T_FINAL = 10.0
"""Length of a latency run [s]."""


def latency_verdict(latency: float, prediction: str = "hold", t_final: float = LATENCY_T_FINAL,
                    camera_rate_hz: float = CAMERA_RATE_HZ, dphi_deg: float = 0.0) -> str:
    """The verdict of a sampled run at a latency [s].

    :func:`classify`, and ``converged`` only if the final reach error is below
    :data:`LATENCY_REACH`.
    """
    sc = sampled_scenario(dphi_deg, camera_latency_s=float(latency),
                          camera_prediction=prediction, camera_rate_hz=camera_rate_hz)
    try:
        traj = sc.simulate(t_final=t_final, dt=SAMPLED_DT, enforce_theorem=False)
    except (SimulationDiverged, CoopreachError):
        return "diverged"
    verdict = classify(traj, t_final)
    if verdict == "converged" and max(traj.final_reach_error("left"),
                                      traj.final_reach_error("right")) >= LATENCY_REACH:
        return "undecided"
    return verdict


def local_latency_verdict(latency: float, q_eq: np.ndarray, prediction: str = "hold",
                          dphi_deg: float = 0.0, offset: float = 0.02,
                          t_final: float = LATENCY_T_FINAL) -> str:
    """As :func:`latency_verdict`, started near the equilibrium: q* ± ``offset`` [rad].

    The left arm's joints start ``offset`` above q*, the right arm's below: a test of the
    local (linearised) stability, apart from the scenario's 0.5 m start.
    """
    n = len(q_eq) // 2
    sc = sampled_scenario(dphi_deg, camera_latency_s=float(latency),
                          camera_prediction=prediction, q0_left=q_eq[:n] + offset,
                          q0_right=q_eq[n:] - offset)
    try:
        traj = sc.simulate(t_final=t_final, dt=SAMPLED_DT, enforce_theorem=False)
    except (SimulationDiverged, CoopreachError):
        return "diverged"
    return classify(traj, t_final)


def latency_bound(prediction: str = "hold", lo: float = 0.0, hi: float = 0.1,
                  resolution: float = 0.004, t_final: float = LATENCY_T_FINAL,
                  camera_rate_hz: float = CAMERA_RATE_HZ, dphi_deg: float = 0.0
                  ) -> dict[str, Any]:
    """Bisect the latency at which the default gains stop converging (simulated verdicts).

    ``dphi_deg`` is the camera's rotation error [deg] (the prediction from the encoders is
    exact only with an exact calibration).

    ``lo`` must converge and ``hi`` not (checked); the bracket is halved until narrower
    than ``resolution`` [s]. If ``hi`` converges the bound is reported as ``> hi``.

    Returns
    -------
    dict
        ``prediction``, ``converged_s`` (largest latency seen converging), ``lost_s``
        (smallest not converging; ``inf`` if ``hi`` converged), ``runs`` ([(L, verdict)]).
    """
    def verdict(L: float) -> str:
        return latency_verdict(L, prediction, t_final, camera_rate_hz, dphi_deg)

    runs = [(float(hi), verdict(hi))]
    if runs[0][1] == "converged":
        return {"prediction": prediction, "converged_s": float(hi), "lost_s": float("inf"),
                "runs": runs}
    runs.append((float(lo), verdict(lo)))
    if runs[-1][1] != "converged":
        raise CoopreachError(f"the {prediction} camera does not converge at the bracket's "
                             f"low latency {lo:g} s ({runs[-1][1]}); lower it")
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        v = verdict(mid)
        runs.append((mid, v))
        lo, hi = (mid, hi) if v == "converged" else (lo, mid)
    return {"prediction": prediction, "converged_s": lo, "lost_s": hi, "runs": sorted(runs)}


# ---- the sweep and the report ---------------------------------------------------------------
SWEEP_METRIC = "final_error_left_m"
"""What the sweep's heat map shows: the left arm's final reach error [m]."""


def sweep_spec(dphi: Sequence[float], kappa: Sequence[float], t_final: float = 10.0
               ) -> dict[str, Any]:
    """The sweep description of the convergence map (examples/camera_map.toml's).

    Seed 001's pair with the top camera over ``camera_rotation_error_deg`` × ``Kd_scale``,
    the theorem's gain condition waived.
    """
    return {"sweep": {"scenario": SEED001, "mode": "grid",
                      "description": "seed 001 top camera: rotation error x damping scale"},
            "grid": {"camera_rotation_error_deg": [float(a) for a in dphi],
                     "Kd_scale": [float(k) for k in kappa]},
            "fixed": {"camera": "top"},
            "run": {"t_final": float(t_final), "enforce_theorem": False, "rtol": MAP_RTOL,
                    "atol": MAP_ATOL, "chunk_size": 6}}


REPORT_DPHI = (0.0, 20.0, 40.0, 60.0, 80.0, 100.0, 120.0)
"""Rotation errors of the report's map [deg]."""
REPORT_KAPPA = (0.1, 0.2, 0.4, 0.8, 1.6, 3.2)
"""Damping scales of the report's map [-]: both sides of κ*(Δφ) from 40° to 80°."""
BOUND_DPHI = (0.0, 15.0, 30.0, 35.0, 38.0, 40.0, 45.0, 60.0, 75.0, 85.0, 89.0, 90.0, 91.0,
              100.0, 120.0)
"""Rotation errors of the report's bound table [deg]."""
REPORT_SIGMAS = (0.0, 0.5, 1.0, 2.0)
"""Pixel noises of the report's noise table [px]."""
REPORT_SEEDS = range(3)
"""Camera seeds per pixel noise of the report's noise table."""


def _k(v: float) -> str:
    if not np.isfinite(v):
        return "∞"
    return "< 0.001" if v == 0 else f"{v:.4g}"


def report_section(out: str | os.PathLike[str],
                   progress: Callable[[str], Any] | None = None, plots: bool = True
                   ) -> list[str]:
    """The report's "Visual feedback" section (Markdown lines); writes its figure.

    ``plots=False``: no figure, and no image line.
    The bound tables of seeds 001 and 000, the convergence map on :data:`REPORT_DPHI` ×
    :data:`REPORT_KAPPA` (10 s runs), the noise table and the latency bisections: 148 s of
    computing measured (bound 8 s, map 30 s, noise 36 s, latency 75 s).
    """
    out = Path(out)
    if progress:
        progress("camera: the exact bound")
    q1 = equilibrium(SEED001)
    b1 = bound_table(SEED001, BOUND_DPHI, q1)
    b0 = bound_table(SEED000, BOUND_DPHI)
    record = convergence_map(REPORT_DPHI, REPORT_KAPPA, q_eq=q1, progress=progress)
    png = (plot_convergence_map(record, out / "figures" / "camera" / "convergence_map.png", b1)
           if plots else None)
    away = record.away_from_boundary()
    agree = record.agrees_with_exact()
    noise = noise_runs(REPORT_SIGMAS, REPORT_SEEDS, progress=progress)
    if progress:
        progress("camera: latency")
    pred = predicted_latency(q_eq=q1)
    hold = latency_bound("hold", lo=0.02, hi=0.1, resolution=0.005)
    predict = latency_bound("predict", hi=0.3)
    predict60 = latency_bound("predict", lo=0.0, hi=0.3, resolution=0.02, dphi_deg=60.0)
    pred60 = predicted_latency(q_eq=q1, prediction="predict", dphi_deg=60.0)
    local60 = local_latency_verdict(0.3, q1, "predict", 60.0)
    arm = b1.arm
    lines = ["## Visual feedback: a miscalibrated camera in the loop (SPEC §6.3)", "",
             "The top camera 1.5 m above the plane sees both end points and the target; the "
             "controller's image Jacobian has a rotation error Δφ about the optical axis, so "
             "the arm feels the calibrated stiffness c R(∓Δφ) (c = k̄ s/ŝ). For a unit mass "
             "with damping d, ẍ + d ẋ + c R(θ) x = 0 splits into λ² + dλ + c e^{±iθ} = 0, "
             "stable iff cos θ > 0 and d² > c sin θ tan θ (`coopreach.studies.camera`). The "
             "exact bound κ*(Δφ) is the smallest scale of both arms' K_d at which the whole "
             "loop, linearised at its equilibrium by central differences (no simulation), "
             "has max Re λ < 0; the closed form uses the left arm's task-space inertia "
             f"m = ½ tr M_x and damping d₁ = ½ tr D_x at the target (seed 001: m = "
             f"{arm['m']:.3f} kg, d₁ = {arm['d1']:.2f} N·s/m, eigenvalues "
             f"{np.round(arm['m_eig'], 3).tolist()} kg and "
             f"{np.round(arm['d_eig'], 2).tolist()} N·s/m).", "",
             "| Δφ [deg] | seed 001 exact κ* | seed 001 uncoupled | seed 001 closed form | "
             "seed 000 exact κ* | seed 000 uncoupled | seed 000 closed form |",
             "|---|---|---|---|---|---|---|"]
    for i, a in enumerate(b1.dphi):
        lines.append(f"| {a:g} | {_k(b1.exact[i])} | {_k(b1.uncoupled[i])} | "
                     f"{_k(b1.closed_form[i])} | {_k(b0.exact[i])} | {_k(b0.uncoupled[i])} | "
                     f"{_k(b0.closed_form[i])} |")
    band = (b1.dphi >= 60) & (b1.dphi < 90)
    gap = float(np.max(np.abs(b1.exact[band] / b1.closed_form[band] - 1)))
    free1 = float(max(a for a, k in zip(b1.dphi, b1.exact, strict=True) if k == 0))
    free0 = float(max(a for a, k in zip(b0.dphi, b0.exact, strict=True) if k == 0))
    first_inf0 = float(min(a for a, k in zip(b0.dphi, b0.exact, strict=True) if k == np.inf))
    lines += ["", f"Seed 001 (velocity coupling) follows the closed form within {gap:.0%} "
              f"from 60° to 89°; on this grid it is stable at every κ ≥ 0.001 up to "
              f"{free1:g}° (where the isotropic closed form is conservative: the arm's "
              "damping is 7x stronger along one task direction than the other), and no "
              "damping holds it from 90° on; without the coupling damper (uncoupled) it needs "
              "~25 % more damping from 60° on. Seed 000's mirror spring "
              "(K_c = 20 N·m/rad) ties the pair, q_L ≈ −q_R: the mirrored right arm feels "
              "R(+Δφ) where the left feels R(−Δφ), so the skew parts cancel in the tied "
              f"motion; the pair is stable at every κ ≥ 0.001 up to {free0:g}° and at none "
              f"from {first_inf0:g}°, while its uncoupled arms need damping near the closed "
              "form's.", "",
              *([f"![convergence map]({png.relative_to(out).as_posix()})", ""] if png else []),
              f"**The map** (seed 001, {record.t_final:g} s continuous runs): the simulated "
              f"verdicts agree with the exact local bound in {int(agree[away].sum())} of "
              f"{int(away.sum())} cells away from the boundary (κ more than "
              f"{BOUNDARY_MARGIN:.0%} from κ* and |max Re λ| ≥ {DECIDABLE_RATE:g} 1/s), and "
              f"in {int(agree.sum())} of {agree.size} cells in all.", "",
              "| Δφ [deg] | κ* | converged at κ | not converged at κ |", "|---|---|---|---|"]
    for i, a in enumerate(record.dphi):
        conv = [f"{k:g}" for j, k in enumerate(record.kappa)
                if record.verdicts[i, j] == "converged"]
        bad = [f"{k:g} ({record.verdicts[i, j]})" for j, k in enumerate(record.kappa)
               if record.verdicts[i, j] != "converged"]
        lines.append(f"| {a:g} | {_k(record.exact[i])} | {', '.join(conv) or '-'} | "
                     f"{', '.join(bad) or '-'} |")
    lines += ["", f"**Pixel noise** (1 kHz controller, {CAMERA_RATE_HZ:g} Hz frames held, no "
              f"latency, exact calibration; seeds 0..{len(REPORT_SEEDS) - 1}). The noise n_d "
              "on the target's features moves the equilibrium to x_d + J_s⁻¹ n_d, a bias "
              f"‖n_d‖ / {PIXELS_PER_M:.1f} px/m (mean σ √(π/2) / 533 m over seeds); the end "
              f"point is averaged over the last {BIAS_WINDOW:g} s of each 9 s run.", "",
              "| σ [px] | final error mean / std / max [mm] | bias mean [mm] | predicted "
              "‖n_d‖/533 mean [mm] | Rayleigh mean [mm] | max abs(bias − predicted) [mm] | "
              "bias / σ [mm/px] |", "|---|---|---|---|---|---|---|"]
    for r in noise:
        f, b, p = 1e3 * r["final"], 1e3 * r["bias"], 1e3 * r["predicted"]
        ratio = f"{b.mean() / r['sigma_px']:.3f}" if r["sigma_px"] else "-"
        lines.append(f"| {r['sigma_px']:g} | {f.mean():.3g} / {f.std():.3g} / {f.max():.3g} | "
                     f"{b.mean():.3g} | {p.mean():.3g} | {1e3 * r['rayleigh_mean']:.3g} | "
                     f"{np.abs(b - p).max():.2g} | {ratio} |")
    lost = hold["lost_s"]
    lines += ["", f"**Latency** (default gains, {CAMERA_RATE_HZ:g} Hz frames, "
              f"{LATENCY_T_FINAL:g} s runs). The held image loses the loop between "
              f"{1e3 * hold['converged_s']:.1f} ms (converged) and {1e3 * lost:.1f} ms (not) "
              "of latency, simulated by bisection ("
              + ", ".join(f"{1e3 * L:.1f} ms {v}" for L, v in hold["runs"]) + "). "
              "The linearised loop with its stiffness on the position delayed by "
              f"τ = L + T_cam/2 + T_s/2 crosses the imaginary axis at τ* = "
              f"{1e3 * pred['tau_s']:.1f} ms (ω = {pred['omega_rad_s']:.2f} rad/s): L* = "
              f"{1e3 * pred['latency_s']:.1f} ms predicted. The image predicted from the "
              "encoders (exact calibration) is s(x(t)) whatever the latency: "
              + ", ".join(f"{1e3 * L:.0f} ms {v}" for L, v in predict["runs"]) + ". With a "
              "60° rotation error (continuous κ* = 0.56 < 1) the prediction through the "
              "believed camera is off by (J_s − Ĵ) times the motion since the frame, and "
              "from the scenario's start the predicted image loses the loop between "
              f"{1e3 * predict60['converged_s']:.0f} and {1e3 * predict60['lost_s']:.0f} ms ("
              + ", ".join(f"{1e3 * L:.0f} ms {v}" for L, v in predict60["runs"]) + "). "
              "Locally it does not: only Ĵᵀ K_s (J_s − Ĵ) acts late, and the linearised "
              "loop has "
              + ("no imaginary-axis crossing at any delay" if not np.isfinite(
                  pred60["tau_s"]) else f"its crossing at L* = {1e3 * pred60['latency_s']:.0f}"
                 " ms")
              + f"; started 0.02 rad from q*, the 300 ms run is {local60}. The start, 0.5 m "
              "away, lies outside the delayed loop's basin: a bound the local analysis does "
              "not give.", ""]
    return lines
