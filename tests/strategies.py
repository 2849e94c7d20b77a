"""Hypothesis strategies for joint-space vectors.

Angles are drawn in [-pi, pi] rad (one full turn covers every configuration of a revolute
joint) and velocities in [-5, 5] rad/s (faster than any of the decks' reaching motions).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

ANGLE_BOUND = math.pi
"""Largest joint angle drawn [rad]."""
VELOCITY_BOUND = 5.0
"""Largest joint speed drawn [rad/s]."""


def _bounded_vectors(n: int, bound: float) -> st.SearchStrategy[np.ndarray]:
    return arrays(
        dtype=np.float64,
        shape=(n,),
        elements=st.floats(-bound, bound, allow_nan=False, allow_infinity=False, width=64),
    )


def joint_vectors(n: int) -> st.SearchStrategy[np.ndarray]:
    """Joint angles q, shape (n,), each in [-pi, pi] rad."""
    return _bounded_vectors(n, ANGLE_BOUND)


def joint_velocities(n: int) -> st.SearchStrategy[np.ndarray]:
    """Joint velocities v (or accelerations a), shape (n,), each in [-5, 5] rad/s."""
    return _bounded_vectors(n, VELOCITY_BOUND)


def joint_states(n: int) -> st.SearchStrategy[tuple[np.ndarray, np.ndarray]]:
    """A state (q, v): angles in [-pi, pi] rad and velocities in [-5, 5] rad/s."""
    return st.tuples(joint_vectors(n), joint_velocities(n))
