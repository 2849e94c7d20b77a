r"""The compiled closed loop: the same physics as :class:`ClosedLoop`, in one C++ call.

:func:`compile_loop` turns a :class:`~coopreach.closed_loop.ClosedLoop` into a
``coopreach._fastloop.FastLoop``: Pinocchio's model rebuilt from the Python model (joint
placements, inertias, armature, gravity, end-point frames) and the controller written as

.. math:: \tau = c - A q - B v - \sum_i J_i^T K_{p,i} (x_i - x_d) \; (+\, g(q)),

where A, B and c collect the joint damping, the joint-space laws and the coupling (spring,
velocity and output couplings are all linear in q and v). Laws that need M and C at every
step (joint tracking) are not compiled; :func:`compile_loop` returns ``None`` for them and
the simulation falls back to Python. Tests check both paths agree to 1e-12.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._checks import Matrix
from .controllers import JointRegulation, TaskSpaceReaching

try:  # the optional extension (setup.py builds it)
    from . import _fastloop
except ImportError:  # pragma: no cover - exercised only without a compiler
    _fastloop = None  # type: ignore[assignment]

AXES = {"JointModelRX": "x", "JointModelRY": "y", "JointModelRZ": "z"}


def available() -> bool:
    """True when the compiled loop was built."""
    return _fastloop is not None


def linear_terms(loop: Any) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    """A, B, c and the dissipation matrix D of ``loop`` (τ_lin = c − A q − B v, rate vᵀDv)."""
    system, cpl = loop.system, loop.coupling
    nv = system.nv
    A, B, D = np.zeros((nv, nv)), np.zeros((nv, nv)), np.zeros((nv, nv))
    c = np.zeros(nv)
    (L, R) = system.v_slices
    for law, sl in zip(loop.laws, (L, R), strict=True):
        B[sl, sl] += law.Kd
        D[sl, sl] += law.Kd
        if isinstance(law, JointRegulation):
            A[sl, sl] += law.Kp
            c[sl] += law.Kp @ law.q_d
    if cpl.kind != "none":
        S = np.diag(cpl.S)
        KL, KR = cpl.K_left, cpl.K_right

        def pattern(M: Matrix, KLx: Matrix, KRx: Matrix) -> None:
            # τ̄_L = −KLx (z_L − S z_R), τ̄_R = +S KRx (z_L − S z_R), as "−M z".
            M[L, L] += KLx
            M[L, R] -= KLx @ S
            M[R, L] -= S @ KRx
            M[R, R] += S @ KRx @ S

        if cpl.kind == "spring":
            pattern(A, KL, KR)
        else:
            pattern(B, KL, KR)
            if cpl.kind == "output":
                pattern(A, KL @ cpl.Lambda, KR @ cpl.Lambda)
            pattern(D, cpl.K_c, cpl.K_c)
    return A, B, c, D


def compile_loop(loop: Any) -> Any:
    """The compiled twin of ``loop``, or ``None`` when it cannot be compiled.

    Compiled: task-space reaching and joint regulation laws with any coupling, on arms whose
    joints are revolute about x, y or z (every arm coopreach ships). Not compiled: joint
    tracking, other joint types, or a missing extension.
    """
    if _fastloop is None or not loop.system.euclidean:
        return None
    laws = loop.laws
    if not all(isinstance(law, TaskSpaceReaching | JointRegulation) for law in laws):
        return None
    reaching = [isinstance(law, TaskSpaceReaching) for law in laws]
    if any(reaching) and not all(reaching):
        return None
    k = loop.system.task_dim
    if all(reaching):
        if not np.array_equal(laws[0].x_d, laws[1].x_d):
            return None
        x_d, Kps = laws[0].x_d, [law.Kp for law in laws]
    else:
        x_d, Kps = np.zeros(k), [np.zeros((k, k))] * 2
    model = loop.system.model
    joints = []
    for j in range(1, model.njoints):
        axis = AXES.get(model.joints[j].shortname())
        if axis is None:
            return None
        inertia = model.inertias[j]
        joints.append(_fastloop.JointSpec(
            int(model.parents[j]), axis, model.jointPlacements[j].homogeneous,
            float(inertia.mass), np.array(inertia.lever), np.array(inertia.inertia),
            model.names[j]))
    frames = [model.frames[f] for f in loop.system.ee_frame_ids]
    A, B, c, D = linear_terms(loop)
    starts = [sl.start for sl in loop.system.v_slices]
    sizes = [sl.stop - sl.start for sl in loop.system.v_slices]
    return _fastloop.FastLoop(
        joints, np.array(model.gravity.linear), np.array(model.armature),
        [int(f.parentJoint) for f in frames], [f.placement.homogeneous for f in frames],
        starts, sizes, k, Kps[0], Kps[1], np.asarray(x_d, dtype=float), all(reaching),
        A, B, c, D, [int(loop._need_g and law.gravity_compensation) for law in laws])
