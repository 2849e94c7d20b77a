"""The import trap of issue 26 (item 8): Python started in the folder above a clone named
``coopreach`` sees the clone folder itself as an empty namespace package ``coopreach`` (the
current folder comes first on ``sys.path``), and ``from coopreach import DualArm`` failed with
"cannot import name 'DualArm' from 'coopreach' (unknown location)".

Python's path finder prefers a regular package anywhere on ``sys.path`` to a namespace portion
found earlier, so an install that is a path entry (a normal install, or an editable install
written as a ``.pth`` line) wins. setuptools' editable install of a flat layout is an import
hook appended to ``sys.meta_path`` instead, which the path finder's namespace answer comes
before: the trap. ``pyproject.toml`` sets ``package-dir = {"" = "."}`` so that the editable
install is the ``.pth`` line. The first test builds that editable wheel from a copy of the
checkout (the compiled extension left out) and imports through it; the second imports
through the environment's own install.
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

PROBE = ("import coopreach; from coopreach import DualArm; "
         "print(coopreach.__file__); print(DualArm.__module__)")
"""What the user of issue 26 ran, and where the package came from."""


def _env() -> dict[str, str]:
    """The environment without ``PYTHONPATH``: the tests usually run with the checkout on it,
    which is itself a path entry and would hide the trap."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def _probe(cwd: Path, site_dir: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``PROBE`` in ``cwd``; with ``site_dir``, that site folder goes on ``sys.path`` before
    the environment's own site folders (``-S``, then each added in that order), so that the
    wheel under test, not the environment's install of coopreach, answers ``import coopreach``
    (the dependencies still come from the environment)."""
    flags, prefix = [], ""
    if site_dir is not None:
        flags = ["-S"]
        dirs = [str(site_dir), *site.getsitepackages()]
        prefix = f"import site; [site.addsitedir(d) for d in {dirs!r}]; "
    return subprocess.run([sys.executable, *flags, "-c", prefix + PROBE], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=60)


def _copy_checkout(dest: Path) -> None:
    """The files an editable build reads: the project's metadata and the package's Python."""
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy2(ROOT / name, dest / name)
    shutil.copytree(ROOT / "coopreach", dest / "coopreach",
                    ignore=shutil.ignore_patterns("__pycache__", "*.so", "_native"))


def _editable_builds() -> None:
    """Skip unless setuptools here builds PEP 660 editable wheels: 64 or later, with the
    ``wheel`` package below 70.1 (whose own ``bdist_wheel`` replaced it)."""
    from importlib.util import find_spec

    setuptools = pytest.importorskip("setuptools", minversion="64")
    version = tuple(int(x) for x in setuptools.__version__.split(".")[:2])
    if version < (70, 1) and find_spec("wheel") is None:
        pytest.skip(f"setuptools {setuptools.__version__} builds editable wheels only with the "
                    "wheel package: pip install 'setuptools>=70.1'")


def test_editable_install_is_found_from_the_folder_above(tmp_path: Path) -> None:
    """The editable wheel that ``pip install -e .`` builds, installed into a site folder: from
    the folder above the clone, ``import coopreach`` is the clone's package."""
    _editable_builds()
    parent, site_dir, wheels = tmp_path / "parent", tmp_path / "site", tmp_path / "wheels"
    clone = parent / "coopreach"
    for d in (clone, site_dir, wheels):
        d.mkdir(parents=True)
    _copy_checkout(clone)
    # pybind11 made unimportable: setup.py then declares no extension (its documented fallback
    # without the build requirements), so the build takes a second and compiles nothing.
    build = subprocess.run(
        [sys.executable, "-c", "import sys; sys.modules['pybind11'] = None; "
         "from setuptools import build_meta; print(build_meta.build_editable(sys.argv[1]))",
         str(wheels)], cwd=clone, capture_output=True, text=True, timeout=120)
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = wheels / build.stdout.split()[-1]
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(site_dir)
        pth = [n for n in zf.namelist() if n.endswith(".pth")]
    assert len(pth) == 1, zipfile.ZipFile(wheel).namelist()
    out = _probe(parent, site_dir)
    assert out.returncode == 0, out.stderr[-2000:]
    file, module = out.stdout.split()
    assert Path(file) == clone.resolve() / "coopreach" / "__init__.py"
    assert module.startswith("coopreach.")
    # the .pth is one path entry, the clone's root, and no import hook
    assert (site_dir / pth[0]).read_text().split() == [str(clone.resolve())]


HOOKS = ("import sys; print([getattr(f, '__module__', '') for f in sys.meta_path "
         "if 'coopreach' in getattr(f, '__module__', '')])")
"""The import hooks of an editable install of coopreach (setuptools' finder), if any."""


def test_installed_coopreach_is_found_from_the_folder_above(tmp_path: Path) -> None:
    """This environment's coopreach, imported in a folder holding a symlink named ``coopreach``
    to the checkout, as a user who cloned into ``coopreach`` and stayed one folder up."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = subprocess.run([sys.executable, "-c", "import coopreach; print(coopreach.__file__)"],
                           cwd=elsewhere, env=_env(), capture_output=True, text=True, timeout=60)
    if where.returncode != 0:
        pytest.skip("coopreach is not installed in this environment (pip install -e .)")
    (tmp_path / "coopreach").symlink_to(ROOT, target_is_directory=True)
    out = _probe(tmp_path)
    if out.returncode != 0:
        hooks = subprocess.run([sys.executable, "-c", HOOKS], cwd=elsewhere, env=_env(),
                               capture_output=True, text=True, timeout=60).stdout.strip()
        pytest.fail(f"from the folder above a clone, import coopreach failed; the install "
                    f"({where.stdout.strip()}) has the import hooks {hooks}: an editable install "
                    f"made before pyproject.toml set package-dir uses them; run "
                    f"pip install -e . again\n{out.stderr[-2000:]}")
    file, _ = out.stdout.split()
    assert Path(file) == Path(where.stdout.strip())
