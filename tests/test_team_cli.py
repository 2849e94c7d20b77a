"""``coopreach run`` on a team scenario: its files, its --set parameters, its refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.cli import main
from coopreach.exceptions import OptionError


def test_run_linear_ring_writes_each_arms_arrays(tmp_path, capsys) -> None:
    out = tmp_path / "r"
    assert main(["run", "linear-1dof-ring", "--set", "n_arms=4", "--set", "delay=0.3",
                 "--set", "t_final=2", "--out", str(out), "--no-plots", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "4 arms on a ring graph" in text and "set: n_arms=4, delay=0.3, t_final=2" in text
    folder = out / "linear-1dof-ring"
    data = np.load(folder / "trajectory.npz")
    for i in range(4):
        assert data[f"q_arm{i}"].shape == data[f"v_arm{i}"].shape == (201, 1)
        assert data[f"x_arm{i}"].shape == (201, 2)
    np.testing.assert_array_equal(data["q_arm2"][0], [0.02])  # the fixed start pattern
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["n_arms"] == 4 and summary["settings"] == {"n_arms": 4, "delay": 0.3,
                                                              "t_final": 2}
    assert summary["disagreement_max_rad"] == pytest.approx(0.15)  # |0.1 − (−0.05)|, at t = 0
    assert summary["reach_error_final_m"] == [None] * 4  # no task target
    assert summary["lyapunov_krasovskii_largest_rise_J"] <= 1e-9  # b = 1 > 2 · 0.3
    oracle = summary["oracle"]  # the exact margin beside the run, and the condition's bound
    assert oracle["delay_margin_sync_s"] == pytest.approx(np.pi / (3 * np.sqrt(3)), rel=1e-12)
    assert oracle["delay_condition_bound_s"] == 0.5 and oracle["delay_s"] == 0.3
    assert "delay_margin_sync_s" in text


def test_run_writes_the_team_plot(tmp_path) -> None:
    pytest.importorskip("matplotlib")
    out = tmp_path / "p"
    assert main(["run", "planar2-three-ring", "--t-final", "0.5", "--out", str(out),
                 "--quiet"]) == 0
    assert (out / "planar2-three-ring" / "team.png").stat().st_size > 1000  # bytes: a PNG


@pytest.mark.parametrize(("argv", "message"), [
    (["--set", "n_arms=13"], "takes n_arms from 3 to 12; received 13"),
    (["--set", "n_arms=2"], "takes n_arms from 3 to 12; received 2"),
    (["--set", "lam=0.3"], "lam does not apply to the team scenario 'linear-1dof-ring'"),
    (["--set", "delay=-1"], "delay must be >= 0"),
    (["--set", "Kc=0"], "Kc must be > 0"),
    (["--coupling", "mirror"], "--coupling is one of its edge kinds none, spring, damper"),
    (["--set", "delay=0.6"], "--set enforce_theorem=false"),
])
def test_bad_team_runs_exit_2(tmp_path, capsys, argv, message) -> None:
    out = tmp_path / "bad"
    assert main(["run", "linear-1dof-ring", *argv, "--t-final", "1", "--out", str(out),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (out / "linear-1dof-ring").exists()


def test_team_parameters_are_refused_by_a_pair(tmp_path, capsys) -> None:
    assert main(["run", "planar2-shared-base", "--set", "n_arms=3", "--out",
                 str(tmp_path), "--quiet"]) == 2
    assert "n_arms set a team of arms" in capsys.readouterr().err
    with pytest.raises(OptionError, match="takes n_arms from 3 to 12"):
        scenarios.get("linear-1dof-ring", n_arms=20)
    assert "linear-1dof-ring" in scenarios.names("team")
    assert scenarios.tags("linear-1dof-ring") == ("team",)


def test_a_sweep_of_a_team_runs_it_as_a_team_not_as_a_pair() -> None:
    from coopreach.scenarios.team import TeamScenario
    from coopreach.sweep import SweepSpec

    spec = SweepSpec.from_dict({"sweep": {"scenario": "linear-1dof-ring"},
                                "grid": {"delay": [0.1, 0.2]}})
    sc, coupling, _ = spec.setup(1)  # tests/test_team_sweep.py runs team sweeps
    assert isinstance(sc, TeamScenario) and sc.delay == 0.2 and coupling == "spring"


def test_a_team_run_replaces_its_folder_whole_and_refuses_a_foreign_one(tmp_path, capsys):
    out = tmp_path / "o"
    argv = ["run", "linear-1dof-ring", "--t-final", "0.5", "--out", str(out), "--no-plots",
            "--quiet"]
    assert main(argv) == 0 and main(argv) == 0  # the second run replaces the first
    assert sorted(p.name for p in (out / "linear-1dof-ring").iterdir()) == [
        "summary.json", "trajectory.npz"]
    assert [p.name for p in out.iterdir()] == ["linear-1dof-ring"]  # no temporary left
    (out / "linear-1dof-ring" / "notes.txt").write_text("mine")
    assert main(argv) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert (out / "linear-1dof-ring" / "notes.txt").read_text() == "mine"
