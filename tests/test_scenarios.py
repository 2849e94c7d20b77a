"""The scenario registry (dm_control suite style): a contract every scenario meets with every
coupling, the registry's errors, and the decks' numbers (SPEC §4)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from coopreach import ScenarioError, Trajectory, check_mirror_map, scenarios
from coopreach.system.arm import check_reachable

T_SHORT = 0.5
"""Duration of the contract runs [s]: 51 samples, long enough for every coupling to act."""
ENERGY_RTOL = 1e-9
"""Storage rise between samples and power-balance residual, relative to V(0): the largest
measured ratio over all scenarios × couplings (DOP853, rtol 1e-10) is 7.5e-11
(planar2-shoulders, fast 2-link B arms); 1e-9 leaves a 13× margin."""

NAMES = scenarios.names()


@pytest.fixture(scope="module")
def report(request):
    """Collects the measured figures and prints them after the module."""
    rows: list[str] = []
    yield rows
    tr = request.config.pluginmanager.get_plugin("terminalreporter")
    cap = request.config.pluginmanager.get_plugin("capturemanager")
    if tr is not None and cap is not None and rows:
        with cap.global_and_fixture_disabled():
            tr.write_line("")
            tr.write_line(f"test_scenarios.py: {T_SHORT} s contract runs (DOP853, rtol 1e-10)")
            for row in rows:
                tr.write_line("  " + row)


@pytest.mark.parametrize("coupling", scenarios.COUPLINGS)
@pytest.mark.parametrize("name", NAMES)
def test_scenario_contract(name, coupling, report):
    """A short run is deterministic (two fresh scenario objects give bitwise-equal runs),
    finite, correctly shaped, and its storage never increases."""
    runs = [scenarios.get(name).simulate(coupling, t_final=T_SHORT) for _ in range(2)]
    a, b = runs
    assert isinstance(a, Trajectory)
    for key, arr in a.arrays().items():
        np.testing.assert_array_equal(arr, getattr(b, key), err_msg=key)
    assert a.info == b.info
    sc = scenarios.get(name)
    n, k = sc.system.left.nv, sc.system.task_dim
    N = round(T_SHORT / 0.01) + 1
    assert a.q_left.shape == a.q_right.shape == a.v_left.shape == a.tau_left.shape == (N, n)
    assert a.x_left.shape == a.x_right.shape == (N, k)
    assert a.x_d.shape == (k,)
    assert a.storage.shape == a.dissipation.shape == (N,)
    for key, arr in a.arrays().items():
        assert np.all(np.isfinite(arr)), key
    V0 = float(a.storage[0])
    rise = float(np.diff(a.storage).max())
    residual = float(np.abs(a.power_balance_residual()).max())
    report.append(f"{name:30s} {coupling:8s} V0={V0:8.4g} J  max dV={rise:+.2e} J  "
                  f"max|residual|={residual:.2e} J ({residual / V0:.1e} V0)  "
                  f"evals={a.info['n_evaluations']}")
    assert rise <= ENERGY_RTOL * V0
    assert residual <= ENERGY_RTOL * V0
    assert a.info["scenario"] == name and a.info["coupling_label"] == coupling
    assert a.info["proof_applies"] is True
    np.testing.assert_array_equal(a.q[0], sc.q0())
    np.testing.assert_array_equal(a.x_d, sc.x_d)


@pytest.mark.parametrize("name", NAMES)
def test_scenario_is_well_formed(name):
    """Description and source name the deck; the mirror map passes the kinematic check;
    the target is reachable by both arms; the default coupling is a known label."""
    sc = scenarios.get(name)
    assert sc.name == name
    assert re.search(r"seed 00[01]", sc.source), sc.source
    assert sc.description and sc.arms
    assert sc.default_coupling in scenarios.COUPLINGS
    assert sc.t_final > 0
    S = check_mirror_map(sc.system, sc.sign_map)
    np.testing.assert_array_equal(sc.checked_sign_map, S)
    for arm in (sc.system.left, sc.system.right):
        check_reachable(arm, sc.x_d)
    assert sc.q0().shape == (sc.system.nq,)


def test_planar_scenarios_cite_their_decks():
    """Seed 000: the shared base; seed 001: the four shoulder scenarios."""
    assert scenarios.get("planar2-shared-base").source.startswith("seed 000")
    for name in ("planar2-shoulders", "planar2-shoulders-heavy-left", "planar4-shoulders",
                 "planar4-shoulders-heavy-left"):
        assert scenarios.get(name).source.startswith("seed 001"), name
        assert "shoulders" in scenarios.get(name).description


def test_registry_errors():
    """A duplicate name, an unknown name (the message lists the registered ones) and an
    unknown coupling label raise ScenarioError."""
    with pytest.raises(ScenarioError, match=r"scenario 'planar2-shared-base' is registered "
                                            r"twice; pick another name"):
        scenarios.register("planar2-shared-base")(scenarios.decks.planar2_shared_base)
    assert scenarios.names() == NAMES  # the failed registration changed nothing
    with pytest.raises(ScenarioError, match=r"no scenario 'nope'; registered: \['planar2-shared-"
                                            r"base', 'planar2-shoulders', .*\]") as info:
        scenarios.get("nope")
    for name in NAMES:
        assert repr(name) in str(info.value)
    sc = scenarios.get("planar2-shared-base")
    with pytest.raises(ScenarioError, match=r"no coupling 'magnet'; couplings: \['none', "
                                            r"'joint', 'mirror', 'velocity', 'output', 'wave'\]"):
        sc.closed_loop("magnet")
    with pytest.raises(ScenarioError, match=r"no coupling 'magnet'"):
        sc.simulate("magnet", t_final=0.1)
    assert isinstance(info.value, LookupError)  # ScenarioError is also a LookupError


def test_get_with_overrides():
    """get(name, **fields) replaces fields; the registry's scenario is unchanged."""
    sc = scenarios.get("planar2-shared-base", t_final=1.0, lam=0.25)
    assert (sc.t_final, sc.lam) == (1.0, 0.25)
    np.testing.assert_array_equal(sc.closed_loop("mirror").coupling.K_c, np.diag([10.0, 10.0]))
    assert scenarios.get("planar2-shared-base").t_final == 60.0
    assert len(sc.simulate()) == 101  # the overridden 1 s at dt_out = 0.01 s


# ---- the decks' numbers (SPEC §4) -----------------------------------------------------------
def test_seed000_setting():
    """Seed 000: K_p = diag(40, 40), K_d = diag(4, 1), λ = 0.5 (K_c = diag(20, 20)), x_d =
    (0.3, 0), q0 = (−90°, 0°) / (80°, 0°) with end points (0, −0.4) and (0.07, 0.39), 60 s."""
    sc = scenarios.get("planar2-shared-base")
    loop = sc.closed_loop()
    assert sc.default_coupling == "mirror" and sc.t_final == 60.0
    law = loop.laws[0]
    np.testing.assert_array_equal(law.Kp, np.diag([40.0, 40.0]))
    np.testing.assert_array_equal(law.Kd, np.diag([4.0, 1.0]))
    np.testing.assert_array_equal(law.x_d, [0.3, 0.0])
    np.testing.assert_array_equal(loop.coupling.K_c, np.diag([20.0, 20.0]))
    np.testing.assert_array_equal(loop.coupling.sign_map, [-1.0, -1.0])
    xl, xr = sc.system.end_points(sc.q0())
    np.testing.assert_allclose(xl, [0.0, -0.4], atol=1e-15)  # fk round-off
    np.testing.assert_allclose(xr, [0.0695, 0.3939], atol=1e-4)  # the deck's 2 digits: ±5e-3
    np.testing.assert_allclose(xr, [0.07, 0.39], atol=5e-3)
    assert sc.closed_loop("joint").coupling.sign_map.tolist() == [1.0, 1.0]


@pytest.mark.parametrize("name, n, x_d, heavy", [
    ("planar2-shoulders", 2, 0.40, 1.0), ("planar2-shoulders-heavy-left", 2, 0.40, 5.0),
    ("planar4-shoulders", 4, 0.45, 1.0), ("planar4-shoulders-heavy-left", 4, 0.45, 2.0)])
def test_seed001_settings(name, n, x_d, heavy):
    """Seed 001: shoulders at y = ∓0.15 m, K_p = 100 I, velocity coupling, λ = 0.5, Λ = 5,
    20 s, mirror start postures; the heavy left arm's M is heavy × the right arm's."""
    sc = scenarios.get(name)
    assert sc.default_coupling == "velocity" and sc.t_final == 20.0
    assert (sc.lam, sc.Lambda) == (0.5, 5.0)
    np.testing.assert_array_equal(sc.x_d, [x_d, 0.0])
    np.testing.assert_array_equal(np.asarray(sc.Kp), 100.0 * np.eye(2))
    np.testing.assert_array_equal(sc.q0_left, -np.asarray(sc.q0_right))
    system = sc.system
    xl, xr = system.end_points(system.join(np.zeros(n), np.zeros(n), "q"))
    np.testing.assert_allclose(xl[1], -0.15, atol=1e-15)  # stretched along +x from the shoulder
    np.testing.assert_allclose(xr[1], +0.15, atol=1e-15)
    loop = sc.closed_loop()
    np.testing.assert_allclose(loop.coupling.K_c, 0.5 * loop.laws[0].Kd, rtol=1e-15)  # D_c
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, n)
    M = system.mass_matrix(system.join(-q, q, "q"))
    ML, MR = M[system.v_slices[0], system.v_slices[0]], M[system.v_slices[1], system.v_slices[1]]
    # M depends on cos of the relative angles only, so M_L(−q) = heavy · M_R(q) exactly
    np.testing.assert_allclose(ML, heavy * MR, rtol=1e-12)  # round-off
    np.testing.assert_allclose(system.left.mass_matrix(-q), heavy * system.right.mass_matrix(q),
                               rtol=1e-12)
