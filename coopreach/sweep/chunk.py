"""Running one chunk of a sweep, in a worker: :func:`run_chunk`, one row per run.

:func:`run_chunk` is a top-level function, importable by its qualified name
``coopreach.sweep.chunk.run_chunk``, so that any executor (a process pool, Dask) can pickle
it. A run that raises records its error in its row; the other runs go on.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Mapping, Sequence
from typing import Any

from ..codegen import use_dynamics
from ..results.run_folder import run_metrics
from ..sim import run_batch
from ..sim.compiled import compile_loop, why_not_compiled
from .reuse import LOOPS, run_key
from .spec import SweepSpec


def _simulate_all(spec: SweepSpec, run_ids: Sequence[int], params: Sequence[Any]
                  ) -> tuple[list[Any], list[Any]]:
    """Simulate runs (:func:`_simulate_chunk`) on the ``[run] dynamics`` when it is given."""
    kw = spec.simulate_kwargs()
    if "dynamics" not in kw:
        return _simulate_chunk(spec, run_ids, kw, params)
    with use_dynamics(kw.pop("dynamics")):
        return _simulate_chunk(spec, run_ids, kw, params)


def _simulate_chunk(spec: SweepSpec, run_ids: Sequence[int], kw: dict[str, Any],
                    params: Sequence[Any]) -> tuple[list[Any], list[Any]]:
    """Simulate runs: each run's setup, and a Trajectory or the exception that stopped it.

    The setups are ``(scenario, coupling, t_final)`` or the exception that stopped it; the
    row's natural-motion measures need the scenario's arms.

    Uses ``coopreach.sim.run_batch(scenarios, couplings, t_final, dt_out, method=...,
    rtol=..., atol=..., threads=1, build_loop=...)`` when the runs share ``t_final`` and the
    theorem is enforced; one thread, since the sweep's parallelism is its workers. Runs whose
    parameters give equal loops share one (:data:`coopreach.sweep.reuse.LOOPS`, kept by the
    parameters' values). Anything else, or a batch that raises, runs
    :meth:`Scenario.simulate` one at a time.
    """
    setups: list[Any] = []
    for r, p in zip(run_ids, params, strict=True):
        try:
            setups.append(spec.setup(r, p))
        except Exception as exc:  # noqa: BLE001 - recorded in the run's row
            setups.append(exc)
    if spec.is_team:  # a team runs on the Python path, one run at a time
        return setups, [s if isinstance(s, Exception) else _simulate_team(s, kw)
                        for s in setups]
    ok = [s for s in setups if not isinstance(s, Exception)]
    batch = run_batch
    tolerances = {k: kw[k] for k in ("rtol", "atol") if k in kw}
    if (ok and len({s[2] for s in ok}) == 1
            and set(kw) - set(tolerances) == {"dt_out", "method", "enforce_theorem"}
            and kw["enforce_theorem"]):
        sweep = spec.sha256
        keys = {id(s[0]): run_key(sweep, p, r % spec.samples,
                                  getattr(s[0], "loop_reads_start", True))
                for r, p, s in zip(run_ids, params, setups, strict=True)
                if not isinstance(s, Exception)}

        def build_loop(sc: Any, label: str | None) -> tuple[Any, Any]:
            return LOOPS.loop(sc, label, keys.get(id(sc)))

        try:
            results = list(batch([s[0] for s in ok], [s[1] for s in ok], ok[0][2],
                                 dt_out=kw["dt_out"], method=kw["method"], threads=1,
                                 build_loop=build_loop, **tolerances))
        except Exception:  # noqa: BLE001 - fall back to single runs, which record errors
            results = []
        if len(results) == len(ok):
            it = iter(results)
            return setups, [s if isinstance(s, Exception) else next(it) for s in setups]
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
    return setups, out


def _simulate_team(setup: Any, kw: dict[str, Any]) -> Any:
    """A team run's :class:`~coopreach.team.TeamTrajectory`, or the exception it raised."""
    sc, _, t_final = setup
    try:
        return sc.simulate(t_final, **kw)
    except Exception as exc:  # noqa: BLE001 - recorded in the run's row
        return exc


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
    ``error_type``, and no metrics; the other runs go on. A run's metrics are SPEC §5's and
    the natural-motion measures of §6.5 (:func:`coopreach.results.run_metrics`).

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
    run_ids = list(run_ids)
    every = [_parameters(spec, r) for r in run_ids]
    setups, results = _simulate_all(spec, run_ids, every)
    elapsed = (time.perf_counter() - t0) / max(len(results), 1)
    for r, params, setup, res in zip(run_ids, every, setups, results, strict=True):
        row: dict[str, Any] = {"run_id": int(r), "sample": int(r % spec.samples)}
        row.update({n: _cell((params or {}).get(n), n in text) for n in names})
        if isinstance(res, Exception):
            row.update(error=_one_line(f"{type(res).__name__}: {res}"),
                       error_type=type(res).__name__)
        else:
            row.update(res.metrics() if spec.is_team else run_metrics(res, setup[0].system)[0])
            row.update(error="", error_type="")
        row["elapsed_s"] = elapsed
        rows.append(row)
    return rows


def _parameters(spec: SweepSpec, run_id: int) -> Any:
    """The run's parameters; ``None`` if they raise (then its setup raises, for its row)."""
    try:
        return spec.parameters(run_id)
    except Exception:  # noqa: BLE001 - cannot happen for ids from chunk_runs
        return None


def warm(spec: SweepSpec) -> None:
    """Fill in this process the caches a worker fills at its first run; never raises.

    Run 0's closed loop and engine are built once (the arms, their URDF checks, the engine's
    generated dynamics and the imports behind them: ~50 ms the first time, a worker's first
    chunk cost that much more than its next). A local pool forked after this starts warm,
    and so does every later sweep of this process. Whatever raises here is left to the runs,
    which report it in their rows.
    """
    if spec.is_team:
        return
    kw = spec.simulate_kwargs()
    try:
        with use_dynamics(kw["dynamics"]) if "dynamics" in kw else contextlib.nullcontext():
            sc, label, _ = spec.setup(0)
            loop = sc.closed_loop(label)
            if why_not_compiled(loop) is None:
                compile_loop(loop, checked=True)
    except Exception:  # noqa: BLE001 - a cache left cold: the runs report their own errors
        return


def run_chunks(spec_data: Mapping[str, Any], chunks: Sequence[Sequence[int]]
               ) -> list[list[dict[str, Any]]]:
    """Run several chunks in one task; the rows of each, as :func:`run_chunk` gives them.

    A Dask task of a few chunks amortises the scheduler's round trip over more runs while
    every chunk keeps its own table (:func:`coopreach.sweep.run.run_sweep` groups them).
    """
    return [run_chunk(spec_data, runs) for runs in chunks]
