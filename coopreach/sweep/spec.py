"""The sweep description :class:`SweepSpec`: its runs, and its TOML/JSON files.

A description expands to a deterministic list of runs with stable ids: run ``r`` is grid
point ``r // samples`` and sample ``r % samples``; runs are cut into chunks of
``chunk_size``. :func:`load_spec` reads one from a file, :meth:`SweepSpec.to_toml` writes it.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from .. import scenarios
from ..exceptions import SweepError
from ..scenarios.settings import (
    MAX_DEPTH,
    MAX_MAGNITUDE,
    configure,
    cut,
    random_stream,
    text_depth,
)
from ..scenarios.user_terms import (
    check_field,
    default_term,
    load_term_class,
    replace_fields,
    typed_field,
    with_terms,
)
from .normalise import TERMS_WHERE, normalise
from .parameters import _MATRIX_PARAMS, _TABLES, _TEXT_PARAMS, _draw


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
    def from_dict(cls, raw: Mapping[str, Any], root: str | os.PathLike[str] | None = None
                  ) -> SweepSpec:
        """Check and normalise a description given as nested dicts (TOML/JSON layout).

        ``root`` is the folder the relative paths of ``[sweep] terms`` are read from
        (:func:`load_spec` passes the file's folder; default the working folder).

        Raises
        ------
        SweepError
            Unknown table, key or parameter (the message lists the valid ones), an empty
            grid, a value out of range (e.g. a mass scale <= 0), a malformed distribution.
            A ``[sweep] terms`` file that is missing or raises on import, a class that is not
            a :class:`~coopreach.terms.Term`, an unknown ``CLASS.FIELD`` (the message lists
            the fields) or a value of the wrong type for it.
        ScenarioError
            Unknown scenario name.
        """
        data, base = normalise(raw, None if root is None else Path(root))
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
    def sha256(self) -> str:
        """Hash of the normalised description, recorded in every table the sweep writes.

        SHA-256 of :attr:`data` as JSON with its keys in their order (the order of the
        ``[grid]`` keys decides which run is which), so two descriptions have the same hash
        exactly when they give the same runs with the same ids.
        """
        text = json.dumps(self.data, ensure_ascii=True, separators=(",", ":"), allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def text_columns(self) -> list[str]:
        """Parameter columns stored as text: the choices given, and gains given as lists.

        ``coupling`` always, ``delay_profile`` if given, and Kp, Kd, Kp_right, Kd_right if
        a value is a list (joint_damping, joint_friction also if one is "urdf").
        """
        given = {*self.data["grid"], *self.data["random"], *self.data["fixed"]}
        out = ["coupling", *(n for n in _TEXT_PARAMS if n != "coupling" and n in given)]
        for name in (*_MATRIX_PARAMS, *(n for n in given if "." in n)):  # CLASS.FIELD too
            values = [*self.data["grid"].get(name, []),
                      *self.data["random"].get(name, {}).get("choices", [])]
            if name in self.data["fixed"]:
                values.append(self.data["fixed"][name])
            if any(isinstance(v, (list, str)) for v in values):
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
            out[name] = _draw(dist, random_stream(seed, sample, name))
        out.update(self.data["fixed"])
        out.setdefault("coupling", self.base.coupling if self.is_team
                       else self.base.default_coupling)
        return out

    @property
    def is_team(self) -> bool:
        """Whether the base scenario is a team of arms (tag ``"team"``)."""
        return "team" in scenarios.tags(self.scenario)

    @property
    def term_specs(self) -> list[str]:
        """``[sweep] terms``: the user's terms, ``/absolute/FILE.py:CLASS`` or ``module:CLASS``."""
        return list(self.data["sweep"].get("terms", []))

    def setup(self, run_id: int, params: Mapping[str, Any] | None = None
              ) -> tuple[scenarios.Scenario, str, float]:
        """``(scenario, coupling, t_final)`` of run ``run_id``, ready to simulate.

        ``params``: the run's :meth:`parameters`, when the caller has them already (each
        random draw makes a generator: ~12 us).

        :func:`coopreach.scenarios.settings.configure` of the run's parameters, as
        ``coopreach run --set`` does; ``q0_perturbation`` draws from the stream of the
        sweep's seed and the run's sample. The ``[sweep] terms`` are built for the run's
        system (``example(system)`` or ``CLASS()``), their ``CLASS.FIELD`` values replaced,
        and added to its loop, as ``coopreach run --term FILE.py:CLASS --set CLASS.FIELD=V``
        does; each class is imported here, in the process that runs the sweep's chunk.
        """
        params = self.parameters(run_id) if params is None else params
        if self.is_team:
            from ..scenarios.team import configure_team

            return configure_team(self.base, params, t_final=self.data["run"]["t_final"])
        sc, label, t_final = configure(
            self.base, {k: v for k, v in params.items() if "." not in k},
            t_final=self.data["run"]["t_final"], seed=self.data["sweep"]["seed"],
            sample=run_id % self.samples)
        if not self.term_specs:
            return sc, label, t_final
        terms = []
        for spec in self.term_specs:
            cls = load_term_class(spec, TERMS_WHERE, SweepError)
            term = default_term(cls, sc.system, TERMS_WHERE, SweepError)
            replaced = {}
            for name, value in params.items():
                owner, _, field = name.partition(".")
                if owner == cls.__name__:
                    where = f"{name} = {cut(repr(value))}"
                    current = check_field(term, field, where, SweepError)
                    replaced[field] = typed_field(current, value, where, SweepError)
            terms.append(replace_fields(term, replaced, TERMS_WHERE, SweepError))
        return with_terms(sc, terms), label, t_final

    def simulate_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :meth:`Scenario.simulate` shared by every run."""
        run = self.data["run"]
        kw = {k: run[k] for k in ("dt_out", "method", "rtol", "atol", "enforce_theorem",
                                  "dynamics") if k in run}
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
            lines.extend(f"{_key(key)} = {_toml(value)}" for key, value in body.items())
        return "\n".join(lines) + "\n"


def _key(name: str) -> str:
    """A TOML key: bare if it can be, else quoted (``"SpringK.k"``: a dot would nest)."""
    return name if name and all(c.isascii() and (c.isalnum() or c in "_-")
                                for c in name) else json.dumps(name)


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
        return "{" + ", ".join(f"{_key(k)} = {_toml(v)}" for k, v in value.items()) + "}"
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
    name = cut(str(path), 200)
    try:
        if not path.is_file():
            raise SweepError(f"no sweep description {name!r}; pass a .toml or .json file")
        if path.suffix not in (".toml", ".json"):
            raise SweepError(f"{name!r}: a sweep description ends in .toml or .json")
        text = path.read_text(encoding="utf-8")
    except OSError as exc:  # a name too long, a file not readable
        raise SweepError(f"cannot read the sweep description {name!r} ({exc.strerror}); "
                         "pass a readable .toml or .json file") from None
    except UnicodeDecodeError as exc:
        raise SweepError(f"cannot parse {name!r}: {exc}") from None
    if text_depth(text) > MAX_DEPTH:
        raise SweepError(f"cannot parse {name!r}: it nests lists or tables more than "
                         f"{MAX_DEPTH} deep; a sweep description holds numbers, strings, flat "
                         "lists and distribution tables")
    try:
        raw = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise SweepError(f"cannot parse {name!r}: {exc}") from None
    except ValueError:  # the parsers read integers with int(): at most 4 300 digits
        raise SweepError(f"cannot parse {name!r}: it holds an integer of more than 4300 "
                         f"digits; give numbers within ±{MAX_MAGNITUDE:g}") from None
    except RecursionError:
        raise SweepError(f"cannot parse {name!r}: it nests lists or tables too deeply"
                         ) from None
    return SweepSpec.from_dict(raw, path.resolve().parent)
