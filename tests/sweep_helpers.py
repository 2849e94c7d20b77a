"""What the sweep tests share: in-process executors, a 12-run grid and a row comparison."""

from __future__ import annotations

import concurrent.futures as cf
from typing import Any

import numpy as np

T_SHORT = 0.5
"""Run length of the test sweeps [s]: long enough for the metrics to be non-trivial."""
RTOL = 1e-12
"""Rows of the same runs computed twice: the same arithmetic, so equal to round-off."""
NOT_COMPARED = ("elapsed_s",)
"""Row fields that differ between two computations of the same run (wall time)."""


class InlineExecutor(cf.Executor):
    """Runs each task at submit time, in this process (fast, deterministic)."""

    def __init__(self) -> None:
        self.calls = 0

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> cf.Future:
        self.calls += 1
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller via the future
            fut.set_exception(exc)
        return fut


class InterruptingExecutor(InlineExecutor):
    """Runs the first ``n_ok`` chunks, is "interrupted" at the next, never runs the rest."""

    def __init__(self, n_ok: int) -> None:
        super().__init__()
        self.n_ok = n_ok

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> cf.Future:
        if self.calls < self.n_ok:
            return super().submit(fn, *args, **kwargs)
        self.calls += 1
        fut: cf.Future = cf.Future()
        if self.calls == self.n_ok + 1:
            fut.set_exception(KeyboardInterrupt())
        return fut  # later chunks stay pending, like queued work at Ctrl-C


def grid_spec(**run: Any) -> dict[str, Any]:
    """12 runs in 3 chunks of 4."""
    return {"sweep": {"scenario": "planar2-shoulders-heavy-left"},
            "grid": {"lam": [0.0, 0.5], "left_mass_scale": [1.0, 5.0],
                     "coupling": ["none", "velocity", "output"]},
            "run": {"t_final": T_SHORT, "chunk_size": 4, **run}}


def assert_same_rows(a: list[dict], b: list[dict]) -> None:
    assert [r["run_id"] for r in a] == [r["run_id"] for r in b]
    for ra, rb in zip(a, b, strict=True):
        assert set(ra) == set(rb)
        for key in ra:
            if key in NOT_COMPARED:
                continue
            if isinstance(ra[key], float):
                np.testing.assert_allclose(ra[key], rb[key], rtol=RTOL, atol=0, err_msg=key)
            else:
                assert ra[key] == rb[key], key
