"""Choosing the engine's arm dynamics from a sweep's ``[run]`` and from ``--set`` (issue 28).

A sweep chunk run with ``[run] dynamics = "pinocchio"`` and one with the default (generated)
give the same rows: their metrics agree to 1e-9 relative (the runs' end points agree to
~1e-13 m, tests/test_gendyn_engine.py; a metric such as a settling time is read off those
samples, and 1e-9 leaves four decades). A bad value is refused by the sweep's checks and by
the command line (exit 2, one line).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from coopreach.cli import main
from coopreach.sim import available
from coopreach.sweep import SweepError, SweepSpec
from coopreach.sweep.chunk import run_chunk

pytestmark = pytest.mark.skipif(not available(), reason="the compiled engine was not built")

RTOL = 1e-9
"""Rows of the two dynamics, relative (module docstring)."""


def _spec(**run: object) -> SweepSpec:
    return SweepSpec.from_dict({
        "sweep": {"scenario": "planar2-shared-base"},
        "grid": {"lam": [0.2, 0.6]},
        "run": {"t_final": 0.5, "chunk_size": 2, **run}})


def test_a_sweep_chunk_on_either_dynamics_gives_the_same_rows() -> None:
    rows = {dyn: run_chunk(_spec(dynamics=dyn).to_dict(), [0, 1])
            for dyn in ("pinocchio", "generated")}
    assert _spec(dynamics="pinocchio").simulate_kwargs()["dynamics"] == "pinocchio"
    for a, b in zip(rows["pinocchio"], rows["generated"], strict=True):
        assert not a.get("error") and not b.get("error")
        floats = [k for k, v in a.items() if isinstance(v, float) and np.isfinite(v)
                  and k != "elapsed_s"]  # the wall time of the run
        assert floats
        for key in floats:
            np.testing.assert_allclose(b[key], a[key], rtol=RTOL, atol=1e-12, err_msg=key)


def test_a_sweep_chunk_runs_on_the_dynamics_of_its_run_table(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from coopreach.codegen import current_dynamics
    from coopreach.sweep import chunk

    seen: list[str] = []
    simulate = chunk.run_batch

    def spy(*args: object, **kwargs: object) -> object:
        seen.append(current_dynamics())
        return simulate(*args, **kwargs)

    monkeypatch.setattr(chunk, "run_batch", spy)
    run_chunk(_spec(dynamics="pinocchio").to_dict(), [0, 1])
    run_chunk(_spec().to_dict(), [0, 1])
    assert seen == ["pinocchio", "generated"]


def test_a_sweep_refuses_an_unknown_dynamics() -> None:
    with pytest.raises(SweepError, match=r"\[run\] dynamics must be one of generated, "
                                         r"pinocchio; received 'fast'"):
        _spec(dynamics="fast")


def test_the_command_line_takes_and_checks_dynamics(tmp_path: Path, capsys) -> None:
    assert main(["run", "planar2-shared-base", "--t-final", "0.2", "--set",
                 "dynamics=pinocchio", "--out", str(tmp_path), "--no-plots"]) == 0
    folder = next(p for p in tmp_path.iterdir() if p.is_dir())
    info = json.loads(str(np.load(folder / "trajectory.npz")["info_json"]))
    assert info["dynamics"] == "pinocchio"
    capsys.readouterr()
    assert main(["run", "planar2-shared-base", "--t-final", "0.2", "--set",
                 "dynamics=fast", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dynamics must be one of generated, pinocchio" in err[0]
    assert not (tmp_path / "bad").exists()
