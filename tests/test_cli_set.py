"""``coopreach run | view --set NAME=VALUE`` and its one table, shared with the sweep files.

The table and its checks are :mod:`coopreach.scenarios.settings`; these tests check that the
command line and a sweep file give the same scenario for the same names, that a run with
``--set`` is the API run with the same overrides, that ``enforce_theorem=false`` waives a
gain condition and says so, and that each bad input exits 2 with one line and no files.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sweep_helpers import InlineExecutor

from coopreach import scenarios
from coopreach.cli import commands as cli
from coopreach.cli import main
from coopreach.exceptions import OptionError, SweepError, UnknownNameError
from coopreach.scenarios import settings
from coopreach.sweep import PARAMETERS, SweepSpec, load_results, run_sweep
from coopreach.trajectory import load_trajectory

SCENARIO = "planar2-shared-base"
"""The smallest scenario (two 2-link arms)."""
SHORT = ["--t-final", "0.2", "--no-plots"]
"""A run of 21 samples, well under a second."""
SAME = 1e-12
"""The CLI and the API run the same arithmetic: equal to round-off."""


def files_under(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def cli_scenario(name: str, *sets: str) -> tuple[scenarios.Scenario, str, float]:
    """The scenario ``coopreach run NAME --set ...`` simulates (argparse included)."""
    argv = ["run", name]
    for text in sets:
        argv += ["--set", text]
    args = cli.build_parser().parse_args(argv)
    run = cli._configure(scenarios.get(name), args)
    return run.scenario, run.coupling, run.t_final


def same_fields(a: scenarios.Scenario, b: scenarios.Scenario) -> None:
    for f in fields(scenarios.Scenario):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "build_system":
            continue
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=f.name)
        else:
            assert x == y, f.name


# ---- the run matches the API ---------------------------------------------------------------
def test_a_run_with_set_ends_where_the_api_run_with_the_same_overrides_ends(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["run", SCENARIO, "--set", "lam=0.3", "--set", "Kd=[2,1]", *SHORT,
                 "--out", str(tmp_path)]) == 0
    folder = tmp_path / SCENARIO
    saved = load_trajectory(folder / "trajectory.npz")
    api = scenarios.get(SCENARIO, lam=0.3, Kd=np.array([2.0, 1.0])).simulate(t_final=0.2)
    for key in ("q_left", "q_right", "v_left", "v_right", "x_left", "x_right"):
        np.testing.assert_allclose(getattr(saved, key)[-1], getattr(api, key)[-1],
                                   rtol=SAME, atol=SAME)
    np.testing.assert_allclose(saved.t[-1], 0.2)
    recorded = {"lam": 0.3, "Kd": [2.0, 1.0]}
    assert saved.info["settings"] == recorded
    assert json.loads((folder / "summary.json").read_text())["settings"] == recorded
    assert "set: lam=0.3, Kd=[2.0, 1.0]" in capsys.readouterr().out


def test_a_run_without_set_records_no_settings(tmp_path: Path) -> None:
    assert main(["run", SCENARIO, *SHORT, "--out", str(tmp_path)]) == 0
    assert json.loads((tmp_path / SCENARIO / "summary.json").read_text())["settings"] == {}


# ---- one table: a sweep file and --set give the same scenario ------------------------------
SHARED = {"lam": 0.3, "Kd": [2.0, 1.0], "Lambda": 3.0, "left_mass_scale": 2.0,
          "x_d_x": 0.1, "delay": 0.05, "delay_profile": "sine", "delay_amplitude": 0.01,
          "delay_omega": 2.0, "delay_seed": 3, "delay_modulation": True, "coupling": "velocity",
          "q0_perturbation": 0.01, "t_final": 0.3}
"""Every kind of parameter: numbers, a gain list, a choice, an int, a bool, a random offset."""


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value).replace(" ", "")


@pytest.mark.parametrize("name, values", [
    (SCENARIO, SHARED),
    ("panda-pair", {"Kp": [60.0, 60.0, 50.0], "Kd_scale": 1.5, "lam": 0.2,
                    "delay_left": 0.01, "delay_right": 0.02, "x_d_z": 0.6,
                    "right_mass_scale": 0.5}),
])
def test_a_sweep_file_and_set_give_the_same_scenario(name: str, values: dict) -> None:
    spec = SweepSpec.from_dict({"sweep": {"scenario": name},
                                "grid": {"lam": [values["lam"]]},
                                "fixed": {k: v for k, v in values.items() if k != "lam"}})
    from_file = spec.setup(0)
    from_cli = cli_scenario(name, *(f"{k}={_text(v)}" for k, v in values.items()))
    same_fields(from_file[0], from_cli[0])
    assert from_file[1:] == from_cli[1:]
    base = scenarios.get(name)
    if "delay" in values:
        assert from_cli[0].delay_left == from_cli[0].delay_right == values["delay"]
        assert from_cli[0].delay_modulation is True and from_cli[0].delay_seed == 3
        assert not np.array_equal(from_cli[0].q0_left, base.q0_left)  # seeded offsets
    else:
        np.testing.assert_array_equal(from_cli[0].Kd, 1.5 * np.asarray(base.Kd))
        assert from_cli[0].Kp.shape == (3,) and from_cli[0].x_d[2] == 0.6


def test_values_parse_like_toml() -> None:
    got = settings.parse_assignments(["coupling=velocity", 'delay_profile="jitter"',
                                      "delay_modulation=false", "Kd=[2, 1.5]", "lam=1",
                                      "enforce_theorem=false", "method=RK45"])
    assert got == {"coupling": "velocity", "delay_profile": "jitter",
                   "delay_modulation": False, "Kd": [2.0, 1.5], "lam": 1.0,
                   "enforce_theorem": False, "method": "RK45"}
    assert isinstance(got["lam"], float)


def test_the_sweep_reads_the_same_table() -> None:
    assert PARAMETERS is settings.PARAMETERS
    for name in ("delay", "delay_left", "delay_right", "delay_profile", "Kd_right"):
        assert name in PARAMETERS


# ---- enforce_theorem ------------------------------------------------------------------------
def test_enforce_theorem_false_runs_a_mismatched_pair_and_records_it(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """K_pL λ ≠ K_pR λ (a right stiffness of its own) violates the spring's condition."""
    before = files_under(tmp_path)
    assert main(["run", SCENARIO, "--set", "Kp_right=30", *SHORT, "--out",
                 str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "the theorem needs K_pL λ_LR = K_pR λ_RL" in err
    assert "pass --set enforce_theorem=false" in err
    assert files_under(tmp_path) == before
    assert main(["run", SCENARIO, "--set", "Kp_right=30", "--set", "enforce_theorem=false",
                 *SHORT, "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / SCENARIO / "summary.json").read_text())
    assert summary["proof_applies"] is False
    assert summary["settings"] == {"Kp_right": 30.0, "enforce_theorem": False}
    assert "the stability proof does not apply" in capsys.readouterr().out


def test_the_sweep_run_table_takes_the_same_run_settings() -> None:
    spec = SweepSpec.from_dict({"sweep": {"scenario": SCENARIO}, "grid": {"Kp_right": [30.0]},
                                "run": {"enforce_theorem": False, "method": "RK45",
                                        "rtol": 1e-6}})
    assert spec.simulate_kwargs() == {"dt_out": 0.01, "method": "RK45", "rtol": 1e-6,
                                      "enforce_theorem": False}
    with pytest.raises(SweepError, match=r"\[run\] method must be one of DOP853, .*; "
                                         r"received 'RK99'"):
        SweepSpec.from_dict({"sweep": {"scenario": SCENARIO}, "grid": {"lam": [0.1]},
                             "run": {"method": "RK99"}})


# ---- bad input: exit 2, one line, nothing written -------------------------------------------
BAD = [
    (["lamda=0.3"], r"unknown parameter 'lamda' in --set lamda=0.3 \(did you mean 'lam'\?\); "
                    r"settable: Kp, Kd, .*saturate, camera, .*camera_prediction, "
                    r"enforce_theorem, method"),
    (["lam0.3"], r"--set 'lam0.3' is not of the form NAME=VALUE, e.g. --set lam=0.3"),
    (["=0.3"], r"--set '=0.3' is not of the form NAME=VALUE"),
    (["lam=abc"], r"lam in --set lam=abc must be a number; received 'abc'"),
    (["Kd=[2,1"], r"cannot read the value '\[2,1' of --set Kd=\[2,1; expected a TOML value"),
    (["lam="], r"cannot read the value '' of --set lam="),
    (["left_mass_scale=-1"], r"left_mass_scale must be > 0 \(it multiplies every link's mass "
                             r"and inertia\); received -1 in --set left_mass_scale=-1"),
    (["delay=-0.1"], r"delay must be >= 0 \(a delay in seconds\); received -0.1"),
    (["delay_left=inf"], r"delay_left in --set delay_left=inf must be finite; received inf"),
    (["delay_rate_max=1"], r"delay_rate_max must be in \[0, 1\) .*received 1"),
    (["delay_profile=square"], r"delay_profile 'square' in --set delay_profile=square is "
                               r"unknown; profiles: constant, sine, jitter"),
    (["delay_seed=1.5"], r"delay_seed in --set delay_seed=1.5 must be an integer >= 0"),
    (["delay_modulation=yes"], r"delay_modulation in --set delay_modulation=yes must be true "
                               r"or false; received 'yes'"),
    (["enforce_theorem=maybe"], r"--set enforce_theorem must be true or false; received "
                                r"'maybe'"),
    (["rtol=0"], r"--set rtol must be > 0; received 0.0"),
    (["coupling=spring"], r"coupling 'spring' in --set coupling=spring is unknown; couplings: "
                          r"none, joint"),
    (["lam=0.3", "lam=0.4"], r"lam is set twice \(--set lam=0.3 and --set lam=0.4\); give it "
                             r"once"),
    (["delay=0.1", "delay_right=0.2"], r"give delay or delay_right, not both \(delay sets "
                                       r"delay_left and delay_right\)"),
    (["Kd=2", "Kd_scale=2"], r"give Kd or Kd_scale, not both"),
    (["x_d_z=0.1"], r"x_d_z needs a spatial target; scenario 'planar2-shared-base' has a 2-D"),
    (["Kd=[2,1,1]"], r"Kd \(joint damping\) has shape \(3,\), expected \(2, 2\)"),
    (["t_final=0.2"], r"--t-final and --set t_final both set t_final; give one"),
]


@pytest.mark.parametrize("sets, message", BAD, ids=[" ".join(s) for s, _ in BAD])
def test_bad_set_exits_2_with_one_line_and_writes_nothing(
        sets: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    argv = ["run", SCENARIO, *[a for s in sets for a in ("--set", s)], *SHORT, "--out",
            str(out)]
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, captured.err
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("coopreach run: error: ")
    assert re.search(message, lines[0]), lines[0]
    assert captured.out == ""
    assert not os.path.lexists(out), "bad input leaves nothing in --out"


def test_set_on_a_trajectory_file_is_refused(tmp_path: Path,
                                             capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "trajectory.npz"
    scenarios.get(SCENARIO).simulate(t_final=0.1).save(path)
    assert main(["view", str(path), "--set", "lam=0.3"]) == 2
    assert "--set applies to a scenario run" in capsys.readouterr().err


def test_x_d_on_a_joint_law_scenario_is_refused_clearly() -> None:
    joint = replace(scenarios.get(SCENARIO), law="joint")
    with pytest.raises(OptionError, match=r"x_d_x set the task target x_d of the reaching "
                                          r"law; scenario 'planar2-shared-base' uses the "
                                          r"'joint' law, which has none"):
        settings.check_together(["x_d_x", "lam"], joint)


def test_unknown_names_are_lookup_errors() -> None:
    with pytest.raises(UnknownNameError, match=r"did you mean 'delay'\?"):
        settings.parse_assignments(["dealy=0.1"])
    assert issubclass(UnknownNameError, LookupError)


# ---- the sweep carries the new parameters ---------------------------------------------------
def test_a_sweep_over_delays_writes_and_rereads_its_columns(tmp_path: Path) -> None:
    raw = {"sweep": {"scenario": SCENARIO},
           "grid": {"delay": [0.0, 0.01]},
           "fixed": {"delay_profile": "constant", "delay_modulation": False, "delay_seed": 2},
           "run": {"t_final": 0.1}}
    spec = SweepSpec.from_dict(raw)
    assert SweepSpec.from_dict(json.loads(json.dumps(spec.to_dict()))).sha256 == spec.sha256
    assert "delay_profile" in spec.text_columns
    run_sweep(raw, tmp_path, executor=InlineExecutor(), progress=False)
    rows = load_results(tmp_path).rows()
    assert [r["delay"] for r in rows] == [0.0, 0.01]
    assert {r["delay_profile"] for r in rows} == {"constant"}
    run_sweep(raw, tmp_path, executor=InlineExecutor(), progress=False)  # resumes: tables ok


@pytest.mark.parametrize("random, message", [
    ({"delay_profile": {"low": 0, "high": 1}}, r"delay_profile takes \{choices = \[...\]\} only"),
    ({"delay": {"mean": 0.1, "std": 0.1}}, r"delay must stay >= 0, which a normal"),
    ({"delay_rate_max": {"low": 0.0, "high": 1.0}}, r"delay_rate_max must be in \[0, 1\)"),
])
def test_sweep_distributions_of_the_new_parameters_are_checked(random: dict,
                                                                message: str) -> None:
    with pytest.raises(SweepError, match=message):
        SweepSpec.from_dict({"sweep": {"scenario": SCENARIO, "mode": "random", "samples": 2},
                             "random": random})


# ---- help ------------------------------------------------------------------------------------
def test_help_and_list_name_every_parameter(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--set NAME=VALUE" in text
    for name in [*settings.PARAMETERS, *settings.RUN_SETTINGS]:
        assert re.search(rf"\b{name}\b", text), name
    assert main(["list", "--parameters"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for name, meaning in [*settings.PARAMETERS.items(), *settings.RUN_SETTINGS.items()]:
        assert f"  {name:18s} {meaning}" in lines
