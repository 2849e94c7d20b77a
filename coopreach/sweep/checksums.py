"""SHA-256 of each chunk file: :func:`record_checksum` after writing, :func:`checksum_problem`.

A chunk's table can pass every check of :func:`~coopreach.sweep.tables.load_chunk` and still
hold changed numbers: of every single-bit flip of one 12 kB Parquet chunk, 898 of about 24,000
were read back with changed values (some in parameter columns). So once a chunk's table is
written, the SHA-256 of its bytes goes into ``DIR/checksums/NAME.sha256`` (written
atomically, in ``sha256sum`` format: ``cd DIR/chunks && sha256sum -c ../checksums/*``), and a
chunk is used only when its bytes still have that hash. A chunk without its checksum file
(the sweep stopped between the two writes, or an older coopreach wrote it) is recomputed too.
"""

from __future__ import annotations

import re
from pathlib import Path

from ..exceptions import SweepError
from ..files.atomic import atomic_write
from .spec import SweepSpec
from .tables import CHUNK_DIR, file_sha256, finished_chunks

CHECKSUM_DIR = "checksums"
"""Folder of the results folder that holds one ``NAME.sha256`` per chunk file."""
_LINE = re.compile(r"(?P<digest>[0-9a-f]{64})  (?P<name>[^\n]+)\n")
MAX_CHECKSUM_BYTES = 1024
"""A checksum file is one line of under 100 characters; more than this is not one."""


def checksum_path(chunk_file: Path) -> Path:
    """``DIR/checksums/NAME.sha256`` of the chunk file ``DIR/chunks/NAME``."""
    chunk_file = Path(chunk_file)
    return chunk_file.parent.parent / CHECKSUM_DIR / f"{chunk_file.name}.sha256"


def record_checksum(chunk_file: Path, sha256: str | None = None, *,
                    remove_stale: bool = True) -> Path:
    """Write the checksum file of ``chunk_file`` (just written) atomically; return its path.

    ``sha256``: the hex SHA-256 of the bytes the writer put in ``chunk_file``
    (:func:`~coopreach.sweep.tables.write_table`'s ``into``); by default the file is read
    and hashed. ``remove_stale``: as for :func:`~coopreach.files.atomic.atomic_write`.
    """
    chunk_file = Path(chunk_file)
    line = f"{sha256 or file_sha256(chunk_file)}  {chunk_file.name}\n"
    target = checksum_path(chunk_file)
    atomic_write(target, lambda fh: fh.write(line), mode="w", remove_stale=remove_stale)
    return target


def checksum_problem(chunk_file: Path) -> str:
    """Why the bytes of ``chunk_file`` are not the ones recorded; ``""`` if they are."""
    chunk_file = Path(chunk_file)
    where = f"{CHECKSUM_DIR}/{chunk_file.name}.sha256"
    try:
        with open(checksum_path(chunk_file), "rb") as fh:
            raw = fh.read(MAX_CHECKSUM_BYTES + 1)
    except FileNotFoundError:
        return (f"it has no checksum ({where} is missing: the sweep stopped before recording "
                "it, or an older coopreach wrote the chunk)")
    except OSError as exc:
        return f"its checksum file {where} cannot be read ({exc.strerror})"
    try:
        m = _LINE.fullmatch(raw.decode("ascii"))
    except UnicodeDecodeError:
        m = None
    if m is None or m["name"] != chunk_file.name:
        return f"its checksum file {where} is damaged (not one line 'SHA256  {chunk_file.name}')"
    try:
        actual = file_sha256(chunk_file)
    except OSError as exc:
        return f"it cannot be read ({exc.strerror})"
    if actual != m["digest"]:
        return (f"its bytes changed since it was written (SHA-256 {actual[:12]}, recorded "
                f"{m['digest'][:12]} in {where})")
    return ""


def check_finished(out: Path, spec: SweepSpec) -> None:
    """Raise :class:`SweepError` if a finished chunk of ``spec`` in ``out`` fails its checksum.

    The chunks :func:`~coopreach.sweep.tables.merge_chunks` reads, checked after it: a chunk
    whose bytes changed since they were written is never merged.
    """
    for c, p in sorted(finished_chunks(out, spec).items()):
        why = checksum_problem(p)
        if why:
            raise SweepError(f"chunk {c} ({CHUNK_DIR}/{p.name} in {str(out)!r}) cannot be used: "
                             f"{why}; rerun `coopreach sweep {Path(out) / 'sweep.toml'}` to "
                             "recompute it")
