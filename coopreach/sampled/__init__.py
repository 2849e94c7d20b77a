"""Sampled-data control (SPEC §6.2): a digital controller at a fixed rate, and its oracle.

Modules: :mod:`~.controller` (:class:`SampledController`, the object a robot calls each
period, and :class:`Encoders`), :mod:`~.boundary` (the exact damping threshold of a held
spring, without simulation). The driver, :func:`coopreach.sim.simulate_sampled` (the plant
between samples, with the energy audit), lives with the other drivers in :mod:`coopreach.sim`;
``coopreach.sampled.simulate_sampled`` still works, with a deprecation warning.
"""

from .._compat import moved_attribute
from .boundary import SampledBoundary, damping_threshold, sampled_map, spectral_radius
from .controller import Encoders, SampledController, check_effort_covers_gravity

__all__ = [
    "Encoders",
    "SampledBoundary",
    "SampledController",
    "check_effort_covers_gravity",
    "damping_threshold",
    "sampled_map",
    "spectral_radius",
]

_MOVED = {name: "coopreach.sim.sampled" for name in ("INNER_STEP", "check_rate",
                                                     "simulate_sampled")}


def __getattr__(name: str) -> object:
    """The driver's names, which moved to :mod:`coopreach.sim.sampled`."""
    return moved_attribute(__name__, name, _MOVED)
