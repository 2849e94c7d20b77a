"""The controller's side of the bridge: a scenario's sampled controller fed by joint states.

:class:`ControllerCore` turns each state received (stamp, names, positions, velocities) into
the effort to publish, with the scenario's :class:`~coopreach.sampled.SampledController`
(the same object ``coopreach run`` calls, so its encoders' filter, clipping and delay act
as there). A state is computed on once: a state whose stamp is not newer than the last one
computed on (late, or sent again) gets the last command again, **held**, without stepping
the controller (its velocity filter would take a repeated reading for a standstill).
:mod:`coopreach.ros.node` runs it as a ROS 2 node, with the watchdog that commands zero
effort when the states stop.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .._checks import Vector
from ..exceptions import OptionError
from ..sampled.controller import SampledController
from .names import check_one_position_per_joint, order_of, sample_index, urdf_joint_names


class ControllerCore:
    """The command for each state received.

    Parameters
    ----------
    controller : SampledController
        The scenario's digital controller (reset here).
    names : sequence of str, optional
        The joint names states carry (default: :func:`~.names.urdf_joint_names`).

    Attributes
    ----------
    computed, held : int
        States computed on, and late or repeated states answered with the last command.
    """

    def __init__(self, controller: SampledController, names: Sequence[str] | None = None
                 ) -> None:
        if controller.visual is not None:
            raise OptionError("a camera's frames need the true end points, which "
                              "/joint_states does not carry; use camera=none for the ROS "
                              "controller")
        check_one_position_per_joint(controller.system)
        self.controller = controller
        self.names = list(names) if names is not None else urdf_joint_names(controller.system)
        self.nv = controller.system.nv
        controller.reset()
        self._order: tuple[tuple[str, ...], list[int]] | None = None
        self.last: tuple[int, Vector] | None = None
        self.computed = 0
        self.held = 0

    def _indices(self, names: Sequence[str]) -> list[int]:
        key = tuple(names)
        if self._order is None or self._order[0] != key:
            order = order_of(key, self.names)
            if order is None:
                missing = [n for n in self.names if n not in key]
                raise OptionError(f"the joint state lacks joints {missing}; received names "
                                  f"{list(key)}; run the plant of the same scenario")
            self._order = (key, order)
        return self._order[1]

    def on_state(self, stamp: int, names: Sequence[str], position: Any, velocity: Any
                 ) -> tuple[int, Vector]:
        """``(stamp, effort)`` to publish for a state stamped ``stamp`` [ns].

        Parameters
        ----------
        stamp : int
            The state's stamp [ns], a whole number of periods.
        names : sequence of str
            Its joint names (any order).
        position, velocity : array_like
            Per name [rad, rad/s]; ``velocity`` may be empty when the controller estimates
            it (``velocity_filter_hz``).

        Raises
        ------
        OptionError
            Missing joints, a stamp off the controller's period, wrong lengths.
        """
        if self.last is not None and stamp <= self.last[0]:
            self.held += 1
            return self.last[0], self.last[1].copy()
        order = self._indices(names)
        pos = np.asarray(position, dtype=float)
        vel = np.asarray(velocity, dtype=float)
        if pos.shape != (len(names),) or vel.shape not in ((0,), (len(names),)):
            raise OptionError(f"a joint state with {len(names)} names carries "
                              f"{pos.size} positions and {vel.size} velocities; expected one "
                              "of each per name (or no velocities)")
        k = sample_index(stamp, self.controller.period)
        v = vel[order] if vel.size else None
        tau = self.controller.step(k * self.controller.period, pos[order], v)
        self.computed += 1
        self.last = (stamp, tau)
        return stamp, tau.copy()
