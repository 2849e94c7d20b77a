"""Result files on disk: fsynced, umask permissions, whole after kill -9, nothing left over."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from coopreach import load_trajectory, scenarios
from coopreach.cli import main
from coopreach.exceptions import SimulationDiverged
from coopreach.results.run_folder import write_run
from coopreach.trajectory import atomic_write

SCENARIO = "planar2-shared-base"


@pytest.fixture(scope="module")
def short_run():
    """0.2 s of the smallest scenario (21 samples)."""
    return scenarios.get(SCENARIO).simulate(t_final=0.2)


def test_atomic_write_fsyncs_the_file_before_the_rename_and_the_folder_after(tmp_path,
                                                                             monkeypatch):
    """The order that makes a rename durable: data on disk, rename, folder entry on disk."""
    events: list[tuple[str, str]] = []
    fsync, replace = os.fsync, os.replace

    def recording_fsync(fd: int) -> None:
        kind = "folder" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file"
        events.append(("fsync", kind))
        fsync(fd)

    def recording_replace(src, dst) -> None:
        events.append(("replace", Path(dst).name))
        replace(src, dst)

    monkeypatch.setattr(os, "fsync", recording_fsync)
    monkeypatch.setattr(os, "replace", recording_replace)
    atomic_write(tmp_path / "x.bin", lambda fh: fh.write(b"payload"))
    assert events == [("fsync", "file"), ("replace", "x.bin"), ("fsync", "folder")]
    assert (tmp_path / "x.bin").read_bytes() == b"payload"


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_run_folders_and_files_follow_the_umask(umask, short_run, tmp_path):
    """Folders 0777 & ~umask (0755 under 022), files 0666 & ~umask (0644): today the run
    folder is 0700 (tempfile.mkdtemp) while its files are 0644."""
    old = os.umask(umask)
    try:
        folder = write_run(tmp_path / "out" / "deeper" / SCENARIO, short_run, plots=False)
    finally:
        os.umask(old)
    mode = lambda p: stat.S_IMODE(os.stat(p).st_mode)  # noqa: E731
    for made in (tmp_path / "out", tmp_path / "out" / "deeper", folder):
        assert mode(made) == 0o777 & ~umask, (made, oct(mode(made)))
    for name in ("trajectory.npz", "summary.json"):
        assert mode(folder / name) == 0o666 & ~umask, (name, oct(mode(folder / name)))


WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from coopreach.trajectory import Trajectory
    N = int(sys.argv[2])  # random samples: they do not compress, so the write takes a while
    rng = np.random.default_rng(0)
    w = lambda *shape: rng.standard_normal((N, *shape))
    traj = Trajectory(t=np.arange(N) * 1e-3, q_left=w(2), q_right=w(2), v_left=w(2),
                      v_right=w(2), tau_left=w(2), tau_right=w(2), x_left=w(2), x_right=w(2),
                      x_d=np.zeros(2), storage=w(), storage_left=w(), storage_right=w(),
                      storage_coupling=w(), dissipation=w(), sign_map=-np.ones(2), q=w(4))
    print("writing", flush=True)
    traj.save(sys.argv[1])
    print("done", flush=True)
""")


def test_kill_9_mid_write_leaves_the_old_file_whole(short_run, tmp_path):
    """SIGKILL while a 67 MB trajectory is being written: the old file stays whole, the
    killed writer's temporary file is left, and the next successful write removes it."""
    target = short_run.save(tmp_path / "run.npz")
    old = target.read_bytes()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    child = subprocess.Popen([sys.executable, "-c", WRITER, str(target), "300000"],
                             stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert child.stdout.readline().strip() == "writing"
        deadline = time.monotonic() + 60  # the 67 MB write takes ~3 s; the first MB far less
        temps: list[Path] = []
        while time.monotonic() < deadline and child.poll() is None:
            temps = [p for p in tmp_path.glob(".run.npz.*.tmp") if p.stat().st_size > 2**20]
            if temps:
                break
            time.sleep(0.01)
        assert temps, "the writer never got 1 MB into its temporary file"
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL
    assert target.read_bytes() == old  # never a partial file
    np.testing.assert_array_equal(load_trajectory(target).t, short_run.t)
    assert [p.name for p in tmp_path.glob(".run.npz.*.tmp")] == [temps[0].name]
    short_run.save(target)  # the next successful write of the same path cleans up
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]


def test_stale_temporaries_of_live_writers_are_kept(short_run, tmp_path):
    """Only a temporary file whose writer no longer runs is removed: one named after a
    running process (this one) may be another write in progress."""
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, timeout=60, check=True)
    dead = int(done.stdout)  # exited and reaped above
    stale = tmp_path / f".run.npz.{dead}-0123456789ab.tmp"
    live = tmp_path / f".run.npz.{os.getpid()}-0123456789ab.tmp"
    other = tmp_path / f".other.npz.{dead}-0123456789ab.tmp"
    for p in (stale, live, other):
        p.write_bytes(b"partial")
    short_run.save(tmp_path / "run.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["run.npz", live.name,
                                                                 other.name])


@pytest.mark.parametrize("failure", [KeyboardInterrupt, SimulationDiverged])
def test_a_failed_run_leaves_no_folder(failure, tmp_path, monkeypatch, capsys):
    """Interrupted or diverged runs create nothing (today: an empty output folder)."""

    def fail(self, *args, **kwargs):
        if failure is SimulationDiverged:
            raise SimulationDiverged("simulation diverged at t = 0.1 s", 0.1, None)
        raise KeyboardInterrupt

    monkeypatch.setattr(scenarios.Scenario, "simulate", fail)
    out = tmp_path / "new" / "deeper"
    code = main(["run", SCENARIO, "--t-final", "1", "--out", str(out)])
    assert code == (130 if failure is KeyboardInterrupt else 1)
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_removes_the_folders_it_made(tmp_path, monkeypatch):
    """A write that fails after creating --out (and its parents) removes them again."""
    from coopreach.results import run_folder as results

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(results, "save_plots", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        main(["run", SCENARIO, "--t-final", "0.1", "--out", str(tmp_path / "new" / "deeper")])
    assert list(tmp_path.iterdir()) == []


def test_a_failed_rewrite_keeps_the_previous_run(short_run, tmp_path, monkeypatch):
    """Rewriting a run folder that fails half-way leaves the previous folder as it was."""
    from coopreach.results import run_folder as results

    folder = write_run(tmp_path / SCENARIO, short_run, plots=False)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(results, "save_plots", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        write_run(folder, short_run, plots=True)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [SCENARIO]


@pytest.mark.slow
def test_a_failed_reproduce_removes_what_it_wrote_and_keeps_what_was_there(tmp_path,
                                                                          monkeypatch, capsys):
    """reproduce fails after its first experiment's runs: its new run folders go, the
    user's file and an earlier run folder stay."""
    from coopreach.studies import report

    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    earlier = write_run(out / "planar2-shoulders", scenarios.get("planar2-shoulders").simulate(
        t_final=0.1), plots=False)
    earlier_files = {p.name: p.read_bytes() for p in earlier.iterdir()}

    def boom(*args, **kwargs):
        raise SimulationDiverged("simulation diverged at t = 0.1 s", 0.1, None)

    monkeypatch.setattr(report, "save_plots", boom)
    assert main(["reproduce", "--t-final", "0.1", "--out", str(out), "--quiet"]) == 1
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "planar2-shoulders"]
    assert {p.name: p.read_bytes() for p in earlier.iterdir()} == earlier_files
