"""Checking a raw sweep description and filling in its defaults.

:func:`normalise` turns nested dicts in the TOML/JSON layout into the normalised tables that
:class:`~coopreach.sweep.spec.SweepSpec` holds, or raises a
:class:`~coopreach.exceptions.SweepError` that lists the valid tables, keys or parameters.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .. import scenarios
from ..budget import check_duration
from ..exceptions import CoopreachError, SweepError
from ..files.strict_json import MAX_DEPTH, nesting_depth, shown
from ..scenarios.settings import MAX_SEED
from ..scenarios.user_terms import (
    check_field,
    default_term,
    is_file_spec,
    jsonable,
    load_term_class,
    typed_field,
)
from ..terms import Term
from .parameters import (
    _RUN_DEFAULTS,
    _RUN_KEYS,
    _SWEEP_KEYS,
    _TABLES,
    PARAMETERS,
    _check_distribution,
    _check_run_setting,
    _check_together,
    _check_value,
    _unknown,
)


def normalise(raw: Mapping[str, Any], root: Path | None = None
              ) -> tuple[dict[str, Any], scenarios.Scenario]:
    """Check a description given as nested dicts; return its normalised tables and base scenario.

    See :meth:`SweepSpec.from_dict <coopreach.sweep.spec.SweepSpec.from_dict>`, which wraps
    the result, for what is checked and raised. ``root`` is the folder relative paths of
    ``[sweep] terms`` are read from (the description file's; default the working folder);
    the normalised tables hold them as absolute paths, so that a results folder's
    ``sweep.toml`` names the same files.
    """
    if not isinstance(raw, Mapping):
        raise SweepError(f"a sweep description is a table of tables; received {shown(raw)}")
    if nesting_depth(raw) > MAX_DEPTH:
        raise SweepError(f"the sweep description nests tables and lists more than {MAX_DEPTH} "
                         "deep; a value is a number, a string, a flat list or a distribution "
                         "table")
    for table in raw:
        if table not in _TABLES:
            raise _unknown("table", table, _TABLES, "the sweep description")
        if not isinstance(raw[table], Mapping):
            raise SweepError(f"[{table}] must be a table; received {shown(raw[table])}")
    head = dict(raw.get("sweep", {}))
    for key in head:
        if key not in _SWEEP_KEYS:
            raise _unknown("key", key, _SWEEP_KEYS, "[sweep]")
    if "scenario" not in head:
        raise SweepError("[sweep] needs scenario = NAME; registered: "
                         f"{', '.join(scenarios.names())}")
    base = scenarios.get(str(head["scenario"]))
    team = "team" in scenarios.tags(str(head["scenario"]))
    if team and head.get("terms"):
        raise SweepError(f"[sweep] scenario {shown(head['scenario'])} is a team of arms (tag "
                         "team), which takes no [sweep] terms; leave out terms, or sweep a "
                         "scenario of two arms")
    mode = head.get("mode", "grid")
    if mode not in ("grid", "random"):
        raise SweepError(f"[sweep] mode must be 'grid' or 'random'; received {shown(mode)}")
    seed = head.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise SweepError(f"[sweep] seed must be an integer >= 0 and <= 2**63 - 1; received "
                         f"{shown(seed)}")
    samples = head.get("samples", 1 if mode == "grid" else None)
    if isinstance(samples, bool) or not isinstance(samples, int) \
            or not 1 <= samples <= MAX_SEED:
        raise SweepError(f"[sweep] samples must be an integer >= 1 and <= 2**63 - 1 (the number of "
                         f"random draws); received {shown(samples)}")
    term_specs, defaults = _load_terms(head.get("terms", []), root, base)
    check_value = _check_team_value(base) if team else _check_value

    def term_value(current: Any, value: Any, where: str) -> Any:
        return jsonable(typed_field(current, value, where, SweepError))

    grid = {}
    for name, values in raw.get("grid", {}).items():
        if "." in name:
            current = _term_field(name, "[grid]", defaults)
            values = values if isinstance(values, list) else [values]
            if not values:
                raise SweepError(f"the grid is empty: [grid] {name} = [] has no values; give "
                                 "at least one")
            grid[name] = [term_value(current, v, f"[grid] {name}") for v in values]
            continue
        if name not in PARAMETERS:
            raise _unknown("sweep parameter", name, list(PARAMETERS), "[grid]")
        if team:
            _check_team_name(name, base, "[grid]")
        if not isinstance(values, list):
            values = [values]
        if not values:
            raise SweepError(f"the grid is empty: [grid] {name} = [] has no values; give "
                             f"at least one, e.g. {name} = [{_example(name)}]")
        grid[name] = [check_value(name, v, f"[grid] {name}") for v in values]
    rand = {}
    for name, dist in raw.get("random", {}).items():
        if "." in name:
            current = _term_field(name, "[random]", defaults)
            rand[name] = _check_distribution(
                name, dist, lambda v, w, c=current: term_value(c, v, w),
                choices_only=not isinstance(current, float))
            continue
        if name not in PARAMETERS:
            raise _unknown("sweep parameter", name, list(PARAMETERS), "[random]")
        if team:
            _check_team_name(name, base, "[random]")
        rand[name] = _check_distribution(name, dist, (lambda v, w, n=name: check_value(n, v, w))
                                         if team else None)
    fixed = {}
    for name, value in raw.get("fixed", {}).items():
        if "." in name:
            current = _term_field(name, "[fixed]", defaults)
            fixed[name] = term_value(current, value, f"[fixed] {name}")
            continue
        if name not in PARAMETERS:
            raise _unknown("sweep parameter", name, list(PARAMETERS), "[fixed]")
        if team:
            _check_team_name(name, base, "[fixed]")
        fixed[name] = check_value(name, value, f"[fixed] {name}")
    seen: dict[str, str] = {}
    for table, names in (("grid", grid), ("random", rand), ("fixed", fixed)):
        for name in names:
            if name in seen:
                raise SweepError(f"parameter {name!r} is given in both [{seen[name]}] and "
                                 f"[{table}]; keep one")
            seen[name] = table
    if not team:
        _check_together([n for n in seen if "." not in n], base)
    elif "edge_weights" in seen:
        _check_weights(base, grid, rand, fixed)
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
    for key in ("dt_out", "rtol", "atol", "method", "enforce_theorem", "dynamics"):
        if key in run:
            run[key] = _check_run_setting(key, run[key])
    _check_durations(run, grid, rand, fixed)
    if isinstance(run["chunk_size"], bool) or not isinstance(run["chunk_size"], int) \
            or not 1 <= run["chunk_size"] <= MAX_SEED:
        raise SweepError(f"[run] chunk_size must be an integer >= 1 and <= 2**63 - 1; received "
                         f"{shown(run['chunk_size'])}")
    head_out = {"scenario": base.name, "mode": mode, "seed": seed, "samples": samples}
    if term_specs:  # only when given: the hash of a sweep without terms is unchanged
        head_out["terms"] = term_specs
    if "description" in head:
        head_out["description"] = str(head["description"])
    data = {"sweep": head_out, "grid": grid, "random": rand, "fixed": fixed,
            "run": {k: run[k] for k in _RUN_KEYS if k in run}}
    return data, base


TERMS_WHERE = "[sweep] terms"


def _check_team_name(name: str, base: Any, table: str) -> None:
    """Refuse a parameter a team scenario does not take (the message lists those it does)."""
    from ..scenarios.team import SETTABLE

    takes = (*SETTABLE, "coupling")
    if name not in takes:
        raise SweepError(f"{table} {name} does not apply to the team scenario {base.name!r}; "
                         f"a team sweep takes {', '.join(takes)}")


def _check_team_value(base: Any) -> Any:
    """The value check of a team scenario's parameters: ``check(name, value, where)``.

    ``coupling`` is one of the team's edge kinds; every value is also tried on the scenario
    (:func:`coopreach.scenarios.team.configure_team`), so that an ``n_arms`` outside its
    range is refused here and not in every run's row.
    """
    from ..scenarios.team import TEAM_COUPLINGS, configure_team

    def check(name: str, value: Any, where: str) -> Any:
        if name == "coupling":
            if not isinstance(value, str) or value not in TEAM_COUPLINGS:
                raise SweepError(f"coupling {shown(value)} in {where} is not an edge kind of "
                                 f"the team scenario {base.name!r}; couplings: "
                                 f"{', '.join(TEAM_COUPLINGS)}")
            return value
        value = _check_value(name, value, where)
        if name == "edge_weights":  # their count depends on n_arms and graph: _check_weights
            return value
        try:
            configure_team(base, {name: value})
        except CoopreachError as exc:
            raise SweepError(f"{where}: {exc}") from None
        return value

    return check


def _check_weights(base: Any, grid: dict[str, Any], rand: dict[str, Any],
                   fixed: dict[str, Any]) -> None:
    """Every ``edge_weights`` value fits every graph it meets: one weight per edge.

    The graphs are those of the ``n_arms`` and ``graph`` values of the tables (a grid's every
    value, a random choice's every choice, the fixed value, else the scenario's), so that a
    wrong count is refused when the description is read, not in every run's row.
    """
    from ..scenarios.team import configure_team

    def values(name: str) -> list[Any]:
        if name in grid:
            return list(grid[name])
        if name in rand:
            return list(rand[name].get("choices", [getattr(base, name)]))
        return [fixed.get(name, getattr(base, name))]

    table = next(t for t, d in (("grid", grid), ("random", rand), ("fixed", fixed))
                 if "edge_weights" in d)
    for weights in values("edge_weights"):
        for n_arms in values("n_arms"):
            for graph in values("graph"):
                try:
                    configure_team(base, {"n_arms": n_arms, "graph": graph,
                                          "edge_weights": weights})
                except CoopreachError as exc:
                    raise SweepError(f"[{table}] edge_weights: {exc}") from None


def _load_terms(specs: Any, root: Path | None, base: scenarios.Scenario
                ) -> tuple[list[str], dict[str, Term]]:
    """``[sweep] terms``: the normalised specs, and each class's term built for ``base``.

    A file path becomes absolute (relative to ``root``). The built terms (``example(system)``
    or ``CLASS()`` on the base scenario's system) give each field's current value, by which
    the sweep's values are typed and checked.
    """
    if not isinstance(specs, list) or not all(isinstance(s, str) for s in specs):
        raise SweepError(f"{TERMS_WHERE} must be a list of \"FILE.py:CLASS\" or "
                         f"\"module:CLASS\" strings; received {shown(specs)}")
    out: list[str] = []
    defaults: dict[str, Term] = {}
    for spec in specs:
        cls = load_term_class(spec, TERMS_WHERE, SweepError, root)
        name = cls.__name__
        if name in defaults:
            raise SweepError(f"{TERMS_WHERE} names two classes {name!r}; a CLASS.FIELD name "
                             "must say which, so give each class once")
        module_of, _, cls_name = spec.rpartition(":")
        if is_file_spec(module_of):
            path = Path(module_of).expanduser()
            if root is not None and not path.is_absolute():
                path = root / path
            spec = f"{path.resolve()}:{cls_name}"
        out.append(spec)
        defaults[name] = default_term(cls, base.system, TERMS_WHERE, SweepError)
    return out, defaults


def _term_field(name: str, table: str, defaults: Mapping[str, Term]) -> Any:
    """The current value of the user term's field ``CLASS.FIELD``; SweepError if unknown."""
    owner, _, field = name.partition(".")
    where = f"{table} {name}"
    if owner not in defaults:
        raise SweepError(f"{where}: {owner!r} is not a class of {TERMS_WHERE} (given: "
                         f"{', '.join(defaults) or 'none'}); add \"FILE.py:{owner}\" to "
                         f"{TERMS_WHERE}")
    return check_field(defaults[owner], field, where, SweepError)


def _check_durations(run: dict[str, Any], grid: Mapping[str, Any], rand: Mapping[str, Any],
                     fixed: Mapping[str, Any]) -> None:
    """Refuse every duration of the sweep that ``coopreach run`` refuses (shorter than dt_out).

    ``[run] t_final``, and ``t_final`` in ``[grid]`` and ``[fixed]``, the choices of its
    ``[random]`` distribution or its ``low`` bound (the shortest draw):
    :func:`coopreach.budget.check_duration`, so that ``t_final = 1e-300`` is an error and not
    a sweep of start states that "none failed".
    """
    durations = [("[run] t_final", run["t_final"])]
    durations += [("[grid] t_final", t) for t in grid.get("t_final", [])]
    if "t_final" in fixed:
        durations.append(("[fixed] t_final", fixed["t_final"]))
    dist = rand.get("t_final", {})
    durations += [("[random] t_final", t) for t in dist.get("choices", [])]
    if "low" in dist:
        durations.append(("[random] t_final low", dist["low"]))
    for where, t_final in durations:
        try:
            check_duration(t_final, run["dt_out"])
        except CoopreachError as exc:
            raise SweepError(f"{where}: {exc}") from None


def _example(name: str) -> str:
    return {"coupling": '"none", "velocity"', "left_mass_scale": "1.0, 2.0",
            "right_mass_scale": "1.0, 2.0", "t_final": "5.0"}.get(name, "0.0, 0.5")
