"""Sweeps and processes (issue 12): one process per results folder (an fcntl lock), and no pool
worker outlives `coopreach sweep`, however it dies (SIGKILL, SIGTERM, SIGHUP).

Every test starts `coopreach sweep` in its own session (process group) and kills that group in
a ``finally``, so a failing test leaves nothing behind. Processes are found through /proc.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import tomllib

from coopreach.cli import main
from coopreach.sweep import SweepSpec, tables
from coopreach.sweep.lock import LOCK_NAME, folder_lock

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").is_file(),
                                reason="finds processes through /proc (Linux)")

N_WORKERS = 2
"""Workers of the local pool in these tests."""
SLOW_TOML = """[sweep]
scenario = "planar2-shoulders"
[grid]
lam = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
left_mass_scale = [1.0, 2.0, 3.0, 4.0]
[run]
t_final = 2000.0
method = "rk4"
dt_out = 0.1
chunk_size = 1
"""
"""40 runs of 2000 s simulated time on fixed-step RK4 (dt = 1 ms: 8e6 evaluations each), ~0.6 s
of work each here: a sweep busy for ~12 s on two workers, so that it is still running when
killed a few seconds after its start. A fixed step count keeps the work from shrinking as
the engine gets faster (the adaptive 200 s runs this spec had took 0.6 s each when it was
written, 0.04 s with issue 28's engine, and the sweep ended before the test's second
process came)."""
START_S = 60.0
"""Longest wait for the sweep to reach the state a test needs (imports, first chunks) [s]."""
GONE_S = 5.0
"""Every worker must be gone this long after its parent died [s]: prctl's signal arrives at
once and the watchdog polls every 0.5 s; the rest is slack for a loaded 2-core machine."""


# --------------------------------------------------------------------------------------
# Processes through /proc
# --------------------------------------------------------------------------------------
def _stat(pid: int) -> tuple[str, int, int] | None:
    """``(state, ppid, start time)`` of ``pid``, or None if there is no such process."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    rest = text[text.rindex(")") + 2:].split()
    return rest[0], int(rest[1]), int(rest[19])


def descendants(pid: int) -> dict[int, int]:
    """Every process below ``pid`` (children, their children, ...): pid -> start time."""
    stats = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (s := _stat(int(entry))) is not None:
            stats[int(entry)] = s
    found: dict[int, int] = {}
    frontier = [pid]
    while frontier:
        parent = frontier.pop()
        for p, (_, ppid, start) in stats.items():
            if ppid == parent and p not in found:
                found[p] = start
                frontier.append(p)
    return found


def alive(procs: dict[int, int]) -> list[int]:
    """Which of ``procs`` still run (the same process: same start time; not a zombie)."""
    out = []
    for p, start in procs.items():
        s = _stat(p)
        if s is not None and s[2] == start and s[0] not in "ZX":
            out.append(p)
    return out


def wait_for(what: str, cond: Callable[[], Any], proc: subprocess.Popen, log: Path,
             timeout: float = START_S) -> Any:
    """Poll ``cond`` until it is truthy; fail if ``proc`` ends first or after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended (status {proc.returncode}) before {what}: "
                        f"{log.read_text()}")
        if time.monotonic() > deadline:
            pytest.fail(f"no {what} within {timeout} s: {log.read_text()}")
        time.sleep(0.02)


def gone_within(procs: dict[int, int], timeout: float) -> tuple[list[int], float]:
    """Wait until none of ``procs`` runs; the survivors after ``timeout`` and the time taken."""
    t0 = time.monotonic()
    while alive(procs) and time.monotonic() - t0 < timeout:
        time.sleep(0.02)
    return alive(procs), time.monotonic() - t0


@contextlib.contextmanager
def started(argv: list[str], tmp_path: Path) -> Iterator[tuple[subprocess.Popen, Path]]:
    """Start ``argv`` in its own session; yield it and its log file; kill its group at the end."""
    log = tmp_path / f"log-{len(list(tmp_path.glob('log-*')))}.txt"
    with open(log, "w") as fh:
        proc = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        yield proc, log
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # the group: the sweep and any worker left
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=10)


def sweep_argv(spec: Path, out: Path, patch: str = "") -> list[str]:
    """``python -m coopreach sweep``; with ``patch``, the same after running that code."""
    args = ["sweep", str(spec), "--out", str(out), "--workers", str(N_WORKERS),
            "--no-progress"]
    if not patch:
        return [sys.executable, "-m", "coopreach", *args]
    code = ("import sys\nimport coopreach.sweep.engines as engines\n" + patch +
            "\nfrom coopreach.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    return [sys.executable, "-c", code, *args]


@pytest.fixture
def slow_spec(tmp_path: Path) -> Path:
    spec = tmp_path / "slow.toml"
    spec.write_text(SLOW_TOML)
    return spec


def n_chunks(out: Path) -> int:
    return len(list((out / "chunks").glob("chunk-*.parquet"))) if (out / "chunks").is_dir() \
        else 0


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def workers_of(proc: subprocess.Popen) -> dict[int, int]:
    """Every descendant of ``proc`` once its pool workers are up, else {}.

    The workers are the descendants without children of their own, other than the resource
    tracker (a fork server, under forkserver, has the workers as children).
    """
    found = descendants(proc.pid)
    parents = {s[1] for p in found if (s := _stat(p)) is not None}
    workers = [p for p in found if p not in parents and b"resource_tracker" not in _cmdline(p)]
    return found if len(workers) >= N_WORKERS else {}


# --------------------------------------------------------------------------------------
# No orphans
# --------------------------------------------------------------------------------------
FORKSERVER = ("import threading, time\n"  # a second thread: the pool starts a fork server
              "threading.Thread(target=time.sleep, args=(600,), daemon=True).start()\n"
              "assert engines._start_method() == 'forkserver'")


@pytest.mark.slow  # ~4 s each: a fresh interpreter, imports, a few chunks
@pytest.mark.parametrize("patch", [
    "",
    "engines._start_watchdog = lambda *args: None",
    "engines._parent_death_signal = lambda: False",
    FORKSERVER,
], ids=["prctl-and-watchdog", "prctl-only", "watchdog-only", "forkserver"])
def test_sigkill_of_the_sweep_leaves_no_worker(patch: str, slow_spec: Path,
                                               tmp_path: Path) -> None:
    out = tmp_path / "out"
    with started(sweep_argv(slow_spec, out, patch), tmp_path) as (proc, log):
        wait_for("first chunk", lambda: n_chunks(out) >= 1, proc, log)  # workers are busy
        workers = wait_for(f"{N_WORKERS} workers", lambda: workers_of(proc), proc, log)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        survivors, took = gone_within(workers, GONE_S)
        assert not survivors, f"workers {survivors} outlived their parent by {GONE_S} s"
        print(f"{patch or 'both'}: every descendant gone {took:.2f} s after the parent's SIGKILL")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_sigterm_stops_the_sweep_cleanly_keeps_its_chunks_and_leaves_no_worker(
        sig: signal.Signals, slow_spec: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    with started(sweep_argv(slow_spec, out), tmp_path) as (proc, log):
        wait_for("first chunk", lambda: n_chunks(out) >= 1, proc, log)
        workers = wait_for(f"{N_WORKERS} workers", lambda: workers_of(proc), proc, log)
        seen = n_chunks(out)
        proc.send_signal(sig)
        status = proc.wait(timeout=30)  # the workers are ended, not waited for
        survivors, _ = gone_within(workers, GONE_S)
        text = log.read_text()
    assert (status, survivors) == (128 + sig, []), (
        f"exit status {status}; workers {survivors} outlived the parent's {sig.name}; {text}")
    assert "Traceback" not in text, text
    assert re.search(rf"stopped by {sig.name}: \d+ of 40 chunks are saved in .*out/chunks; rerun "
                     r"`coopreach sweep .*sweep.toml` to resume", text), text
    spec = SweepSpec.from_dict(tomllib.loads(SLOW_TOML))
    saved = tables.finished_chunks(out, spec)
    assert seen <= len(saved) < 40
    assert all(tables.check_chunk(p, spec, c) == "" for c, p in saved.items())
    assert not list(out.rglob(".*.tmp")), "no half-written file"
    with folder_lock(out):  # released
        pass


# --------------------------------------------------------------------------------------
# One process per folder
# --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_two_processes_cannot_run_one_folder(slow_spec: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    lock = out / LOCK_NAME
    with started(sweep_argv(slow_spec, out), tmp_path) as (first, log):
        wait_for("first chunk", lambda: n_chunks(out) >= 1, first, log)
        second = subprocess.run([*sweep_argv(slow_spec, out)], capture_output=True, text=True,
                                timeout=120, stdin=subprocess.DEVNULL, start_new_session=True)
        assert second.returncode == 2, second.stderr
        err = second.stderr.strip()
        assert len(err.splitlines()) == 1 and "Traceback" not in err, err
        assert re.search(rf"coopreach sweep: error: the results folder '.*out' is in use by "
                         rf"process {first.pid} on \S+ since \S+ \(lock '.*{LOCK_NAME}'\); wait "
                         r"for that sweep to finish or stop it, or pick another --out", err), err
        assert second.stdout == ""
        assert lock.read_text().startswith(f"process {first.pid} ")
        os.kill(first.pid, signal.SIGKILL)
        first.wait(timeout=10)
        with folder_lock(out):  # the kernel released it with the dead holder
            assert lock.read_text().startswith(f"process {os.getpid()} ")


def test_cli_sweep_on_a_folder_locked_by_another_process_exits_2_and_leaves_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    spec, out = tmp_path / "s.toml", tmp_path / "out"
    spec.write_text(SLOW_TOML)
    out.mkdir()
    hold = ("import fcntl, os, sys, time\n"
            f"fd = os.open({str(out / LOCK_NAME)!r}, os.O_RDWR | os.O_CREAT)\n"
            "fcntl.flock(fd, fcntl.LOCK_EX)\n"
            "os.write(fd, b'process %d on test since now' % os.getpid())\n"
            "print('held', flush=True)\ntime.sleep(60)\n")
    with started([sys.executable, "-c", hold], tmp_path) as (holder, log):
        wait_for("the lock", lambda: "held" in log.read_text(), holder, log)
        before = sorted(str(p) for p in tmp_path.rglob("*") if p.name != log.name)
        status = main(["sweep", str(spec), "--out", str(out), "--workers", "1"])
        captured = capsys.readouterr()
        after = sorted(str(p) for p in tmp_path.rglob("*") if p.name != log.name)
    assert status == 2
    err = captured.err.strip()
    assert len(err.splitlines()) == 1, err
    assert re.search(rf"is in use by process {holder.pid} on test since now", err), err
    assert captured.out == "" and after == before
