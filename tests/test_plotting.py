"""Figures of coopreach.plotting: right axes, right lines, the plotted data, the files."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")  # before pyplot: these tests never open a window

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from coopreach import scenarios  # noqa: E402
from coopreach.exceptions import DimensionError, OptionalDependencyError  # noqa: E402
from coopreach.plotting import figures as plotting  # noqa: E402
from coopreach.trajectory import load_trajectory  # noqa: E402

T_FINAL = 2.0
"""Short runs [s]: the figures' structure does not depend on the duration."""


@pytest.fixture(scope="module")
def heavy():
    """Seed 001, left arm five times heavier: couplings none and velocity, and the system."""
    sc = scenarios.get("planar2-shoulders-heavy-left")
    return {c: sc.simulate(c, t_final=T_FINAL) for c in ("none", "velocity")}, sc.system


@pytest.fixture(scope="module")
def shared():
    """Seed 000, both arms on one base, mirror coupling: one trajectory and its system."""
    sc = scenarios.get("planar2-shared-base")
    return sc.simulate("mirror", t_final=T_FINAL), sc.system


def lines(ax, gid):
    return [ln for ln in ax.get_lines() if ln.get_gid() == gid]


def test_reach_errors_lines_equal_the_trajectory(heavy):
    trajs, _ = heavy
    fig = plotting.plot_reach_errors(trajs)
    assert isinstance(fig, Figure)
    (ax,) = fig.axes
    assert ax.get_yscale() == "log"
    assert len(lines(ax, "threshold")) == 2
    assert len(ax.get_lines()) == 4 + 2  # 2 trajectories x 2 arms + the 1 mm, 0.1 mm lines
    thresholds = sorted(ln.get_ydata()[0] for ln in lines(ax, "threshold"))
    np.testing.assert_allclose(thresholds, [1e-4, 1e-3])
    for side in ("left", "right"):
        data = lines(ax, f"reach-{side}")
        assert len(data) == 2
        for ln, traj in zip(data, trajs.values(), strict=True):
            np.testing.assert_array_equal(ln.get_xdata(), traj.t)
            np.testing.assert_array_equal(ln.get_ydata(), traj.reach_error(side))
    colors = {ln.get_color() for ln in lines(ax, "reach-left")}
    assert colors == {plotting.ARM_COLORS["left"]}
    assert len({ln.get_linestyle() for ln in lines(ax, "reach-left")}) == 2  # one per label
    title = fig.get_suptitle()
    assert "planar2-shoulders-heavy-left" in title and "none vs velocity" in title


def test_single_trajectory_is_accepted(shared):
    traj, _ = shared
    fig = plotting.plot_reach_errors(traj)
    assert len(fig.axes[0].get_lines()) == 2 + 2
    assert "planar2-shared-base" in fig.get_suptitle()
    assert "mirror" in fig.get_suptitle()


def test_sync_errors(heavy):
    trajs, _ = heavy
    fig = plotting.plot_sync_errors(trajs)
    assert len(fig.axes) == 2
    top, bot = fig.axes
    assert len(top.get_lines()) == len(bot.get_lines()) == 2
    for ln, traj in zip(lines(top, "sync-q"), trajs.values(), strict=True):
        np.testing.assert_array_equal(ln.get_ydata(), traj.sync_error())
    for ln, traj in zip(lines(bot, "sync-v"), trajs.values(), strict=True):
        np.testing.assert_array_equal(ln.get_ydata(), traj.sync_velocity_error())


def test_storage(heavy):
    trajs, _ = heavy
    fig = plotting.plot_storage(trajs)
    assert len(fig.axes) == 3
    top, mid, bot = fig.axes
    assert len(top.get_lines()) == 2 * 5  # V, V_L, V_R, V_c, dissipation per trajectory
    assert len(mid.get_lines()) == 2 * 4
    assert len(bot.get_lines()) == 2
    assert mid.get_yscale() == bot.get_yscale() == "log"
    traj = trajs["velocity"]
    np.testing.assert_array_equal(lines(top, "storage-V")[1].get_ydata(), traj.storage)
    np.testing.assert_array_equal(lines(top, "storage-diss")[1].get_ydata(), traj.dissipation)
    np.testing.assert_array_equal(lines(mid, "storage-log-V_c")[1].get_ydata(),
                                  traj.storage_coupling)
    np.testing.assert_array_equal(lines(bot, "residual")[1].get_ydata(),
                                  np.abs(traj.power_balance_residual()))


def test_joints_are_in_degrees(heavy):
    trajs, _ = heavy
    fig = plotting.plot_joints(trajs)
    n = trajs["none"].q_left.shape[1]
    assert len(fig.axes) == n
    for j, ax in enumerate(fig.axes):
        assert len(ax.get_lines()) == 2 * 2
        assert "deg" in ax.get_ylabel()
        for side in ("left", "right"):
            for ln, traj in zip(lines(ax, f"joint-{side}"), trajs.values(), strict=True):
                q = getattr(traj, f"q_{side}")[:, j]
                np.testing.assert_allclose(ln.get_ydata(), np.degrees(q), rtol=1e-15)


def test_paths_with_stick_figures(heavy):
    trajs, system = heavy
    fig = plotting.plot_paths(trajs, system=system, instants=3)
    assert len(fig.axes) == 2  # one panel per trajectory
    for ax, traj in zip(fig.axes, trajs.values(), strict=True):
        assert ax.get_aspect() == 1.0
        assert "x [m]" in ax.get_xlabel() and "y [m]" in ax.get_ylabel()
        for side in ("left", "right"):
            (path,) = lines(ax, f"path-{side}")
            x = getattr(traj, f"x_{side}")
            np.testing.assert_array_equal(path.get_xdata(), x[:, 0])
            np.testing.assert_array_equal(path.get_ydata(), x[:, 1])
            sticks = lines(ax, f"stick-{side}")
            assert len(sticks) == 3
            # shoulder, elbow, end point; the first figure is the start posture
            first = np.column_stack([sticks[0].get_xdata(), sticks[0].get_ydata()])
            assert first.shape == (3, 2)
            np.testing.assert_allclose(first[0], [0.0, -0.15 if side == "left" else 0.15],
                                       atol=1e-12)
            np.testing.assert_allclose(first[-1], x[0], atol=1e-12)
        (target,) = lines(ax, "target")
        np.testing.assert_allclose([target.get_xdata()[0], target.get_ydata()[0]], [0.4, 0.0])


def test_paths_without_system_have_no_sticks(shared, tmp_path):
    traj, _ = shared
    loaded = load_trajectory(traj.save(tmp_path / "traj.npz"))
    fig = plotting.plot_paths(loaded)
    (ax,) = fig.axes
    assert not lines(ax, "stick-left") and not lines(ax, "stick-right")
    assert len(lines(ax, "path-left")) == len(lines(ax, "path-right")) == 1
    assert "x-y plane" in fig.get_suptitle()


def test_paths_reject_a_system_of_other_arms(shared):
    traj, _ = shared
    system = scenarios.get("planar4-shoulders").system
    with pytest.raises(DimensionError, match="nq = 4"):
        plotting.plot_paths(traj, system=system)


def test_save_figures_writes_pngs_atomically(heavy, tmp_path):
    trajs, system = heavy
    n_open = len(plt.get_fignums())
    paths = plotting.save_figures(trajs, tmp_path / "out", system=system, prefix="cmp_")
    names = sorted(p.name for p in paths)
    assert names == sorted(f"cmp_{n}.png" for n in
                           ("paths", "reach_error", "sync_error", "storage", "joints", "speed"))
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size > 10_000
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == names  # no temp files
    assert len(plt.get_fignums()) == n_open  # nothing left open in pyplot


def test_empty_dict_is_rejected():
    with pytest.raises(DimensionError, match="empty"):
        plotting.plot_joints({})


def test_missing_matplotlib_names_the_extra(monkeypatch, shared):
    traj, _ = shared
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(OptionalDependencyError, match=r'pip install "coopreach\[plot\]"'):
        plotting.plot_reach_errors(traj)


def test_spatial_paths_say_projection_and_times_can_be_given(shared):
    traj, system = shared
    z = np.full((len(traj), 1), 0.2)
    spatial = dataclasses.replace(traj, x_left=np.hstack([traj.x_left, z]),
                                  x_right=np.hstack([traj.x_right, z]), x_d=np.r_[traj.x_d, 0.2])
    fig = plotting.plot_paths(spatial, system=system, instants=[0.0, 1.0])
    (ax,) = fig.axes
    assert "x-y projection" in fig.get_suptitle()
    assert len(lines(ax, "stick-left")) == 2
    assert "t = 0, 1 s" in ax.get_title()
    np.testing.assert_array_equal(lines(ax, "path-left")[0].get_ydata(), traj.x_left[:, 1])


def test_save_figures_without_the_arms_leaves_out_the_speed(heavy, tmp_path):
    """The speed figure needs J(q) v: without ``system`` it is not drawn."""
    trajs, _ = heavy
    paths = plotting.save_figures(trajs["none"], tmp_path)
    assert "speed.png" not in {p.name for p in paths} and len(paths) == 5
