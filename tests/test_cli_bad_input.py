"""Bad input of ``coopreach view | run | reproduce``: exit 2, one line on stderr, no files.

Each case builds its input in a fresh folder, runs :func:`coopreach.cli.commands` in-process
(an uncaught exception fails the test: that is the traceback a user would see), and checks
the status, the single line and its text, and that the folder is exactly as before.
"""

from __future__ import annotations

import io
import json
import os
import pickle
import re
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.cli import main

SCENARIO = "planar2-shared-base"
"""The smallest scenario (two 2-link arms): every good file below is one of its runs."""


@pytest.fixture(scope="module")
def good_npz(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real trajectory file: 0.5 s of the scenario, 51 samples."""
    path = tmp_path_factory.mktemp("good") / "trajectory.npz"
    scenarios.get(SCENARIO).simulate(t_final=0.5).save(path)
    return path


def arrays_of(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def snapshot(folder: Path) -> dict[str, tuple[int, bytes | None]]:
    """Every path under ``folder`` with its mode and (for files) its bytes."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            p = Path(root) / name
            st = os.lstat(p)
            content = p.read_bytes() if p.is_file() and not p.is_symlink() else None
            out[str(p.relative_to(folder))] = (st.st_mode, content)
    return out


def run_bad(argv: list[str], folder: Path, capsys: pytest.CaptureFixture, pattern: str) -> str:
    """Run ``coopreach ARGV``; assert exit 2, one stderr line matching ``pattern``, no files."""
    before = snapshot(folder)
    capsys.readouterr()
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, captured.err
    assert len(lines) == 1, captured.err
    assert re.search(pattern, lines[0]), lines[0]
    assert captured.out == ""
    assert snapshot(folder) == before, "bad input leaves no files and changes none"
    return lines[0]


# ---- view: trajectory files --------------------------------------------------------------
def _npz(d: Path, arrays: dict[str, np.ndarray], name: str = "bad.npz") -> Path:
    np.savez(d / name, **arrays)
    return d / name


def _changed(good: Path, **changes: np.ndarray | None) -> dict[str, np.ndarray]:
    arrays = arrays_of(good)
    for key, value in changes.items():
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    return arrays


def _write(d: Path, data: bytes) -> Path:
    (d / "bad.npz").write_bytes(data)
    return d / "bad.npz"


def _flipped(good: Path) -> bytes:
    data = bytearray(good.read_bytes())
    for i in np.random.default_rng(1).integers(200, len(data) - 200, 40):  # seeded
        data[i] ^= 0xFF
    return bytes(data)


def _huge_header(d: Path, good: Path) -> Path:
    """A zip whose 't' header declares 10^10 samples (75 GiB) with 64 bytes behind it."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (10_000_000_000,)})
    with zipfile.ZipFile(d / "bad.npz", "w") as zf:
        zf.writestr("t.npy", header.getvalue() + b"\0" * 64)
    return d / "bad.npz"


def _shifted(good: Path, key: str, i: int, value: float) -> np.ndarray:
    arr = arrays_of(good)[key].copy()
    arr[i] = value
    return arr


FILE_CASES: dict[str, tuple[Callable[[Path, Path], Path], str]] = {
    "empty": (lambda d, g: _write(d, b""), r"is empty \(0 bytes\); expected a \.npz"),
    "truncated": (lambda d, g: _write(d, g.read_bytes()[: g.stat().st_size // 2]),
                  r"is truncated or corrupted: not a readable zip archive"),
    "random bytes": (lambda d, g: _write(d, np.random.default_rng(0).bytes(5000)),
                     r"is not a \.npz \(zip\) archive: it starts with"),
    "corrupted member": (lambda d, g: _write(d, _flipped(g)), r"is truncated or corrupted"),
    "pickle file": (lambda d, g: _write(d, pickle.dumps({"t": [0.0, 1.0]})),
                    r"not a \.npz \(zip\) archive.*pickles are never loaded"),
    "npy file": (lambda d, g: (np.save(d / "a.npy", np.arange(3.0)),
                               _write(d, (d / "a.npy").read_bytes()))[1],
                 r"is a single \.npy array, not a \.npz archive"),
    "key-less": (lambda d, g: _npz(d, {}), r"lacks \['t'\]; it holds no arrays"),
    "pickled array": (lambda d, g: _npz(d, _changed(g, t=np.array([{"a": 1}], dtype=object))),
                      r"holds array 't' of Python objects \(dtype object\).*never loads pickles"),
    "t 2-D": (lambda d, g: _npz(d, _changed(g, t=arrays_of(g)["t"][:, None])),
              r"has 't' of shape \(51, 1\), expected \(N,\)"),
    "q rows": (lambda d, g: _npz(d, _changed(g, q_left=arrays_of(g)["q_left"][:-3])),
               r"has 'q_left' of shape \(48, 2\), expected \(51, nq\)"),
    "x rows": (lambda d, g: _npz(d, _changed(g, x_left=arrays_of(g)["x_left"][:-1])),
               r"has 'x_left' of shape \(50, 2\), expected \(51, k\)"),
    "q stacked": (lambda d, g: _npz(d, _changed(g, q=arrays_of(g)["q"][:, :3])),
                  r"has 'q' of shape \(51, 3\), expected \(51, 4\)"),
    "t strings": (lambda d, g: _npz(d, _changed(g, t=np.array(["a"] * 51))),
                  r"has 't' of dtype <U1, expected real numbers"),
    "t complex": (lambda d, g: _npz(d, _changed(g, t=arrays_of(g)["t"] + 1j)),
                  r"has 't' of dtype complex128, expected real numbers"),
    "v NaN": (lambda d, g: _npz(d, _changed(g, v_left=_shifted(g, "v_left", 10, np.nan))),
              r"2 non-finite values in 'v_left' \(the first, at index \(10, 0\), is nan\)"),
    "t inf": (lambda d, g: _npz(d, _changed(g, t=_shifted(g, "t", 50, np.inf))),
              r"1 non-finite value in 't' \(the first, at index 50, is inf\)"),
    "t decreasing": (lambda d, g: _npz(d, _changed(g, t=arrays_of(g)["t"][::-1].copy())),
                     r"sample times that do not increase: t\[0\] = 0\.5 s"),
    "t repeated": (lambda d, g: _npz(d, _changed(g, t=_shifted(g, "t", 5, 0.04))),
                   r"do not increase: t\[4\] = 0\.04 s, t\[5\] = 0\.04 s"),
    "declared 10^10 samples": (lambda d, g: _huge_header(d, g),
                               r"holds 10,000,000,000 samples, above the budget of 10,000,000.*"
                               r"COOPREACH_MAX_SAMPLES"),
    "info not JSON": (lambda d, g: _npz(d, _changed(g, info_json=np.array("{oops"))),
                      r"has 'info_json' that is not JSON"),
    "info a list": (lambda d, g: _npz(d, _changed(g, info_json=np.array("[1, 2]"))),
                    r"has 'info_json' holding a list, expected a JSON object"),
    "scenario numbers": (lambda d, g: _npz(d, _changed(g, scenario=np.arange(3.0))),
                         r"has 'scenario' of shape \(3,\) and dtype float64, expected one str"),
    "other scenario": (lambda d, g: _npz(d, _changed(g, scenario=np.array("planar4-shoulders"))),
                       r"q of shape \(51, 4\); expected \(N,\) and \(N, 8\)"),
    "missing": (lambda d, g: d / "nope.npz", r"'.*nope\.npz' does not exist"),
    "folder": (lambda d, g: (d / "dir.npz").mkdir() or d / "dir.npz",
               r"is a folder, not a \.npz file"),
    "dangling link": (lambda d, g: os.symlink(d / "gone.npz", d / "link.npz") or d / "link.npz",
                      r"is a symbolic link to a missing file"),
}


@pytest.mark.parametrize("case", list(FILE_CASES))
def test_view_refuses_a_bad_trajectory_file(case, good_npz, tmp_path, capsys):
    """Each bad file: one line naming what was found and what is expected, exit 2."""
    build, pattern = FILE_CASES[case]
    path = build(tmp_path, good_npz)
    run_bad(["view", str(path), "--html", str(tmp_path / "out" / "replay.html")], tmp_path,
            capsys, r"^coopreach view: error: .*" + pattern)


def test_view_of_a_1e12_s_trajectory_refuses_at_once(good_npz, tmp_path):
    """t up to 10¹² s would be 3·10¹³ frames at 30 fps (today: hangs); the frame budget
    refuses it before drawing. A subprocess, so that a hang is a timeout, not a stuck run."""
    path = _npz(tmp_path, _changed(good_npz, t=np.linspace(0.0, 1e12, 51)))
    proc = subprocess.run([sys.executable, "-m", "coopreach", "view", str(path), "--html",
                           str(tmp_path / "x.html")], capture_output=True, text=True,
                          timeout=60)  # 60 s: the refusal takes ~2 s of imports
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert re.search(r"takes 30,000,000,000,001 frames, above the budget of 18,000; raise the "
                     r"speed \(--speed\).*COOPREACH_MAX_FRAMES", lines[0])
    assert not (tmp_path / "x.html").exists()


def test_view_max_frames_and_speed_bound_the_replay(good_npz, tmp_path, capsys):
    """0.5 s at 30 fps is 16 frames: --max-frames 10 refuses it, --speed 2 (8 frames) fits."""
    run_bad(["view", str(good_npz), "--max-frames", "10", "--html", str(tmp_path / "x.html")],
            tmp_path, capsys, r"takes 16 frames, above the budget of 10")
    pytest.importorskip("meshcat")
    assert main(["view", str(good_npz), "--max-frames", "10", "--speed", "2", "--html",
                 str(tmp_path / "x.html")]) == 0
    assert (tmp_path / "x.html").is_file()


# ---- view: output paths and scenario runs --------------------------------------------------
def _file(d: Path, name: str = "f") -> Path:
    (d / name).write_text("not a folder")
    return d / name


VIEW_CASES: dict[str, tuple[Callable[[Path], list[str]], str]] = {
    "html is a folder": (lambda d: ["--html", str((d / "x.html").mkdir() or d / "x.html")],
                         r"--html '.*x\.html' is a folder; pass the path of an \.html file"),
    "html under a file": (lambda d: ["--html", str(_file(d) / "x.html")],
                          r"cannot write --html .*'.*/f' is a file"),
    "html in /proc": (lambda d: ["--html", "/proc/coopreach/x.html"], r"is not writable"),
}


@pytest.mark.parametrize("case", list(VIEW_CASES))
def test_view_refuses_a_bad_html_path(case, good_npz, tmp_path, capsys):
    build, pattern = VIEW_CASES[case]
    run_bad(["view", str(good_npz), *build(tmp_path)], tmp_path, capsys, pattern)


@pytest.mark.parametrize("t_final, pattern", [
    ("1e12", r"needs 100,000,000,000,001 output samples .* above the budget of 10,000,000 "
             r"samples; .*COOPREACH_MAX_SAMPLES"),
    ("1e-300", r"--t-final = 1e-300 s is shorter than one output sample \(--dt-out = 0\.01 s\)"),
])
def test_view_of_a_scenario_checks_the_run_first(t_final, pattern, tmp_path, capsys):
    run_bad(["view", SCENARIO, "--t-final", t_final, "--html", str(tmp_path / "x.html")],
            tmp_path, capsys, pattern)


# ---- run: output paths ---------------------------------------------------------------------
RUN = ["run", SCENARIO, "--t-final", "0.1", "--no-plots", "--out"]


def _link(d: Path, target: Path, name: str = "link") -> Path:
    os.symlink(target, d / name)
    return d / name


def _run_folder(d: Path) -> Path:
    (d / "out").mkdir(exist_ok=True)
    return d / "out" / SCENARIO


def _outside(d: Path) -> Path:
    """``out/NAME`` is a link to a folder outside holding a precious file."""
    (d / "elsewhere").mkdir()
    (d / "elsewhere" / "precious.txt").write_text("years of work")
    os.symlink(d / "elsewhere", _run_folder(d))
    return d / "out"


def _loop(d: Path) -> Path:
    os.symlink(d / "b", d / "a")
    os.symlink(d / "a", d / "b")
    return d / "a"


OUT_CASES: dict[str, tuple[Callable[[Path], Path | str], str]] = {
    "out is a file": (lambda d: _file(d), r"output folder '.*/f' is a file, not a folder"),
    "out under a file": (lambda d: _file(d) / "sub",
                         r"cannot create output folder '.*/f/sub': '.*/f' is a file"),
    "out links to a file": (lambda d: _link(d, _file(d)),
                            r"'.*/link' is a file \(a symbolic link to '.*/f'\), not a folder"),
    "out dangling link": (lambda d: _link(d, d / "missing"),
                          r"is a symbolic link to '.*/missing', which does not exist"),
    "out link loop": (_loop, r"output folder '.*/a' is a symbolic link loop"),
    "out in /proc": (lambda d: "/proc/coopreach", r"output folder '/proc/coopreach' is not "
                                                  r"writable"),
    "out is /dev/null": (lambda d: "/dev/null", r"'/dev/null' is a file, not a folder"),
    "out name too long": (lambda d: d / "a" / ("x" * 300) / "b",
                          r"the name 'x{20}'\.\.\. has 300 bytes, more than the 255 allowed"),
    "run folder is a file": (lambda d: (_run_folder(d).write_text("x"), d / "out")[1],
                             r"run folder '.*/out/planar2-shared-base' is a file"),
    "run folder links outside": (_outside, r"run folder '.*' is a symbolic link to '.*/"
                                           r"elsewhere'; .*will neither follow nor delete"),
    "run folder dangling link": (lambda d: (os.symlink(d / "gone", _run_folder(d)),
                                            d / "out")[1], r"is a symbolic link to '.*/gone'"),
    "trajectory.npz is a folder": (
        lambda d: ((_run_folder(d) / "trajectory.npz").mkdir(parents=True), d / "out")[1],
        r"holds 'trajectory\.npz' \(folder\), which coopreach does not write there"),
    "foreign file in run folder": (
        lambda d: (_run_folder(d).mkdir(), (_run_folder(d) / "thesis.tex").write_text("x"),
                   d / "out")[2], r"holds 'thesis\.tex' \(file\).*replaces a run folder whole"),
}


@pytest.mark.parametrize("case", list(OUT_CASES))
def test_run_refuses_a_bad_output_path(case, tmp_path, capsys):
    """One line, exit 2, and nothing created, followed or deleted."""
    build, pattern = OUT_CASES[case]
    out = build(tmp_path)
    run_bad([*RUN, str(out)], tmp_path, capsys, r"^coopreach run: error: .*" + pattern)


@pytest.mark.parametrize("argv, pattern", [
    (["--t-final", "1e-300"], r"--t-final = 1e-300 s is shorter than one output sample"),
    (["--t-final", "0.001"], r"--t-final = 0\.001 s is shorter than one output sample "
                             r"\(--dt-out = 0\.01 s\)"),
    (["--t-final", "1", "--dt-out", "1e300"], r"shorter than one output sample"),
    (["--t-final", "1e12"], r"a run of 1e\+12 s sampled every 0\.01 s needs "
                            r"100,000,000,000,001 output samples \(2\.69e\+04 TiB\), above the "
                            r"budget of 10,000,000 samples.*COOPREACH_MAX_SAMPLES"),
    (["--t-final", "1e308"], r"more output samples than a float can count"),
    (["--dt-out", "1e-9"], r"a run of 60 s sampled every 1e-09 s needs 60,000,000,001 output "
                           r"samples"),
    (["--dt-out", "1e-320"], r"more output samples than a float can count"),
])
def test_run_refuses_a_run_too_short_or_too_large(argv, pattern, tmp_path, capsys):
    """Checked before the simulation starts: no MemoryError, no one-sample run, no folder."""
    run_bad(["run", SCENARIO, *argv, "--out", str(tmp_path / "out")], tmp_path, capsys,
            pattern)


def test_samples_budget_is_raised_by_the_environment(tmp_path, capsys, monkeypatch):
    """COOPREACH_MAX_SAMPLES lowers (or raises) the cap: 0.2 s at 10 ms is 21 samples."""
    monkeypatch.setenv("COOPREACH_MAX_SAMPLES", "20")
    run_bad([*RUN[:2], "--t-final", "0.2", "--no-plots", "--out", str(tmp_path / "out")],
            tmp_path, capsys, r"needs 21 output samples .* above the budget of 20 samples")
    monkeypatch.setenv("COOPREACH_MAX_SAMPLES", "21")
    assert main([*RUN[:2], "--t-final", "0.2", "--no-plots", "--out",
                 str(tmp_path / "out")]) == 0
    assert json.loads((tmp_path / "out" / SCENARIO / "summary.json").read_text())[
        "t_final_s"] == 0.2


def test_a_link_to_a_folder_outside_is_left_alone(tmp_path, capsys):
    """The folder a run-folder link points to keeps its files (coopreach never follows it)."""
    out = _outside(tmp_path)
    run_bad([*RUN, str(out)], tmp_path, capsys, r"symbolic link")
    assert (tmp_path / "elsewhere" / "precious.txt").read_text() == "years of work"


# ---- reproduce -------------------------------------------------------------------------------
REPRODUCE_CASES: dict[str, tuple[Callable[[Path], list[str]], str]] = {
    "t_final 1e12": (lambda d: ["--t-final", "1e12"],
                     r"needs 100,000,000,000,001 output samples"),
    "t_final 1e-300": (lambda d: ["--t-final", "1e-300"],
                       r"--t-final = 1e-300 s is shorter than one output sample"),
    "report.md is a folder": (lambda d: ((d / "out" / "report.md").mkdir(parents=True),
                                         ["--t-final", "0.1"])[1],
                              r"'.*/out/report\.md' is a folder, where coopreach reproduce "
                              r"writes a file"),
    "figures is a file": (lambda d: ((d / "out").mkdir(), _file(d / "out", "figures"),
                                     ["--t-final", "0.1"])[2],
                          r"'.*/out/figures' is a file, where coopreach reproduce writes a "
                          r"folder"),
    "a run folder is a file": (lambda d: ((d / "out").mkdir(),
                                          _file(d / "out", "planar2-shoulders-heavy-left"),
                                          ["--t-final", "0.1"])[2],
                               r"run folder '.*/planar2-shoulders-heavy-left' is a file"),
}


@pytest.mark.parametrize("case", list(REPRODUCE_CASES))
def test_reproduce_refuses_before_the_first_run(case, tmp_path, capsys):
    """Checked before any run: today these crash after minutes of runs, leaving files."""
    build, pattern = REPRODUCE_CASES[case]
    argv = build(tmp_path)
    run_bad(["reproduce", *argv, "--out", str(tmp_path / "out")], tmp_path, capsys,
            r"^coopreach reproduce: error: .*" + pattern)
