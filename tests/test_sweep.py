"""Sweeps: rows equal single runs, resume after an interruption, Dask equals the local pool,
bad input gets its own message, and the command line (sweep, sweep-plot)."""

from __future__ import annotations

import concurrent.futures as cf
import json
import re
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sweep_helpers import (
    RTOL,
    T_SHORT,
    InlineExecutor,
    InterruptingExecutor,
    assert_same_rows,
    grid_spec,
)

from coopreach import scenarios
from coopreach.cli import main
from coopreach.exceptions import GainError
from coopreach.results.run_folder import run_metrics
from coopreach.sweep import (
    PARAMETERS,
    SchedulerUnreachable,
    SweepError,
    SweepSpec,
    load_results,
    load_spec,
    run_sweep,
)

EXAMPLES = Path(__file__).parent.parent / "examples"


def assert_metrics_equal(row: dict, metrics: dict) -> None:
    for key, value in metrics.items():
        np.testing.assert_allclose(row[key], value, rtol=RTOL, atol=0, err_msg=key)


# --------------------------------------------------------------------------------------
# Rows equal single runs
# --------------------------------------------------------------------------------------
def test_grid_rows_equal_single_runs_on_the_local_pool(tmp_path: Path) -> None:
    res = run_sweep(grid_spec(), tmp_path, workers=2, progress=False)
    assert res.complete and len(res) == 12 and not res.failed.any()
    for row in res.rows():
        sc = scenarios.get("planar2-shoulders-heavy-left", lam=row["lam"],
                           left_mass_scale=row["left_mass_scale"])
        traj = sc.simulate(row["coupling"], t_final=T_SHORT, dt_out=0.01)
        metrics = run_metrics(traj, sc.system)[0]  # SPEC §5 and the §6.5 measures
        assert "straightness_left" in metrics
        assert_metrics_equal(row, metrics)
    # the grid's order: row-major over the [grid] keys as written
    assert [(r["lam"], r["left_mass_scale"], r["coupling"]) for r in res.rows()[:4]] == [
        (0.0, 1.0, "none"), (0.0, 1.0, "velocity"), (0.0, 1.0, "output"), (0.0, 5.0, "none")]
    assert res.metric_names[0] == "final_error_left_m"
    assert (tmp_path / "results.parquet").is_file() and (tmp_path / "sweep.toml").is_file()
    assert len(list((tmp_path / "chunks").glob("chunk-*.parquet"))) == 3


def test_random_rows_equal_single_runs_with_the_documented_draws(tmp_path: Path) -> None:
    seed, samples = 7, 3
    spec = SweepSpec.from_dict({
        "sweep": {"scenario": "planar2-shared-base", "mode": "random", "seed": seed,
                  "samples": samples},
        "grid": {"coupling": ["none", "mirror"]},
        "random": {"Kp": {"low": 20.0, "high": 60.0}, "Kd_scale": {"choices": [0.5, 1.0, 2.0]},
                   "x_d_y": {"mean": 0.0, "std": 0.02}},
        "fixed": {"q0_perturbation": 0.05},
        "run": {"t_final": T_SHORT, "chunk_size": 2}})
    res = run_sweep(spec, tmp_path, executor=InlineExecutor(), progress=False)
    assert len(res) == 6 and res.parameter_names == ["coupling", "Kp", "Kd_scale", "x_d_y",
                                                     "q0_perturbation"]
    base = scenarios.get("planar2-shared-base")
    rows = res.rows()
    for row in rows:
        sample = row["run_id"] % samples
        rng = np.random.default_rng([seed, sample, zlib.crc32(b"Kp")])
        assert row["Kp"] == rng.uniform(20.0, 60.0)
        z = np.random.default_rng([seed, sample, zlib.crc32(b"q0")]).standard_normal(4)
        sc = scenarios.get("planar2-shared-base", Kp=row["Kp"], Kd=row["Kd_scale"] * base.Kd,
                           x_d=np.array([0.3, row["x_d_y"]]),
                           q0_left=base.q0_left + 0.05 * z[:2],
                           q0_right=base.q0_right + 0.05 * z[2:])
        assert_metrics_equal(row, sc.simulate(row["coupling"], T_SHORT).metrics())
    # every grid point sees the same draws (paired comparison)
    for j in range(samples):
        assert rows[j]["Kp"] == rows[samples + j]["Kp"]


def test_a_failing_run_records_its_error_and_the_sweep_goes_on(tmp_path: Path) -> None:
    spec = {"sweep": {"scenario": "planar2-shoulders"},
            "grid": {"Kp": [0.0, 100.0, [100.0, 50.0]]}, "run": {"t_final": T_SHORT}}
    res = run_sweep(spec, tmp_path, executor=InlineExecutor(), progress=False)
    assert res.failed.tolist() == [True, False, False]
    row = res.rows()[0]
    assert row["error_type"] == "GainError"
    assert "Kp (task stiffness) must be positive definite" in row["error"]
    assert np.isnan(row["final_error_left_m"]) and np.isnan(row["sync_error_integral_rad_s"])
    assert res.rows()[1]["error"] == "" and np.isfinite(res.rows()[1]["final_error_left_m"])
    assert res["Kp"].tolist() == ["0.0", "100.0", "[100.0, 50.0]"]  # a list makes Kp text
    with pytest.raises(GainError):
        scenarios.get("planar2-shoulders", Kp=0.0).simulate(t_final=T_SHORT)


# --------------------------------------------------------------------------------------
# Resume
# --------------------------------------------------------------------------------------
def test_an_interrupted_sweep_resumes_without_duplicates_or_recomputation(tmp_path: Path
                                                                          ) -> None:
    spec = grid_spec(chunk_size=2)  # 6 chunks
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, tmp_path, executor=InterruptingExecutor(n_ok=3), progress=False)
    chunks = sorted((tmp_path / "chunks").glob("chunk-*"))
    assert [p.name for p in chunks] == [f"chunk-0000{i}.parquet" for i in range(3)]
    assert not (tmp_path / "results.parquet").exists()
    assert not list(tmp_path.rglob(".*.tmp")), "no half-written file"
    partial = load_results(tmp_path)
    assert not partial.complete and partial["run_id"].tolist() == list(range(6))
    stamps = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in chunks}
    time.sleep(0.01)  # a rewritten file would get a later mtime

    again = InlineExecutor()
    res = run_sweep(spec, tmp_path, executor=again, progress=False)
    assert again.calls == 3, "only the missing chunks run"
    for p in chunks:
        assert (p.stat().st_mtime_ns, p.read_bytes()) == stamps[p.name]
    ids = res["run_id"].tolist()
    assert ids == list(range(12)) and len(set(ids)) == 12
    assert res.complete and load_results(tmp_path)["run_id"].tolist() == ids

    fresh = run_sweep(spec, tmp_path / "fresh", executor=InlineExecutor(), progress=False)
    assert_same_rows(res.rows(), fresh.rows())
    nothing = InlineExecutor()
    run_sweep(spec, tmp_path, executor=nothing, progress=False)
    assert nothing.calls == 0, "a finished sweep reruns nothing"


@pytest.mark.slow
def test_ctrl_c_on_the_command_line_then_rerun_finishes_the_sweep(tmp_path: Path) -> None:
    spec = tmp_path / "s.toml"
    # Each chunk is one 3 s run on scipy's RK23 (the Python path, ~0.3 s a run here), so the
    # 21 chunks left after the third take ~6 s: far longer than anything the main process does
    # between seeing the third chunk and the interrupt (importing pyarrow and fsyncing take
    # ~1 s). The compiled engine could not hold this: at ~5 ms a run, a loaded CI machine
    # computed all 100 chunks of an earlier version while the main process wrote the first
    # three, and the interrupt then rightly kept them all.
    n_runs = 6 * 4
    spec.write_text('[sweep]\nscenario = "planar2-shoulders"\n[grid]\n'
                    'lam = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]\n'
                    'left_mass_scale = [1.0, 2.0, 3.0, 4.0]\n'
                    '[run]\nt_final = 3.0\nchunk_size = 1\nmethod = "RK23"\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "coopreach", "sweep", str(spec), "--out",
                             str(out), "--workers", "1"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while len(list((out / "chunks").glob("chunk-*.parquet"))) < 3:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "rerun `coopreach sweep" in err
    done = sorted((out / "chunks").glob("chunk-*.parquet"))
    assert 3 <= len(done) < n_runs
    stamps = {p: p.stat().st_mtime_ns for p in done}
    assert main(["sweep", str(out / "sweep.toml"), "--workers", "2"]) == 0  # resumes in place
    res = load_results(out)
    assert res["run_id"].tolist() == list(range(n_runs))
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())


class BrokenExecutor(InlineExecutor):
    """Every chunk after the first dies as a lost worker would."""

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> cf.Future:
        if self.calls == 0:
            return super().submit(fn, *args, **kwargs)
        self.calls += 1
        fut: cf.Future = cf.Future()
        fut.set_exception(RuntimeError("worker lost\nwith a two-line message"))
        return fut


def test_a_lost_worker_stops_the_sweep_but_keeps_finished_chunks(tmp_path: Path) -> None:
    with pytest.raises(SweepError, match="a chunk of the sweep failed \\(RuntimeError: worker "
                                         "lost with a two-line message\\); the 1 finished"):
        run_sweep(grid_spec(), tmp_path, executor=BrokenExecutor(), progress=False)
    assert [p.name for p in (tmp_path / "chunks").iterdir()] == ["chunk-00000.parquet"]
    assert run_sweep(grid_spec(), tmp_path, executor=InlineExecutor(), progress=False).complete


# --------------------------------------------------------------------------------------
# Dask
# --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_dask_localcluster_gives_the_same_rows_as_the_local_pool(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    spec = grid_spec()
    local = run_sweep(spec, tmp_path / "local", workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", host="127.0.0.1") as cluster:
        dask = run_sweep(spec, tmp_path / "dask", scheduler=cluster.scheduler_address,
                         progress=False)
    assert_same_rows(local.rows(), dask.rows())


def test_an_unreachable_scheduler_fails_fast_with_its_own_message(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    t0 = time.monotonic()
    with pytest.raises(SchedulerUnreachable, match="no Dask scheduler answered at "
                                                   "'tcp://127.0.0.1:1' within 5 s"):
        run_sweep(grid_spec(), tmp_path, scheduler="tcp://127.0.0.1:1", progress=False)
    assert time.monotonic() - t0 < 15
    assert not list((tmp_path / "chunks").iterdir())


# --------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------
def spec_with(**tables: Any) -> dict[str, Any]:
    return {"sweep": {"scenario": "planar2-shoulders"}, **tables}


@pytest.mark.parametrize("raw, message", [
    (spec_with(grid={"lamda": [0.1]}),
     r"unknown sweep parameter 'lamda' in \[grid\] \(did you mean 'lam'\?\); valid: Kp, Kd, "
     r"Kd_scale, lam, Lambda, coupling, left_mass_scale"),
    (spec_with(grid={"lam": []}), r"the grid is empty: \[grid\] lam = \[\] has no values"),
    (spec_with(grid={}), "the grid is empty: mode 'grid' needs a \\[grid\\] table"),
    (spec_with(grid={"left_mass_scale": [1.0, -2.0]}),
     r"left_mass_scale must be > 0 \(it multiplies every link's mass and inertia\); received "
     r"-2.0 in \[grid\] left_mass_scale"),
    ({"sweep": {"scenario": "planar2-shoulders", "mode": "random", "samples": 4},
      "random": {"right_mass_scale": {"low": -1.0, "high": 2.0}}},
     "right_mass_scale must be > 0"),
    ({"sweep": {"scenario": "planar2-shoulders", "mode": "random", "samples": 4},
      "random": {"left_mass_scale": {"mean": 1.0, "std": 0.5}}},
     "a normal distribution cannot promise"),
    (spec_with(grid={"coupling": ["spring"]}), "coupling 'spring' .* couplings: none, joint"),
    (spec_with(grid={"lam": [0.5]}, fixed={"lam": 0.2}), "given in both \\[grid\\] and"),
    (spec_with(grid={"lam": [0.5]}, run={"chunksize": 4}),
     r"unknown key 'chunksize' in \[run\] \(did you mean 'chunk_size'\?\)"),
    (spec_with(gird={"lam": [0.5]}), r"unknown table 'gird'.*valid: sweep, grid, random"),
    ({"sweep": {"scenario": "planar2-shoulders", "mode": "random"}, "random": {"lam": {}}},
     "samples must be an integer >= 1"),
    (spec_with(grid={"x_d_z": [0.1]}), "x_d_z needs a spatial target"),
    (spec_with(grid={"lam": [0.5]}, random={"Lambda": {"low": 0, "high": 1}}),
     "mode 'grid' takes no \\[random\\] table"),
])
def test_bad_descriptions_get_their_own_message(raw: dict, message: str) -> None:
    with pytest.raises(SweepError, match=message):
        SweepSpec.from_dict(raw)


def test_a_malformed_file_names_itself(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[sweep]\nscenario = planar2-shoulders\n")
    with pytest.raises(SweepError, match=r"cannot parse '.*bad.toml': "):
        load_spec(bad)
    with pytest.raises(SweepError, match=r"ends in .toml or .json"):
        load_spec(bad.rename(tmp_path / "bad.yaml"))


def test_the_valid_parameter_list_is_complete() -> None:
    with pytest.raises(SweepError) as info:
        SweepSpec.from_dict(spec_with(grid={"mass": [1.0]}))
    assert str(info.value).endswith("valid: " + ", ".join(PARAMETERS))


def test_a_folder_holding_another_sweep_is_refused(tmp_path: Path) -> None:
    run_sweep(spec_with(grid={"lam": [0.5]}, run={"t_final": 0.1}), tmp_path,
              executor=InlineExecutor(), progress=False)
    with pytest.raises(SweepError, match=r"holds a different sweep \(differs in \[grid\]\)"):
        run_sweep(spec_with(grid={"lam": [0.6]}, run={"t_final": 0.1}), tmp_path,
                  executor=InlineExecutor(), progress=False)


# --------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------
def test_the_stored_description_reruns_exactly(tmp_path: Path) -> None:
    spec = SweepSpec.from_dict(grid_spec())
    path = tmp_path / "sweep.toml"
    path.write_text(spec.to_toml())
    assert load_spec(path).data == spec.data
    as_json = tmp_path / "sweep.json"
    as_json.write_text(json.dumps(grid_spec()))
    assert load_spec(as_json).data == spec.data
    example = load_spec(EXAMPLES / "sweep_lambda_mass.toml")
    assert example.n_runs == 60 and example.parameter_names == ["lam", "left_mass_scale",
                                                                "coupling"]


def test_csv_without_pyarrow_holds_the_same_rows(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    from coopreach.sweep import tables

    parquet = run_sweep(grid_spec(), tmp_path / "pq", executor=InlineExecutor(),
                        progress=False)
    monkeypatch.setattr(tables, "table_suffix", lambda: ".csv")
    csv = run_sweep(grid_spec(), tmp_path / "csv", executor=InlineExecutor(), progress=False)
    assert (tmp_path / "csv" / "results.csv").is_file()
    assert_same_rows(parquet.rows(), csv.rows())  # floats written with repr: exact


def test_any_concurrent_futures_executor_plugs_in(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        res = run_sweep(grid_spec(), tmp_path, executor=pool, progress=True)
    assert res.complete and res.timing["runs_per_s"] > 0
    assert "run/s" in capsys.readouterr().err  # tqdm shows the throughput


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------
def test_cli_sweep_and_sweep_plot(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("matplotlib")
    spec = tmp_path / "s.toml"
    spec.write_text(SweepSpec.from_dict(grid_spec()).to_toml())
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    text = capsys.readouterr().out
    assert "12 runs in 3 chunks of 4" in text and "none failed" in text
    assert main(["sweep-plot", str(out), "--metric", "sync_error_integral_rad_s", "--x", "lam",
                 "--y", "left_mass_scale", "--where", "coupling=velocity",
                 "--baseline", "coupling=none"]) == 0
    png = out / ("heatmap-sync_error_integral_rad_s-lam-left_mass_scale-coupling=velocity-"
                 "vs-coupling=none.png")
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv, message", [
    (["sweep", "nope.toml"], "no sweep description 'nope.toml'"),
    (["sweep", "SPEC", "--workers", "0"], "expected an integer >= 1"),
    (["sweep", "SPEC", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
     "--workers sizes the local pool"),
    (["sweep", "SPEC", "--scheduler", "tcp://127.0.0.1:1"], "no Dask scheduler answered"),
    (["sweep-plot", "OUT", "--metric", "sync", "--x", "lam", "--y", "left_mass_scale"],
     "unknown metric 'sync'.*valid: final_error_left_m"),
    (["sweep-plot", "OUT", "--metric", "sync_error_max_rad", "--x", "lam", "--y", "Kp"],
     "unknown y parameter 'Kp'.*valid: lam, left_mass_scale, coupling"),
    (["sweep-plot", "SPEC", "--metric", "m", "--x", "a", "--y", "b"], "no folder"),
])
def test_cli_bad_input_exits_2_with_one_line(argv: list[str], message: str, tmp_path: Path,
                                             capsys: pytest.CaptureFixture,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text(SweepSpec.from_dict(grid_spec()).to_toml())
    out = tmp_path / "out"
    if argv[0] == "sweep-plot" and argv[1] == "OUT":
        run_sweep(spec, out, executor=InlineExecutor(), progress=False)
    argv = [str(spec) if a == "SPEC" else str(out) if a == "OUT" else a for a in argv]
    monkeypatch.chdir(tmp_path)
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own errors
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert re.search(message, err), err
