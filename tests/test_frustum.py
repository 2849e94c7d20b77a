"""A camera's frustum (coopreach.camera.frustum) and its drawing in the meshcat scene
(coopreach.visualization.frustums), down to ``coopreach view NAME --set camera=...``."""

from __future__ import annotations

import base64
import re
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.camera import fixed_camera, frustum_corners, frustum_segments, top_camera
from coopreach.camera.frustum import back_project, camera_pose, image_corners
from coopreach.exceptions import CameraError

PIXEL_TOL = 1e-9
"""[px] Back-projection then projection is a few products of O(1) rotations and O(1e3)
pixel numbers: round-off ~1e-16 · 1e3 ≈ 1e-13 px, with margin."""
DEPTH_TOL = 1e-12
"""[m] The corners' depth Z against the one asked for: round-off of O(1) m coordinates."""
FLOAT32_M = 1e-6
"""[m] meshcat receives float32 points: 2⁻²⁴ · O(2 m) ≈ 1e-7 m, with margin."""

CAMERAS = {
    "top": top_camera([0.1, -0.05], 1.5, phi=0.3),
    "fixed": fixed_camera([1.8, 0.2, 1.1], [0.4, 0.0, 0.5]),
    "calibrated wrong": top_camera([0.0, 0.0], 1.2).with_errors(30.0, 0.2, 15.0),
}


@pytest.mark.parametrize("name", list(CAMERAS))
@pytest.mark.parametrize("depth", [0.4, 1.7])
def test_frustum_corners_project_back_to_the_image_corners(name, depth):
    """Each corner lies at depth Z and projects to its image corner; the apex is t_c."""
    cam = CAMERAS[name]
    corners = frustum_corners(cam, depth)
    assert corners.shape == (4, 3)
    w, h = cam.image_size
    np.testing.assert_array_equal(image_corners(cam), [[0, 0], [w, 0], [w, h], [0, h]])
    for c, p in zip(corners, image_corners(cam), strict=True):
        np.testing.assert_allclose(cam.project(c), p, rtol=0, atol=PIXEL_TOL)
        assert cam.depth(c) == pytest.approx(depth, abs=DEPTH_TOL)
    seg = frustum_segments(cam, depth)
    assert seg.shape == (16, 3)  # 8 edges, end points in pairs
    np.testing.assert_array_equal(seg[0:8:2], np.tile(cam.position, (4, 1)))  # apex edges
    np.testing.assert_array_equal(seg[1:8:2], corners)
    np.testing.assert_array_equal(seg[8::2], corners)  # around the rectangle
    np.testing.assert_array_equal(seg[9::2], np.roll(corners, -1, axis=0))
    T = camera_pose(cam)
    np.testing.assert_array_equal(T[:3, :3], cam.rotation)
    np.testing.assert_array_equal(T[:3, 3], cam.position)


def test_the_principal_point_back_projects_onto_the_optical_axis():
    cam = CAMERAS["fixed"]
    (x,) = back_project(cam, cam.principal_point, 2.0)
    np.testing.assert_allclose(x, cam.position + 2.0 * cam.rotation[:, 2], atol=DEPTH_TOL)


@pytest.mark.parametrize("depth", [0.0, -1.0, np.nan])
def test_a_frustum_needs_a_depth_in_front_of_the_camera(depth):
    with pytest.raises(CameraError, match=r"depth must be finite and > 0 \[m\].*received"):
        frustum_corners(CAMERAS["top"], depth)


# ---- in the meshcat scene -------------------------------------------------------------------
def page_commands(page: str) -> list[dict]:
    """The meshcat commands of an exported page, decoded (as tests/test_visualization.py)."""
    import umsgpack

    script = page.split("new MeshCat.Viewer", 1)[1].split("].forEach", 1)[0]
    return [umsgpack.unpackb(base64.b64decode(b))
            for b in re.findall(r'"([A-Za-z0-9+/=]+)"', script)]


def objects(page: str) -> dict[str, dict]:
    return {c["path"]: c["object"] for c in page_commands(page) if c["type"] == "set_object"}


def line_points(obj: dict) -> np.ndarray:
    """(n, 3) vertices of a meshcat LineSegments object as sent."""
    (geometry,) = obj["geometries"]
    packed = geometry["data"]["attributes"]["position"]["array"]  # msgpack ext 23: float32
    return np.frombuffer(packed.data, dtype="<f4").astype(float).reshape(-1, 3)


@pytest.fixture(scope="module")
def planar_camera_run():
    """planar2-shared-base seen from above, calibrated 30° off; a still two-sample run."""
    sc = replace(scenarios.get("planar2-shared-base"), camera="top",
                 camera_rotation_error_deg=30.0)
    q0 = sc.q0()
    x = sc.system.end_points(q0)
    traj = SimpleNamespace(t=np.array([0.0, 1.0]), q=np.array([q0, q0]),
                           x_left=np.array([x[0]] * 2), x_right=np.array([x[1]] * 2),
                           x_d=np.asarray(sc.x_d))
    return sc, traj


def test_the_scene_draws_the_true_and_the_calibrated_frustums(planar_camera_run):
    """Both frustums go to ``camera/0``, at the target's depth (the plane, 1.5 m below), and
    the view frames them; without a rig or with ``show`` lacking "camera" there are none."""
    pytest.importorskip("meshcat")
    from coopreach import visualization as viz

    sc, traj = planar_camera_run
    rig = sc.camera_rig()
    page = viz.scene_html(sc.system, traj, camera=rig)
    objs = objects(page)
    assert {"/meshcat/camera/0/true", "/meshcat/camera/0/believed",
            "/meshcat/camera/0/axes"} <= set(objs)
    depth = rig.cameras[0].depth(sc.x_d)
    assert depth == pytest.approx(1.5)
    for kind, cam in (("true", rig.cameras[0]), ("believed", rig.believed[0])):
        obj = objs[f"/meshcat/camera/0/{kind}"]
        assert obj["object"]["type"] == "LineSegments"
        assert obj["materials"][0]["color"] == viz.FRUSTUM_COLORS[kind]
        np.testing.assert_allclose(line_points(obj), frustum_segments(cam, depth),
                                   atol=FLOAT32_M)
    # the calibration's frustum is the true one turned 30° about the optical axis
    a, b = (line_points(objs[f"/meshcat/camera/0/{k}"])[1] - rig.cameras[0].position
            for k in ("true", "believed"))
    assert np.degrees(np.arccos(a[:2] @ b[:2] / np.linalg.norm(a[:2]) / np.linalg.norm(
        b[:2]))) == pytest.approx(30.0, abs=1e-4)
    # framed: the view's distance grows to hold the 2.4 m x 1.8 m image on the plane
    placement = [c for c in page_commands(page) if c["type"] == "set_property"][0]
    plain = viz.scene_html(sc.system, traj)
    assert not any("camera" in p for p in objects(plain))
    plain_placement = [c for c in page_commands(plain) if c["type"] == "set_property"][0]
    assert placement["value"][1] > plain_placement["value"][1]
    shown = viz.scene_html(sc.system, traj, camera=rig, show=("robot", "target"))
    assert not any("camera" in p for p in objects(shown))


def test_cli_view_and_run_draw_the_scenarios_camera(tmp_path, capsys):
    """``view NAME --set camera=...`` draws it, and so does replaying a camera run's file."""
    pytest.importorskip("meshcat")
    from coopreach.cli import main

    html = tmp_path / "view.html"
    assert main(["view", "panda-pair", "--set", "camera=stereo", "--set",
                 "camera_rotation_error_deg=5", "--t-final", "0.2", "--html", str(html)]) == 0
    objs = objects(html.read_text())
    for i in (0, 1):  # the stereo pair's two cameras
        assert {f"/meshcat/camera/{i}/true", f"/meshcat/camera/{i}/believed"} <= set(objs)
    assert main(["run", "planar2-shared-base", "--set", "camera=top", "--t-final", "0.2",
                 "--no-plots", "--out", str(tmp_path)]) == 0
    again = tmp_path / "again.html"
    assert main(["view", str(tmp_path / "planar2-shared-base" / "trajectory.npz"),
                 "--html", str(again)]) == 0
    assert "/meshcat/camera/0/true" in objects(again.read_text())
    capsys.readouterr()
