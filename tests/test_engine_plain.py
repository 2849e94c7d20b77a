"""The engine's one-run path on the emitter's scalar C, and its dissipation rate (issue 28).

- With the generated dynamics, a single run calls the scalar kinematics, gravity and ABA that
  :mod:`coopreach.codegen.lanes` writes from the CasADi instruction lists (one statement per
  instruction, over local variables) instead of CasADi's own C: the same operations in the
  same order, so a run gives the bits of the CasADi build. Checked by attaching both to two
  engines of one loop and running them side by side.
- ``FastLoop.rate(v) = v . D v`` (+ friction ...) sums ``D v`` over D's nonzeros, each row
  from 0.0 in column order (Eigen's gemv sum in this build), then Eigen's dot product:
  against numpy to ``REL``, for diagonal and dense D. (That the sums are Eigen's bit for bit
  was checked against the build before, on 49 arrays of runs, dissipation included.)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.closed_loop import ClosedLoop
from coopreach.codegen import generated as gen_mod
from coopreach.sim.common import DEFAULT_ATOL, DEFAULT_RTOL, output_times
from coopreach.sim.compiled import available, compile_loop, run_many_adaptive
from coopreach.terms import CouplingDamper, JointDamping, TaskSpring

pytestmark = pytest.mark.skipif(not available(), reason="the compiled engine was not built")

REL = 1e-13
"""rate against numpy's v @ (D @ v), relative to max(1, |rate|): at most 2 x 14 products
summed in another order, each of relative round-off 1.1e-16 (measured 0 to 2e-16); a missing
or doubled entry of D changes it by >= 1e-3 relative at these states."""


def _attached(loop: ClosedLoop, plain: bool):
    """An engine of ``loop`` on the generated dynamics, the emitter's C or CasADi's."""
    fast = compile_loop(loop, "pinocchio")
    system = loop.system
    frames = list(system.ee_frame_ids)
    arms = [(sl.start, sl.stop - sl.start) for sl in system.v_slices]
    gen = gen_mod.generated_dynamics(system.model, frames, arms)
    if gen is None:
        pytest.skip("no generated dynamics on this machine (no C compiler)")
    if not plain:
        gen = dataclasses.replace(gen, plain=None)
    elif gen.plain is None:
        pytest.skip("no lane library on this machine (its build failed)")
    fast.set_generated(*gen.address("kinematics"), *gen.address("gravity"),
                       *gen.address("aba"), *gen.address("energies"), len(gen.frames))
    return fast, gen


@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair", "talos-arms"])
def test_a_run_on_the_emitters_scalar_c_is_casadis_bit_for_bit(name: str) -> None:
    try:
        sc = scenarios.get(name)
    except Exception:  # noqa: BLE001 - a catalogue without that robot
        pytest.skip(f"no scenario {name}")
    loop = sc.closed_loop()
    (a, ga), (b, gb) = _attached(loop, True), _attached(loop, False)
    assert ga.address("aba")[0] == ga.plain.casadi_address("aba")
    assert gb.address("aba")[0] != ga.address("aba")[0]  # really the two builds
    t_out = output_times(2.0, 0.01)
    q0, v0 = sc.q0(), np.zeros(sc.system.nv)
    ra, rb = (run_many_adaptive([f], [q0], [v0], t_out, "DOP853", DEFAULT_RTOL, DEFAULT_ATOL,
                                1e8, [10**8], [math.inf], 1)[0] for f in (a, b))
    assert ra.evaluations == rb.evaluations > 100
    np.testing.assert_array_equal(ra.Q, rb.Q)
    np.testing.assert_array_equal(ra.V, rb.V)
    np.testing.assert_array_equal(ra.D, rb.D)


def _damped_loop(name: str, dense: bool) -> ClosedLoop:
    system = scenarios.get(name).system
    n = system.left.nv
    rng = np.random.default_rng(11)
    if dense:
        M = rng.uniform(-1.0, 1.0, (n, n))
        Dm = 0.3 * (M @ M.T + n * np.eye(n))
    else:
        Dm = np.diag(rng.uniform(0.5, 2.0, n))
    x0 = system.end_points(np.zeros(system.nq))
    terms = [JointDamping.create(system, 0, Dm), JointDamping.create(system, 1, 2.0 * Dm),
             CouplingDamper(-np.ones(n), Dm, Dm.copy()),
             TaskSpring.create(system, 0, 10.0 * np.eye(system.task_dim), 0.9 * x0[0])]
    return ClosedLoop(system, terms, enforce_theorem=False)


@pytest.mark.parametrize("dense", [False, True])
@pytest.mark.parametrize("name", ["planar2-shared-base", "panda-pair"])
def test_the_rate_is_v_dot_d_v_summed_in_order(name: str, dense: bool) -> None:
    loop = _damped_loop(name, dense)
    from coopreach.terms import combine

    form = combine([p for t in loop.terms for p in t.primitives(loop.system)],
                   loop.system.nv)
    D = np.asarray(form.D, dtype=float)
    assert np.count_nonzero(D) > (0 if not dense else D.shape[0] ** 2 // 2)
    fast = compile_loop(loop, "pinocchio")
    rng = np.random.default_rng(5)
    for _ in range(6):
        v = rng.uniform(-2.0, 2.0, loop.system.nv)
        got = fast.rate(v)
        assert abs(got - float(v @ (D @ v))) <= REL * max(1.0, abs(got))
    assert fast.rate(np.zeros(loop.system.nv)) == 0.0
