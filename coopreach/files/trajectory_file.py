"""Reading a trajectory file, checked before anything is drawn or computed from it.

:func:`read_trajectory_file` opens an ``.npz`` written by
:meth:`~coopreach.trajectory.Trajectory.save` through :class:`~coopreach.files.npz.NpzArchive`
(never unpickling), then checks its keys, dtypes, shapes (consistent with ``t``), sizes
(within the budgets, read from the array headers before any data), finite values and
strictly increasing ``t``, and an ``info_json`` that is a JSON object nested at most
:data:`MAX_INFO_DEPTH` deep; a bad file raises :class:`~coopreach.exceptions.DataFileError`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..budget import (
    DEFAULT_MAX_BYTES,
    DEFAULT_MAX_SAMPLES,
    ENV_MAX_BYTES,
    ENV_MAX_SAMPLES,
    resolve_limit,
)
from ..exceptions import BudgetExceeded, DataFileError
from .npz import NpzArchive
from .strict_json import MAX_DEPTH, text_depth

MAX_INFO_DEPTH = MAX_DEPTH
"""Deepest nesting of lists and objects read from ``info_json`` (a run's record nests 3 deep).
"""

_PER_SAMPLE: dict[str, tuple[str, ...]] = {
    "t": (), "q_left": ("nq",), "q_right": ("nq",), "v_left": ("nv",), "v_right": ("nv",),
    "tau_left": ("nv",), "tau_right": ("nv",), "x_left": ("k",), "x_right": ("k",),
    "storage": (), "storage_left": (), "storage_right": (), "storage_coupling": (),
    "dissipation": (),
}
"""Arrays of one row per sample, shape (N, *axes): nq and nv per arm, k end-point coordinates."""
_FIXED: dict[str, tuple[str, ...]] = {"x_d": ("k",), "sign_map": ("nv",)}
_STRINGS = ("info_json", "scenario")
ARRAY_FIELDS = (*_PER_SAMPLE, *_FIXED, "q")
"""Every array :meth:`Trajectory.save` writes (``q`` is the stacked (N, 2 nq) copy)."""
REQUIRED_FIELDS = tuple(f for f in ARRAY_FIELDS if f != "q")
"""What :func:`load_trajectory` needs; files without ``q`` get it empty, as the class does."""
_SYMBOLS = {"N": "samples (rows of t)", "nq": "joint positions per arm",
            "nv": "joint velocities per arm", "k": "end-point coordinates (2 or 3)"}


@dataclass(frozen=True)
class TrajectoryFile:
    """What :func:`read_trajectory_file` found: checked float64 arrays, ``info``, scenario."""

    arrays: dict[str, np.ndarray]
    info: dict[str, Any]
    scenario: str


def _layout_error(npz: NpzArchive, key: str, shape: tuple[int, ...], axes: tuple[str, ...],
                  dims: dict[str, int]) -> DataFileError:
    expected = "(" + ", ".join(str(dims.get(a, a)) for a in axes) + ("," if len(axes) == 1
                                                                      else "") + ")"
    known = "; ".join(f"{a} = {dims[a]} {_SYMBOLS[a]}" for a in _SYMBOLS if a in dims)
    return npz.error(f"has {key!r} of shape {shape}, expected {expected}"
                     + (f" ({known})" if known else " (N >= 1 samples, k = 2 or 3)")
                     + "; it was not written by Trajectory.save or was altered")


def _check_layout(npz: NpzArchive) -> dict[str, int]:
    """Check every array's dtype and shape from the headers; return N, nq, nv, k."""
    dims: dict[str, int] = {}
    heads = npz.headers
    for key in _STRINGS:
        if key in heads and (heads[key][0] != () or heads[key][1].kind != "U"):
            raise npz.error(f"has {key!r} of shape {heads[key][0]} and dtype {heads[key][1]}, "
                            "expected one string (shape (), dtype <U)")
    layout = {**{k: ("N", *a) for k, a in _PER_SAMPLE.items()}, **_FIXED}
    for key, axes in layout.items():
        if key not in heads:
            continue
        shape, dtype = heads[key]
        if dtype.kind not in "fiu":
            raise npz.error(f"has {key!r} of dtype {dtype}, expected real numbers (float64)")
        if len(shape) != len(axes):
            raise _layout_error(npz, key, shape, axes, dims)
        for axis, n in zip(axes, shape, strict=True):
            if axis not in dims:
                low = 1 if axis != "k" else 2
                high = 3 if axis == "k" else None
                if n < low or (high is not None and n > high):
                    raise _layout_error(npz, key, shape, axes, dims)
                dims[axis] = n
            elif dims[axis] != n:
                raise _layout_error(npz, key, shape, axes, dims)
    if "q" in heads:
        shape, dtype = heads["q"]
        if dtype.kind not in "fiu":
            raise npz.error(f"has 'q' of dtype {dtype}, expected real numbers (float64)")
        stacked = ("N", "2nq") if "nq" in dims else ("N", "nq_left + nq_right")
        n_rows = dims.get("N")
        if shape != (0, 0) and (len(shape) != 2 or (n_rows is not None and shape[0] != n_rows)
                                or ("nq" in dims and shape[1] != 2 * dims["nq"])
                                or 0 in shape):
            dims_q = {**dims, **({"2nq": 2 * dims["nq"]} if "nq" in dims else {})}
            raise _layout_error(npz, "q", shape, stacked, dims_q)  # type: ignore[arg-type]
    return dims


def check_sample_times(t: np.ndarray, label: str, error: type[Exception]) -> None:
    """Raise ``error`` unless ``t`` (N,) holds finite, strictly increasing times [s]."""
    check_finite(t, "t", label, error)
    steps = np.diff(t)
    if steps.size and not np.all(steps > 0):
        i = int(np.flatnonzero(~(steps > 0))[0])
        raise error(f"{label} has sample times that do not increase: t[{i}] = "
                    f"{float(t[i])!r} s, t[{i + 1}] = {float(t[i + 1])!r} s; the times of a "
                    "trajectory strictly increase")


def check_finite(arr: np.ndarray, name: str, label: str, error: type[Exception]) -> None:
    """Raise ``error`` naming the first entry of ``arr`` that is NaN or infinite."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        n = int(bad.sum())
        raise error(f"{label} has {n} non-finite value{'s' if n > 1 else ''} in {name!r} "
                    f"(the first, at index {idx if len(idx) > 1 else idx[0]}, is {arr[idx]}); "
                    "a trajectory holds finite numbers only")


def read_trajectory_file(path: str | os.PathLike[str],
                         required: tuple[str, ...] = REQUIRED_FIELDS, *,
                         max_samples: int | None = None, max_bytes: int | None = None
                         ) -> TrajectoryFile:
    """Read and check a trajectory ``.npz`` before anything uses it.

    Checked, in order: the file is a readable zip of ``.npy`` arrays without Python objects
    (:class:`~coopreach.files.atomic.NpzArchive`); it holds every key of ``required``; every array
    has a real dtype and a shape consistent with the others (N rows of ``t``, nq, nv, k); N
    and the bytes to read are within the budgets (:func:`coopreach.budget.check_run_size`'s
    ``max_samples`` and ``max_bytes``, also read from ``COOPREACH_MAX_SAMPLES`` and
    ``COOPREACH_MAX_BYTES``) -- all from the headers, before any data is read; then the
    values are finite (``x_d`` may be all NaN: no target) and ``t`` strictly increases.

    Raises
    ------
    DataFileError
        Naming what was found and what is expected.
    BudgetExceeded
        If the file holds more samples or bytes than the budgets allow.
    """
    with NpzArchive(path, "trajectory file") as npz:
        missing = [k for k in required if k not in npz.headers]
        if missing:
            held = sorted(npz.headers) or "no arrays"
            raise npz.error(f"lacks {missing}; it holds {held}; a trajectory file holds "
                            f"{list(REQUIRED_FIELDS)}, as Trajectory.save writes them")
        dims = _check_layout(npz)
        n = dims.get("N", 0)
        limit_n = resolve_limit(max_samples, ENV_MAX_SAMPLES, DEFAULT_MAX_SAMPLES,
                                "output samples")
        if n > limit_n:
            raise BudgetExceeded(f"{npz.label} holds {n:,} samples, above the budget of "
                                 f"{limit_n:,}; raise it with max_samples= or the environment "
                                 f"variable {ENV_MAX_SAMPLES}")
        keys = [k for k in (*ARRAY_FIELDS, *_STRINGS) if k in npz.headers]
        need = npz.nbytes(keys)
        limit_b = resolve_limit(max_bytes, ENV_MAX_BYTES, DEFAULT_MAX_BYTES, "bytes")
        if need > limit_b:
            raise BudgetExceeded(f"{npz.label} holds {need:,} bytes of arrays, above the budget "
                                 f"of {limit_b:,}; raise it with max_bytes= or the environment "
                                 f"variable {ENV_MAX_BYTES}")
        raw = {k: npz.read(k) for k in keys}
        label = npz.label
    arrays = {k: np.asarray(raw[k], dtype=np.float64) for k in ARRAY_FIELDS if k in raw}
    for key, arr in arrays.items():
        if key == "x_d" and arr.size and np.all(np.isnan(arr)):
            continue  # joint-space laws have no target
        check_finite(arr, key, label, DataFileError)
    if "t" in arrays:
        check_sample_times(arrays["t"], label, DataFileError)
    info: dict[str, Any] = {}
    if "info_json" in raw:
        text = str(raw["info_json"])
        if text_depth(text) > MAX_INFO_DEPTH:
            raise DataFileError(f"{label} has 'info_json' nested more than {MAX_INFO_DEPTH} "
                                "deep; Trajectory.save writes a flat record of the run, so "
                                "the file was altered: write it again with coopreach run")
        try:
            info = json.loads(text)
        except RecursionError:  # a backstop: text_depth counts what json recurses on
            raise DataFileError(f"{label} has 'info_json' nested too deeply to read") from None
        except ValueError as exc:  # not JSON, or an integer of over 4 300 digits
            raise DataFileError(f"{label} has 'info_json' that is not JSON "
                                f"({str(exc)[:120]})") from None
        if not isinstance(info, dict):
            raise DataFileError(f"{label} has 'info_json' holding a {type(info).__name__}, "
                                "expected a JSON object")
    scenario = str(raw["scenario"]) if "scenario" in raw else str(info.get("scenario") or "")
    return TrajectoryFile(arrays, info, scenario)


