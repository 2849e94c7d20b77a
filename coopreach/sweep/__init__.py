r"""Sweeps: gain maps and Monte Carlo over a scenario, on a local pool or a Dask cluster.

A sweep description (:class:`SweepSpec`, read from TOML or JSON) names a base scenario and
the parameters to vary (:data:`PARAMETERS`, the table of
:mod:`coopreach.scenarios.settings` that ``coopreach run --set`` also reads), as a grid or as
seeded random samples. It expands
to a deterministic list of runs with stable ids: run ``r`` is grid point ``r // samples`` and
sample ``r % samples`` (grid points in row-major order of the ``[grid]`` keys as written).
Runs are cut into chunks of ``chunk_size``; a worker runs a chunk with the top-level function
:func:`run_chunk` and returns one row per run: its parameters, the metrics of SPEC §5 and the
natural-motion measures of §6.5 (``straightness_left``, ...,
:mod:`coopreach.analysis.natural_motion`; NaN where undefined, the reason is in
``coopreach run``'s summary), or the error that stopped it (``error`` column, NaN metrics).

The results folder of :func:`run_sweep`::

    DIR/sweep.toml                  the normalised description; rerun it to resume
    DIR/sweep.lock                  held (fcntl.flock) by the process running the sweep
    DIR/chunks/chunk-00000.parquet  one table per finished chunk, written atomically
    DIR/results.parquet             every row, sorted by run id, once the sweep is complete

(``.csv`` instead of ``.parquet`` where pyarrow is missing). Every table records the hash of
the description and the run ids it holds (see :mod:`~coopreach.sweep.tables`). A chunk whose
file passes its check never runs again, so an interrupted sweep resumes where it stopped; a
chunk file that fails it (unreadable, truncated, another sweep's, another chunk's) is renamed
``*.rejected`` and recomputed, with a warning. The final merge checks that every run id
appears exactly once. A folder with chunks but no ``sweep.toml`` is refused, and so is a
folder another process is running. A sweep of more than ``max_runs`` runs (default
:data:`~coopreach.sweep.run.DEFAULT_MAX_RUNS`, 10^7; ``coopreach sweep --max-runs N``) is
refused before anything is enumerated; chunks are submitted a few at a time, and each
worker computes its runs' parameters from their ids, so no list of all runs is ever built.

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

One concept per module, dependencies pointing down the list:

- ``parameters``: the checks of distributions and the random draws (the parameters, their
  checks and their translation into a scenario are :mod:`coopreach.scenarios.settings`)
- ``normalise``: checking a raw description and filling in its defaults
- ``spec``: :class:`SweepSpec`, :func:`load_spec`
- ``reuse``: :class:`~coopreach.sweep.reuse.LoopCache`, a worker's closed loops kept by
  their runs' parameter values (a run whose parameters repeat an earlier run's gets its loop)
- ``chunk``: :func:`run_chunk`, which a worker runs
- ``tables``: :func:`write_table`, :func:`read_table`, :func:`table_suffix`, chunk files
  and their checks
- ``lock``: :func:`~coopreach.sweep.lock.folder_lock`, one process per results folder
- ``results``: :class:`SweepResults`, :class:`Pivot`, :func:`load_results`
- ``engines``: :func:`connect`, :func:`dask_summary`, the local process pool
- ``run``: :func:`run_sweep`
- ``heatmap``: :func:`plot_heatmap`, :func:`save_heatmap`

:class:`~coopreach.exceptions.SweepError` and
:class:`~coopreach.exceptions.SchedulerUnreachable` live in :mod:`coopreach.exceptions`.
"""

# ``X as X``: also reachable as before but outside __all__: the other public names of the
# former single module, and ``_start_method``, which the benchmarks use.
from ..exceptions import SchedulerUnreachable, SweepError
from .chunk import ERROR_TEXT_LIMIT as ERROR_TEXT_LIMIT
from .chunk import run_chunk
from .engines import BLAS_THREAD_VARIABLES as BLAS_THREAD_VARIABLES
from .engines import _start_method as _start_method
from .engines import connect, dask_summary
from .heatmap import plot_heatmap, save_heatmap
from .lineplot import plot_lines, save_lineplot
from .lock import folder_lock as folder_lock
from .parameters import PARAMETERS
from .results import Pivot, SweepResults, load_results
from .run import DEFAULT_MAX_RUNS as DEFAULT_MAX_RUNS
from .run import run_sweep
from .spec import SweepSpec, load_spec
from .tables import CHUNK_DIR as CHUNK_DIR
from .tables import chunk_path as chunk_path
from .tables import finished_chunks as finished_chunks
from .tables import merge_chunks as merge_chunks
from .tables import read_table, table_suffix, write_table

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
    "plot_lines",
    "read_table",
    "run_chunk",
    "run_sweep",
    "save_heatmap",
    "save_lineplot",
    "table_suffix",
    "write_table",
]
