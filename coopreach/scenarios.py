"""Named scenarios from the source decks, registered like dm_control's suite.

A scenario is a factory that returns a :class:`Scenario`: two arms, gains, a start state, a
target and a default coupling. Every scenario runs with every coupling label of
:data:`COUPLINGS`. ``names()`` lists them, ``get(name)`` builds one; registering a name twice
is an error.

>>> from coopreach import scenarios
>>> sc = scenarios.get("planar2-shared-base")
>>> traj = sc.simulate(t_final=1.0)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from ._checks import Vector, check_vector
from .arm import load_arm
from .closed_loop import ClosedLoop
from .controllers import TaskSpaceReaching
from .couplings import make_coupling
from .dual_arm import DualArm, MirrorPlane
from .exceptions import ScenarioError
from .mirror import check_mirror_map
from .simulation import simulate
from .trajectory import Trajectory

COUPLINGS = ("none", "joint", "mirror", "velocity", "output")
"""Coupling labels: none; joint spring (S = +I); mirror spring (the scenario's mirror map S);
velocity and output couplings with the mirror map (the decks' symmetric synchronisation)."""

_REGISTRY: dict[str, Callable[[], Scenario]] = {}
_SYSTEMS: dict[tuple[Any, ...], DualArm] = {}
_SYSTEM_CACHE_SIZE = 64
"""Built systems kept for reuse: sweeps build thousands of scenarios over a few arms."""


def register(name: str) -> Callable[[Callable[[], Scenario]], Callable[[], Scenario]]:
    """Decorator registering a scenario factory under ``name``.

    Raises
    ------
    ScenarioError
        If ``name`` is already registered.
    """

    def deco(factory: Callable[[], Scenario]) -> Callable[[], Scenario]:
        if name in _REGISTRY:
            raise ScenarioError(f"scenario {name!r} is registered twice; pick another name")
        _REGISTRY[name] = factory
        return factory

    return deco


def names() -> list[str]:
    """Registered scenario names, in registration order."""
    _load_plugins()
    return list(_REGISTRY)


def get(name: str, **overrides: Any) -> Scenario:
    """Build the scenario ``name``; keyword arguments replace its fields.

    Raises
    ------
    ScenarioError
        Unknown name (the message lists the registered ones).
    """
    _load_plugins()
    if name not in _REGISTRY:
        raise ScenarioError(f"no scenario {name!r}; registered: {list(_REGISTRY)}")
    sc = _REGISTRY[name]()
    return replace(sc, **overrides) if overrides else sc


def _load_plugins() -> None:
    """Import modules that register further scenarios (the real robots)."""
    try:
        from . import robot_scenarios  # noqa: F401
    except ImportError as exc:  # pragma: no cover - only when the module is absent
        if "robot_scenarios" not in str(exc):
            raise


@dataclass(frozen=True, eq=False)
class Scenario:
    """A cooperative-reaching experiment: arms, gains, start state, target, coupling.

    Attributes
    ----------
    name, description, source : str
        Registry name, one-line description, source deck.
    build_system : callable
        ``(with_visuals: bool) -> DualArm``, the two arms at unit mass scale.
    x_d : ndarray, shape (k,)
        Target, world frame [m].
    Kp : ndarray, shape (k, k)
        Task stiffness of both arms [N/m].
    Kd : ndarray, shape (n, n)
        Joint damping of both arms [N·m·s/rad].
    lam : float
        Coupling gain λ_LR = λ_RL.
    Lambda : float
        Λ of the output coupling [1/s].
    mirror_map : ndarray, shape (n,)
        S of the mirror, velocity and output couplings.
    q0_left, q0_right : ndarray, shape (n,)
        Start postures [rad]; both arms start at rest.
    default_coupling : str
        One of :data:`COUPLINGS`.
    t_final : float
        Default duration [s].
    left_mass_scale, right_mass_scale : float
        Factors on every link's mass and inertia.
    """

    name: str
    description: str
    source: str
    arms: str
    build_system: Callable[[bool], DualArm]
    x_d: Vector
    Kp: Any
    Kd: Any
    q0_left: Vector
    q0_right: Vector
    lam: float = 0.5
    Lambda: float = 5.0
    mirror_map: Any = -1.0
    default_coupling: str = "mirror"
    t_final: float = 20.0
    left_mass_scale: float = 1.0
    right_mass_scale: float = 1.0
    Kp_right: Any = None
    Kd_right: Any = None
    extra: dict[str, Any] = field(default_factory=dict)

    @cached_property
    def system(self) -> DualArm:
        """The two arms in one world (built once per arms and mass scales, then shared)."""
        key = (self.name, getattr(self.build_system, "cache_key", id(self.build_system)),
               self.left_mass_scale, self.right_mass_scale)
        if key not in _SYSTEMS:
            if len(_SYSTEMS) >= _SYSTEM_CACHE_SIZE:
                _SYSTEMS.pop(next(iter(_SYSTEMS)))
            _SYSTEMS[key] = self._scaled(self.build_system(False))
        return _SYSTEMS[key]

    def viewer_system(self) -> DualArm:
        """The two arms with their visual geometry loaded (for the meshcat viewer)."""
        system = self.system
        return system if system.visual_model is not None else self._scaled(
            self.build_system(True))

    def _scaled(self, system: DualArm) -> DualArm:
        if (self.left_mass_scale, self.right_mass_scale) != (1.0, 1.0):
            system = system.scaled(self.left_mass_scale, self.right_mass_scale)
        return system

    @cached_property
    def sign_map(self) -> Vector:
        """The mirror map S, checked against the kinematics (see :mod:`coopreach.mirror`)."""
        return check_mirror_map(self.system, self.mirror_map)

    def q0(self) -> Vector:
        """Stacked start configuration [rad]."""
        n = self.system.left.nq
        return self.system.join(check_vector(self.q0_left, n, "q0_left"),
                                check_vector(self.q0_right, n, "q0_right"), "q")

    def closed_loop(self, coupling: str | None = None, enforce_theorem: bool = True
                    ) -> ClosedLoop:
        """The closed loop with the coupling label ``coupling`` (default: the scenario's)."""
        label = coupling or self.default_coupling
        if label not in COUPLINGS:
            raise ScenarioError(f"no coupling {label!r}; couplings: {list(COUPLINGS)}")
        system = self.system
        k, n = system.task_dim, system.left.nv
        law_l = TaskSpaceReaching.create(self.Kp, self.Kd, self.x_d, n, k)
        law_r = TaskSpaceReaching.create(self.Kp if self.Kp_right is None else self.Kp_right,
                                         self.Kd if self.Kd_right is None else self.Kd_right,
                                         self.x_d, system.right.nv, k)
        kind = {"none": "none", "joint": "spring", "mirror": "spring", "velocity": "velocity",
                "output": "output"}[label]
        S = 1.0 if label == "joint" else (self.sign_map if label != "none" else 1.0)
        cpl = make_coupling(kind, law_l, law_r, self.lam, None, S, self.Lambda, enforce_theorem)
        return ClosedLoop(system, law_l, law_r, cpl)

    def run_info(self, coupling: str | None = None) -> dict[str, Any]:
        """Metadata of a run with ``coupling``, stored in ``Trajectory.info``."""
        return dict(scenario=self.name, coupling_label=coupling or self.default_coupling,
                    source=self.source, left_mass_scale=self.left_mass_scale,
                    right_mass_scale=self.right_mass_scale,
                    # one yardstick for every coupling: the scenario's mirror map
                    sync_sign_map=self.sign_map)

    def simulate(self, coupling: str | None = None, t_final: float | None = None,
                 enforce_theorem: bool = True, **kwargs: Any) -> Trajectory:
        """Run the scenario; keyword arguments go to :func:`coopreach.simulate`."""
        label = coupling or self.default_coupling
        loop = self.closed_loop(label, enforce_theorem)
        info = self.run_info(label)
        info.update(kwargs.pop("info", {}))
        return simulate(loop, self.q0(), np.zeros(self.system.nv),
                        self.t_final if t_final is None else t_final, info=info, **kwargs)


# --------------------------------------------------------------------------------------
# Seed 000 and seed 001 (SPEC §4)
# --------------------------------------------------------------------------------------
X_AXIS = MirrorPlane(point=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))
"""The mirror line of the planar pairs: the world x axis (normal along y)."""


def _planar_pair(arm: str, y_left: float, y_right: float) -> Callable[[bool], DualArm]:
    def build(with_visuals: bool = True) -> DualArm:  # primitives: cheap, always loaded
        left = load_arm(arm, "end_point", name="left", base_placement=[0.0, y_left, 0.0],
                        with_visuals=True)
        right = load_arm(arm, "end_point", name="right", base_placement=[0.0, y_right, 0.0],
                         with_visuals=True)
        return DualArm.from_arms(left, right, X_AXIS)

    build.cache_key = ("planar", arm, y_left, y_right)  # type: ignore[attr-defined]
    return build


@register("planar2-shared-base")
def planar2_shared_base() -> Scenario:
    """Seed 000: two 2-link arms A on one base, mirror spring coupling."""
    return Scenario(
        name="planar2-shared-base",
        description="two 2-link arms on one base reach (0.3, 0) m; mirror spring coupling",
        source="seed 000 (Cooperative Reaching Control for Dual-manipulators)",
        arms="2 x planar 2-link A",
        build_system=_planar_pair("planar_2link_a", 0.0, 0.0),
        x_d=np.array([0.3, 0.0]),
        Kp=np.diag([40.0, 40.0]),
        Kd=np.diag([4.0, 1.0]),
        q0_left=np.radians([-90.0, 0.0]),
        q0_right=np.radians([80.0, 0.0]),
        lam=0.5,
        default_coupling="mirror",
        t_final=60.0,
    )


def _shoulders(name: str, arm: str, n_links: int, heavy: float) -> Scenario:
    two = n_links == 2
    q0_right = np.radians([120.0, -120.0] if two else [120.0, -120.0, -15.0, -15.0])
    what = "non-redundant 2-link arms B" if two else "redundant 4-link arms"
    desc = f"humanlike shoulders at y = -/+0.15 m, {what} reach ({0.40 if two else 0.45}, 0) m"
    if heavy != 1.0:
        desc += f"; left arm x{heavy:g} heavier"
    return Scenario(
        name=name,
        description=desc + "; velocity coupling",
        source="seed 001 (Cooperative reaching control for bimanual robotic system)",
        arms=f"2 x planar {'2-link B' if two else '4-link'}",
        build_system=_planar_pair(arm, -0.15, 0.15),
        x_d=np.array([0.40 if two else 0.45, 0.0]),
        Kp=100.0 * np.eye(2),
        Kd=np.diag([1.5, 0.6] if two else [1.5, 0.6, 0.05, 0.01]),
        q0_left=-q0_right,
        q0_right=q0_right,
        lam=0.5,
        Lambda=5.0,
        default_coupling="velocity",
        t_final=20.0,
        left_mass_scale=heavy,
    )


@register("planar2-shoulders")
def planar2_shoulders() -> Scenario:
    """Seed 001, non-redundant pair with equal arms."""
    return _shoulders("planar2-shoulders", "planar_2link_b", 2, 1.0)


@register("planar2-shoulders-heavy-left")
def planar2_shoulders_heavy_left() -> Scenario:
    """Seed 001, non-redundant pair, left arm five times heavier."""
    return _shoulders("planar2-shoulders-heavy-left", "planar_2link_b", 2, 5.0)


@register("planar4-shoulders")
def planar4_shoulders() -> Scenario:
    """Seed 001, redundant 4-link pair with equal arms."""
    return _shoulders("planar4-shoulders", "planar_4link", 4, 1.0)


@register("planar4-shoulders-heavy-left")
def planar4_shoulders_heavy_left() -> Scenario:
    """Seed 001, redundant 4-link pair, left arm twice as heavy."""
    return _shoulders("planar4-shoulders-heavy-left", "planar_4link", 4, 2.0)
