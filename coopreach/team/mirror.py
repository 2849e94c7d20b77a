"""Mirror-like sign maps per edge, derived from the arms' geometry (SPEC §3.2, §9).

For an edge (i, j) the mirror plane is the perpendicular bisector of the two arms' bases (the
plane through their midpoint with normal b_i − b_j). When arm i is the mirror image of arm j
about that plane, :func:`coopreach.model.mirror.derive_mirror_map` finds the per-joint signs
S_ij with x_i(S_ij q) = reflect(x_j(q)) for every q, and
:func:`~coopreach.model.mirror.check_mirror_map` checks them on random configurations (end
points and, in space, hand orientations). Arms placed around a table, each facing its
centre, are mirror images of their neighbours about the bisector planes, which all pass
through the centre: a target there is on every mirror plane, like seed 000's on the x axis.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from .._checks import Vector
from ..model.mirror import check_mirror_map, derive_mirror_map
from ..system.dual_arm import MirrorPlane
from .graph import CouplingGraph
from .system import Team


def base_position(team: Team, i: int) -> Vector:
    """Arm i's root joint position at q = 0, world frame (3,) [m]."""
    arm = team.arms[i]
    pin.forwardKinematics(arm.model, arm.data, np.zeros(arm.nq))
    return arm.data.oMi[1].translation.copy()


def bisector_plane(team: Team, i: int, j: int) -> MirrorPlane:
    """The perpendicular bisector of arm i's and arm j's bases."""
    bi, bj = base_position(team, i), base_position(team, j)
    n = bi - bj
    return MirrorPlane(tuple(0.5 * (bi + bj)), tuple(n / np.linalg.norm(n)))  # type: ignore


def mirror_sign_map(team: Team, i: int, j: int) -> Vector:
    """S_ij (n,): arm i mirrors arm j about their bases' bisector plane (derived, checked).

    Raises
    ------
    MirrorMapError
        The two arms are not mirror images about that plane.
    """
    pair = SimpleNamespace(left=team.arms[i], right=team.arms[j], task_dim=team.task_dim,
                           mirror_plane=bisector_plane(team, i, j))
    return check_mirror_map(pair, derive_mirror_map(pair))


def with_mirror_maps(team: Team, graph: CouplingGraph) -> CouplingGraph:
    """``graph`` with every edge's S_ij derived by :func:`mirror_sign_map`."""
    return graph.with_sign_maps([mirror_sign_map(team, e.i, e.j) for e in graph.edges])
