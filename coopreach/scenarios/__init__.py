"""Named scenarios, registered like dm_control's suite: the decks' and the real robots'.

``names()`` lists them and ``get(name)`` builds one (:mod:`.registry`); the scenario modules
:mod:`.decks` (seed 000 and seed 001) and :mod:`.robot_arms` (Talos, Baxter, a Panda pair)
are imported here, from above, and register themselves. :mod:`.settings` is the table of
the parameters a user sets (sweep files, ``coopreach run --set``) and their translation into
a scenario.

>>> from coopreach import scenarios
>>> sc = scenarios.get("planar2-shared-base")
>>> traj = sc.simulate(t_final=1.0)
"""

from . import decks, oracle, robot_arms, settings  # noqa: F401  (scenario modules register)
from .registry import (
    COUPLING_OF_LABEL,
    COUPLINGS,
    DELAYED_COUPLINGS,
    Scenario,
    check_coupling_label,
    get,
    names,
    register,
)

__all__ = [
    "COUPLINGS",
    "DELAYED_COUPLINGS",
    "COUPLING_OF_LABEL",
    "Scenario",
    "check_coupling_label",
    "get",
    "names",
    "register",
    "settings",
]
