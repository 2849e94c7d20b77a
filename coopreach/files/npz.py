"""Reading ``.npz`` archives without trusting them: :class:`NpzArchive`.

It opens an ``.npz`` without numpy's guessing (an ``.npz`` that is not a zip would be tried
as a pickle): it checks the zip, reads each array's header (shape, dtype) before any data
(so sizes can be budgeted), refuses object arrays, and reports truncation or corruption as
:class:`~coopreach.exceptions.DataFileError`.
"""

from __future__ import annotations

import math
import os
import stat
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import DataFileError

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
