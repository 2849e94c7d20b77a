"""Sampled-data control and plant friction (SPEC §6.2, §7): the digital controller, its
driver and energy audit, the exact sampled oracle against simulation, and the parameters.

The oracle: a unit inertia with a spring k held at period T_s and physical damping b is
unstable below the exact b* (spectral radius of the one-period map = 1) and stable above;
the simulator, running the linear-1dof-pair scenario uncoupled with controller K_d = 0 and
the plant's viscous damping b, must grow at 0.8 b* and decay at 1.2 b*.
"""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import ClosedLoop, scenarios
from coopreach.exceptions import DimensionError, GainError, OptionError
from coopreach.sampled import (
    Encoders,
    SampledController,
    damping_threshold,
    sampled_map,
    spectral_radius,
)
from coopreach.scenarios import settings
from coopreach.sim import simulate_sampled
from coopreach.terms import (
    COULOMB_SMOOTHING,
    JointCoulombFriction,
    JointSpring,
    JointViscousFriction,
    friction_coefficients,
    plant_friction_terms,
)

MAP_ATOL = 1e-9
"""Driver vs the exact one-period map: RK4 at h = T_s/4 on ω = 10 rad/s errs by
~(ω h)⁴ ω t/120 ≈ 1e-11 of the amplitude per second; 1e-9 rad over 10 s leaves margin."""
AUDIT_RTOL = 1e-7
"""V + D − V(0) − E relative to max V: the same RK4 stages integrate D and E, so the residual
is RK4's energy error, ~(ω h)⁴/120 per radian of motion at ω h = 0.025 (h = T_s/4): ≈ 3e-9
per radian, ~100 radians in 10 s (measured 5e-8 of max V = 4.6 J)."""
ORACLE_CASES = [  # (k [N·m/rad], T_s [s], computation delay, t_final [s], dt_out [s])
    (100.0, 0.01, False, 10.0, 0.01),
    (400.0, 0.005, False, 5.0, 0.01),
    (1000.0, 0.002, False, 5.0, 0.01),
    (10.0, 0.05, False, 20.0, 0.05),
    (100.0, 0.01, True, 4.0, 0.01),
]


@pytest.fixture(scope="module")
def pair():
    return scenarios.get("linear-1dof-pair")


def _pair(**overrides):
    return scenarios.get("linear-1dof-pair", **overrides)


def _unit_loop(system, k, b):
    """Two uncoupled unit inertias: held spring k (controller), viscous b (plant)."""
    return ClosedLoop(system, [JointSpring(i, np.eye(1) * k, np.zeros(1)) for i in (0, 1)]
                      + [JointViscousFriction(i, np.array([b])) for i in (0, 1)])


# ---- the oracle ------------------------------------------------------------------------------
def test_threshold_is_close_to_colgates_bound():
    for k, T in ((10.0, 0.01), (100.0, 0.01), (1000.0, 0.001), (1e4, 0.001)):
        B = damping_threshold(k, T)
        assert B.stable_above
        assert spectral_radius(k, B.b_star, T) == pytest.approx(1.0, abs=1e-12)
        # b* ≈ k T/2 (1 − k T²/12): below Colgate's passivity bound, within k T²/12
        assert 1 - k * T * T / 12 * 1.01 < B.ratio < 1.0
        assert spectral_radius(k, 0.0, T) > 1.0
    delayed = damping_threshold(100.0, 0.01, computation_delay=True)
    assert 2.9 < delayed.ratio < 3.0


def test_driver_follows_the_exact_sampled_map(pair):
    k, T, b = 100.0, 0.01, 0.3
    loop = _unit_loop(pair.system, k, b)
    traj = simulate_sampled(loop, pair.q0(), np.zeros(2), 10.0, rate_hz=1 / T, dt=T / 4)
    F = sampled_map(k, b, T)
    x = np.array([pair.q0()[0], 0.0])
    for i in range(len(traj.t)):
        np.testing.assert_allclose([traj.q_left[i, 0], traj.v_left[i, 0]], x, atol=MAP_ATOL)
        x = F @ x
    info = traj.info
    assert info["power_balance_with_injection_max_J"] <= AUDIT_RTOL * traj.storage.max()
    assert info["storage_largest_rise_J"] > 0 and info["sampled_injected_work_J"] > 0


@pytest.mark.parametrize("k, T, delay, t_final, dt_out", ORACLE_CASES)
def test_simulation_agrees_with_the_exact_threshold(pair, k, T, delay, t_final, dt_out):
    b_star = damping_threshold(k, T, delay).b_star
    window = int(round(2 * 2 * np.pi / np.sqrt(k) / dt_out))  # two oscillation periods
    growth = {}
    for factor in (0.8, 1.2):
        sc = _pair(Kp=k, Kd=0.0, lam=0.0, joint_damping=factor * b_star, rate_hz=1 / T,
                   computation_delay=delay)
        traj = sc.simulate("none", t_final, dt_out=dt_out, dt=min(T / 4, 2.5e-3))
        V = traj.storage
        growth[factor] = float(V[-window:].mean() / V[:window].mean())
        assert traj.info["power_balance_with_injection_max_J"] <= AUDIT_RTOL * V.max()
    assert growth[0.8] > 1.2 and growth[1.2] < 1 / 1.2, growth


# ---- the sampled controller ------------------------------------------------------------------
def test_hold_delay_encoders_and_filter(pair):
    loop = _unit_loop(pair.system, 10.0, 1.0)
    c = SampledController(loop, 0.01)
    assert [t.kind for t in c.terms] == ["joint_spring", "joint_spring"]  # no plant terms
    tau = c.step(0.0, np.array([0.1, -0.2]), np.zeros(2))
    np.testing.assert_allclose(tau, [-1.0, 2.0])
    d = SampledController(loop, 0.01, computation_delay=True)
    np.testing.assert_allclose(d.step(0.0, np.array([0.1, -0.2]), np.zeros(2)), 0.0)
    np.testing.assert_allclose(d.step(0.01, np.array([0.0, 0.0]), np.zeros(2)), [-1.0, 2.0])
    enc = Encoders(resolution=1e-3)
    q_m, _ = enc.read(np.array([0.12345, -0.0004]), np.zeros(2))
    np.testing.assert_allclose(q_m, [0.123, -0.0], atol=1e-15)
    noisy = [Encoders(noise=1e-3, seed=3).read(np.zeros(2), np.zeros(2))[0] for _ in range(2)]
    np.testing.assert_array_equal(*noisy)
    assert np.abs(noisy[0]).max() > 0
    # a ramp q = 0.5 t: the filtered difference converges to 0.5 rad/s
    f = SampledController(loop, 0.001, velocity_filter_hz=50.0)
    for j in range(200):
        f.step(j * 0.001, np.full(2, 0.5 * j * 0.001))
    np.testing.assert_allclose(f.v_estimate, 0.5, rtol=1e-6)
    with pytest.raises(OptionError, match="pass v_measured"):
        c.step(0.0, np.zeros(2))
    with pytest.raises(OptionError, match=r"encoder noise σ \[rad\] must be a finite number >= 0"):
        Encoders(noise=-1.0)


# ---- plant friction --------------------------------------------------------------------------
def test_friction_from_the_urdf_and_overrides():
    panda = scenarios.get("panda-pair").system
    b_l, b_r = friction_coefficients(panda, "urdf", "damping")
    np.testing.assert_allclose(b_l, 0.003)  # panda's <dynamics damping="0.003">
    np.testing.assert_allclose(b_r, 0.003)
    assert friction_coefficients(panda, "urdf", "friction")[0].max() == 0.0
    terms = plant_friction_terms(panda, "urdf", "urdf")
    assert [t.kind for t in terms] == ["joint_viscous_friction"] * 2  # no Coulomb: all zero
    pl = scenarios.get("linear-1dof-pair").system
    assert [c.tolist() for c in friction_coefficients(pl, [0.1, 0.2], "friction")] == [[0.1],
                                                                                       [0.2]]
    with pytest.raises(DimensionError, match=r"joint_friction has 3 entries, but the arms "
                                             r"have 1 joints each \(2 in all\)"):
        friction_coefficients(pl, [1.0, 2.0, 3.0], "friction")
    with pytest.raises(GainError, match="must be >= 0"):
        friction_coefficients(pl, -1.0, "damping")
    with pytest.raises(OptionError, match="joint_damping 'mujoco' is unknown"):
        friction_coefficients(pl, "mujoco", "damping")
    t = JointCoulombFriction.create(pl, 0, [2.0])
    assert t.eps == COULOMB_SMOOTHING


def test_defaults_unchanged_and_friction_balances(pair):
    assert pair.joint_damping is None and pair.rate_hz == 0.0
    plain = pair.closed_loop()
    assert not any(t.plant for t in plain.terms)
    sc = _pair(joint_damping=0.5, joint_friction=0.2)
    loop = sc.closed_loop()
    assert [t.kind for t in loop.terms if t.plant] == ["joint_viscous_friction"] * 2 + [
        "joint_coulomb_friction"] * 2
    traj = sc.simulate(t_final=2.0)
    # both frictions compile (a linear block, a tanh block): nothing keeps the run on Python
    from coopreach.sim import available
    assert "python_only_terms" not in traj.info
    assert traj.info["backend"] == ("compiled" if available() else "python")
    assert np.abs(traj.power_balance_residual()).max() <= 1e-9 * traj.storage[0]


def test_zero_controller_damping_needs_plant_damping(pair):
    with pytest.raises(GainError, match="Kd"):
        _pair(Kd=0.0).closed_loop()
    sc = _pair(Kd=0.0, joint_damping=1.0)
    assert sc.closed_loop() is not None


# ---- parameters and errors -------------------------------------------------------------------
def test_parameters_configure_a_sampled_run(pair):
    given = settings.parse_assignments(["rate_hz=500", "computation_delay=true",
                                        "encoder_resolution_rad=1e-4", "encoder_noise_rad=1e-5",
                                        "velocity_filter_hz=100", "joint_damping=urdf",
                                        "joint_friction=[0.1, 0.2]"])
    settings.check_together(list(given), pair)
    sc, _, _ = settings.configure(pair, given)
    assert (sc.rate_hz, sc.computation_delay, sc.joint_damping, sc.joint_friction) == (
        500.0, True, "urdf", [0.1, 0.2])
    traj = sc.simulate("none", 0.1, dt_out=0.01)
    assert traj.info["sampled"] and traj.info["rate_hz"] == 500.0
    assert traj.info["encoder_noise_rad"] == 1e-5


def test_bad_sampled_input_says_what_and_how(pair):
    sc = _pair(rate_hz=330.0)
    with pytest.raises(OptionError, match=r"rate_hz = 330 Hz gives T_s = 3.0303 ms, which "
                                          r"does not divide the output period dt_out = 10 ms.*"
                                          r"e\.g\. 100, 200, 500"):
        sc.simulate(t_final=1.0)
    for text in ("encoder_resolution_rad=-1e-3", "encoder_noise_rad=-1", "joint_damping=-2",
                 "rate_hz=-10"):
        with pytest.raises(OptionError, match=">= 0"):
            settings.parse_assignments([text])
    with pytest.raises(OptionError, match="runs only with rate_hz > 0"):
        settings.check_together(["encoder_noise_rad"], pair)
    with pytest.raises(OptionError, match="received method='euler'"):
        _pair(rate_hz=100.0).simulate(t_final=0.1,
                                                                       method="euler")
