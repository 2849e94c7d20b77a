"""Issue 25, hostile input: one line and exit 2 (or the package's own error), never a traceback.

Each test names its defect (D3 … D21 of the issue). The command line is called in process
(:func:`coopreach.cli.main`), so a refused input costs milliseconds; the few runs simulate the
smallest scenario for 0.05 s.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from coopreach import scenarios
from coopreach._checks import check_positive_definite
from coopreach.cli import main
from coopreach.exceptions import DataFileError, GainError, OptionError, SweepError
from coopreach.results import write_json
from coopreach.scenarios import settings
from coopreach.sweep import SweepSpec, load_spec
from coopreach.trajectory import load_trajectory

SCENARIO = "planar2-shared-base"
"""The smallest scenario (two 2-link arms)."""
HUGE_400 = "1" + "0" * 400
"""An integer of 401 digits: beyond a float (float() raised OverflowError)."""
HUGE_5000 = "1" + "0" * 5000
"""An integer of 5 001 digits: beyond Python's int-string limit of 4 300 digits (ValueError)."""
BASE_SPEC = {"sweep": {"scenario": SCENARIO}, "run": {"t_final": 0.05},
             "grid": {"lam": [0.0, 0.5]}}
"""A valid sweep of two short runs; tests alter one entry."""


def deep(depth: int, inner: str = "1") -> str:
    """``[[…[inner]…]]`` nested ``depth`` deep."""
    return "[" * depth + inner + "]" * depth


def one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture) -> str:
    """Run the command line in process with warnings as errors; return its one error line."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning beside the line fails (D21)
        code = main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert ": error: " in lines[0]
    return lines[0]


def spec_file(tmp_path: Path, suffix: str, text: str) -> Path:
    path = tmp_path / f"spec{suffix}"
    path.write_text(text)
    return path


TOML_HEAD = f'[sweep]\nscenario = "{SCENARIO}"\n[run]\nt_final = 0.05\n[grid]\n'
JSON_HEAD = f'{{"sweep": {{"scenario": "{SCENARIO}"}}, "grid": {{"lam": '


# ---- D3 huge integers --------------------------------------------------------------------
@pytest.mark.parametrize("digits", [HUGE_400, HUGE_5000], ids=["401 digits", "5001 digits"])
def test_d3_a_huge_integer_on_set_is_one_line(digits: str, capsys: pytest.CaptureFixture
                                              ) -> None:
    line = one_line_exit_2(["run", SCENARIO, "--no-plots", "--set", f"lam={digits}"], capsys)
    assert "lam" in line and "1e+12" in line
    assert len(line) < 400, "the 5 000 digits are not repeated in the message"


@pytest.mark.parametrize("suffix, text", [
    (".toml", TOML_HEAD + f"lam = [{HUGE_400}]\n"),
    (".toml", TOML_HEAD + f"lam = [{HUGE_5000}]\n"),
    (".json", JSON_HEAD + f"[{HUGE_400}]}}}}"),
    (".json", JSON_HEAD + f"[{HUGE_5000}]}}}}"),
], ids=["toml 401", "toml 5001", "json 401", "json 5001"])
def test_d3_a_huge_integer_in_a_sweep_file_is_a_sweep_error(tmp_path: Path, suffix: str,
                                                            text: str) -> None:
    with pytest.raises(SweepError, match=r"lam|4300 digits"):
        load_spec(spec_file(tmp_path, suffix, text))


def test_d3_seeds_are_bounded_by_64_bits() -> None:
    with pytest.raises(OptionError, match=r"2\*\*63"):
        settings.parse_assignments([f"encoder_seed={2**63}"])
    assert settings.parse_assignments([f"encoder_seed={2**63 - 1}"])["encoder_seed"] == 2**63 - 1
    with pytest.raises(SweepError, match=r"seed"):
        SweepSpec.from_dict({**BASE_SPEC, "sweep": {"scenario": SCENARIO, "seed": 10**5000}})


# ---- D4 / D11 deep nesting ---------------------------------------------------------------
def test_d4_deep_nesting_on_set_is_one_line(capsys: pytest.CaptureFixture) -> None:
    line = one_line_exit_2(["run", SCENARIO, "--no-plots", "--set", f"Kd={deep(2000)}"],
                           capsys)
    assert "32 deep" in line


def test_nesting_up_to_the_limit_reads_and_is_refused_as_a_value() -> None:
    """32 levels are parsed (and refused by the value check: a gain is a flat list)."""
    assert settings.text_depth(deep(settings.MAX_DEPTH)) == settings.MAX_DEPTH
    with pytest.raises(OptionError, match=r"must be a number"):
        settings.parse_assignments([f"Kd={deep(settings.MAX_DEPTH)}"])
    assert settings.text_depth('"[[[[" [1]') == 1, "brackets inside a string do not count"


@pytest.mark.parametrize("suffix, text", [
    (".toml", TOML_HEAD + f"lam = {deep(3000)}\n"),
    (".json", JSON_HEAD + deep(100_000) + "}}"),
], ids=["toml 3000", "json 100000"])
def test_d4_deep_nesting_in_a_sweep_file_is_a_sweep_error(tmp_path: Path, suffix: str,
                                                         text: str) -> None:
    with pytest.raises(SweepError, match=r"32 deep"):
        load_spec(spec_file(tmp_path, suffix, text))


def test_d4_a_deep_dict_given_to_the_api_is_a_sweep_error() -> None:
    value: Any = 1.0
    for _ in range(5000):
        value = [value]
    with pytest.raises(SweepError, match=r"32 deep"):
        SweepSpec.from_dict({**BASE_SPEC, "grid": {"lam": value}})


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    """The arrays of a 0.05 s run of the smallest scenario, as Trajectory.save writes them."""
    path = tmp_path_factory.mktemp("traj") / "trajectory.npz"
    scenarios.get(SCENARIO).simulate(t_final=0.05).save(path)
    with np.load(path, allow_pickle=False) as npz:
        return dict(npz)


def altered(saved: dict[str, np.ndarray], tmp_path: Path, info_json: str) -> Path:
    """A copy of ``saved`` whose ``info_json`` is ``info_json``."""
    path = tmp_path / "altered.npz"
    np.savez(path, **{**saved, "info_json": np.array(info_json)})
    return path


def with_settings(saved: dict[str, np.ndarray], tmp_path: Path, recorded: Any) -> Path:
    info = json.loads(str(saved["info_json"]))
    info["settings"] = recorded
    return altered(saved, tmp_path, json.dumps(info))


@pytest.mark.parametrize("info_json", ['{"a": ' + deep(100_000) + "}",
                                       '{"a": ' + deep(900) + "}",
                                       '{"a": ' + HUGE_5000 + "}"],
                         ids=["100000 deep", "900 deep", "5001 digits"])
def test_d4_d11_a_deep_or_huge_info_json_is_a_data_file_error(
        saved: dict[str, np.ndarray], tmp_path: Path, info_json: str,
        capsys: pytest.CaptureFixture) -> None:
    path = altered(saved, tmp_path, info_json)
    with pytest.raises(DataFileError, match=r"info_json"):
        load_trajectory(path)
    one_line_exit_2(["view", str(path), "--html", str(tmp_path / "v.html")], capsys)


# ---- D6 / D21 numbers beyond any physical quantity ---------------------------------------
@pytest.mark.parametrize("sets", [
    ["camera=top", "camera_scale_error=1e308"],
    ["x_d_x=1e308"], ["Kp=1e308"], ["q0_perturbation=1e308"], ["Kd=[1, 1e300]"],
], ids=lambda s: " ".join(s))
def test_d6_d21_out_of_range_numbers_are_one_line_without_warnings(
        sets: list[str], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    scenario = "planar2-shoulders" if "camera=top" in sets else SCENARIO
    argv = ["run", scenario, "--no-plots", "--out", str(tmp_path / "out")]
    line = one_line_exit_2(argv + [a for s in sets for a in ("--set", s)], capsys)
    assert "within ±1e+12" in line
    assert not (tmp_path / "out").exists()


def test_the_magnitude_bound_is_inclusive() -> None:
    bound = settings.MAX_MAGNITUDE
    assert settings.parse_assignments([f"lam={bound!r}"])["lam"] == bound
    with pytest.raises(OptionError, match=r"within"):
        settings.parse_assignments([f"lam={math.nextafter(bound, math.inf)!r}"])


def test_d6_camera_scale_error_must_exceed_minus_one() -> None:
    with pytest.raises(OptionError, match=r"> -1"):
        settings.parse_assignments(["camera_scale_error=-1"])


def test_d21_the_definiteness_check_does_not_overflow() -> None:
    """diag(1e308, -1e308): A + Aᵀ overflowed to inf, its eigenvalues were NaN, and it passed."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(GainError, match=r"positive definite"):
            check_positive_definite(np.diag([1e308, -1e308]), "K")
        check_positive_definite(np.diag([1e308, 1e308]), "K")  # positive definite: passes
        with pytest.raises(GainError, match=r"finite"):
            check_positive_definite(np.diag([np.inf, 1.0]), "K")


# ---- D7 / D8 / D9 output paths -----------------------------------------------------------
def write_spec(tmp_path: Path) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(SweepSpec.from_dict(BASE_SPEC).to_toml())
    return path


def test_d7_a_sweep_out_name_too_long_is_one_line(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    line = one_line_exit_2(["sweep", str(write_spec(tmp_path)), "--out",
                            str(tmp_path / ("x" * 300))], capsys)
    assert "too long" in line


def test_d8_resuming_where_results_parquet_is_a_folder_is_refused_before_running(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    spec = write_spec(tmp_path)
    out = tmp_path / "out"
    (out / "results.parquet").mkdir(parents=True)
    (out / "sweep.toml").write_text(spec.read_text())
    line = one_line_exit_2(["sweep", str(spec), "--out", str(out)], capsys)
    assert "results.parquet" in line and "not a file" in line
    assert not (out / "chunks").exists(), "refused before any chunk is computed"


def test_d9_sweep_plot_png_that_is_a_folder_is_one_line(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "chunks").mkdir()
    line = one_line_exit_2(["sweep-plot", str(tmp_path), "--metric", "m", "--x", "lam",
                            "--y", "coupling", "--png", str(tmp_path / "chunks")], capsys)
    assert "is a folder" in line


# ---- D10 recorded settings ---------------------------------------------------------------
@pytest.mark.parametrize("recorded, message", [
    ([1, 2], r"records its settings as \[1, 2\]"),
    ({"lam": "x"}, r"lam .* must be a number"),
    ({"camera": "top", "camera_scale_error": "x"}, r"camera_scale_error .* must be a number"),
    ({"lam": 1e308}, r"within"),
    ({"nonsense": 1}, r"unknown parameter 'nonsense'"),
], ids=["a list", "a string for lam", "a string for a camera error", "1e308", "unknown"])
def test_d10_recorded_settings_are_checked_as_set_values(
        saved: dict[str, np.ndarray], tmp_path: Path, recorded: Any, message: str,
        capsys: pytest.CaptureFixture) -> None:
    import re

    path = with_settings(saved, tmp_path, recorded)
    line = one_line_exit_2(["view", str(path), "--html", str(tmp_path / "v.html")], capsys)
    assert re.search(message, line), line
    assert not (tmp_path / "v.html").exists()


def test_d10_a_file_with_valid_recorded_settings_is_still_viewed(
        saved: dict[str, np.ndarray], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = with_settings(saved, tmp_path, {"lam": 0.3, "Kd": [2.0, 1.0], "method": "DOP853"})
    assert main(["view", str(path), "--html", str(tmp_path / "v.html")]) == 0, \
        capsys.readouterr().err
    assert (tmp_path / "v.html").is_file()


# ---- D13 sweep durations -----------------------------------------------------------------
@pytest.mark.parametrize("change", [
    {"run": {"t_final": 1e-300}},
    {"grid": {"lam": [0.0], "t_final": [1.0, 1e-300]}},
    {"fixed": {"t_final": 0.001}},
], ids=["[run]", "[grid]", "[fixed]"])
def test_d13_a_sweep_duration_below_one_sample_is_refused_as_the_cli_refuses_it(
        change: dict[str, Any]) -> None:
    with pytest.raises(SweepError, match=r"shorter than one output sample"):
        SweepSpec.from_dict({**BASE_SPEC, **change})


def test_d13_random_durations_are_checked_at_their_low_bound() -> None:
    spec = {"sweep": {"scenario": SCENARIO, "mode": "random", "samples": 2},
            "random": {"t_final": {"low": 1e-300, "high": 1.0}}}
    with pytest.raises(SweepError, match=r"\[random\] t_final low"):
        SweepSpec.from_dict(spec)


def test_d13_on_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "s.toml"
    path.write_text(TOML_HEAD.replace("0.05", "1e-300") + "lam = [0.0, 0.5]\n")
    one_line_exit_2(["sweep", str(path), "--out", str(tmp_path / "out")], capsys)
    assert not (tmp_path / "out").exists()


# ---- D16 strict JSON ---------------------------------------------------------------------
def strict_loads(text: str) -> Any:
    """json.loads that refuses NaN, Infinity and -Infinity, as RFC 8259 readers do."""
    def refuse(name: str) -> None:
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


def test_d16_written_json_is_strict_with_null_for_non_finite(tmp_path: Path) -> None:
    payload = {"peak_torque_ratio_left": math.inf, "t": [0.5, math.nan],
               "deep": {"x": -math.inf, "a": np.array([1.0, np.inf]), "s": np.float64("nan")}}
    write_json(tmp_path / "summary.json", payload)
    back = strict_loads((tmp_path / "summary.json").read_text())
    assert back == {"peak_torque_ratio_left": None, "t": [0.5, None],
                    "deep": {"x": None, "a": [1.0, None], "s": None}}


def test_d16_a_trajectory_info_json_is_strict(saved: dict[str, np.ndarray],
                                             tmp_path: Path) -> None:
    traj = load_trajectory(altered(saved, tmp_path, str(saved["info_json"])))
    traj.info["ratio"] = math.inf
    traj.save(tmp_path / "again.npz")
    with np.load(tmp_path / "again.npz", allow_pickle=False) as npz:
        assert strict_loads(str(npz["info_json"]))["ratio"] is None


def test_d16_a_run_summary_is_strict(tmp_path: Path) -> None:
    assert main(["run", SCENARIO, "--no-plots", "--t-final", "0.05", "--out",
                 str(tmp_path)]) == 0
    (folder,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    summary = strict_loads((folder / "summary.json").read_text())
    assert summary["settle_time_0p1mm_left_s"] is None, "not settled in 0.05 s: inf -> null"


def test_a_huge_integer_option_is_one_line(capsys: pytest.CaptureFixture) -> None:
    """--max-frames of 401 digits reached float() in the frame budget (OverflowError)."""
    with pytest.raises(SystemExit) as exit_info:
        main(["view", SCENARIO, "--max-frames", HUGE_400])
    lines = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2
    assert len(lines) == 1 and "2**63 - 1" in lines[0] and len(lines[0]) < 200
