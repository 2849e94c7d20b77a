"""Sweeps of team scenarios: rows equal single team runs, resume, checksums, bad input."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sweep_helpers import InlineExecutor, InterruptingExecutor, assert_same_rows

from coopreach import scenarios
from coopreach.cli import main
from coopreach.sweep import SweepError, SweepSpec, load_results, run_sweep

T_TEAM = 2.0
"""Run length of the team sweeps [s]: 200 samples, several oscillations of the ring's modes
(ω = √3 rad/s), long enough for the disagreement and the delay's supply to differ between
the runs; 8 runs take about 0.6 s."""
GRID = {"n_arms": [3, 4], "delay": [0.1, 0.3]}


def ring_spec(**run: Any) -> dict[str, Any]:
    """linear-1dof-ring over n_arms × delay (4 runs), chunks of 2 unless told."""
    return {"sweep": {"scenario": "linear-1dof-ring"}, "grid": dict(GRID),
            "run": {"t_final": T_TEAM, "chunk_size": 2, **run}}


def test_team_rows_equal_single_simulate_team_runs_exactly(tmp_path: Path) -> None:
    res = run_sweep(ring_spec(), tmp_path, executor=InlineExecutor(), progress=False)
    assert res.complete and len(res) == 4 and not res.failed.any()
    rows = res.rows()
    assert [(r["n_arms"], r["delay"]) for r in rows] == [(3, 0.1), (3, 0.3), (4, 0.1),
                                                          (4, 0.3)]
    for row in rows:
        sc = scenarios.get("linear-1dof-ring", n_arms=row["n_arms"], delay=row["delay"])
        traj = sc.simulate(T_TEAM, dt_out=0.01)
        summary, metrics = traj.summary(), traj.metrics()
        assert row["coupling"] == "spring"
        for key, value in metrics.items():
            # the same run, the same arithmetic: equal to the bit (NaN: no reach target)
            assert row[key] == value or (np.isnan(row[key]) and np.isnan(value)), key
        assert row["disagreement_max_rad"] == summary["disagreement_max_rad"]
        assert row["disagreement_final_rad"] == summary["disagreement_final_rad"]
    # the delay changes the run: otherwise the equality above would prove little
    assert rows[0]["disagreement_final_rad"] != rows[1]["disagreement_final_rad"]
    assert rows[0]["supply_work_J"] < rows[1]["supply_work_J"]


def test_planar_team_rows_carry_the_arms_reach_errors(tmp_path: Path) -> None:
    raw = {"sweep": {"scenario": "planar2-three-ring"},
           "grid": {"Kc": [10.0, 20.0], "coupling": ["spring", "damper"]},
           "run": {"t_final": 0.3, "chunk_size": 4}}
    res = run_sweep(raw, tmp_path, executor=InlineExecutor(), progress=False)
    assert not res.failed.any(), res["error"]
    for row in res.rows():
        sc = scenarios.get("planar2-three-ring", Kc=row["Kc"], coupling=row["coupling"])
        reach = [e for e in sc.simulate(0.3).summary()["reach_error_final_m"]]
        assert row["reach_error_final_max_m"] == max(reach)
        assert row["reach_error_final_mean_m"] == pytest.approx(np.mean(reach), rel=1e-15,
                                                                abs=0)  # a sum's round-off


def test_an_interrupted_team_sweep_resumes_without_recomputation(tmp_path: Path) -> None:
    spec = ring_spec(chunk_size=1)  # 4 chunks
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, tmp_path, executor=InterruptingExecutor(n_ok=2), progress=False)
    chunks = sorted((tmp_path / "chunks").glob("chunk-*"))
    assert len(chunks) == 2 and not (tmp_path / "results.parquet").exists()
    assert len(list((tmp_path / "checksums").glob("*.sha256"))) == 2
    stamps = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in chunks}
    time.sleep(0.01)  # a rewritten file would get a later mtime
    again = InlineExecutor()
    res = run_sweep(spec, tmp_path, executor=again, progress=False)
    assert again.calls == 2, "only the missing chunks run"
    for p in chunks:
        assert (p.stat().st_mtime_ns, p.read_bytes()) == stamps[p.name]
    assert res.complete and res["run_id"].tolist() == [0, 1, 2, 3]
    fresh = run_sweep(spec, tmp_path / "fresh", executor=InlineExecutor(), progress=False)
    assert_same_rows(res.rows(), fresh.rows())
    # a chunk whose bytes changed fails its checksum and is recomputed
    victim = chunks[0]
    victim.write_bytes(victim.read_bytes()[:-1] + bytes([victim.read_bytes()[-1] ^ 1]))
    fixed = InlineExecutor()
    run_sweep(spec, tmp_path, executor=fixed, progress=False)
    assert fixed.calls == 1
    assert_same_rows(load_results(tmp_path).rows(), fresh.rows())


def test_the_graph_is_a_sweep_parameter(tmp_path: Path) -> None:
    raw = {"sweep": {"scenario": "linear-1dof-ring"},
           "grid": {"graph": ["ring", "path", "complete"]}, "fixed": {"n_arms": 4},
           "run": {"t_final": 0.5, "chunk_size": 3}}
    res = run_sweep(raw, tmp_path, executor=InlineExecutor(), progress=False)
    assert not res.failed.any()
    rows = res.rows()
    for row in rows:
        traj = scenarios.get("linear-1dof-ring", n_arms=4, graph=row["graph"]).simulate(0.5)
        assert traj.info["graph"] == row["graph"]
        assert row["disagreement_final_rad"] == traj.metrics()["disagreement_final_rad"]
    assert len({r["disagreement_final_rad"] for r in rows}) == 3


@pytest.mark.parametrize(("raw", "words"), [
    ({"grid": {"lam": [0.1]}}, ["lam", "does not apply", "n_arms", "graph", "Kc"]),
    ({"grid": {"n_arms": [2, 3]}}, ["[grid] n_arms", "from 3 to 12", "2"]),
    ({"grid": {"n_arms": [13]}}, ["[grid] n_arms", "from 3 to 12", "13"]),
    ({"grid": {"graph": ["wheel"]}}, ["graph", "wheel", "ring, path, star, complete"]),
    ({"grid": {"coupling": ["mirror"]}}, ["mirror", "none, spring, damper, output"]),
    ({"fixed": {"n_arms": 4}, "grid": {"Kc": [0.0]}}, ["Kc", "> 0"]),
])
def test_bad_team_sweeps_name_what_they_take(raw: dict, words: list[str]) -> None:
    with pytest.raises(SweepError) as info:
        SweepSpec.from_dict({"sweep": {"scenario": "linear-1dof-ring"}, **raw})
    assert all(w in str(info.value) for w in words), str(info.value)


def test_a_pair_sweep_still_refuses_the_team_parameters() -> None:
    with pytest.raises(SweepError, match="graph set a team of arms"):
        SweepSpec.from_dict({"sweep": {"scenario": "planar2-shoulders"},
                             "grid": {"graph": ["ring"]}})


def test_cli_sweep_runs_a_team_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture
                                           ) -> None:
    spec = tmp_path / "team.toml"
    spec.write_text('[sweep]\nscenario = "linear-1dof-ring"\n[grid]\nn_arms = [3, 4]\n'
                    'delay = [0.1, 0.3]\n[run]\nt_final = 0.5\nchunk_size = 2\n')
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    res = load_results(out)
    assert res["n_arms"].tolist() == [3, 3, 4, 4] and not res.failed.any()
    assert main(["sweep", str(out / "sweep.toml"), "--workers", "1", "--quiet"]) == 0
    assert load_results(out)["run_id"].tolist() == [0, 1, 2, 3]


def test_damper_gains_and_lambda_are_sweep_parameters(tmp_path: Path) -> None:
    raw = {"sweep": {"scenario": "linear-1dof-ring"},
           "grid": {"Dc": [0.5, 2.0], "Lambda": [1.0, 3.0]},
           "fixed": {"n_arms": 3, "coupling": "output"},
           "run": {"t_final": 0.5, "chunk_size": 4}}
    res = run_sweep(raw, tmp_path, executor=InlineExecutor(), progress=False)
    assert not res.failed.any(), res["error"]
    rows = res.rows()
    for row in rows:
        sc = scenarios.get("linear-1dof-ring", n_arms=3, coupling="output", Dc=row["Dc"],
                           Lambda=row["Lambda"])
        assert row["disagreement_final_rad"] == sc.simulate(0.5).metrics()[
            "disagreement_final_rad"]
    assert len({r["disagreement_final_rad"] for r in rows}) == 4  # each gain changes the run
