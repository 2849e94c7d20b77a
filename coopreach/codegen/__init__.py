"""Generated dynamics: a robot's kinematics, gravity and ABA as compiled C for the engine.

:mod:`.symbolic` writes the algorithms as CasADi SX expressions over a Pinocchio model's
numbers; :mod:`.generated` compiles them (cached on disk), chooses between them and native
Pinocchio (:func:`use_dynamics`, ``COOPREACH_DYNAMICS``) and hands them to the engine.
"""

from .generated import (
                        DYNAMICS,
                        GeneratedDynamics,
                        current_dynamics,
                        generated_dynamics,
                        use_dynamics,
                        why_not_generated,
)
from .symbolic import SUPPORTED, dynamics_functions

__all__ = ["DYNAMICS", "SUPPORTED", "GeneratedDynamics", "current_dynamics",
           "dynamics_functions", "generated_dynamics", "use_dynamics", "why_not_generated"]
