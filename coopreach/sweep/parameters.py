r"""The sweep's view of the settable parameters: distributions, random streams, its errors.

The parameters themselves, their meaning, unit and checks, are
:mod:`coopreach.scenarios.settings` (one table for sweep files and ``coopreach run --set``);
here a value is checked by ``_check_value`` (that check, raising
:class:`~coopreach.exceptions.SweepError`), a ``[random]`` distribution by
``_check_distribution`` and drawn by ``_draw`` from its own stream
``default_rng([seed, sample, crc32(name)])`` (:func:`~coopreach.scenarios.settings.random_stream`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

from ..exceptions import CoopreachError, SweepError
from ..scenarios import settings
from ..scenarios.settings import PARAMETERS, SPECS, did_you_mean

__all__ = ["PARAMETERS"]

_MATRIX_PARAMS = tuple(name for name, p in SPECS.items()
                       if p.kind in ("gain", "friction", "weights"))
_TEXT_PARAMS = tuple(name for name, p in SPECS.items() if p.kind == "choice")
_TABLES = ("sweep", "grid", "random", "fixed", "run")
_SWEEP_KEYS = ("scenario", "mode", "seed", "samples", "terms", "description")
_RUN_DEFAULTS: dict[str, Any] = {"dt_out": 0.01, "chunk_size": 16, "method": "DOP853",
                                 "enforce_theorem": True}
_RUN_KEYS = ("t_final", "dt_out", "chunk_size", "method", "rtol", "atol", "enforce_theorem",
             "dynamics")
_DISTRIBUTIONS = "{low, high} (uniform; log = true for log-uniform), {mean, std} or {choices}"

_T = TypeVar("_T")


def _sweep_error(call: Callable[..., _T], *args: Any) -> _T:
    """``call(*args)``, a CoopreachError from the shared checks re-raised as a SweepError."""
    try:
        return call(*args)
    except SweepError:
        raise
    except CoopreachError as exc:
        raise SweepError(str(exc)) from None


def _unknown(what: str, name: str, valid: Sequence[str], where: str) -> SweepError:
    return SweepError(f"unknown {what} {name!r} in {where}{did_you_mean(name, valid)}; "
                      f"valid: {', '.join(valid)}")


def _number(name: str, value: Any, where: str) -> float:
    return _sweep_error(settings.check_number, name, value, where)


def _check_value(name: str, value: Any, where: str) -> Any:
    """One value of parameter ``name``, normalised (see :func:`settings.check_value`)."""
    return _sweep_error(settings.check_value, name, value, where)


def _check_run_setting(name: str, value: Any) -> Any:
    """One ``[run]`` value of a run setting (see :func:`settings.check_run_setting`)."""
    return _sweep_error(settings.check_run_setting, name, value, "[run]")


def _check_together(names: Sequence[str], base: Any) -> None:
    _sweep_error(settings.check_together, names, base)


def _check_distribution(name: str, dist: Any,
                        check: Callable[[Any, str], Any] | None = None,
                        choices_only: bool = False) -> dict[str, Any]:
    """A ``[random]`` distribution of ``name``, checked and normalised.

    ``check(value, where)`` checks one value (default: the parameter's own check); with
    ``choices_only`` only ``{choices = [...]}`` is accepted (a user term's field that is not
    a number).
    """
    where = f"[random] {name}"
    if check is None:
        def check(value: Any, where: str) -> Any:
            return _check_value(name, value, where)
    if not isinstance(dist, Mapping):
        raise SweepError(f"{where} must be a distribution, {_DISTRIBUTIONS}; received "
                         f"{dist!r} (put one value for every run in [fixed])")
    keys = set(dist)
    if keys == {"choices"}:
        choices = dist["choices"]
        if not isinstance(choices, list) or not choices:
            raise SweepError(f"{where}: choices must be a non-empty list; received {choices!r}")
        return {"choices": [check(c, where) for c in choices]}
    if choices_only or name in SPECS and SPECS[name].kind in ("choice", "int", "bool"):
        raise SweepError(f"{where}: {name} takes {{choices = [...]}} only")
    if keys in ({"low", "high"}, {"low", "high", "log"}):
        low, high = (check(dist[k], where) for k in ("low", "high"))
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
        if name in SPECS and SPECS[name].bound:
            raise SweepError(f"{where}: {name} must stay {SPECS[name].bound}, which a normal "
                             "distribution cannot promise; use {low, high}")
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
