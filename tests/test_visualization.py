"""The meshcat viewer without a browser: frames, camera, HTML export, live callback, server."""

from __future__ import annotations

import html
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("meshcat")

from coopreach import scenarios  # noqa: E402
from coopreach import visualization as viz  # noqa: E402
from coopreach.exceptions import OptionalDependencyError  # noqa: E402
from coopreach.model.planar import PLANAR_ARMS  # noqa: E402
from coopreach.system.arm import load_arm  # noqa: E402
from coopreach.system.dual_arm import DualArm  # noqa: E402

SHOULDER = 0.15
"""Half the distance between the two planar shoulders [m]."""
FK_ATOL = 1e-12
"""The same chain of at most ten rigid products, evaluated in two Pinocchio models (or in
closed form), differs by round-off only (~1e-15 on entries of order 1)."""
TALOS_LEFT = [f"arm_left_{i}_joint" for i in range(1, 8)]
TALOS_RIGHT = [f"arm_right_{i}_joint" for i in range(1, 8)]
VIZ_PIP_LINE = re.escape('pip install "coopreach[viz]"')


@pytest.fixture(scope="module")
def planar_pair() -> DualArm:
    left = load_arm("planar_2link_b", "end_point", name="left",
                    base_placement=[0, -SHOULDER, 0], with_visuals=True)
    right = load_arm("planar_2link_b", "end_point", name="right",
                     base_placement=[0, SHOULDER, 0], with_visuals=True)
    return DualArm.from_arms(left, right)


@pytest.fixture(scope="module")
def talos_pair() -> DualArm:
    pytest.importorskip("example_robot_data")
    from coopreach.model.robot_model import load_robot_model

    robot = load_robot_model("talos", active_joints=TALOS_LEFT + TALOS_RIGHT, with_visuals=True)
    return DualArm.from_robot(robot, TALOS_LEFT, TALOS_RIGHT, "gripper_left_base_link",
                              "gripper_right_base_link")


def random_q(system: DualArm, rng: np.random.Generator) -> np.ndarray:
    return system.join(system.left.random_configuration(rng),
                       system.right.random_configuration(rng), "q")


def short_trajectory(system: DualArm, x_d, duration: float = 1.0, n: int = 21):
    """A smooth made-up motion away from the reference posture and back."""
    t = np.linspace(0.0, duration, n)
    q0 = viz.reference_configuration(system)
    q = q0 + np.outer(np.sin(np.pi * t / duration), np.linspace(0.2, 0.6, system.nq))
    ends = [np.array([system.end_points(qi)[i] for qi in q]) for i in (0, 1)]
    return SimpleNamespace(t=t, q=q, x_left=ends[0], x_right=ends[1], x_d=np.asarray(x_d))


def page_commands(page: str) -> list[dict]:
    """The meshcat commands embedded in an exported page, decoded from msgpack."""
    import umsgpack

    script = page.split("new MeshCat.Viewer", 1)[1].split("].forEach", 1)[0]
    import base64

    return [umsgpack.unpackb(base64.b64decode(b)) for b in re.findall(r'"([A-Za-z0-9+/=]+)"',
                                                                       script)]


def matrix(command: dict) -> np.ndarray:
    """meshcat sends 4x4 matrices column-major."""
    return np.array(command["matrix"]).reshape(4, 4).T


# ---- frames --------------------------------------------------------------------------
def test_planar_frames_match_closed_form_and_each_arms_own_model(planar_pair):
    rng = np.random.default_rng(0)
    lengths = PLANAR_ARMS["planar_2link_b"].lengths
    for _ in range(20):
        q = random_q(planar_pair, rng)
        frames = viz.frame_transforms(planar_pair, q)
        for side, arm, sign in (("left", planar_pair.left, -1), ("right", planar_pair.right, 1)):
            q_arm = planar_pair.split(q, "q")[0 if side == "left" else 1]
            # End point and base against the arm's own model (its own pin.Data).
            np.testing.assert_allclose(frames[f"{side}/ee"], arm.placement(q_arm).homogeneous,
                                       atol=FK_ATOL)
            base = np.eye(4)
            base[1, 3] = sign * SHOULDER
            np.testing.assert_allclose(frames[f"{side}/base"], base, atol=FK_ATOL)
            # Link bars (box at half the link) and hubs (cylinder at the joint) in closed form.
            p, theta = base[:3, 3].copy(), 0.0
            for i, (qi, length) in enumerate(zip(q_arm, lengths, strict=True), start=1):
                theta += qi
                u = np.array([np.cos(theta), np.sin(theta), 0.0])
                R = np.array([[u[0], -u[1], 0], [u[1], u[0], 0], [0, 0, 1]])
                bar, hub = frames[f"robot/{side}/link{i}_0"], frames[f"robot/{side}/link{i}_1"]
                np.testing.assert_allclose(bar[:3, 3], p + 0.5 * length * u, atol=FK_ATOL)
                np.testing.assert_allclose(hub[:3, 3], p, atol=FK_ATOL)
                np.testing.assert_allclose(bar[:3, :3], R, atol=FK_ATOL)
                p = p + length * u
            np.testing.assert_allclose(frames[f"{side}/ee"][:3, 3], p, atol=FK_ATOL)
            # Every geometry against pin.updateGeometryPlacements on the arm's own model.
            geoms = arm.robot.visual_model
            data, gdata = arm.model.createData(), pin.GeometryData(geoms)
            pin.forwardKinematics(arm.model, data, q_arm)
            pin.updateGeometryPlacements(arm.model, data, geoms, gdata)
            for g, placement in zip(geoms.geometryObjects, gdata.oMg, strict=True):
                np.testing.assert_allclose(frames[f"robot/{side}/{g.name}"],
                                           placement.homogeneous, atol=FK_ATOL)


def test_spatial_frames_match_forward_kinematics(talos_pair):
    rng = np.random.default_rng(1)
    model, vm = talos_pair.model, talos_pair.visual_model
    data = model.createData()
    paths = viz._kinematics(talos_pair).geometry_paths
    assert len(paths) == len(set(paths)) == vm.ngeoms
    for _ in range(10):
        q = random_q(talos_pair, rng)
        frames = viz.frame_transforms(talos_pair, q)
        q_left, q_right = talos_pair.split(q, "q")
        np.testing.assert_allclose(frames["left/ee"],
                                   talos_pair.left.placement(q_left).homogeneous, atol=FK_ATOL)
        np.testing.assert_allclose(frames["right/ee"],
                                   talos_pair.right.placement(q_right).homogeneous, atol=FK_ATOL)
        pin.forwardKinematics(model, data, q)
        for path, g in zip(paths, vm.geometryObjects, strict=True):
            expected = data.oMi[g.parentJoint] * g.placement
            np.testing.assert_allclose(frames[path], expected.homogeneous, atol=FK_ATOL)
            side = path.split("/")[1]
            assert side == ("body" if g.parentJoint == 0 else
                            "left" if g.parentJoint <= len(TALOS_LEFT) else "right")
    for T in frames.values():
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=FK_ATOL)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


def test_frames_check_the_configuration(planar_pair):
    with pytest.raises(ValueError, match=r"stacked q has shape \(3,\), expected \(4,\)"):
        viz.frame_transforms(planar_pair, np.zeros(3))


# ---- camera --------------------------------------------------------------------------
def test_planar_camera_looks_down_and_frames_the_reach(planar_pair):
    cam = viz.camera_placement(planar_pair)
    lo, hi = viz.scene_box(planar_pair)
    reach = sum(PLANAR_ARMS["planar_2link_b"].lengths)
    np.testing.assert_allclose(lo, [-reach, -SHOULDER - reach, 0.0], atol=1e-12)
    np.testing.assert_allclose(hi, [reach, SHOULDER + reach, 0.0], atol=1e-12)
    offset = cam.world_position - cam.centre
    assert offset[2] > 0
    np.testing.assert_allclose(offset[:2], 0.0, atol=1e-12)  # straight down −z
    tan_half_fov = np.tan(np.radians(viz.FIELD_OF_VIEW_DEG) / 2)
    half = 0.5 * (hi - lo)
    assert max(half[:2]) / offset[2] <= tan_half_fov  # the box fits the view...
    assert max(half[:2]) / offset[2] >= 0.8 * tan_half_fov  # ...and fills it
    np.testing.assert_allclose(cam.scene_transform[:3, 3], -cam.centre)


def test_spatial_camera_frames_the_box_and_target(talos_pair):
    target = np.array([[0.6, 0.0, 1.5]])
    cam = viz.camera_placement(talos_pair, target)
    lo, hi = viz.scene_box(talos_pair, target)
    assert hi[2] == pytest.approx(1.5)
    radius = 0.5 * np.linalg.norm(hi - lo)
    distance = np.linalg.norm(cam.world_position - cam.centre)
    assert radius / distance <= np.sin(np.radians(viz.FIELD_OF_VIEW_DEG) / 2)
    np.testing.assert_allclose(cam.centre, 0.5 * (lo + hi))


# ---- HTML export ---------------------------------------------------------------------
def test_export_html_is_self_contained(planar_pair, tmp_path):
    traj = short_trajectory(planar_pair, [0.35, 0.0], duration=1.0)
    path = viz.export_html(planar_pair, traj, tmp_path / "replay.html", fps=20)
    assert path == tmp_path / "replay.html"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["replay.html"]  # no temp file left
    page = path.read_text(encoding="utf-8")
    import meshcat

    js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
    assert js in page  # meshcat's viewer is inlined, whole
    assert not re.search(r"<script[^>]*\bsrc\s*=", page, re.IGNORECASE)
    assert set(re.findall(r"https?://[^\s\"'<>)\\]+", page)) <= {"http://www.w3.org/1999/xhtml"}

    commands = page_commands(page)
    by_type: dict[str, list[dict]] = {}
    for c in commands:
        by_type.setdefault(c["type"], []).append(c)
    frames = viz.frame_transforms(planar_pair, traj.q[0])
    transforms = {c["path"]: matrix(c) for c in by_type["set_transform"]}
    objects = {c["path"] for c in by_type["set_object"]}
    for name in frames:
        if name.startswith("robot/"):
            assert f"/meshcat/{name}/shape_0" in objects
        np.testing.assert_allclose(transforms[f"/meshcat/{name}"], frames[name], atol=1e-12)
    assert {"/meshcat/target", "/meshcat/left/path", "/meshcat/right/path"} <= objects
    # The camera: the scene shifted to the framed centre, the camera straight above it.
    (camera,) = [c for c in by_type["set_property"] if c["path"].startswith("/Cameras")]
    assert camera["path"] == "/Cameras/default/rotated/<object>"
    assert camera["property"] == "position"
    x, y, z = camera["value"]
    assert y > 0 and abs(x) < 1e-12 and abs(z) < 1e-12  # rotated frame: y is world z
    shift = transforms["/meshcat"]
    np.testing.assert_allclose(transforms["/Grid"], shift)
    # The animation: every moving path, one key per frame at 20 fps over 1 s.
    (animation,) = by_type["set_animation"]
    tracks = {a["path"]: a["clip"] for a in animation["animations"]}
    assert set(tracks) == {f"/meshcat/{n}" for n in frames if not n.endswith("/base")}
    for clip in tracks.values():
        assert clip["fps"] == 20
        assert [len(t["keys"]) for t in clip["tracks"]] == [21, 21]


def test_export_html_reads_trajectory_npz(planar_pair, tmp_path):
    traj = short_trajectory(planar_pair, [0.35, 0.0])
    q_left, q_right = planar_pair.split(traj.q, "q")
    npz = tmp_path / "trajectory.npz"
    np.savez(npz, t=traj.t, q_left=q_left, q_right=q_right, x_left=traj.x_left,
             x_right=traj.x_right, x_d=traj.x_d, scenario=np.array("no_such_scenario"))
    system, motion = viz.as_motion(planar_pair, npz)
    assert system is planar_pair
    np.testing.assert_allclose(motion.q, traj.q)
    np.testing.assert_allclose(motion.x_d, [0.35, 0.0, 0.0])
    page = viz.export_html(planar_pair, npz, tmp_path / "out.html").read_text()
    assert "MeshCat.Viewer" in page
    with pytest.raises(LookupError, match="no_such_scenario"):
        viz.export_html(None, npz, tmp_path / "other.html")


# ---- a carrying run: the object both hands hold -------------------------------------------
CARRY_T = 0.3
"""Duration of the carried bar's run [s]: long enough for the bar to move (~1 cm up)."""
SCREW_VS_CHORD = 1e-4
"""Midpoint of the SE(3) interpolation against the chord's midpoint [m]: the screw motion
leaves the chord by about the turn between samples times the step, ~1e-5 m measured."""


@pytest.fixture(scope="module")
def bar_carry():
    """(scenario, its 0.3 s run, the viewer's view of it)."""
    from coopreach import scenarios

    sc = scenarios.get("planar2-shoulders-carry")
    traj = sc.simulate(t_final=CARRY_T, dt_out=0.05)
    return sc, traj, viz.carried_run(sc.chain, traj)


def test_carried_run_holds_the_arms_q_and_the_object_placements(bar_carry):
    sc, traj, run = bar_carry
    chain = sc.chain
    assert run.q.shape == (len(traj.t), chain.nq_arms)
    np.testing.assert_array_equal(run.q, traj.q[:, : chain.nq_arms])
    body = run.carried
    assert (body.shape, body.name) == ("bar", "bar")
    np.testing.assert_allclose(body.size, [0.03, 0.30, 0.03])
    for i in (0, len(traj.t) - 1):
        np.testing.assert_allclose(body.placements[i], chain.object_placement(traj.q[i])
                                   .homogeneous, atol=FK_ATOL)
        np.testing.assert_allclose(body.at(float(traj.t[i])), body.placements[i], atol=FK_ATOL)
    np.testing.assert_allclose(body.centres, traj.x_object, atol=FK_ATOL)
    # between samples: on SE(3), so the rotation stays a rotation; clamped past the ends
    mid = body.at(0.5 * float(traj.t[0] + traj.t[1]))
    np.testing.assert_allclose(mid[:3, :3] @ mid[:3, :3].T, np.eye(3), atol=FK_ATOL)
    np.testing.assert_allclose(mid[:3, 3], 0.5 * (traj.x_object[0] + traj.x_object[1]),
                               atol=SCREW_VS_CHORD)
    np.testing.assert_array_equal(body.at(99.0), body.placements[-1])


def test_exported_carrying_page_draws_the_object_moving_with_the_run(bar_carry, tmp_path):
    sc, traj, run = bar_carry
    page = viz.export_html(sc.viewer_system(), run, tmp_path / "carry.html", fps=20
                           ).read_text(encoding="utf-8")
    commands = page_commands(page)
    (shape,) = [c for c in commands if c["type"] == "set_object"
                and c["path"] == f"/meshcat/{viz.OBJECT_PATH}/shape"]
    (geometry,) = shape["object"]["geometries"]
    assert geometry["type"] == "CylinderGeometry"
    assert (geometry["height"], geometry["radiusTop"]) == pytest.approx((0.30, 0.015))
    (placed,) = [c for c in commands if c["type"] == "set_transform"
                 and c["path"] == f"/meshcat/{viz.OBJECT_PATH}"]
    np.testing.assert_allclose(matrix(placed), run.carried.placements[0], atol=FK_ATOL)
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    (clip,) = [a["clip"] for a in animation["animations"]
               if a["path"] == f"/meshcat/{viz.OBJECT_PATH}"]
    position = next(t for t in clip["tracks"] if t["name"] == ".position")
    assert len(position["keys"]) == round(CARRY_T * 20) + 1
    np.testing.assert_allclose(position["keys"][0]["value"], traj.x_object[0], atol=1e-12)
    np.testing.assert_allclose(position["keys"][-1]["value"], traj.x_object[-1], atol=1e-12)
    assert traj.x_object[-1][2] - traj.x_object[0][2] > 1e-3  # it was lifted
    # without the "object" part nothing of it is drawn
    bare = page_commands(viz.scene_html(sc.viewer_system(), run, fps=20,
                                        show=("robot", "target")))
    assert not [c for c in bare if viz.OBJECT_PATH in c.get("path", "").split("/")]


def test_a_box_is_drawn_as_a_box():
    from coopreach import scenarios

    sc = scenarios.get("panda-pair-carry")
    chain, q0 = sc.chain_and_start
    still = SimpleNamespace(t=np.array([0.0, 0.1]), q=np.array([q0, q0]), x_d=sc.x_d)
    page = viz.scene_html(sc.viewer_system(), viz.carried_run(chain, still), fps=10)
    (shape,) = [c for c in page_commands(page) if c["type"] == "set_object"
                and c["path"] == f"/meshcat/{viz.OBJECT_PATH}/shape"]
    (geometry,) = shape["object"]["geometries"]
    assert geometry["type"] == "BoxGeometry"
    assert [geometry[k] for k in ("width", "height", "depth")] == pytest.approx(
        [0.15, 0.30, 0.15])


def test_carried_object_input_is_checked(bar_carry):
    from coopreach.exceptions import DimensionError

    _, traj, run = bar_carry
    ball = SimpleNamespace(name="ball", shape="sphere", size=[0.1, 0.1, 0.1])
    with pytest.raises(viz.ViewerInputError, match=r"cannot draw an object of shape 'sphere'"):
        viz.carried_body(ball, [0.0], np.eye(4)[None])
    bar = SimpleNamespace(name="bar", shape="bar", size=[0.03, 0.3, 0.03])
    with pytest.raises(DimensionError, match=r"placements of shape \(2, 3, 3\)"):
        viz.carried_body(bar, [0.0, 1.0], np.zeros((2, 3, 3)))
    with pytest.raises(DimensionError, match="3 finite edges > 0 m"):
        viz.carried_body(SimpleNamespace(name="bar", shape="bar", size=[0, 0.3, 0.03]),
                         [0.0], np.eye(4)[None])

    with pytest.raises(DimensionError, match=r"expected \(\d+, 8\) = \(N, nq of the chain"):
        viz.carried_run(scenarios.get("planar2-shoulders-carry").chain,
                        SimpleNamespace(t=traj.t, q=traj.q[:, :4], x_d=traj.x_d))
    with pytest.raises(viz.ViewerInputError, match="expected a CarriedBody"):
        viz.as_motion(scenarios.get("planar2-shoulders-carry").viewer_system(),
                      SimpleNamespace(t=run.t, q=run.q, carried="bar"))


def test_cli_view_writes_the_carrying_html(tmp_path, capsys):
    from coopreach.cli import main

    out = tmp_path / "carry.html"
    assert main(["view", "planar2-shoulders-carry", "--t-final", "0.2", "--html",
                 str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    assert any(c["path"] == f"/meshcat/{viz.OBJECT_PATH}/shape"
               for c in page_commands(out.read_text(encoding="utf-8"))
               if c["type"] == "set_object")
    assert main(["view", "planar2-shoulders-carry", "--set", "lam=0.3", "--html",
                 str(tmp_path / "x.html")]) == 2
    assert "lam does not apply to the carrying scenario" in capsys.readouterr().err
    assert not (tmp_path / "x.html").exists()


def test_notebook_html_is_an_iframe(planar_pair):
    snippet = viz.notebook_html(planar_pair, short_trajectory(planar_pair, [0.35, 0.0]),
                                height=300)
    match = re.fullmatch(r'<iframe srcdoc="([^"]*)" style="([^"]*)"></iframe>', snippet)
    assert match, snippet[:200]
    assert "height: 300px" in match.group(2)
    page = html.unescape(match.group(1))
    assert page.startswith("<!DOCTYPE html>") and "MeshCat.Viewer" in page


def test_unknown_part_is_an_error(planar_pair, tmp_path):
    with pytest.raises(ValueError, match="cannot show"):
        viz.export_html(planar_pair, short_trajectory(planar_pair, [0.3, 0.0]),
                        tmp_path / "x.html", show=("robot", "sky"))


# ---- bounded work ----------------------------------------------------------------------
def test_export_html_keeps_to_the_frame_budget(planar_pair, tmp_path, monkeypatch):
    """1 s at 20 fps is 21 frames: max_frames=20 (or COOPREACH_MAX_FRAMES=20) refuses it
    before anything is drawn or written; 21 fits. Today t up to 1e12 s draws forever."""
    from coopreach.exceptions import BudgetExceeded

    traj = short_trajectory(planar_pair, [0.35, 0.0], duration=1.0)
    with pytest.raises(BudgetExceeded, match=r"replaying 1 s of trajectory at speed 1 and 20 "
                       r"frames/s takes 21 frames, above the budget of 20; raise the speed"):
        viz.export_html(planar_pair, traj, tmp_path / "x.html", fps=20, max_frames=20)
    monkeypatch.setenv("COOPREACH_MAX_FRAMES", "20")
    with pytest.raises(BudgetExceeded, match="above the budget of 20"):
        viz.export_html(planar_pair, traj, tmp_path / "x.html", fps=20)
    assert list(tmp_path.iterdir()) == []
    viz.export_html(planar_pair, traj, tmp_path / "x.html", fps=20, max_frames=21)
    assert (tmp_path / "x.html").is_file()


@pytest.mark.parametrize("change, pattern", [
    ("nan", r"trajectory has 1 non-finite value in 'q' \(the first, at index \(10, 2\)"),
    ("reversed", r"trajectory has sample times that do not increase: t\[0\] = 1\.0 s"),
    ("x rows", r"trajectory has x_left of shape \(20, 2\); expected \(21, 2\)"),
])
def test_as_motion_refuses_samples_it_cannot_draw(planar_pair, change, pattern):
    """Non-finite q, times that do not increase, and paths of the wrong length are refused
    up front; today they pass and fail mid-replay, or are drawn."""
    traj = short_trajectory(planar_pair, [0.35, 0.0])
    if change == "nan":
        traj.q[10, 2] = np.nan
    elif change == "reversed":
        traj.t = traj.t[::-1].copy()
    else:
        traj.x_left = traj.x_left[:-1]
    with pytest.raises(ValueError, match=pattern):
        viz.as_motion(planar_pair, traj)


class PathRecorder:
    """Stands in for a meshcat visualizer: records the objects set on each path."""

    def __init__(self):
        self.objects = {}

    def __getitem__(self, path):
        recorder = self

        class Node:
            def set_object(self, obj, *args):
                recorder.objects[path] = obj

        return Node()


def test_long_paths_are_strided(planar_pair):
    """A 100,000-sample run without end points: at most MAX_PATH_POINTS are computed and
    drawn per arm, first and last included (today: all, one forward-kinematics call each)."""
    from coopreach.visualization.drawing import _draw_paths
    from coopreach.visualization.motion import MAX_PATH_POINTS

    n = 100_000
    t = np.linspace(0.0, 10.0, n)
    q = np.outer(np.sin(t), np.linspace(0.2, 0.6, planar_pair.nq))
    _, motion = viz.as_motion(planar_pair, SimpleNamespace(t=t, q=q))
    assert motion.x_left.shape == (MAX_PATH_POINTS, 3)
    np.testing.assert_allclose(motion.x_left[-1], viz.frame_transforms(planar_pair, q[-1])[
        "left/ee"][:3, 3], atol=FK_ATOL)
    vis = PathRecorder()
    _draw_paths(vis, np.zeros((n, 3)), np.zeros((n, 3)))
    for side in ("left", "right"):
        assert vis.objects[f"{side}/path"].geometry.position.shape == (3, MAX_PATH_POINTS)


# ---- live display --------------------------------------------------------------------
class RecordingViewer:
    """Stands in for :class:`Viewer`: records what LiveView sends."""

    def __init__(self, system):
        self.system, self.shown, self.paths = system, [], []

    def display(self, q):
        self.shown.append(np.array(q))
        return viz.frame_transforms(self.system, q)

    def show_paths(self, x_left, x_right):
        self.paths.append((x_left.shape, x_right.shape))


@pytest.mark.parametrize("fps", [30.0, 10.0, 7.0])
def test_live_view_sends_a_frame_per_period_of_simulated_time(planar_pair, fps):
    recorder = RecordingViewer(planar_pair)
    live = viz.LiveView(planar_pair, fps=fps, viewer=recorder)
    dt = 0.01
    t = np.arange(0, 201) * dt
    q = np.outer(t, np.ones(planar_pair.nq))
    sent = np.array([live(ti, qi, np.zeros(planar_pair.nv)) for ti, qi in zip(t, q, strict=True)])
    times = t[sent]
    assert times[0] == 0.0
    gaps = np.diff(times)
    assert np.all(gaps >= (1 / fps) * (1 - 1e-9))  # never faster than fps
    assert np.all(gaps < 1 / fps + dt)  # and no frame skipped that was due
    assert live.frames_sent == len(recorder.shown) == sent.sum()
    np.testing.assert_array_equal(recorder.shown[1], q[sent][1])
    assert recorder.paths[-1] == ((sent.sum(), 3), (sent.sum(), 3))
    assert live(0.0, q[0])  # a new run (time went back) starts again at once


# ---- without meshcat -----------------------------------------------------------------
def test_missing_meshcat_raises_with_the_pip_line(planar_pair, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "meshcat", None)
    traj = short_trajectory(planar_pair, [0.3, 0.0])
    calls = [lambda: viz.Viewer(planar_pair), lambda: viz.LiveView(planar_pair, fps=30),
             lambda: viz.export_html(planar_pair, traj, tmp_path / "x.html"),
             lambda: viz.notebook_html(planar_pair, traj), lambda: viz.LocalServer()]
    for call in calls:
        with pytest.raises(OptionalDependencyError, match=VIZ_PIP_LINE):
            call()
    assert not (tmp_path / "x.html").exists()
    assert "left/ee" in viz.frame_transforms(planar_pair, np.zeros(4))  # pure: still works


def test_coopreach_imports_without_meshcat():
    code = ("import sys; sys.modules['meshcat'] = None\n"
            "import coopreach, coopreach.visualization as viz\n"
            "try:\n    viz._meshcat()\nexcept ImportError as e:\n    print(type(e).__name__, e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert out.startswith("OptionalDependencyError")
    assert 'pip install "coopreach[viz]"' in out


# ---- live server ---------------------------------------------------------------------
def listening_addresses(port: int) -> set[str]:
    """Local addresses with a socket listening on ``port`` (Linux /proc/net/tcp*)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, port_hex = local.rsplit(":", 1)
            if state == "0A" and int(port_hex, 16) == port:
                found.add(address)
    return found


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
def test_viewer_server_listens_on_localhost_only(planar_pair):
    with viz.Viewer(planar_pair, x_d=[0.3, 0.0]) as viewer:
        assert viewer.url.startswith("http://127.0.0.1:")
        assert viewer.server.zmq_url.startswith("tcp://127.0.0.1:")
        for url in (viewer.url, viewer.server.zmq_url):
            port = int(re.search(r":(\d+)", url.split("//")[1]).group(1))
            assert listening_addresses(port) == {"0100007F"}  # 127.0.0.1, little-endian hex
        frames = viewer.display(np.full(4, 0.3))  # a round trip through the server
        assert set(frames) >= {"left/ee", "right/ee"}
        viewer.replay(short_trajectory(planar_pair, [0.3, 0.0], duration=0.2), speed=4.0)
    assert viewer.server.process.poll() is not None
