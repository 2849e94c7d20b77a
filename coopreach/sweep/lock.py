"""One process per results folder: :func:`folder_lock`, an ``fcntl.flock`` on ``DIR/sweep.lock``.

The lock belongs to an open file, so the kernel releases it when the holder closes the file
or dies, however it dies (SIGKILL included); a lock file left behind is harmless. The file
holds the holder's pid, host and start time, which the refusal names. The local pool's
workers close their inherited copy of the descriptor at start (:func:`close_inherited`).
Where ``fcntl`` is missing (Windows) there is no lock.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

from ..exceptions import SweepError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

LOCK_NAME = "sweep.lock"
"""Name of the lock file in a results folder."""

_HELD: set[int] = set()
"""Descriptors of the locks this process holds (a forked worker closes its copies)."""


def _holder(fd: int) -> str:
    try:
        text = os.pread(fd, 300, 0).decode("utf-8", "replace").strip()
    except OSError:
        text = ""
    return text or "another process, which has not yet written its pid"


@contextlib.contextmanager
def folder_lock(out: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold the lock of results folder ``out`` (which must exist) for the ``with`` block.

    Raises
    ------
    SweepError
        Another process holds it (the message names its pid), or the lock file cannot be
        opened.
    """
    path = Path(out) / LOCK_NAME
    if fcntl is None:  # pragma: no cover - Windows
        yield path
        return
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise SweepError(f"cannot open the lock file {str(path)!r} ({exc.strerror}); pass "
                         "--out with a folder you can write to") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepError(
                f"the results folder {str(out)!r} is in use by {_holder(fd)} (lock "
                f"{str(path)!r}); wait for that sweep to finish or stop it, or pick another "
                "--out") from None
        except OSError as exc:
            raise SweepError(f"cannot lock {str(path)!r} ({exc.strerror}); put the results "
                             "folder on a local file system, or pick another --out") from None
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"process {os.getpid()} on {socket.gethostname()} since {stamp}\n"
                  .encode(), 0)
        _HELD.add(fd)
        try:
            yield path
        finally:
            _HELD.discard(fd)
    finally:
        os.close(fd)  # releases the lock


def close_inherited() -> None:
    """In a forked child: close the copies of this process's lock descriptors.

    The parent keeps its lock (a flock belongs to the open file, which the parent still
    has open); the child just stops pinning it, so the lock goes when the parent does.
    """
    for fd in list(_HELD):
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()
