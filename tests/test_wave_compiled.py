"""The wave-variable channel on the compiled engine (issue 17): the same trajectory and the
same storage/energy audit as the Python path, for constant and time-varying delays, with
RK4 and semi-implicit Euler, under the decks' mirror map and a mixed sign map."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.sim import available
from coopreach.sim.compiled import why_not_compiled
from coopreach.terms import WaveBlock, WaveChannel

pytestmark = pytest.mark.skipif(not available(), reason="compiled engine not built")

SAME_RAD = 1e-12
"""Joint angles, compiled against Python [rad]: the same arithmetic in the same order (the
engine restarts t at each sample as the Python loop does, so a constant delay's t − T meets
the past's kink at t = 0 on the same side); only numpy's and Eigen's summation order differ,
≈ 1e-16 relative per step, at most 3000 steps · 1e-16 · 1.6 rad ≈ 5e-13 if every step's
round-off added up (measured ≤ 8e-16). Before the restart, t − T rounded to the other side
of 0 at the round trips and the runs differed by 1.6e-7 rad."""
SAME_RAD_S = 1e-11
"""Joint velocities [rad/s]: as SAME_RAD, with accelerations up to ≈ 100 rad/s² on the
light links amplifying a step's round-off by h · ∂a/∂v (measured ≤ 9.4e-16)."""
SAME_NM = 1e-10
"""Torques at the samples [N·m]: SAME_RAD_S times gains up to ≈ 10 N·m·s/rad (K_d λ, b),
with margin (measured ≤ 5.7e-15)."""
SAME_J = 1e-11
"""Storage, its coupling part, dissipation and the supply audit [J]: sums of O(10 J) terms
over ≤ 3000 steps, 3000 · 1e-16 · 10 J = 3e-12 at worst (measured ≤ 3.6e-15)."""


def planar(**overrides):
    return replace(scenarios.get("planar2-shared-base"), **overrides)


CONSTANT = dict(delay_left=0.02, delay_right=0.03)
VARYING = dict(delay_left=0.03, delay_right=0.02, delay_profile="sine", delay_amplitude=0.01,
               delay_omega=3.0)


def with_sign_map(loop, S):
    """The loop with its wave channel's sign map replaced by S."""
    return loop.replacing(lambda t: replace(t, sign_map=np.asarray(S, dtype=float))
                          if isinstance(t, WaveChannel) else t, enforce_theorem=False)


def both(loop, sc, method, t_final):
    from coopreach.sim import simulate

    q0, v0 = sc.q0(), np.zeros(sc.system.nv)
    return [simulate(loop, q0, v0, t_final, method=method, dt=1e-3, backend=b)
            for b in ("python", "compiled")]


def test_the_wave_channel_has_a_compiled_form():
    sc = planar(**CONSTANT)
    loop = sc.closed_loop("wave")
    assert loop.python_only_terms() == [] and why_not_compiled(loop) is None
    (block,) = next(t for t in loop.terms if isinstance(t, WaveChannel)).primitives(sc.system)
    assert isinstance(block, WaveBlock)
    assert sc.simulate("wave", t_final=0.1).info["backend"] == "compiled"


@pytest.mark.parametrize("method", ["rk4", "euler"])
@pytest.mark.parametrize("delays, S", [(CONSTANT, None), (VARYING, None), (CONSTANT, (1, -1)),
                                       (VARYING, (-1, 1))],
                         ids=["constant", "varying", "constant-S+-", "varying-S-+"])
def test_compiled_and_python_runs_are_the_same(method, delays, S):
    sc = planar(**delays)
    loop = sc.closed_loop("wave", enforce_theorem=False)
    if S is not None:
        loop = with_sign_map(loop, S)
    py, cc = both(loop, sc, method, 1.5)  # 1.5 s: 50 round trips of the 20-30 ms delays
    assert (py.info["backend"], cc.info["backend"]) == ("python", "compiled")
    np.testing.assert_allclose(cc.q, py.q, rtol=0, atol=SAME_RAD)
    for side in ("left", "right"):
        np.testing.assert_allclose(getattr(cc, f"v_{side}"), getattr(py, f"v_{side}"), rtol=0,
                                   atol=SAME_RAD_S)
        np.testing.assert_allclose(getattr(cc, f"tau_{side}"), getattr(py, f"tau_{side}"),
                                   rtol=0, atol=SAME_NM)
    for part in ("storage", "storage_coupling", "dissipation"):
        np.testing.assert_allclose(getattr(cc, part), getattr(py, part), rtol=0, atol=SAME_J)
    assert py.storage_coupling.max() > 1e-3  # energy in transit is audited, not zero
    for key in ("supply_work_J", "supply_work_max_abs_J", "power_balance_with_supply_max_J"):
        assert abs(cc.info[key] - py.info[key]) <= SAME_J, key


WAVE_RTOL = 1e-5
"""The channel is lossless: V + ∫dissipation − V(0) relative to V(0), RK4 at 1 ms over 2 s
(as tests/test_delays.py's Python run; measured 3.2e-6 on the engine)."""
SUPPLY_RTOL = 1e-4
"""With time-varying delays, V + ∫dissipation − V(0) − ∫supply relative to V(0): RK4's and
the Hermite past's error as in WAVE_RTOL, plus the supply integrated from 10 ms samples by
Simpson's rule; measured 6.5e-6 over 3 s (Python and engine alike)."""


def test_the_compiled_channel_is_passive_for_constant_delays():
    tr = planar(**CONSTANT).simulate("wave", t_final=2.0)
    assert tr.info["backend"] == "compiled" and tr.info["proof_applies"]
    scale = tr.storage[0]
    assert float(np.abs(tr.power_balance_residual()).max()) < WAVE_RTOL * scale
    assert float(np.diff(tr.storage).max()) < WAVE_RTOL * scale
    assert tr.info["supply_work_max_abs_J"] == 0.0
    assert np.all(tr.storage_coupling >= -1e-12)  # ½∫|o|² ≥ 0


def test_the_compiled_channel_reports_the_supply_of_varying_delays():
    sc = planar(**VARYING)
    tr = sc.simulate("wave", t_final=3.0, enforce_theorem=False)
    assert tr.info["backend"] == "compiled"
    scale = tr.storage[0]
    residual = tr.info["power_balance_with_supply_max_J"]
    assert residual < SUPPLY_RTOL * scale
    # the supply is what closes the balance: without it the residual is the supply's size
    # (measured: supply work up to 1.5e-2 J, 250x the residual with it)
    assert tr.info["supply_work_max_abs_J"] > 30 * residual
    assert float(np.abs(tr.power_balance_residual()).max()) > 30 * residual


ROUNDOFF = 1e-13
"""One torque or audit evaluation on one shared past, engine against Python [N·m, J, W]:
sums of a few O(10) products, ≈ 1e-15; the recorded waves themselves agree bitwise or to a
few ulps, so any formula slip would show at O(1e-2) or more."""


def test_the_engine_records_the_waves_the_python_loop_records():
    """Torques and the live audit read the recorded waves: compared on one shared past."""
    from coopreach.sim.compiled import compile_loop

    sc = planar(**VARYING)
    loop = with_sign_map(sc.closed_loop("wave", enforce_theorem=False), (1, -1))
    fast = compile_loop(loop)
    rng = np.random.default_rng(3)
    q, v = sc.q0(), np.zeros(sc.system.nv)
    loop.start_history(q, v, 3)
    fast.start_history(q, v, 3)
    term = next(t for t in loop.terms if isinstance(t, WaveChannel))
    for k in range(400):  # a smooth made-up motion, 1 ms steps
        t = 1e-3 * k
        q = sc.q0() + 0.3 * np.sin(2.0 * t + np.arange(sc.system.nq))
        v = 0.6 * np.cos(2.0 * t + np.arange(sc.system.nv))
        a = -1.2 * np.sin(2.0 * t + np.arange(sc.system.nv))
        loop.record(t, q, v, a)
        fast.record(t, q, v, a)
    for _ in range(5):
        t = 0.399 + 1e-3 * rng.uniform(0.0, 1.0)
        q, v = sc.q0() + rng.uniform(-0.3, 0.3, 4), rng.uniform(-1.0, 1.0, 4)
        # one evaluation on the same recorded past: a few products of O(10) numbers
        np.testing.assert_allclose(fast.torques_at(t, q, v), loop.torques(t, q, v), rtol=0,
                                   atol=ROUNDOFF)
        s = loop.state(t, q, v)
        np.testing.assert_allclose(fast.wave_audit(t, v), [term.storage(s), term.supply(s)],
                                   rtol=0, atol=ROUNDOFF)


@pytest.mark.parametrize("coupling", ["wave", "mirror"])
def test_a_batch_of_delayed_loops_runs_each_as_simulate_does(coupling):
    """simulate_batch's run_many does not start or record a past (it crashed the process on a
    delayed loop): delayed loops run alone, compiled, and equal coopreach.simulate bitwise."""
    from coopreach.sim import simulate, simulate_batch

    sc = planar(**CONSTANT)
    q0, v0 = sc.q0(), np.zeros(sc.system.nv)
    one = simulate(sc.closed_loop(coupling), q0, v0, 0.5, method="rk4", dt=1e-3)
    (batch,) = simulate_batch([sc.closed_loop(coupling)], [q0], [v0], 0.5, method="rk4",
                              dt=1e-3)
    assert batch.info["backend"] == one.info["backend"] == "compiled"
    np.testing.assert_array_equal(batch.q, one.q)
    np.testing.assert_array_equal(batch.storage, one.storage)


def test_two_pandas_under_their_mirror_map_agree():
    """In space, 7 joints, gravity compensated, S = (−, +, −, +, −, +, −) (the scenario's)."""
    sc = replace(scenarios.get("panda-pair"), delay_left=0.02, delay_right=0.03)
    py, cc = (sc.simulate("wave", t_final=1.0, backend=b) for b in ("python", "compiled"))
    assert cc.info["backend"] == "compiled" and len(set(cc.sign_map)) == 2
    np.testing.assert_allclose(cc.q, py.q, rtol=0, atol=SAME_RAD)  # measured 4.4e-16
    np.testing.assert_allclose(cc.tau_right, py.tau_right, rtol=0, atol=SAME_NM)  # 3.2e-14
    np.testing.assert_allclose(cc.storage, py.storage, rtol=0, atol=SAME_J)  # 4.4e-15
    assert py.storage_coupling.max() > 1e-2


def test_a_run_in_chunks_is_the_run_in_one_call():
    """With progress the engine runs in chunks (run_fixed_compiled): t, the past and the live
    audit carry over exactly."""
    sc = planar(**VARYING)
    whole = sc.simulate("wave", t_final=1.0, enforce_theorem=False)
    seen = []
    chunked = sc.simulate("wave", t_final=1.0, enforce_theorem=False, progress=seen.append)
    assert len(seen) > 10 and chunked.info["backend"] == "compiled"
    np.testing.assert_array_equal(chunked.q, whole.q)
    np.testing.assert_array_equal(chunked.storage, whole.storage)
    assert chunked.info["supply_work_J"] == whole.info["supply_work_J"]


WAVE_BALANCE_1MS_J = 1.5e-5
"""The power balance of the wave run (constant 20/30 ms delays, RK4 at 1 ms, 3 s) [J]. Its
residual is the channel storage's quadrature of the waves in transit, whose last step
before a sample is not recorded yet: extended linearly from the last recorded wave to the
current one it measured 1.02e-5 J on both paths (2.56e-6 J at 0.5 ms: second order), held
constant it measured 2.89e-5 J; 1.5e-5 J lies between them."""


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_the_storage_extends_the_last_step_linearly(backend):
    tr = planar(**CONSTANT).simulate("wave", t_final=3.0, method="rk4", dt=1e-3,
                                     backend=backend)
    assert tr.info["backend"] == backend
    assert float(np.abs(tr.power_balance_residual()).max()) < WAVE_BALANCE_1MS_J
