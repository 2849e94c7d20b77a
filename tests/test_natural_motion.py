"""The natural-motion measures of SPEC §6.5 against movements whose answers are known.

Sampled minimum-jerk movements, a circular arc of known sagitta and a two-halves speed bell of
known symmetry are built here in closed form (numpy only); the end-point velocity J(q) v is
checked against a central difference of the sampled end points of a real run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.analysis.natural_motion import (
    end_point_velocities,
    min_jerk_position,
    min_jerk_speed,
    natural_motion,
    trajectory_natural_motion,
)
from coopreach.cli import main
from coopreach.exceptions import DimensionError

H = 1e-3
"""Sample spacing of the synthetic movements [s]."""
T = 1.0
"""Their duration [s]."""
U = np.array([0.6, 0.8])
"""A unit direction that is neither axis."""


def min_jerk_movement(D: float = 0.3, t_end: float = 1.3, h: float = H, phase: float = 0.0):
    """A sampled minimum-jerk movement of D along U, rest after T; ``phase`` shifts the grid."""
    t = np.arange(0.0, t_end, h) + phase * h
    s = D * min_jerk_position(t / T)
    return t, np.array([0.1, -0.2]) + np.outer(s, U), np.outer(min_jerk_speed(t, D, T), U)


# ---- the minimum-jerk profile itself -------------------------------------------------------
def test_min_jerk_speed_is_the_derivative_of_the_position_profile():
    """A central difference of D(10τ³ − 15τ⁴ + 6τ⁵) has error D h² x'''/6 ≤ 0.3·1e-8·720/6."""
    t = np.linspace(0.01, 0.99, 99)
    h, D = 1e-4, 0.3
    fd = D * (min_jerk_position((t + h) / T) - min_jerk_position((t - h) / T)) / (2 * h)
    np.testing.assert_allclose(min_jerk_speed(t, D, T), fd, atol=4e-7)
    assert min_jerk_speed(np.array([T / 2]), D, T)[0] == pytest.approx(1.875 * D / T, rel=1e-15)
    assert np.all(min_jerk_speed(np.array([-0.1, 1.1]), D, T) == 0.0)


# ---- a sampled minimum-jerk movement -------------------------------------------------------
def test_min_jerk_movement_scores_straight_symmetric_and_minimum_jerk():
    t, x, xdot = min_jerk_movement()
    m = natural_motion(t, x, xdot)
    assert m.note == "" and m.warning == ""
    # every sample lies on the chord's line: only round-off of ~0.3 m coordinates remains
    assert m.straightness < 1e-12
    # t_on, t_peak, t_off are sample times: t_peak within h/2, t_on and t_off late by < h, so
    # |Δ(symmetry)| ≤ (h/2 + h)/t_move + 0.5 · 2h/t_move = 2.5 h / t_move
    assert abs(m.speed_symmetry - 0.5) <= 2.5 * H / m.t_move
    # the reference is shifted and stretched by the onset/offset sample errors (< h): first
    # order in h; measured d/(h/T) <= 2.1 over 20 grid phases and h = 0.25 to 4 ms
    assert m.min_jerk_distance <= 3.0 * H / T
    assert m.min_jerk_duration == pytest.approx(T, abs=2 * H)
    assert m.min_jerk_distance_m == pytest.approx(0.3, rel=2 * H)


@pytest.mark.parametrize("h", [4e-3, 1e-3, 2.5e-4])
def test_min_jerk_distance_converges_at_first_order(h):
    """Over grid phases, d ≤ 3 h / T (measured ≤ 2.1 h / T) at every spacing: O(h)."""
    for phase in (0.0, 0.3, 0.7):
        m = natural_motion(*min_jerk_movement(h=h, phase=phase))
        assert m.min_jerk_distance <= 3.0 * h / T
        assert abs(m.speed_symmetry - 0.5) <= 2.5 * h / m.t_move


# ---- a circular arc: straightness = sagitta / chord ----------------------------------------
def test_circular_arc_gives_sagitta_over_chord():
    R, theta = 0.2, math.radians(60.0)  # radius [m], half angle [rad]
    t = np.arange(0.0, 1.3, H)
    arc = 2 * theta * min_jerk_position(t / T)  # angle travelled, a minimum-jerk profile
    rate = 2 * theta * min_jerk_speed(t, 1.0, T)  # dφ/dt [rad/s]
    phi = -theta + arc
    x = R * np.c_[np.cos(phi), np.sin(phi)]
    xdot = R * rate[:, None] * np.c_[-np.sin(phi), np.cos(phi)]
    m = natural_motion(t, x, xdot)
    # the chord joins the 5 % onset and offset, at arc fractions s(τ₅) and 1 − s(τ₅), with
    # 30τ₅²(1 − τ₅)² = 0.05 · 1.875: a symmetric sub-arc of half angle θ' = θ (1 − 2 s(τ₅))
    tau5 = 0.5 * (1 - math.sqrt(1 - 4 * math.sqrt(0.05 * 1.875 / 30)))
    half = theta * (1 - 2 * float(min_jerk_position(np.array([tau5]))[0]))
    sagitta, chord = R * (1 - math.cos(half)), 2 * R * math.sin(half)
    # sampled onset/offset move each chord end by < 5 % of the peak rate · h = 2e-4 rad
    # (d ln(sagitta/chord)/dθ' ≈ 1/θ' ≈ 1 per rad), and the midpoint (t = T/2) is a sample:
    # a bound of 2e-4 relative, 1.6e-5 measured
    assert m.straightness == pytest.approx(sagitta / chord, rel=5e-4)
    assert m.chord == pytest.approx(chord, rel=5e-4)


# ---- a known asymmetric speed: two halves of a bell ---------------------------------------
@pytest.mark.parametrize("T1, T2", [(0.25, 0.75), (0.6, 0.2)])
def test_two_half_bells_give_the_rise_fraction(T1, T2):
    """A bell b(τ) = 16τ²(1 − τ)² rising over T1, falling over T2: the 5 % onset is at
    2 T1 τ₅ and the offset at T1 + T2 (1 − 2τ₅), so the symmetry is T1 / (T1 + T2) for any τ₅."""
    t = np.arange(0.0, T1 + T2 + 0.3, H)
    tau = np.where(t <= T1, t / (2 * T1), 0.5 + (t - T1) / (2 * T2))
    speed = np.where(tau <= 1.0, 16 * tau**2 * (1 - tau) ** 2, 0.0)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * H)])
    m = natural_motion(t, np.outer(s, U), np.outer(speed, U))
    assert abs(m.speed_symmetry - T1 / (T1 + T2)) <= 2.5 * H / m.t_move
    assert m.straightness < 1e-12  # a straight line


# ---- degenerate movements ------------------------------------------------------------------
def test_an_arm_that_does_not_move_gives_nan_and_says_so():
    t = np.arange(0.0, 1.0, H)
    m = natural_motion(t, np.ones((len(t), 2)), np.zeros((len(t), 2)))
    assert all(math.isnan(v) for v in (m.straightness, m.speed_symmetry, m.min_jerk_distance))
    assert "does not move" in m.note


def test_a_movement_cut_before_it_settles_gives_nan_and_says_so():
    t, x, xdot = min_jerk_movement(t_end=0.8)
    m = natural_motion(t, x, xdot)
    assert math.isnan(m.speed_symmetry) and "does not settle below 5%" in m.note
    assert "run longer" in m.note


def test_a_path_back_to_its_start_gives_nan_and_says_so():
    t = np.arange(0.0, 1.3, H)
    out = 0.1 * np.sin(np.pi * min_jerk_position(t / T))  # out and back along U
    rate = 0.1 * np.pi * np.cos(np.pi * min_jerk_position(t / T)) * min_jerk_speed(t, 1.0, T)
    m = natural_motion(t, np.outer(out, U), np.outer(rate, U))
    assert math.isnan(m.straightness) and "ends where it began" in m.note


def test_a_peak_right_after_the_onset_is_flagged_under_resolved():
    t, x, xdot = min_jerk_movement(h=0.2)  # 0.2 s samples: onset 0.2 s, peak 0.4 s
    m = natural_motion(t, x, xdot)
    assert math.isfinite(m.speed_symmetry) and "under-resolved" in m.warning


def test_mismatched_shapes_are_refused_with_the_expected_shape():
    t, x, xdot = min_jerk_movement()
    with pytest.raises(DimensionError, match=r"xdot has shape \(1300, 3\), expected \(1300, 2\)"):
        natural_motion(t, x, np.c_[xdot, xdot[:, :1]])
    with pytest.raises(DimensionError, match=r"x has shape \(1300,\), expected \(N, k\)"):
        natural_motion(t, x[:, 0], xdot)


# ---- real runs -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def shoulders():
    sc = scenarios.get("planar2-shoulders")
    return sc.system, sc.simulate("velocity", t_final=2.0, dt_out=1e-3)


def test_end_point_velocity_matches_a_central_difference(shoulders):
    """J(q) v against (x(t + h) − x(t − h)) / 2h of the sampled end points: the difference's
    error h² x'''/6 with h = 1 ms and |x'''| ≈ 2.6e3 m/s³ (a second difference of J v; the
    speed peaks at 2.8 m/s 50 ms in) is 4.4e-4 m/s, as measured; 2e-3 m/s leaves 4x."""
    system, traj = shoulders
    for side, xdot in zip(("left", "right"), end_point_velocities(system, traj), strict=True):
        x = getattr(traj, f"x_{side}")
        fd = (x[2:] - x[:-2]) / (traj.t[2:] - traj.t[:-2])[:, None]
        np.testing.assert_allclose(xdot[1:-1], fd, atol=2e-3)


def test_mirrored_equal_arms_have_equal_measures(shoulders):
    """Seed 001's equal arms start mirrored: their paths are mirror images (bitwise in this
    run; to the integrator's tolerance in general, hence rel 1e-6), so their measures agree."""
    system, traj = shoulders
    m = trajectory_natural_motion(system, traj)
    for name in ("straightness", "speed_symmetry", "min_jerk_distance", "peak_speed"):
        assert getattr(m["left"], name) == pytest.approx(getattr(m["right"], name), rel=1e-6)


def test_run_summary_holds_the_measures(tmp_path: Path, capsys):
    assert main(["run", "planar2-shoulders", "--t-final", "2", "--out", str(tmp_path),
                 "--no-plots"]) == 0
    summary = json.loads((tmp_path / "planar2-shoulders" / "summary.json").read_text())
    for side in ("left", "right"):
        for key in (f"straightness_{side}", f"speed_symmetry_{side}",
                    f"min_jerk_distance_{side}", f"move_time_{side}_s"):
            assert isinstance(summary[key], float), key
    assert 0.0 < summary["speed_symmetry_left"] < 0.5
    assert "speed_symmetry_left" in capsys.readouterr().out


def test_a_run_too_short_to_settle_says_why_in_its_summary(tmp_path: Path):
    assert main(["run", "planar2-shoulders", "--t-final", "0.3", "--out", str(tmp_path),
                 "--no-plots"]) == 0
    summary = json.loads((tmp_path / "planar2-shoulders" / "summary.json").read_text())
    assert summary["straightness_left"] is None  # NaN is written as null (strict JSON)
    assert "does not settle" in summary["natural_motion_note_left"]


def test_speed_plot_draws_speeds_and_dashed_min_jerk_profiles(shoulders):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    from coopreach.plotting import figures as plotting

    system, traj = shoulders
    fig = plotting.plot_speed({"velocity": traj, "again": traj}, system)
    axes = fig.get_axes()
    assert len(axes) == 2
    for ax in axes:
        gids = [ln.get_gid() for ln in ax.get_lines()]
        assert {"speed-left", "speed-right", "min-jerk-left", "min-jerk-right"} <= set(gids)
        dashed = [ln for ln in ax.get_lines() if ln.get_gid() == "min-jerk-left"][0]
        assert dashed.get_linestyle() == "--"
        assert ax.get_ylabel() == "‖ẋ‖ [m/s]"
    assert axes[-1].get_xlabel() == "t [s]"
    # the time axis ends at 1.5 t_off, not at the run's 2 s end
    t_off = trajectory_natural_motion(system, traj)["left"].t_off
    assert axes[-1].get_xlim()[1] == pytest.approx(1.5 * t_off, abs=1e-9)
