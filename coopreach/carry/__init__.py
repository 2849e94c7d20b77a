"""Carrying together: both hands hold one object, a closed kinematic chain (SPEC §6.4).

- :mod:`coopreach.carry.object`: the object (mass, inertia, shape, grasp points), checked;
- :mod:`coopreach.carry.chain`: arms + object in one Pinocchio model, closed by two
  constraints, and its constraint dynamics with Baumgarte correction;
- :mod:`coopreach.carry.control`: the cooperative task-space terms (absolute spring-damper,
  relative hold, squeeze, object gravity compensation, hand orientation) and the loop;
- :mod:`coopreach.carry.simulate`: the fixed-step run and what it measures;
- :mod:`coopreach.carry.primitives`, :mod:`coopreach.carry.compiled`: the terms' compiled
  forms and the run on the compiled engine (the default when every term compiles);
- the carrying scenarios are registered with the others, tagged ``"carry"``
  (:mod:`coopreach.scenarios.carry`; ``coopreach.carry.get`` and ``names`` still work, with a
  deprecation warning);
- :mod:`coopreach.carry.results`: the run folder (summary.json, trajectory.npz, plots).

>>> from coopreach import scenarios
>>> traj = scenarios.get("planar2-shoulders-carry").simulate(t_final=0.1)
>>> bool(traj.metrics()["constraint_drift_max_m"] < 1e-6)
True
"""

from .._compat import moved_attribute
from .chain import BaumgarteGains, ClosedChain, constraint_api
from .control import (
    AbsoluteSpringDamper,
    CarryGains,
    HandOrientation,
    ObjectGravityCompensation,
    RelativeSpringDamper,
    Squeeze,
    carry_loop,
)
from .object import CarriedObject
from .simulate import (
    CarryTrajectory,
    internal_wrench,
    simulate_carry,
    static_hand_forces,
    statics_error,
)

__all__ = [
    "AbsoluteSpringDamper",
    "BaumgarteGains",
    "CarriedObject",
    "CarryGains",
    "CarryTrajectory",
    "ClosedChain",
    "HandOrientation",
    "ObjectGravityCompensation",
    "RelativeSpringDamper",
    "Squeeze",
    "carry_loop",
    "constraint_api",
    "internal_wrench",
    "simulate_carry",
    "static_hand_forces",
    "statics_error",
]

_MOVED = {name: "coopreach.scenarios.carry" for name in ("CarryScenario", "get", "names",
                                                         "register")}


def __getattr__(name: str) -> object:
    """The carrying scenarios' names, which moved to :mod:`coopreach.scenarios.carry`."""
    return moved_attribute(__name__, name, _MOVED)
