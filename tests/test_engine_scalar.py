"""The compiled engine's torque arithmetic (issue 28: one evaluation made cheaper).

The engine forms tau = c - A q - B v - sum_s J_s^T f_s + g + ... with plain loops over the
structural nonzeros of A and B (found once at construction) and fixed-size kernels for the
task springs, in place of Eigen's dynamic-size gemv calls (coopreach/_native/dynamics.cpp).

- The linear block keeps Eigen's sums bit for bit: each row summed over the columns in
  order from 0.0, A q before B v, ``(c_i - (A q)_i) - (B v)_i``; a skipped zero adds an exact
  zero. The reference below forms the same sums in Python floats (IEEE doubles, the same
  operations), so any other order or grouping shows in the last bits of random dense gains.
  The task springs' Kp dx and J^T f likewise (native dynamics, whose end points Pinocchio's
  Python bindings reproduce bit for bit). The build before these loops (Eigen's gemv) passed
  the same bit-for-bit tests.
- Against the Python loop (``ClosedLoop.torques``: numpy's BLAS, Pinocchio's Python
  bindings, another summation order) the torque agrees to ``REL`` relative.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.closed_loop import ClosedLoop
from coopreach.sim.compiled import available, compile_loop
from coopreach.terms import (
    CouplingDamper,
    CouplingSpring,
    GravityCompensation,
    JointCoulombFriction,
    JointDamping,
    JointLimitBarrier,
    JointSpring,
    SaturatedTaskSpring,
    TaskSpring,
    combine,
)

pytestmark = pytest.mark.skipif(not available(), reason="the compiled engine was not built")

REL = 1e-12
"""Engine against the Python loop (and generated against native dynamics), relative to
max(1, |tau|) or max(1, |a|): the two sum the same products (at most ~30 per entry, each of
relative round-off 1.1e-16) in different orders and get x and J from different builds of the
kinematics. Measured here: torques 2.2e-16 (planar pair) and 2.0e-16 (Panda pair);
accelerations generated against native 1.2e-15 and 5e-14 (the Panda's reach 1e2-1e3). 1e-12
keeps a margin of 20x over the worst and still catches a missing, doubled or unscaled term
(relative size >= 1e-3 at these states)."""

DYNAMICS = ("pinocchio", "generated")


def _spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    """A dense symmetric positive definite (n, n) matrix: every entry nonzero."""
    M = rng.uniform(-1.0, 1.0, (n, n))
    return scale * (M @ M.T + n * np.eye(n))


def _dense_loop(name: str, seed: int = 3) -> ClosedLoop:
    """The scenario's arms under dense couplings, joint springs and dampers (A and B with no
    structural zero in their arm blocks), a non-diagonal and a saturated task spring, gravity
    compensation, a joint-limit barrier and Coulomb friction."""
    system = scenarios.get(name).system
    rng = np.random.default_rng(seed)
    n = system.left.nv
    x0 = system.end_points(np.zeros(system.nq))
    K = _spd(rng, n, 2.0)
    D = _spd(rng, n, 0.3)
    terms = [
        CouplingSpring(np.where(np.arange(n) % 2 == 0, -1.0, 1.0), K, K.copy()),
        CouplingDamper(-np.ones(n), D, D.copy()),
        JointSpring.create(system, 0, _spd(rng, n, 1.5), rng.uniform(-0.5, 0.5, n)),
        JointDamping.create(system, 1, _spd(rng, n, 0.4)),
        TaskSpring.create(system, 0, _spd(rng, system.task_dim, 10.0), 0.9 * x0[0]),
        SaturatedTaskSpring.example(system),
        GravityCompensation.example(system),
        JointLimitBarrier.example(system),
        JointCoulombFriction.example(system),
    ]
    return ClosedLoop(system, terms, enforce_theorem=False)


def _states(nv: int, seed: int, count: int = 8) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random states within the barrier's limits (|q| < 2 rad; its band is |q| > 1 rad)."""
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-1.9, 1.9, nv), rng.uniform(-2.0, 2.0, nv)) for _ in range(count)]


def _in_order(terms: Iterable[float]) -> float:
    """0.0 + t_0 + t_1 + ... left to right (``sum`` of floats compensates from Python 3.12)."""
    acc = 0.0
    for t in terms:
        acc += t
    return acc


def _linear_reference(A: np.ndarray, B: np.ndarray, c: np.ndarray, q: np.ndarray,
                      v: np.ndarray) -> np.ndarray:
    """(c_i - sum_j A_ij q_j) - sum_j B_ij v_j, each sum from 0.0 in column order."""
    tau = np.empty(len(c))
    for i in range(len(c)):
        a = _in_order(float(A[i, j]) * float(q[j]) for j in range(len(q)))
        b = _in_order(float(B[i, j]) * float(v[j]) for j in range(len(v)))
        tau[i] = (float(c[i]) - a) - b
    return tau


@pytest.mark.parametrize("dynamics", DYNAMICS)
@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair"])
def test_the_linear_block_is_eigens_sum_bit_for_bit(name: str, dynamics: str) -> None:
    """Dense joint and coupling gains (every entry of A's and B's arm blocks nonzero, the
    off-arm blocks of the dampers zero): the engine's torque is the sequential sum exactly."""
    system = scenarios.get(name).system
    rng = np.random.default_rng(7)
    n = system.left.nv
    K, D = _spd(rng, n, 2.0), _spd(rng, n, 0.3)
    terms = [CouplingSpring(np.where(np.arange(n) % 2 == 0, -1.0, 1.0), K, K.copy()),
             JointSpring.create(system, 0, _spd(rng, n, 1.5), rng.uniform(-0.5, 0.5, n)),
             JointSpring.create(system, 1, _spd(rng, n, 0.7), rng.uniform(-0.5, 0.5, n)),
             JointDamping.create(system, 0, D), JointDamping.create(system, 1, 2.0 * D)]
    loop = ClosedLoop(system, terms, enforce_theorem=False)
    form = combine([p for t in loop.terms for p in t.primitives(system)], system.nv)
    assert np.count_nonzero(form.A) == 2 * n * n + 2 * n * n  # arm blocks and couplings
    assert np.count_nonzero(form.B) == 2 * n * n                # arm blocks only
    assert np.any(form.c != 0.0)
    fast = compile_loop(loop, dynamics)
    for q, v in _states(system.nv, seed=1):
        ref = _linear_reference(form.A, form.B, form.c, q, v)
        np.testing.assert_array_equal(fast.torques_at(0.0, q, v), ref)


@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair"])
def test_zero_rows_and_a_zero_damping_bit_for_bit(name: str) -> None:
    """A joint spring on the left arm only: the right arm's rows of A are zero and B = 0 (the
    engine skips the whole product); the sums stay Eigen's."""
    system = scenarios.get(name).system
    rng = np.random.default_rng(9)
    n = system.left.nv
    loop = ClosedLoop(system, [JointSpring.create(system, 0, _spd(rng, n, 1.5),
                                                  rng.uniform(-0.5, 0.5, n))],
                      enforce_theorem=False)
    form = combine([p for t in loop.terms for p in t.primitives(system)], system.nv)
    assert not np.any(form.B) and not np.any(form.A[n:])
    fast = compile_loop(loop, "pinocchio")
    for q, v in _states(system.nv, seed=8, count=4):
        np.testing.assert_array_equal(fast.torques_at(0.0, q, v),
                                      _linear_reference(form.A, form.B, form.c, q, v))


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_the_sparse_couplings_of_seed_000_are_eigens_sum_bit_for_bit(dynamics: str) -> None:
    """Seed 000's A (two nonzeros a row) and B (diagonal): the zeros the engine skips would
    have added exact zeros; the springs' part is checked against the Python loop below."""
    sc = scenarios.get("planar2-shared-base")
    system = sc.system
    linear = [t for t in sc.closed_loop().terms
              if all(type(p).__name__ == "LinearJointBlock" for p in t.primitives(system))]
    assert linear, "seed 000 has joint-space terms"
    loop = ClosedLoop(system, linear, enforce_theorem=False)
    form = combine([p for t in loop.terms for p in t.primitives(system)], system.nv)
    assert 0 < np.count_nonzero(form.A) < form.A.size  # structural zeros to skip
    fast = compile_loop(loop, dynamics)
    for q, v in _states(system.nv, seed=2):
        np.testing.assert_array_equal(fast.torques_at(0.0, q, v),
                                      _linear_reference(form.A, form.B, form.c, q, v))


@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair"])
def test_the_task_springs_are_eigens_sums_bit_for_bit(name: str) -> None:
    """Two task springs with a dense (non-symmetric on one side: Kp^T) stiffness, native
    dynamics: tau = -J^T (Kp (x - x_d)), each product summed from 0.0 in order, from the end
    points of Pinocchio's Python bindings and the engine's own Jacobian (the same bits as the
    kinematics the torque reads, checked by the equality itself)."""
    system = scenarios.get(name).system
    rng = np.random.default_rng(1)
    k = system.task_dim
    M = rng.uniform(-1.0, 1.0, (k, k))
    Kp = 10.0 * (M @ M.T + k * np.eye(k)) + np.triu(rng.uniform(0.5, 1.0, (k, k)), 1)
    x0 = system.end_points(np.zeros(system.nq))
    loop = ClosedLoop(system, [TaskSpring(0, Kp, 0.9 * x0[0]), TaskSpring(1, Kp.T, 0.8 * x0[1])],
                      enforce_theorem=False)
    fast = compile_loop(loop, "pinocchio")
    for q, v in _states(system.nv, seed=3, count=5):
        tau = fast.torques_at(0.0, q, v)
        ref = np.zeros(system.nv)
        for i, (sl, x) in enumerate(zip(system.v_slices, system.end_points(q), strict=True)):
            J = fast.end_jacobian(i, q, v)[:k]
            K, x_d = loop.terms[i].Kp, loop.terms[i].x_d
            dx = [float(x[r]) - float(x_d[r]) for r in range(k)]
            f = [_in_order(float(K[r, c]) * dx[c] for c in range(k)) for r in range(k)]
            for c in range(sl.start, sl.stop):
                ref[c] = 0.0 - _in_order(float(J[r, c]) * f[r] for r in range(k))
        np.testing.assert_array_equal(tau, ref)


@pytest.mark.parametrize("dynamics", DYNAMICS)
@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair"])
def test_the_full_torque_agrees_with_the_python_loop(name: str, dynamics: str) -> None:
    """Every primitive the scalar path computes (dense A and B, a non-diagonal task spring, a
    saturated one, gravity, the barrier, Coulomb friction) against ``ClosedLoop.torques``."""
    loop = _dense_loop(name)
    fast = compile_loop(loop, dynamics)
    if dynamics == "generated" and not fast.generated():
        pytest.skip("no generated dynamics here (no C compiler)")
    form = combine([p for t in loop.terms for p in t.primitives(loop.system)], loop.system.nv)
    assert len(form.springs) == 2 and np.isfinite(form.springs[1].r0)
    assert form.barrier is not None and form.coulomb is not None and any(form.gravity)
    saturated = 0
    for q, v in _states(loop.system.nv, seed=4):
        mine, ref = fast.torques_at(0.0, q, v), loop.torques(0.0, q, v)
        assert np.all(np.isfinite(ref))
        assert np.abs(mine - ref).max() <= REL * max(1.0, np.abs(ref).max()), (q, mine - ref)
        x = loop.system.end_points(q)[1]
        dx = x - form.springs[1].x_d
        saturated += np.sqrt(dx @ form.springs[1].Kp @ dx) > form.springs[1].r0
    assert 0 < saturated  # the saturated branch ran


@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair"])
def test_generated_and_native_torques_and_accelerations_agree(name: str) -> None:
    """The two dynamics share the torque code: on the dense loop their torques and
    accelerations agree to REL (the kinematics and ABA differ in round-off only)."""
    loop = _dense_loop(name, seed=5)
    gen, nat = compile_loop(loop, "generated"), compile_loop(loop, "pinocchio")
    if not gen.generated():
        pytest.skip("no generated dynamics here (no C compiler)")
    for q, v in _states(loop.system.nv, seed=6):
        for f in ("torques", "acceleration"):
            mine, ref = getattr(gen, f)(q, v), getattr(nat, f)(q, v)
            assert np.abs(mine - ref).max() <= REL * max(1.0, np.abs(ref).max()), f


def test_sin_cos_pairs_with_one_joint_out_of_range() -> None:
    """The generated dynamics take sin and cos two joints at a time (generated.cpp); a pair
    with one angle beyond 1e6 rad goes joint by joint (the C library's sincos for that one).
    Every pairing of small, large and negative angles agrees with native Pinocchio."""
    loop = scenarios.get("panda-pair").closed_loop()
    gen, nat = compile_loop(loop, "generated"), compile_loop(loop, "pinocchio")
    if not gen.generated():
        pytest.skip("no generated dynamics here (no C compiler)")
    rng = np.random.default_rng(12)
    nv = loop.system.nv
    for big in (2.0e6 + 0.3, -3.0e7 - 0.1):
        for first in (0, 1):  # the large angle first or second in its pair
            q = rng.uniform(-4.0, 4.0, nv)
            q[first::4] = big
            v = rng.uniform(-1.0, 1.0, nv)
            for f in ("acceleration", "torques"):
                mine, ref = getattr(gen, f)(q, v), getattr(nat, f)(q, v)
                assert np.abs(mine - ref).max() <= REL * max(1.0, np.abs(ref).max()), (f, big)
