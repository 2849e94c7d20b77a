"""MuJoCo as a second plant: the same URDF and the same sampled controller, another engine.

Tolerances, with their reasons:

- kinematics and dynamics (M, C v + g, every body's placement): both engines run exact
  rigid-body algorithms in double precision on the same numbers, so they differ by
  round-off, measured ≤ 2e-15 relative (14 joints); :data:`ROUNDOFF` = 1e-12 leaves ~500x.
  mujoco 3.2 is not enough: its compiler diagonalises each URDF inertia tensor to ~6e-7
  relative (3e-8 in M), hence ``minversion="4.1"``.
- runs: both plants take classical RK4 steps of h with the same held torque on the same
  ODE, so they do not differ by O(h⁴): they compute the same discrete map, up to round-off
  in the accelerations (ABA against MuJoCo's CRB + LDLᵀ) carried along 1,000 steps,
  measured ≤ 3.4e-15 rad and ≤ 1.9e-15 m at h = 1, 0.5 and 0.25 ms for every robot and
  coupling, independent of h. :data:`AGREE` = 1e-13 (rad, m) leaves 30x, and lies below
  each plant's own joint error at h = 0.5 ms (|q_h − q_h/2| = 3e-13 to 1e-11 rad, 16x less
  at each halving: test_each_plant_is_fourth_order_and_they_agree_far_below_it), so a
  plant stepping with another scheme or step would fail it; the URDF's 0.003 N·m·s/rad
  damping on the Panda pair moves the hands 1.5e-4 m in 0.5 s (the issue's 1.7e-4 m).
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from coopreach import scenarios
from coopreach.exceptions import GainError, ModelError, OptionalDependencyError, OptionError
from coopreach.robots import catalogue as robots
from coopreach.scenarios.registry import COUPLINGS, DELAYED_COUPLINGS
from coopreach.sim import simulate_sampled

mujoco = pytest.importorskip("mujoco", minversion="4.1")
from coopreach.sim import mujoco_plant as mp  # noqa: E402  (after the skip)

ROBOT_SCENARIOS = ("talos-arms", "baxter-arms", "panda-pair")
RATE_HZ = 1000.0
"""A robot's control rate: T_s = 1 ms."""
H = 5e-4
"""Inner RK4 step [s], two a period: the stiffest loop (a Panda's wrist under K_d) needs
h ≲ 1e-3 s (coopreach.sim.sampled.INNER_STEP)."""
T_FINAL = 0.5
"""Half a second: 500 controller calls, 1,000 steps; the arms move 0.1-0.3 m."""
ROUNDOFF = 1e-12
AGREE = 1e-13


def _run_both(sc, coupling: str, dt: float = H, plant=None):
    """(coopreach's run, MuJoCo's run) of one controller object, each from a reset."""
    loop = sc.closed_loop(coupling)
    controller = sc.sampled_controller(loop)
    kw = dict(controller=controller, dt=dt, sign_map=sc.checked_sign_map)
    q0, v0 = sc.q0(), np.zeros(sc.system.nv)
    ours = simulate_sampled(loop, q0, v0, T_FINAL, **kw)
    theirs = mp.simulate_mujoco(loop, q0, v0, T_FINAL, robot=sc.robot, plant=plant, **kw)
    return ours, theirs


def _gap(a, b) -> tuple[float, float]:
    """Largest joint [rad] and end-point [m] differences of two runs."""
    dq = max(np.abs(a.q_left - b.q_left).max(), np.abs(a.q_right - b.q_right).max())
    dx = max(np.abs(a.x_left - b.x_left).max(), np.abs(a.x_right - b.x_right).max())
    return float(dq), float(dx)


@pytest.fixture(scope="module", params=ROBOT_SCENARIOS)
def robot_plant(request):
    sc = scenarios.get(request.param)
    return sc.system, mp.MujocoPlant(sc.system, mp.mujoco_model(sc.robot))


def test_mass_matrix_bias_and_end_points_equal_pinocchios(robot_plant):
    system, plant = robot_plant
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v = rng.uniform(-np.pi, np.pi, system.nq), rng.uniform(-2.0, 2.0, system.nv)
        M, h = system.mass_matrix(q), system.nonlinear_effects(q, v)
        assert np.abs(plant.mass_matrix(q) - M).max() <= ROUNDOFF * np.abs(M).max()
        assert np.abs(plant.bias(q, v) - h).max() <= ROUNDOFF * np.abs(h).max()
        for x_mj, x in zip(plant.end_points(q), system.end_points(q), strict=True):
            np.testing.assert_allclose(x_mj, x, rtol=0, atol=ROUNDOFF)


def test_every_body_sits_where_pinocchio_puts_its_link(robot_plant):
    """Locked joints (Talos' legs at half-sitting, non-zero) and base poses: every link."""
    system, plant = robot_plant
    model, data = system.model, system.model.createData()
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, system.nq)
    plant.end_points(q)  # MuJoCo's kinematics at q
    pin.framesForwardKinematics(model, data, q)
    names = [plant.model.body(b).name for b in range(1, plant.model.nbody)]
    checked = [n for n in names if model.existFrame(n)]
    assert len(checked) >= len(names) - 1  # all but the pair's root link
    for name in checked:
        T = data.oMf[model.getFrameId(name)]
        b = plant.model.body(name).id
        np.testing.assert_allclose(plant.data.xpos[b], T.translation, rtol=0, atol=ROUNDOFF)
        np.testing.assert_allclose(plant.data.xmat[b].reshape(3, 3), T.rotation, rtol=0,
                                   atol=ROUNDOFF)


def test_plant_options_are_coopreachs(robot_plant):
    system, plant = robot_plant
    m = plant.model
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    np.testing.assert_array_equal(m.dof_damping, 0.0)  # the URDF's <dynamics> is overwritten
    np.testing.assert_array_equal(m.dof_frictionloss, 0.0)
    np.testing.assert_array_equal(m.dof_armature[plant.map.dof], system.model.armature)
    np.testing.assert_array_equal(m.opt.gravity, system.model.gravity.linear)


@pytest.mark.parametrize("coupling", COUPLINGS)
@pytest.mark.parametrize("name", ROBOT_SCENARIOS)
def test_both_plants_agree_under_every_coupling(name, coupling):
    sc = scenarios.get(name, rate_hz=RATE_HZ)
    ours, theirs = _run_both(sc, coupling)
    dq, dx = _gap(ours, theirs)
    assert dq <= AGREE and dx <= AGREE, (dq, dx)
    moved = np.abs(ours.x_left[-1] - ours.x_left[0]).max()
    assert moved > 0.01  # the arms did move
    assert theirs.info["plant"] == "mujoco" and theirs.info["controller_steps"] == 501
    # the torques: one controller at the same states; the dissipation integrals: RK4 stages
    # against Simpson on the inner steps, both O(h⁴) (measured ≤ 7e-9 J)
    np.testing.assert_allclose(theirs.tau_left, ours.tau_left, rtol=0, atol=1e-9)
    np.testing.assert_allclose(theirs.dissipation, ours.dissipation, rtol=0, atol=1e-7)
    assert abs(theirs.info["sampled_injected_work_J"]
               - ours.info["sampled_injected_work_J"]) <= 1e-7


@pytest.mark.parametrize("coupling", DELAYED_COUPLINGS)
def test_delayed_couplings_cannot_be_sampled(coupling):
    """The wave channel reads the continuous run's past: no sampled controller, either plant."""
    sc = scenarios.get("panda-pair", rate_hz=RATE_HZ, delay_left=0.01, delay_right=0.01)
    with pytest.raises(OptionError, match="cannot run delayed terms"):
        mp.simulate_scenario(sc, coupling, t_final=T_FINAL, dt=H)


def test_each_plant_is_fourth_order_and_they_agree_far_below_it():
    """Halving h shrinks MuJoCo's step error ~16x; the engines agree far below it at every h.

    Measured on the Panda pair: |q_h − q_h/2| = 1.07e-11, 6.7e-13, 4.2e-14 rad from
    h = 1 ms (ratios 16.1, 15.9); coopreach against MuJoCo at the same h: ≤ 4.5e-16 rad.
    """
    sc = scenarios.get("panda-pair", rate_hz=RATE_HZ)
    steps = (2 * H, H, H / 2)
    runs = [mp.simulate_scenario(sc, "mirror", t_final=T_FINAL, dt=h) for h in steps]
    e_h, e_h2 = _gap(runs[0], runs[1])[0], _gap(runs[1], runs[2])[0]
    assert 12 < e_h / e_h2 < 20  # 2⁴ = 16, up to the higher-order terms
    for h in steps[:2]:
        ours, theirs = _run_both(sc, "mirror", dt=h)
        assert _gap(ours, theirs)[0] <= 1e-2 * e_h2


def test_urdf_joint_damping_agrees_and_matters():
    """The Panda pair with the URDF's 0.003 N·m·s/rad: as dof_damping, and not without it."""
    sc = scenarios.get("panda-pair", rate_hz=RATE_HZ, joint_damping="urdf")
    ours, theirs = _run_both(sc, "mirror")
    dq, dx = _gap(ours, theirs)
    assert dq <= AGREE and dx <= AGREE, (dq, dx)
    undamped = mp.MujocoPlant(sc.system, mp.mujoco_model(sc.robot))
    ours, theirs = _run_both(sc, "mirror", plant=undamped)
    assert _gap(ours, theirs)[1] > 1e5 * AGREE, _gap(ours, theirs)


def test_coulomb_friction_is_refused():
    sc = scenarios.get("panda-pair", rate_hz=RATE_HZ, joint_friction=0.1)
    with pytest.raises(OptionError, match=r"cannot represent the plant term "
                       r"joint_coulomb_friction\(left\).*joint_friction=None"):
        mp.simulate_scenario(sc, "mirror", t_final=T_FINAL, dt=H)


def test_a_missing_joint_is_named():
    spec = robots.get_robot("baxter")
    fewer = replace(spec, locked_joints=spec.locked_joints + (("left_w2", 0.0),))
    with pytest.raises(ModelError, match=r"missing in MuJoCo \['left_w2'\], not in coopreach "
                       r"\[\]; build both from the same robot record"):
        mp.JointMap.create(robots.build_dual_arm("baxter"), mp.mujoco_model(fewer))


def test_negative_damping_is_refused():
    sc = scenarios.get("panda-pair")
    with pytest.raises(GainError, match=r"must be >= 0 .*received \[-0.1, "):
        mp.MujocoPlant(sc.system, mp.mujoco_model(sc.robot), damping=np.full(14, -0.1))


def test_another_robot_or_mass_scale_is_refused():
    sc = scenarios.get("panda-pair", left_mass_scale=2.0)
    with pytest.raises(ModelError, match=r"is not the coopreach system .* M differs by"):
        mp.MujocoPlant(sc.system, mp.mujoco_model(sc.robot))


def test_scenarios_without_robot_or_rate_are_refused():
    with pytest.raises(OptionError, match="has no robot record"):
        mp.simulate_scenario(scenarios.get("planar2-shared-base", rate_hz=RATE_HZ))
    with pytest.raises(OptionError, match=r"rate_hz = 0.0; .*rate_hz > 0"):
        mp.simulate_scenario(scenarios.get("panda-pair"))


def test_a_run_needs_a_robot_or_a_plant():
    sc = scenarios.get("panda-pair", rate_hz=RATE_HZ)
    with pytest.raises(OptionError, match=r"give the robot .* or a ready MujocoPlant"):
        mp.simulate_mujoco(sc.closed_loop("mirror"), sc.q0(), np.zeros(14), T_FINAL,
                           rate_hz=RATE_HZ)


def test_without_mujoco_the_error_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(OptionalDependencyError, match=r'pip install "coopreach\[mujoco\]"'):
        mp.mujoco_model("panda_pair")
