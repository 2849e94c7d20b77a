r"""A robot's rigid-body dynamics as CasADi SX expressions, written over the model's numbers.

:func:`dynamics_functions` takes a :class:`pinocchio.Model` (joints revolute or prismatic,
about a coordinate axis or any unit axis) and returns the functions the compiled engine
evaluates (:mod:`coopreach.codegen.generated`):

``kinematics(q, cs) -> (x, J)``
    ``x`` (3 per frame): each end frame's point in the world (``data.oMf[f].translation``);
    ``J`` (3 × nv per frame): its translational Jacobian, ``LOCAL_WORLD_ALIGNED``
    (``getFrameJacobian``'s top rows). Every function takes ``cs = [cos q; sin q]``
    instead of computing them (the engine computes them once per state).
``gravity(q, cs) -> g``
    The generalized gravity (``pinocchio.computeGeneralizedGravity``), nv.
``aba(q, v, tau, cs) -> a``
    Featherstone's articulated-body algorithm (``pinocchio.aba``, armature included), nv.
``energies(q, v, cs) -> (K, P)``
    Each arm's kinetic energy and gravity potential (the engine's diagnostics at the samples).

The arithmetic is written once over Python lists whose entries are floats (the model's
numbers) or SX scalars, so every product with a structural zero or one of the model (a
joint axis, an identity rotation) disappears before CasADi sees it, and symmetric 3 × 3 and
6 × 6 blocks are computed once per pair of entries. Conventions are Pinocchio's: a placement
``aMb = (R, p)`` maps b's coordinates to a's, motions are ``[v; ω]`` and forces ``[f; n]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from ..exceptions import ModelError
from .joints import PRISMATIC, REVOLUTE, SUPPORTED, UNALIGNED

Scalar = Any  # float or casadi.SX (1 × 1)
Vec3 = list  # three Scalars
Mat3 = list  # three rows of three Scalars



# ---- 3-vectors and 3 × 3 matrices of Scalars ---------------------------------------------

def _clean(x: Any) -> Scalar:
    """A float for a numeric entry, exact zeros and ones kept exact."""
    if isinstance(x, (int, float, np.floating, np.integer)):
        return float(x)
    return x


SNAP = 4 * float(np.finfo(float).eps)
"""Round-off in a placement that is snapped to the exact number (:func:`_snapped`)."""


def _snapped(x: Any, ones: bool) -> float:
    """A placement's entry with its round-off removed.

    Within :data:`SNAP` of 0 (or, for a rotation's entry, of ±1) it is exactly that. URDF
    angles such as π/2 leave entries like 6e-17 in the rotations; kept, each is a product
    that an exact zero drops (the Panda pair's ABA: 5098 operations kept, 3753 snapped; its
    compiled C 1.4 µs against 0.8 µs of CPU per call, measured here). Snapping changes the
    model by at most 1e-15 relative.
    """
    x = float(x)
    if abs(x) <= SNAP:
        return 0.0
    if ones and abs(abs(x) - 1.0) <= SNAP:
        return 1.0 if x > 0 else -1.0
    return x


def _add(a: Scalar, b: Scalar) -> Scalar:
    if isinstance(a, float) and a == 0.0:
        return b
    if isinstance(b, float) and b == 0.0:
        return a
    return a + b


def _mul(a: Scalar, b: Scalar) -> Scalar:
    if isinstance(a, float):
        if a == 0.0:
            return 0.0
        if a == 1.0:
            return b
        if a == -1.0:
            return -b if not isinstance(b, float) else -b
    if isinstance(b, float):
        if b == 0.0:
            return 0.0
        if b == 1.0:
            return a
        if b == -1.0:
            return -a
    return a * b


def _sub(a: Scalar, b: Scalar) -> Scalar:
    if isinstance(b, float) and b == 0.0:
        return a
    if isinstance(a, float) and a == 0.0:
        return -b
    return a - b


def _dot(a: Sequence[Scalar], b: Sequence[Scalar]) -> Scalar:
    out: Scalar = 0.0
    for x, y in zip(a, b, strict=True):
        out = _add(out, _mul(x, y))
    return out


def _vadd(a: Vec3, b: Vec3) -> Vec3:
    return [_add(x, y) for x, y in zip(a, b, strict=True)]


def _vsub(a: Vec3, b: Vec3) -> Vec3:
    return [_sub(x, y) for x, y in zip(a, b, strict=True)]


def _vscale(a: Vec3, s: Scalar) -> Vec3:
    return [_mul(x, s) for x in a]


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return [_sub(_mul(a[1], b[2]), _mul(a[2], b[1])),
            _sub(_mul(a[2], b[0]), _mul(a[0], b[2])),
            _sub(_mul(a[0], b[1]), _mul(a[1], b[0]))]


def _mv(R: Mat3, x: Vec3) -> Vec3:
    return [_dot(R[i], x) for i in range(3)]


def _mtv(R: Mat3, x: Vec3) -> Vec3:
    return [_dot([R[0][i], R[1][i], R[2][i]], x) for i in range(3)]


def _mm(A: Mat3, B: Mat3) -> Mat3:
    return [[_dot(A[i], [B[0][j], B[1][j], B[2][j]]) for j in range(3)] for i in range(3)]


def _col(A: Mat3, j: int) -> Vec3:
    return [A[0][j], A[1][j], A[2][j]]


def _skew(p: Vec3) -> Mat3:
    return [[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]]


def _neg(x: Scalar) -> Scalar:
    return -x


def _skew_m(p: Vec3) -> Mat3:
    return [[0.0, _neg(p[2]), p[1]], [p[2], 0.0, _neg(p[0])], [_neg(p[1]), p[0], 0.0]]


def _sym_sandwich(R: Mat3, A: Mat3) -> Mat3:
    """``R A Rᵀ`` for a symmetric ``A``, each pair of entries computed once."""
    T = _mm(R, A)
    out: Mat3 = [[0.0] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(i, 3):
            out[i][j] = out[j][i] = _dot(T[i], R[j])
    return out


def _sandwich(R: Mat3, A: Mat3) -> Mat3:
    """``R A Rᵀ``."""
    T = _mm(R, A)
    return [[_dot(T[i], R[j]) for j in range(3)] for i in range(3)]


def _transpose(A: Mat3) -> Mat3:
    return [[A[j][i] for j in range(3)] for i in range(3)]


# ---- placements, motions and forces -------------------------------------------------------

def _compose(R1: Mat3, p1: Vec3, R2: Mat3, p2: Vec3) -> tuple[Mat3, Vec3]:
    """``(R1, p1) * (R2, p2)``."""
    return _mm(R1, R2), _vadd(_mv(R1, p2), p1)


def _act_inv_motion(R: Mat3, p: Vec3, v: Vec3, w: Vec3) -> tuple[Vec3, Vec3]:
    """A motion ``[v; ω]`` of the parent's frame in the child's (``SE3.actInv``)."""
    return _mtv(R, _vsub(v, _cross(p, w))), _mtv(R, w)


def _act_force(R: Mat3, p: Vec3, f: Vec3, n: Vec3) -> tuple[Vec3, Vec3]:
    """A force ``[f; n]`` of the child's frame in the parent's (``SE3.act``)."""
    f2 = _mv(R, f)
    return f2, _vadd(_mv(R, n), _cross(p, f2))


def _motion_cross(v1: Vec3, w1: Vec3, v2: Vec3, w2: Vec3) -> tuple[Vec3, Vec3]:
    """``[v1; ω1] × [v2; ω2]``."""
    return _vadd(_cross(w1, v2), _cross(v1, w2)), _cross(w1, w2)


def _force_cross(v: Vec3, w: Vec3, f: Vec3, n: Vec3) -> tuple[Vec3, Vec3]:
    """``[v; ω] ×* [f; n]``."""
    return _cross(w, f), _vadd(_cross(w, n), _cross(v, f))


def _inertia_apply(I6: list, m: Sequence[Scalar]) -> list:
    """``I m`` for a 6 × 6 inertia (rows of Scalars) and a motion (6)."""
    return [_dot(row, m) for row in I6]


def _inertia_to_parent(R: Mat3, p: Vec3, I6: list) -> list:
    """A symmetric 6 × 6 inertia of the child's frame in the parent's: ``Xd I X⁻¹``.

    With the blocks ``I = [[A, B], [Bᵀ, C]]`` rotated (``A' = R A Rᵀ``, …) and ``P = [p]×``:
    ``[[A', B' − A' P], [·, C' + P B' − B'ᵀ P − P A' P]]``.
    """
    A = [[I6[i][j] for j in range(3)] for i in range(3)]
    B = [[I6[i][j + 3] for j in range(3)] for i in range(3)]
    C = [[I6[i + 3][j + 3] for j in range(3)] for i in range(3)]
    A2 = _sym_sandwich(R, A)
    B2 = _sandwich(R, B)
    C2 = _sym_sandwich(R, C)
    P = _skew_m(p)
    AP = _mm(A2, P)
    B3 = [[_sub(B2[i][j], AP[i][j]) for j in range(3)] for i in range(3)]
    PB = _mm(P, B2)      # P B'
    PAP = _mm(P, AP)     # P A' P
    C3: Mat3 = [[0.0] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(i, 3):
            # C' + P B' + (P B')ᵀ − P A' P  (−B'ᵀ P = (P B')ᵀ as Pᵀ = −P)
            c = _add(C2[i][j], _add(PB[i][j], PB[j][i]))
            C3[i][j] = C3[j][i] = _sub(c, PAP[i][j])
    out = [[0.0] * 6 for _ in range(6)]
    for i in range(3):
        for j in range(3):
            out[i][j] = A2[i][j]
            out[i][j + 3] = B3[i][j]
            out[j + 3][i] = B3[i][j]
            out[i + 3][j + 3] = C3[i][j]
    return out


def _sym6_add(A: list, B: list) -> list:
    out = [[0.0] * 6 for _ in range(6)]
    for i in range(6):
        for j in range(i, 6):
            out[i][j] = out[j][i] = _add(A[i][j], B[i][j])
    return out


# ---- the joints ---------------------------------------------------------------------------

class _Joint:
    """One 1-DoF joint: its kind, unit axis, placement in the parent and body inertia."""

    def __init__(self, model: Any, j: int) -> None:
        jm = model.joints[j]
        name = jm.shortname()
        if name in REVOLUTE:
            self.kind, axis = "revolute", REVOLUTE[name]
        elif name in PRISMATIC:
            self.kind, axis = "prismatic", PRISMATIC[name]
        elif name in UNALIGNED:
            self.kind, axis = UNALIGNED[name], tuple(float(a) for a in jm.extract().axis)
        else:
            raise ModelError(
                f"joint {model.names[j]!r} is a {name}; the generated dynamics handle the "
                f"joints {list(SUPPORTED)}. Use dynamics='pinocchio' for this model.")
        self.axis = [float(a) for a in axis]
        self.parent = int(model.parents[j])
        self.iq, self.iv = int(jm.idx_q), int(jm.idx_v)
        M = model.jointPlacements[j]
        self.R0 = [[_snapped(x, True) for x in row] for row in np.asarray(M.rotation)]
        self.p0 = [_snapped(x, False) for x in np.asarray(M.translation)]
        I6 = np.asarray(model.inertias[j].matrix())
        self.I6 = [[_clean(x) for x in row] for row in I6]
        self.armature = float(model.armature[self.iv])

    def placement(self, q: Any, cs: Any = None) -> tuple[Mat3, Vec3]:
        """``liMi(q)``: the joint's placement in its parent at its coordinate ``q``.

        ``cs``: the cosines and sines of ``q`` (two lists), or ``None``: computed here.
        """
        qi = q[self.iq]
        if self.kind == "prismatic":
            return self.R0, _vadd(self.p0, _mv(self.R0, _vscale(self.axis, qi)))
        c, s = (ca.cos(qi), ca.sin(qi)) if cs is None else (cs[0][self.iq], cs[1][self.iq])
        u = self.axis
        if u in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]):
            a = u.index(1.0)
            b, d = (a + 1) % 3, (a + 2) % 3
            Rq: Mat3 = [[0.0] * 3 for _ in range(3)]
            Rq[a][a] = 1.0
            Rq[b][b], Rq[b][d], Rq[d][b], Rq[d][d] = c, -s, s, c
        else:  # Rodrigues: I + s K + (1 − c) K²
            K = _skew(u)
            K2 = [[sum(K[i][k] * K[k][j] for k in range(3)) for j in range(3)]
                  for i in range(3)]
            Rq = [[_add(_add(1.0 if i == j else 0.0, _mul(s, K[i][j])),
                        _mul(1 - c, K2[i][j])) for j in range(3)] for i in range(3)]
        return _mm(self.R0, Rq), self.p0

    def S(self) -> tuple[Vec3, Vec3]:
        """The motion subspace ``[v; ω]`` in the joint's frame."""
        if self.kind == "prismatic":
            return list(self.axis), [0.0, 0.0, 0.0]
        return [0.0, 0.0, 0.0], list(self.axis)


def _joints(model: Any) -> list[_Joint]:
    joints = [_Joint(model, j) for j in range(1, model.njoints)]
    if model.nq != model.nv:
        raise ModelError(f"the model has nq = {model.nq} and nv = {model.nv}; the generated "
                         "dynamics handle 1-DoF joints with nq = nv (revolute, prismatic). "
                         "Use dynamics='pinocchio' for this model.")
    return joints


# ---- the algorithms -----------------------------------------------------------------------

def _world_placements(joints: list[_Joint], q: Any, cs: Any = None
                      ) -> list[tuple[Mat3, Vec3]]:
    eye: Mat3 = [[1.0 if i == j else 0.0 for j in range(3)] for i in range(3)]
    oM: list[tuple[Mat3, Vec3]] = [(eye, [0.0, 0.0, 0.0])]
    for jt in joints:
        R, p = jt.placement(q, cs)
        oM.append(_compose(*oM[jt.parent], R, p))
    return oM


def kinematics(model: Any, q: Any, frames: Sequence[int], cs: Any = None
               ) -> tuple[list, list]:
    """``(x, J)`` at the SX vector ``q``: see the module's docstring.

    ``x``: each frame's translation in the world (3 per frame); ``J``: each frame's
    translational Jacobian, ``LOCAL_WORLD_ALIGNED`` (3 rows of nv per frame).
    """
    joints = _joints(model)
    oM = _world_placements(joints, q, cs)
    x: list = []
    J: list = []
    for f in frames:
        frame = model.frames[int(f)]
        parent = int(frame.parentJoint)
        R, p = oM[parent]
        pf = _vadd(_mv(R, [_snapped(t, False)
                           for t in np.asarray(frame.placement.translation)]), p)
        x += pf
        Jf: list = [[0.0] * model.nv for _ in range(3)]
        j = parent
        while j > 0:
            jt = joints[j - 1]
            Rj, pj = oM[j]
            lin, ang = jt.S()
            col = (_mv(Rj, lin) if jt.kind == "prismatic"
                   else _cross(_mv(Rj, ang), _vsub(pf, pj)))
            for r in range(3):
                Jf[r][jt.iv] = col[r]
            j = jt.parent
        J.append(Jf)
    return x, J


def gravity(model: Any, q: Any, cs: Any = None) -> list:
    """``g(q) = ∂V/∂q`` (``computeGeneralizedGravity``) at the SX vector ``q``."""
    joints = _joints(model)
    oM = _world_placements(joints, q, cs)
    gvec = [_clean(x) for x in np.asarray(model.gravity.linear)]
    # each joint's subtree: its mass and the world moment of its weight about the origin
    mass = [0.0] * (len(joints) + 1)
    moment: list = [[0.0, 0.0, 0.0] for _ in range(len(joints) + 1)]
    for idx in range(len(joints), 0, -1):
        jt = joints[idx - 1]
        m = float(model.inertias[idx].mass)
        if m != 0.0:
            R, p = oM[idx]
            c = _vadd(_mv(R, [_clean(x) for x in np.asarray(model.inertias[idx].lever)]), p)
            mass[idx] += m
            moment[idx] = _vadd(moment[idx], _cross(c, _vscale(gvec, m)))
        if jt.parent > 0:
            mass[jt.parent] += mass[idx]
            moment[jt.parent] = _vadd(moment[jt.parent], moment[idx])
    g: list = [0.0] * model.nv
    for idx, jt in enumerate(joints, start=1):
        R, p = oM[idx]
        lin, ang = jt.S()
        weight = _vscale(gvec, mass[idx])
        if jt.kind == "prismatic":
            g[jt.iv] = _neg(_dot(_mv(R, lin), weight))
        else:  # −ω · Σ (c_b − p_j) × m_b g
            w = _mv(R, ang)
            g[jt.iv] = _neg(_dot(w, _vsub(moment[idx], _cross(p, weight))))
    return g


def aba(model: Any, q: Any, v: Any, tau: Any, cs: Any = None) -> list:
    """``q̈ = ABA(q, v, τ)`` (Featherstone, local frames; armature included)."""
    joints = _joints(model)
    n = len(joints)
    lM = [jt.placement(q, cs) for jt in joints]
    zero = [0.0, 0.0, 0.0]
    vel: list = [(zero, zero)] + [None] * n
    c: list = [None] * (n + 1)
    IA: list = [None] * (n + 1)
    pA: list = [None] * (n + 1)
    for i, jt in enumerate(joints, start=1):
        R, p = lM[i - 1]
        vp, wp = _act_inv_motion(R, p, *vel[jt.parent])
        sl, sa = jt.S()
        qd = v[jt.iv]
        vj, wj = _vscale(sl, qd), _vscale(sa, qd)
        vel[i] = (_vadd(vp, vj), _vadd(wp, wj))
        c[i] = _motion_cross(*vel[i], vj, wj)
        IA[i] = [list(row) for row in jt.I6]
        Iv = _inertia_apply(IA[i], [*vel[i][0], *vel[i][1]])
        pA[i] = _force_cross(*vel[i], Iv[:3], Iv[3:])
    U: list = [None] * (n + 1)
    Dinv: list = [None] * (n + 1)
    u: list = [None] * (n + 1)
    for i in range(n, 0, -1):
        jt = joints[i - 1]
        S6 = [*jt.S()[0], *jt.S()[1]]
        U[i] = _inertia_apply(IA[i], S6)
        D = _add(_dot(S6, U[i]), jt.armature)
        Dinv[i] = 1.0 / D
        u[i] = _sub(tau[jt.iv], _dot(S6, [*pA[i][0], *pA[i][1]]))
        if jt.parent == 0:
            continue
        Ia = [[0.0] * 6 for _ in range(6)]
        for r in range(6):
            for s in range(r, 6):
                Ia[r][s] = Ia[s][r] = _sub(IA[i][r][s], _mul(_mul(U[i][r], U[i][s]),
                                                             Dinv[i]))
        ci = [*c[i][0], *c[i][1]]
        Iac = _inertia_apply(Ia, ci)
        ud = _mul(u[i], Dinv[i])
        pa = [_add(_add(x, y), _mul(Ui, ud)) for x, y, Ui in
              zip([*pA[i][0], *pA[i][1]], Iac, U[i], strict=True)]
        R, p = lM[i - 1]
        IA[jt.parent] = _sym6_add(IA[jt.parent], _inertia_to_parent(R, p, Ia))
        f, nn = _act_force(R, p, pa[:3], pa[3:])
        pA[jt.parent] = (_vadd(pA[jt.parent][0], f), _vadd(pA[jt.parent][1], nn))
    acc: list = [None] * (n + 1)
    acc[0] = ([-_clean(x) for x in np.asarray(model.gravity.linear)], zero)
    qdd: list = [0.0] * model.nv
    for i, jt in enumerate(joints, start=1):
        R, p = lM[i - 1]
        ap, wp = _act_inv_motion(R, p, *acc[jt.parent])
        ap, wp = _vadd(ap, c[i][0]), _vadd(wp, c[i][1])
        qddi = _mul(_sub(u[i], _dot(U[i], [*ap, *wp])), Dinv[i])
        qdd[jt.iv] = qddi
        sl, sa = jt.S()
        acc[i] = (_vadd(ap, _vscale(sl, qddi)), _vadd(wp, _vscale(sa, qddi)))
    return qdd


def energies(model: Any, q: Any, v: Any, arms: Sequence[tuple[int, int]], cs: Any = None
             ) -> tuple[list, list]:
    """Each arm's kinetic energy ``½ v_iᵀ M_ii v_i`` and gravity potential ``−Σ m g·c``.

    ``arms``: each arm's ``(start, size)`` of velocity indices. The kinetic energy of arm i
    is that of every body under the velocities of arm i's joints alone (the others zero),
    armature included: ``½ v_iᵀ M_ii v_i``, the block of ``M`` (as the engine's diagnostics
    take it from CRBA). The potential sums the bodies of the joints of arm i.
    """
    joints = _joints(model)
    oM = _world_placements(joints, q, cs)
    gvec = [_clean(x) for x in np.asarray(model.gravity.linear)]
    zero = [0.0, 0.0, 0.0]
    K: list = []
    P: list = []
    for start, size in arms:
        mine = range(start, start + size)
        vel: list = [(zero, zero)] + [None] * len(joints)
        k: Scalar = 0.0
        pot: Scalar = 0.0
        for i, jt in enumerate(joints, start=1):
            R, p = jt.placement(q, cs)
            vp, wp = _act_inv_motion(R, p, *vel[jt.parent])
            qd = v[jt.iv] if jt.iv in mine else 0.0
            sl, sa = jt.S()
            vel[i] = (_vadd(vp, _vscale(sl, qd)), _vadd(wp, _vscale(sa, qd)))
            m6 = [*vel[i][0], *vel[i][1]]
            k = _add(k, _mul(0.5, _dot(m6, _inertia_apply(jt.I6, m6))))
            k = _add(k, _mul(0.5 * jt.armature, _mul(qd, qd)))
            if jt.iv in mine:
                mass = float(model.inertias[i].mass)
                Ro, po = oM[i]
                c = _vadd(_mv(Ro, [_clean(x) for x in np.asarray(model.inertias[i].lever)]),
                          po)
                pot = _sub(pot, _mul(mass, _dot(gvec, c)))
        K.append(k)
        P.append(pot)
    return K, P


def _sx(entries: Sequence[Scalar]) -> ca.SX:
    out = ca.SX.zeros(len(entries), 1)
    for i, e in enumerate(entries):
        out[i] = e
    return out


def dynamics_functions(model: Any, frames: Sequence[int],
                       arms: Sequence[tuple[int, int]] | None = None
                       ) -> dict[str, ca.Function]:
    """The model's ``kinematics``, ``gravity``, ``aba`` and ``energies`` as SX functions.

    Parameters
    ----------
    model : pinocchio.Model
        Joints revolute or prismatic (:data:`SUPPORTED`), ``nq = nv``.
    frames : sequence of int
        The frames (ids in ``model.frames``) whose points and Jacobians ``kinematics``
        returns (the end frames).
    arms : sequence of (int, int), optional
        Each arm's ``(start, size)`` of velocity indices (default: one arm of all of them),
        for ``energies``.

    Returns
    -------
    dict of str to casadi.Function
        ``kinematics(q, cs) -> (x (3 per frame), J (3 × nv per frame, column-major, side by
        side))``, ``gravity(q, cs) -> g``, ``aba(q, v, tau, cs) -> a``,
        ``energies(q, v, cs) -> (K, P)``; ``cs = [cos q; sin q]`` (2 nv), which the caller
        computes once per state (the engine with ``sincos``).

    Raises
    ------
    ModelError
        If a joint is of another type.
    """
    nv = model.nv
    q, v, tau = ca.SX.sym("q", nv), ca.SX.sym("v", nv), ca.SX.sym("tau", nv)
    cs = ca.SX.sym("cs", 2 * nv)
    qs = [q[i] for i in range(nv)]
    vs = [v[i] for i in range(nv)]
    ts = [tau[i] for i in range(nv)]
    trig = ([cs[i] for i in range(nv)], [cs[nv + i] for i in range(nv)])
    x, J = kinematics(model, qs, [int(f) for f in frames], trig)
    Jm = ca.SX.zeros(3, nv * len(J))
    for k, Jf in enumerate(J):
        for r in range(3):
            for col in range(nv):
                Jm[r, k * nv + col] = Jf[r][col]
    arm_list = [(0, nv)] if arms is None else [(int(a), int(b)) for a, b in arms]
    K, P = energies(model, qs, vs, arm_list, trig)
    opts = {"cse": True}
    return {
        "kinematics": ca.Function("kinematics", [q, cs], [_sx(x), Jm], ["q", "cs"],
                                  ["x", "J"], opts),
        "gravity": ca.Function("gravity", [q, cs], [_sx(gravity(model, qs, trig))],
                               ["q", "cs"], ["g"], opts),
        "aba": ca.Function("aba", [q, v, tau, cs], [_sx(aba(model, qs, vs, ts, trig))],
                           ["q", "v", "tau", "cs"], ["a"], opts),
        "energies": ca.Function("energies", [q, v, cs], [_sx(K), _sx(P)],
                                ["q", "v", "cs"], ["K", "P"], opts),
    }
