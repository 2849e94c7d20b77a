"""Sampled-data control (SPEC §6.2): a digital controller at a fixed rate, and its oracle.

Modules: :mod:`~.controller` (:class:`SampledController`, the object a robot calls each
period, and :class:`Encoders`), :mod:`~.driver` (:func:`simulate_sampled`: the plant between
samples, with the energy audit), :mod:`~.boundary` (the exact damping threshold of a held
spring, without simulation).
"""

from .boundary import SampledBoundary, damping_threshold, sampled_map, spectral_radius
from .controller import Encoders, SampledController, check_effort_covers_gravity
from .driver import INNER_STEP, check_rate, simulate_sampled

__all__ = [
    "INNER_STEP",
    "Encoders",
    "SampledBoundary",
    "SampledController",
    "check_effort_covers_gravity",
    "check_rate",
    "damping_threshold",
    "sampled_map",
    "simulate_sampled",
    "spectral_radius",
]
