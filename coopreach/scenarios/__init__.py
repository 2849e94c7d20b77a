"""Named scenarios, registered like dm_control's suite: the decks' and the real robots'.

One registry holds every scenario, each with its tags (:data:`TAGS`): ``"free"`` for two
free arms (a :class:`Scenario`), ``"carry"`` for two hands holding one object (a
:class:`~coopreach.scenarios.carry.CarryScenario`). ``names()`` lists the free-arm ones,
``names("carry")`` the carrying ones, ``names(None)`` all (:mod:`.registry`); ``get(name)``
builds any, and takes the ``--set`` names too (:func:`.settings.get`). The scenario modules
:mod:`.decks` (seed 000 and seed 001), :mod:`.robot_arms` (Talos, Baxter, a Panda pair) and
:mod:`.carry` (the carrying scenarios) are imported here, from above, and register
themselves. :mod:`.settings` is the table of the parameters a user sets (sweep files,
``coopreach run --set``) and their translation into a scenario.

>>> from coopreach import scenarios
>>> sc = scenarios.get("planar2-shared-base")
>>> traj = sc.simulate(t_final=1.0)
"""

from . import carry, decks, oracle, robot_arms, settings, team  # noqa: F401  (modules register)
from .registry import (
    COUPLING_OF_LABEL,
    COUPLINGS,
    DELAYED_COUPLINGS,
    TAGS,
    Scenario,
    check_coupling_label,
    names,
    register,
    tags,
)
from .settings import get

__all__ = [
    "COUPLINGS",
    "DELAYED_COUPLINGS",
    "COUPLING_OF_LABEL",
    "Scenario",
    "TAGS",
    "check_coupling_label",
    "get",
    "names",
    "register",
    "settings",
    "tags",
]
