"""Atomic file writes: a temporary sibling, then ``os.replace`` (never half-written)."""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import Any


def atomic_write(path: Path, write: Callable[[Any], Any], mode: str = "wb") -> None:
    """Call ``write(fh)`` on a temporary sibling of ``path``, then rename it into place.

    The temporary file is created with ``open(..., "x")``, so the result gets the usual
    umask-based permissions (``tempfile.mkstemp`` would make it private, 0600). On any
    error the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
    try:
        with open(tmp, mode.replace("w", "x")) as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
