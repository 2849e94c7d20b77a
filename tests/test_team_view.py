"""The viewer draws a team: N arm groups, each in its own colour (issue 29).

Without a browser: the page's meshcat commands (decoded as tests/test_visualization.py
does) hold one ``robot/arm{i}`` group per arm whose every material has arm i's colour, the
colours distinct, the placements those of the team's own model, one animation track per
moving part. With headless Chromium (skipped without it, as tests/test_browser.py): the
exported page of the ring shows every arm's colour on screen.
"""

from __future__ import annotations

import base64
import re
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("meshcat")

from chromium import CHROMEDRIVER, CHROMIUM, start_chromium  # noqa: E402

from coopreach import scenarios  # noqa: E402
from coopreach import visualization as viz  # noqa: E402
from coopreach.cli import main  # noqa: E402
from coopreach.team.results import ARM_PALETTE  # noqa: E402

FK_ATOL = 1e-12
"""Arm i's end point from its own Pinocchio model and from the team's combined model: the
same chain of a few rigid products, so equal to round-off (~1e-16 on entries of order 1)."""
FPS = 20


def page_commands(page: str) -> list[dict]:
    """The meshcat commands embedded in an exported page, decoded from msgpack."""
    import umsgpack

    script = page.split("new MeshCat.Viewer", 1)[1].split("].forEach", 1)[0]
    return [umsgpack.unpackb(base64.b64decode(b))
            for b in re.findall(r'"([A-Za-z0-9+/=]+)"', script)]


def arm_groups(commands: list[dict]) -> dict[int, set[int]]:
    """Arm index -> the colours of the materials of its ``robot/arm{i}`` geometry."""
    out: dict[int, set[int]] = {}
    for c in commands:
        m = re.match(r"/meshcat/robot/arm(\d+)/", c.get("path", ""))
        if c["type"] == "set_object" and m:
            out.setdefault(int(m.group(1)), set()).update(
                mat["color"] for mat in c["object"]["materials"])
    return out


@pytest.mark.parametrize(("name", "argv", "n"), [
    ("linear-1dof-ring", ["--set", "n_arms=5"], 5),
    ("planar2-three-ring", ["--coupling", "damper"], 3),
])
def test_cli_view_html_draws_every_arm_in_its_own_colour(tmp_path: Path, capsys, name: str,
                                                         argv: list[str], n: int) -> None:
    out = tmp_path / "team.html"
    assert main(["view", name, "--t-final", "0.5", "--html", str(out), *argv]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    commands = page_commands(out.read_text(encoding="utf-8"))
    groups = arm_groups(commands)
    assert sorted(groups) == list(range(n))  # N arm groups, no more
    assert all(len(colors) == 1 for colors in groups.values())  # one colour per arm ...
    colors = [next(iter(groups[i])) for i in range(n)]
    assert len(set(colors)) == n  # ... distinct
    assert colors == list(ARM_PALETTE[:n]) == viz.team_colors(n)  # the team plot's colours
    paths = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {f"/meshcat/arm{i}/path" for i in range(n)} <= paths
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    tracks = {a["path"] for a in animation["animations"]}
    assert {p.split("/")[3] for p in tracks} == {f"arm{i}" for i in range(n)}
    for a in animation["animations"]:
        assert [len(t["keys"]) for t in a["clip"]["tracks"]] == [16, 16]  # 0.5 s, 30 fps


def test_the_page_places_each_arm_as_the_team_model_does() -> None:
    sc = scenarios.get("planar2-three-ring")
    team = sc.viewer_system()
    traj = sc.simulate(0.3)
    commands = page_commands(viz.team_scene_html(team, traj, fps=FPS))
    sent = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands
            if c["type"] == "set_transform" and c["path"].startswith("/meshcat/robot/")}
    frames = viz.team_frame_transforms(team, traj.q[0])
    for path, T in frames.items():
        if path.startswith("robot/"):
            np.testing.assert_allclose(sent[f"/meshcat/{path}"], T, atol=FK_ATOL, rtol=0)
    for q in traj.q[::10]:  # each arm's own model against the team's combined model
        frames = viz.team_frame_transforms(team, q)
        for i, x in enumerate(team.end_points(q)):
            np.testing.assert_allclose(frames[f"arm{i}/ee"][:2, 3], x, atol=FK_ATOL, rtol=0)
    # the viewer's arms are the physics' arms (the ring's alone are spread out to be seen)
    for i, x in enumerate(sc.system.end_points(traj.q[-1])):
        np.testing.assert_allclose(x, traj.x[i][-1], atol=FK_ATOL, rtol=0)
        np.testing.assert_allclose(team.end_points(traj.q[-1])[i], x, atol=FK_ATOL, rtol=0)


def test_four_pandas_are_four_colours_and_their_meshes_are_sent_once(tmp_path: Path) -> None:
    out = tmp_path / "pandas.html"
    assert main(["view", "panda4-table-ring", "--t-final", "0.2", "--html", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    groups = arm_groups(page_commands(text))
    assert sorted(groups) == [0, 1, 2, 3]
    assert [next(iter(groups[i])) for i in range(4)] == list(ARM_PALETTE[:4])
    # identical arms: one copy of the meshes (4.3 MB measured; four copies would be ~4x)
    assert len(text) < 8_000_000


@pytest.mark.parametrize(("argv", "words"), [
    (["--set", "lam=0.3"], ["lam", "does not apply", "n_arms"]),
    (["--set", "n_arms=2"], ["n_arms", "3 to 12"]),
    (["--frames"], ["--frames"]),
    (["--coupling", "mirror"], ["mirror", "edge kinds"]),
])
def test_cli_view_of_a_team_refuses_bad_input_with_one_line(tmp_path: Path, capsys,
                                                           argv: list[str], words) -> None:
    out = tmp_path / "x.html"
    assert main(["view", "linear-1dof-ring", "--t-final", "0.5", "--html", str(out),
                 *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not out.exists()


def test_view_frame_budget_is_checked_before_simulating(tmp_path: Path, capsys) -> None:
    out = tmp_path / "x.html"
    assert main(["view", "linear-1dof-ring", "--t-final", "10", "--max-frames", "30",
                 "--html", str(out)]) == 2
    assert "frames" in capsys.readouterr().err and not out.exists()


def test_a_team_run_folder_replays_as_it_was_computed(tmp_path: Path, capsys) -> None:
    out = tmp_path / "runs"
    assert main(["run", "linear-1dof-ring", "--set", "n_arms=4", "--set", "graph=path",
                 "--t-final", "0.5", "--no-plots", "--out", str(out), "--quiet"]) == 0
    npz = out / "linear-1dof-ring" / "trajectory.npz"
    page = tmp_path / "replay.html"
    capsys.readouterr()
    assert main(["view", str(npz), "--html", str(page)]) == 0
    commands = page_commands(page.read_text(encoding="utf-8"))
    assert sorted(arm_groups(commands)) == [0, 1, 2, 3]  # the recorded n_arms, not 6
    team = scenarios.get("linear-1dof-ring", n_arms=4).viewer_system()
    q = np.load(npz)["q"]
    sent = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands
            if c["type"] == "set_transform" and c["path"].startswith("/meshcat/robot/")}
    for path, T in viz.team_frame_transforms(team, q[0]).items():
        if path.startswith("robot/"):
            np.testing.assert_allclose(sent[f"/meshcat/{path}"], T, atol=FK_ATOL, rtol=0)
    # a file whose recorded settings do not fit its q: one line, exit 2, nothing written
    import json

    with np.load(npz) as data:
        arrays = dict(data)
    info = json.loads(str(arrays["info_json"]))
    info["settings"]["n_arms"] = 5
    arrays["info_json"] = np.array(json.dumps(info))
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    assert main(["view", str(bad), "--html", str(tmp_path / "bad.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "(N, 5)" in err, err
    assert not (tmp_path / "bad.html").exists()


def test_the_live_team_viewer_serves_on_localhost_and_closes() -> None:
    sc = scenarios.get("linear-1dof-ring", n_arms=3)
    server, url = viz.serve_team(sc.viewer_system(), sc.simulate(0.2), fps=FPS)
    try:
        assert url.startswith("http://127.0.0.1:") and server.process.poll() is None
    finally:
        server.close()
    assert server.process.poll() is not None


# ---- in a browser -------------------------------------------------------------------------
COLOUR_TOLERANCE = 40
"""A pixel is arm i's when its R+G+B is within this (of 765) of arm i's colour: the flat
parts of the lit bars in the top view are within ~30 of it, the edges and the sky beyond."""
MIN_PIXELS = 20
"""Pixels of its colour each arm must cover: a 1 m bar 3 cm wide in an 800 × 600 top view
covers ~700; measured 375 to 535 for the six arms of the ring (2 cm of each bar is hidden
under its hub)."""


@pytest.mark.browser
@pytest.mark.skipif(not CHROMIUM.exists(), reason=f"no Chromium at {CHROMIUM}")
@pytest.mark.skipif(not CHROMEDRIVER.exists(), reason=f"no chromedriver at {CHROMEDRIVER}")
def test_a_browser_shows_every_arm_of_the_ring_in_its_colour(tmp_path: Path) -> None:
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
    from test_browser import decode_png

    n = 6
    sc = scenarios.get("linear-1dof-ring", n_arms=n)
    team = sc.viewer_system()
    q = sc.q0()
    still = SimpleNamespace(t=np.array([0.0, 1.0]), q=np.array([q, q]))
    page = viz.export_team_html(team, still, tmp_path / "ring.html", fps=FPS,
                                show=("robot",))
    driver = start_chromium(webdriver, tmp_path / "profile", (800, 600),
                            ["--enable-unsafe-swiftshader"])
    try:
        driver.get(page.as_uri())
        deadline = time.monotonic() + 30
        while not driver.execute_script("return window.coopreachSceneLoaded === true"
                                        " && viewer.renderer.info.render.frame > 0;"):
            assert time.monotonic() < deadline, "the page never became ready"
            time.sleep(0.05)
        time.sleep(0.5)
        pixels = decode_png(driver.get_screenshot_as_png()).astype(int)
    finally:
        driver.quit()
    for i, c in enumerate(viz.team_colors(n)):
        rgb = np.array([(c >> 16) & 255, (c >> 8) & 255, c & 255])
        near = np.abs(pixels - rgb).sum(axis=-1) <= COLOUR_TOLERANCE
        assert near.sum() >= MIN_PIXELS, f"arm {i}'s colour #{c:06x}: {near.sum()} pixels"
