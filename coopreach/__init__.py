"""coopreach: cooperative reaching control for dual (bimanual) manipulators on Pinocchio.

Each arm obeys M(q) a + C(q, v) v + g(q) = τ. Arimoto's reaching law
u = g − K_d v − Jᵀ K_p (x − x_d) brings each end point to a common target, and a coupling
τ̄ (spring, velocity or output, with a sign map S) makes the two arms move as one.
"""

from . import _compat
from .closed_loop import ClosedLoop, reaching_loop
from .controllers import JointRegulation, JointTracking, TaskSpaceReaching
from .couplings import Coupling, make_coupling, no_coupling
from .exceptions import (
    CoopreachError,
    DimensionError,
    FrameNotFoundError,
    GainError,
    MirrorMapError,
    ModelError,
    ScenarioError,
    SimulationDiverged,
    UnreachableTargetError,
)
from .model.mirror import check_mirror_map
from .sim import simulate, simulate_batch
from .system.arm import Arm, load_arm
from .system.dual_arm import DualArm, MirrorPlane
from .terms import Term, register_term
from .trajectory import Trajectory, load_trajectory

__version__ = "0.1.0"

_compat.install()

_compat.install()

__all__ = [
    "Arm",
    "ClosedLoop",
    "CoopreachError",
    "Coupling",
    "DimensionError",
    "DualArm",
    "FrameNotFoundError",
    "GainError",
    "JointRegulation",
    "JointTracking",
    "MirrorMapError",
    "MirrorPlane",
    "ModelError",
    "ScenarioError",
    "SimulationDiverged",
    "TaskSpaceReaching",
    "Term",
    "Trajectory",
    "UnreachableTargetError",
    "check_mirror_map",
    "load_arm",
    "load_trajectory",
    "make_coupling",
    "no_coupling",
    "reaching_loop",
    "register_term",
    "simulate",
    "simulate_batch",
]
