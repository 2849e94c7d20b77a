"""The camera's image of a run (coopreach.plotting.image_panel): panels, tracks, target."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")  # never a window

from coopreach import scenarios  # noqa: E402
from coopreach.exceptions import DimensionError  # noqa: E402
from coopreach.plotting import image_panel  # noqa: E402

T_FINAL = 1.0
"""[s] The figure's structure does not depend on the duration."""
PIXEL_TOL = 1e-9
"""[px] A plotted point against its own projection: the same arithmetic (identical but for
float64 storage of the line's data)."""


@pytest.fixture(scope="module")
def top_run():
    sc = replace(scenarios.get("planar2-shared-base"), camera="top",
                 camera_rotation_error_deg=30.0)
    return sc.simulate(t_final=T_FINAL), sc.camera_rig()


def lines(ax, gid):
    return [ln for ln in ax.get_lines() if ln.get_gid() == gid]


def test_top_camera_panel_draws_tracks_target_and_the_calibrations_view(top_run, tmp_path):
    traj, rig = top_run
    fig = image_panel.plot_camera_image(traj, rig)
    (ax,) = fig.axes
    w, h = rig.cameras[0].image_size
    (image,) = [p for p in ax.patches if p.get_gid() == "image"]
    assert (image.get_x(), image.get_y(), image.get_width(), image.get_height()) == (0, 0, w, h)
    assert ax.get_xlabel() == "u [px]" and ax.get_ylabel() == "v [px]"
    assert ax.yaxis_inverted()  # v down
    for side in ("left", "right"):
        (track,) = lines(ax, f"track-{side}")
        (believed,) = lines(ax, f"believed-{side}")
        assert believed.get_linestyle() == "--"
        x = getattr(traj, f"x_{side}")
        np.testing.assert_allclose(np.c_[track.get_data()], [rig.features(xi) for xi in x],
                                   atol=PIXEL_TOL)
        np.testing.assert_allclose(np.c_[believed.get_data()],
                                   [rig.believed_features(xi) for xi in x], atol=PIXEL_TOL)
        # calibrated 30° off: the calibration's view of the hands is elsewhere
        assert np.abs(np.c_[believed.get_data()] - np.c_[track.get_data()]).max() > 50.0
    (target,) = lines(ax, "target")
    np.testing.assert_allclose(np.ravel(target.get_data()), rig.features(traj.x_d),
                               atol=PIXEL_TOL)
    (believed_target,) = lines(ax, "believed-target")
    np.testing.assert_allclose(np.ravel(believed_target.get_data()),
                               rig.believed_features(traj.x_d), atol=PIXEL_TOL)
    assert "30°" in ax.get_title()
    path = image_panel.save_camera_image(traj, rig, tmp_path)
    assert path == tmp_path / "camera_image.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["camera_image.png"]  # no temp file left


def test_stereo_has_a_panel_per_camera_and_rgbd_its_pixels():
    """Stereo: one panel per camera, each its own pixels; RGB-D: (u, v) without the depth."""
    sc = scenarios.get("panda-pair")
    x = np.array([sc.x_d + [0.0, 0.05 * s, 0.02 * s] for s in np.linspace(-1, 1, 5)])
    traj = type("Run", (), dict(t=np.linspace(0, 1, 5), x_left=x, x_right=x[::-1],
                                x_d=np.asarray(sc.x_d), info={}))()
    stereo = replace(sc, camera="stereo").camera_rig()
    fig = image_panel.plot_camera_image(traj, stereo)
    assert len(fig.axes) == 2
    for i, ax in enumerate(fig.axes):
        (track,) = lines(ax, "track-left")
        np.testing.assert_allclose(np.c_[track.get_data()],
                                   [stereo.features(xi)[2 * i: 2 * i + 2] for xi in x],
                                   atol=PIXEL_TOL)
    rgbd = replace(sc, camera="fixed").camera_rig()
    (ax,) = image_panel.plot_camera_image(traj, rgbd).axes
    (track,) = lines(ax, "track-right")
    np.testing.assert_allclose(np.c_[track.get_data()],
                               [rgbd.features(xi)[:2] for xi in x[::-1]], atol=PIXEL_TOL)


def test_end_points_of_the_wrong_dimension_are_refused(top_run):
    traj, _ = top_run
    rig = replace(scenarios.get("panda-pair"), camera="fixed").camera_rig()
    with pytest.raises(DimensionError, match=r"x_left .* shape \(\d+, 2\).*\(N, 3\)"):
        image_panel.plot_camera_image(traj, rig)


def test_cli_run_writes_the_camera_image(tmp_path, capsys):
    from coopreach.cli import main

    assert main(["run", "planar2-shared-base", "--set", "camera=top", "--t-final", "0.3",
                 "--out", str(tmp_path)]) == 0
    folder = tmp_path / "planar2-shared-base"
    assert (folder / "camera_image.png").is_file()
    capsys.readouterr()
