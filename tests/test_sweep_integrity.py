"""Sweep integrity (issue 12): a chunk file is used only if it is this sweep's and this chunk's,
bad ones are recomputed with a warning, the final merge finds every run id exactly once, a
folder without its sweep.toml is refused, huge sweeps are refused at once or run lazily, and
bad command lines exit 2 with one line and leave nothing behind."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import re
import shutil
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from sweep_helpers import (
    T_SHORT,
    InlineExecutor,
    InterruptingExecutor,
    assert_same_rows,
    grid_spec,
)

from coopreach.cli import main
from coopreach.sweep import SweepError, SweepSpec, load_results, load_spec, run_sweep, tables

HANG_S = 30
"""A call that should take well under a second is stopped after this long [s] (a hang)."""


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Fail (TimeoutError) instead of hanging when the block runs longer than ``seconds``."""
    def expire(signum: int, frame: Any) -> None:
        raise TimeoutError(f"still running after {seconds} s: hangs")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def files_under(path: Path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


@pytest.fixture
def finished(tmp_path: Path) -> tuple[Path, list[dict]]:
    """A complete sweep of :func:`grid_spec` in ``tmp_path/a`` and its rows."""
    out = tmp_path / "a"
    res = run_sweep(grid_spec(), out, executor=InlineExecutor(), progress=False)
    assert res.complete and len(res) == 12
    return out, res.rows()


def rerun_and_check(out: Path, first: list[dict], caplog: pytest.LogCaptureFixture,
                    warning: str, spec: dict | None = None) -> None:
    """Resume the sweep in ``out``: exactly one chunk reruns, with ``warning``; rows as first."""
    again = InlineExecutor()
    with caplog.at_level(logging.WARNING, logger="coopreach.sweep"):
        res = run_sweep(spec or grid_spec(), out, executor=again, progress=False)
    assert re.search(warning, caplog.text), caplog.text
    assert again.calls == 1, "only the bad chunk reruns"
    assert res["run_id"].tolist() == list(range(12))
    assert_same_rows(res.rows(), first)
    assert_same_rows(load_results(out).rows(), first)


# --------------------------------------------------------------------------------------
# Resume checks each chunk
# --------------------------------------------------------------------------------------
def test_a_chunk_overwritten_by_another_chunk_is_refused_and_recomputed(
        finished: tuple[Path, list[dict]], caplog: pytest.LogCaptureFixture) -> None:
    out, first = finished
    chunks = out / "chunks"
    shutil.copyfile(chunks / "chunk-00000.parquet", chunks / "chunk-00001.parquet")
    (out / "results.parquet").unlink()
    with pytest.raises(SweepError, match=r"chunk 1 \(chunks/chunk-00001.parquet in .*\) cannot "
                                         r"be used: it is chunk 0 \(run ids 0\.\.3\), not chunk "
                                         r"1 \(run ids 4\.\.7\); rerun `coopreach sweep"):
        load_results(out)
    rerun_and_check(out, first, caplog,
                    r"chunk 1 \(chunks/chunk-00001.parquet\) is recomputed: it is chunk 0 \(run "
                    r"ids 0\.\.3\), not chunk 1 \(run ids 4\.\.7\); the file is kept as "
                    r"chunk-00001.parquet.rejected")
    assert (chunks / "chunk-00001.parquet.rejected").is_file()


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _strip_record(p: Path) -> None:  # the same rows, as a coopreach without records wrote them
    import pyarrow.parquet as pq

    pq.write_table(pq.read_table(p).replace_schema_metadata(None), p)


@pytest.mark.parametrize("damage, why", [
    (_truncate, r"it cannot be read \(ArrowInvalid: "),
    (lambda p: p.write_bytes(b""), r"it cannot be read \(ArrowInvalid: .*0 bytes"),
    (lambda p: p.write_bytes(b"PAR1" + bytes(range(256)) * 4 + b"PAR1"),
     r"it cannot be read \((ArrowInvalid|OSError): "),
    (_strip_record, r"it carries no coopreach record \(written by an older coopreach, or not "
                    r"by a sweep\)"),
], ids=["truncated", "empty", "garbage", "no-record"])
def test_a_damaged_chunk_is_recomputed_without_a_pyarrow_traceback(
        finished: tuple[Path, list[dict]], caplog: pytest.LogCaptureFixture,
        damage: Callable[[Path], None], why: str) -> None:
    out, first = finished
    damage(out / "chunks" / "chunk-00001.parquet")
    rerun_and_check(out, first, caplog,
                    r"chunk 1 \(chunks/chunk-00001.parquet\) is recomputed: " + why)


def test_a_truncated_csv_chunk_is_recomputed(tmp_path: Path, caplog: pytest.LogCaptureFixture,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tables, "table_suffix", lambda: ".csv")
    out = tmp_path / "csv"
    first = run_sweep(grid_spec(), out, executor=InlineExecutor(), progress=False).rows()
    p = out / "chunks" / "chunk-00002.csv"
    assert p.read_text().startswith("# coopreach {")  # the record is the first line
    text = p.read_text()
    p.write_text(text[: text.index("\n", len(text) // 2) + 1 + 10])  # cut inside a row
    again = InlineExecutor()
    with caplog.at_level(logging.WARNING, logger="coopreach.sweep"):
        res = run_sweep(grid_spec(), out, executor=again, progress=False)
    assert re.search(r"chunk 2 \(chunks/chunk-00002.csv\) is recomputed: it cannot be read "
                     r"\(ValueError: ", caplog.text), caplog.text
    assert again.calls == 1
    assert_same_rows(res.rows(), first)


def test_a_chunk_of_another_sweep_copied_in_is_recomputed(
        finished: tuple[Path, list[dict]], tmp_path: Path,
        caplog: pytest.LogCaptureFixture) -> None:
    out, first = finished
    other = tmp_path / "other"  # the same grid and run ids, another output step
    run_sweep(grid_spec(dt_out=0.02), other, executor=InlineExecutor(), progress=False)
    shutil.copyfile(other / "chunks" / "chunk-00001.parquet",
                    out / "chunks" / "chunk-00001.parquet")
    rerun_and_check(out, first, caplog,
                    r"chunk 1 \(chunks/chunk-00001.parquet\) is recomputed: it belongs to "
                    r"another sweep \(spec hash [0-9a-f]{12}, this sweep's is [0-9a-f]{12}\)")


def test_a_results_file_of_another_sweep_is_refused(finished: tuple[Path, list[dict]],
                                                    tmp_path: Path) -> None:
    out, _ = finished
    other = tmp_path / "other"
    run_sweep(grid_spec(dt_out=0.02), other, executor=InlineExecutor(), progress=False)
    shutil.copyfile(other / "results.parquet", out / "results.parquet")
    with pytest.raises(SweepError, match=r"results.parquet' belongs to another sweep; delete it "
                                         r"and rerun `coopreach sweep .*sweep.toml`"):
        load_results(out)


def test_a_folder_with_chunks_but_no_sweep_toml_is_refused(
        finished: tuple[Path, list[dict]]) -> None:
    out, _ = finished
    (out / "sweep.toml").unlink()
    before = files_under(out)
    for spec in (grid_spec(), grid_spec(dt_out=0.02)):  # its own sweep, or another one
        with pytest.raises(SweepError, match=r"has 3 chunk files in chunks/ but no sweep.toml, "
                                             r"so nothing says which sweep they belong to; put "
                                             r"that sweep's sweep.toml back"):
            run_sweep(spec, out, executor=InlineExecutor(), progress=False)
    assert files_under(out) == before


def test_a_reordered_grid_is_another_sweep(finished: tuple[Path, list[dict]]) -> None:
    out, _ = finished
    spec = grid_spec()
    spec["grid"] = dict(reversed(list(spec["grid"].items())))  # run r is another grid point
    assert SweepSpec.from_dict(spec).data == SweepSpec.from_dict(grid_spec()).data  # as dicts
    with pytest.raises(SweepError, match=r"holds a different sweep \(differs in \[grid\]\)"):
        run_sweep(spec, out, executor=InlineExecutor(), progress=False)


def test_the_hash_survives_the_stored_description(finished: tuple[Path, list[dict]]) -> None:
    out, _ = finished
    assert load_spec(out / "sweep.toml").sha256 == SweepSpec.from_dict(grid_spec()).sha256
    assert SweepSpec.from_dict(grid_spec(dt_out=0.02)).sha256 != \
        SweepSpec.from_dict(grid_spec()).sha256


# --------------------------------------------------------------------------------------
# What an executor hands back, and the final merge
# --------------------------------------------------------------------------------------
class WrongChunkExecutor(InlineExecutor):
    """Runs the runs of chunk 0 whatever it is asked (a broken plug-in executor)."""

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> cf.Future:
        return super().submit(fn, args[0], [0, 1, 2, 3])


def test_rows_of_another_chunk_from_the_executor_are_not_saved(tmp_path: Path) -> None:
    with pytest.raises(SweepError, match=r"chunk 1 came back with run ids 0\.\.3; expected "
                                         r"run ids 4\.\.7 \(the executor returned rows of other "
                                         r"runs\); the chunk is not saved"):
        run_sweep(grid_spec(), tmp_path, executor=WrongChunkExecutor(), progress=False)
    assert sorted(p.name for p in (tmp_path / "chunks").iterdir()) == ["chunk-00000.parquet"]
    assert not (tmp_path / "results.parquet").exists()


def tamper_after_chunks(monkeypatch: pytest.MonkeyPatch, n: int, action: Callable[[], None]
                        ) -> None:
    """Run ``action`` once the sweep has written ``n`` chunk tables: another actor changing the
    folder after its chunks were checked, before the final merge."""
    from coopreach.sweep import run as run_module

    write, count = run_module.write_table, [0]

    def write_then_tamper(*args: Any, **kwargs: Any) -> Any:
        path = write(*args, **kwargs)
        count[0] += 1
        if count[0] == n:
            action()
        return path

    monkeypatch.setattr(run_module, "write_table", write_then_tamper)


def test_the_final_merge_refuses_a_chunk_overwritten_during_the_run(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    chunks = tmp_path / "chunks"
    tamper_after_chunks(monkeypatch, 3, lambda: shutil.copyfile(chunks / "chunk-00001.parquet",
                                                                chunks / "chunk-00000.parquet"))
    with pytest.raises(SweepError, match=r"chunk 0 \(chunks/chunk-00000.parquet in .*\) cannot "
                                         r"be used: it is chunk 1 \(run ids 4\.\.7\), not chunk "
                                         r"0 \(run ids 0\.\.3\)"):
        run_sweep(grid_spec(), tmp_path, executor=InlineExecutor(), progress=False)
    assert not (tmp_path / "results.parquet").exists()


def test_the_final_merge_refuses_a_missing_run(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    tamper_after_chunks(monkeypatch, 3,
                        lambda: (tmp_path / "chunks" / "chunk-00000.parquet").unlink())
    with pytest.raises(SweepError, match=r"has 8 rows for the sweep's 12 runs \(missing run ids "
                                         r"0\.\.3\); rerun `coopreach sweep`"):
        run_sweep(grid_spec(), tmp_path, executor=InlineExecutor(), progress=False)
    assert not (tmp_path / "results.parquet").exists()
    monkeypatch.undo()
    assert run_sweep(grid_spec(), tmp_path, executor=InlineExecutor(), progress=False).complete


# --------------------------------------------------------------------------------------
# Size: refused before anything is enumerated, or run lazily
# --------------------------------------------------------------------------------------
BILLION_GRID = {"sweep": {"scenario": "planar2-shoulders"},
                "grid": {"lam": [0.001 * i for i in range(1000)],
                         "left_mass_scale": [1.0 + 0.001 * i for i in range(1000)],
                         "Kp": [50.0 + 0.1 * i for i in range(1000)]},
                "run": {"t_final": T_SHORT, "chunk_size": 1}}
"""10^9 runs in 10^9 chunks: 3000 values in the file."""
BILLION_DRAWS = {"sweep": {"scenario": "planar2-shoulders", "mode": "random",
                           "samples": 10**12},
                 "random": {"lam": {"low": 0.0, "high": 1.0}}}


@pytest.mark.parametrize("raw, n", [(BILLION_GRID, "1,000,000,000"),
                                    (BILLION_DRAWS, "1,000,000,000,000")], ids=["grid", "draws"])
def test_a_huge_sweep_fails_fast_with_a_sweep_error(raw: dict, n: str, tmp_path: Path) -> None:
    out = tmp_path / "huge"
    t0 = time.perf_counter()
    with time_limit(HANG_S), pytest.raises(
            SweepError, match=rf"the sweep has {n} runs \(grid .* samples\), above the limit of "
                              r"10,000,000 runs; shrink the grid or the samples, or raise the "
                              r"limit with `coopreach sweep --max-runs \d+`"):
        run_sweep(raw, out, executor=InlineExecutor(), progress=False)
    # under a second: the check needs the grid's shape only (the spec's 3000 values included)
    assert time.perf_counter() - t0 < 1.0
    assert not out.exists(), "nothing is written"


def test_a_billion_runs_with_a_raised_limit_start_at_once_and_resume_lazily(
        tmp_path: Path) -> None:
    from coopreach.sweep.run import MAX_IN_FLIGHT

    out = tmp_path / "huge"
    spec = SweepSpec.from_dict(BILLION_GRID)
    for n_ok, done in ((2, 2), (1, 3)):  # a first start, then a resume
        ex = InterruptingExecutor(n_ok)
        t0 = time.perf_counter()
        with time_limit(HANG_S), pytest.raises(KeyboardInterrupt):
            run_sweep(spec, out, executor=ex, progress=False, max_runs=10**9)
        # 10^9 chunks are never listed nor looked up: a few runs of 0.5 s simulated time
        # (~10 ms each) and the folder set-up take well under the 5 s allowed here
        assert time.perf_counter() - t0 < 5.0
        assert ex.calls == MAX_IN_FLIGHT, "chunks are submitted a window at a time"
        assert sorted(p.name for p in (out / "chunks").iterdir()) == \
            [f"chunk-{c:05d}.parquet" for c in range(done)]
    last = spec.parameters(10**9 - 1)  # from the run id alone, as a worker computes it
    assert [last[k] for k in ("lam", "left_mass_scale", "Kp")] == [
        0.001 * 999, 1.0 + 0.001 * 999, 50.0 + 0.1 * 999]


# --------------------------------------------------------------------------------------
# Command line: one line, exit 2, nothing left behind
# --------------------------------------------------------------------------------------
GOOD_TOML = SweepSpec.from_dict(grid_spec()).to_toml()


def _setup_cli_case(case: str, tmp_path: Path) -> list[str]:
    spec, out = tmp_path / "s.toml", tmp_path / "out"
    spec.write_text(GOOD_TOML)
    if case == "missing spec":
        return ["sweep", str(tmp_path / "nope.toml"), "--out", str(out)]
    if case == "malformed toml":
        spec.write_text("[sweep\nscenario = 1\n")
    elif case == "unknown parameter":
        spec.write_text(GOOD_TOML.replace("lam = ", "lamda = "))
    elif case == "out is a file":
        out.write_text("not a folder\n")
    elif case == "out under a file":
        (tmp_path / "file").write_text("x\n")
        out = tmp_path / "file" / "out"
    elif case == "chunks but no sweep.toml":
        (out / "chunks").mkdir(parents=True)
        (out / "chunks" / "chunk-00000.parquet").write_bytes(b"someone else's")
    elif case == "a billion runs":
        spec.write_text(SweepSpec.from_dict(BILLION_GRID).to_toml())
    elif case == "over --max-runs":
        return ["sweep", str(spec), "--out", str(out), "--max-runs", "11"]
    return ["sweep", str(spec), "--out", str(out)]


@pytest.mark.parametrize("case, message", [
    ("missing spec", r"no sweep description '.*nope.toml'; pass a .toml or .json file"),
    ("malformed toml", r"cannot parse '.*s.toml': "),
    ("unknown parameter", r"unknown sweep parameter 'lamda' in \[grid\] \(did you mean 'lam'"),
    ("out is a file", r"the results folder '.*out' is a file; pass --out with a folder"),
    ("out under a file", r"cannot create the results folder '.*out' \(Not a directory\)"),
    ("chunks but no sweep.toml", r"has 1 chunk file in chunks/ but no sweep.toml"),
    ("a billion runs", r"the sweep has 1,000,000,000 runs .* above the limit of 10,000,000 runs"),
    ("over --max-runs", r"the sweep has 12 runs \(grid 2 x 2 x 3 x 1 samples\), above the "
                        r"limit of 11 runs"),
])
def test_cli_sweep_bad_input_exits_2_with_one_line_and_leaves_nothing(
        case: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture,
        monkeypatch: pytest.MonkeyPatch) -> None:
    argv = _setup_cli_case(case, tmp_path)
    monkeypatch.chdir(tmp_path)
    before = files_under(tmp_path)
    with time_limit(HANG_S):
        status = main(argv)
    captured = capsys.readouterr()
    assert status == 2
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert re.search(message, err), err
    assert captured.out == "", "nothing is announced before the checks pass"
    assert files_under(tmp_path) == before, "no file or folder is left behind"
