"""Visual feedback (SPEC §6.3): the pinhole camera, the rigs' features and Jacobians, the
image-space reaching law, and the camera in a sampled loop.

The term's generic contract (torque split, −∇ storage by central differences, the balance
V + ∫D − V(0) = ∫ supply along a run) is tests/test_terms.py; here, what is special to a camera.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.camera import Camera, CameraRig, fixed_camera, look_at, top_camera
from coopreach.camera.feedback import VisualFeedback
from coopreach.camera.placement import feature_stiffness
from coopreach.exceptions import CameraError, OptionError
from coopreach.terms import ImageSpaceSpring

ROUNDOFF = 1e-9
"""Relative agreement of two closed forms of the same projection (a few products of O(1e3)
numbers: round-off ~1e-13 relative, with margin)."""
FD_STEP = 1e-6
"""Central-difference step [m] for the Jacobians."""
FD_RTOL = 1e-6
"""Central differences of a projection err by h²/6 · p''' ≈ 1e-12 · p/Z³ and round-off
eps · p / h ≈ 2e-16 · 1e3 / 1e-6 = 2e-7 px; 1e-6 relative to ``|∂p/∂x|`` ~ 1e3 px/m covers
both."""
UNBIASED_M = 1e-6
"""Final reach error [m] a calibrated-wrong but stable run reaches in its horizon: the
errors decay exponentially, at about 0.45 1/s for the Panda pair's RGB-D camera with its
depth 15 % off (3.0e-6 m at 25 s, 3.5e-7 m at 30 s, measured) and its stereo pair
(3.8e-7 m at 25 s), faster for the planar pair."""


def central_jacobian(f, x, h=FD_STEP):
    cols = []
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.array(cols).T


# ---- the camera ---------------------------------------------------------------------------
def test_top_camera_is_the_similarity_of_the_spec():
    """image = s R(φ) diag(1, −1) (x − t) + c with s = f/(ρ h) (SPEC §6.3)."""
    phi, h = 0.3, 1.5
    cam = top_camera([0.2, -0.1], h, phi)
    s = cam.focal_length / (cam.pixel_pitch * h)
    R = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    rng = np.random.default_rng(0)
    for x in rng.uniform(-0.5, 0.5, (20, 2)):
        expected = s * (R.T @ (x - [0.2, -0.1])) * [1, -1] + cam.principal_point
        np.testing.assert_allclose(cam.project(x), expected, rtol=ROUNDOFF)
        assert cam.depth(x) == pytest.approx(h, rel=ROUNDOFF)


@pytest.mark.parametrize("kind", ["top", "fixed", "stereo"])
def test_rig_jacobian_is_the_derivative_of_its_features(kind):
    rng = np.random.default_rng(1)
    if kind == "top":
        rig = CameraRig.create("top", [top_camera([0.3, 0.0], 1.2, 0.4)])
        xs = rng.uniform(-0.3, 0.3, (5, 2)) + [0.3, 0.0]
    else:
        target = np.array([0.5, 0.0, 0.4])
        cams = [fixed_camera(target + [1.6, y, 0.6], target) for y in
                ((0.0,) if kind == "fixed" else (-0.15, 0.15))]
        rig = CameraRig.create(kind, cams)
        xs = rng.uniform(-0.2, 0.2, (5, 3)) + target
    for x in xs:
        J = rig.jacobian(x)
        fd = central_jacobian(rig.features, x)
        np.testing.assert_allclose(J, fd, rtol=FD_RTOL, atol=FD_RTOL * np.abs(J).max())
        # with exact calibration the controller's interaction matrix is the true Jacobian
        np.testing.assert_allclose(rig.estimated_jacobian(rig.features(x)), J,
                                   rtol=ROUNDOFF, atol=ROUNDOFF * np.abs(J).max())


def test_stereo_triangulation_recovers_the_depth():
    target = np.array([0.6, 0.1, 0.3])
    cams = [fixed_camera(target + [1.5, y, 0.5], target) for y in (-0.2, 0.2)]
    rig = CameraRig.create("stereo", cams)
    x = target + [0.05, -0.08, 0.1]
    np.testing.assert_allclose(rig.triangulated_depths(rig.features(x)),
                               [c.depth(x) for c in cams], rtol=ROUNDOFF)


def test_bad_cameras_are_refused_with_what_was_wrong():
    R, t = look_at([1, 0, 1], [0, 0, 0]), [1.0, 0.0, 1.0]
    with pytest.raises(CameraError, match=r"focal length f \[m\] must be finite and > 0"):
        Camera.create(0.0, 5e-6, [640, 480], (1280, 960), R, t)
    with pytest.raises(CameraError, match=r"pixel pitch ρ \[m/px\] must be finite and > 0"):
        Camera.create(4e-3, -1.0, [640, 480], (1280, 960), R, t)
    with pytest.raises(CameraError, match="is not a rotation.*rigid transform"):
        Camera.create(4e-3, 5e-6, [640, 480], (1280, 960), 1.01 * R, t)
    with pytest.raises(CameraError, match="det R = -1"):  # a reflection is not a pose
        Camera.create(4e-3, 5e-6, [640, 480], (1280, 960), R @ np.diag([1, 1, -1]), t)
    cam = Camera.create(4e-3, 5e-6, [640, 480], (1280, 960), R, t)
    with pytest.raises(CameraError, match=r"at t = 2.5 s the hand \[3.0, 0.0, 3.0\] m is "
                                          r"behind camera"):
        cam.check_visible([3.0, 0.0, 3.0], "hand", 2.5)
    with pytest.raises(CameraError, match=r"projects to pixel .* outside camera's 1280x960"):
        cam.check_visible([0.0, 3.0, 0.0], "hand", 0.0)
    with pytest.raises(CameraError, match="camera_scale_error must be a finite ratio > −1"):
        cam.with_errors(scale_error=-1.5)


def test_a_target_the_camera_cannot_see_at_t0_is_an_error():
    system = scenarios.get("planar2-shoulders").system
    rig = CameraRig.create("top", [top_camera([2.0, 0.0], 1.5)])  # sees x in [0.8, 3.2] m
    with pytest.raises(CameraError, match=r"at t = 0 s the target \[0.4, 0.0, 0.0\] m "
                                          r"projects to pixel .* outside top camera's"):
        ImageSpaceSpring.create(system, 0, rig, 1e-4, [0.4, 0.0])


# ---- what the theory says -------------------------------------------------------------
@pytest.mark.parametrize("dphi", [0.0, 30.0, 60.0, 89.0, 100.0])
def test_planar_calibrated_stiffness_is_a_rotation_by_the_error(dphi):
    """A = k̄ (s/ŝ) R(∓Δφ) (coopreach.camera.placement): symmetric part k̄ (s/ŝ) cos Δφ I."""
    system = scenarios.get("planar2-shoulders").system
    x_d = np.array([0.4, 0.0])
    rig = CameraRig.create("top", [top_camera(x_d, 1.5)]).with_errors(dphi, 0.25, 7.0)
    k = 40.0
    s_d = rig.features(x_d)
    term = ImageSpaceSpring.create(system, 0, rig, feature_stiffness(rig, k, s_d), x_d)
    ratio = 1 / 1.25
    np.testing.assert_allclose(np.linalg.eigvalsh(term.A_s),
                               [k * ratio * np.cos(np.radians(dphi))] * 2, rtol=1e-9,
                               atol=1e-9 * k)
    skew = 0.5 * (term.A - term.A.T)
    assert abs(skew[0, 1]) == pytest.approx(k * ratio * np.sin(np.radians(dphi)), rel=1e-9,
                                            abs=1e-9 * k)
    holds = {c.name.split(" (")[0]: c.holds for c in term.conditions()}
    assert holds["Ĵ_sᵀ K_s J_s at the target has a positive definite symmetric part"] == (
        dphi < 90.0)


@pytest.mark.parametrize(("name", "camera", "t_final"), [
    ("planar2-shoulders", "top", 20.0), ("panda-pair", "fixed", 30.0),
    ("panda-pair", "stereo", 25.0)])
def test_calibration_errors_do_not_bias_the_final_position(name, camera, t_final):
    """The hand and the target are seen by the same cameras: s(x) = s(x_d) at x = x_d."""
    sc = replace(scenarios.get(name), camera=camera, camera_rotation_error_deg=20.0,
                 camera_scale_error=0.15, camera_center_error_px=8.0)
    traj = sc.simulate(t_final=t_final, enforce_theorem=False)
    assert traj.final_reach_error("left") < UNBIASED_M
    assert traj.final_reach_error("right") < UNBIASED_M
    # V + ∫D − V(0) = ∫ supply: the skew part's power is accounted for, to quadrature
    scale = max(1.0, float(np.abs(traj.storage).max()))
    assert traj.info["power_balance_with_supply_max_J"] < 1e-3 * scale


# ---- the camera in a sampled loop -----------------------------------------------------
def test_frames_latency_hold_and_predict():
    """Frames at 50 Hz: with 0.1 s of latency the held image loses the loop (measured: still
    0.33 m off after 5 s) while the image predicted from the encoders converges."""
    base = replace(scenarios.get("planar2-shoulders"), camera="top", rate_hz=1000.0,
                   camera_rate_hz=50.0, camera_latency_s=0.1)
    # RK4 at 1 ms: the planar arms' fastest closed-loop mode is ~10 1/s, h·|λ| = 0.01
    hold = base.simulate(t_final=3.0, dt=1e-3)
    assert hold.info["camera_frames"] == 151  # t = 0, 0.02, ..., 3.0 s
    assert hold.info["camera_prediction"] == "hold"
    # before the first frame arrives (0.1 s) the image force is zero: the arms hold still
    early = hold.t < 0.1
    assert np.abs(hold.v_left[early]).max() < 1e-12
    predict = replace(base, camera_prediction="predict").simulate(t_final=3.0, dt=1e-3)
    late = hold.t >= 2.0
    assert hold.reach_error("left")[late].max() > 0.1  # a sustained oscillation
    # converging at ~3.5 1/s (measured 3.7e-4 m at 2 s, 1.1e-5 m at 3 s, 1e-8 m at 5 s)
    assert predict.final_reach_error("left") < 1e-4


def test_pixel_noise_is_seeded_and_only_on_pixels():
    rig = CameraRig.create("fixed", [fixed_camera([2.0, 0.0, 1.0], [0.5, 0.0, 0.4])])
    a, b = (VisualFeedback(rig, 30.0, pixel_noise=0.5, seed=3) for _ in range(2))
    x = np.array([0.5, 0.05, 0.4])
    sa, sb = a.measure(x, "hand", 0.0), b.measure(x, "hand", 0.0)
    np.testing.assert_array_equal(sa, sb)
    assert sa[2] == rig.features(x)[2] and np.all(sa[:2] != rig.features(x)[:2])
    with pytest.raises(OptionError, match="camera_prediction 'guess' is unknown"):
        VisualFeedback(rig, 30.0, prediction="guess")
    with pytest.raises(OptionError, match="camera_rate_hz must be finite and > 0"):
        VisualFeedback(rig, 0.0)


def test_camera_parameters_without_their_setting_are_refused():
    base = scenarios.get("planar2-shoulders")
    with pytest.raises(OptionError, match="camera parameters are set but camera = none"):
        replace(base, camera_rotation_error_deg=5.0).closed_loop()
    with pytest.raises(OptionError, match="set the camera of a digital controller"):
        replace(base, camera="top", camera_latency_s=0.01).closed_loop()
    with pytest.raises(OptionError, match="does not fit planar arms; use camera=top"):
        replace(base, camera="stereo").closed_loop()


COMPILED_AGREE = 1e-10
"""Compiled and Python sampled camera runs repeat the same arithmetic in the same order
(features, noise from one stream, hold or predict, RK4): they differ by round-off (measured
≤ 3e-13 rad over 1 s of the Panda pair's stereo run)."""


@pytest.mark.skipif(not __import__("coopreach.sim", fromlist=["available"]).available(),
                    reason="the compiled engine was not built")
@pytest.mark.parametrize(("name", "camera", "extra"), [
    ("planar2-shoulders", "top", dict(camera_latency_s=0.03, camera_prediction="hold")),
    ("planar2-shoulders", "top", dict(camera_latency_s=0.1, camera_prediction="predict")),
    ("panda-pair", "fixed", dict(camera_latency_s=0.02, camera_prediction="predict",
                                 encoder_resolution_rad=1e-5, velocity_filter_hz=50.0)),
])
def test_camera_runs_on_the_compiled_engine_as_in_python(name, camera, extra):
    sc = replace(scenarios.get(name), camera=camera, rate_hz=1000.0, camera_rate_hz=50.0,
                 pixel_noise_px=0.5, camera_rotation_error_deg=10.0, camera_scale_error=0.1,
                 **extra)
    dt = 1e-3 if name.startswith("planar") else None
    a = sc.simulate(t_final=0.5, dt=dt, backend="python")
    b = sc.simulate(t_final=0.5, dt=dt, backend="compiled")
    assert b.info["backend"] == "compiled" and a.info["camera_frames"] == b.info[
        "camera_frames"] == 26
    assert np.abs(a.q - b.q).max() < COMPILED_AGREE
    assert np.abs(a.tau_left - b.tau_left).max() < COMPILED_AGREE * 1e3  # N·m vs rad


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_hand_leaving_the_image_stops_the_run_with_the_time(backend):
    """A camera cropped so that the start is seen (u = 5.8 px) but seed 001's path, which
    swings 12 px left of its start, leaves the image."""
    from coopreach.sampled import SampledController
    from coopreach.sim import available, simulate_sampled
    if backend == "compiled" and not available():
        pytest.skip("the compiled engine was not built")
    sc = replace(scenarios.get("planar2-shoulders"), camera="top")
    full = sc.camera_rig().cameras[0]
    crop = Camera.create(full.focal_length, full.pixel_pitch,
                         full.principal_point - [588.0, 0.0], (1280 - 588, 960),
                         full.rotation, full.position, "cropped camera")
    rig = CameraRig.create("top", [crop])
    loop = sc.closed_loop()
    loop = loop.replacing(lambda t: ImageSpaceSpring.create(
        loop.system, t.side, rig, t.Ks, t.x_d) if isinstance(t, ImageSpaceSpring) else t)
    ctrl = SampledController(loop, 1e-3, visual=VisualFeedback(rig, 1000.0))
    with pytest.raises(CameraError, match=r"at t = 0\.\d+ s the (left|right) end point .* "
                                          r"outside cropped camera's 692x960 image"):
        simulate_sampled(loop, sc.q0(), np.zeros(4), 2.0, controller=ctrl, dt=1e-3,
                         backend=backend)


def test_a_frame_rate_too_slow_for_the_engine_is_refused():
    rig = CameraRig.create("top", [top_camera([0.3, 0.0], 1.5)])
    with pytest.raises(OptionError, match="controller periods, beyond 1e"):
        VisualFeedback(rig, 1e-300).frames_per(1e-3)


def test_pixel_noise_larger_than_the_image_is_refused():
    sc = replace(scenarios.get("planar2-shoulders"), camera="top", rate_hz=1000.0,
                 pixel_noise_px=1e300)
    with pytest.raises(OptionError, match="is not below the image's 960 px"):
        sc.closed_loop()
