"""Every notebook runs (shortened), shows its figures, and each .ipynb matches its source.

"Shows its figures" means an ``image/png`` output: the committed notebooks (the docs render
them as they are, ``nb_execution_mode = "off"``) and a fresh nbclient execution both hold one.
The ``plot_*`` figures are built without pyplot; they show themselves through their
``_repr_png_`` (:mod:`coopreach.plotting.figures`).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
jupytext = pytest.importorskip("jupytext")
pytest.importorskip("matplotlib")

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_outputs(nb) -> int:
    return sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code"
               for o in c.get("outputs", []))


def test_there_are_notebooks() -> None:
    assert len(NOTEBOOKS) >= 2, "one notebook per deck"


def test_a_plot_shows_as_png_in_ipython() -> None:
    """IPython's display formatter (what Jupyter and nbclient call) gives a PNG, no pyplot."""
    import sys

    from IPython.core.formatters import DisplayFormatter

    from coopreach import plotting, scenarios

    pyplot_before = "matplotlib.pyplot" in sys.modules
    traj = scenarios.get("planar2-shoulders").simulate("velocity", t_final=0.5)
    fig = plotting.plot_reach_errors(traj)
    data, _ = DisplayFormatter().format(fig)
    assert "image/png" in data, sorted(data)
    assert data["image/png"][:8] == PNG_MAGIC
    width_px = fig.get_figwidth() * plotting.DPI  # the PNG is at the project's DPI
    import struct

    assert struct.unpack(">I", data["image/png"][16:20])[0] == round(width_px)
    assert ("matplotlib.pyplot" in sys.modules) == pyplot_before, "the plot imported pyplot"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_notebook_holds_a_png(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    assert _png_outputs(nb) >= 1, (
        f"{path.name} stores no image/png output: re-execute it (see the docstring of "
        "tests/test_notebooks.py) so that the docs show its figures")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_ipynb_matches_its_source(path: Path) -> None:
    source = jupytext.read(path.with_suffix(".py"))
    committed = nbformat.read(path, as_version=4)
    strip = [c.source.strip() for c in source.cells]
    assert strip == [c.source.strip() for c in committed.cells], (
        f"{path.name} is out of date: run `jupytext --sync {path.with_suffix('.py').name}`"
    )


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COOPREACH_T_FINAL", "2")  # shortened runs: the notebook logic, not physics
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert _png_outputs(nb) >= 1, f"{path.name} drew no figure (no image/png output)"
    assert os.environ["COOPREACH_T_FINAL"] == "2"
