"""Closed loops built once and reused across the runs of a sweep: :class:`LoopCache`.

A run of a sweep is set by its parameters (:meth:`SweepSpec.parameters
<coopreach.sweep.SweepSpec.parameters>`), the sweep's seed and its sample number, which
draws its perturbed start posture. Two runs of one sweep whose parameters are equal, except
``t_final`` and what reaches only the start posture, have equal closed loops: the loop is
built (with every check of its gains) for the first and handed to the others, and the
engine's spec with it (:func:`~coopreach.sim.compiled.compile_loop` keeps a loop's checked
``EngineSpec``, so each run's engine is built from it at once). The key is the parameters'
values, not any object's identity: a grid point's samples (runs ``point * samples + s``)
share their loop, and so do the runs of later chunks on the same worker.

What is not reused is rebuilt as a run alone would build it: its scenario (and its checks),
its start posture and everything of its run. A loop whose build raised is not kept, so each
run of such values gets its own error row.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Hashable, Mapping
from typing import Any

LOOP_CACHE_SIZE = 64
"""Loops a worker keeps (the most recently used): a few per chunk, a few kB each."""
START_ONLY = ("q0_perturbation",)
"""Parameters that change only a run's start posture (with its sample number)."""
NOT_IN_LOOP = ("t_final",)
"""Parameters that never reach the closed loop."""


def value_key(value: Any) -> Hashable | None:
    """A key equal for equal parameter values (floats by their bits); ``None``: no key.

    Parameter values are JSON's: numbers, strings, booleans and (nested) lists of them.
    """
    if isinstance(value, bool):
        return ("b", value)
    if isinstance(value, int):
        return ("i", value)
    if isinstance(value, float):
        return ("f", value.hex() if math.isfinite(value) else repr(value))
    if isinstance(value, str):
        return ("s", value)
    if value is None:
        return ("n",)
    if isinstance(value, (list, tuple)):
        items = tuple(value_key(v) for v in value)
        return None if any(i is None for i in items) else ("l", items)
    return None


def run_key(sweep: str, params: Mapping[str, Any], sample: int, reads_start: bool
            ) -> Hashable | None:
    """The key of a run's closed loop: equal keys, equal loops; ``None``: not kept.

    ``sweep`` names the sweep (its hash), ``params`` are the run's parameters, ``sample``
    its sample number; ``reads_start``: the loop reads the start posture
    (:attr:`Scenario.loop_reads_start <coopreach.scenarios.Scenario.loop_reads_start>`),
    which the start-only parameters and the sample then reach too.
    """
    parts = []
    for name, value in params.items():
        if name in NOT_IN_LOOP or (name in START_ONLY and not reads_start):
            continue
        key = value_key(value)
        if key is None:
            return None
        parts.append((name, key))
    return (sweep, tuple(parts), sample if reads_start else None)


class LoopCache:
    """The closed loops of a worker's runs, by :func:`run_key`; at most ``size`` kept.

    Parameters
    ----------
    size : int
        Loops kept, the least recently used dropped first.

    Attributes
    ----------
    built, reused : int
        Loops built, and runs that were handed a loop already built.
    """

    def __init__(self, size: int = LOOP_CACHE_SIZE) -> None:
        self.size = size
        self._kept: OrderedDict[Hashable, tuple[Any, Any]] = OrderedDict()
        self.built = 0
        self.reused = 0

    def loop(self, scenario: Any, label: str | None, key: Hashable | None
             ) -> tuple[Any, Any]:
        """``(scenario.closed_loop(label), scenario.checked_sign_map)``, or the kept pair.

        Raises what the build raises (nothing is kept then).
        """
        if key is not None:
            kept = self._kept.get((key, label))
            if kept is not None:
                self._kept.move_to_end((key, label))
                self.reused += 1
                return kept
        pair = (scenario.closed_loop(label), scenario.checked_sign_map)
        self.built += 1
        if key is not None:
            self._kept[(key, label)] = pair
            while len(self._kept) > self.size:
                self._kept.popitem(last=False)
        return pair

    def clear(self) -> None:
        """Forget every kept loop."""
        self._kept.clear()


LOOPS = LoopCache()
"""The worker's loops (one per process: a forked worker starts with the parent's, empty)."""

__all__ = ["LOOPS", "LOOP_CACHE_SIZE", "LoopCache", "run_key", "value_key"]
