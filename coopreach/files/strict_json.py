"""Strict JSON for every file coopreach writes, and guards for the texts it reads.

Reading: :func:`text_depth` measures how deep a TOML or JSON text nests before a parser
recurses into it (refused above :data:`MAX_DEPTH`), :func:`nesting_depth` the same of a
parsed value, and :func:`shown` / :func:`cut` quote a received value in a message without
failing on an integer of 5 000 digits or a list nested 100 000 deep.

Writing: non-finite numbers become ``null``.

Python's :func:`json.dumps` writes ``NaN``, ``Infinity`` and ``-Infinity`` by default, which
are not JSON (RFC 8259): strict readers (``jq``, JavaScript's ``JSON.parse``, most
languages' parsers) refuse the file. :func:`strict` replaces every non-finite float (also
inside lists, tuples, dicts, numpy arrays and scalars) by ``None``, and :func:`dumps`
writes the result with ``allow_nan=False``, so a value that slipped through raises instead
of producing a file that is not JSON. A ``null`` therefore means "not finite" (an undefined
measure, an infinite settling time, a torque ratio of an arm without effort limits).

>>> dumps({"ratio": float("inf"), "t": [0.5, float("nan")]})
'{"ratio": null, "t": [0.5, null]}'
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

MAX_SHOWN = 60
"""Most characters of a received value quoted in a message (the rest is cut, marked …)."""
MAX_DEPTH = 32
"""Deepest nesting of lists and tables read from ``--set``, a sweep file or ``info_json``.

A parameter's value is a number, a string or a flat list; deeper nesting is refused before
the parsers recurse (TOML at ~1 000 levels, JSON at ~100 000 levels end in a RecursionError).
"""


def shown(value: Any) -> str:
    """``repr(value)`` for a message, cut to :data:`MAX_SHOWN` characters.

    An integer too large for ``repr`` (over 4 300 digits) or a list nested too deeply for it
    is described instead of raising.
    """
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 200:
        digits = int(value.bit_length() * math.log10(2)) + 1
        return f"an integer of about {digits} digits"
    try:
        text = repr(value)
    except (ValueError, RecursionError):
        return f"a {type(value).__name__} nested too deeply to print"
    return cut(text)


def cut(text: str, limit: int = MAX_SHOWN) -> str:
    """``text`` for a one-line message: control characters escaped, cut to ``limit``.

    A longer text keeps its start and its end (a path keeps its file name), marked ``…``.
    """
    text = "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in str(text))
    if len(text) <= limit:
        return text
    head = (limit - 1) * 2 // 3
    return text[:head] + "…" + text[len(text) - (limit - 1 - head):]


def nesting_depth(value: Any, limit: int = MAX_DEPTH) -> int:
    """Depth of nested lists, tuples and mappings in ``value`` (0: a scalar), up to ``limit + 1``.

    Iterative, so a value nested deeper than the recursion limit is measured too.
    """
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, Mapping):
            children: Iterable[Any] = item.values()
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        depth += 1
        deepest = max(deepest, depth)
        if deepest > limit:
            return deepest
        stack.extend((child, depth) for child in children)
    return deepest


def text_depth(text: str) -> int:
    """Deepest nesting of ``[``/``{`` in ``text``, brackets inside quoted strings excluded.

    How deep a TOML or JSON parser recurses on ``text``: measured before parsing, so a
    text too deep for the parser is refused with a message instead of a RecursionError.
    """
    deepest = depth = 0
    quote = ""
    escaped = False
    for ch in text:
        if quote:
            if escaped:
                escaped = False
            elif ch == "\\" and quote == '"':
                escaped = True
            elif ch == quote or ch == "\n":
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth = max(depth - 1, 0)
    return deepest


def strict(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None``; numpy values as Python's.

    Dicts, lists and tuples (as lists) are rebuilt; other objects are returned as they are.
    """
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    return value


def dumps(value: Any, **kwargs: Any) -> str:
    """:func:`json.dumps` of :func:`strict` ``(value)`` with ``allow_nan=False``.

    ``kwargs`` go to :func:`json.dumps` (``indent``, ``default``, ...); a ``default``'s
    result is made strict too.
    """
    default = kwargs.pop("default", None)
    if default is not None:
        kwargs["default"] = lambda obj: strict(default(obj))
    return json.dumps(strict(value), allow_nan=False, **kwargs)
