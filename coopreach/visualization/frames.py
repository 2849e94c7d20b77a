"""The scene as (path, 4×4) frames: a pure function of the stacked configuration.

:func:`frame_transforms` maps ``q`` to the world transform of every meshcat path, e.g.
``robot/left/link1_0``; it needs no meshcat and no browser.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import pinocchio as pin

from .._checks import Matrix, Vector
from ..system.dual_arm import LEFT_PREFIX, RIGHT_PREFIX, DualArm
from ._common import SIDES


@dataclass
class _Kinematics:
    data: pin.Data
    geometry_data: Any
    geometry_paths: list[str]
    dynamic: frozenset[str]


_CACHE: weakref.WeakKeyDictionary[DualArm, _Kinematics] = weakref.WeakKeyDictionary()


def _side_of_joint(system: DualArm, joint: int) -> str:
    if joint > 0:
        iq = system.model.idx_qs[joint]
        for side, sl in zip(SIDES, system.q_slices, strict=True):
            if sl.start <= iq < sl.stop:
                return side
    return "body"


def _kinematics(system: DualArm) -> _Kinematics:
    if system not in _CACHE:
        paths: list[str] = []
        dynamic = {f"{side}/ee" for side in SIDES}
        gdata = None
        if system.visual_model is not None:
            gdata = pin.GeometryData(system.visual_model)
            for g in system.visual_model.geometryObjects:
                # The folder is the arm the part belongs to: by the name prefix of
                # DualArm.from_arms, else by the joint that moves it ("body": none).
                moved_by = _side_of_joint(system, g.parentJoint)
                side, name = moved_by, g.name
                for prefix_side, prefix in zip(SIDES, (LEFT_PREFIX, RIGHT_PREFIX), strict=True):
                    if name.startswith(prefix):
                        side, name = prefix_side, name[len(prefix):]
                path = base = f"robot/{side}/{name.replace('/', '_')}"
                while path in paths:
                    path = f"{base}_{len(paths)}"
                paths.append(path)
                if moved_by != "body":
                    dynamic.add(path)
        _CACHE[system] = _Kinematics(system.model.createData(), gdata, paths, frozenset(dynamic))
    return _CACHE[system]


def _first_joint(system: DualArm, side: str) -> int:
    start = system.q_slices[SIDES.index(side)].start
    return next(j for j in range(1, system.model.njoints) if system.model.idx_qs[j] == start)


def frame_transforms(system: DualArm, q: Any) -> dict[str, Matrix]:
    """World transform of every meshcat path of the scene at the stacked configuration q.

    Parameters
    ----------
    system : DualArm
        The two arms; geometry paths exist only when ``system.visual_model`` is set.
    q : ndarray, shape (nq,)
        Stacked configuration in the combined model's order [rad].

    Returns
    -------
    dict of str to ndarray, shape (4, 4)
        Paths relative to meshcat's root ``/meshcat``: ``robot/<side>/<geometry>`` for each
        visual geometry object (its placement ``oMg`` from ``pin.updateGeometryPlacements``;
        side is ``left``, ``right`` or ``body`` for parts fixed to the world),
        ``<side>/base`` (the arm's first joint frame at zero angle) and ``<side>/ee`` (the
        end-point frame). Translations in metres, world frame.
    """
    q = system.check_q(q)
    kin = _kinematics(system)
    model, data = system.model, kin.data
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    out: dict[str, Matrix] = {}
    if system.visual_model is not None:
        pin.updateGeometryPlacements(model, data, system.visual_model, kin.geometry_data)
        for path, placement in zip(kin.geometry_paths, kin.geometry_data.oMg, strict=True):
            out[path] = placement.homogeneous.copy()
    for side, fid in zip(SIDES, system.ee_frame_ids, strict=True):
        j = _first_joint(system, side)
        base = data.oMi[model.parents[j]] * model.jointPlacements[j]
        out[f"{side}/base"] = base.homogeneous.copy()
        out[f"{side}/ee"] = data.oMf[fid].homogeneous.copy()
    return out


def reference_configuration(system: DualArm) -> Vector:
    """Return the stacked reference posture of both arms (SRDF or neutral) [rad]."""
    return system.join(system.left.robot.q_reference, system.right.robot.q_reference, "q")

