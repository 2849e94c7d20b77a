"""Generated dynamics: a robot's kinematics, gravity and ABA as compiled C for the engine.

:mod:`.symbolic` writes the algorithms as CasADi SX expressions over a Pinocchio model's
numbers; :mod:`.generated` compiles them (cached on disk), chooses between them and native
Pinocchio (:func:`use_dynamics`, ``COOPREACH_DYNAMICS``) and hands them to the engine.
CasADi is imported at the first generation, not with the package.
"""

from .generated import (
    DYNAMICS,
    GeneratedDynamics,
    current_dynamics,
    generated_dynamics,
    use_dynamics,
    why_not_generated,
)
from .joints import SUPPORTED

__all__ = ["DYNAMICS", "SUPPORTED", "GeneratedDynamics", "current_dynamics",
           "dynamics_functions", "generated_dynamics", "use_dynamics", "why_not_generated"]


def __getattr__(name: str) -> object:
    """``dynamics_functions`` (:mod:`.symbolic`), imported with CasADi at first use."""
    if name == "dynamics_functions":
        from .symbolic import dynamics_functions

        return dynamics_functions
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
