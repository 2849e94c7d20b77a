"""coopreach.model.planar: SPEC §2's parameters; the committed URDFs are generated."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coopreach.model.planar import END_POINT_FRAME, ORACLE_ARMS, PLANAR_ARMS, planar_urdf
from coopreach.system.arm import load_arm

URDF_DIR = Path(__file__).resolve().parent.parent / "urdf"
"""The repository's committed URDF folder."""

# SPEC §2, copied by hand: name -> (L [m], m [kg], I [kg·m²], source).
SPEC_TABLE = {
    "planar_2link_a": ((0.2, 0.2), (12.27, 2.083), (0.1149, 0.0144), "seed 000"),
    "planar_2link_b": ((0.28, 0.28), (1.407, 1.108), (9.758e-3, 7.73e-3), "seed 001"),
    "planar_4link": (
        (0.28, 0.28, 0.095, 0.09),
        (1.407, 1.078, 0.242, 0.0255),
        (9.758e-3, 7.73e-3, 2.004e-4, 1.78e-5),
        "seed 001",
    ),
}


def test_planar_arms_are_the_spec_arms():
    """PLANAR_ARMS holds exactly the three arms of SPEC §2."""
    assert sorted(PLANAR_ARMS) == sorted(SPEC_TABLE)


@pytest.mark.parametrize("name", sorted(SPEC_TABLE))
def test_parameters_equal_spec_table(name):
    """Lengths, masses, inertias and source equal SPEC §2's table, number for number."""
    lengths, masses, inertias, source = SPEC_TABLE[name]
    params = PLANAR_ARMS[name]
    assert params.name == name
    # Exact equality: both sides are the same decimal literals parsed to float64.
    assert tuple(params.lengths) == lengths
    assert tuple(params.masses) == masses
    assert tuple(params.inertias) == inertias
    assert params.source == source
    assert params.n == len(lengths)
    assert params.reach == pytest.approx(sum(lengths), rel=1e-15)  # a sum of <= 4 floats


@pytest.mark.parametrize("name", sorted(SPEC_TABLE) + sorted(ORACLE_ARMS))
def test_committed_urdf_matches_generator(name):
    """urdf/<name>.urdf is byte-for-byte what planar_urdf writes from its parameters."""
    path = URDF_DIR / f"{name}.urdf"
    assert path.is_file(), f"{path} missing; run `python -m coopreach.model.planar`"
    assert path.read_text() == planar_urdf({**PLANAR_ARMS, **ORACLE_ARMS}[name]), (
        f"{path} is stale; run `python -m coopreach.model.planar`"
    )


@pytest.mark.parametrize("name", sorted(SPEC_TABLE))
def test_urdf_carries_the_parameters(name, yourdfpy_load):
    """The URDF places the centre of mass at mid-link and stores m and the centroidal I_zz."""
    robot = yourdfpy_load(URDF_DIR / f"{name}.urdf").robot
    lengths, masses, inertias, _ = SPEC_TABLE[name]
    links = {link.name: link for link in robot.links}
    joints = {joint.name: joint for joint in robot.joints}
    for k, (L, m, izz) in enumerate(zip(lengths, masses, inertias, strict=True), start=1):
        inertial = links[f"link{k}"].inertial
        # 1e-15: the URDF prints repr() of the float, which parses back to the same double.
        assert inertial.mass == pytest.approx(m, rel=1e-15)
        assert inertial.inertia[2, 2] == pytest.approx(izz, rel=1e-15)
        assert inertial.origin[0, 3] == pytest.approx(L / 2, rel=1e-15)
        next_joint = joints[f"joint{k + 1}"] if k < len(lengths) else joints["end_point_joint"]
        assert next_joint.origin[0, 3] == pytest.approx(L, rel=1e-15)


ORACLE_INERTIA_RTOL = 1e-15
"""0.75 + 1 · 0.5² is exact in binary; Pinocchio's CRBA adds at most one rounding [-]."""
ORACLE_END_POINT_ATOL = 1e-15
"""End point (cos q, sin q) of a 1 m link [m]: one rounding of cos and sin."""


def test_linear_1dof_is_the_spec_oracle_arm():
    """urdf/linear_1dof.urdf (SPEC §7): one revolute joint about z, M = [[1]] kg·m² and g = 0
    at any q, and the end point 1 m along the link."""
    arm = load_arm(URDF_DIR / "linear_1dof.urdf", END_POINT_FRAME)
    assert (arm.nq, arm.nv) == (1, 1)
    for q in np.linspace(-np.pi, np.pi, 9):
        np.testing.assert_allclose(arm.mass_matrix([q]), [[1.0]], rtol=ORACLE_INERTIA_RTOL)
        assert np.all(arm.gravity([q]) == 0.0)  # gravity along -z, motion in the xy plane
        np.testing.assert_allclose(arm.end_point([q])[:2], [np.cos(q), np.sin(q)],
                                   atol=ORACLE_END_POINT_ATOL)
    assert "linear_1dof" not in PLANAR_ARMS  # the decks' built-in arms stay SPEC §2's three
