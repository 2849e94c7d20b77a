"""The camera results of issue 15 (coopreach.studies.camera): the closed-form bound against the
roots, the linearisation against the loop's own stiffness, κ* against the closed form, and
simulated cells on either side of the bound."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coopreach.studies import camera as cs
from coopreach.terms import ImageSpaceSpring

BOUNDARY_GAP = 1e-3
"""Relative distance of d² from c sin θ tan θ below which a grid point is not judged [-]:
np.roots is accurate to ~1e-14 relative, so a root's real part is decided well outside it."""
FD_RTOL = 1e-6
"""The linearisation's stiffness against Jᵀ A J (relative): central differences with
h = 1e-6 err by h²·a''' ~ 1e-10 and eps·a/h ~ 1e-8 relative to entries of O(1e2) 1/s²."""
CLOSED_FORM_RTOL = 0.15
"""κ* of the arm against the closed form's √(c m sin θ tan θ)/d₁ (relative), for Δφ from 60°
to 89°: the closed form replaces the arm's anisotropic task-space inertia (eigenvalues
0.37, 1.61 kg) and damping (4.5, 33.5 N·s/m) by their means and ignores the coupling damper;
measured 4 %–13 % apart there."""
BIAS_ATOL_M = 5e-4
"""The measured end-point bias against ‖n_d‖/533 [m] at σ = 1 px: the 50 Hz frames' noise
(1.9 mm per frame) jitters the end point; averaged over the last 3 s it leaves ~0.3 mm."""


@pytest.fixture(scope="module")
def q_eq():
    return cs.equilibrium(cs.SEED001)


# ---- the closed form ------------------------------------------------------------------------
def test_the_closed_form_bound_is_the_roots_sign():
    """cos θ > 0 and d² > c sin θ tan θ ⇔ every root of λ² + dλ + c e^{±iθ} has Re < 0."""
    judged = 0
    for c in (1.0, 40.0, 100.0):
        for dphi in np.linspace(0.0, 170.0, 35):
            for d in np.geomspace(0.01, 100.0, 40):
                th = np.radians(dphi)
                edge = c * np.sin(th) * np.tan(th)
                if np.cos(th) > 0 and abs(d**2 - edge) < BOUNDARY_GAP * max(d**2, edge):
                    continue
                stable = bool(cs.unit_mass_roots(c, d, dphi).real.max() < 0)
                assert cs.closed_form_stable(c, d, dphi) == stable, (c, dphi, d)
                judged += 1
    assert judged > 4000
    # at d* the rightmost root sits on the imaginary axis
    d_star = cs.closed_form_damping(100.0, 60.0)
    assert d_star == pytest.approx(np.sqrt(100.0 * np.sin(np.pi / 3) * np.tan(np.pi / 3)))
    # np.roots of a quadratic is accurate to ~1e-15 relative: 1e-9 leaves a wide margin
    assert abs(cs.unit_mass_roots(100.0, d_star, 60.0).real.max()) < 1e-9 * d_star
    assert cs.closed_form_damping(100.0, 90.0) == np.inf
    assert cs.closed_form_damping(100.0, 120.0) == np.inf


def test_the_delayed_stiffness_boundary_matches_the_one_dof_closed_form():
    """q̈ = −b q̇ − k q(t − τ): at iω, ω⁴ + b²ω² = k², and τ from the phase of e^{−iωτ}."""
    k, b = 100.0, 5.0
    w = np.sqrt((-b**2 + np.sqrt(b**4 + 4 * k**2)) / 2)
    # −ω² + i b ω + k e^{−iωτ} = 0  ⇒  e^{−iωτ} = (ω² − i b ω) / k
    tau = np.mod(-np.angle((w**2 - 1j * b * w) / k), 2 * np.pi) / w
    A = np.array([[0.0, 1.0], [-k, -b]])
    tau_num, w_num = cs.delayed_stiffness_boundary(A)
    # 60 bisections of a 0.05 rad/s grid cell reach round-off; 1e-9 relative with margin
    assert w_num == pytest.approx(w, rel=1e-9)
    assert tau_num == pytest.approx(tau, rel=1e-9)


def test_the_delayed_part_alone_sets_the_crossing():
    """q̈ = −b q̇ − k₁ q − k₂ q(t − τ): a crossing needs k₂² = (k₁ − ω²)² + b²ω². With b = 10:
    for k₁ = 60 the right side is at least 3500 > 40² (no crossing, stable at any delay);
    for k₁ = 40, k₂ = 60 one ω solves it."""
    b = 10.0
    for k1, k2 in ((60.0, 40.0), (40.0, 60.0)):
        A = np.array([[0.0, 1.0], [-(k1 + k2), -b]])
        tau, w = cs.delayed_stiffness_boundary(A, np.array([[-k1]]))
        if k2 < k1:
            assert tau == np.inf
            continue
        # ω² solves (k₁ − ω²)² + b²ω² = k₂²
        x = np.roots([1.0, b**2 - 2 * k1, k1**2 - k2**2]).real.max()
        w_ref = np.sqrt(x)
        tau_ref = np.mod(-np.angle((w_ref**2 - 1j * b * w_ref - k1) / k2), 2 * np.pi) / w_ref
        assert w == pytest.approx(w_ref, rel=1e-9)
        assert tau == pytest.approx(tau_ref, rel=1e-9)


# ---- the exact local bound ------------------------------------------------------------------
def test_the_equilibrium_is_the_target(q_eq):
    sc = cs.camera_scenario(cs.SEED001, 30.0)
    for x in sc.system.end_points(q_eq):
        np.testing.assert_allclose(x, sc.x_d, atol=1e-9)  # Newton's residual, ~1e-12 m
    a = sc.closed_loop(enforce_theorem=False).acceleration(0.0, q_eq, np.zeros(sc.system.nv))
    assert np.abs(a).max() < cs.EQUILIBRIUM_TOL * 10  # unbiased by the 30° error


@pytest.mark.parametrize("dphi", [0.0, 60.0])
def test_the_linearisation_is_the_loop_s_stiffness(q_eq, dphi):
    """∂a/∂q at the target is −M⁻¹ blockdiag(J_iᵀ A_i J_i), A_i = Ĵ_sᵀ K_s J_s (the image
    springs are the loop's only stiffness; the force is zero there)."""
    loop = cs.camera_scenario(cs.SEED001, dphi).closed_loop(enforce_theorem=False)
    system = loop.system
    nv = system.nv
    K = np.zeros((nv, nv))
    for term, J in zip([t for t in loop.terms if isinstance(t, ImageSpaceSpring)],
                       system.jacobians(q_eq), strict=True):
        sl = system.v_slices[term.side]
        K[sl, sl] = J.T @ term.A @ J
    expected = -np.linalg.solve(system.mass_matrix(q_eq), K)
    A = cs.linearise(loop, q_eq)
    np.testing.assert_allclose(A[nv:, :nv], expected, rtol=FD_RTOL,
                               atol=FD_RTOL * np.abs(expected).max())


def test_without_rotation_error_any_damping_is_stable(q_eq):
    """At Δφ = 0 the stiffness is symmetric positive definite: every κ > 0 is stable."""
    for kappa in (1e-3, 0.1, 1.0, 10.0):
        assert cs.rate(cs.SEED001, q_eq, 0.0, kappa) < -cs.STABLE_MARGIN
    assert cs.damping_boundary(cs.SEED001, q_eq, 0.0) == 0.0


@pytest.mark.parametrize("dphi", [90.0, 100.0, 120.0])
def test_no_damping_holds_a_rotation_error_of_90_degrees_or_more(q_eq, dphi):
    assert cs.damping_boundary(cs.SEED001, q_eq, dphi) == np.inf


def test_the_exact_bound_follows_the_closed_form(q_eq):
    table = cs.bound_table(cs.SEED001, (60.0, 85.0), q_eq, with_uncoupled=False)
    np.testing.assert_allclose(table.exact, table.closed_form, rtol=CLOSED_FORM_RTOL)
    # the bisection's κ* is the edge: stable 1 % above it, unstable 1 % below it
    for a, k in zip(table.dphi, table.exact, strict=True):
        assert cs.rate(cs.SEED001, q_eq, a, 1.01 * k) < 0 < cs.rate(cs.SEED001, q_eq, a,
                                                                    0.99 * k)


# ---- simulated cells ------------------------------------------------------------------------
@pytest.mark.parametrize(("dphi", "kappa", "converges"), [
    (60.0, 1.6, True),    # κ* = 0.559: above, max Re λ = −1.4 1/s
    (60.0, 0.2, False),   # below, max Re λ = +2.4 1/s
    pytest.param(100.0, 1.6, False, marks=pytest.mark.slow),  # κ* = ∞ (2.4 s of computing)
])
def test_simulated_cells_agree_with_the_bound(q_eq, dphi, kappa, converges):
    record = cs.convergence_map([dphi], [kappa], q_eq=q_eq)
    assert record.away_from_boundary().all()
    assert (record.verdicts[0, 0] == "converged") == converges
    assert record.agrees_with_exact().all()


# ---- pixel noise ----------------------------------------------------------------------------
def test_the_target_noise_is_the_scenario_s():
    """The predicted bias reads the same seeded n_d the scenario adds to s_d."""
    sc = cs.camera_scenario(cs.SEED001, rate_hz=1000.0, pixel_noise_px=1.5, camera_seed=7)
    spring = next(t for t in sc.closed_loop().terms if isinstance(t, ImageSpaceSpring))
    np.testing.assert_allclose(spring.s_d - spring.rig.features(sc.x_d),
                               cs.target_noise(1.5, 7), rtol=1e-12)
    assert cs.PIXELS_PER_M == pytest.approx(533.333, rel=1e-6)


@pytest.mark.slow  # a 9 s sampled run: ~3.5 s of computing
def test_pixel_noise_biases_the_end_point_by_the_target_s_noise():
    """Over the last 3 s the end point sits at x_d + J_s⁻¹ n_d: ‖n_d‖/533 m (σ = 1 px)."""
    row, = cs.noise_runs([1.0], [0])
    assert row["bias"][0] == pytest.approx(row["predicted"][0], abs=BIAS_ATOL_M)
    assert row["predicted"][0] > 3 * BIAS_ATOL_M  # the bias is measured, not the jitter


def test_the_example_sweep_file_is_the_study_s_sweep():
    from coopreach.sweep import load_spec
    from coopreach.sweep.spec import SweepSpec

    example = load_spec(Path(__file__).parents[1] / "examples" / "camera_map.toml").to_dict()
    study = SweepSpec.from_dict(cs.sweep_spec(cs.REPORT_DPHI, cs.REPORT_KAPPA)).to_dict()
    for table in ("sweep", "grid", "fixed", "run"):
        assert example[table] == study[table]


# ---- latency --------------------------------------------------------------------------------
def test_an_exact_prediction_leaves_nothing_delayed(q_eq):
    """With exact calibration Ĵ = J_s: the predicted image's stiffness is all present-time."""
    loop = cs.camera_scenario(cs.SEED001).closed_loop()
    A = cs.linearise(loop, q_eq)
    nv = loop.system.nv
    np.testing.assert_allclose(cs.predicted_stiffness(loop, q_eq), A[nv:, :nv], rtol=FD_RTOL,
                               atol=FD_RTOL * np.abs(A[nv:, :nv]).max())
    assert cs.predicted_latency(q_eq=q_eq, prediction="predict")["latency_s"] == np.inf


@pytest.mark.slow  # two 10 s sampled runs: ~8 s of computing
def test_the_held_image_loses_the_loop_near_the_predicted_latency(q_eq):
    """Predicted L* = 46.7 ms (τ* = 57.2 ms less half a frame and half a sample); simulated,
    30 ms converges and 60 ms does not (bisection: between 40 and 45 ms)."""
    pred = cs.predicted_latency(q_eq=q_eq)["latency_s"]
    assert 0.040 < pred < 0.055
    assert cs.latency_verdict(0.03) == "converged"
    assert cs.latency_verdict(0.06) != "converged"


def test_the_map_is_drawn(tmp_path):
    record = cs.ConvergenceMap(np.array([0.0, 60.0, 100.0]), np.array([0.2, 1.6]),
                               np.array([["converged", "converged"], ["growing", "converged"],
                                         ["undecided", "growing"]]),
                               np.full((3, 2), np.nan), np.array([[-1.0, -1.0], [2.4, -1.4],
                                                                  [5.0, 1.0]]),
                               np.array([0.0, 0.559, np.inf]), 10.0)
    assert record.agrees_with_exact().all() and record.away_from_boundary().all()
    png = cs.plot_convergence_map(record, tmp_path / "map.png")
    assert png.stat().st_size > 10_000  # a drawn figure, not an empty file
