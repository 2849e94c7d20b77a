"""The 3-D viewer of a robot pair (issue 26): small page, coloured arms, framed, readable.

A 15 s run of the Panda pair (``panda-pair``, its default coupling) is exported once. Without
a browser: the page is at most :data:`MAX_PAGE_BYTES` (30.4 MB before: each arm's Collada
meshes inlined as text), each link mesh is sent once for both arms, the links are coloured
as the plots colour the arms, the target has its tolerance sphere, the paths are tubes a few
pixels wide, and ``coopreach view`` draws the frame triads only with ``--frames``. In headless
Chromium (marked ``browser``): the arms fill at least :data:`MIN_ARM_COVERAGE` of an
800 × 600 picture (0.5 % before, measured the same way: the camera framed both arms' whole
reach from far away).
"""

from __future__ import annotations

import base64
import io
import re
import time
from pathlib import Path

import numpy as np
import pytest
from chromium import CHROMEDRIVER, CHROMIUM, start_chromium

pytest.importorskip("meshcat")
umsgpack = pytest.importorskip("umsgpack")

from coopreach import scenarios  # noqa: E402
from coopreach import visualization as viz  # noqa: E402
from coopreach.plotting import ARM_COLORS  # noqa: E402

SCENARIO = "panda-pair"
T_FINAL = 15.0
"""[s] The run of the issue: a 15 s Panda run."""
MAX_PAGE_BYTES = 10_000_000
"""The issue's bound for that run's page (measured: 5.4 MB; meshcat's own script is 0.85 MB)."""
WINDOW = (800, 600)
MIN_ARM_COVERAGE = 0.15
"""The issue's bound: the arms' pixels (differing from the empty scene's) over all pixels."""
COLOUR_CHANGE = 60
"""A pixel differs when its R+G+B changes by more than this (of 765), as in test_browser.py:
the blue and orange links on the light backdrop differ by > 300, SwiftShader dithering < 10."""
MIN_PATH_PIXELS = 3.0
"""A path tube is at least this many pixels across where the arms are (the issue: "a few")."""
SCREENSHOT = Path("/tmp/viewer_3d_panda.png")
"""A copy of the browser test's picture, for a reader to look at."""


def page_commands(page: str) -> list[dict]:
    """The meshcat commands inlined in an exported page, decoded."""
    block = re.search(r"\[((?:\"[A-Za-z0-9+/=]+\",?\s*)*)\]\.forEach", page).group(1)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in re.findall(r'"([^"]+)"', block)]


@pytest.fixture(scope="module")
def panda_run():
    sc = scenarios.get(SCENARIO)
    return sc.viewer_system(), sc.simulate(t_final=T_FINAL)


@pytest.fixture(scope="module")
def panda_page(panda_run) -> str:
    system, traj = panda_run
    return viz.scene_html(system, traj, show=viz.WITHOUT_FRAMES)


def test_the_page_of_a_15_s_panda_run_is_small(panda_page):
    assert len(panda_page.encode("utf-8")) <= MAX_PAGE_BYTES, len(panda_page)


def test_each_link_mesh_is_sent_once_and_coloured_as_in_the_plots(panda_page):
    from matplotlib.colors import to_hex

    objects = {c["path"]: c["object"] for c in page_commands(panda_page)
               if c["type"] == "set_object"}
    links = {p: o for p, o in objects.items() if p.startswith("/meshcat/robot/")}
    full, empty, right_full = {}, [], []
    for path, obj in links.items():
        key = obj["object"]["userData"]["coopreachMesh"]
        n = len(obj["geometries"][0]["data"]["attributes"]["position"]["array"].data)
        if n:
            assert key not in full, f"{path}: the mesh {key} is sent twice"
            full[key] = path
            right_full += [path] if "/right/" in path else []
        else:
            empty.append(key)
        side = path.split("/")[3]
        colour = obj["materials"][0]["color"]
        assert f"#{colour:06x}" == to_hex(ARM_COLORS[side]), (path, hex(colour))
    assert set(empty) <= set(full), "an emptied copy has no full mesh to share"
    assert len(full) + len(empty) == len(links) == 22  # 11 links a Panda
    assert not right_full, f"the right arm's meshes are the left's, sent again: {right_full}"
    assert len(full) == 10  # the two fingers of a hand are one mesh, finger.dae


def test_the_target_has_a_tolerance_sphere(panda_page):
    objects = {c["path"]: c["object"] for c in page_commands(panda_page)
               if c["type"] == "set_object"}
    core = objects["/meshcat/target"]["geometries"][0]["radius"]
    tolerance = objects["/meshcat/target/tolerance"]
    assert tolerance["geometries"][0]["radius"] == pytest.approx(
        max(viz.drawing.TARGET_TOLERANCE_M, 1.5 * core))
    assert tolerance["materials"][0]["transparent"] is True


def test_paths_are_tubes_a_few_pixels_wide(panda_run, panda_page):
    """The tube's diameter, projected at the framed centre's distance, in a 600 px high view."""
    objects = {c["path"]: c["object"] for c in page_commands(panda_page)
               if c["type"] == "set_object"}
    (position,) = [c["value"] for c in page_commands(panda_page) if c["type"] == "set_property"
                   and c["path"] == "/Cameras/default/rotated/<object>"]
    distance = float(np.linalg.norm(position))
    px_per_m = WINDOW[1] / (2 * distance * np.tan(np.radians(viz.FIELD_OF_VIEW_DEG) / 2))
    for side in ("left", "right"):
        tube = objects[f"/meshcat/{side}/path_tube"]
        v = np.frombuffer(tube["geometries"][0]["data"]["attributes"]["position"]["array"].data,
                          np.float32).reshape(-1, 3)
        ring = v[:viz.drawing.PATH_TUBE_SIDES]  # the first cross-section
        diameter = 2 * np.linalg.norm(ring - ring.mean(axis=0), axis=1).mean()
        assert diameter * px_per_m >= MIN_PATH_PIXELS, (side, diameter, px_per_m)


@pytest.mark.parametrize("flag, triads", [((), False), (("--frames",), True)])
def test_view_draws_frame_triads_only_with_frames(tmp_path, flag, triads):
    from coopreach.cli import main

    html = tmp_path / "view.html"
    assert main(["view", SCENARIO, "--t-final", "0.1", "--html", str(html), *flag]) == 0
    paths = {c["path"] for c in page_commands(html.read_text()) if c["type"] == "set_object"}
    assert ("/meshcat/left/ee" in paths) is triads
    assert ("/meshcat/left/base" in paths) is triads


# ---- in headless Chromium ------------------------------------------------------------------
READY = ("return window.coopreachSceneLoaded === true"
         " && viewer.renderer.info.render.frame > 0;")


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        pytest.skip(f"no Chromium at {CHROMIUM} or no chromedriver at {CHROMEDRIVER}")
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
    driver = start_chromium(webdriver, tmp_path_factory.mktemp("chromium-profile"), WINDOW,
                            ["--enable-unsafe-swiftshader"])
    # the picture itself 800 x 600 (the window's size includes what headless keeps for itself)
    driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", {
        "width": WINDOW[0], "height": WINDOW[1], "deviceScaleFactor": 1, "mobile": False})
    yield driver
    driver.quit()


def screenshot(driver, page: Path, timeout: float = 60.0) -> tuple[np.ndarray, bytes]:
    """Open ``page``; once loaded and two pictures in a row are equal, return the last."""
    from PIL import Image

    driver.get(page.as_uri())
    deadline = time.monotonic() + timeout
    while not driver.execute_script(READY):
        assert time.monotonic() < deadline, f"{page} never loaded"
        time.sleep(0.05)
    last = None
    while True:  # the animation (1 s at speed 15) plays out, then the picture stands still
        time.sleep(0.3)
        png = driver.get_screenshot_as_png()
        if png == last:
            return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int), png
        assert time.monotonic() < deadline, f"{page} never stood still"
        last = png


@pytest.mark.browser
def test_the_arms_fill_the_picture(browser, panda_run, tmp_path):
    """The arms alone against the empty scene of the same run (the same camera), played at 15×
    real time so that the last posture (the hands at the target) is reached in 1 s."""
    pytest.importorskip("PIL")
    system, traj = panda_run
    arms = viz.export_html(system, traj, tmp_path / "arms.html", show=("robot",), speed=15.0)
    empty = viz.export_html(system, traj, tmp_path / "empty.html", show=(), speed=15.0)
    shown, png = screenshot(browser, arms)
    blank, _ = screenshot(browser, empty)
    SCREENSHOT.write_bytes(png)
    assert shown.shape[:2] == (WINDOW[1], WINDOW[0])
    coverage = float((np.abs(shown - blank).sum(axis=-1) > COLOUR_CHANGE).mean())
    print(f"the arms fill {100 * coverage:.1f} % of the {WINDOW[0]}x{WINDOW[1]} picture")
    assert coverage >= MIN_ARM_COVERAGE
    changed = np.abs(shown - blank).sum(axis=-1) > COLOUR_CHANGE
    for name, edge in (("top", changed[0]), ("bottom", changed[-1]), ("left", changed[:, 0]),
                       ("right", changed[:, -1])):  # framed: the arms are not cut off
        assert edge.mean() < 0.05, f"the arms cover {100 * edge.mean():.0f} % of the {name} edge"


@pytest.mark.browser
@pytest.mark.parametrize("name", ["talos-arms", "baxter-arms"])
def test_the_arms_of_the_other_robots_fill_the_picture(browser, tmp_path, name):
    """Same for Talos and Baxter (issue 26): the view frames what moves, so the fixed torso,
    pedestal or head may leave the picture (measured 21.5 % and 26.6 %, 15 s runs; framed by
    the whole robot it was 16.4 % and 14.4 %)."""
    pytest.importorskip("PIL")
    sc = scenarios.get(name)
    system, traj = sc.viewer_system(), sc.simulate(t_final=5.0)
    arms = viz.export_html(system, traj, tmp_path / "arms.html", show=("robot",), speed=15.0)
    empty = viz.export_html(system, traj, tmp_path / "empty.html", show=(), speed=15.0)
    shown, _ = screenshot(browser, arms)
    blank, _ = screenshot(browser, empty)
    coverage = float((np.abs(shown - blank).sum(axis=-1) > COLOUR_CHANGE).mean())
    print(f"{name}: the robot fills {100 * coverage:.1f} % of the picture")
    assert coverage >= MIN_ARM_COVERAGE
