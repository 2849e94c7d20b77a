"""The sampled controller on the compiled engine, and torque clipping (SPEC §6.2 (a)).

The engine's ``SampledRun`` (coopreach/_native/sampled.cpp) repeats the Python driver's
arithmetic in the same order: the encoders' noise is drawn from the same seeded numpy
stream and added in C++, the quantisation rounds half to even as numpy does, the filter,
delay, clip and hold are the same element-wise operations, RK4 the same stages. What differs
is round-off only: the engine sums the linear terms into one block and runs Pinocchio's C++
templates rather than its Python bindings (ABA, Jacobians, gravity). So both paths agree to
round-off, measured ~1e-15 rad; :data:`SAME` leaves margin. (A reading within round-off of
a half step δ/2 could round the other way: with δ = 1e-5 rad that needs a 1e-16 coincidence,
never seen.)
"""

from __future__ import annotations

import numpy as np
import pytest
from test_sampled import AUDIT_RTOL, ORACLE_CASES

from coopreach import scenarios
from coopreach.cli import main
from coopreach.exceptions import GainError, OptionError, SimulationDiverged
from coopreach.sampled import (
    Encoders,
    SampledController,
    check_effort_covers_gravity,
    damping_threshold,
)
from coopreach.sim import compiled, simulate_sampled
from coopreach.system.arm import Arm
from coopreach.trajectory import load_trajectory

pytestmark = pytest.mark.skipif(not compiled.available(), reason="no compiled engine")

SAME = 1e-10
"""Compiled vs Python [rad, rad/s, m, N·m, J]: the same arithmetic up to round-off."""
AUDIT = ("sampled_injected_work_J", "sampled_injected_work_max_J", "storage_largest_rise_J",
         "power_balance_with_injection_max_J")
PANDA_LIMITS = np.tile([5.0, 40.0, 5.0, 30.0, 1.5, 4.0, 0.8], 2)
"""Effort limits [N·m] that bind on panda-pair's reach (its URDF's 87/12 N·m never do) and
stay above gravity's need along it (max |g| 26, 4.9, 22.7, 2.0, 2.7 N·m on joints 2-6)."""


def _run(sc, t_final, rate, backend, effort=None, **kw):
    loop = sc.closed_loop()
    c = SampledController(loop, 1.0 / rate, computation_delay=True, velocity_filter_hz=50.0,
                          effort_limit=effort)
    enc = Encoders(resolution=1e-5, noise=1e-5, seed=11)
    return simulate_sampled(loop, sc.q0(), np.zeros(sc.system.nv), t_final, controller=c,
                            encoders=enc, backend=backend, sign_map=sc.checked_sign_map, **kw)


@pytest.mark.parametrize("name, t_final, effort", [
    ("planar2-shared-base", 1.0, None), ("panda-pair", 0.2, PANDA_LIMITS)])
@pytest.mark.parametrize("rate", [1000.0, 100.0])
def test_compiled_and_python_sampled_runs_agree(name, t_final, effort, rate):
    sc = scenarios.get(name)
    py, cc = (_run(sc, t_final, rate, b, effort) for b in ("python", "compiled"))
    assert (py.info["backend"], cc.info["backend"]) == ("python", "compiled")
    for a in ("q", "v_left", "v_right", "tau_left", "tau_right", "x_left", "x_right",
              "storage", "dissipation"):
        np.testing.assert_allclose(getattr(cc, a), getattr(py, a), rtol=0, atol=SAME,
                                   err_msg=a)
    for key in AUDIT:
        assert cc.info[key] == pytest.approx(py.info[key], abs=SAME), key
    assert cc.info["controller_steps"] == py.info["controller_steps"] == round(
        t_final * rate) + 1
    if effort is not None:
        assert cc.info["clipped_fraction"] == py.info["clipped_fraction"] > 0
        assert cc.info["clipped_joints"] == py.info["clipped_joints"]


def test_compiled_path_reports_progress_callback_and_divergence():
    sc = scenarios.get("planar2-shared-base")
    ref = _run(sc, 0.5, 1000.0, "python")
    seen, reached = [], []
    cc = _run(sc, 0.5, 1000.0, "compiled", callback=lambda t, q, v: seen.append((t, q)),
              progress=reached.append, dt_out=0.05)
    assert cc.info["backend"] == "compiled" and len(seen) == len(cc.t) == 11
    for (t, q), i in zip(seen, range(0, 51, 5), strict=True):
        assert t == pytest.approx(ref.t[i])
        np.testing.assert_allclose(q, ref.q[i], atol=SAME)
    assert reached[-1] == pytest.approx(0.5)
    # auto with a callback stays on Python, as coopreach.simulate does
    assert _run(sc, 0.1, 1000.0, "auto", callback=lambda *a: None).info["backend"] == "python"
    # a stiff held spring at 10 Hz without damping diverges at the same period on both paths
    pair = scenarios.get("linear-1dof-pair", Kp=1e4, Kd=0.0, lam=0.0, joint_damping=1e-3)
    loop = pair.closed_loop("none")
    bad = {}
    for backend in ("python", "compiled"):
        with pytest.raises(SimulationDiverged) as info:
            simulate_sampled(loop, pair.q0(), np.zeros(2), 20.0, rate_hz=10.0, dt_out=0.1, dt=0.01,
                             backend=backend)
        bad[backend] = info.value
    assert bad["python"].t == bad["compiled"].t
    assert len(bad["python"].partial.t) == len(bad["compiled"].partial.t)


def test_python_only_plant_terms_stay_on_python_and_say_so():
    """A plant term without a compiled form (a user's, here) keeps the run on Python."""
    from dataclasses import dataclass

    from coopreach.sim import simulate_sampled
    from coopreach.terms import Term
    from coopreach.terms.base import stacked

    @dataclass(frozen=True, eq=False)
    class UserFriction(Term):
        b: float = 0.5
        kind = "user_friction"
        plant = True
        part = "left"

        def dissipative(self, s):
            return stacked(s.system, 0, -self.b * s.v_of(0))

        def dissipation(self, s):
            return self.b * float(s.v_of(0) @ s.v_of(0))

    sc = scenarios.get("linear-1dof-pair", joint_damping=0.5, rate_hz=100.0)
    loop = sc.closed_loop("none").with_terms(UserFriction())
    run = dict(rate_hz=100.0, dt_out=0.01)
    traj = simulate_sampled(loop, sc.q0(), np.zeros(2), 0.1, **run)
    assert traj.info["backend"] == "python"
    assert traj.info["python_only_terms"] == ["user_friction(left)"]
    with pytest.raises(OptionError, match=r"cannot run this sampled simulation: the terms "
                                          r"\['user_friction\(left\)'\].*backend='python'"):
        simulate_sampled(loop, sc.q0(), np.zeros(2), 0.1, backend="compiled", **run)
    coulomb = scenarios.get("linear-1dof-pair", joint_damping=0.5, joint_friction=0.2,
                            rate_hz=100.0)
    assert coulomb.simulate("none", 0.1).info["backend"] == "compiled"  # a tanh block


@pytest.mark.parametrize("k, T, delay, t_final, dt_out", ORACLE_CASES)
def test_compiled_path_agrees_with_the_exact_threshold(k, T, delay, t_final, dt_out):
    b_star = damping_threshold(k, T, delay).b_star
    window = int(round(2 * 2 * np.pi / np.sqrt(k) / dt_out))  # two oscillation periods
    growth = {}
    for factor in (0.8, 1.2):
        sc = scenarios.get("linear-1dof-pair", Kp=k, Kd=0.0, lam=0.0,
                           joint_damping=factor * b_star, rate_hz=1 / T,
                           computation_delay=delay)
        traj = sc.simulate("none", t_final, dt_out=dt_out, dt=min(T / 4, 2.5e-3),
                           backend="compiled")
        assert traj.info["backend"] == "compiled"
        V = traj.storage
        growth[factor] = float(V[-window:].mean() / V[:window].mean())
        assert traj.info["power_balance_with_injection_max_J"] <= AUDIT_RTOL * V.max()
    assert growth[0.8] > 1.2 and growth[1.2] < 1 / 1.2, growth


# ---- torque clipping -------------------------------------------------------------------------
def test_clipping_bounds_the_held_torque_and_the_reach_still_converges(tmp_path):
    sc = scenarios.get("panda-pair")
    loop = sc.closed_loop()
    c = SampledController(loop, 1e-3, effort_limit=PANDA_LIMITS)
    traj = simulate_sampled(loop, sc.q0(), np.zeros(sc.system.nv), 10.0, controller=c,
                            sign_map=sc.checked_sign_map)
    assert traj.info["backend"] == "compiled"
    tau = np.hstack([traj.tau_left, traj.tau_right])  # no plant terms: the held torque
    assert np.all(np.abs(tau) <= PANDA_LIMITS)
    assert np.isclose(np.abs(tau).max(axis=0), PANDA_LIMITS).any()  # it did bind
    assert 0 < traj.info["clipped_fraction"] < 1
    assert "left/panda_joint3" in traj.info["clipped_joints"]
    assert traj.info["clipped_samples"] == round(traj.info["clipped_fraction"] * 10001)
    m = traj.metrics()
    assert m["final_error_left_m"] < 1e-3 and m["final_error_right_m"] < 1e-3
    saved = load_trajectory(traj.save(tmp_path / "clip.npz"))
    assert saved.info["clipped_joints"] == traj.info["clipped_joints"]
    # the step itself: clipped joint by joint, counted
    c.reset()
    held = c.step(0.0, sc.q0() + 0.5, np.full(sc.system.nv, 3.0))
    assert np.all(np.abs(held) <= PANDA_LIMITS) and c.clipped_samples == 1


def test_saturate_clip_at_the_urdf_limits_converges():
    sc = scenarios.get("panda-pair", rate_hz=1000.0, saturate="clip")
    traj = sc.simulate(t_final=10.0)
    assert traj.info["backend"] == "compiled"
    assert traj.info["effort_limit_Nm"] == [87.0] * 4 + [12.0] * 3 + [87.0] * 4 + [12.0] * 3
    assert traj.info["clipped_fraction"] == 0.0  # the URDF's limits are far above the need
    m = traj.metrics()
    assert m["final_error_left_m"] < 1e-3 and m["final_error_right_m"] < 1e-3


def test_limits_below_gravity_are_refused(monkeypatch):
    sc = scenarios.get("panda-pair", rate_hz=1000.0, saturate="clip")
    system = sc.system
    urdf = system.join(system.left.effort_limit, system.right.effort_limit, "v")
    with pytest.raises(GainError, match=r"saturation below gravity's need: joint "
                                        r"left/panda_joint4 needs \|g\| = 22.34 N·m at the "
                                        r"start posture, above its effort limit τ_max = 17.4 "
                                        r"N·m.*use saturate=none"):
        check_effort_covers_gravity(system, 0.2 * urdf, {"the start posture": sc.q0()})
    monkeypatch.setattr(Arm, "effort_limit", property(
        lambda arm: 0.2 * np.array(arm.model.effortLimit, dtype=float)))
    with pytest.raises(GainError, match="saturation below gravity's need: joint "):
        sc.simulate(t_final=0.01)
    monkeypatch.setattr(Arm, "effort_limit", property(
        lambda arm: 0.33 * np.array(arm.model.effortLimit, dtype=float)))
    with pytest.raises(GainError, match=r"panda_joint2 needs \|g\| = 3\d.\d+ N·m at the "
                                        r"target posture"):
        sc.simulate(t_final=0.01)
    with pytest.raises(OptionError, match=r"effort_limit must be 14 finite numbers > 0"):
        SampledController(sc.closed_loop(), 1e-3, effort_limit=np.zeros(14))


def test_saturate_on_the_command_line(tmp_path, capsys):
    assert main(["run", "panda-pair", "--set", "rate_hz=1000", "--set", "saturate=clip",
                 "--t-final", "0.5", "--no-plots", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "set: rate_hz=1000.0, saturate=clip" in out and "clipped_fraction" in out
    assert main(["run", "panda-pair", "--set", "saturate=bogus", "--no-plots", "--out",
                 str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "saturate 'bogus'" in err
    assert err.endswith("is unknown; saturations: none, clip, spring")
    # clipping is a drive's, so it needs a digital controller (spring saturation does not)
    assert main(["run", "panda-pair", "--set", "saturate=clip", "--no-plots", "--out",
                 str(tmp_path / "bad2")]) == 2
    assert "saturate=clip clips the command of a digital controller" in capsys.readouterr().err
