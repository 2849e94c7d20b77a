"""Communication delays between the arms (SPEC §6.1): profiles, the past, the exact boundary.

Modules: :mod:`~.profiles` (delay profiles T(t) and the breakpoints they create),
:mod:`~.history` (the past of a run: a buffer of accepted steps with interpolation),
:mod:`~.boundary` (the characteristic equation of a linear pair across a delayed spring, and
its exact stability boundary). The delay study of the report is :mod:`coopreach.studies.delay`.
"""

from .profiles import (
    BREAKPOINT_DEPTH,
    JITTER_SINES,
    MAX_BREAKPOINTS,
    MIN_DELAY,
    PROFILES,
    UNSMOOTHED_DEPTH,
    DelayProfile,
    breakpoints,
    check_run,
)

__all__ = [
    "BREAKPOINT_DEPTH",
    "JITTER_SINES",
    "MAX_BREAKPOINTS",
    "MIN_DELAY",
    "PROFILES",
    "UNSMOOTHED_DEPTH",
    "DelayProfile",
    "breakpoints",
    "check_run",
]
