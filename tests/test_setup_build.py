"""setup.py finds Eigen's headers when a reinstall's pinocchio is the environment's own.

A second ``pip install -e .`` into an environment that already has ``pin`` imports that
environment's pinocchio (its ``cmeel.pth`` put the prefix on ``sys.path`` before pip's build
isolation took the site-packages off), whose prefix has no Eigen (``cmeel-eigen`` is a build
requirement only): the build failed on ``Eigen/Core`` and kept the previous extension.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def setup_py():
    """setup.py as a module: ``setup()`` runs only as ``__main__`` (how builds run it)."""
    spec = importlib.util.spec_from_file_location("coopreach_setup", ROOT / "setup.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _prefix(root: Path, with_eigen: bool) -> Path:
    prefix = root / "cmeel.prefix"
    (prefix / "include" / "pinocchio").mkdir(parents=True)
    if with_eigen:
        (prefix / "include" / "eigen3" / "Eigen").mkdir(parents=True)
        (prefix / "include" / "eigen3" / "Eigen" / "Core").write_text("// Eigen\n")
    return prefix


def test_eigen_beside_pinocchio(setup_py, tmp_path: Path) -> None:
    prefix = _prefix(tmp_path, with_eigen=True)
    assert setup_py._eigen(prefix) == prefix / "include" / "eigen3"


def test_eigen_from_the_build_environment(setup_py, tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The environment's pinocchio without Eigen: Eigen comes from the isolated build's
    cmeel prefix, a site folder on ``sys.path``."""
    target = _prefix(tmp_path / "target", with_eigen=False)
    overlay = _prefix(tmp_path / "overlay", with_eigen=True)
    monkeypatch.setattr(sys, "path", [str(overlay.parent), *sys.path])
    assert setup_py._eigen(target) == overlay / "include" / "eigen3"
