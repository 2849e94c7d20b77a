"""What the lane tests share: simulate_batch's results with the lanes on and off compared."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from coopreach.codegen import lanes
from coopreach.sim import simulate_batch


def assert_batch_same_with_lanes_off(loops: Sequence[Any], q0s: Sequence[Any],
                                     v0s: Sequence[Any], t_final: float,
                                     **kwargs: Any) -> None:
    """``simulate_batch(...)`` equals itself with the lanes off, run for run, bit for bit.

    Trajectories (q, dissipation, info), and errors (type, message, partial trajectory).
    """
    on = simulate_batch(loops, q0s, v0s, t_final, **kwargs)
    with lanes.use_lanes(False):
        off = simulate_batch(loops, q0s, v0s, t_final, **kwargs)
    for a, b in zip(on, off, strict=True):
        assert type(a) is type(b)
        if isinstance(a, Exception):
            assert str(a) == str(b)
            a, b = a.partial, b.partial
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.dissipation, b.dissipation)
        assert a.info == b.info
