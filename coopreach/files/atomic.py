"""Files on disk: durable atomic writes (reading ``.npz`` archives is :mod:`coopreach.files.npz`).

:func:`atomic_write` writes a temporary sibling, fsyncs it, renames it into place with
``os.replace`` and fsyncs the folder, so after a crash or a power cut the path holds the old
file or the new one whole, never a part. A temporary file is named
``.NAME.PID-RANDOM.tmp``; one left by a process that was killed (its PID no longer runs) is
removed by the next successful write of the same path. Folders made here get the umask's
permissions (0755 under umask 022), like the files (0644).

"""

from __future__ import annotations

import errno
import os
import re
import secrets
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

_TEMP = re.compile(r"\.(?P<name>.+)\.(?P<pid>\d+)-[0-9a-f]{12}\.(?:tmp|old)")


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
    removed = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    for entry in entries:
        m = _TEMP.fullmatch(entry.name)
        if m is None or m["name"] != path.name or _alive(int(m["pid"])):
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


def atomic_write(path: Path, write: Callable[[Any], Any], mode: str = "wb") -> None:
    """Call ``write(fh)`` on a temporary sibling of ``path``, then rename it into place.

    The data are fsynced before the rename and the folder after it. The temporary file is
    created with ``open(..., "x")``, so the result gets the usual umask-based permissions
    (``tempfile.mkstemp`` would make it private, 0600). On any error the temporary file
    and the folders made for it are removed and ``path`` is left as it was; after success,
    temporary siblings left by killed writers are removed (:func:`remove_stale_temps`).
    """
    path = Path(path)
    made = make_folders(path.parent)
    tmp = temp_sibling(path)
    try:
        with open(tmp, mode.replace("w", "x")) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        remove_folders(made)
        raise
    fsync_dir(path.parent)
    remove_stale_temps(path)


# ---- reading .npz archives -----------------------------------------------------------------
