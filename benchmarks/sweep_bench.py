"""Sweep throughput: runs per second on the local process pool and on a 2-worker Dask cluster.

The workload is a Monte Carlo sweep of the seed 000 pair (``planar2-shared-base``, mirror
spring coupling): ``n_runs`` runs of ``t_final`` seconds each, λ drawn uniformly in
[0.25, 1] and the start postures perturbed by 0.02 rad (σ), DOP853 at the default
tolerances, output every 10 ms. The same sweep runs twice, into fresh folders: on the local
pool (``workers`` processes) and on a ``distributed.LocalCluster`` with ``workers`` worker
processes of one thread each, started beforehand (a user passes the address of a running
cluster; its start-up time is reported apart). Each record::

    workload, option, integrator, us_per_step, whole_run_s, peak_mib, ratio_to_baseline,
    runs_per_s, worker_s_per_run, cluster_start_s, notes

``us_per_step`` is wall time per output sample over the whole sweep [µs] (all workers
together), ``peak_mib`` the largest resident memory of the process tree (this process, the
pool's workers or the cluster's nannies and workers) sampled every 0.2 s, and
``ratio_to_baseline`` the wall time against the local pool's (Dask's overhead = ratio − 1),
``worker_s_per_run`` the mean time a worker spent per run (the same on both engines unless
the machine is busy: it separates contention from the engines' overhead).

Each figure is the median of ``repeats`` (default 3) runs; the pool runs all of its repeats
first (see :func:`bench_sweep`).

Run ``python benchmarks/sweep_bench.py [N_RUNS [T_FINAL [REPEATS]]]``.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from coopreach.sweep import SweepSpec, run_sweep

SCENARIO = "planar2-shared-base"
WORKERS = 2
DT_OUT = 0.01


def workload_spec(n_runs: int, t_final: float, chunk_size: int = 16) -> SweepSpec:
    """The benchmark's sweep: ``n_runs`` seeded draws on the seed 000 pair."""
    return SweepSpec.from_dict({
        "sweep": {"scenario": SCENARIO, "mode": "random", "seed": 0, "samples": n_runs},
        "random": {"lam": {"low": 0.25, "high": 1.0}},
        "fixed": {"q0_perturbation": 0.02},
        "run": {"t_final": t_final, "dt_out": DT_OUT, "chunk_size": chunk_size},
    })


_SAMPLER = r"""
import sys, psutil
root, period, me = psutil.Process(int(sys.argv[1])), float(sys.argv[2]), psutil.Process()
peak = 0.0
def sample():
    global peak
    total = 0
    for p in [root, *root.children(recursive=True)]:
        if p.pid == me.pid:
            continue
        try:
            total += p.memory_info().rss
        except psutil.Error:
            pass
    peak = max(peak, total / 2**20)
import select
while True:
    sample()
    if select.select([sys.stdin], [], [], period)[0]:  # the benchmark closed the pipe
        break
sample()
print(peak)
"""


class PeakMemory:
    """Largest summed RSS of this process and all its descendants [MiB], sampled every 0.2 s.

    The sampler is a separate process, not a thread: a thread in this process would make the
    sweep's local pool start its workers by forkserver (``_start_method`` forks only from a
    single-threaded process), fresh interpreters whose start-up the timing would include,
    where ``coopreach sweep`` forks.
    """

    def __init__(self, period_s: float = 0.2) -> None:
        self._period = period_s
        self.peak_mib = 0.0
        self._proc: subprocess.Popen[str] | None = None

    def __enter__(self) -> PeakMemory:
        self._proc = subprocess.Popen(
            [sys.executable, "-c", _SAMPLER, str(os.getpid()), str(self._period)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        return self

    def __exit__(self, *exc: Any) -> None:
        assert self._proc is not None
        out, _ = self._proc.communicate("", timeout=30)
        self.peak_mib = float(out.strip() or 0.0)


def _record(option: str, spec: SweepSpec, seconds: float, peak: float, base: float | None,
            worker_s: float, notes: str, cluster_start_s: float = 0.0) -> dict[str, Any]:
    n, t_final = spec.n_runs, spec.data["run"]["t_final"]
    steps = n * round(t_final / DT_OUT)
    return {
        "workload": f"{n} runs x {t_final:g} s, {SCENARIO} (seed 000), mirror coupling, "
                    f"random lam and q0, chunks of {spec.chunk_size}",
        "option": option,
        "integrator": _integrator(),
        "us_per_step": 1e6 * seconds / steps,
        "whole_run_s": seconds,
        "peak_mib": peak,
        "ratio_to_baseline": seconds / base if base else 1.0,
        "runs_per_s": n / seconds,
        "worker_s_per_run": worker_s,
        "cluster_start_s": cluster_start_s,
        "notes": notes,
    }


def _integrator() -> str:
    """The default integrator and the backend a run of the workload takes."""
    from coopreach import scenarios
    from coopreach.sim import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL

    info = scenarios.get(SCENARIO).simulate(t_final=DT_OUT, dt_out=DT_OUT).info
    return (f"{DEFAULT_METHOD} rtol {DEFAULT_RTOL:g} atol {DEFAULT_ATOL:g}, dt_out 10 ms, "
            f"{info.get('backend', 'python')} backend")


def _timed(spec: SweepSpec, out: Path, **where: Any) -> tuple[float, float, float]:
    """Wall time [s], peak memory [MiB] and mean worker time per run [s] of one sweep."""
    with PeakMemory() as mem:
        t0 = time.perf_counter()
        res = run_sweep(spec, out, progress=False, **where)
        seconds = time.perf_counter() - t0
    if not res.complete or res.failed.any():
        raise RuntimeError(f"benchmark sweep incomplete or failed: {res}")
    return seconds, mem.peak_mib, float(res["elapsed_s"].mean())


def bench_sweep(n_runs: int = 1000, t_final: float = 10.0, workers: int = WORKERS,
                repeats: int = 3) -> list[dict[str, Any]]:
    """Run the workload on the local pool and on a Dask LocalCluster; one record each.

    The pool runs every repeat first, then each repeat starts a cluster and runs on it (a
    pool started after a Dask client in this process would use forkserver workers, not the
    forked ones a user's sweep gets). Each record gives the median over the
    repeats (wall time, peak memory, worker time per run; ``whole_run_s_each`` lists every
    repeat's wall time), and Dask's ``ratio_to_baseline`` is the median of the repeats' own
    ratios Dask / pool.
    """
    import distributed

    from coopreach.sweep import _start_method

    spec = workload_spec(n_runs, t_final)
    got: dict[str, list[tuple[float, float, float]]] = {"pool": [], "dask": []}
    method, started = _start_method(), []
    with tempfile.TemporaryDirectory(prefix="coopreach-bench-") as tmp:
        # every pool run first: a Dask client leaves a thread in this process, and a pool
        # started after it forks no more (coopreach.sweep's start method: forkserver, whose
        # workers import coopreach and build the dynamics afresh, ~2x the sweep's time here)
        for rep in range(repeats):
            got["pool"].append(_timed(spec, Path(tmp) / f"pool-{rep}", workers=workers))
        for rep in range(repeats):
            t0 = time.perf_counter()
            with distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                          processes=True, host="127.0.0.1",
                                          dashboard_address=":0") as cluster:
                started.append(time.perf_counter() - t0)
                got["dask"].append(_timed(spec, Path(tmp) / f"dask-{rep}",
                                          scheduler=cluster.scheduler_address))

    def median(engine: str, k: int) -> float:
        return statistics.median(g[k] for g in got[engine])

    ratio = statistics.median(d[0] / p[0] for p, d in zip(got["pool"], got["dask"],
                                                         strict=True))
    rows = [_record("local-pool", spec, median("pool", 0), median("pool", 1), None,
                    median("pool", 2),
                    f"ProcessPoolExecutor, {workers} processes, {method} start; median of "
                    f"{repeats}"),
            _record(f"dask-localcluster-{workers}", spec, median("dask", 0), median("dask", 1),
                    None, median("dask", 2),
                    f"LocalCluster, {workers} worker processes x 1 thread, default config; "
                    f"median of {repeats}, ratio the median of the repeats' ratios",
                    statistics.median(started))]
    rows[1]["ratio_to_baseline"] = ratio
    for row, engine in zip(rows, ("pool", "dask"), strict=True):
        row["whole_run_s_each"] = [g[0] for g in got[engine]]
    return rows


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    t = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
    r = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    rows = bench_sweep(n, t, repeats=r)
    for r in rows:
        print(f"{r['option']:22s} {r['runs_per_s']:7.2f} runs/s  {r['whole_run_s']:8.2f} s  "
              f"{r['us_per_step']:8.2f} us/step  peak {r['peak_mib']:7.1f} MiB  "
              f"x{r['ratio_to_baseline']:.3f}  worker {r['worker_s_per_run']:.3f} s/run"
              + (f"  (cluster start {r['cluster_start_s']:.2f} s)" if r["cluster_start_s"]
                 else "") + "  each " + " ".join(f"{x:.2f}" for x in r["whole_run_s_each"]))
    overhead = 100 * (rows[1]["ratio_to_baseline"] - 1)
    print(f"workload: {rows[0]['workload']}")
    for r in rows:
        print(f"{r['option']}: {r['notes']}")
    print(f"Dask overhead over the local pool: {overhead:+.1f} %")
