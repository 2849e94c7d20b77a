"""Files on disk: durable atomic writes, and ``.npz`` archives read header first.

:func:`atomic_write` writes a temporary sibling, fsyncs it, renames it into place with
``os.replace`` and fsyncs the folder, so after a crash or a power cut the path holds the old
file or the new one whole, never a part. A temporary file is named
``.NAME.PID-RANDOM.tmp``; one left by a process that was killed (its PID no longer runs) is
removed by the next successful write of the same path. Folders made here get the umask's
permissions (0755 under umask 022), like the files (0644).

:class:`NpzArchive` opens an ``.npz`` without numpy's guessing (an ``.npz`` that is not a
zip would be tried as a pickle): it checks the zip, reads each array's header (shape, dtype)
before any data, refuses object arrays, and reports truncation or corruption as
:class:`~coopreach.exceptions.DataFileError`.
"""

from __future__ import annotations

import errno
import math
import os
import re
import secrets
import shutil
import stat
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import DataFileError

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
MAX_MEMBERS = 256
"""Arrays an archive may hold; coopreach writes 19."""
_READ_ERRORS = (ValueError, EOFError, OSError, zipfile.BadZipFile, zlib.error, RuntimeError,
                NotImplementedError, KeyError, TypeError, SyntaxError, OverflowError)
"""What numpy and zipfile raise on a truncated, corrupted or exotic archive member."""


class NpzArchive:
    """An ``.npz`` archive opened for checked reading.

    Parameters
    ----------
    path : path
        The archive.
    what : str
        What the file is, for messages (e.g. ``"trajectory file"``).

    Attributes
    ----------
    headers : dict of str to (tuple, numpy.dtype)
        Shape and dtype of every array, read from the headers only.

    Raises
    ------
    DataFileError
        If the file is missing, a folder, empty, not a zip archive, truncated or corrupted,
        holds too many members, or an array of Python objects (a pickle).
    """

    def __init__(self, path: str | os.PathLike[str], what: str = "file") -> None:
        self.path = Path(path)
        self.label = f"{what} {os.fspath(path)!r}"
        self._zip = self._open()
        try:
            self.headers = self._read_headers()
        except BaseException:
            self._zip.close()
            raise

    def __enter__(self) -> NpzArchive:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Close the archive."""
        self._zip.close()

    def error(self, message: str) -> DataFileError:
        """A :class:`DataFileError` about this file."""
        return DataFileError(f"{self.label} {message}")

    def _open(self) -> zipfile.ZipFile:
        hint = "pass a .npz written by coopreach (e.g. results/NAME/trajectory.npz)"
        try:
            st = self.path.stat()
        except FileNotFoundError:
            kind = "is a symbolic link to a missing file" if self.path.is_symlink() \
                else "does not exist"
            raise self.error(f"{kind}; {hint}") from None
        except OSError as exc:
            raise self.error(f"cannot be read ({exc.strerror}); {hint}") from None
        if stat.S_ISDIR(st.st_mode):
            raise self.error(f"is a folder, not a .npz file; {hint}")
        if not stat.S_ISREG(st.st_mode):
            raise self.error(f"is not a regular file; {hint}")
        if st.st_size == 0:
            raise self.error(f"is empty (0 bytes); expected a .npz (zip) archive; {hint}")
        try:
            with open(self.path, "rb") as fh:
                head = fh.read(6)
        except OSError as exc:
            raise self.error(f"cannot be read ({exc.strerror}); {hint}") from None
        if head.startswith(b"\x93NUMPY"):
            raise self.error(f"is a single .npy array, not a .npz archive of named arrays; {hint}")
        if not head.startswith(b"PK"):
            raise self.error(f"is not a .npz (zip) archive: it starts with {head[:4]!r}, not "
                             f"b'PK'; it is corrupted or another kind of file (pickles are "
                             f"never loaded); {hint}")
        try:
            zf = zipfile.ZipFile(self.path)
        except _READ_ERRORS as exc:
            raise self.error(f"is truncated or corrupted: not a readable zip archive ({exc}); "
                             f"{hint}") from None
        return zf

    def _read_headers(self) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        infos = self._zip.infolist()
        if len(infos) > MAX_MEMBERS:
            raise self.error(f"holds {len(infos)} members, more than the {MAX_MEMBERS} a "
                             "trajectory archive may hold")
        headers = {}
        for info in infos:
            if not info.filename.endswith(".npy"):
                continue
            key = info.filename[:-4]
            try:
                with self._zip.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    shape, _, dtype = _read_array_header(fh, version)
            except _READ_ERRORS as exc:
                raise self.error(f"is truncated or corrupted: the header of array {key!r} "
                                 f"cannot be read ({exc})") from None
            if dtype.hasobject:
                raise self.error(f"holds array {key!r} of Python objects (dtype {dtype}), "
                                 "which would need unpickling; coopreach writes numbers and "
                                 "strings only and never loads pickles")
            headers[key] = (tuple(int(n) for n in shape), dtype)
        return headers

    def nbytes(self, keys: Any) -> int:
        """Bytes the arrays ``keys`` take once read (from their headers) [bytes]."""
        total = 0
        for key in keys:
            shape, dtype = self.headers[key]
            total += math.prod(shape) * dtype.itemsize
        return total

    def read(self, key: str) -> np.ndarray:
        """The array ``key``, read and checked against its header."""
        shape, dtype = self.headers[key]
        try:
            with self._zip.open(f"{key}.npy") as fh:
                arr = np.lib.format.read_array(fh, allow_pickle=False)
        except _READ_ERRORS as exc:
            raise self.error(f"is truncated or corrupted: array {key!r} cannot be read "
                             f"({exc})") from None
        if arr.shape != shape or arr.dtype != dtype:  # pragma: no cover - numpy checks it
            raise self.error(f"array {key!r} does not match its header")
        return arr


def _read_array_header(fh: Any, version: tuple[int, int]) -> tuple[Any, bool, np.dtype]:
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(fh, max_header_size=10_000)
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(fh, max_header_size=10_000)
    raise ValueError(f".npy format version {version}, which coopreach never writes")
