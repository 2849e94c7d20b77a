"""``coopreach run`` of a team reports its progress as a pair's run does (issue 29).

Run in a subprocess with stderr redirected to a pipe (a log file, CI): one line per tenth of
the run, in :class:`coopreach.cli.progress.LineProgress`'s format; ``--quiet`` prints none.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LINE = re.compile(r"^(?P<prefix>[^:]+): \[(?P<done>[\d.]+)/(?P<total>[\d.]+) (?P<unit>[^\]]+)\] "
                  r"(?P<what>.+), elapsed \d+:\d\d(?:, about (?P<left>\d+:\d\d) left)?$")
TIMEOUT_S = 300
"""Only stops a hung command: each takes about 3 s on the project's 2-core machine."""


def cli(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "coopreach", *argv], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S)


def test_a_team_run_prints_a_line_per_tenth_of_the_run(tmp_path: Path) -> None:
    proc = cli("run", "linear-1dof-ring", "--set", "n_arms=4", "--set", "delay=0.1",
               "--t-final", "2", "--no-plots", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = [LINE.match(line) for line in proc.stderr.splitlines()]
    assert all(lines), f"a stderr line is not a progress line:\n{proc.stderr}"
    assert len(lines) == 10, proc.stderr  # every 10 %, as a pair's run
    assert {m["prefix"] for m in lines} == {"run linear-1dof-ring [spring]"}
    assert {m["unit"] for m in lines} == {"s simulated"}
    done = [float(m["done"]) for m in lines]
    assert done == sorted(done) and done[-1] == pytest.approx(2.0)
    assert "wrote out/linear-1dof-ring" in proc.stdout  # the summary still goes to stdout
    quiet = cli("run", "linear-1dof-ring", "--t-final", "0.5", "--no-plots", "--out", "q",
                "--quiet", cwd=tmp_path)
    assert quiet.returncode == 0 and quiet.stderr == ""
