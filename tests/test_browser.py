"""The viewer in a real browser: headless Chromium draws the exported page and the live view.

Skipped unless Chromium, chromedriver and selenium are installed. Nothing touches the
network: the page is a file:// URL and the live server listens on 127.0.0.1.
"""

from __future__ import annotations

import io
import shutil
import struct
import time
import zlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from chromium import CHROMEDRIVER, CHROMIUM, start_chromium

SCREENSHOT_COPY = Path("/tmp/viewer_screenshot.png")
WINDOW = (800, 600)
COLOUR_CHANGE = 60
"""A pixel differs when its R+G+B changes by more than this (of 765): the grey links on the
blue background differ by ~200, anti-aliasing and SwiftShader dithering by < 10."""

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason=f"no Chromium at {CHROMIUM}"),
    pytest.mark.skipif(not CHROMEDRIVER.exists(), reason=f"no chromedriver at {CHROMEDRIVER}"),
]
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
pytest.importorskip("meshcat")

from coopreach import visualization as viz  # noqa: E402
from coopreach.system.arm import load_arm  # noqa: E402
from coopreach.system.dual_arm import DualArm  # noqa: E402

Q_SHOWN = np.array([-0.6, 1.0, 0.6, -1.0])
"""Elbows out, hands forward (end points at x = 0.49 m, y = ∓0.20 m): the links stay
apart and clear of the target at (0.35, 0) [rad]."""


# ---- PNG -----------------------------------------------------------------------------
def decode_png(data: bytes) -> np.ndarray:
    """RGB pixels (H, W, 3) of a PNG: Pillow or matplotlib if present, else zlib here."""
    try:
        from PIL import Image

        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    except ImportError:
        pass
    return decode_png_zlib(data)


def decode_png_zlib(data: bytes, max_rows: int | None = None) -> np.ndarray:
    """8-bit, non-interlaced RGB or RGBA PNG decoded with zlib and numpy (no imaging lib).

    ``max_rows`` stops after that many rows (each row depends on the one above).
    """
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat = 8, b""
    while pos < len(data):
        (length,), kind = struct.unpack(">I", data[pos:pos + 4]), data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            width, height, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
    assert depth == 8 and interlace == 0 and colour in (2, 6), (depth, colour, interlace)
    bpp = 3 if colour == 2 else 4
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(height, 1 + width * bpp)
    height = min(height, max_rows or height)
    out = np.zeros((height, width, bpp), np.int32)
    prev = np.zeros((width, bpp), np.int32)
    for y in range(height):
        kind, line = raw[y, 0], raw[y, 1:].astype(np.int32).reshape(width, bpp)
        if kind == 0:
            row = line
        elif kind == 1:
            row = np.cumsum(line, axis=0) & 255
        elif kind == 2:
            row = (line + prev) & 255
        else:
            row, left, up_left = np.zeros_like(line), np.zeros(bpp, np.int32), np.zeros(bpp,
                                                                                    np.int32)
            for x in range(width):
                up = prev[x]
                if kind == 3:
                    predictor = (left + up) // 2
                else:  # Paeth
                    p = left + up - up_left
                    pa, pb, pc = abs(p - left), abs(p - up), abs(p - up_left)
                    predictor = np.where((pa <= pb) & (pa <= pc), left,
                                         np.where(pb <= pc, up, up_left))
                row[x] = (line[x] + predictor) & 255
                left, up_left = row[x], up
        out[y], prev = row, row
    return out[..., :3].astype(np.uint8)


# ---- browser -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    # WebGL without a GPU: SwiftShader, which Chromium now wants opted into.
    driver = start_chromium(webdriver, tmp_path_factory.mktemp("chromium-profile"), WINDOW,
                            ["--enable-unsafe-swiftshader"])
    yield driver
    driver.quit()


def screenshot(driver, url: str, ready_js: str, timeout: float = 15.0) -> np.ndarray:
    """Open ``url``, wait until ``ready_js`` holds and the picture is stable; return pixels."""
    driver.get(url)
    deadline = time.monotonic() + timeout
    while not driver.execute_script(ready_js):
        assert time.monotonic() < deadline, f"the scene at {url} never became ready"
        time.sleep(0.05)
    last = None
    while True:  # the first frames may still be in flight: wait for two equal pictures
        time.sleep(0.15)
        png = driver.get_screenshot_as_png()
        if png == last or time.monotonic() > deadline:
            return decode_png(png), png
        last = png


STATIC_READY = ("return window.coopreachSceneLoaded === true"
                " && viewer.renderer.info.render.frame > 0;")
LIVE_READY = ("return typeof viewer !== 'undefined' && viewer.scene_tree.children.meshcat"
              " !== undefined && viewer.scene_tree.children.Cameras !== undefined"
              " && viewer.renderer.info.render.frame > 0;")


@pytest.fixture(scope="module")
def planar_pair() -> DualArm:
    left = load_arm("planar_2link_b", "end_point", base_placement=[0, -0.15, 0],
                    with_visuals=True)
    right = load_arm("planar_2link_b", "end_point", base_placement=[0, 0.15, 0],
                     with_visuals=True)
    return DualArm.from_arms(left, right)


def still(system: DualArm) -> SimpleNamespace:
    """A two-sample trajectory that holds Q_SHOWN: the picture does not depend on timing."""
    x = system.end_points(Q_SHOWN)
    return SimpleNamespace(t=np.array([0.0, 1.0]), q=np.array([Q_SHOWN, Q_SHOWN]),
                           x_left=np.array([x[0]] * 2), x_right=np.array([x[1]] * 2),
                           x_d=np.array([0.35, 0.0]))


def link_pixels(system: DualArm, shape: tuple[int, int]) -> list[tuple[int, int]]:
    """Where the link bars' centres land on screen: the top-view camera's projection."""
    traj = still(system)
    points = np.concatenate([traj.x_left, traj.x_right, [[0.35, 0.0]]])
    cam = viz.camera_placement(system, np.c_[points, np.zeros(len(points))])
    height, width = shape
    distance = cam.world_position[2] - 0.0  # the arms move in the plane z = 0
    pixels_per_m = height / (2 * distance * np.tan(np.radians(viz.FIELD_OF_VIEW_DEG) / 2))
    out = []
    for path, T in viz.frame_transforms(system, Q_SHOWN).items():
        if path.startswith("robot/") and path.endswith("_0"):  # the bars (box visuals)
            x, y = T[:2, 3] - cam.centre[:2]
            out.append((int(round(height / 2 - pixels_per_m * y)),
                        int(round(width / 2 + pixels_per_m * x))))
    return out


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a.astype(int) - b.astype(int)).sum(axis=-1) > COLOUR_CHANGE


@pytest.fixture(scope="module")
def static_screens(browser, planar_pair, tmp_path_factory):
    """Screenshots (pixels, PNG bytes) of the exported page with the arms and without."""
    folder = tmp_path_factory.mktemp("screens")
    arms = viz.export_html(planar_pair, still(planar_pair), folder / "arms.html")
    empty = viz.export_html(planar_pair, still(planar_pair), folder / "empty.html", show=())
    shots = {name: screenshot(browser, page.as_uri(), STATIC_READY)
             for name, page in (("arms", arms), ("empty", empty))}
    for name, (_, png) in shots.items():
        (folder / f"{name}.png").write_bytes(png)
    shutil.copyfile(folder / "arms.png", SCREENSHOT_COPY)
    assert browser.execute_script("return viewer.renderer.domElement.width;") == \
        shots["empty"][0].shape[1]
    return shots


def test_exported_page_draws_both_arms_where_the_camera_puts_them(static_screens,
                                                                   planar_pair):
    shown, blank = static_screens["arms"][0], static_screens["empty"][0]
    diff = changed(shown, blank)
    h, w = diff.shape
    centre = diff[h // 4: 3 * h // 4, w // 4: 3 * w // 4]
    assert centre.mean() > 0.01, "nothing drawn in the middle of the view"
    for row, col in link_pixels(planar_pair, (h, w)):
        patch = diff[row - 1: row + 2, col - 1: col + 2]
        assert patch.all(), f"no link drawn at pixel (row {row}, col {col})"
        r, g, b = shown[row, col].astype(int)
        assert abs(r - g) < 25 and abs(g - b) < 40, f"link pixel is not grey: {(r, g, b)}"


def test_live_viewer_shows_the_same_picture(browser, planar_pair, static_screens, tmp_path):
    expected = static_screens["arms"][0]
    with viz.Viewer(planar_pair, x_d=[0.35, 0.0]) as viewer:
        viewer.display(Q_SHOWN)
        live, png = screenshot(browser, viewer.url, LIVE_READY)
        (tmp_path / "live.png").write_bytes(png)
    h, w = live.shape[:2]
    for row, col in link_pixels(planar_pair, (h, w)):
        assert not changed(live[row, col], expected[row, col]), (row, col)
    assert changed(live, expected).mean() < 0.01


def test_png_decoder_without_imaging_library(static_screens):
    pytest.importorskip("PIL")
    pixels, png = static_screens["arms"]
    rows = pixels.shape[0] // 2 - 20  # down to the right arm's links; keeps the test short
    np.testing.assert_array_equal(decode_png_zlib(png, rows), pixels[:rows])


# ---- a carrying run: the object between the hands ----------------------------------------
def project(cam, point: np.ndarray, shape: tuple[int, int]) -> tuple[int, int]:
    """(row, col) of a world point on screen: meshcat's perspective camera at
    ``cam.world_position`` looking at ``cam.centre``, world z up, vertical field of view
    :data:`~coopreach.visualization.FIELD_OF_VIEW_DEG`."""
    height, width = shape
    forward = cam.centre - cam.world_position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = np.asarray(point, dtype=float) - cam.world_position
    focal = (height / 2) / np.tan(np.radians(viz.FIELD_OF_VIEW_DEG) / 2)
    depth = d @ forward
    return (int(round(height / 2 - focal * (d @ up) / depth)),
            int(round(width / 2 + focal * (d @ right) / depth)))


def test_exported_carrying_page_draws_the_bar_between_the_hands(browser, tmp_path):
    from coopreach import scenarios

    sc = scenarios.get("planar2-shoulders-carry")
    chain, q0 = sc.chain_and_start
    run = viz.carried_run(chain, SimpleNamespace(t=np.array([0.0, 1.0]), q=np.array([q0, q0]),
                                                 x_d=sc.x_d))
    system = sc.viewer_system()
    with_bar = viz.export_html(system, run, tmp_path / "bar.html", show=("robot", "object"))
    without = viz.export_html(system, run, tmp_path / "nobar.html", show=("robot",))
    shown, png = screenshot(browser, with_bar.as_uri(), STATIC_READY)
    (tmp_path / "bar.png").write_bytes(png)
    blank, _ = screenshot(browser, without.as_uri(), STATIC_READY)
    diff = changed(shown, blank)
    assert diff.any(), "the bar changed nothing on screen"
    _, motion = viz.as_motion(system, run)
    points = np.concatenate([motion.x_left, motion.x_right, motion.x_d[None],
                             run.carried.centres])
    cam = viz.camera_placement(system, points)
    M = run.carried.placements[0]
    for along in (-0.25, 0.0, 0.25):  # the bar's centre and halfway to each hand [fraction]
        point = M[:3, 3] + along * chain.object.grasp_distance * M[:3, 1]
        row, col = project(cam, point, diff.shape)
        assert diff[row - 1: row + 2, col - 1: col + 2].any(), (along, row, col)
    r, g, b = shown[diff].astype(int).mean(axis=0)
    assert r > b + 20, f"the bar's pixels are not brown: {(r, g, b)}"


# ---- a scenario's camera: its frustums, true and as calibrated ---------------------------
def test_exported_page_draws_the_cameras_frustums(browser, tmp_path):
    """planar2-shared-base under a top camera calibrated 30° off, seen from above: the true
    frustum's image rectangle (on the plane) is green where the view puts it, the calibrated
    one's, turned 30°, purple."""
    from dataclasses import replace

    from coopreach import scenarios
    from coopreach.camera import frustum_corners
    from coopreach.visualization.frustums import frustum_depths, frustum_points

    sc = replace(scenarios.get("planar2-shared-base"), camera="top",
                 camera_rotation_error_deg=30.0)
    rig, system = sc.camera_rig(), sc.system
    q0 = sc.q0()
    x = np.array(system.end_points(q0))
    run = SimpleNamespace(t=np.array([0.0, 1.0]), q=np.array([q0, q0]),
                          x_left=np.array([x[0]] * 2), x_right=np.array([x[1]] * 2),
                          x_d=np.asarray(sc.x_d))
    page = viz.export_html(system, run, tmp_path / "camera.html", camera=rig)
    shown, png = screenshot(browser, page.as_uri(), STATIC_READY)
    (tmp_path / "camera.png").write_bytes(png)
    # where the view is: as _draw_scene frames it (the end points, the target, the frustums)
    x_d = np.r_[sc.x_d, 0.0]
    depths = frustum_depths(rig, x_d, x_d)
    points = np.vstack([np.c_[x, np.zeros(2)], x_d, frustum_points(rig, depths)])
    cam = viz.camera_placement(system, points)
    h, w = shown.shape[:2]
    ppm = h / (2 * cam.world_position[2] * np.tan(np.radians(viz.FIELD_OF_VIEW_DEG) / 2))
    rgb = shown.astype(int)
    green = (rgb[..., 1] > rgb[..., 0] + 40) & (rgb[..., 1] > rgb[..., 2] + 40)
    purple = (rgb[..., 0] > rgb[..., 1] + 25) & (rgb[..., 2] > rgb[..., 1] + 50)
    for mask, camera in ((green, rig.cameras[0]), (purple, rig.believed[0])):
        corners = frustum_corners(camera, depths[0])
        for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
            px, py = 0.5 * (a + b)[:2] - cam.centre[:2]  # an edge's midpoint, on the plane
            row, col = int(round(h / 2 - ppm * py)), int(round(w / 2 + ppm * px))
            assert mask[row - 2: row + 3, col - 2: col + 3].any(), (camera.name, row, col)
