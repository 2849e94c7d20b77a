"""The mechanical system: one arm's view at (q, v) and the arms of one world.

Modules: :mod:`~.arm` (:class:`Arm`: end point, Jacobian, M, h, g of one arm, with its own
``pin.Data``), :mod:`~.dual_arm` (:class:`DualArm`: two arms in one world frame, the stacked
state and its split and join; arms addressed by index through :attr:`DualArm.arms`).
"""

from .arm import Arm, check_reachable, is_planar, load_arm, reach_bound
from .dual_arm import LEFT_PREFIX, RIGHT_PREFIX, DualArm, MirrorPlane

__all__ = ["LEFT_PREFIX", "RIGHT_PREFIX", "Arm", "DualArm", "MirrorPlane", "check_reachable",
           "is_planar", "load_arm", "reach_bound"]
