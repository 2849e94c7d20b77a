"""The actuator and joint models of SPEC §6.2 the controller carries: the saturated task
spring (b), the joint-limit barrier, and motor armature.

The terms' generic contract (torque = −∇ storage by central differences, storage along
samples, power balance along a run) is tests/test_terms.py, over every registered kind. Here:
what each one promises beyond it, along runs of seed 001's planar pair.
"""

from __future__ import annotations

import numpy as np
import pytest

from coopreach import scenarios, simulate
from coopreach.exceptions import DimensionError, GainError, OptionError
from coopreach.terms import JointLimitBarrier, SaturatedTaskSpring, TaskSpring

ROUNDOFF = 1e-12
"""Relative round-off of a few products of O(1-100) numbers in double precision (1e-16 each),
with margin."""
STORAGE_RISE = 1e-9
"""Largest step-to-step rise allowed of a storage that the theorem says never increases, J,
DOP853 at the default rtol 1e-10 on V(0) ≈ 10 J (the runs below measure ≤ 1e-20)."""
BALANCE = 1e-7
"""|V + ∫D − V(0)| allowed, J: integration error at rtol 1e-10 on a storage of ~10 J, plus the
trapezoid of ∫D over the 10 ms samples; measured ≤ 2e-10 J for the saturated spring."""


@pytest.fixture(scope="module")
def shoulders():
    sc = scenarios.get("planar2-shoulders")
    return sc, sc.closed_loop()


def saturate(loop, F):
    return loop.replacing(lambda t: SaturatedTaskSpring.from_spring(t, F, loop.system)
                          if isinstance(t, TaskSpring) else t)


# ---- the saturated task spring ------------------------------------------------------------
def test_isotropic_stiffness_gives_the_norm_saturation_of_the_spec(shoulders):
    sc, loop = shoulders
    spring = SaturatedTaskSpring.create(loop.system, 0, 40.0 * np.eye(2), [0.4, 0.0], 5.0)
    rng = np.random.default_rng(0)
    for dx in rng.normal(scale=0.3, size=(200, 2)):
        f = 40.0 * dx
        expected = f * min(1.0, 5.0 / np.linalg.norm(f))
        np.testing.assert_allclose(spring.force(dx), expected, rtol=ROUNDOFF, atol=1e-14)


def test_force_never_exceeds_F_max_and_is_the_plain_spring_inside(shoulders):
    _, loop = shoulders
    Kp = np.array([[60.0, 25.0], [25.0, 20.0]])  # anisotropic, eigenvalues 72.0 and 8.0
    spring = SaturatedTaskSpring.create(loop.system, 1, Kp, [0.4, 0.0], 3.0)
    rng = np.random.default_rng(1)
    for scale in (1e-4, 1e-2, 1.0, 1e3, 1e8):
        for dx in scale * rng.normal(size=(100, 2)):
            f = spring.force(dx)
            assert np.linalg.norm(f) <= 3.0 * (1 + ROUNDOFF)
            if np.sqrt(dx @ Kp @ dx) <= spring.r0:
                np.testing.assert_allclose(f, Kp @ dx, rtol=ROUNDOFF)


def circulation(force, center=(0.4, 0.3), radius=0.1, n=4000):
    """∮ force · dl around a circle of ``radius`` [m] about ``center``, midpoint rule."""
    th = (np.arange(n) + 0.5) * 2 * np.pi / n
    pts = np.asarray(center) + radius * np.stack([np.cos(th), np.sin(th)], axis=1)
    tang = radius * (2 * np.pi / n) * np.stack([-np.sin(th), np.cos(th)], axis=1)
    return sum(float(force(p) @ d) for p, d in zip(pts, tang, strict=True))


def test_the_metric_saturation_has_a_storage_and_the_euclidean_one_has_none(shoulders):
    """Why the saturation is taken in the K_p metric (module docstring): around a closed loop
    outside the saturation the work of a gradient field is 0, that of the Euclidean norm
    saturation of an anisotropic K_p Δx is not. The circle (centre (0.4, 0.3) m, radius
    0.1 m) lies wholly outside both saturations (|K_p Δx| ≥ 24 N > 2 N there)."""
    _, loop = shoulders
    Kp = np.diag([80.0, 10.0])
    ours = SaturatedTaskSpring.create(loop.system, 0, Kp, [0.4, 0.0], 2.0)

    def euclid(dx):
        f = Kp @ dx
        return f * min(1.0, 2.0 / np.linalg.norm(f))

    # the midpoint rule on a smooth periodic integrand is spectrally accurate: 1e-9 J is round-off
    assert abs(circulation(ours.force)) < 1e-9
    assert abs(circulation(euclid)) > 1e-3  # measured 0.0133 J, 10¹⁴ times the round-off


def test_saturated_run_keeps_its_storage_and_still_reaches_the_target(shoulders):
    sc, loop = shoulders
    x0 = loop.end_points(sc.q0())
    f0 = min(np.linalg.norm(t.Kp @ (x0[t.side] - t.x_d)) for t in loop.terms
             if isinstance(t, TaskSpring))
    F = 0.25 * f0  # saturated from the start (the initial spring force is 47 N)
    traj = simulate(saturate(loop, F), sc.q0(), np.zeros(sc.system.nv), 20.0)
    assert np.max(np.diff(traj.storage)) < STORAGE_RISE
    assert np.abs(traj.power_balance_residual()).max() < BALANCE
    # 1e-6 m: the run settles to 1 mm in 2.2 s and decays exponentially after (measured 4e-15)
    assert traj.final_reach_error("left") < 1e-6 and traj.final_reach_error("right") < 1e-6
    from coopreach.sim import available
    assert traj.info["backend"] == ("compiled" if available() else "python")
    # the spring's force along the run: J_i⁺ is not needed, recompute it from the samples
    spring = next(t for t in saturate(loop, F).terms if isinstance(t, SaturatedTaskSpring))
    forces = [np.linalg.norm(spring.force(x - spring.x_d)) for x in traj.x_left]
    assert max(forces) <= F * (1 + ROUNDOFF) and max(forces) > 0.99 * F


def test_saturated_spring_rejects_bad_force_bounds(shoulders):
    _, loop = shoulders
    for bad in (0.0, -1.0, np.nan, np.inf, "x"):
        with pytest.raises(DimensionError, match="task_force_max F_max"):
            SaturatedTaskSpring.create(loop.system, 0, 10.0, [0.4, 0.0], bad)


# ---- the joint-limit barrier --------------------------------------------------------------
def test_barrier_potential_closed_form_and_its_approach_bound(shoulders):
    _, loop = shoulders
    b = JointLimitBarrier.create(loop.system, 0, 10.0, 0.2, lower=[-3.0, -3.0],
                                 upper=[1.0, 3.0])
    q = np.zeros(loop.system.nq)
    q[loop.system.q_slices[0]] = [0.9, 0.0]  # d = 0.1 = δ/2 into the upper band of joint 0
    s = loop.state(0.0, q, np.zeros(loop.system.nv))
    assert b.storage(s) == pytest.approx(10.0 * 0.2**2 / 4, rel=ROUNDOFF)  # P(δ/2) = k δ²/4
    # the bound d*: P(d*) = V0 exactly
    for V0 in (1e-3, 0.1, 10.0, 1e4):
        d = b.closest_approach(V0)[0]
        assert 0 < d < 0.2
        assert 0.5 * 10.0 * d * d * 0.2 / (0.2 - d) == pytest.approx(V0, rel=1e-9)
    q[loop.system.q_slices[0]] = [1.0, 0.0]  # at the limit: no storage
    assert np.isnan(b.storage(loop.state(0.0, q, np.zeros(loop.system.nv))))


def test_barrier_keeps_a_joint_inside_a_limit_the_motion_would_cross(shoulders):
    """Seed 001's left shoulder moves from −2.09 to −0.34 rad; a limit at −1.0 rad is crossed
    without the barrier and never reached with it (penetration ≤ d* from V(0))."""
    sc, loop = shoulders
    upper = np.array([-1.0, 3.0])
    barrier = JointLimitBarrier.create(loop.system, 0, 50.0, 0.3, lower=[-3.0, -3.0],
                                       upper=upper)
    free = simulate(loop, sc.q0(), np.zeros(sc.system.nv), 5.0)
    assert free.q_left[:, 0].max() > upper[0]
    traj = simulate(loop.with_terms(barrier), sc.q0(), np.zeros(sc.system.nv), 5.0)
    d_max = np.max(traj.q_left[:, 0] - (upper[0] - 0.3))
    assert 0 < d_max <= barrier.closest_approach(traj.storage[0])[0] < 0.3
    assert traj.q_left[:, 0].max() < upper[0]
    assert np.max(np.diff(traj.storage)) < STORAGE_RISE
    assert np.abs(traj.power_balance_residual()).max() < BALANCE


def test_barrier_refuses_bad_parameters(shoulders):
    _, loop = shoulders
    with pytest.raises(OptionError, match="not wider than twice the barrier's margin"):
        JointLimitBarrier.create(loop.system, 0, 1.0, 0.5, lower=[-0.4, -3], upper=[0.4, 3])
    with pytest.raises(GainError, match="stiffness must be finite and >= 0"):
        JointLimitBarrier.create(loop.system, 0, -1.0)
    with pytest.raises(OptionError, match="joint_limit_margin"):
        JointLimitBarrier.create(loop.system, 0, 1.0, 0.0)
    with pytest.raises(DimensionError, match=r"expected \(2,\)"):
        JointLimitBarrier.create(loop.system, 0, [1.0, 2.0, 3.0])


# ---- armature -----------------------------------------------------------------------------
def test_armature_adds_to_the_inertia_diagonal_in_every_algorithm():
    sc = scenarios.get("panda-pair")
    system = sc.system
    a_l, a_r = np.linspace(0.05, 0.2, 7), np.full(7, 0.1)
    heavy = system.with_armature(a_l, a_r)
    q, rng = sc.q0(), np.random.default_rng(3)
    v, tau = rng.normal(size=14), rng.normal(size=14)
    np.testing.assert_allclose(np.diag(heavy.mass_matrix(q) - system.mass_matrix(q)),
                               np.r_[a_l, a_r], atol=1e-12)
    # ABA with armature = (M + diag(a))⁻¹ (τ − h): Pinocchio's two algorithms agree
    a = heavy.forward_dynamics(q, v, tau)
    expected = np.linalg.solve(heavy.mass_matrix(q), tau - heavy.nonlinear_effects(q, v))
    np.testing.assert_allclose(a, expected, rtol=1e-9, atol=1e-9)
    with pytest.raises(DimensionError, match="armature of the left arm"):
        system.with_armature(-a_l, a_r)
    with pytest.raises(DimensionError, match="armature of the right arm"):
        system.with_armature(a_l, np.ones(6))


COMPILED_AGREE = 1e-9
"""Compiled and Python fixed-step RK4 runs differ by summation order only: ~1e-15 per step,
grown over 500 steps of a stable loop; 1e-9 rad leaves a wide margin (measured below 1e-12)."""


def test_scenario_armature_reaches_both_engines_and_changes_the_motion():
    from dataclasses import replace

    from coopreach.sim import available
    base = scenarios.get("panda-pair")
    sc = replace(base, armature=0.2)
    assert np.allclose(np.diag(sc.system.mass_matrix(sc.q0()) - base.system.mass_matrix(sc.q0())),
                       0.2, atol=1e-12)
    runs = {b: sc.simulate(t_final=0.5, method="rk4", dt=1e-3, backend=b)
            for b in (["python", "compiled"] if available() else ["python"])}
    plain = base.simulate(t_final=0.5, method="rk4", dt=1e-3, backend="python")
    assert np.abs(runs["python"].q - plain.q).max() > 1e-3  # 0.2 kg·m² changes the motion
    if "compiled" in runs:
        assert np.abs(runs["python"].q - runs["compiled"].q).max() < COMPILED_AGREE


def test_scenario_barrier_refuses_a_start_beyond_the_limits():
    from dataclasses import replace
    base = scenarios.get("planar2-shoulders")
    sc = replace(base, joint_limit_barrier=10.0, q0_left=np.array([7.0, 0.0]))
    with pytest.raises(OptionError, match=r"joint #0 of the left arm starts at 7 rad, at or "
                                          r"beyond its limits"):
        sc.closed_loop()


def test_scenario_saturate_spring_bounds_the_force_continuous_and_sampled():
    from dataclasses import replace
    base = scenarios.get("planar2-shoulders")
    sc = replace(base, saturate="spring", task_force_max=12.0)
    loop = sc.closed_loop()
    springs = [t for t in loop.terms if isinstance(t, SaturatedTaskSpring)]
    assert len(springs) == 2 and not any(type(t) is TaskSpring for t in loop.terms)
    traj = sc.simulate(t_final=10.0)
    assert traj.final_reach_error("left") < 1e-6 and np.max(np.diff(traj.storage)) < STORAGE_RISE
    sampled = replace(sc, rate_hz=1000.0).simulate(t_final=2.0)
    assert sampled.info["sampled"]
    assert "saturated_task_spring(left, F_max=12 N)" in str(sampled.info["terms"])


@pytest.mark.parametrize(("fields", "match"), [
    (dict(saturate="spring"), "saturate=spring needs the largest spring force task_force_max"),
    (dict(task_force_max=5.0), "task_force_max = 5 N sets the saturated task spring"),
    (dict(saturate="clip"), "saturate=clip clips the command of a digital controller"),
    (dict(saturate="magnet"), "saturate 'magnet' of scenario 'planar2-shoulders' is unknown"),
])
def test_scenario_saturation_refusals(fields, match):
    from dataclasses import replace
    with pytest.raises(OptionError, match=match):
        replace(scenarios.get("planar2-shoulders"), **fields).closed_loop()


def test_saturate_spring_on_the_joint_law_is_refused():
    from dataclasses import replace
    sc = replace(scenarios.get("linear-1dof-pair"), saturate="spring", task_force_max=1.0)
    with pytest.raises(OptionError, match="saturates the task spring of the reaching law"):
        sc.closed_loop()
