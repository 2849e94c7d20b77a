"""The command line: list, run, reproduce; bad input exits 2 with one line and no files."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coopreach import load_trajectory, scenarios
from coopreach.cli import main


def test_list_names_every_scenario_with_its_source(capsys: pytest.CaptureFixture) -> None:
    assert main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    from coopreach.scenarios.carry import names as carry_names

    assert len(out) == (len(scenarios.names()) + len(carry_names())  # carrying ones, then
                        + len(scenarios.names("team")))  # the teams last
    for name, line in zip(scenarios.names(), out, strict=False):
        source = scenarios.get(name).source.split(" (")[0]
        assert line.startswith(name) and f"[{source}]" in line


def test_run_writes_trajectory_summary_and_plots(tmp_path: Path, capsys) -> None:
    assert main(["run", "planar2-shoulders-heavy-left", "--t-final", "1", "--out",
                 str(tmp_path)]) == 0
    folder = tmp_path / "planar2-shoulders-heavy-left"
    traj = np.load(folder / "trajectory.npz")
    N = 101  # 1 s sampled every 10 ms, both ends included
    assert traj["t"].shape == (N,)
    for key, width in (("q_left", 2), ("q_right", 2), ("v_left", 2), ("v_right", 2),
                       ("x_left", 2), ("x_right", 2)):
        assert traj[key].shape == (N, width)
    assert traj["x_d"].shape == (2,) and traj["storage"].shape == (N,)
    summary = json.loads((folder / "summary.json").read_text())
    for key in ("final_error_left_m", "settle_time_1mm_left_s", "sync_error_integral_rad_s",
                "power_balance_residual_max_J"):
        assert key in summary
    pytest.importorskip("matplotlib")
    assert sorted(p.name for p in folder.glob("*.png"))
    assert "final_error_left_m" in capsys.readouterr().out


def test_non_default_coupling_goes_in_the_folder_name(tmp_path: Path) -> None:
    assert main(["run", "planar2-shoulders", "--coupling", "none", "--t-final", "0.2",
                 "--out", str(tmp_path), "--no-plots"]) == 0
    traj = load_trajectory(tmp_path / "planar2-shoulders-none" / "trajectory.npz")
    assert traj.info["coupling_label"] == "none"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", "nope"], "registered: \\['planar2-shared-base'"),
        (["run", "planar2-shoulders", "--coupling", "spring!"], "couplings: none, joint"),
        (["run", "planar2-shoulders", "--t-final", "-1"], "expected a number of seconds > 0"),
        (["run", "planar2-shoulders", "--t-final", "soon"], "expected a number of seconds > 0"),
        (["run", "planar2-shoulders", "--out", "/proc/coopreach"], "not writable"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, message, tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "coopreach", *argv], capture_output=True,
                          text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    import re

    assert re.search(message, lines[0])
    assert not any(tmp_path.iterdir()), "bad input leaves no files"


def test_failed_run_leaves_no_folder(tmp_path: Path, monkeypatch) -> None:
    from coopreach.results import run_folder as results

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(results, "save_plots", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        main(["run", "planar2-shoulders", "--t-final", "0.1", "--out", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_reproduce_writes_a_report_with_tables(tmp_path: Path) -> None:
    """Every experiment and carrying run, without figures (they are most of the time; the
    next test draws one experiment's)."""
    assert main(["reproduce", "--out", str(tmp_path), "--t-final", "1", "--no-plots"]) == 0
    report = (tmp_path / "report.md").read_text()
    assert report.count("| coupling |") >= 5
    assert "synchronisation-error integral" in report and "mirror-symmetric" in report
    assert "## Carrying together" in report and "| `talos-carry` |" in report
    assert "![" not in report and not list(tmp_path.rglob("*.png"))
    assert len(list(tmp_path.rglob("trajectory.npz"))) >= 21  # every run's folder


def test_reproduce_links_the_figures_it_draws(tmp_path: Path) -> None:
    """One experiment with its figures: every image the report links is a PNG it wrote."""
    pytest.importorskip("matplotlib")
    import dataclasses

    from coopreach.studies.report import EXPERIMENTS, reproduce

    two = dataclasses.replace(EXPERIMENTS[0], couplings=EXPERIMENTS[0].couplings[:2])
    report = reproduce(tmp_path, t_final=0.2, experiments=(two,)).read_text()
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", report)
    assert len(links) >= 6
    assert all((tmp_path / link).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for link in links)


def test_out_may_be_a_link_to_a_folder_and_a_rerun_replaces_the_run(tmp_path: Path) -> None:
    """A link to a folder is a fine --out; rerunning replaces the run folder whole and leaves
    no temporary or previous folder next to it."""
    import os

    real = tmp_path / "real"
    real.mkdir()
    os.symlink(real, tmp_path / "link")
    argv = ["run", "planar2-shoulders", "--no-plots", "--out", str(tmp_path / "link")]
    assert main([*argv, "--t-final", "0.1"]) == 0
    assert main([*argv, "--t-final", "0.2"]) == 0
    assert len(load_trajectory(real / "planar2-shoulders" / "trajectory.npz")) == 21
    assert sorted(p.name for p in real.iterdir()) == ["planar2-shoulders"]
