"""The registry of term kinds: a term class registers itself under its ``kind``.

``term_kinds()`` lists them, ``term_class(kind)`` returns one; an unknown kind is an
:class:`~coopreach.exceptions.UnknownNameError` that lists the known kinds, and a kind
registered twice is an error. The contract tests run over every registered kind.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TypeVar

from ..exceptions import CoopreachError, UnknownNameError
from .base import Term

T = TypeVar("T", bound=type[Term])
_KINDS: dict[str, type[Term]] = {}


def register_term(cls: T) -> T:
    """Class decorator: register a :class:`Term` subclass under ``cls.kind``.

    Raises
    ------
    CoopreachError
        If the kind is empty or already registered by another class (a class of the same
        name from the same module or the same file, e.g. a notebook cell run again or a user's
        file imported by ``--term`` and by a script, replaces the old one).
    """
    kind = getattr(cls, "kind", "")
    if not kind:
        raise CoopreachError(f"{cls.__name__} has no kind; set the class attribute `kind`")
    old = _KINDS.get(kind)
    same = old is not None and old.__qualname__ == cls.__qualname__ and (
        old.__module__ == cls.__module__ or _source(old) == _source(cls) is not None)
    if old is not None and old is not cls and not same:  # a re-run cell or file may redefine
        raise CoopreachError(f"term kind {kind!r} is registered twice ({_KINDS[kind].__name__} "
                             f"and {cls.__name__}); pick another kind")
    _KINDS[kind] = cls
    return cls


def _source(cls: type) -> str | None:
    """The resolved path of the file that defines ``cls``, or None (a notebook cell)."""
    module = sys.modules.get(cls.__module__)
    path = getattr(module, "__file__", None)
    return str(Path(path).resolve()) if path else None


def term_kinds() -> list[str]:
    """Registered term kinds, in registration order."""
    return list(_KINDS)


def term_class(kind: str) -> type[Term]:
    """The term class registered as ``kind``."""
    if kind not in _KINDS:
        raise UnknownNameError(f"no term kind {kind!r}; registered: {list(_KINDS)}")
    return _KINDS[kind]
