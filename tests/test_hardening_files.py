"""Hardening III (issue 25), files and services: a bit-flipped chunk is recomputed (D14), a
URDF mimic joint is refused (D17), the sweep lock never follows a link nor overwrites another
file (D18), an output never replaces a special file (D19), a service that is not Dask is
named as such (D20)."""

from __future__ import annotations

import contextlib
import copy
import logging
import os
import re
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sweep_helpers import InlineExecutor, assert_same_rows, grid_spec

from coopreach.cli import main
from coopreach.exceptions import CoopreachError, ModelError, SchedulerUnreachable
from coopreach.files.atomic import NotARegularFileError, atomic_write, check_output_path
from coopreach.model import load_robot_model, mimic_locks
from coopreach.sweep import SweepError, SweepSpec, load_results, run_sweep, tables
from coopreach.sweep.checksums import checksum_path
from coopreach.sweep.lock import LOCK_NAME, folder_lock

CHUNK = "chunk-00001.parquet"
"""The chunk the bit-flip tests damage (runs 4..7 of the 12-run grid)."""


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    """A complete sweep of :func:`grid_spec` (12 runs, 3 chunks), computed once."""
    out = tmp_path_factory.mktemp("sweep") / "a"
    res = run_sweep(grid_spec(), out, executor=InlineExecutor(), progress=False)
    assert res.complete
    return out, res.rows()


@pytest.fixture
def folder(finished: tuple[Path, list[dict]], tmp_path: Path) -> Path:
    """A fresh copy of the finished sweep's folder."""
    import shutil

    out = tmp_path / "a"
    shutil.copytree(finished[0], out)
    return out


class ReplayExecutor(InlineExecutor):
    """Hands back the rows a first run computed for the runs asked (a recomputation that
    costs nothing: the rows are the same arithmetic's, so equal to the last bit)."""

    def __init__(self, rows: list[dict]) -> None:
        super().__init__()
        self.by_id = {r["run_id"]: r for r in rows}

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Any:
        return super().submit(lambda: [copy.deepcopy(self.by_id[r]) for r in args[1]])


def changed(cols: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> bool:
    """Whether a chunk's columns differ from ``want``'s (wall times aside)."""
    return set(cols) != set(want) or any(
        n != "elapsed_s" and not np.array_equal(c, want[n], equal_nan=c.dtype != object)
        for n, c in cols.items())


def flipped(data: bytes, position: int, bit: int) -> bytes:
    out = bytearray(data)
    out[position] ^= 1 << bit
    return bytes(out)


# --------------------------------------------------------------------------------------
# D14: a chunk whose bytes changed is recomputed, never merged
# --------------------------------------------------------------------------------------
def test_every_sampled_bit_flip_of_a_chunk_is_recomputed(
        folder: Path, finished: tuple[Path, list[dict]]) -> None:
    """Before the checksums, 898 of ~24,000 single-bit flips of a 12 kB chunk were merged with
    changed values. A sample of positions: every 97th byte and the first and last 8 (the
    Parquet magic, the footer length and the footer's end), one bit each."""
    first = finished[1]
    chunk = folder / "chunks" / CHUNK
    good = chunk.read_bytes()
    n = len(good)
    positions = sorted({*range(0, n, 97), *range(8), *range(n - 8, n)})
    accepted = []
    for k, pos in enumerate(positions):
        chunk.write_bytes(flipped(good, pos, k % 8))
        replay = ReplayExecutor(first)
        res = run_sweep(grid_spec(), folder, executor=replay, progress=False)
        if replay.calls != 1:
            accepted.append(pos)
            continue
        assert_same_rows(res.rows(), first)
        assert chunk.read_bytes() == good, "the recomputed chunk is the unflipped one"
        for p in (folder / "chunks").glob("*.rejected*"):
            p.unlink()
    assert not accepted, f"{len(accepted)} of {len(positions)} flips merged: {accepted[:10]}"
    assert len(positions) > 100  # a 12 kB chunk: ~130 positions


def test_a_flipped_chunk_is_really_recomputed_and_refused_by_load_results(
        folder: Path, finished: tuple[Path, list[dict]],
        caplog: pytest.LogCaptureFixture) -> None:
    chunk = folder / "chunks" / CHUNK
    good = chunk.read_bytes()
    # the first flip that every check but the checksum passes, its values changed (D14)
    spec = SweepSpec.from_dict(grid_spec())
    want = tables.load_chunk(chunk, spec, 1)[0]
    assert want is not None
    for pos in range(len(good)):
        chunk.write_bytes(flipped(good, pos, 0))
        cols, _ = tables.load_chunk(chunk, spec, 1)
        if cols is not None and changed(cols, want):
            break
    else:
        pytest.fail("no bit flip at bit 0 of any byte is readable with changed values")
    (folder / "results.parquet").unlink()
    with pytest.raises(SweepError, match=r"chunk 1 \(chunks/chunk-00001.parquet in .*\) cannot "
                                         r"be used: its bytes changed since it was written "
                                         r"\(SHA-256 [0-9a-f]{12}, recorded [0-9a-f]{12} in "
                                         r"checksums/chunk-00001.parquet.sha256\); rerun"):
        load_results(folder)
    again = InlineExecutor()
    with caplog.at_level(logging.WARNING, logger="coopreach.sweep"):
        res = run_sweep(grid_spec(), folder, executor=again, progress=False)
    assert re.search(r"chunk 1 \(chunks/chunk-00001.parquet\) is recomputed: its bytes changed "
                     r"since it was written", caplog.text), caplog.text
    assert again.calls == 1
    assert_same_rows(res.rows(), finished[1])
    assert_same_rows(load_results(folder).rows(), finished[1])


@pytest.mark.parametrize("damage, why", [
    (lambda p: p.unlink(), r"it has no checksum \(checksums/chunk-00001.parquet.sha256 is "
                           r"missing"),
    (lambda p: p.write_text("0" * 64 + "  chunk-00001.parquet\n"),
     r"its bytes changed since it was written \(SHA-256 [0-9a-f]{12}, recorded 000000000000"),
    (lambda p: p.write_text("not a checksum\n"), r"its checksum file .* is damaged"),
], ids=["missing", "other-hash", "garbage"])
def test_a_chunk_without_its_checksum_is_recomputed(
        folder: Path, finished: tuple[Path, list[dict]], caplog: pytest.LogCaptureFixture,
        damage: Any, why: str) -> None:
    damage(checksum_path(folder / "chunks" / CHUNK))
    replay = ReplayExecutor(finished[1])
    with caplog.at_level(logging.WARNING, logger="coopreach.sweep"):
        res = run_sweep(grid_spec(), folder, executor=replay, progress=False)
    assert re.search(r"chunk 1 \(chunks/chunk-00001.parquet\) is recomputed: " + why,
                     caplog.text), caplog.text
    assert replay.calls == 1
    assert_same_rows(res.rows(), finished[1])
    nothing = InlineExecutor()
    run_sweep(grid_spec(), folder, executor=nothing, progress=False)
    assert nothing.calls == 0, "the recomputed chunk got its checksum back"


# --------------------------------------------------------------------------------------
# D17: URDF mimic joints
# --------------------------------------------------------------------------------------
def mimic_urdf(mimic: str) -> str:
    """A planar three-link arm whose second joint carries ``mimic`` (a <mimic .../> or "")."""
    inertial = ('<inertial><mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" '
                'iyy="0.01" iyz="0" izz="0.01"/></inertial>')
    joint = '<axis xyz="0 0 1"/><limit effort="1" velocity="1" lower="-3" upper="3"/>'
    return (f'<robot name="mimic"><link name="base"/><link name="l1">{inertial}</link>'
            f'<link name="l2">{inertial}</link>'
            f'<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>{joint}'
            '</joint><joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>'
            f'<origin xyz="0.2 0 0"/>{joint}{mimic}</joint><link name="l3">{inertial}</link>'
            '<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>'
            f'<origin xyz="0.2 0 0"/>{joint}</joint></robot>')


@pytest.mark.parametrize("mimic, message", [
    ('<mimic joint="no_such_joint"/>', r"joint 'j2' in m.urdf has <mimic joint='no_such_joint'>"
                                       r", which is not a <joint> of the file"),
    ("<mimic/>", r"joint 'j2' in m.urdf has <mimic joint=None>, which is not a <joint>"),
    ('<mimic joint="j2"/>', r"joint 'j2' in m.urdf has a <mimic> of itself"),
    ('<mimic joint="j1" multiplier="2"/>', r"joint 'j2' of '.*m.urdf' mimics joint 'j1' \(a "
                                           r"<mimic> tag\), and 'j2' is not locked; coopreach "
                                           r"does not model mimic joints"),
], ids=["missing-joint", "no-joint", "itself", "free-follower"])
def test_a_mimic_joint_is_refused_with_one_line_naming_it(tmp_path: Path, mimic: str,
                                                          message: str) -> None:
    path = tmp_path / "m.urdf"
    path.write_text(mimic_urdf(mimic))
    with pytest.raises(ModelError, match=message) as exc:
        load_robot_model(path)
    assert "\n" not in str(exc.value)
    if "no_such" in mimic or "itself" in message:  # locking cannot make a bad mimic good
        with pytest.raises(ModelError, match=message):
            load_robot_model(path, active_joints=["j1"])


def test_a_mimic_pair_loads_only_with_both_joints_locked(tmp_path: Path) -> None:
    path = tmp_path / "m.urdf"
    path.write_text(mimic_urdf('<mimic joint="j1" multiplier="2"/>'))
    with pytest.raises(ModelError, match=r"'j1' is not locked"):
        load_robot_model(path, locked_joints={"j2": 0.0})  # j1 moves, j2 would not follow
    assert mimic_locks(path) == {"j2": None, "j1": None}
    assert load_robot_model(path, locked_joints=mimic_locks(path)).model.nv == 1
    assert load_robot_model(mimic_urdf_free(tmp_path)).model.nv == 3


def mimic_urdf_free(tmp_path: Path) -> Path:
    path = tmp_path / "free.urdf"
    path.write_text(mimic_urdf(""))
    return path


def test_the_panda_needs_its_mimic_fingers_locked() -> None:
    with pytest.raises(ModelError, match=r"joint 'panda_finger_joint2' of .* mimics joint "
                                         r"'panda_finger_joint1'"):
        load_robot_model("panda")
    assert load_robot_model("panda", locked_joints=mimic_locks("panda")).model.nv == 7


# --------------------------------------------------------------------------------------
# D18: the lock file
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("make, why", [
    (lambda lock, victim: lock.symlink_to(victim), r"is a symbolic link \(to '.*victim.txt'\)"),
    (lambda lock, victim: os.link(victim, lock), r"has 2 names \(a hard link to another file\)"),
    (lambda lock, victim: lock.write_text("my notes\n"), r"holds 9 bytes of something else"),
    (lambda lock, victim: os.mkfifo(lock), r"is not a regular file"),
], ids=["symlink", "hardlink", "foreign-text", "fifo"])
def test_the_lock_never_follows_a_link_nor_overwrites_another_file(
        tmp_path: Path, make: Any, why: str) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "out"
    out.mkdir()
    lock = out / LOCK_NAME
    make(lock, victim)
    before = lock.read_text() if lock.is_file() else None
    with pytest.raises(SweepError, match=rf"the lock file '.*sweep.lock' {why}; it is not a "
                                         r"lock file coopreach wrote"):
        with folder_lock(out):
            pass
    assert victim.read_text() == "precious\n"
    if before is not None:
        assert lock.read_text() == before


def test_a_symlinked_lock_exits_2_on_the_command_line(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "DIR"
    out.mkdir()
    (out / "sweep.toml").write_text(SweepSpec.from_dict(grid_spec()).to_toml())
    (out / LOCK_NAME).symlink_to("../victim.txt")
    assert main(["sweep", str(out / "sweep.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "symbolic link" in err, err
    assert victim.read_text() == "precious\n"
    assert not (out / "chunks").exists(), "nothing ran"


def test_a_lock_file_of_an_earlier_sweep_is_reused(tmp_path: Path) -> None:
    (tmp_path / LOCK_NAME).write_text("process 1 on somewhere since 2026-01-01T00:00:00\n")
    with folder_lock(tmp_path):
        assert re.fullmatch(rf"process {os.getpid()} on .* since .*\n",
                            (tmp_path / LOCK_NAME).read_text())


# --------------------------------------------------------------------------------------
# D19: outputs replace regular files only
# --------------------------------------------------------------------------------------
def test_the_atomic_writer_refuses_special_files(tmp_path: Path) -> None:
    fifo = tmp_path / "p.html"
    os.mkfifo(fifo)
    link = tmp_path / "link.html"
    link.symlink_to(fifo)
    folder = tmp_path / "d.png"
    folder.mkdir()
    for path, kind in ((fifo, "a named pipe"), (link, "a named pipe"), (folder, "a folder")):
        with pytest.raises(NotARegularFileError, match=rf"is {kind}.*, not a regular file"
                           ) as exc:
            atomic_write(path, lambda fh: fh.write(b"x"))
        assert isinstance(exc.value, CoopreachError) and isinstance(exc.value, OSError)
    assert fifo.exists() and not fifo.is_file() and link.is_symlink() and folder.is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.png", "link.html", "p.html"]
    with pytest.raises(NotARegularFileError, match=r"'/dev/null' is a character device"):
        check_output_path("/dev/null")  # stat only: nothing is written near /dev
    atomic_write(tmp_path / "ok.txt", lambda fh: fh.write(b"x"))  # a new path is fine
    atomic_write(tmp_path / "ok.txt", lambda fh: fh.write(b"y"))  # and a regular file
    assert (tmp_path / "ok.txt").read_bytes() == b"y"


def test_view_refuses_a_fifo_and_writes_html_to_stdout(
        tmp_path: Path, capsys: pytest.CaptureFixture,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    os.mkfifo("p.html")
    assert main(["view", "planar2-shared-base", "--html", "p.html", "--t-final", "0.05"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "named pipe (FIFO), not a regular file" in err, err
    assert not Path("p.html").is_file()
    assert main(["view", "planar2-shared-base", "--html", "-", "--t-final", "0.05"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("<!DOCTYPE html>") and captured.out.rstrip().endswith(
        "</html>")
    assert sorted(os.listdir(tmp_path)) == ["p.html"], "nothing else is written"


def test_sweep_plot_refuses_a_fifo(folder: Path, capsys: pytest.CaptureFixture) -> None:
    fifo = folder / "plot.png"
    os.mkfifo(fifo)
    metric = load_results(folder).metric_names[0]
    status = main(["sweep-plot", str(folder), "--metric", metric, "--x", "lam", "--y",
                   "left_mass_scale", "--png", str(fifo)])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1, err
    assert "named pipe (FIFO), not a regular file" in err, err
    assert not fifo.is_file()


# --------------------------------------------------------------------------------------
# D20: a --scheduler address answered by something that is not Dask
# --------------------------------------------------------------------------------------
PROBE_TIMEOUT_S = 1.0
"""Connection timeout of the tests below [s]; a refusal must come within 5x that."""
HOLD_S = 8.0
"""How long the test services hold a connection [s]: a client that waits for them (the
defect) fails the time bound after this long instead of hanging."""


@contextlib.contextmanager
def tcp_service(reply: bytes | None) -> Iterator[str]:
    """A plain TCP server on 127.0.0.1 (loopback only) that sends ``reply`` to each client
    and holds the connection for :data:`HOLD_S` (``None``: it says nothing); yields its
    address."""
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(0.2)
    stop = threading.Event()
    held: list[socket.socket] = []

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except (TimeoutError, OSError):
                continue
            held.append(conn)
            if reply is not None:
                with contextlib.suppress(OSError):
                    conn.sendall(reply)
            timer = threading.Timer(HOLD_S, conn.close)
            timer.daemon = True
            timer.start()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    finally:
        stop.set()
        thread.join(timeout=5)
        for conn in held:
            conn.close()
        server.close()


HTTP = b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\nhello"


@pytest.mark.parametrize("reply, why", [
    (HTTP, r"the service there is not Dask \(it began with b'HTTP/1.1'\)"),
    (None, r"within 1 s \(something accepted the connection but sent nothing\)"),
], ids=["http", "silent"])
def test_a_service_that_is_not_dask_is_named_within_the_timeout(reply: bytes | None,
                                                                 why: str) -> None:
    pytest.importorskip("distributed")
    from coopreach.sweep.engines import connect

    with tcp_service(reply) as address:
        t0 = time.monotonic()
        with pytest.raises(SchedulerUnreachable, match=rf"no Dask scheduler answered at "
                                                       rf"'{address}'.*{why}"):
            connect(address, timeout_s=PROBE_TIMEOUT_S)
        assert time.monotonic() - t0 < 5 * PROBE_TIMEOUT_S


def test_sweep_with_a_non_dask_scheduler_exits_2(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("distributed")
    spec = tmp_path / "s.toml"
    spec.write_text(SweepSpec.from_dict(grid_spec()).to_toml())
    with tcp_service(HTTP) as address:
        status = main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--scheduler",
                       address])
    err = capsys.readouterr().err.strip()
    assert status == 2, err
    assert len(err.splitlines()) == 1 and "no Dask scheduler answered" in err, err
    assert "out of memory" not in err
