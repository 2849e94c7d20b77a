"""The linter is live: ruff (pinned in the test extra) passes on the package, tests,
benchmarks, notebooks, examples and the docs' conf.py, with the rules of pyproject.toml
(STYLE §8)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _ruff() -> list[str]:
    try:
        import ruff  # noqa: F401
    except ImportError:
        exe = shutil.which("ruff")
        if exe is None:
            pytest.skip("ruff is not installed (pip install -e '.[test]' installs it)")
        return [exe]
    return [sys.executable, "-m", "ruff"]


def test_ruff_passes() -> None:
    proc = subprocess.run([*_ruff(), "check", "--no-cache", "coopreach", "tests", "benchmarks",
                           "notebooks", "examples", "docs"], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_ruff_rules_are_switched_on(tmp_path: Path) -> None:
    # A file that breaks a docstring rule (D) and an import-order rule (I) must fail, so the
    # configuration really applies (loop-rate-limiters once switched its D rules off).
    bad = tmp_path / "bad.py"
    bad.write_text("import sys\nimport os\n\n\ndef f():\n    return os, sys\n")
    proc = subprocess.run([*_ruff(), "check", "--no-cache", "--config",
                           str(ROOT / "pyproject.toml"), str(bad)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 1 and "D103" in proc.stdout and "I001" in proc.stdout
