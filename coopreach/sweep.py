r"""Sweeps: gain maps and Monte Carlo over a scenario, on a local pool or a Dask cluster.

A sweep description (:class:`SweepSpec`, read from TOML or JSON) names a base scenario and
the parameters to vary (:data:`PARAMETERS`), as a grid or as seeded random samples. It expands
to a deterministic list of runs with stable ids: run ``r`` is grid point ``r // samples`` and
sample ``r % samples`` (grid points in row-major order of the ``[grid]`` keys as written).
Runs are cut into chunks of ``chunk_size``; a worker runs a chunk with the top-level function
:func:`run_chunk` and returns one row per run: its parameters and the metrics of SPEC §5, or
the error that stopped it (``error`` column, NaN metrics).

The results folder of :func:`run_sweep`::

    DIR/sweep.toml                  the normalised description; rerun it to resume
    DIR/chunks/chunk-00000.parquet  one table per finished chunk, written atomically
    DIR/results.parquet             every row, sorted by run id, once the sweep is complete

(``.csv`` instead of ``.parquet`` where pyarrow is missing). A chunk whose file exists never
runs again, so an interrupted sweep resumes where it stopped.

A description in TOML (every table but ``[sweep]`` is optional)::

    [sweep]
    scenario = "planar2-shoulders-heavy-left"
    mode = "grid"                   # or "random": `samples` seeded draws of [random]
    seed = 1                        # random draws and start-state perturbations

    [grid]                          # the Cartesian product of these lists
    lam = [0.0, 0.25, 0.5, 1.0]
    left_mass_scale = [1.0, 2.0, 5.0]

    [fixed]                         # one value for every run
    coupling = "velocity"

    [run]
    t_final = 5.0                   # [s]; default: the scenario's
    dt_out = 0.01                   # [s]
    chunk_size = 16

In ``mode = "random"`` the ``[random]`` table gives distributions, ``{low, high}`` (uniform,
``log = true`` for log-uniform), ``{mean, std}`` (normal) or ``{choices = [...]}``, and
``[sweep] samples`` the number of draws. A ``[grid]`` may be added: every grid point then
sees the same draws (paired comparisons). Each draw comes from its own stream
``default_rng([seed, sample, crc32(name)])``, so adding a parameter leaves the others' draws
unchanged.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import csv
import difflib
import io
import json
import math
import multiprocessing
import os
import sys
import threading
import time
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from . import scenarios
from .exceptions import CoopreachError, OptionalDependencyError
from .trajectory import atomic_write

# ======================================================================================
# Errors
# ======================================================================================


class SweepError(CoopreachError, ValueError):
    """A sweep description, results folder or plot request is invalid."""


class SchedulerUnreachable(CoopreachError, ConnectionError):
    """No Dask scheduler answered at the given address."""


# ======================================================================================
# Parameters
# ======================================================================================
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


# ======================================================================================
# The description
# ======================================================================================
@dataclass(frozen=True, eq=False)
class SweepSpec:
    """A normalised sweep description; build it with :meth:`from_dict` or :func:`load_spec`.

    Attributes
    ----------
    data : dict
        The normalised tables ``sweep``, ``grid``, ``random``, ``fixed``, ``run`` (defaults
        filled in); :meth:`to_toml` writes exactly this.
    """

    data: dict[str, Any]
    _base: Any = field(default=None, repr=False)

    # ---- construction ------------------------------------------------------------------
    @classmethod
    def from_dict(cls, raw: Mapping[str, Any]) -> SweepSpec:
        """Check and normalise a description given as nested dicts (TOML/JSON layout).

        Raises
        ------
        SweepError
            Unknown table, key or parameter (the message lists the valid ones), an empty
            grid, a value out of range (e.g. a mass scale <= 0), a malformed distribution.
        ScenarioError
            Unknown scenario name.
        """
        if not isinstance(raw, Mapping):
            raise SweepError(f"a sweep description is a table of tables; received {raw!r}")
        for table in raw:
            if table not in _TABLES:
                raise _unknown("table", table, _TABLES, "the sweep description")
            if not isinstance(raw[table], Mapping):
                raise SweepError(f"[{table}] must be a table; received {raw[table]!r}")
        head = dict(raw.get("sweep", {}))
        for key in head:
            if key not in _SWEEP_KEYS:
                raise _unknown("key", key, _SWEEP_KEYS, "[sweep]")
        if "scenario" not in head:
            raise SweepError("[sweep] needs scenario = NAME; registered: "
                             f"{', '.join(scenarios.names())}")
        base = scenarios.get(str(head["scenario"]))
        mode = head.get("mode", "grid")
        if mode not in ("grid", "random"):
            raise SweepError(f"[sweep] mode must be 'grid' or 'random'; received {mode!r}")
        seed = head.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SweepError(f"[sweep] seed must be an integer >= 0; received {seed!r}")
        samples = head.get("samples", 1 if mode == "grid" else None)
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise SweepError(f"[sweep] samples must be an integer >= 1 (the number of random "
                             f"draws); received {samples!r}")
        grid = {}
        for name, values in raw.get("grid", {}).items():
            if name not in PARAMETERS:
                raise _unknown("sweep parameter", name, list(PARAMETERS), "[grid]")
            if not isinstance(values, list):
                values = [values]
            if not values:
                raise SweepError(f"the grid is empty: [grid] {name} = [] has no values; give "
                                 f"at least one, e.g. {name} = [{_example(name)}]")
            grid[name] = [_check_value(name, v, f"[grid] {name}") for v in values]
        rand = {}
        for name, dist in raw.get("random", {}).items():
            if name not in PARAMETERS:
                raise _unknown("sweep parameter", name, list(PARAMETERS), "[random]")
            rand[name] = _check_distribution(name, dist)
        fixed = {}
        for name, value in raw.get("fixed", {}).items():
            if name not in PARAMETERS:
                raise _unknown("sweep parameter", name, list(PARAMETERS), "[fixed]")
            fixed[name] = _check_value(name, value, f"[fixed] {name}")
        seen: dict[str, str] = {}
        for table, names in (("grid", grid), ("random", rand), ("fixed", fixed)):
            for name in names:
                if name in seen:
                    raise SweepError(f"parameter {name!r} is given in both [{seen[name]}] and "
                                     f"[{table}]; keep one")
                seen[name] = table
        if "Kd" in seen and "Kd_scale" in seen:
            raise SweepError("give Kd or Kd_scale, not both (Kd_scale multiplies the "
                             "scenario's Kd)")
        if "x_d_z" in seen and len(base.x_d) < 3:
            raise SweepError(f"x_d_z needs a spatial target; scenario {base.name!r} has a "
                             f"{len(base.x_d)}-D target (use x_d_x, x_d_y)")
        if mode == "grid":
            if rand:
                raise SweepError("mode 'grid' takes no [random] table; set [sweep] mode = "
                                 "'random' and samples = N to draw from it")
            if not grid:
                raise SweepError("the grid is empty: mode 'grid' needs a [grid] table with at "
                                 "least one parameter, e.g. [grid] lam = [0.0, 0.5]")
            if samples > 1 and "q0_perturbation" not in seen:
                raise SweepError(f"samples = {samples} in mode 'grid' would repeat identical "
                                 "runs; add a q0_perturbation, or use mode 'random'")
        elif not rand and "q0_perturbation" not in seen:
            raise SweepError("mode 'random' needs a [random] table, e.g. [random] lam = "
                             "{low = 0.0, high = 1.0}, or a q0_perturbation")
        run = dict(_RUN_DEFAULTS)
        run["t_final"] = float(base.t_final)
        for key, value in raw.get("run", {}).items():
            if key not in _RUN_KEYS:
                raise _unknown("key", key, _RUN_KEYS, "[run]")
            run[key] = value
        run["t_final"] = _check_value("t_final", run["t_final"], "[run] t_final")
        for key in ("dt_out", "rtol", "atol"):
            if key in run:
                run[key] = _number(key, run[key], "[run]")
                if run[key] <= 0:
                    raise SweepError(f"[run] {key} must be > 0; received {run[key]!r}")
        if isinstance(run["chunk_size"], bool) or not isinstance(run["chunk_size"], int) \
                or run["chunk_size"] < 1:
            raise SweepError(f"[run] chunk_size must be an integer >= 1; received "
                             f"{run['chunk_size']!r}")
        if not isinstance(run["enforce_theorem"], bool):
            raise SweepError("[run] enforce_theorem must be true or false")
        if not isinstance(run["method"], str):
            raise SweepError(f"[run] method must be a string; received {run['method']!r}")
        head_out = {"scenario": base.name, "mode": mode, "seed": seed, "samples": samples}
        if "description" in head:
            head_out["description"] = str(head["description"])
        data = {"sweep": head_out, "grid": grid, "random": rand, "fixed": fixed,
                "run": {k: run[k] for k in _RUN_KEYS if k in run}}
        return cls(data, base)

    @classmethod
    def coerce(cls, spec: SweepSpec | Mapping[str, Any] | str | os.PathLike[str]
               ) -> SweepSpec:
        """Return ``spec`` as a :class:`SweepSpec`: a spec, a dict, or a path to TOML/JSON."""
        if isinstance(spec, SweepSpec):
            return spec
        if isinstance(spec, Mapping):
            return cls.from_dict(spec)
        return load_spec(spec)

    # ---- the runs ----------------------------------------------------------------------
    @property
    def scenario(self) -> str:
        """Name of the base scenario."""
        return self.data["sweep"]["scenario"]

    @property
    def base(self) -> scenarios.Scenario:
        """The base scenario (before overrides)."""
        return self._base if self._base is not None else scenarios.get(self.scenario)

    @property
    def samples(self) -> int:
        """Random draws per grid point (1 in grid mode)."""
        return int(self.data["sweep"]["samples"])

    @property
    def chunk_size(self) -> int:
        """Runs per chunk."""
        return int(self.data["run"]["chunk_size"])

    @property
    def grid_shape(self) -> tuple[int, ...]:
        """Number of values of each ``[grid]`` parameter, in order."""
        return tuple(len(v) for v in self.data["grid"].values())

    @property
    def n_runs(self) -> int:
        """Total number of runs: grid points × samples."""
        return math.prod(self.grid_shape) * self.samples

    @property
    def n_chunks(self) -> int:
        """Number of chunks."""
        return -(-self.n_runs // self.chunk_size)

    def chunk_runs(self, chunk: int) -> range:
        """Run ids of chunk ``chunk``."""
        return range(chunk * self.chunk_size, min((chunk + 1) * self.chunk_size, self.n_runs))

    @property
    def text_columns(self) -> list[str]:
        """Parameter columns stored as text: ``coupling``, and Kp/Kd if a value is a list."""
        out = ["coupling"]
        for name in _MATRIX_PARAMS:
            values = [*self.data["grid"].get(name, []),
                      *self.data["random"].get(name, {}).get("choices", [])]
            if name in self.data["fixed"]:
                values.append(self.data["fixed"][name])
            if any(isinstance(v, list) for v in values):
                out.append(name)
        return out

    @property
    def parameter_names(self) -> list[str]:
        """Parameter columns of a row: grid, random, fixed, then ``coupling`` if not given."""
        names = [*self.data["grid"], *self.data["random"], *self.data["fixed"]]
        return names if "coupling" in names else [*names, "coupling"]

    def parameters(self, run_id: int) -> dict[str, Any]:
        """Return the parameter values of run ``run_id`` (every parameter column of its row)."""
        if not 0 <= run_id < self.n_runs:
            raise SweepError(f"run id {run_id} is out of range; this sweep has runs 0.."
                             f"{self.n_runs - 1}")
        point, sample = divmod(run_id, self.samples)
        out: dict[str, Any] = {}
        grid = self.data["grid"]
        index = np.unravel_index(point, self.grid_shape) if grid else ()
        for (name, values), i in zip(grid.items(), index, strict=True):
            out[name] = values[int(i)]
        seed = self.data["sweep"]["seed"]
        for name, dist in self.data["random"].items():
            out[name] = _draw(dist, _stream(seed, sample, name))
        out.update(self.data["fixed"])
        out.setdefault("coupling", self.base.default_coupling)
        return out

    def setup(self, run_id: int) -> tuple[scenarios.Scenario, str, float]:
        """``(scenario, coupling, t_final)`` of run ``run_id``, ready to simulate."""
        p = self.parameters(run_id)
        base = self.base
        o: dict[str, Any] = {}
        for name in ("lam", "Lambda", "left_mass_scale", "right_mass_scale"):
            if name in p:
                o[name] = p[name]
        for name in _MATRIX_PARAMS:
            if name in p:
                o[name] = np.asarray(p[name], dtype=float)
                if getattr(base, f"{name}_right") is not None:
                    o[f"{name}_right"] = o[name]
        if "Kd_scale" in p:
            o["Kd"] = p["Kd_scale"] * np.asarray(base.Kd, dtype=float)
            if base.Kd_right is not None:
                o["Kd_right"] = p["Kd_scale"] * np.asarray(base.Kd_right, dtype=float)
        if any(f"x_d_{c}" in p for c in "xyz"):
            x_d = np.array(base.x_d, dtype=float)
            for i, c in enumerate("xyz"):
                if f"x_d_{c}" in p:
                    x_d[i] = p[f"x_d_{c}"]
            o["x_d"] = x_d
        if p.get("q0_perturbation"):
            sample = run_id % self.samples
            n_l, n_r = len(base.q0_left), len(base.q0_right)
            z = _stream(self.data["sweep"]["seed"], sample, "q0").standard_normal(n_l + n_r)
            o["q0_left"] = np.asarray(base.q0_left, dtype=float) + p["q0_perturbation"] * z[:n_l]
            o["q0_right"] = np.asarray(base.q0_right, dtype=float) + p["q0_perturbation"] * z[n_l:]
        t_final = float(p.get("t_final", self.data["run"]["t_final"]))
        return scenarios.get(self.scenario, **o), p["coupling"], t_final

    def simulate_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :meth:`Scenario.simulate` shared by every run."""
        run = self.data["run"]
        kw = {k: run[k] for k in ("dt_out", "method", "rtol", "atol", "enforce_theorem")
              if k in run}
        return kw

    def summary(self) -> str:
        """One line: scenario, what varies, number of runs and chunks."""
        parts = [f"{n} ({len(v)})" for n, v in self.data["grid"].items()]
        if self.data["random"]:
            parts.append(f"{self.samples} draws of {', '.join(self.data['random'])}")
        elif self.samples > 1:
            parts.append(f"{self.samples} samples")
        return (f"{self.scenario}: {' x '.join(parts) or 'one run'} = {self.n_runs} runs in "
                f"{self.n_chunks} chunks of {self.chunk_size}")

    # ---- files -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Return the normalised tables (a deep copy), loadable by :meth:`from_dict`."""
        return json.loads(json.dumps(self.data))

    def to_toml(self) -> str:
        """Return the normalised description as TOML text (re-read by :func:`load_spec`)."""
        lines = ["# coopreach sweep description (normalised; rerun with `coopreach sweep "
                 "THIS_FILE --out DIR` to resume)"]
        for table in _TABLES:
            body = self.data[table]
            if not body:
                continue
            lines.append(f"\n[{table}]")
            lines.extend(f"{key} = {_toml(value)}" for key, value in body.items())
        return "\n".join(lines) + "\n"


def _example(name: str) -> str:
    return {"coupling": '"none", "velocity"', "left_mass_scale": "1.0, 2.0",
            "right_mass_scale": "1.0, 2.0", "t_final": "5.0"}.get(name, "0.0, 0.5")


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    raise SweepError(f"cannot write {value!r} to TOML")


def load_spec(path: str | os.PathLike[str]) -> SweepSpec:
    """Read a sweep description from a ``.toml`` or ``.json`` file.

    Raises
    ------
    SweepError
        Missing file, unknown suffix, a parse error (with the file name), or an invalid
        description (see :meth:`SweepSpec.from_dict`).
    """
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"no sweep description {str(path)!r}; pass a .toml or .json file")
    try:
        text = path.read_text(encoding="utf-8")
        if path.suffix == ".toml":
            raw = tomllib.loads(text)
        elif path.suffix == ".json":
            raw = json.loads(text)
        else:
            raise SweepError(f"{str(path)!r}: a sweep description ends in .toml or .json")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SweepError(f"cannot parse {str(path)!r}: {exc}") from None
    return SweepSpec.from_dict(raw)


# ======================================================================================
# Running a chunk (in a worker)
# ======================================================================================
def _simulate_all(spec: SweepSpec, run_ids: Sequence[int]) -> list[Any]:
    """Simulate runs: a Trajectory or the exception that stopped it, for each (batch switch).

    Uses ``coopreach.batch.run_batch(scenarios, couplings, t_final, dt_out, method=...,
    threads=1)`` when that module exists, the runs share ``t_final`` and the options are ones
    it takes (no rtol/atol, theorem enforced); one thread, since the sweep's parallelism is
    its workers. Anything else, or a batch that raises, runs :meth:`Scenario.simulate` one at
    a time.
    """
    setups: list[Any] = []
    for r in run_ids:
        try:
            setups.append(spec.setup(r))
        except Exception as exc:  # noqa: BLE001 - recorded in the run's row
            setups.append(exc)
    kw = spec.simulate_kwargs()
    ok = [s for s in setups if not isinstance(s, Exception)]
    batch = _batch_api()
    if (batch is not None and ok and len({s[2] for s in ok}) == 1
            and set(kw) == {"dt_out", "method", "enforce_theorem"} and kw["enforce_theorem"]):
        try:
            results = list(batch([s[0] for s in ok], [s[1] for s in ok], ok[0][2],
                                 dt_out=kw["dt_out"], method=kw["method"], threads=1))
        except Exception:  # noqa: BLE001 - fall back to single runs, which record errors
            results = []
        if len(results) == len(ok):
            it = iter(results)
            return [s if isinstance(s, Exception) else next(it) for s in setups]
    out: list[Any] = []
    for s in setups:
        if isinstance(s, Exception):
            out.append(s)
            continue
        sc, coupling, t_final = s
        try:
            out.append(sc.simulate(coupling, t_final, **kw))
        except Exception as exc:  # noqa: BLE001 - recorded in the run's row
            out.append(exc)
    return out


def _batch_api() -> Callable[..., Any] | None:
    try:
        from . import batch  # type: ignore[attr-defined]
    except ImportError:
        return None
    return getattr(batch, "run_batch", None)


ERROR_TEXT_LIMIT = 2000
"""Characters of an error message kept in a row (a message may print whole arrays)."""


def _one_line(text: str, limit: int = ERROR_TEXT_LIMIT) -> str:
    """``text`` on one line, cut to ``limit`` characters."""
    flat = " ".join(text.split())
    return flat if len(flat) <= limit else flat[: limit - 1] + "…"


def _cell(value: Any, text: bool) -> Any:
    """Return a parameter value as a table cell: in a text column, numbers, lists as JSON."""
    return value if not text or isinstance(value, str) else json.dumps(value)


def run_chunk(spec_data: Mapping[str, Any], run_ids: Sequence[int]) -> list[dict[str, Any]]:
    """Run the runs ``run_ids`` of a sweep; one row (dict) per run.

    A top-level function, so that any executor can pickle it. A run that raises (divergence,
    a violated gain condition, ...) gets its message in ``error`` and its type in
    ``error_type``, and no metrics; the other runs go on.

    Parameters
    ----------
    spec_data : dict
        :meth:`SweepSpec.to_dict` of the sweep.
    run_ids : sequence of int
        Which runs.
    """
    spec = SweepSpec.from_dict(spec_data)
    names, text = spec.parameter_names, set(spec.text_columns)
    rows = []
    t0 = time.perf_counter()
    results = _simulate_all(spec, list(run_ids))
    elapsed = (time.perf_counter() - t0) / max(len(results), 1)
    for r, res in zip(run_ids, results, strict=True):
        try:
            params = spec.parameters(r)
        except Exception:  # noqa: BLE001 - cannot happen for ids from chunk_runs
            params = {}
        row: dict[str, Any] = {"run_id": int(r), "sample": int(r % spec.samples)}
        row.update({n: _cell(params.get(n), n in text) for n in names})
        if isinstance(res, Exception):
            row.update(error=_one_line(f"{type(res).__name__}: {res}"),
                       error_type=type(res).__name__)
        else:
            row.update(res.metrics())
            row.update(error="", error_type="")
        row["elapsed_s"] = elapsed
        rows.append(row)
    return rows


# ======================================================================================
# Tables: Parquet where pyarrow is installed, CSV otherwise
# ======================================================================================
CHUNK_DIR = "chunks"
_TEXT_COLUMNS = ("coupling", "error", "error_type")
_INT_COLUMNS = ("run_id", "sample")


def table_suffix() -> str:
    """``.parquet`` where pyarrow is installed, else ``.csv``."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return ".csv"
    return ".parquet"


def _columns(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[Any]]:
    names: dict[str, None] = {}
    for row in rows:
        names.update(dict.fromkeys(row))
    cols: dict[str, list[Any]] = {}
    for n in names:
        text = n in _TEXT_COLUMNS or any(isinstance(r.get(n), str) for r in rows)
        fill = "" if text else math.nan
        cols[n] = [r.get(n, fill) if r.get(n) is not None else fill for r in rows]
    return cols


def write_table(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write rows to ``path`` (.parquet or .csv) atomically; return the path."""
    cols = _columns(rows)
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table(cols)
        atomic_write(path, lambda fh: pq.write_table(table, fh))
    else:
        def write(fh: Any) -> None:
            w = csv.writer(fh)
            w.writerow(list(cols))
            w.writerows(zip(*[[repr(v) if isinstance(v, float) else v for v in c]
                              for c in cols.values()], strict=True))

        atomic_write(path, write, mode="w")
    return path


def read_table(path: Path) -> dict[str, np.ndarray]:
    """Columns of a table written by :func:`write_table`."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        return {n: np.asarray(table.column(n).to_pylist(),
                              dtype=object if table.schema.field(n).type == "string" else None)
                for n in table.column_names}
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, [])
        raw = list(zip(*reader, strict=True)) or [()] * len(header)
    cols: dict[str, np.ndarray] = {}
    for n, values in zip(header, raw, strict=True):
        if n in _INT_COLUMNS:
            cols[n] = np.array([int(v) for v in values], dtype=int)
            continue
        if n not in _TEXT_COLUMNS:
            try:
                cols[n] = np.array([float(v) if v else math.nan for v in values], dtype=float)
                continue
            except ValueError:
                pass
        cols[n] = np.array(values, dtype=object)
    return cols


def chunk_path(out: Path, chunk: int, suffix: str | None = None) -> Path:
    """``out/chunks/chunk-NNNNN.parquet`` (or ``.csv``)."""
    return Path(out) / CHUNK_DIR / f"chunk-{chunk:05d}{suffix or table_suffix()}"


def finished_chunks(out: Path, spec: SweepSpec) -> dict[int, Path]:
    """Chunks of ``spec`` whose table exists in ``out`` (either format)."""
    done = {}
    for c in range(spec.n_chunks):
        for suffix in (".parquet", ".csv"):
            p = chunk_path(out, c, suffix)
            if p.is_file():
                done[c] = p
                break
    return done


def _concat(tables: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    names: dict[str, None] = {}
    for t in tables:
        names.update(dict.fromkeys(t))
    out = {}
    for n in names:
        parts = []
        text = any(n in t and t[n].dtype == object for t in tables)
        for t in tables:
            length = len(next(iter(t.values()))) if t else 0
            if n in t and text and t[n].dtype != object:
                parts.append(np.array([json.dumps(_py(v)) for v in t[n]], dtype=object))
            elif n in t:
                parts.append(t[n])
            else:
                parts.append(np.full(length, "" if text else math.nan,
                                     dtype=object if text else float))
        out[n] = np.concatenate(parts) if parts else np.array([])
    if "run_id" in out:
        order = np.argsort(out["run_id"], kind="stable")
        out = {n: c[order] for n, c in out.items()}
    return out


# ======================================================================================
# Results
# ======================================================================================
@dataclass(eq=False)
class SweepResults:
    """The rows of a sweep, column by column.

    Attributes
    ----------
    columns : dict of str to ndarray
        ``run_id``, ``sample``, the parameters, the metrics of SPEC §5 (units in the names),
        ``error``, ``error_type`` and ``elapsed_s`` (wall time per run, averaged over its
        chunk [s]).
    spec : SweepSpec or None
        The description, when read from a results folder.
    complete : bool
        Whether every run of ``spec`` has a row.
    timing : dict
        Filled by :func:`run_sweep`: ``new_runs``, ``elapsed_s``, ``runs_per_s``.
    """

    columns: dict[str, np.ndarray]
    spec: SweepSpec | None = None
    complete: bool = True
    path: Path | None = None
    timing: dict[str, float] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns["run_id"]) if "run_id" in self.columns else 0

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise _unknown("column", name, list(self.columns), "the sweep results")
        return self.columns[name]

    def __repr__(self) -> str:
        return (f"SweepResults({len(self)} rows, {int(self.failed.sum())} failed, "
                f"{'complete' if self.complete else 'incomplete'})")

    @property
    def parameter_names(self) -> list[str]:
        """Parameter columns."""
        if self.spec is not None:
            return [n for n in self.spec.parameter_names if n in self.columns]
        return [n for n in self.columns if n in PARAMETERS]

    @property
    def metric_names(self) -> list[str]:
        """Metric columns (SPEC §5)."""
        skip = {"run_id", "sample", "error", "error_type", "elapsed_s", *PARAMETERS}
        return [n for n in self.columns if n not in skip]

    @property
    def failed(self) -> np.ndarray:
        """Boolean mask of the runs that recorded an error."""
        err = self.columns.get("error", np.array([""] * len(self), dtype=object))
        return np.array([bool(e) for e in err], dtype=bool)

    def rows(self) -> list[dict[str, Any]]:
        """One dict per run, sorted by run id."""
        names = list(self.columns)
        return [{n: _py(self.columns[n][i]) for n in names} for i in range(len(self))]

    def mask(self, where: Mapping[str, Any] | None = None) -> np.ndarray:
        """Rows whose columns equal the values of ``where`` (e.g. ``{"coupling": "none"}``)."""
        keep = np.ones(len(self), dtype=bool)
        for name, value in (where or {}).items():
            col = self[name]
            if col.dtype == object:
                hit = col == str(value)
            else:
                hit = col == float(value)
            if not hit.any():
                levels = sorted({_py(v) for v in col}, key=str)
                raise SweepError(f"no run has {name} = {value!r}; values: {levels}")
            keep &= hit
        return keep

    def pivot(self, metric: str, x: str, y: str, where: Mapping[str, Any] | None = None,
              reduce: str = "mean", bins: int = 10) -> Pivot:
        """``metric`` over the levels of parameters ``x`` and ``y``.

        Rows with equal ``(x, y)`` are combined by ``reduce`` (mean, median, min, max),
        failed runs left out (a cell with no successful run is NaN). A numeric parameter with
        more than 24 distinct values (random samples) is cut into ``bins`` equal bins.
        """
        for role, name in (("x", x), ("y", y)):
            if name not in self.columns or name not in self.parameter_names:
                raise _unknown(f"{role} parameter", name, self.parameter_names,
                               "the sweep results")
        if x == y:
            raise SweepError(f"x and y must be two different parameters; both are {x!r}")
        if metric not in self.metric_names:
            raise _unknown("metric", metric, self.metric_names, "the sweep results")
        funcs = {"mean": np.mean, "median": np.median, "min": np.min, "max": np.max}
        if reduce not in funcs:
            raise _unknown("reduction", reduce, list(funcs), "pivot")
        chosen, failed = self.mask(where), self.failed
        xi, xl = _levels(self.columns[x], bins)
        yi, yl = _levels(self.columns[y], bins)
        Z = np.full((len(yl), len(xl)), np.nan)
        counts = np.zeros((len(yl), len(xl)), dtype=int)
        n_failed = np.zeros((len(yl), len(xl)), dtype=int)
        values = np.asarray(self.columns[metric], dtype=float)
        for j in range(len(yl)):
            for i in range(len(xl)):
                cell = chosen & (xi == i) & (yi == j)
                n_failed[j, i] = int((cell & failed).sum())
                sel = cell & ~failed & ~np.isnan(values)
                counts[j, i] = int(sel.sum())
                if counts[j, i]:
                    Z[j, i] = float(funcs[reduce](values[sel]))
        return Pivot(metric, x, y, xl, yl, Z, counts, n_failed)

    def to_pandas(self) -> Any:
        """Return the rows as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise OptionalDependencyError("to_pandas needs pandas; pip install pandas") from None
        return pd.DataFrame(self.columns)


@dataclass(frozen=True, eq=False)
class Pivot:
    """A metric on the levels of two parameters: ``Z[j, i]`` at ``(x[i], y[j])``.

    ``counts[j, i]`` successful runs make up a cell, ``n_failed[j, i]`` failed ones are left
    out; a cell without a successful run is NaN.
    """

    metric: str
    x_name: str
    y_name: str
    x: list[Any]
    y: list[Any]
    Z: np.ndarray
    counts: np.ndarray
    n_failed: np.ndarray


def _py(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def _levels(col: np.ndarray, bins: int) -> tuple[np.ndarray, list[Any]]:
    """Index of each row's level, and the levels (numbers sorted; text in first-seen order)."""
    if col.dtype == object:
        levels = list(dict.fromkeys(col.tolist()))
        index = {v: i for i, v in enumerate(levels)}
        return np.array([index[v] for v in col.tolist()]), levels
    values = np.asarray(col, dtype=float)
    levels = np.unique(values[np.isfinite(values)])
    if len(levels) <= 24:
        return np.searchsorted(levels, values), [float(v) for v in levels]
    edges = np.linspace(levels[0], levels[-1], bins + 1)
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, bins - 1)
    return index, [float(v) for v in 0.5 * (edges[:-1] + edges[1:])]


def merge_chunks(out: Path, spec: SweepSpec) -> dict[str, np.ndarray]:
    """Every finished chunk's rows, sorted by run id."""
    return _concat([read_table(p) for _, p in sorted(finished_chunks(out, spec).items())])


def load_results(out: str | os.PathLike[str]) -> SweepResults:
    """Read the rows of the sweep in folder ``out``: ``results.*``, or its finished chunks.

    Raises
    ------
    SweepError
        If ``out`` holds no sweep (no ``sweep.toml``).
    """
    out = Path(out)
    if not (out / "sweep.toml").is_file():
        raise SweepError(f"no sweep results in {str(out)!r} (no sweep.toml); run `coopreach "
                         f"sweep SPEC_FILE --out {out}` first")
    spec = load_spec(out / "sweep.toml")
    for suffix in (table_suffix(), ".parquet", ".csv"):
        final = out / f"results{suffix}"
        if final.is_file():
            cols = read_table(final)
            break
    else:
        final, cols = None, merge_chunks(out, spec)
    n = len(cols.get("run_id", ()))
    return SweepResults(cols, spec, complete=n == spec.n_runs, path=final)


# ======================================================================================
# Execution
# ======================================================================================
def connect(scheduler: str, timeout_s: float = 5.0) -> Any:
    """Connect a ``distributed.Client`` to the Dask scheduler at ``scheduler``.

    ``scheduler`` is an address such as ``tcp://host:8786``.

    Raises
    ------
    SchedulerUnreachable
        If nothing answers within ``timeout_s`` seconds or the address is malformed.
    OptionalDependencyError
        Without dask.distributed (``pip install coopreach[sweep]``).
    """
    try:
        import distributed
    except ImportError:
        raise OptionalDependencyError(
            "a Dask scheduler needs dask.distributed; pip install coopreach[sweep]") from None
    try:
        return distributed.Client(scheduler, timeout=f"{timeout_s}s")
    except (OSError, ValueError, TypeError) as exc:
        raise SchedulerUnreachable(
            f"no Dask scheduler answered at {scheduler!r} within {timeout_s:g} s ({exc}); "
            "start one with `dask scheduler` (and `dask worker ADDRESS`), check the address, "
            "or leave out --scheduler to use the local process pool"
        ) from None


def dask_summary(client: Any) -> str:
    """One line: the scheduler, its dashboard link and how many workers it has."""
    n = len(client.scheduler_info().get("workers", {}))
    wait = "; no workers yet: tasks wait for `dask worker ADDRESS`" if n == 0 else ""
    return (f"dask scheduler {client.scheduler.address} with {n} workers, dashboard "
            f"{client.dashboard_link}{wait}")


def _local_pool(workers: int | None, n_chunks: int) -> cf.ProcessPoolExecutor:
    n = workers or os.cpu_count() or 1
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SweepError(f"workers must be an integer >= 1; received {workers!r}")
    ctx = multiprocessing.get_context(_start_method())
    return cf.ProcessPoolExecutor(max_workers=min(n, max(n_chunks, 1)), mp_context=ctx)


def _start_method() -> str:
    """``fork`` from a single-threaded process on Linux, else ``forkserver`` (or ``spawn``).

    A forked worker inherits the imported modules (fast start, and a script needs no
    ``if __name__ == "__main__"`` guard); forking a process that runs other threads (a Jupyter
    kernel, a Dask client) can deadlock, so those start workers from a fresh interpreter,
    which re-imports the main module: guard scripts there.
    """
    methods = multiprocessing.get_all_start_methods()
    if sys.platform.startswith("linux") and "fork" in methods and threading.active_count() == 1:
        return "fork"
    return "forkserver" if "forkserver" in methods else "spawn"


@contextlib.contextmanager
def _executor(executor: cf.Executor | None, workers: int | None, scheduler: str | None,
              n_chunks: int) -> Iterator[tuple[cf.Executor, str]]:
    """Yield the executor to use and a note to show (the Dask dashboard link)."""
    if executor is not None:
        yield executor, ""  # the caller's: never shut down here
        return
    if scheduler is not None:
        client = connect(scheduler)
        note = dask_summary(client)
        try:
            yield client.get_executor(pure=False), note
        finally:
            client.close()
        return
    with _single_threaded_blas():
        pool = _local_pool(workers, n_chunks)
        try:
            yield pool, ""
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
"""Set to 1 for the local pool's workers, as Dask's nanny does for its workers
(``distributed.nanny.pre-spawn-environ``): on 2 cores, two fresh workers whose OpenBLAS each
spun two threads took 0.34 s per 10 s run of the seed 000 pair, against 0.21 s with one."""


@contextlib.contextmanager
def _single_threaded_blas() -> Iterator[None]:
    """While the pool starts its workers: one BLAS thread each, unless the user chose."""
    saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARIABLES}
    for k in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _progress(total: int, initial: int, desc: str, enabled: bool | None) -> Any:
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="run", dynamic_ncols=True,
                smoothing=0.1)


def _prepare(out: Path, spec: SweepSpec) -> None:
    try:
        (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"cannot create the results folder {str(out)!r} ({exc.strerror}); "
                         "pass --out with a folder you can write to") from None
    stored = out / "sweep.toml"
    if stored.is_file():
        old = load_spec(stored)
        if old.data != spec.data:
            diff = [f"[{t}]" for t in _TABLES if old.data[t] != spec.data[t]]
            raise SweepError(
                f"{str(out)!r} holds a different sweep (differs in {', '.join(diff)}); "
                f"resume it with `coopreach sweep {stored}`, or pick another --out")
    else:
        text = spec.to_toml()
        atomic_write(stored, lambda fh: fh.write(text), mode="w")


def run_sweep(
    spec: SweepSpec | Mapping[str, Any] | str | os.PathLike[str],
    out: str | os.PathLike[str],
    executor: cf.Executor | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
) -> SweepResults:
    """Run (or resume) a sweep into the folder ``out``; return every row.

    Parameters
    ----------
    spec : SweepSpec, dict, or path to a .toml/.json file
        The description.
    out : path
        Results folder (see the module docstring). Chunks already there are not rerun.
    executor : concurrent.futures.Executor, optional
        Where chunks run; left open. None: a Dask cluster if ``scheduler`` is given, else a
        local process pool.
    workers : int, optional
        Processes of the local pool; None: one per core.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); its dashboard link is shown.
    progress : bool, optional
        Show a progress bar over runs (runs/s); None: only on a terminal.

    Raises
    ------
    SweepError
        Invalid description, or ``out`` holds a different sweep.
    SchedulerUnreachable
        Nothing answered at ``scheduler``.
    KeyboardInterrupt
        Interrupted: every chunk finished so far is written; rerun to resume.
    """
    spec = SweepSpec.coerce(spec)
    out = Path(out)
    _prepare(out, spec)
    done = finished_chunks(out, spec)
    todo = [c for c in range(spec.n_chunks) if c not in done]
    initial = spec.n_runs - sum(len(spec.chunk_runs(c)) for c in todo)
    bars: list[Any] = []

    def make_bar(note: str) -> Any:  # after submitting: a forked pool has no tqdm thread
        bar = _progress(spec.n_runs, initial, f"sweep {spec.scenario}", progress)
        if bar is not None:
            bars.append(bar)
            if note:
                bar.write(note)
        return bar

    t0 = time.perf_counter()
    try:
        if todo:
            with _executor(executor, workers, scheduler, len(todo)) as (ex, note):
                _execute(spec, out, ex, todo, lambda: make_bar(note))
    finally:
        for bar in bars:
            bar.close()
    elapsed = time.perf_counter() - t0
    cols = merge_chunks(out, spec)
    final = out / f"results{table_suffix()}"
    if len(cols.get("run_id", ())) == spec.n_runs:
        write_table(final, _rows(cols))
    new = spec.n_runs - initial
    res = SweepResults(cols, spec, complete=len(cols.get("run_id", ())) == spec.n_runs,
                       path=final)
    res.timing = {"new_runs": float(new), "elapsed_s": elapsed,
                  "runs_per_s": new / elapsed if new and elapsed > 0 else math.nan}
    return res


def _rows(cols: Mapping[str, np.ndarray]) -> list[dict[str, Any]]:
    n = len(cols.get("run_id", ()))
    return [{k: _py(c[i]) for k, c in cols.items()} for i in range(n)]


def _execute(spec: SweepSpec, out: Path, ex: cf.Executor, todo: Sequence[int],
             make_bar: Callable[[], Any]) -> None:
    """Submit every chunk in ``todo``, write each chunk's table as it arrives."""
    data = spec.to_dict()
    suffix = table_suffix()
    futures: dict[cf.Future, int] = {}
    written: set[int] = set()
    bar = None

    def save(fut: cf.Future, chunk: int) -> None:
        write_table(chunk_path(out, chunk, suffix), fut.result())
        written.add(chunk)
        if bar is not None:
            bar.update(len(spec.chunk_runs(chunk)))

    try:
        for c in todo:
            futures[ex.submit(run_chunk, data, list(spec.chunk_runs(c)))] = c
        bar = make_bar()
        for fut in cf.as_completed(futures):
            save(fut, futures[fut])
    except BaseException as exc:
        for fut in futures:
            fut.cancel()
        for fut, chunk in futures.items():  # keep every chunk that did finish
            if chunk not in written and fut.done() and not fut.cancelled() \
                    and fut.exception() is None:
                save(fut, chunk)
        if isinstance(exc, (KeyboardInterrupt, CoopreachError)):
            raise
        what = _one_line(f"{type(exc).__name__}: {exc}", 300)
        raise SweepError(f"a chunk of the sweep failed ({what}); the "
                         f"{len(written)} finished chunks are kept: rerun to resume") from exc


# ======================================================================================
# Heat maps
# ======================================================================================
def _parse_where(where: Mapping[str, Any] | Sequence[str] | None) -> dict[str, Any]:
    if where is None:
        return {}
    if isinstance(where, Mapping):
        return dict(where)
    out = {}
    for item in where:
        if "=" not in item:
            raise SweepError(f"a filter is NAME=VALUE; received {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def _typed(results: SweepResults, where: Mapping[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in where.items():
        col = results[k]
        if col.dtype != object and isinstance(v, str):
            try:
                v = float(v)
            except ValueError:
                raise SweepError(f"{k} is numeric; received {v!r}") from None
        out[k] = v
    return out


def plot_heatmap(results: SweepResults | str | os.PathLike[str], metric: str, x: str, y: str,
                 where: Mapping[str, Any] | Sequence[str] | None = None,
                 baseline: Mapping[str, Any] | Sequence[str] | None = None,
                 reduce: str = "mean", ax: Any = None) -> Any:
    """Draw a heat map of ``metric`` over the parameters ``x`` and ``y``; return the Figure.

    With ``baseline`` (e.g. ``{"coupling": "none"}``), plot the relative change
    ``metric / metric_baseline − 1`` [%] against the rows where the ``baseline`` values
    replace those of ``where``, on a diverging scale centred at 0.
    """
    try:
        import matplotlib.pyplot as plt
        from matplotlib.colors import TwoSlopeNorm
    except ImportError:
        raise OptionalDependencyError("heat maps need matplotlib; pip install "
                                      "coopreach[plot]") from None
    res = results if isinstance(results, SweepResults) else load_results(results)
    cond = _typed(res, _parse_where(where))
    piv = res.pivot(metric, x, y, cond, reduce)
    Z, Z0, label, cmap, norm = piv.Z, None, metric, "viridis", None
    title = f"{metric} ({reduce} over runs)" if (piv.counts > 1).any() else metric
    if baseline:
        base = {**cond, **_typed(res, _parse_where(baseline))}
        Z0 = res.pivot(metric, x, y, base, reduce).Z
        with np.errstate(divide="ignore", invalid="ignore"):
            Z = np.where((piv.Z == 0) & (Z0 == 0), 0.0, 100.0 * (piv.Z / Z0 - 1.0))
        Z[~np.isfinite(Z)] = np.nan  # a change against a zero baseline has no percentage
        label = f"change of {metric} [%]"
        span = float(np.nanmax(np.abs(Z))) if np.isfinite(Z).any() else 1.0
        cmap, norm = "RdBu_r", TwoSlopeNorm(0.0, -max(span, 1e-9), max(span, 1e-9))
        title = (f"{_fmt_cond(cond) or 'rows'} vs {_fmt_cond(base)}: {metric}\n"
                 "blue = lower than the baseline, red = higher")
    elif cond:
        title += f"\n{_fmt_cond(cond)}"
    if not np.isfinite(Z).any():
        raise SweepError(f"no successful run gives {metric} for the chosen rows "
                         f"({_fmt_cond(cond) or 'all rows'}); see the error column")
    if ax is None:
        fig, ax = plt.subplots(figsize=(1.1 * len(piv.x) + 3.2, 0.7 * len(piv.y) + 2.6),
                               layout="constrained")
    else:
        fig = ax.figure
    cm = plt.get_cmap(cmap).with_extremes(bad="0.85")  # grey: no value (see _why_blank)
    im = ax.imshow(np.ma.masked_invalid(Z), origin="lower", aspect="auto", cmap=cm, norm=norm)
    ax.set_xticks(range(len(piv.x)), [_fmt(v) for v in piv.x])
    ax.set_yticks(range(len(piv.y)), [_fmt(v) for v in piv.y])
    ax.set_xlabel(f"{x}: {PARAMETERS.get(x, '')}".rstrip(": "), fontsize=9)
    ax.set_ylabel(y)
    ax.set_title(title, fontsize=10)
    fig.colorbar(im, ax=ax, label=label)
    if Z.size <= 225:
        lo, hi = im.norm.vmin, im.norm.vmax
        for j in range(Z.shape[0]):
            for i in range(Z.shape[1]):
                v = Z[j, i]
                if not np.isfinite(v):
                    why = _why_blank(piv, j, i, Z0 if baseline else None)
                    ax.text(i, j, why, ha="center", va="center", fontsize=8)
                    continue
                rel = (v - lo) / (hi - lo) if hi > lo else 0.5
                dark = rel < 0.6 if cmap == "viridis" else abs(rel - 0.5) > 0.3
                ax.text(i, j, f"{v:+.0f} %" if baseline else f"{v:.3g}", ha="center",
                        va="center", fontsize=8, color="white" if dark else "black")
    return fig


def _why_blank(piv: Pivot, j: int, i: int, Z0: np.ndarray | None) -> str:
    """Why cell (j, i) has no colour: no successful run, an infinite value, a zero baseline."""
    if not piv.counts[j, i]:
        return "failed" if piv.n_failed[j, i] else "no run"
    if np.isinf(piv.Z[j, i]):
        return "inf"
    if Z0 is not None and np.isinf(Z0[j, i]):
        return "baseline inf"
    return "baseline 0" if Z0 is not None else "n/a"


def _fmt(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _fmt_cond(cond: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {_fmt(v)}" for k, v in cond.items())


def save_heatmap(out: str | os.PathLike[str], metric: str, x: str, y: str,
                 where: Mapping[str, Any] | Sequence[str] | None = None,
                 baseline: Mapping[str, Any] | Sequence[str] | None = None,
                 reduce: str = "mean", path: str | os.PathLike[str] | None = None) -> Path:
    """Draw :func:`plot_heatmap` of the sweep in ``out`` and save it as PNG (atomically).

    The default file is ``out/heatmap-METRIC-X-Y[-FILTERS].png``.
    """
    try:
        import matplotlib
    except ImportError:
        raise OptionalDependencyError("heat maps need matplotlib; pip install "
                                      "coopreach[plot]") from None
    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")  # a file, not a window
    import matplotlib.pyplot as plt

    fig = plot_heatmap(out, metric, x, y, where, baseline, reduce)
    if path is None:
        tags = [f"{k}={v}" for k, v in _parse_where(where).items()]
        tags += [f"vs-{k}={v}" for k, v in _parse_where(baseline).items()]
        stem = "-".join(["heatmap", metric, x, y, *tags])
        path = Path(out) / f"{stem}.png"
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=130)
    plt.close(fig)
    atomic_write(path, lambda fh: fh.write(buf.getvalue()))
    return path


__all__ = [
    "PARAMETERS",
    "Pivot",
    "SchedulerUnreachable",
    "SweepError",
    "SweepResults",
    "SweepSpec",
    "connect",
    "dask_summary",
    "load_results",
    "load_spec",
    "plot_heatmap",
    "read_table",
    "run_chunk",
    "run_sweep",
    "save_heatmap",
    "table_suffix",
    "write_table",
]
