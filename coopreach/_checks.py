"""Shape and value checks at the public boundary: the one source of shape messages."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from .exceptions import DimensionError, GainError

Vector = npt.NDArray[np.float64]
Matrix = npt.NDArray[np.float64]



def row_norms(a: Any) -> Vector:
    """‖a_i‖ of every row of ``a`` (N, k): ``np.linalg.norm(a, axis=1)``, bit for bit.

    For float rows of fewer than 8 entries numpy sums the squares left to right, and so
    does this, column by column, in a quarter of the time (a sweep's run takes some ten
    norms of its samples); anything else goes to ``np.linalg.norm``.
    """
    if not (isinstance(a, np.ndarray) and a.ndim == 2 and a.dtype == np.float64
            and 0 < a.shape[1] < 8):
        return np.linalg.norm(a, axis=1)
    s = a[:, 0] * a[:, 0]
    for j in range(1, a.shape[1]):
        s += a[:, j] * a[:, j]
    return np.sqrt(s)

def check_vector(value: Any, size: int, name: str, hint: str = "") -> Vector:
    """Return ``value`` as a finite float vector of shape ``(size,)`` or raise.

    Parameters
    ----------
    value : array_like
        The candidate vector.
    size : int
        Expected length.
    name : str
        What the vector is, used in the message (e.g. ``"q for arm 'left'"``).
    hint : str, optional
        Where the expected size comes from, appended to the message.

    Raises
    ------
    DimensionError
        If the shape is not ``(size,)`` or an entry is NaN or infinite.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DimensionError(f"{name} must be numeric; received {value!r} ({exc})") from None
    if arr.shape != (size,):
        extra = f" = {hint}" if hint else ""
        raise DimensionError(
            f"{name} has shape {arr.shape}, expected ({size},){extra}; "
            f"pass a 1-D array of {size} numbers"
        )
    if not np.isfinite(arr).all():
        raise DimensionError(f"{name} must be finite; received {arr.tolist()}")
    return arr


def check_matrix(value: Any, shape: tuple[int, int], name: str, diagonal_ok: bool = True) -> Matrix:
    """Return ``value`` as a finite float matrix of ``shape`` or raise.

    A scalar is broadcast to ``scalar * I`` and a vector of length ``shape[0]`` to a diagonal
    matrix when ``diagonal_ok`` is true and the matrix is square.

    Raises
    ------
    DimensionError
        If the shape cannot be read as ``shape`` or an entry is not finite.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DimensionError(f"{name} must be numeric; received {value!r} ({exc})") from None
    square = shape[0] == shape[1]
    if diagonal_ok and square and arr.ndim == 0:
        arr = float(arr) * np.eye(shape[0])
    elif diagonal_ok and square and arr.shape == (shape[0],):
        arr = np.diag(arr)
    if arr.shape != shape:
        forms = f"{shape}" + (f", a scalar, or a diagonal of length {shape[0]}" if square else "")
        raise DimensionError(f"{name} has shape {arr.shape}, expected {forms}")
    if not np.isfinite(arr).all():
        raise DimensionError(f"{name} must be finite; received {arr.tolist()}")
    return arr


def all_close(a: Any, b: Any, atol: float) -> bool:
    """``np.allclose(a, b, rtol=0.0, atol=atol)``, for float arrays, in a third of the time.

    The same test entry by entry: ``|a − b| <= atol`` where ``b`` is finite, or ``a == b``
    (so inf equals inf and NaN nothing). Gain checks run it a few times per loop built, and a
    sweep builds a loop per run.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    with np.errstate(invalid="ignore"):
        return bool((((np.abs(a - b) <= atol) & np.isfinite(b)) | (a == b)).all())


def check_positive_definite(A: Matrix, name: str, semi: bool = False, rtol: float = 1e-12) -> None:
    """Raise :class:`GainError` unless ``A`` is symmetric positive (semi-)definite.

    Symmetry is checked to ``rtol`` relative to the largest entry (round-off level for
    gains typed in by a user); definiteness by the smallest eigenvalue of the symmetric part.
    A matrix that passed is remembered by its bytes (a sweep checks the same few gains in
    every run: eight checks, ~0.5 ms a run).
    """
    arr = np.asarray(A, dtype=float)
    key = (arr.shape, arr.tobytes(), bool(semi), float(rtol))
    if key in _PASSED:
        return
    if not np.isfinite(arr).all():
        raise GainError(f"{name} must be finite; received {arr.tolist()}")
    scale = max(float(np.max(np.abs(arr))), 1.0)
    if not all_close(arr, arr.T, rtol * scale):
        raise GainError(
            f"{name} must be symmetric; received {np.round(A, 6).tolist()}; "
            "use a symmetric (e.g. diagonal) gain matrix"
        )
    # On A / scale, whose entries are at most 1: the sum A + Aᵀ of entries near 1.8e308
    # overflowed to inf, its eigenvalues were NaN and every comparison with NaN passed.
    unit = float(np.min(np.linalg.eigvalsh(0.5 * (arr / scale + arr.T / scale))))
    eig_min = scale * unit
    if semi and unit < -rtol:
        raise GainError(
            f"{name} must be positive semi-definite; its smallest eigenvalue is {eig_min:.3g}; "
            "use non-negative diagonal gains"
        )
    if not semi and unit <= rtol:
        raise GainError(
            f"{name} must be positive definite; its smallest eigenvalue is {eig_min:.3g}; "
            "use strictly positive diagonal gains"
        )
    if len(_PASSED) >= _PASSED_LIMIT:
        _PASSED.clear()
    _PASSED.add(key)


_PASSED: set[tuple[Any, ...]] = set()
"""Matrices :func:`check_positive_definite` passed: (shape, bytes, semi, rtol)."""
_PASSED_LIMIT = 4096


def check_positive_float(value: Any, name: str, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float that is positive (or non-negative) or raise."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DimensionError(f"{name} must be a number; received {value!r}") from None
    if not np.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise DimensionError(f"{name} must be finite and {bound}; received {value!r}")
    return x
