"""``coopreach sweep-plot DIR --metric M --x P [--hue H] --png FILE``: a metric against one
parameter, a line per value of another; bad names exit 2 in one line listing the columns."""

from __future__ import annotations

import pytest

from coopreach.cli import main
from coopreach.sweep import load_results, plot_lines, run_sweep
from tests.sweep_helpers import T_SHORT, InlineExecutor

METRIC = "sync_error_integral_rad_s"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """6 runs: lam in {0, 0.5, 1} x coupling in {none, velocity}, 0.5 s each."""
    out = tmp_path_factory.mktemp("lines") / "sweep"
    spec = {"sweep": {"scenario": "planar2-shoulders"},
            "grid": {"lam": [0.0, 0.5, 1.0], "coupling": ["none", "velocity"]},
            "run": {"t_final": T_SHORT, "chunk_size": 3}}
    res = run_sweep(spec, out, executor=InlineExecutor(), progress=False)
    assert len(res) == 6 and not res.failed.any(), res["error"]
    return out


def test_a_metric_against_one_parameter_a_line_per_hue(folder, tmp_path, capsys):
    png = tmp_path / "lines.png"
    assert main(["sweep-plot", str(folder), "--metric", METRIC, "--x", "lam", "--hue",
                 "coupling", "--png", str(png)]) == 0, capsys.readouterr().err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    fig = plot_lines(folder, METRIC, "lam", hue="coupling")
    (ax,) = fig.axes
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert set(lines) == {"coupling = none", "coupling = velocity"}
    assert list(lines["coupling = none"].get_xdata()) == [0.0, 0.5, 1.0]
    # the values plotted are the rows' own (one run per point)
    res = load_results(folder)
    keep = res["coupling"] == "velocity"
    assert list(lines["coupling = velocity"].get_ydata()) == list(res[METRIC][keep])


def test_without_hue_one_line_to_the_default_file(folder, capsys):
    assert main(["sweep-plot", str(folder), "--metric", METRIC, "--x", "lam", "--where",
                 "coupling=velocity"]) == 0, capsys.readouterr().err
    assert (folder / f"lines-{METRIC}-lam-coupling=velocity.png").is_file()


@pytest.mark.parametrize("args, match", [
    (["--x", "nope"], "unknown x parameter 'nope' in the sweep results; valid: lam, coupling"),
    (["--x", "lam", "--hue", "nope"], "unknown hue parameter 'nope'"),
    (["--x", "lam", "--hue", "lam"], "--x and --hue must be two different parameters"),
    (["--x", "lam", "--hue", "coupling", "--y", "coupling"], "--hue draws lines"),
    (["--x", "lam", "--baseline", "coupling=none"], "--baseline compares heat-map cells"),
])
def test_bad_names_exit_2_in_one_line(folder, tmp_path, capsys, args, match):
    png = tmp_path / "bad.png"
    assert main(["sweep-plot", str(folder), "--metric", METRIC, *args, "--png", str(png)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err, err
    assert not png.exists()


def test_a_bad_metric_lists_the_metric_columns(folder, capsys):
    assert main(["sweep-plot", str(folder), "--metric", "nope", "--x", "lam"]) == 2
    err = capsys.readouterr().err
    assert "unknown metric 'nope'" in err and METRIC in err and err.count("\n") == 1, err
