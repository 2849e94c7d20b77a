"""Measures of a finished trajectory: storage functions, joint limits, natural motion.

Modules: :mod:`~.storage` (storage functions beyond the V stored with a run),
:mod:`~.limits` (joint-limit violations and peak torques against the URDF),
:mod:`~.natural_motion` (SPEC §6.5's humanlike measures of each end point).
"""

from .limits import limit_report
from .natural_motion import natural_motion, natural_motion_metrics
from .storage import decay_rate, redundant_storage

__all__ = ["decay_rate", "limit_report", "natural_motion", "natural_motion_metrics",
           "redundant_storage"]
