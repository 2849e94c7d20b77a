"""The result of a simulation: a sampled trajectory that audits itself (SPEC §5).

A :class:`Trajectory` holds t, q, v, τ of both arms, the end points, the target, the
storage function and the dissipation integral, sampled at the output rate the user chose.
:meth:`Trajectory.metrics` gives final errors, settling times, synchronisation errors, the
largest storage increase and the power-balance residual. :meth:`save` writes an ``.npz``
atomically (fsynced); :func:`load_trajectory` reads it back after checking it
(:func:`read_trajectory_file`: keys, dtypes, shapes, sizes, finite values, increasing t).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ._checks import Vector
from ._io import NpzArchive, atomic_write
from .budget import (
    DEFAULT_MAX_BYTES,
    DEFAULT_MAX_SAMPLES,
    ENV_MAX_BYTES,
    ENV_MAX_SAMPLES,
    resolve_limit,
)
from .exceptions import BudgetExceeded, DataFileError

SETTLING_TOLERANCES_M = (1e-3, 1e-4)
"""Settling thresholds of SPEC §5: 1 mm and 0.1 mm."""


@dataclass(eq=False)
class Trajectory:
    """A sampled closed-loop trajectory of two arms.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    q_left, q_right : ndarray, shape (N, n)
        Joint positions [rad].
    v_left, v_right : ndarray, shape (N, n)
        Joint velocities [rad/s].
    tau_left, tau_right : ndarray, shape (N, n)
        Applied joint torques τ = u + τ̄ [N·m].
    x_left, x_right : ndarray, shape (N, k)
        End points, world frame [m].
    x_d : ndarray, shape (k,)
        Common target, world frame [m] (NaN for joint-space laws).
    storage : ndarray, shape (N,)
        Total storage V = V_L + V_R + V_c [J].
    storage_left, storage_right, storage_coupling : ndarray, shape (N,)
        Its parts [J].
    dissipation : ndarray, shape (N,)
        ∫₀ᵗ (Σ vᵀK_d v + ėᵀD_cė) dt [J].
    sign_map : ndarray, shape (n,)
        S used for the synchronisation error e = q_L − S q_R.
    info : dict
        Scenario, coupling, integrator, tolerances, number of evaluations, proof status.
    """

    t: Vector
    q_left: Vector
    q_right: Vector
    v_left: Vector
    v_right: Vector
    tau_left: Vector
    tau_right: Vector
    x_left: Vector
    x_right: Vector
    x_d: Vector
    storage: Vector
    storage_left: Vector
    storage_right: Vector
    storage_coupling: Vector
    dissipation: Vector
    sign_map: Vector
    q: Vector = field(default_factory=lambda: np.zeros((0, 0)))
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        return (f"Trajectory(N={len(self)}, t=[{self.t[0]:.3g}, {self.t[-1]:.3g}] s, "
                f"n={self.q_left.shape[1]}, k={self.x_left.shape[1]})")

    # ---- derived signals -----------------------------------------------------------------
    def reach_error(self, side: str) -> Vector:
        """‖x_i − x_d‖ over time, shape (N,) [m]."""
        x = self.x_left if side == "left" else self.x_right
        return np.linalg.norm(x - self.x_d, axis=1)

    def sync_error(self) -> Vector:
        """‖q_L − S q_R‖ over time, shape (N,) [rad]."""
        return np.linalg.norm(self.q_left - self.sign_map * self.q_right, axis=1)

    def sync_velocity_error(self) -> Vector:
        """‖v_L − S v_R‖ over time, shape (N,) [rad/s]."""
        return np.linalg.norm(self.v_left - self.sign_map * self.v_right, axis=1)

    def power_balance_residual(self) -> Vector:
        """V(t) + ∫dissipation − V(0), shape (N,) [J]; zero along exact trajectories."""
        return self.storage + self.dissipation - self.storage[0]

    def settling_time(self, side: str, tol: float) -> float:
        """First time after which ‖x_i − x_d‖ stays below ``tol`` [s]; inf if never."""
        err = self.reach_error(side)
        above = np.flatnonzero(err >= tol)
        if above.size == 0:
            return float(self.t[0])
        if above[-1] == len(err) - 1:
            return float("inf")
        return float(self.t[above[-1] + 1])

    def final_reach_error(self, side: str) -> float:
        """‖x_i(T) − x_d‖ [m]."""
        return float(self.reach_error(side)[-1])

    def metrics(self) -> dict[str, float]:
        """The figures of SPEC §5, with units in the keys."""
        out: dict[str, float] = {}
        for side in ("left", "right"):
            out[f"final_error_{side}_m"] = self.final_reach_error(side)
            for tol in SETTLING_TOLERANCES_M:
                label = f"{tol * 1e3:g}mm".replace(".", "p")
                out[f"settle_time_{label}_{side}_s"] = self.settling_time(side, tol)
        e, de = self.sync_error(), self.sync_velocity_error()
        out["sync_error_max_rad"] = float(e.max())
        out["sync_error_integral_rad_s"] = float(np.trapezoid(e, self.t))
        out["sync_error_final_rad"] = float(e[-1])
        out["sync_velocity_error_max_rad_per_s"] = float(de.max())
        out["sync_velocity_error_integral_rad"] = float(np.trapezoid(de, self.t))
        dV = np.diff(self.storage)
        out["storage_initial_J"] = float(self.storage[0])
        out["storage_final_J"] = float(self.storage[-1])
        out["storage_max_increase_J"] = float(max(dV.max(initial=0.0), 0.0))
        out["power_balance_residual_max_J"] = float(np.abs(self.power_balance_residual()).max())
        out["peak_torque_left_Nm"] = float(np.abs(self.tau_left).max())
        out["peak_torque_right_Nm"] = float(np.abs(self.tau_right).max())
        out["t_final_s"] = float(self.t[-1])
        return out

    # ---- files -------------------------------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        """Every array field by name (``info`` excluded)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "info"}

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the trajectory to ``path`` (.npz) atomically; return the path.

        The file holds every array field (``t``, ``q_left``, ``x_d``, ``storage``, ...) and
        ``info`` as a JSON string; the scenario name is also stored as ``scenario``.
        """
        path = Path(path)
        payload = dict(self.arrays())
        payload["info_json"] = np.array(json.dumps(self.info, default=_jsonable))
        payload["scenario"] = np.array(str(self.info.get("scenario", "")))
        atomic_write(path, lambda fh: np.savez_compressed(fh, **payload))
        return path


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)


# ---- reading files, checked -------------------------------------------------------------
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
    (:class:`~coopreach._io.NpzArchive`); it holds every key of ``required``; every array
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
        try:
            info = json.loads(str(raw["info_json"]))
        except ValueError as exc:
            raise DataFileError(f"{label} has 'info_json' that is not JSON ({exc})") from None
        if not isinstance(info, dict):
            raise DataFileError(f"{label} has 'info_json' holding a {type(info).__name__}, "
                                "expected a JSON object")
    scenario = str(raw["scenario"]) if "scenario" in raw else str(info.get("scenario") or "")
    return TrajectoryFile(arrays, info, scenario)


def load_trajectory(path: str | os.PathLike[str], *, max_samples: int | None = None,
                    max_bytes: int | None = None) -> Trajectory:
    """Read a trajectory written by :meth:`Trajectory.save`, checked first.

    See :func:`read_trajectory_file` for the checks and the budgets.

    Raises
    ------
    DataFileError
        If the file is unreadable or its arrays are missing, misshapen or not finite.
    BudgetExceeded
        If it holds more samples or bytes than the budgets.
    """
    found = read_trajectory_file(path, max_samples=max_samples, max_bytes=max_bytes)
    return Trajectory(**found.arrays, info=found.info)
