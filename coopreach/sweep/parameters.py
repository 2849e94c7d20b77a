r"""The parameters a sweep may vary: their checks, distributions and random streams.

:data:`PARAMETERS` names every parameter with its meaning and unit. A value is checked and
normalised by ``_check_value``, a ``[random]`` distribution by ``_check_distribution``; each
draw comes from its own stream ``default_rng([seed, sample, crc32(name)])`` (``_stream``).
"""

from __future__ import annotations

import difflib
import math
import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .. import scenarios
from ..exceptions import SweepError

PARAMETERS: dict[str, str] = {
    "Kp": "task stiffness of both arms: k_p (Kp = k_p I) or a list of diagonal entries [N/m]",
    "Kd": "joint damping of both arms: k_d (Kd = k_d I) or a list of diagonal entries "
          "[N·m·s/rad]",
    "Kd_scale": "factor on the scenario's joint damping Kd of both arms [-]",
    "lam": "coupling gain λ: λ_LR = λ_RL = λ I [-]",
    "Lambda": "Λ of the output coupling y = q̇ + Λ q: Λ I [1/s]",
    "coupling": f"coupling label, one of {', '.join(scenarios.COUPLINGS)}",
    "left_mass_scale": "factor > 0 on every left link's mass and inertia [-]",
    "right_mass_scale": "factor > 0 on every right link's mass and inertia [-]",
    "q0_perturbation": "standard deviation σ >= 0 of a seeded normal offset added to every "
                       "joint of both start postures [rad]",
    "x_d_x": "target x, world frame [m]",
    "x_d_y": "target y, world frame [m]",
    "x_d_z": "target z, world frame [m] (spatial scenarios)",
    "t_final": "duration > 0 of each run [s]",
}
"""The parameters a sweep may vary, with their meaning and unit."""

_MATRIX_PARAMS = ("Kp", "Kd")
_POSITIVE = ("left_mass_scale", "right_mass_scale", "t_final")
_NON_NEGATIVE = ("q0_perturbation",)
_TABLES = ("sweep", "grid", "random", "fixed", "run")
_SWEEP_KEYS = ("scenario", "mode", "seed", "samples", "description")
_RUN_DEFAULTS: dict[str, Any] = {"dt_out": 0.01, "chunk_size": 16, "method": "DOP853",
                                 "enforce_theorem": True}
_RUN_KEYS = ("t_final", "dt_out", "chunk_size", "method", "rtol", "atol", "enforce_theorem")
_DISTRIBUTIONS = "{low, high} (uniform; log = true for log-uniform), {mean, std} or {choices}"


def _unknown(what: str, name: str, valid: Sequence[str], where: str) -> SweepError:
    close = difflib.get_close_matches(name, valid, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return SweepError(f"unknown {what} {name!r} in {where}{hint}; valid: {', '.join(valid)}")


def _number(name: str, value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SweepError(f"{name} in {where} must be a number; received {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise SweepError(f"{name} in {where} must be finite; received {value!r}")
    return x


def _check_value(name: str, value: Any, where: str) -> Any:
    """One value of parameter ``name``, normalised (float, list of floats or str)."""
    if name == "coupling":
        if value not in scenarios.COUPLINGS:
            raise SweepError(f"coupling {value!r} in {where} is unknown; couplings: "
                             f"{', '.join(scenarios.COUPLINGS)}")
        return str(value)
    if name in _MATRIX_PARAMS and isinstance(value, (list, tuple)):
        return [_number(name, v, where) for v in value]
    x = _number(name, value, where)
    if name in _POSITIVE and not x > 0:
        what = ("it multiplies every link's mass and inertia" if "mass" in name
                else "a duration in seconds")
        raise SweepError(f"{name} must be > 0 ({what}); received {value!r} in {where}")
    if name in _NON_NEGATIVE and x < 0:
        raise SweepError(f"{name} is a standard deviation and must be >= 0; received "
                         f"{value!r} in {where}")
    return x


def _check_distribution(name: str, dist: Any) -> dict[str, Any]:
    where = f"[random] {name}"
    if not isinstance(dist, Mapping):
        raise SweepError(f"{where} must be a distribution, {_DISTRIBUTIONS}; received "
                         f"{dist!r} (put one value for every run in [fixed])")
    keys = set(dist)
    if keys == {"choices"}:
        choices = dist["choices"]
        if not isinstance(choices, list) or not choices:
            raise SweepError(f"{where}: choices must be a non-empty list; received {choices!r}")
        return {"choices": [_check_value(name, c, where) for c in choices]}
    if name == "coupling":
        raise SweepError(f"{where}: coupling takes {{choices = [...]}} only")
    if keys in ({"low", "high"}, {"low", "high", "log"}):
        low, high = (_check_value(name, dist[k], where) for k in ("low", "high"))
        if isinstance(low, list) or isinstance(high, list):
            raise SweepError(f"{where}: low and high must be numbers")
        if high < low:
            raise SweepError(f"{where}: high = {high!r} is below low = {low!r}")
        log = dist.get("log", False)
        if not isinstance(log, bool):
            raise SweepError(f"{where}: log must be true or false; received {log!r}")
        if log and low <= 0:
            raise SweepError(f"{where}: a log-uniform distribution needs low > 0; "
                             f"received low = {low!r}")
        return {"low": low, "high": high, **({"log": True} if log else {})}
    if keys == {"mean", "std"}:
        if name in _POSITIVE or name in _NON_NEGATIVE:
            raise SweepError(f"{where}: {name} must stay > 0, which a normal distribution "
                             "cannot promise; use {low, high}")
        mean = _number(name, dist["mean"], where)
        std = _number(name, dist["std"], where)
        if std < 0:
            raise SweepError(f"{where}: std must be >= 0; received {std!r}")
        return {"mean": mean, "std": std}
    raise SweepError(f"{where} has keys {sorted(keys)}; expected {_DISTRIBUTIONS}")


def _draw(dist: Mapping[str, Any], rng: np.random.Generator) -> Any:
    if "choices" in dist:
        return dist["choices"][int(rng.integers(len(dist["choices"])))]
    if "mean" in dist:
        return float(rng.normal(dist["mean"], dist["std"]))
    if dist.get("log"):
        return float(math.exp(rng.uniform(math.log(dist["low"]), math.log(dist["high"]))))
    return float(rng.uniform(dist["low"], dist["high"]))


def _stream(seed: int, sample: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, sample, zlib.crc32(name.encode())])
