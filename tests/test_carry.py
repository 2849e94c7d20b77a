"""Carrying together (coopreach.carry, SPEC §6.4): the closed chain's physics, the cooperative
terms' contract, the statics of a hold, tracking, and the bad-input errors."""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest
from term_contract import check_dissipation, check_gradient, check_power_balance, check_split

from coopreach import carry, scenarios
from coopreach.carry import (
    AbsoluteSpringDamper,
    BaumgarteGains,
    CarriedObject,
    ClosedChain,
    HandOrientation,
    ObjectGravityCompensation,
    RelativeSpringDamper,
    Squeeze,
    static_hand_forces,
)
from coopreach.exceptions import CoopreachError, GraspError, ScenarioError
from coopreach.sim import simulate_carry

DRIFT_MAX = 1e-6
"""The issue's bound on the constraint drift over 10 s [m] (measured 8.1e-12 with the
Lie-group RK4 at 1 ms and Baumgarte ω = 20 rad/s; 6.8e-9 with the old second-order step)."""
ENERGY_RTOL = 1e-7
"""Energy-balance residual relative to the storage's scale: RK4 at 1 ms errs by ~(ω dt)⁴ per
unit time on the fastest mode (ω ~ 40 rad/s: ~3e-6 per second of stored energy, mostly
cancelling); measured 7.5e-10 of V on the bar and 1.3e-10 on the box (5e-9 and 1e-9 with
the old second-order step)."""
CONSTRAINT_POWER_MAX = 1e-5
"""|λᵀ J_c v| [W] along a run: J_c v is held at the Baumgarte-corrected drift rate and λ is
O(10) N, so ~3.5e-10 W measured (1.4e-7 W with the old second-order step)."""
STATICS_ATOL = 1e-9
"""Hand forces against the analytic statics [N]: the proximal solver's accuracy (1e-12 in
acceleration units) times masses O(1) kg, with margin for the Jacobian solve."""
STORAGE_RISE = 1e-10
"""Largest storage increase between samples [J]: round-off of V ~ 3 J summed over ~20 terms."""
TRACK_ERROR = 1e-4
"""Object position error at the end of the 10 s bar run [m] (measured ~1e-14)."""
SQUEEZE_ERROR = 1e-4
"""Internal force error at the end of the 10 s bar run [N] (measured ~3e-14)."""


@pytest.fixture(scope="module")
def bar():
    return scenarios.get("planar2-shoulders-carry")


@pytest.fixture(scope="module")
def bar_run(bar):
    """The bar scenario over the issue's 10 s."""
    return bar.simulate(t_final=10.0)


# ---- the object record ------------------------------------------------------------------
def test_bar_and_box_inertias():
    b = CarriedObject.bar(0.3, 0.5, radius=0.015)
    np.testing.assert_allclose(np.diag(b.inertia), [0.5 * (3 * 0.015**2 + 0.09) / 12,
                                                    0.25 * 0.015**2, 0.5 * (3 * 0.015**2
                                                                           + 0.09) / 12])
    assert b.grasp_distance == pytest.approx(0.3)
    box = CarriedObject.box((0.1, 0.2, 0.3), 1.2)
    np.testing.assert_allclose(np.diag(box.inertia),
                               1.2 / 12 * np.array([0.13, 0.10, 0.05]))
    assert box.grasp_left[1] == pytest.approx(0.1)


@pytest.mark.parametrize("mass", [0.0, -1.0, float("nan")])
def test_object_without_mass_is_refused(mass):
    with pytest.raises(GraspError, match=r"object 'bar' has mass .* expected a finite mass > 0"):
        CarriedObject.bar(0.3, mass)


def test_non_psd_inertia_is_refused():
    I_bad = np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(GraspError, match=r"inertia is not positive semi-definite \(eigenvalues"):
        CarriedObject("slab", 1.0, I_bad, [0, -0.1, 0], [0, 0.1, 0])
    with pytest.raises(GraspError, match="inertia must be symmetric"):
        CarriedObject("slab", 1.0, np.triu(np.ones((3, 3))), [0, -0.1, 0], [0, 0.1, 0])


def test_asymmetric_grasp_points_are_refused():
    with pytest.raises(GraspError, match="not symmetric about the centre of mass"):
        CarriedObject("slab", 1.0, np.eye(3), [0, -0.1, 0], [0, 0.2, 0])
    assert issubclass(GraspError, CoopreachError) and issubclass(GraspError, ValueError)


def test_grasp_inconsistent_with_object_size_is_refused(bar):
    longer = CarriedObject.bar(0.40, 0.5)
    with pytest.raises(GraspError, match=r"hands are 0\.300000 m apart .* grasp points of 'bar' "
                                         r"are 0\.400000 m apart: the constraint cannot be met"):
        ClosedChain.grasp(bar.system, longer, bar.q0_arms(bar.system), plane=bar.plane)


def test_box_off_its_grasp_axis_is_refused():
    sc = scenarios.get("panda-pair-carry")
    tilted = pin.utils.rotate("z", 0.3)
    with pytest.raises(GraspError, match="do not lie along the grasp axis"):
        ClosedChain.grasp(sc.system, sc.obj, sc.q0_arms(sc.system), object_rotation=tilted)


def test_unknown_carry_scenario_lists_the_registered():
    with pytest.raises(ScenarioError, match=r"no scenario 'bar'; registered: \[.*'planar2-shou"):
        scenarios.get("bar")


# ---- Pinocchio's constraint dynamics ------------------------------------------------------
def test_pinocchio_api_is_detected_and_gains_applied(bar):
    api = carry.constraint_api()
    assert api.version >= (3, 4)
    gains = BaumgarteGains.critical(20.0)
    assert (gains.Kp, gains.Kd) == (400.0, 40.0)
    assert bar.chain.baumgarte_gains_set == ((400.0, 40.0), (400.0, 40.0))


def test_constraint_dynamics_satisfies_the_equations(bar):
    """M a + h = τ + J_cᵀ λ and J_c a + J̇_c v = 0 at a moving state on the constraint."""
    chain, q0 = bar.chain_and_start
    rng = np.random.default_rng(3)
    # a velocity on the constraint: project a random v onto ker J_c
    chain.acceleration(q0, np.zeros(chain.nv), np.zeros(chain.nv_arms))
    Jc = chain.constraint_jacobian()
    N = np.eye(chain.nv) - np.linalg.pinv(Jc) @ Jc
    v = N @ rng.standard_normal(chain.nv)
    tau = rng.standard_normal(chain.nv_arms)
    a = chain.acceleration(q0, v, tau)
    M = pin.crba(chain.model, chain.data, q0)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(chain.model, chain.data, q0, v)
    full_tau = np.concatenate([tau, np.zeros(chain.nv - chain.nv_arms)])
    np.testing.assert_allclose(M @ a + h, full_tau + Jc.T @ chain.lam, atol=1e-9)
    # J_c a + J̇_c v = 0 by central differences of J_c v along the motion
    eps = 1e-6
    def Jv(qq):
        chain.acceleration(qq, v, tau)
        return chain.constraint_jacobian() @ v
    dJv = (Jv(chain.integrate(q0, eps * v)) - Jv(chain.integrate(q0, -eps * v))) / (2 * eps)
    chain.acceleration(q0, v, tau)
    np.testing.assert_allclose(Jc @ a + dJv, 0.0, atol=1e-6)


def test_baumgarte_pulls_a_violated_constraint_back(bar):
    """A 1 mm violation decays at the stated gains (ω = 20 rad/s: ~e^{-20 t} (1 + 20 t))."""
    chain, q0 = bar.chain_and_start
    q = q0.copy()
    q[chain.nq_arms] += 1e-3  # shift the bar along the plane's x: both pins open by 1 mm
    traj = simulate_carry(chain, bar.closed_loop(), q, np.zeros(chain.nv), 0.5,
                                dt_out=0.05)
    assert traj.drift_m[0] == pytest.approx(1e-3, rel=1e-9)
    assert traj.drift_m[-1] < 1e-3 * np.exp(-20 * 0.5) * (1 + 20 * 0.5) * 1.5


# ---- statics of a hold --------------------------------------------------------------------
@pytest.mark.parametrize("name", scenarios.names("carry"))
def test_static_hold_forces_equal_the_statics(name):
    """At the grasp with the target where the object is: rest, and each hand carries half
    the weight plus ± the squeeze along the line between the hands, no moment."""
    sc = scenarios.get(name)
    chain, q0 = sc.chain_and_start
    hold = scenarios.get(name, x_d=chain.object_placement(q0).translation[: sc.system.task_dim])
    loop = hold.closed_loop()
    qa = q0[: chain.nq_arms]
    tau = loop.torques(0.0, qa, np.zeros(chain.nv_arms))
    a = chain.acceleration(q0, np.zeros(chain.nv), tau)
    np.testing.assert_allclose(a, 0.0, atol=1e-8)
    fl, fr = chain.hand_forces_world(q0)
    xl, xr = sc.system.end_points(qa)
    u = (xr - xl) / np.linalg.norm(xr - xl)
    el, er = static_hand_forces(sc.obj.mass, chain.gravity, u, sc.gains.squeeze)
    np.testing.assert_allclose(fl[:3], el, atol=STATICS_ATOL)
    np.testing.assert_allclose(fr[:3], er, atol=STATICS_ATOL)
    np.testing.assert_allclose(fl[3:], 0.0, atol=STATICS_ATOL)
    np.testing.assert_allclose(fr[3:], 0.0, atol=STATICS_ATOL)
    # the planar bar: ½ m g = 2.4525 N up on each hand, ±5 N along the bar
    if name == "planar2-shoulders-carry":
        np.testing.assert_allclose(fl[:3], [0.0, 5.0, 0.25 * 9.81], atol=STATICS_ATOL)


# ---- a run --------------------------------------------------------------------------------
@pytest.mark.slow
def test_bar_run_keeps_the_constraints_and_the_energy_balance(bar_run):
    m = bar_run.metrics()
    assert m["constraint_drift_max_m"] <= DRIFT_MAX
    scale = max(1.0, float(np.abs(bar_run.storage).max()))
    assert m["energy_balance_residual_J"] <= ENERGY_RTOL * scale
    assert m["constraint_power_max_W"] <= CONSTRAINT_POWER_MAX
    assert float(np.diff(bar_run.storage).max()) <= STORAGE_RISE


@pytest.mark.slow
def test_bar_reaches_its_target_and_the_squeeze_tracks(bar_run):
    m = bar_run.metrics()
    assert m["object_final_error_m"] <= TRACK_ERROR
    assert m["internal_force_error_final_N"] <= SQUEEZE_ERROR
    assert bar_run.t[-1] == pytest.approx(10.0)
    assert {"constraint_drift_max_m", "object_final_error_m", "energy_balance_residual_J",
            "internal_force_error_final_N"} <= set(m)


@pytest.mark.parametrize("name", scenarios.names("carry"))
def test_short_run_of_every_scenario(name):
    """0.3 s: constraints kept, energy balanced, storage never rises, the object moves."""
    traj = scenarios.get(name).simulate(t_final=0.3, dt_out=0.05)
    m = traj.metrics()
    assert m["constraint_drift_max_m"] <= DRIFT_MAX
    assert m["energy_balance_residual_over_V"] <= ENERGY_RTOL
    assert float(np.diff(traj.storage).max()) <= STORAGE_RISE
    assert traj.object_error()[-1] < traj.object_error()[0]


# ---- the cooperative terms keep the Term contract (on free arms) ---------------------------
TERMS = (AbsoluteSpringDamper, RelativeSpringDamper, Squeeze, ObjectGravityCompensation,
         HandOrientation)


@pytest.mark.parametrize("cls", TERMS, ids=lambda c: c.kind)
def test_cooperative_terms_keep_the_term_contract(cls):
    system = scenarios.get("panda-pair-carry").system
    term = cls.example(system)
    rng = np.random.default_rng(7)
    check_split(system, term, rng)
    check_gradient(system, term, rng)
    check_dissipation(system, term, rng)


@pytest.mark.slow
@pytest.mark.parametrize("cls", TERMS, ids=lambda c: c.kind)
def test_cooperative_terms_power_balance(cls):
    system = scenarios.get("panda-pair-carry").system
    check_power_balance(system, cls.example(system), np.random.default_rng(11))


# ---- the command line ---------------------------------------------------------------------
def test_cli_runs_a_carrying_scenario(tmp_path, capsys):
    import json

    from coopreach.cli import main

    assert main(["run", "planar2-shoulders-carry", "--t-final", "0.2", "--out", str(tmp_path),
                 "--no-plots"]) == 0
    summary = json.loads((tmp_path / "planar2-shoulders-carry" / "summary.json").read_text())
    for key in ("constraint_drift_max_m", "object_final_error_m", "energy_balance_residual_J",
                "internal_force_error_final_N"):
        assert np.isfinite(summary[key]), key
    assert main(["run", "planar2-shoulders-carry", "--coupling", "mirror", "--out",
                 str(tmp_path / "x")]) == 2
    assert "takes no --coupling" in capsys.readouterr().err
    main(["list"])
    assert "talos-carry" in capsys.readouterr().out


# ---- the report's "Carrying together" section -----------------------------------------------
def test_statics_error_of_every_hold_is_round_off():
    for name in scenarios.names("carry"):
        assert scenarios.get(name).hold_statics_error() <= STATICS_ATOL, name


def test_reproduce_writes_the_carrying_section(tmp_path):
    """A short carrying section alone (no reaching experiment): table, plots linked, json."""
    import json

    from coopreach.studies import report

    pytest.importorskip("matplotlib")
    assert report.planned_carries() == scenarios.names("carry")  # reproduce runs them all
    assert report.planned_carries(experiments=()) == []
    name = "planar2-shoulders-carry"
    path = report.reproduce(tmp_path, t_final=0.2, experiments=(), carrying=(name,))
    text = path.read_text()
    section = text.split("## Carrying together", 1)[1].split("## Notes", 1)[0]
    (header,) = [line for line in section.splitlines() if line.startswith("| scenario |")]
    assert header == "| scenario | " + " | ".join(c[0] for c in report.CARRY_COLUMNS) + " |"
    (row,) = [line for line in section.splitlines() if line.startswith(f"| `{name}` |")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    summary = json.loads((tmp_path / "report.json").read_text())["carrying"][name]
    assert float(cells[1]) == pytest.approx(summary["constraint_drift_max_m"], rel=0.06)
    assert summary["constraint_drift_max_m"] <= DRIFT_MAX
    assert summary["statics_error_hold_N"] <= STATICS_ATOL
    assert cells[6] == "not within the run"  # 0.2 s: the bar has not settled to 1 mm yet
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", section)
    assert len(links) == 3 and all((tmp_path / link).is_file() for link in links)
    assert json.loads((tmp_path / name / "summary.json").read_text())["scenario"] == name


COUPLED_RTOL = 1e-7
"""Energy balance with a synchronisation coupling on top, relative to the storage: the same
integration error as the bare carry (RK4 at 1 ms), the coupling's storage and dissipation
being two more terms of the balance."""


@pytest.mark.parametrize("coupling", ["spring", "damper"])
def test_a_synchronisation_coupling_on_top_keeps_the_balance(bar, coupling):
    """SPEC §3.2's couplings on the carrying arms (the mirror map S = −I of seed 001's
    shoulders): a spring on e = q_L − S q_R or a damper on ė, with the chain's storage."""
    from coopreach.terms import CouplingDamper, CouplingSpring

    n = bar.system.left.nv
    S = -np.ones(n)
    K = 2.0 * np.eye(n)
    term = (CouplingSpring(S, K, K.copy()) if coupling == "spring"
            else CouplingDamper(S, 0.3 * K, 0.3 * K))
    run = bar.simulate(t_final=2.0, extra=[term])
    m = run.metrics()
    scale = max(1.0, float(np.abs(run.storage).max()))
    assert m["energy_balance_residual_J"] <= COUPLED_RTOL * scale
    assert float(np.diff(run.storage).max()) <= STORAGE_RISE
    assert m["constraint_drift_max_m"] <= DRIFT_MAX
