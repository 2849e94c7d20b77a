"""Control terms: the pieces a controller is made of (see :mod:`coopreach.terms.base`).

Built-in terms, each in its own module and registered under its kind:

=============================  ==========================================  ================
kind                           torque                                      compiled
=============================  ==========================================  ================
``gravity_compensation``       g_i(q)                                      gravity block
``joint_damping``              −K_d v_i                                    linear block
``task_spring``                −J_iᵀ K_p (x_i − x_d)  (Arimoto)             task spring
``joint_spring``               −K_p (q_i − q_d)                            linear block
``joint_tracking``             M q̈_d + C q̇_d − K_d ė − K_p e                Python only
``coupling_spring``            (−K_L e, +S K_R e)                          linear block
``coupling_damper``            (−D_L ė, +S D_R ė)                          linear block
``output_coupling``            (−D_L (ė + Λe), +S D_R (ė + Λe))            linear block
``delayed_spring``             (−K_c (q_L − S q_R(t−T)), +S K_c (…))       linear + delayed
``delayed_damper``             (−D_c (v_L − μ S v_R(t−T)), −D_c (…))       linear + delayed
``wave_channel``               −b v_i + √(2b) S_i r_i  (wave variables)     wave block
``joint_viscous_friction``     −b ⊙ v_i  (plant: URDF damping)             linear block
``joint_coulomb_friction``     −f ⊙ tanh(v_i/ε)  (plant: URDF friction)    tanh block
``saturated_task_spring``      −J_iᵀ σ(x_i − x_d), ``|σ| ≤ F_max``         task spring
``joint_limit_barrier``        −∂P/∂q_i, P → ∞ at the joint limits         barrier block
``image_spring``               −J_iᵀ Ĵ_sᵀ K_s (s − s_d)  (camera)          image block
=============================  ==========================================  ================

Any coupling term crosses a delayed channel as :class:`ChannelDelayed`
(:mod:`~coopreach.terms.channel_delay`): the other arm's state arrives late.

A user's own term subclasses :class:`Term` in the user's own file (``examples/custom_coupling.py``),
or :class:`EnergyTerm` to give only its storage and Rayleigh function (:mod:`~.energy`).
"""

from .base import Condition, LoopState, Samples, Term, enforce
from .channel_delay import ChannelDelayed, across_channel
from .coupling_base import SignMapCoupling
from .coupling_damper import CouplingDamper
from .coupling_spring import CouplingSpring
from .damping import JointDamping
from .delayed_base import DelayedCoupling
from .delayed_damper import DelayedDamper
from .delayed_spring import DelayedSpring
from .energy import EnergyArgs, EnergyTerm
from .friction import (
    COULOMB_SMOOTHING,
    JointCoulombFriction,
    JointViscousFriction,
    friction_coefficients,
    plant_friction_terms,
)
from .gravity import GravityCompensation
from .image_spring import ImageSpaceSpring
from .joint_limit_barrier import JointLimitBarrier
from .joint_spring import JointSpring
from .output_coupling import OutputCoupling
from .primitives import (
    CompiledForm,
    DelayedJointBlock,
    EnergyBlock,
    GravityBlock,
    ImageSpringBlock,
    JointBarrierBlock,
    JointTanhBlock,
    LinearJointBlock,
    Primitive,
    TaskSpringBlock,
    WaveBlock,
    combine,
    coupling_pattern,
)
from .registry import register_term, term_class, term_kinds
from .saturated_spring import SaturatedTaskSpring
from .task_spring import TaskSpring
from .tracking import JointTracking
from .wave_channel import WaveChannel

__all__ = [
    "COULOMB_SMOOTHING",
    "ChannelDelayed",
    "CompiledForm",
    "Condition",
    "CouplingDamper",
    "CouplingSpring",
    "DelayedCoupling",
    "DelayedDamper",
    "DelayedJointBlock",
    "DelayedSpring",
    "EnergyBlock",
    "EnergyArgs",
    "EnergyTerm",
    "GravityBlock",
    "GravityCompensation",
    "ImageSpaceSpring",
    "ImageSpringBlock",
    "JointCoulombFriction",
    "JointBarrierBlock",
    "JointDamping",
    "JointLimitBarrier",
    "JointSpring",
    "JointTanhBlock",
    "JointTracking",
    "JointViscousFriction",
    "LinearJointBlock",
    "LoopState",
    "OutputCoupling",
    "Primitive",
    "Samples",
    "SaturatedTaskSpring",
    "SignMapCoupling",
    "TaskSpring",
    "TaskSpringBlock",
    "Term",
    "across_channel",
    "WaveBlock",
    "WaveChannel",
    "combine",
    "coupling_pattern",
    "enforce",
    "friction_coefficients",
    "plant_friction_terms",
    "register_term",
    "term_class",
    "term_kinds",
]
