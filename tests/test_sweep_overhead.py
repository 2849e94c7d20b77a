"""Per-run overhead of sweep chunks (issue 28): loops reused by value, the rows unchanged.

A chunk hands a run the closed loop (with its checks and engine spec) of an earlier run whose
parameters are equal (:mod:`coopreach.sweep.reuse`); the parent merges the chunks it wrote
from memory. Every comparison here is of the same runs computed twice by the same arithmetic
(the loop built again, or reused): equal bit for bit, so the rows are compared exactly.
"""

from __future__ import annotations

import itertools
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sweep_helpers import NOT_COMPARED, T_SHORT, InlineExecutor, grid_spec

from coopreach.sim import available
from coopreach.sweep import SweepSpec, run_sweep
from coopreach.sweep import chunk as chunk_module
from coopreach.sweep.chunk import run_chunk
from coopreach.sweep.reuse import LOOPS, LoopCache, run_key, value_key
from coopreach.sweep.tables import merge_chunks, read_table

pytestmark = pytest.mark.skipif(not available(), reason="the compiled engine was not built")

SHARED = {"sweep": {"scenario": "planar2-shared-base", "samples": 4},
          "grid": {"lam": [0.3, 0.6]}, "fixed": {"q0_perturbation": 0.02},
          "run": {"t_final": T_SHORT, "chunk_size": 8}}
"""Two grid points x four start postures: each point's four runs share one loop."""
SINGLE_RTOL = 1e-12
"""A batch row against the same run simulated alone (tests/sweep_helpers.py's RTOL): the
same arithmetic, so equal to round-off."""


def spec_data(raw: dict[str, Any]) -> dict[str, Any]:
    return SweepSpec.from_dict(raw).to_dict()


def fresh_rows(raw: dict[str, Any], ids: list[int], monkeypatch: pytest.MonkeyPatch
               ) -> list[dict[str, Any]]:
    """The chunk's rows with every loop built for its own run (no key: nothing reused)."""
    with monkeypatch.context() as m:
        m.setattr(chunk_module, "run_key", lambda *args: None)
        LOOPS.clear()
        built = LOOPS.built
        rows = run_chunk(spec_data(raw), ids)
        assert LOOPS.built - built == sum(1 for r in rows if not r["error"])
    return rows


def assert_identical(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> None:
    assert [r["run_id"] for r in a] == [r["run_id"] for r in b]
    for ra, rb in zip(a, b, strict=True):
        assert list(ra) == list(rb)
        for key, value in ra.items():
            if key in NOT_COMPARED:
                continue
            other = rb[key]
            if isinstance(value, float) and math.isnan(value):
                assert isinstance(other, float) and math.isnan(other), key
            else:
                assert value == other, (ra["run_id"], key, value, other)


def test_reused_loops_give_the_rows_of_fresh_builds(monkeypatch: pytest.MonkeyPatch) -> None:
    LOOPS.clear()
    built, reused = LOOPS.built, LOOPS.reused
    rows = run_chunk(spec_data(SHARED), list(range(8)))
    assert (LOOPS.built - built, LOOPS.reused - reused) == (2, 6), "one loop per grid point"
    assert not any(r["error"] for r in rows)
    assert_identical(rows, fresh_rows(SHARED, list(range(8)), monkeypatch))
    # each run kept its own start posture: the four samples of a point end apart
    finals = [r["final_error_left_m"] for r in rows[:4]]
    assert len(set(finals)) == 4
    # and a reused run is the run alone
    spec = SweepSpec.from_dict(SHARED)
    sc, label, t_final = spec.setup(5)
    from coopreach.results.run_folder import run_metrics

    alone = run_metrics(sc.simulate(label, t_final), sc.system)[0]
    for key, value in alone.items():
        np.testing.assert_allclose(rows[5][key], value, rtol=SINGLE_RTOL, atol=0, err_msg=key)


def test_loops_are_kept_across_chunks_of_a_sweep_not_across_sweeps(
        monkeypatch: pytest.MonkeyPatch) -> None:
    LOOPS.clear()
    small = {**SHARED, "run": {**SHARED["run"], "chunk_size": 2}}
    first = run_chunk(spec_data(small), [0, 1])
    built = LOOPS.built
    second = run_chunk(spec_data(small), [2, 3])  # the same grid point, a later chunk
    assert LOOPS.built == built, "the worker's loop of lam = 0.3 is reused"
    assert_identical([*first, *second], fresh_rows(small, [0, 1, 2, 3], monkeypatch))
    # the same parameters on other arms (another sweep, another robot): loops of their own
    LOOPS.clear()
    run_chunk(spec_data(small), [0, 1])
    for scenario in ("planar2-shoulders", "panda-pair"):
        other = {**small, "sweep": {**small["sweep"], "scenario": scenario}}
        built = LOOPS.built
        rows = run_chunk(spec_data(other), [0, 1])
        assert LOOPS.built == built + 1
        assert_identical(rows, fresh_rows(other, [0, 1], monkeypatch))


def test_a_bad_run_in_a_chunk_gets_its_error_row_and_its_twin_too(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # K_p of the right arm unlike the left's breaks the theorem's K_L = K_R (GainError): runs
    # 2, 3 and 6, 7 of the chunk, between runs that reuse their loops
    raw = {"sweep": {"scenario": "planar2-shared-base", "samples": 2},
           "grid": {"lam": [0.3, 0.6], "Kp_right": [40.0, 80.0]},
           "fixed": {"q0_perturbation": 0.02}, "run": {"t_final": T_SHORT, "chunk_size": 8}}
    LOOPS.clear()
    rows = run_chunk(spec_data(raw), list(range(8)))
    bad = [r["run_id"] for r in rows if r["error"]]
    assert bad == [2, 3, 6, 7]
    assert {r["error_type"] for r in rows if r["error"]} == {"GainError"}
    spec = SweepSpec.from_dict(raw)
    sc, label, t_final = spec.setup(3)
    with pytest.raises(Exception) as alone:
        sc.simulate(label, t_final)
    assert rows[3]["error"] == chunk_module._one_line(f"GainError: {alone.value}")
    assert rows[2]["error"] == rows[3]["error"], "the twin of a failed build fails again"
    assert all(math.isnan(rows[3].get(k, math.nan)) for k in ("final_error_left_m",))
    assert_identical(rows, fresh_rows(raw, list(range(8)), monkeypatch))


def test_a_chunk_of_structurally_different_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    raw = {"sweep": {"scenario": "planar2-shared-base"},
           "grid": {"coupling": ["none", "mirror", "velocity", "output", "joint"],
                    "joint_damping": [0.0, 0.5], "left_mass_scale": [1.0, 2.0]},
           "fixed": {"Lambda": 2.0}, "run": {"t_final": T_SHORT, "chunk_size": 20}}
    fresh = fresh_rows(raw, list(range(20)), monkeypatch)
    LOOPS.clear()
    rows = run_chunk(spec_data(raw), list(range(20)))
    assert not any(r["error"] for r in rows), [r["error"] for r in rows if r["error"]]
    assert_identical(rows, fresh)
    # run the chunk again: every loop now comes from the worker's cache
    reused = LOOPS.reused
    assert_identical(rows, run_chunk(spec_data(raw), list(range(20))))
    assert LOOPS.reused - reused == 20


def test_the_start_only_parameters_reach_the_key_when_the_loop_reads_the_start() -> None:
    params = {"lam": 0.3, "q0_perturbation": 0.02, "t_final": 2.0, "coupling": "mirror"}
    free = run_key("s", params, 3, reads_start=False)
    assert free == run_key("s", params, 4, reads_start=False)
    assert free == run_key("s", {**params, "t_final": 9.0, "q0_perturbation": 0.5}, 4, False)
    assert run_key("s", params, 3, reads_start=True) != run_key("s", params, 4, True)
    assert free != run_key("s", {**params, "lam": 0.3 + 1e-16 * 3}, 3, False)
    assert free != run_key("t", params, 3, False), "another sweep"
    assert value_key(0.0) != value_key(-0.0) and value_key(1) != value_key(1.0)
    assert value_key(object()) is None and run_key("s", {"x": object()}, 0, False) is None


def test_a_failed_build_is_not_kept() -> None:
    class Failing:
        calls = 0
        checked_sign_map = None

        def closed_loop(self, label: Any) -> Any:
            Failing.calls += 1
            raise ValueError("gain condition")

    cache = LoopCache(size=2)
    for _ in range(2):
        with pytest.raises(ValueError):
            cache.loop(Failing(), "mirror", ("k",))
    assert Failing.calls == 2 and cache.built == 0


def test_the_merge_from_memory_equals_the_chunks_read_back(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    from coopreach.sweep import tables

    spec = SweepSpec.from_dict(grid_spec())
    read, load = [], tables.load_chunk
    monkeypatch.setattr(tables, "load_chunk", lambda *a: read.append(a[2]) or load(*a))
    res = run_sweep(spec, tmp_path, executor=InlineExecutor(), progress=False)
    assert read == [], "the chunks written by this sweep are not read back"
    monkeypatch.undo()
    on_disk = merge_chunks(tmp_path, spec, complete=True)  # every chunk file read
    final = read_table(tmp_path / "results.parquet")
    assert list(on_disk) == list(final) == list(res.columns)
    for name, col in on_disk.items():
        for other in (final[name], res.columns[name]):
            assert col.dtype == other.dtype, name
            if col.dtype.kind == "f":
                np.testing.assert_array_equal(col, other, err_msg=name)  # NaN equal NaN
            else:
                assert col.tolist() == other.tolist(), name


VALUES = [0.0, -0.0, 1.0, 1.0 + 1e-13, -1.0, math.inf, -math.inf, math.nan, 1e308, 5e-324]


@pytest.mark.parametrize("atol", [0.0, 1e-12, 1e296, math.inf])
def test_all_close_is_numpys_allclose_without_rtol(atol: float) -> None:
    from coopreach._checks import all_close

    for a, b in itertools.product(VALUES, repeat=2):
        x, y = np.array([[a, 1.0], [2.0, b]]), np.array([[b, 1.0], [2.0, a]])
        with warnings.catch_warnings():  # inf - inf, 1e308 - -1e308: numpy says so too
            warnings.simplefilter("ignore")
            want = bool(np.allclose(x, y, rtol=0.0, atol=atol))
            assert all_close(x, y, atol) is want, (a, b, atol)


class RecordingExecutor(InlineExecutor):
    """Runs each task inline and records the run ids it was given."""

    def __init__(self) -> None:
        super().__init__()
        self.tasks: list[list[int]] = []

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Any:
        self.tasks.append(list(args[1]))
        return super().submit(fn, *args, **kwargs)


def test_the_last_chunks_are_split_across_the_workers(tmp_path: Path) -> None:
    from coopreach.sweep import run as run_module

    raw = {**grid_spec(), "run": {**grid_spec()["run"], "chunk_size": 5}}  # 12 runs: 5, 5, 2
    spec = SweepSpec.from_dict(raw)
    whole = run_sweep(spec, tmp_path / "whole", executor=InlineExecutor(), progress=False)
    out = tmp_path / "split"
    (out / "chunks").mkdir(parents=True)
    (out / "checksums").mkdir()
    ex = RecordingExecutor()
    run_module._execute(spec, out, ex, iter(range(3)), lambda: None, split=(3, 2))
    assert ex.tasks == [[0, 1, 2, 3, 4], [5, 6, 7, 8, 9], [10], [11]]
    assert sorted(p.name for p in (out / "chunks").iterdir()) == [
        f"chunk-0000{c}.parquet" for c in range(3)]
    merged = merge_chunks(out, spec, complete=True)
    assert_identical([{n: merged[n][i].item() if hasattr(merged[n][i], "item") else
                       merged[n][i] for n in merged} for i in range(12)], whole.rows())


@pytest.mark.parametrize(("n_runs", "parts", "sizes"), [
    (16, 2, [8, 8]), (5, 2, [2, 3]), (1, 2, [1]), (7, 3, [2, 2, 3]), (3, 8, [1, 1, 1])])
def test_a_chunk_is_split_into_near_equal_parts(n_runs: int, parts: int, sizes: list[int]
                                                ) -> None:
    from coopreach.sweep.run import _split_runs

    got = _split_runs(list(range(n_runs)), parts)
    assert [len(p) for p in got] == sizes
    assert [r for p in got for r in p] == list(range(n_runs))


def test_warming_the_caches_never_raises_and_changes_no_row(tmp_path: Path) -> None:
    from coopreach.sweep.chunk import warm

    bad = {"sweep": {"scenario": "planar2-shared-base"}, "grid": {"Kp_right": [80.0, 40.0]},
           "run": {"t_final": T_SHORT, "chunk_size": 2}}  # run 0 breaks K_L = K_R
    spec = SweepSpec.from_dict(bad)
    warm(spec)  # run 0 raises GainError inside: the cache stays cold, nothing is raised
    rows = run_sweep(spec, tmp_path / "bad", workers=1, progress=False).rows()
    assert [r["error_type"] for r in rows] == ["GainError", ""]
    warm(SweepSpec.from_dict({"sweep": {"scenario": "linear-1dof-ring"},
                              "grid": {"n_arms": [3, 4]},
                              "run": {"t_final": T_SHORT}}))  # a team: nothing to warm


def test_a_kept_engine_spec_follows_a_model_changed_in_place() -> None:
    from coopreach import scenarios
    from coopreach.sim.compiled import compile_loop

    loop = scenarios.get("planar2-shared-base").closed_loop()
    model = loop.system.model
    q, v = np.array([0.3, -0.2, 0.5, 0.1]), np.array([0.1, 0.2, -0.3, 0.4])
    before = compile_loop(loop, "pinocchio").acceleration(q, v)
    np.testing.assert_array_equal(compile_loop(loop, "pinocchio").acceleration(q, v), before)
    saved = model.armature.copy()
    try:
        model.armature = saved + 0.5  # in place: the same loop, the same model object
        changed = compile_loop(loop, "pinocchio").acceleration(q, v)
    finally:
        model.armature = saved
    assert not np.allclose(changed, before, rtol=1e-3, atol=0)  # 0.5 kg m² moves a by >> 0.1 %
    np.testing.assert_array_equal(compile_loop(loop, "pinocchio").acceleration(q, v), before)


def test_a_dask_sweep_splits_its_last_chunks_too(tmp_path: Path) -> None:
    from coopreach.sweep import run as run_module

    raw = {**grid_spec(), "run": {**grid_spec()["run"], "chunk_size": 5}}  # 12 runs: 5, 5, 2
    spec = SweepSpec.from_dict(raw)
    whole = run_sweep(spec, tmp_path / "whole", executor=InlineExecutor(), progress=False)
    out = tmp_path / "dask"
    (out / "chunks").mkdir(parents=True)
    (out / "checksums").mkdir()
    ex = RecordingExecutor()  # as a cluster of 2 threads: tasks of run_chunks
    run_module._execute(spec, out, ex, iter(range(3)), lambda: None, group=(3, 2))
    assert ex.tasks == [[[0, 1, 2, 3, 4]], [[5, 6, 7, 8, 9]], [[10]], [[11]]]
    merged = merge_chunks(out, spec, complete=True)
    assert_identical([{n: merged[n][i].item() if hasattr(merged[n][i], "item") else
                       merged[n][i] for n in merged} for i in range(12)], whole.rows())


def test_stale_temporaries_are_removed_once_at_the_start_not_at_every_chunk(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import subprocess
    import sys

    from coopreach.files import atomic

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    spec = SweepSpec.from_dict(grid_spec())
    stale = []
    for folder, name in (("chunks", "chunk-00001.parquet"),
                         ("checksums", "chunk-00001.parquet.sha256")):
        (tmp_path / folder).mkdir(parents=True, exist_ok=True)
        stale.append(tmp_path / folder / f".{name}.{dead}-0123456789ab.tmp")
        stale[-1].write_bytes(b"half a table")
    listings = []
    scan = atomic._remove_stale
    monkeypatch.setattr(atomic, "_remove_stale", lambda *a: listings.append(a) or scan(*a))
    res = run_sweep(spec, tmp_path, executor=InlineExecutor(), progress=False)
    assert res.complete and not any(p.exists() for p in stale)
    # the two folders once, then sweep.toml's and results.parquet's own writes: none per chunk
    chunk_scans = [a for a in listings if a[0].name in ("chunks", "checksums")]
    assert chunk_scans == [(tmp_path / "chunks", None), (tmp_path / "checksums", None)]


def test_a_failed_chunk_write_stops_the_sweep_and_keeps_the_others(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from coopreach.exceptions import SweepError
    from coopreach.sweep import run as run_module

    write = run_module.write_table

    def failing(path: Path, *args: Any, **kwargs: Any) -> Any:
        if path.name == "chunk-00001.parquet":
            raise OSError(28, "No space left on device")
        return write(path, *args, **kwargs)

    monkeypatch.setattr(run_module, "write_table", failing)
    with pytest.raises(SweepError, match=r"a chunk of the sweep failed \(OSError: \[Errno 28\] "
                                         r"No space left on device\); the 2 finished chunks"):
        run_sweep(grid_spec(), tmp_path, executor=InlineExecutor(), progress=False)
    assert sorted(p.name for p in (tmp_path / "chunks").iterdir()) == [
        "chunk-00000.parquet", "chunk-00002.parquet"]
    monkeypatch.undo()
    assert run_sweep(grid_spec(), tmp_path, executor=InlineExecutor(), progress=False).complete
