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
import re
import socket
import stat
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


_LOCK_TEXT = re.compile(r"(process \d+ on .* since .*)?\s*")
"""What a lock file holds: empty, or the line :func:`folder_lock` writes."""
MAX_LOCK_BYTES = 4096
"""A lock file larger than this [bytes] is not one :func:`folder_lock` wrote (its line has
under 300 characters)."""


def _refuse(path: Path, what: str) -> SweepError:
    return SweepError(f"the lock file {str(path)!r} {what}; it is not a lock file coopreach "
                      "wrote, and coopreach overwrites only its own: move it away, or pick "
                      "another --out")


def _open_lock_file(path: Path) -> int:
    """Open (or create) the lock file: never through a link, never a file of someone else.

    ``O_NOFOLLOW`` refuses a symbolic link (its target may be any file of the user's), and
    ``O_NONBLOCK`` keeps a FIFO from blocking the open; the descriptor must then be a regular
    file with one name (a hard link would let the write reach another name).
    """
    flags = (os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
             | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    try:
        fd = os.open(path, flags, 0o644)
    except OSError as exc:
        if os.path.islink(path):
            raise _refuse(path, f"is a symbolic link (to {os.readlink(path)!r})") from None
        raise SweepError(f"cannot open the lock file {str(path)!r} ({exc.strerror}); pass "
                         "--out with a folder you can write to") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise _refuse(path, "is not a regular file")
        if st.st_nlink != 1:
            raise _refuse(path, f"has {st.st_nlink} names (a hard link to another file)")
    except BaseException:
        os.close(fd)
        raise
    return fd


def _check_lock_text(fd: int, path: Path) -> None:
    """Refuse a lock file whose text is not what :func:`folder_lock` writes (or empty)."""
    size = os.fstat(fd).st_size
    text = os.pread(fd, MAX_LOCK_BYTES, 0) if size <= MAX_LOCK_BYTES else b""
    try:
        ok = size <= MAX_LOCK_BYTES and _LOCK_TEXT.fullmatch(text.decode("utf-8")) is not None
    except UnicodeDecodeError:
        ok = False
    if not ok:
        raise _refuse(path, f"holds {size} bytes of something else")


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
    fd = _open_lock_file(path)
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
        _check_lock_text(fd, path)
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        os.ftruncate(fd, 0)  # a lock file of this module (just checked), never another file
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
