"""Files on disk: durable atomic writes (reading ``.npz`` archives is :mod:`coopreach.files.npz`).

:func:`atomic_write` writes a temporary sibling, fsyncs it, renames it into place with
``os.replace`` and fsyncs the folder, so after a crash or a power cut the path holds the old
file or the new one whole, never a part. A temporary file is named
``.NAME.PID-RANDOM.tmp``; one left by a process that was killed (its PID no longer runs) is
removed by the next successful write of the same path. Folders made here get the umask's
permissions (0755 under umask 022), like the files (0644). Only a regular file (or nothing) is
replaced: a folder, a named pipe, a device or a socket at the path is refused with a
:class:`NotARegularFileError`, so writing an output never swaps a special file for a regular
one (``--png /dev/full`` as root, ``--html`` onto a FIFO).

"""

from __future__ import annotations

import errno
import os
import re
import secrets
import shutil
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..exceptions import CoopreachError

_TEMP = re.compile(r"\.(?P<name>.+)\.(?P<pid>\d+)-[0-9a-f]{12}\.(?:tmp|old)")


class NotARegularFileError(CoopreachError, OSError):
    """An output path names something other than a regular file (a folder, FIFO, device...).

    An ``OSError`` (``errno`` ``EISDIR`` for a folder, else ``EINVAL``) whose ``strerror`` is
    the whole one-line message, so callers that report ``exc.strerror`` say it.
    """

    def __str__(self) -> str:
        return str(self.strerror)


_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def check_output_path(path: str | os.PathLike[str]) -> None:
    """Refuse an output ``path`` that exists and is not a regular file (links followed).

    Raises
    ------
    NotARegularFileError
        ``path`` (or what a symbolic link there points to) is a folder, a FIFO, a device,
        a socket or another special file.
    """
    try:
        mode = os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return  # nothing there (or a dangling link, which the rename replaces)
    except OSError:
        return  # unreadable: the write itself reports why
    if stat.S_ISREG(mode):
        return
    kind = next((name for test, name in _KINDS if test(mode)), "a special file")
    code = errno.EISDIR if stat.S_ISDIR(mode) else errno.EINVAL
    raise NotARegularFileError(
        code, f"{str(path)!r} is {kind}, not a regular file; coopreach writes its outputs "
        "as new regular files and replaces only regular files: name a file path (or '-' for "
        "standard output where the option allows it)", str(path))


def temp_sibling(path: Path, kind: str = "tmp") -> Path:
    """A fresh hidden sibling ``.NAME.PID-RANDOM.<kind>`` of ``path``."""
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(6)}.{kind}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: runs, as another user
        return True
    return True


def remove_stale_temps(path: Path) -> list[Path]:
    """Remove the temporary siblings of ``path`` left by processes that no longer run.

    A sibling ``.NAME.PID-RANDOM.tmp`` (or ``.old``) whose PID is not a running process was
    left by a killed writer; one whose PID runs may be another writer's work in progress and
    is kept. Returns what was removed.
    """
    return _remove_stale(Path(path).parent, Path(path).name)


def remove_stale_temps_in(folder: Path) -> list[Path]:
    """:func:`remove_stale_temps` of every file of ``folder``: one listing of the folder.

    For a writer of many files into one folder (a sweep's chunk tables), which writes them
    with ``atomic_write(..., remove_stale=False)``: listing the folder after each write cost
    2.7 ms per write with 6,250 files there, so the writes of a large sweep took time
    quadratic in its chunks.
    """
    return _remove_stale(Path(folder), None)


def _remove_stale(folder: Path, name: str | None) -> list[Path]:
    """The stale temporaries in ``folder`` (of the file ``name``, or of any), removed."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        m = _TEMP.fullmatch(entry.name)
        if m is None or (name is not None and m["name"] != name) or _alive(int(m["pid"])):
            continue
        p = Path(entry.path)
        try:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(p)
            else:
                p.unlink()
            removed.append(p)
        except OSError:
            pass
    return removed


def fsync_dir(directory: Path) -> None:
    """Flush a folder's entries (a rename into it) to disk; a no-op where unsupported."""
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:  # some file systems cannot fsync a folder
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF, errno.EROFS):
            raise
    finally:
        os.close(fd)


def make_folders(directory: Path) -> list[Path]:
    """Create ``directory`` and its missing parents (umask permissions); return those made.

    The list runs from the outermost folder made to ``directory``, so a caller that fails
    later can remove exactly what it created (:func:`remove_folders`).
    """
    directory = Path(directory)
    missing = []
    p = directory
    while not os.path.lexists(p):
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    made = []
    for folder in reversed(missing):
        try:
            os.mkdir(folder)
        except FileExistsError:
            continue
        except OSError:
            remove_folders(made)
            raise
        made.append(folder)
    if made:
        fsync_dir(made[0].parent)
    return made


def remove_folders(made: list[Path]) -> None:
    """Remove the folders of :func:`make_folders` that are still empty, innermost first."""
    for folder in reversed(made):
        try:
            folder.rmdir()
        except OSError:
            pass


def replace_folder(directory: Path, fill: Callable[[Path], Any]) -> Path:
    """Build ``directory`` whole with ``fill(tmp)`` in a hidden sibling, then rename it in.

    The folder appears complete or not at all: ``fill`` writes into a new hidden sibling
    ``.NAME.PID-RANDOM.tmp`` (mode 0o777 & ~umask, unlike ``tempfile.mkdtemp``'s 0700),
    which is fsynced and renamed into place, and the parent fsynced. An existing
    ``directory`` is first moved aside and removed after the rename; on any error (an
    interrupt included) the sibling and the folders made for it are removed and the previous
    ``directory`` is put back. After success, siblings left by killed writers are removed.
    The caller checks beforehand that ``directory`` may be replaced.

    Returns
    -------
    Path
        ``directory``.
    """
    directory = Path(directory)
    made = make_folders(directory.parent)
    tmp = temp_sibling(directory)
    old = None
    try:
        os.mkdir(tmp)
        fill(tmp)
        fsync_dir(tmp)
        if os.path.lexists(directory):
            old = temp_sibling(directory, "old")
            os.replace(directory, old)
        os.replace(tmp, directory)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not os.path.lexists(directory):
            os.replace(old, directory)  # put the previous folder back
            old = None
        remove_folders(made)
        raise
    fsync_dir(directory.parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    remove_stale_temps(directory)
    return directory


def atomic_write(path: Path, write: Callable[[Any], Any], mode: str = "wb", *,
                 remove_stale: bool = True) -> None:
    """Call ``write(fh)`` on a temporary sibling of ``path``, then rename it into place.

    The data are fsynced before the rename and the folder after it. The temporary file is
    created with ``open(..., "x")``, so the result gets the usual umask-based permissions
    (``tempfile.mkstemp`` would make it private, 0600). On any error the temporary file
    and the folders made for it are removed and ``path`` is left as it was; after success,
    temporary siblings left by killed writers are removed (:func:`remove_stale_temps`), unless
    ``remove_stale`` is false (the caller removes them once, :func:`remove_stale_temps_in`).

    Raises
    ------
    NotARegularFileError
        ``path`` is a folder, FIFO, device or socket (checked before writing and again
        before the rename): only a regular file or a missing path is replaced.
    """
    path = Path(path)
    check_output_path(path)
    made = make_folders(path.parent)
    tmp = temp_sibling(path)
    try:
        with open(tmp, mode.replace("w", "x")) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        check_output_path(path)  # again: the write may have taken a while
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        remove_folders(made)
        raise
    fsync_dir(path.parent)
    if remove_stale:
        remove_stale_temps(path)


# ---- reading .npz archives -----------------------------------------------------------------
