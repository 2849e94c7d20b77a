"""Simulation drivers: :func:`simulate` one closed loop, :func:`simulate_batch` many.

Every driver hands its run to the one pipeline, :mod:`~.pipeline` (budget → prepare → run
→ assemble → errors, in one place, for every plant and engine).

Modules: :mod:`~.common` (defaults, sample times, budgets, metadata, errors),
:mod:`~.integrators` (fixed steps on the manifold), :mod:`~.reference` (the Python drivers),
:mod:`~.compiled` (the compiled engine: the only module importing the extension),
:mod:`~.assemble` (samples to a Trajectory), :mod:`~.simulate`, :mod:`~.batch`,
:mod:`~.sampled` (a sampled controller on the free arms), :mod:`~.mujoco_plant` (MuJoCo as the
plant; imported on use).
"""

from .batch import run_batch, simulate_batch
from .carry import simulate_carry
from .common import (
    ADAPTIVE_METHODS,
    BLOWUP_LIMIT,
    DEFAULT_ATOL,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    MAX_EVALUATIONS,
    MAX_WALL_S,
    METHODS,
)
from .compiled import available, compile_loop, why_not_compiled
from .integrators import FIXED_STEP_METHODS, rk4_step, semi_implicit_euler_step
from .sampled import INNER_STEP, check_rate, simulate_sampled
from .simulate import simulate

__all__ = [
    "INNER_STEP",
    "ADAPTIVE_METHODS",
    "BLOWUP_LIMIT",
    "DEFAULT_ATOL",
    "DEFAULT_METHOD",
    "DEFAULT_RTOL",
    "FIXED_STEP_METHODS",
    "MAX_EVALUATIONS",
    "MAX_WALL_S",
    "METHODS",
    "available",
    "check_rate",
    "compile_loop",
    "rk4_step",
    "run_batch",
    "semi_implicit_euler_step",
    "simulate",
    "simulate_batch",
    "simulate_carry",
    "simulate_sampled",
    "why_not_compiled",
]
