"""``run``, ``reproduce`` and ``sweep`` report progress when their output is not a terminal.

Each command runs in a subprocess with stdout and stderr redirected to pipes (as in a log
file or CI): stderr gets one line per step (a tenth of a run, a run of the report, a chunk of
a sweep) with the time elapsed and, after the first step, an estimate of the time left;
``--quiet`` prints none of them. Before issue 26 the redirected commands printed nothing
until they ended (``reproduce``: 12 minutes of silence in a log).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from coopreach.cli.progress import LineProgress, clock

ROOT = Path(__file__).resolve().parent.parent
LINE = re.compile(r"^(?P<prefix>[^:]+): \[(?P<done>[\d.]+)/(?P<total>[\d.]+) (?P<unit>[^\]]+)\] "
                  r"(?P<what>.+), elapsed \d+:\d\d(?:, about (?P<left>\d+:\d\d) left)?$")
TIMEOUT_S = 300
"""Only stops a hung command: each takes a few seconds on the project's 2-core machine."""


def cli(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "coopreach", *argv], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S)


def progress_lines(stderr: str) -> list[re.Match]:
    lines = [LINE.match(line) for line in stderr.splitlines()]
    assert all(lines), f"a stderr line is not a progress line:\n{stderr}"
    return lines  # type: ignore[return-value]


def test_run_prints_a_line_per_tenth_of_the_run(tmp_path):
    proc = cli("run", "planar2-shoulders", "--t-final", "1", "--no-plots", "--out", "out",
               cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = progress_lines(proc.stderr)
    assert len(lines) == 10, proc.stderr  # progress.RUN_PROGRESS_LINES: every 10 %
    assert {m["unit"] for m in lines} == {"s simulated"}
    assert float(lines[-1]["done"]) == pytest.approx(1.0)
    assert all(m["left"] is not None for m in lines)  # every line after some work estimates
    assert "wrote out/planar2-shoulders" in proc.stdout  # the summary still goes to stdout
    quiet = cli("run", "planar2-shoulders", "--t-final", "1", "--no-plots", "--out", "q",
                "--quiet", cwd=tmp_path)
    assert quiet.returncode == 0 and quiet.stderr == ""


def test_reproduce_prints_a_line_per_run_counting_to_its_plan(tmp_path):
    """A quick check (--t-final): one line per run, numbered up to planned_steps()."""
    from coopreach.studies.report import planned_steps

    proc = cli("reproduce", "--t-final", "0.2", "--no-plots", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = progress_lines(proc.stderr)
    total = planned_steps(t_final=0.2)
    assert len(lines) == total  # the plan counts every step the report takes
    assert [int(m["done"]) for m in lines] == list(range(total))
    assert {int(m["total"]) for m in lines} == {total}
    assert lines[0]["left"] is None and all(m["left"] for m in lines[1:])
    assert lines[0]["what"].startswith("running planar2-shared-base [")
    quiet = cli("reproduce", "--t-final", "0.2", "--no-plots", "--out", "q", "--quiet",
                cwd=tmp_path)
    assert quiet.returncode == 0 and quiet.stderr == ""


SWEEP = """
[sweep]
scenario = "planar2-shoulders"
mode = "grid"
[grid]
lam = [0.0, 0.5, 1.0]
[run]
t_final = 0.2
chunk_size = 1
"""


def test_sweep_prints_a_line_per_chunk(tmp_path):
    (tmp_path / "s.toml").write_text(SWEEP)
    proc = cli("sweep", "s.toml", "--out", "out", "--workers", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = progress_lines(proc.stderr)
    assert [int(m["done"]) for m in lines] == [1, 2, 3], proc.stderr
    assert {m["unit"] for m in lines} == {"runs"} and {m["total"] for m in lines} == {"3"}
    quiet = cli("sweep", "s.toml", "--out", "q", "--workers", "1", "--quiet", cwd=tmp_path)
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr


def test_the_estimate_is_the_mean_pace_times_the_work_left(monkeypatch):
    now = [100.0]
    monkeypatch.setattr("coopreach.cli.progress.time.monotonic", lambda: now[0])
    bar = LineProgress("x", total=10, unit="runs")
    now[0] += 30.0  # 3 runs in 30 s: 10 s each, 7 left
    assert bar.line("y").endswith("elapsed 0:30") and bar.done == 0
    bar.done = 3
    assert bar.line("y") == "x: [3/10 runs] y, elapsed 0:30, about 1:10 left"
    assert clock(3725) == "1:02:05"
