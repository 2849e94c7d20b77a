"""The per-run work around the engine, made cheaper without changing a bit of its results.

Each shortcut is checked against the computation it replaces with ``np.array_equal`` (no
tolerance: the shortcuts sum the same products in the same order, or move the same bytes),
except the engine's end-point velocities against J v from the engine's own Jacobian, which
reaches the Jacobian by another kinematics pass (1e-13 relative, see there).
"""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.sim import available
from coopreach.sim.assemble import column_copy
from coopreach.sim.compiled import compile_loop
from coopreach.terms.base import Samples, quadratic_samples


@pytest.mark.parametrize("m", range(1, 10))
def test_quadratic_samples_equals_einsum_bit_for_bit(m: int) -> None:
    rng = np.random.default_rng(m)
    for N in [*range(0, 40), 3001]:  # einsum orders its loop otherwise for m = 2, N <= 2
        # rows over twelve decades and a non-symmetric K: any change of the products' order
        # shows in the last bits
        E = rng.standard_normal((N, m)) * 10.0 ** rng.uniform(-6, 6, (N, 1))
        K = rng.standard_normal((m, m)) * 10.0 ** rng.uniform(-2, 3)
        for k in (K, np.asfortranarray(K)):  # the F-ordered K takes einsum itself
            ref = 0.5 * np.einsum("ni,ij,nj->n", E, k, E)  # (einsum's order follows K's)
            got = quadratic_samples(E, k)
            assert got.shape == (N,)
            assert np.array_equal(got, ref), (m, N, k.flags.f_contiguous)


def test_quadratic_samples_keeps_non_finite_rows() -> None:
    E = np.array([[1.0, np.nan], [np.inf, 0.0], [2.0, -3.0]])
    K = np.array([[2.0, 0.5], [0.5, 1.0]])
    assert np.array_equal(quadratic_samples(E, K), 0.5 * np.einsum("ni,ij,nj->n", E, K, E),
                          equal_nan=True)


@pytest.mark.parametrize("shape, cols", [((6001, 4), slice(0, 2)), ((6001, 4), slice(2, 4)),
                                         ((601, 14), slice(7, 14)), ((601, 6), slice(1, 4)),
                                         ((5, 3), slice(2, 3)), ((1, 4), slice(0, 2)),
                                         ((0, 4), slice(0, 2)), ((8, 4), slice(0, 0))])
def test_column_copy_is_a_copy(shape: tuple[int, int], cols: slice) -> None:
    A = np.random.default_rng(3).standard_normal(shape)
    if A.size:
        A.flat[::5] = np.nan  # NaN rows (a diverged run's) come through as they are
    block = A[:, cols]
    got = column_copy(block)
    assert got.shape == block.shape and got.dtype == np.float64
    assert got.flags.c_contiguous and got.flags.writeable
    assert np.array_equal(got.view(np.uint64), np.ascontiguousarray(block).view(np.uint64))
    assert not np.shares_memory(got, A)
    if got.size:  # writing to the copy leaves the source alone
        got[...] = 7.0
        assert not np.any(A[:, cols] == 7.0)


def test_column_copy_of_other_blocks() -> None:
    A = np.arange(12.0).reshape(3, 4)
    for block in (A[:, ::2], A.T[:, :2], A[:, 1:3].astype(np.float32), A[0]):
        got = column_copy(block)
        assert np.array_equal(got, block) and got.dtype == block.dtype
        assert not np.shares_memory(got, A)


def _samples(name: str, t_final: float) -> tuple:
    sc = scenarios.get(name)
    traj = sc.simulate(t_final=t_final)
    loop = sc.closed_loop()
    return loop, traj


@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair"])
def test_storage_samples_sums_as_before(name: str) -> None:
    """The (N, 3) parts equal the part-by-part sums of an (N, 3) array filled in order."""
    loop, traj = _samples(name, 1.0)
    Q = traj.q
    V = np.hstack([traj.v_left, traj.v_right])
    X = (traj.x_left, traj.x_right)
    parts = loop.storage_samples(traj.t, Q, V, X)
    N = len(traj.t)
    # the computation the rows replace: potential, then each term's storage, then kinetic
    system = loop.system
    potential = (np.zeros((N, 2)) if system.planar
                 else np.array([system.gravity_potentials(q) for q in Q]))
    samples = Samples(traj.t, Q, V, X, system, lambda j: None, potential)
    ref = np.zeros((N, 3))
    ref[:, :2] = potential
    index = {"left": 0, "right": 1, "coupling": 2}
    for term in loop.terms:
        ref[:, index[term.part]] += term.storage_samples(samples)
    kinetic = np.empty((N, 2))
    for j in range(N):
        M = system.mass_matrix(Q[j])
        for i, sl in enumerate(system.v_slices):
            kinetic[j, i] = 0.5 * float(V[j, sl] @ M[sl, sl] @ V[j, sl])
    ref[:, :2] += kinetic
    assert parts.shape == (N, 3)
    assert np.array_equal(parts, ref)
    # with the energies given, as the engine's diagnostics give them
    given = loop.storage_samples(traj.t, Q, V, X, kinetic, None if system.planar else potential)
    assert np.array_equal(given, ref)
    assert np.array_equal(parts.sum(axis=1), ref.sum(axis=1))
    # the trajectory's total is the sum of its three parts, in that order
    assert np.array_equal(traj.storage,
                          (traj.storage_left + traj.storage_right) + traj.storage_coupling)


@pytest.mark.skipif(not available(), reason="the compiled engine was not built")
@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair"])
def test_end_point_velocities_are_J_v(name: str) -> None:
    """The diagnostics' J v against the engine's end_jacobian(i, q, v) times v.

    1e-13 relative: end_jacobian reaches the frame Jacobian through ABA's first pass, the
    diagnostics through computeJointJacobians (round-off measured ~1e-16 here); a wrong
    column or arm is off by O(1).
    """
    loop, traj = _samples(name, 0.5)
    fast = compile_loop(loop, "pinocchio")
    Q = np.ascontiguousarray(traj.q)
    V = np.ascontiguousarray(np.hstack([traj.v_left, traj.v_right]))
    X, _T, _K, _P, Xdot = fast.diagnostics(Q, V)
    k = loop.system.task_dim
    for j in range(0, len(Q), max(1, len(Q) // 20)):
        for i, sl in enumerate(loop.system.v_slices):
            J = fast.end_jacobian(i, Q[j], V[j])[:k, sl]
            ref = J @ V[j, sl]
            got = Xdot[j, i * k:(i + 1) * k]
            assert np.abs(got - ref).max() <= 1e-13 * max(1.0, np.abs(ref).max()), (j, i)
