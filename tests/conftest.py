"""Session fixtures: every model is loaded once per test session (STYLE §6)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from coopreach.model.planar import END_POINT_FRAME, PLANAR_ARMS, PlanarArmParameters
from coopreach.system.arm import Arm, load_arm
from coopreach.system.dual_arm import DualArm

PLANAR_NAMES = ("planar_2link_a", "planar_2link_b", "planar_4link")
"""The built-in planar arms of SPEC §2."""

PANDA_LOCKED_FINGERS = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
"""Panda's finger joints, locked closed: the arm keeps its 7 revolute joints."""

SHOULDER_OFFSET = 0.15
"""Half the shoulder distance of seed 001's humanlike scenario (SPEC §4) [m]."""


_ARMS: dict[str, Arm] = {}


def cached_arm(name: str) -> Arm:
    """Load ``name`` (a planar arm or ``"panda"``) once per session, base at the origin."""
    if name not in _ARMS:
        if name == "panda":
            _ARMS[name] = load_arm("panda", "panda_hand", locked_joints=PANDA_LOCKED_FINGERS)
        else:
            _ARMS[name] = load_arm(name, END_POINT_FRAME)
    return _ARMS[name]


@pytest.fixture(scope="session", params=PLANAR_NAMES)
def planar_arm(request: pytest.FixtureRequest) -> Arm:
    """Each built-in planar arm, base at the world origin, end point ``end_point``."""
    return cached_arm(request.param)


@pytest.fixture(scope="session", params=[n for n in PLANAR_NAMES if PLANAR_ARMS[n].n == 2])
def two_link_arm(request: pytest.FixtureRequest) -> Arm:
    """The two-link planar arms (A and B), for the textbook 2x2 closed forms."""
    return cached_arm(request.param)


@pytest.fixture(scope="session", params=[*PLANAR_NAMES, "panda"])
def serial_arm(request: pytest.FixtureRequest) -> Arm:
    """Every arm the identities are checked on: the three planar arms and the Panda."""
    return cached_arm(request.param)


@pytest.fixture(scope="session")
def planar_params(planar_arm: Arm) -> PlanarArmParameters:
    """The SPEC §2 parameters of :func:`planar_arm` (lengths, masses, inertias)."""
    return PLANAR_ARMS[planar_arm.robot.name]


@pytest.fixture(scope="session")
def panda_arm() -> Arm:
    """Franka Panda from example-robot-data, fingers locked, end point ``panda_hand``."""
    return cached_arm("panda")


@pytest.fixture(scope="session")
def planar_dual_arm() -> DualArm:
    """Two copies of planar_2link_b at the shoulders (0, -0.15) and (0, +0.15) (SPEC §4)."""
    left = load_arm("planar_2link_b", END_POINT_FRAME, name="left",
                    base_placement=(0.0, -SHOULDER_OFFSET, 0.0))
    right = load_arm("planar_2link_b", END_POINT_FRAME, name="right",
                     base_placement=(0.0, SHOULDER_OFFSET, 0.0))
    return DualArm.from_arms(left, right)


YOURDFPY_DETOUR = math.pi / 2
"""Offset of the intermediate configuration in :func:`yourdfpy_fk` [rad]."""


@pytest.fixture(scope="session")
def yourdfpy_fk():
    """Forward kinematics by yourdfpy: ``fk(urdf_path, cfg, frame) -> (4, 4)`` in the root frame.

    Each URDF is loaded once (no meshes, no collision scene). trimesh's scene graph skips the
    update of an edge whose new transform is within 1e-8 of the stored one, so a joint moved
    by less than ~1e-8 rad keeps its old transform. The configuration is therefore set in two
    steps, via ``cfg + pi/2``: the last step always moves every joint by pi/2, so it is always
    applied.
    """
    yourdfpy = pytest.importorskip("yourdfpy")
    cache: dict[Path, object] = {}

    def fk(path: str | Path, cfg: dict[str, float], frame: str):
        key = Path(path).resolve()
        if key not in cache:
            cache[key] = yourdfpy.URDF.load(
                str(key), load_meshes=False, build_collision_scene_graph=False,
                load_collision_meshes=False,
            )
        urdf = cache[key]
        urdf.update_cfg({j: x + YOURDFPY_DETOUR for j, x in cfg.items()})
        urdf.update_cfg(dict(cfg))
        return np.array(urdf.get_transform(frame, urdf.base_link))

    return fk


@pytest.fixture(scope="session")
def yourdfpy_load():
    """Load a URDF file into yourdfpy (no meshes): for reading its links and joints."""
    yourdfpy = pytest.importorskip("yourdfpy")

    def load(path: str | Path):
        return yourdfpy.URDF.load(str(path), load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)

    return load


@pytest.fixture
def record_property(request: pytest.FixtureRequest):
    """pytest's ``record_property``, with numpy scalars stored as Python numbers.

    With ``-n`` (pytest-xdist) a test's report, properties included, travels from the worker
    to the controller through execnet, which serialises built-in types only.
    """

    def record(name: str, value: object) -> None:
        if isinstance(value, np.generic):
            value = value.item()
        elif isinstance(value, np.ndarray):
            value = value.tolist()
        request.node.user_properties.append((name, value))

    return record
