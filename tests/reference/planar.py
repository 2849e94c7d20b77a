"""Closed-form reference models of planar serial arms (numpy only).

The arm moves in the horizontal x-y plane (gravity plays no part), its base is
at the origin and every joint is revolute about z.  ``q[k]`` is the angle of
link ``k`` relative to link ``k - 1`` (link 0 is the fixed base, whose axis is
+x), so at ``q = 0`` the whole arm lies along +x.  Link ``k`` has length
``L[k]``, mass ``m[k]`` and centroidal moment of inertia ``I[k]`` about z, and
its centre of mass (COM) sits at mid-link, ``L[k] / 2`` from its proximal joint.

Notation used below (0-based indices in code, 1-based in formulas):

* absolute link angle ``theta_k = q_1 + ... + q_k``;
* ``u(t) = (cos t, sin t)`` and ``u'(t) = (-sin t, cos t)``;
* COM of link k: ``c_k = sum_{j<k} L_j u(theta_j) + (L_k / 2) u(theta_k)``.

Since ``d theta_j / d q_i = 1`` for ``i <= j`` and 0 otherwise,

* ``d c_k / d q_i = sum_{j=i..k} l_kj u'(theta_j)`` for ``i <= k``, else 0,
* ``d^2 c_k / d q_i d q_l = -sum_{j=max(i,l)..k} l_kj u(theta_j)``,

with ``l_kj = L_j`` for ``j < k`` and ``l_kk = L_k / 2``.  Everything here is
evaluated from these closed forms; nothing uses finite differences and this
module must never import pinocchio.

Units: angles in rad, angular velocities in rad/s, lengths in m, masses in kg,
moments of inertia in kg m^2.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "fk",
    "jacobian",
    "two_link_mass_matrix",
    "two_link_coriolis",
    "mass_matrix",
    "mass_matrix_derivatives",
    "coriolis",
    "kinetic_energy",
]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------
# input validation
# --------------------------------------------------------------------------
def _as_vector(x: ArrayLike, name: str, n: int | None = None) -> FloatArray:
    """Return ``x`` as a 1-D float64 array, checking its length if ``n`` is given."""
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if n is None and arr.size == 0:
        raise ValueError(f"{name} must have at least one element")
    if n is not None and arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    return arr


def _check_state(
    q: ArrayLike,
    L: Sequence[float],
    m: Sequence[float] | None = None,
    I: Sequence[float] | None = None,
    v: ArrayLike | None = None,
    n_required: int | None = None,
) -> tuple[FloatArray, ...]:
    """Validate and convert the arguments shared by all functions."""
    qa = _as_vector(q, "q", n_required)
    n = qa.shape[0]
    out = [qa, _as_vector(L, "L", n)]
    if m is not None:
        out.append(_as_vector(m, "m", n))
    if I is not None:
        out.append(_as_vector(I, "I", n))
    if v is not None:
        out.append(_as_vector(v, "v", n))
    return tuple(out)


# --------------------------------------------------------------------------
# kinematics helpers
# --------------------------------------------------------------------------
def _link_directions(q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Return the unit vectors ``u(theta_j)`` and ``u'(theta_j)`` of every link.

    Returns two arrays of shape (2, n); column j belongs to link j.
    """
    theta = np.cumsum(q)
    u = np.vstack((np.cos(theta), np.sin(theta)))
    du = np.vstack((-np.sin(theta), np.cos(theta)))
    return u, du


def _com_lever_arms(L: FloatArray) -> FloatArray:
    """Lever-arm table ``A[k, j] = l_kj`` of shape (n, n) in m.

    Row k holds the distances along each link from the base to the COM of link
    k: ``L_j`` for ``j < k``, ``L_k / 2`` for ``j = k`` and 0 for ``j > k``.
    """
    n = L.shape[0]
    A = np.tril(np.broadcast_to(L, (n, n)), k=-1).copy()
    A[np.arange(n), np.arange(n)] = 0.5 * L
    return A


def _suffix_sums(X: FloatArray) -> FloatArray:
    """``S[..., i] = sum_{j >= i} X[..., j]`` along the last axis."""
    return np.flip(np.cumsum(np.flip(X, axis=-1), axis=-1), axis=-1)


def _com_jacobians(q: FloatArray, L: FloatArray) -> FloatArray:
    """Return the translational Jacobians of all link COMs, shape (n, 2, n), in m/rad.

    ``Jv[k, :, i] = d c_k / d q_i = sum_{j=i..k} l_kj u'(theta_j)``.
    """
    _, du = _link_directions(q)
    A = _com_lever_arms(L)  # (k, j), zero for j > k
    # terms[k, :, j] = l_kj u'(theta_j); suffix-summing over j gives column i.
    terms = A[:, None, :] * du[None, :, :]
    return _suffix_sums(terms)


def _com_jacobian_derivatives(q: FloatArray, L: FloatArray) -> FloatArray:
    """Return the analytic derivatives of the COM Jacobians, shape (n, n, 2, n), in m/rad^2.

    ``dJv[l, k, :, i] = d^2 c_k / (d q_l d q_i)
    = -sum_{j=max(i,l)..k} l_kj u(theta_j)``.
    """
    n = q.shape[0]
    u, _ = _link_directions(q)
    A = _com_lever_arms(L)
    terms = -A[:, None, :] * u[None, :, :]  # (k, 2, j)
    # keep[l, j] = (j >= l); then suffix sums over j give the max(i, l) lower limit.
    keep = np.triu(np.ones((n, n)))
    masked = keep[:, None, None, :] * terms[None, :, :, :]  # (l, k, 2, j)
    return _suffix_sums(masked)


# --------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------
def fk(q: ArrayLike, L: Sequence[float]) -> FloatArray:
    """End-point position of a planar n-link arm.

    Parameters
    ----------
    q : array_like, shape (n,)
        Relative joint angles in rad.
    L : sequence of float, length n
        Link lengths in m.

    Returns
    -------
    numpy.ndarray, shape (2,)
        Position (x, y) of the tip of the last link in m,
        ``sum_j L_j (cos theta_j, sin theta_j)``.  For n = 2:
        ``x = L1 cos q1 + L2 cos(q1 + q2)``, ``y = L1 sin q1 + L2 sin(q1 + q2)``.

    Raises
    ------
    ValueError
        If ``q`` is not 1-D and non-empty or ``L`` does not have length n.
    """
    qa, La = _check_state(q, L)
    u, _ = _link_directions(qa)
    return u @ La


def jacobian(q: ArrayLike, L: Sequence[float]) -> FloatArray:
    """Analytic translational Jacobian of the end point.

    Parameters
    ----------
    q : array_like, shape (n,)
        Relative joint angles in rad.
    L : sequence of float, length n
        Link lengths in m.

    Returns
    -------
    numpy.ndarray, shape (2, n)
        ``J[:, i] = d fk / d q_i = sum_{j >= i} L_j (-sin theta_j, cos theta_j)``
        in m/rad.  For n = 2:
        ``[[-L1 s1 - L2 s12, -L2 s12], [L1 c1 + L2 c12, L2 c12]]``.

    Raises
    ------
    ValueError
        If ``q`` is not 1-D and non-empty or ``L`` does not have length n.
    """
    qa, La = _check_state(q, L)
    _, du = _link_directions(qa)
    return _suffix_sums(du * La[None, :])


def two_link_mass_matrix(
    q: ArrayLike, L: Sequence[float], m: Sequence[float], I: Sequence[float]
) -> FloatArray:
    """Textbook closed-form joint-space inertia matrix of the two-link arm.

    With ``lc_k = L_k / 2``:

    * ``M11 = m1 lc1^2 + I1 + m2 (L1^2 + lc2^2 + 2 L1 lc2 cos q2) + I2``
    * ``M12 = M21 = m2 (lc2^2 + L1 lc2 cos q2) + I2``
    * ``M22 = m2 lc2^2 + I2``

    Parameters
    ----------
    q : array_like, shape (2,)
        Relative joint angles in rad.
    L : sequence of float, length 2
        Link lengths in m.
    m : sequence of float, length 2
        Link masses in kg.
    I : sequence of float, length 2
        Centroidal moments of inertia about z in kg m^2.

    Returns
    -------
    numpy.ndarray, shape (2, 2)
        Symmetric inertia matrix in kg m^2 (per rad^2).

    Raises
    ------
    ValueError
        If any input does not have length 2.
    """
    qa, La, ma, Ia = _check_state(q, L, m, I, n_required=2)
    L1 = La[0]
    lc1, lc2 = 0.5 * La
    m1, m2 = ma
    I1, I2 = Ia
    c2 = np.cos(qa[1])
    M11 = m1 * lc1**2 + I1 + m2 * (L1**2 + lc2**2 + 2.0 * L1 * lc2 * c2) + I2
    M12 = m2 * (lc2**2 + L1 * lc2 * c2) + I2
    M22 = m2 * lc2**2 + I2
    return np.array([[M11, M12], [M12, M22]])


def two_link_coriolis(
    q: ArrayLike,
    v: ArrayLike,
    L: Sequence[float],
    m: Sequence[float],
    I: Sequence[float],
) -> FloatArray:
    """Textbook Christoffel-form Coriolis matrix of the two-link arm.

    With ``lc2 = L2 / 2`` and ``h = -m2 L1 lc2 sin q2``:
    ``C = [[h v2, h (v1 + v2)], [-h v1, 0]]``.

    Parameters
    ----------
    q : array_like, shape (2,)
        Relative joint angles in rad.
    v : array_like, shape (2,)
        Joint velocities in rad/s.
    L : sequence of float, length 2
        Link lengths in m.
    m : sequence of float, length 2
        Link masses in kg.
    I : sequence of float, length 2
        Centroidal moments of inertia about z in kg m^2 (unused; C does not
        depend on them, accepted for a uniform signature).

    Returns
    -------
    numpy.ndarray, shape (2, 2)
        Coriolis matrix in kg m^2/s, such that ``C @ v`` is the vector of
        Coriolis and centrifugal torques in N m.

    Raises
    ------
    ValueError
        If any input does not have length 2.
    """
    qa, La, ma, _, va = _check_state(q, L, m, I, v, n_required=2)
    h = -ma[1] * La[0] * (0.5 * La[1]) * np.sin(qa[1])
    v1, v2 = va
    return np.array([[h * v2, h * (v1 + v2)], [-h * v1, 0.0]])


def mass_matrix(
    q: ArrayLike, L: Sequence[float], m: Sequence[float], I: Sequence[float]
) -> FloatArray:
    """Joint-space inertia matrix of a planar n-link arm.

    ``M = sum_k (Jv_k^T m_k Jv_k + Jw_k^T I_k Jw_k)`` where ``Jv_k`` (2 x n) is
    the analytic Jacobian of the COM of link k and ``Jw_k`` (1 x n) is
    ``[1, ..., 1, 0, ..., 0]`` (ones for joints 1..k).

    Parameters
    ----------
    q : array_like, shape (n,)
        Relative joint angles in rad.
    L : sequence of float, length n
        Link lengths in m.
    m : sequence of float, length n
        Link masses in kg.
    I : sequence of float, length n
        Centroidal moments of inertia about z in kg m^2.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        Symmetric inertia matrix in kg m^2.

    Raises
    ------
    ValueError
        If ``q`` is not 1-D and non-empty or ``L``, ``m``, ``I`` do not have
        length n.
    """
    qa, La, ma, Ia = _check_state(q, L, m, I)
    n = qa.shape[0]
    Jv = _com_jacobians(qa, La)  # (k, 2, n)
    Jw = np.tril(np.ones((n, n)))  # row k = Jw_k
    M_trans = np.einsum("k,kai,kaj->ij", ma, Jv, Jv)
    M_rot = np.einsum("k,ki,kj->ij", Ia, Jw, Jw)
    return M_trans + M_rot


def mass_matrix_derivatives(
    q: ArrayLike, L: Sequence[float], m: Sequence[float], I: Sequence[float]
) -> FloatArray:
    """Analytic partial derivatives of the inertia matrix.

    ``dM[l] = d M / d q_l = sum_k m_k (dJv_k/dq_l^T Jv_k + Jv_k^T dJv_k/dq_l)``;
    the rotational part is constant and drops out.  The COM-Jacobian
    derivatives come from the closed form in the module docstring.

    Parameters
    ----------
    q : array_like, shape (n,)
        Relative joint angles in rad.
    L : sequence of float, length n
        Link lengths in m.
    m : sequence of float, length n
        Link masses in kg.
    I : sequence of float, length n
        Centroidal moments of inertia about z in kg m^2 (validated; they do not
        affect the derivatives).

    Returns
    -------
    numpy.ndarray, shape (n, n, n)
        ``dM[l, i, j] = d M_ij / d q_l`` in kg m^2/rad; each ``dM[l]`` is
        symmetric.

    Raises
    ------
    ValueError
        If ``q`` is not 1-D and non-empty or ``L``, ``m``, ``I`` do not have
        length n.
    """
    qa, La, ma, _ = _check_state(q, L, m, I)
    Jv = _com_jacobians(qa, La)  # (k, 2, i)
    dJv = _com_jacobian_derivatives(qa, La)  # (l, k, 2, i)
    half = np.einsum("k,lkai,kaj->lij", ma, dJv, Jv)
    return half + np.swapaxes(half, 1, 2)


def coriolis(
    q: ArrayLike,
    v: ArrayLike,
    L: Sequence[float],
    m: Sequence[float],
    I: Sequence[float],
) -> FloatArray:
    """Coriolis matrix from Christoffel symbols of the first kind.

    ``C_ij = sum_l 1/2 (dM_ij/dq_l + dM_il/dq_j - dM_lj/dq_i) v_l`` with the
    analytic derivatives of :func:`mass_matrix_derivatives`.  With this choice
    ``dM/dt - 2 C`` is skew-symmetric.

    Parameters
    ----------
    q : array_like, shape (n,)
        Relative joint angles in rad.
    v : array_like, shape (n,)
        Joint velocities in rad/s.
    L : sequence of float, length n
        Link lengths in m.
    m : sequence of float, length n
        Link masses in kg.
    I : sequence of float, length n
        Centroidal moments of inertia about z in kg m^2.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        Coriolis matrix in kg m^2/s; ``C @ v`` is in N m.

    Raises
    ------
    ValueError
        If ``q`` is not 1-D and non-empty or ``v``, ``L``, ``m``, ``I`` do not
        have length n.
    """
    qa, La, ma, Ia, va = _check_state(q, L, m, I, v)
    dM = mass_matrix_derivatives(qa, La, ma, Ia)  # dM[l, i, j] = dM_ij/dq_l
    t1 = np.einsum("lij,l->ij", dM, va)  # dM_ij/dq_l v_l
    t2 = np.einsum("jil,l->ij", dM, va)  # dM_il/dq_j v_l
    t3 = np.einsum("ilj,l->ij", dM, va)  # dM_lj/dq_i v_l
    return 0.5 * (t1 + t2 - t3)


def kinetic_energy(
    q: ArrayLike,
    v: ArrayLike,
    L: Sequence[float],
    m: Sequence[float],
    I: Sequence[float],
) -> float:
    """Kinetic energy ``T = 1/2 v^T M(q) v``.

    Parameters
    ----------
    q : array_like, shape (n,)
        Relative joint angles in rad.
    v : array_like, shape (n,)
        Joint velocities in rad/s.
    L : sequence of float, length n
        Link lengths in m.
    m : sequence of float, length n
        Link masses in kg.
    I : sequence of float, length n
        Centroidal moments of inertia about z in kg m^2.

    Returns
    -------
    float
        Kinetic energy in J.

    Raises
    ------
    ValueError
        If ``q`` is not 1-D and non-empty or ``v``, ``L``, ``m``, ``I`` do not
        have length n.
    """
    qa, La, ma, Ia, va = _check_state(q, L, m, I, v)
    return float(0.5 * va @ mass_matrix(qa, La, ma, Ia) @ va)
