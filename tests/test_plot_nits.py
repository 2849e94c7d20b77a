"""Plots and words of issue 26 (item 7): one colour per coupling in the synchronisation
errors, labelled by the coupling (not "S = diag(-1, -1)", which the joint coupling is not);
a side view (x-z) for spatial paths, and the target's z in its label; the report's changes
as factors past doubling, and an unchanged maximum said so."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from coopreach import plotting, scenarios  # noqa: E402
from coopreach.exceptions import DimensionError  # noqa: E402
from coopreach.studies.report import _change_words, _maximum_words  # noqa: E402


def lines(ax, gid):
    return [ln for ln in ax.get_lines() if ln.get_gid() == gid]


@pytest.fixture(scope="module")
def panda():
    sc = scenarios.get("panda-pair")
    return {c: sc.simulate(c, t_final=0.5) for c in ("mirror", "joint", "none")}, sc.system


def test_sync_errors_colour_and_name_each_coupling(panda):
    trajs, _ = panda
    fig = plotting.plot_sync_errors(trajs)
    top = fig.axes[0]
    drawn = lines(top, "sync-q")
    assert [ln.get_label() for ln in drawn] == list(trajs)  # before: "S = diag(...) (label)"
    assert len({ln.get_color() for ln in drawn}) == len(trajs)  # before: one purple for all
    assert not {ln.get_color() for ln in drawn} & set(plotting.ARM_COLORS.values())
    assert "measured with S = diag(-1, 1, -1, 1, -1, 1, -1)" in fig.get_suptitle()


def test_spatial_paths_have_a_side_view_with_z(panda, tmp_path):
    trajs, system = panda
    fig = plotting.plot_side_paths(trajs, system=system, instants=2)
    assert len(fig.axes) == len(trajs)
    for ax, traj in zip(fig.axes, trajs.values(), strict=True):
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("x [m]", "z [m]")
        (path,) = lines(ax, "path-left")
        np.testing.assert_array_equal(path.get_ydata(), traj.x_left[:, 2])
    (target,) = lines(fig.axes[0], "target")
    assert target.get_label() == "target x_d = (0.5, 0, 0.4) m"  # before: "(0.5, 0) m"
    names = [p.name for p in plotting.save_figures(trajs["mirror"], tmp_path, system=system)]
    assert names[:2] == ["paths.png", "paths_side.png"]


def test_a_side_view_needs_spatial_arms():
    traj = scenarios.get("planar2-shoulders").simulate(t_final=0.1)
    with pytest.raises(DimensionError, match="k = 3"):
        plotting.plot_side_paths(traj)


def test_report_words_a_large_rise_as_a_factor():
    what = "the synchronisation-error integral"
    assert _change_words(0.0052, 1.0418, what) == f"multiplies {what} by 200"  # was 19934 %
    assert _change_words(1.0, 0.65, what) == f"lowers {what} by 35 %"
    assert _change_words(1.0, 1.4, what) == f"raises {what} by 40 %"
    assert _maximum_words({"sync_error_max_rad": 0.41212}, {"sync_error_max_rad": 0.41209}) \
        == "its maximum unchanged at 0.4121 rad"  # was "from 0.4121 to 0.4121"


def test_paths_state_which_side_of_y_each_arm_works_on():
    """Left is −y on the decks' planar pairs and +y on the robots: every x-y paths figure
    says which (issue 26, item 7)."""
    from coopreach import scenarios
    from coopreach.plotting import plot_paths

    for name, left in (("planar2-shared-base", "−y"), ("panda-pair", "+y")):
        sc = scenarios.get(name)
        traj = sc.simulate(t_final=0.2)
        fig = plot_paths(traj)
        labels = {ln.get_gid(): ln.get_label() for ax in fig.axes for ln in ax.get_lines()}
        assert labels["path-left"] == f"left end-point path ({left} side)", labels
        other = "+y" if left == "−y" else "−y"
        assert labels["path-right"] == f"right end-point path ({other} side)", labels
