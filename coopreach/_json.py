"""Strict JSON for every file coopreach writes: non-finite numbers become ``null``.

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
from collections.abc import Mapping
from typing import Any

import numpy as np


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
