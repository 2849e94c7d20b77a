"""Carrying together: both hands hold one object, a closed kinematic chain (SPEC §6.4).

- :mod:`coopreach.carry.object`: the object (mass, inertia, shape, grasp points), checked;
- :mod:`coopreach.carry.chain`: arms + object in one Pinocchio model, closed by two
  constraints, and its constraint dynamics with Baumgarte correction;
- :mod:`coopreach.carry.control`: the cooperative task-space terms (absolute spring-damper,
  relative hold, squeeze, object gravity compensation, hand orientation) and the loop;
- :mod:`coopreach.carry.trajectory`: what a run records and measures, and the statics;
- :mod:`coopreach.carry.lie_rk4`: the fourth-order Lie-group RK4 step of the chain;
- :mod:`coopreach.carry.primitives`: the carrying terms' compiled forms;
- the driver is with the others in :mod:`coopreach.sim` (:func:`coopreach.sim.simulate_carry`,
  its compiled engine :mod:`coopreach.sim.carry_engine`); ``coopreach.carry.simulate_carry``
  still works, with a deprecation warning;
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
from .chain import BaumgarteGains, ChainRun, ClosedChain, constraint_api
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
from .trajectory import (
    CarryTrajectory,
    internal_wrench,
    static_hand_forces,
    statics_error,
)

__all__ = [
    "AbsoluteSpringDamper",
    "BaumgarteGains",
    "CarriedObject",
    "CarryGains",
    "CarryTrajectory",
    "ChainRun",
    "ClosedChain",
    "HandOrientation",
    "ObjectGravityCompensation",
    "RelativeSpringDamper",
    "Squeeze",
    "carry_loop",
    "constraint_api",
    "internal_wrench",
    "static_hand_forces",
    "statics_error",
]

_MOVED = {name: "coopreach.scenarios.carry" for name in ("CarryScenario", "get", "names",
                                                         "register")}
_MOVED["simulate_carry"] = "coopreach.sim.carry"


def __getattr__(name: str) -> object:
    """Moved names: the scenarios' (:mod:`coopreach.scenarios.carry`), the driver's (sim)."""
    return moved_attribute(__name__, name, _MOVED)
