"""The scenario record and its registry, like dm_control's suite.

A scenario is a factory that returns a :class:`Scenario`: two arms, gains, a start state, a
target and a default coupling. Every scenario runs with every coupling label of
:data:`COUPLINGS`. ``names()`` lists them, ``get(name)`` builds one; registering a name twice
is an error. The scenario modules (:mod:`.decks`, :mod:`.robot_arms`) register themselves;
the package's ``__init__`` imports them.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, fields, replace
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt

from .._checks import Vector, check_vector
from ..camera import CameraRig
from ..camera.feedback import VisualFeedback
from ..camera.placement import feature_stiffness, scenario_rig
from ..closed_loop import ClosedLoop, reaching_loop
from ..codegen import use_dynamics
from ..controllers import JointRegulation
from ..couplings import make_coupling
from ..delays.profiles import DelayProfile
from ..exceptions import OptionError, ScenarioError, WrongTypeError
from ..model.mirror import check_mirror_map
from ..sampled import (
    Encoders,
    SampledController,
    check_effort_covers_gravity,
)
from ..sim import simulate, simulate_sampled
from ..system.dual_arm import DualArm
from ..terms import (
    ImageSpaceSpring,
    JointLimitBarrier,
    JointViscousFriction,
    SaturatedTaskSpring,
    TaskSpring,
    friction_coefficients,
    plant_friction_terms,
)
from ..terms.joint_limit_barrier import DEFAULT_MARGIN
from ..trajectory import Trajectory

COUPLINGS = ("none", "joint", "mirror", "velocity", "output")
"""Coupling labels: none; joint spring (S = +I); mirror spring (the scenario's mirror map S);
velocity and output couplings with the mirror map (the decks' symmetric synchronisation)."""
COUPLING_OF_LABEL = {"none": "none", "joint": "spring", "mirror": "spring",
                     "velocity": "velocity", "output": "output", "wave": "wave"}
"""The coupling kind (:func:`coopreach.make_coupling`) behind each label."""
DELAYED_COUPLINGS = ("wave",)
"""Labels that exist across a delayed channel only (set a delay > 0): the wave-variable
channel with the mirror map and impedance K_d λ; it runs fixed-step RK4."""
LAWS = ("reaching", "joint")
TARGET_IK_STEPS = 200
TARGET_IK_TOLERANCE = 1e-9
"""End-point error [m] at which :meth:`Scenario.target_posture` stops."""
TARGET_IK_DAMPING = 1e-6
"""Damping of its least-squares steps [m²] (regularises near singular postures only)."""
SATURATIONS = ("none", "clip", "spring")
"""Torque saturations (:attr:`Scenario.saturate`): none, the drive's clip (a sampled
controller's), or the saturated task spring (a controller term, continuous or sampled)."""
"""The primary laws a scenario can run."""

Gain = npt.ArrayLike
"""A gain as the laws accept it: a scalar (× I), a diagonal, or a matrix."""

_REGISTRY: dict[str, Callable[[], Any]] = {}
_TAGS: dict[str, tuple[str, ...]] = {}
TAGS = {"free": "two free arms: reaching or regulation, with a coupling (a Scenario)",
        "carry": "both hands hold one object, a closed chain (a CarryScenario)",
        "team": "N arms on a coupling graph, with delays per edge (a TeamScenario)"}
"""The kinds of scenario the one registry holds, by tag."""
_SYSTEMS: dict[tuple[Any, ...], DualArm] = {}
_SYSTEM_CACHE_SIZE = 64
"""Built systems kept for reuse: sweeps build thousands of scenarios over a few arms."""


def register(name: str, tags: tuple[str, ...] = ("free",)
             ) -> Callable[[Callable[[], Any]], Callable[[], Any]]:
    """Decorator registering a scenario factory under ``name``, with its ``tags``.

    Every scenario, of every kind, is registered here once (dm_control's suite with its
    tags): ``"free"`` for a :class:`Scenario` of two free arms, ``"carry"`` for a
    :class:`~coopreach.scenarios.carry.CarryScenario`.

    Raises
    ------
    ScenarioError
        If ``name`` is already registered, or a tag is not one of :data:`TAGS`.
    """
    unknown = [t for t in tags if t not in TAGS]
    if unknown or not tags:
        raise ScenarioError(f"scenario {name!r} has tags {tags!r}; each must be one of "
                            f"{', '.join(TAGS)}")

    def deco(factory: Callable[[], Any]) -> Callable[[], Any]:
        if name in _REGISTRY:
            raise ScenarioError(f"scenario {name!r} is registered twice; pick another name")
        _REGISTRY[name] = factory
        _TAGS[name] = tuple(tags)
        return factory

    return deco


def names(tag: str | None = "free") -> list[str]:
    """Registered scenario names with ``tag``, in registration order.

    ``names()`` lists the scenarios of two free arms (as it always did), ``names("carry")``
    the carrying ones, ``names(None)`` every scenario.

    Raises
    ------
    ScenarioError
        ``tag`` is not one of :data:`TAGS` (a ``LookupError``).
    """
    if tag is not None and tag not in TAGS:
        raise ScenarioError(f"no scenario tag {tag!r}; tags: {', '.join(TAGS)}")
    return [n for n in _REGISTRY if tag is None or tag in _TAGS[n]]


def tags(name: str) -> tuple[str, ...]:
    """The tags of the registered scenario ``name``.

    Raises
    ------
    ScenarioError
        Unknown name (the message lists the registered ones).
    """
    _check_name(name)
    return _TAGS[name]


def _check_name(name: Any) -> None:
    """Refuse a name that is not a str (WrongTypeError) or not registered (ScenarioError)."""
    if isinstance(name, str) and name in _REGISTRY:
        return
    every = [n for tag in TAGS for n in names(tag)]  # free-arm ones first, as listed
    if not isinstance(name, str):
        raise WrongTypeError(f"a scenario name is a str; received {repr(name)[:60]} "
                             f"({type(name).__name__}); registered: {every}")
    raise ScenarioError(f"no scenario {name!r}; registered: {every}")


def get(name: str, **overrides: Any) -> Any:
    """Build the scenario ``name`` (of any tag); keyword arguments replace its fields.

    The registry's own lookup: ``coopreach.scenarios.get`` (:func:`.settings.get`) also
    takes the ``--set`` names that are not fields (``delay=0.05``, ``Kd_scale=2``).

    Raises
    ------
    ScenarioError
        Unknown name (a ``LookupError``; the message lists the registered ones).
    WrongTypeError
        ``name`` is not a str.
    UnknownNameError
        A keyword that is not a field of the scenario (the message lists them).
    """
    _check_name(name)
    sc = _REGISTRY[name]()
    if not overrides:
        return sc
    from dataclasses import fields

    names = [f.name for f in fields(sc)]
    unknown = [k for k in overrides if k not in names]
    if unknown:
        from ..exceptions import UnknownNameError

        raise UnknownNameError(f"scenario {name!r} has no field {unknown[0]!r}; fields: "
                               f"{', '.join(names)}")
    return replace(sc, **overrides)


def _check_field_types(sc: Any) -> None:
    """Refuse a scalar field of the wrong type (``rate_hz="1000"``) or a negative seed.

    Only the fields annotated ``float``, ``int``, ``bool`` or ``str`` are checked here; their
    ranges are checked where they are used (and by ``--set``).

    Raises
    ------
    WrongTypeError
        A ``float`` field that is not a real number, an ``int`` field not an integer, a
        ``bool`` field not a bool, a ``str`` field not a str.
    OptionError
        A seed below 0.
    """
    for f, kind in _typed_fields(type(sc)):
        value = getattr(sc, f.name)
        if not _FIELD_TYPE_OK[kind](value):
            what = {"float": "a number", "int": "an integer", "bool": "True or False",
                    "str": "a str"}[kind]
            raise WrongTypeError(
                f"Scenario field {f.name} must be {what}; received {repr(value)[:60]} "
                f"({type(value).__name__}); e.g. {f.name}={f.default!r}")
        if f.name.endswith("_seed") and value < 0:
            raise OptionError(f"Scenario field {f.name} must be an integer >= 0 (a random "
                              f"seed); received {value!r}")


_FIELD_TYPE_OK: dict[str, Callable[[Any], bool]] = {
    "float": lambda v: type(v) is float or (isinstance(v, numbers.Real)
                                            and not isinstance(v, bool)),
    "int": lambda v: type(v) is int or (isinstance(v, numbers.Integral)
                                        and not isinstance(v, bool)),
    "bool": lambda v: isinstance(v, (bool, np.bool_)),
    "str": lambda v: isinstance(v, str)}
"""The test of each scalar field annotation checked by :func:`_check_field_types` (a plain
float or int passes before the slower test of the numbers ABCs)."""
_TYPED_FIELDS: dict[type, list[tuple[Any, str]]] = {}


def _typed_fields(cls: type) -> list[tuple[Any, str]]:
    """The fields of the dataclass ``cls`` annotated float, int, bool or str, with that type.

    Found once per class (a sweep builds a scenario per run).
    """
    kept = _TYPED_FIELDS.get(cls)
    if kept is None:
        kept = [(f, str(f.type)) for f in fields(cls) if str(f.type) in _FIELD_TYPE_OK]
        _TYPED_FIELDS[cls] = kept
    return kept


def _joint_gain(K: Any, n: int) -> Any:
    """A joint gain as given (scalar × I, diagonal, matrix) as an (n, n) matrix."""
    K = np.asarray(K, dtype=float)
    if K.ndim == 0:
        return float(K) * np.eye(n)
    return np.diag(K) if K.ndim == 1 else K


def check_coupling_label(label: str) -> str:
    """``label`` if it is one of :data:`COUPLINGS`; :class:`ScenarioError` otherwise."""
    if label not in COUPLINGS and label not in DELAYED_COUPLINGS:
        raise ScenarioError(f"no coupling {label!r}; couplings: "
                            f"{list(COUPLINGS + DELAYED_COUPLINGS)}")
    return label


@dataclass(frozen=True, eq=False)
class Scenario:
    """A cooperative-reaching experiment: arms, gains, start state, target, coupling.

    Attributes
    ----------
    name, description, source, arms : str
        Registry name, one-line description, source deck, the arms in words.
    build_system : callable
        ``(with_visuals: bool) -> DualArm``, the two arms at unit mass scale.
    x_d : ndarray, shape (k,)
        Target, world frame [m].
    Kp : scalar or ndarray, shape (k,) or (k, k)
        Task stiffness of both arms [N/m] (the right arm's is ``Kp_right`` if given).
    Kd : scalar or ndarray, shape (n,) or (n, n)
        Joint damping of both arms [N·m·s/rad] (the right arm's is ``Kd_right`` if given).
    q0_left, q0_right : ndarray, shape (n,)
        Start postures [rad]; both arms start at rest.
    lam : float
        Coupling gain λ_LR = λ_RL [-].
    Lambda : float
        Λ of the output coupling [1/s].
    sign_map : float or ndarray, shape (n,)
        S of the mirror, velocity and output couplings, as declared; checked against the
        kinematics by :attr:`checked_sign_map`.
    default_coupling : str
        One of :data:`COUPLINGS`.
    t_final : float
        Default duration [s].
    left_mass_scale, right_mass_scale : float
        Factors on every link's mass and inertia [-].
    robot : str
        The robot record of :mod:`coopreach.robots` behind a robot scenario, or ``""``.
    question : str
        What the scenario asks, for reports.
    law : str
        The primary law of both arms: ``"reaching"`` (Arimoto, ``Kp`` task stiffness [N/m]
        to ``x_d``) or ``"joint"`` (joint regulation, ``Kp`` joint stiffness [N·m/rad] to
        ``q_d``).
    q_d : ndarray, shape (n,), optional
        Desired configuration of the joint law [rad] (default zeros).
    delay_left, delay_right : float
        Nominal delay T₀ [s] of the coupling signal received by the left arm (T_RL) and by
        the right arm (T_LR); 0 means no delay (SPEC §6.1).
    delay_profile : str
        ``"constant"``, ``"sine"`` (T₀ + a sin ωt) or ``"jitter"`` (seeded, ``|T − T₀| ≤ a``,
        ``|Ṫ| ≤ delay_rate_max``); see :mod:`coopreach.delays`.
    delay_amplitude : float
        a [s] of the sine and jitter profiles.
    delay_omega : float
        ω [rad/s] of the sine profile.
    delay_rate_max : float
        Bound on the rate ``|Ṫ|`` of the jitter profile [-], < 1.
    delay_seed : int
        Seed of the jitter profile.
    delay_modulation : bool
        Scale the delayed velocity received by √(1 − Ṫ) (velocity coupling, time-varying
        delays).
    joint_damping, joint_friction : None, "urdf", float or list of float
        The plant's viscous b [N·m·s/rad] and Coulomb f [N·m] joint friction (SPEC §6.2):
        ``None`` none (the default), ``"urdf"`` the URDF's ``<dynamics>``, a number for
        every joint, n numbers per joint of both arms, or 2n (left, then right); see
        :func:`coopreach.terms.friction_coefficients`. With viscous damping on every
        joint the controller's K_d may be 0 (positive semi-definite).
    armature : None, float or list of float
        Motor armature I_a [kg·m²] added to M's diagonal (a number, n or 2n numbers, as
        for ``joint_damping``); ``None`` none.
    task_force_max : float
        F_max [N] of the saturated task spring (``saturate = "spring"``).
    joint_limit_barrier : float
        Stiffness k [N·m/rad] at the onset of a barrier at every joint's URDF limits
        (:class:`~coopreach.terms.JointLimitBarrier`); 0 none.
    joint_limit_margin_rad : float
        Band δ [rad] next to each limit the barrier acts in.
    rate_hz : float
        Rate 1/T_s of a digital controller [Hz] (:mod:`coopreach.sampled`); 0 means
        continuous control (the default).
    computation_delay : bool
        The sampled controller applies each torque one sample late.
    encoder_resolution_rad, encoder_noise_rad : float
        Encoder resolution δ and noise σ [rad] of the sampled controller (0: exact).
    encoder_seed : int
        Seed of the encoder noise.
    velocity_filter_hz : float
        Cut-off f_c [Hz] of the filtered backward difference the sampled controller
        estimates v with; 0 means it reads the measured velocity.
    saturate : str
        Torque saturation (SPEC §6.2), one of :data:`SATURATIONS`: ``"none"``; ``"clip"``
        (a sampled controller clips the command at the URDF effort limits, as drives do;
        needs rate_hz > 0 and limits above gravity's need at the start and at the target,
        see :func:`coopreach.sampled.check_effort_covers_gravity`); or ``"spring"`` (every
        task spring saturated at :attr:`task_force_max`,
        :class:`~coopreach.terms.SaturatedTaskSpring`, with its storage).
    camera : str
        ``"none"`` (the end points are known from the encoders), or the rig that sees them
        (SPEC §6.3; :mod:`coopreach.camera.placement`): ``"top"`` (planar), ``"fixed"``
        (an RGB-D camera) or ``"stereo"`` (spatial). Every task spring becomes an
        :class:`~coopreach.terms.ImageSpaceSpring` on what the rig measures.
    camera_rotation_error_deg, camera_scale_error, camera_center_error_px : float
        The calibration's errors (:meth:`coopreach.camera.Camera.with_errors`): rotation
        about the optical axis [deg], focal length ratio − 1 [-], principal point [px].
    camera_rate_hz : float
        Frame rate [Hz] of a sampled controller's camera; 0: a frame every sample.
    camera_latency_s : float
        Time from a frame's exposure to its arrival [s].
    pixel_noise_px : float
        σ [px] of seeded pixel noise (frames and the target's measurement).
    camera_seed : int
        Seed of the pixel noise.
    camera_prediction : str
        Between frames: ``"hold"`` the last frame or ``"predict"`` it from the encoders.
    """

    name: str
    description: str
    source: str
    arms: str
    build_system: Callable[[bool], DualArm]
    x_d: Vector
    Kp: Gain
    Kd: Gain
    q0_left: Vector
    q0_right: Vector
    lam: float = 0.5
    Lambda: float = 5.0
    sign_map: Gain = -1.0
    default_coupling: str = "mirror"
    t_final: float = 20.0
    left_mass_scale: float = 1.0
    right_mass_scale: float = 1.0
    Kp_right: Gain | None = None
    Kd_right: Gain | None = None
    robot: str = ""
    question: str = ""
    law: str = "reaching"
    q_d: Vector | None = None
    delay_left: float = 0.0
    delay_right: float = 0.0
    delay_profile: str = "constant"
    delay_amplitude: float = 0.0
    delay_omega: float = 0.0
    delay_rate_max: float = 0.0
    delay_seed: int = 0
    delay_modulation: bool = False
    joint_damping: Any = None
    joint_friction: Any = None
    armature: Any = None
    task_force_max: float = 0.0
    joint_limit_barrier: float = 0.0
    joint_limit_margin_rad: float = DEFAULT_MARGIN
    rate_hz: float = 0.0
    computation_delay: bool = False
    encoder_resolution_rad: float = 0.0
    encoder_noise_rad: float = 0.0
    encoder_seed: int = 0
    velocity_filter_hz: float = 0.0
    saturate: str = "none"
    camera: str = "none"
    camera_rotation_error_deg: float = 0.0
    camera_scale_error: float = 0.0
    camera_center_error_px: float = 0.0
    camera_rate_hz: float = 0.0
    camera_latency_s: float = 0.0
    pixel_noise_px: float = 0.0
    camera_seed: int = 0
    camera_prediction: str = "hold"

    def __post_init__(self) -> None:
        _check_field_types(self)

    @cached_property
    def system(self) -> DualArm:
        """The two arms in one world (built once per arms and mass scales, then shared)."""
        armature = (None if self.armature is None
                    else tuple(np.atleast_1d(np.asarray(self.armature, dtype=float))))
        key = (self.name, getattr(self.build_system, "cache_key", id(self.build_system)),
               self.left_mass_scale, self.right_mass_scale, armature)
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
        armature = friction_coefficients(system, self.armature, "armature")
        return system if armature is None else system.with_armature(*armature)

    @cached_property
    def checked_sign_map(self) -> Vector:
        """:attr:`sign_map`, checked against the kinematics (see :mod:`coopreach.model.mirror`)."""
        return check_mirror_map(self.system, self.sign_map)

    def q0(self) -> Vector:
        """Stacked start configuration [rad]."""
        n = self.system.left.nq
        return self.system.join(check_vector(self.q0_left, n, "q0_left"),
                                check_vector(self.q0_right, n, "q0_right"), "q")

    @property
    def loop_reads_start(self) -> bool:
        """Whether :meth:`closed_loop` reads the start posture :meth:`q0`.

        A camera rig is placed from the start's end points and joint-limit barriers are
        checked at it; otherwise the loop is the same whatever the start (a sweep reuses it
        across start postures, :mod:`coopreach.sweep.reuse`).
        """
        return self.camera != "none" or self.joint_limit_barrier > 0

    def closed_loop(self, coupling: str | None = None, enforce_theorem: bool = True
                    ) -> ClosedLoop:
        """The closed loop with the coupling label ``coupling`` (default: the scenario's).

        It is :func:`coopreach.reaching_loop` with the scenario's gains: one loop builder for
        the API and the scenarios.
        """
        label = check_coupling_label(coupling or self.default_coupling)
        S: Any = 1.0 if label in ("joint", "none") else self.checked_sign_map
        delays = self.delay_profiles()
        friction = plant_friction_terms(self.system, self.joint_damping, self.joint_friction)
        # physical damping on every joint lets the controller's K_d be 0 (SPEC §6.2)
        damped = [np.zeros(arm.nv) for arm in (self.system.left, self.system.right)]
        for t in friction:
            if isinstance(t, JointViscousFriction):
                damped[t.side] = t.b
        semi = bool(all(np.all(b > 0) for b in damped))
        if self.law == "joint":
            n = self.system.left.nv
            q_d = np.zeros(n) if self.q_d is None else self.q_d
            laws = [JointRegulation.create(
                _joint_gain(self.Kp if Kp is None else Kp, n), _joint_gain(
                    self.Kd if Kd is None else Kd, n), q_d, n, Kd_semidefinite=semi)
                for Kp, Kd in ((None, None), (self.Kp_right, self.Kd_right))]
            cpl = make_coupling(COUPLING_OF_LABEL[label], laws[0], laws[1], self.lam, None, S,
                                self.Lambda, enforce_theorem, *delays, self.delay_modulation)
            loop = ClosedLoop.from_laws(self.system, laws[0], laws[1], cpl)
        elif self.law == "reaching":
            loop = reaching_loop(self.system, self.x_d, self.Kp, self.Kd,
                                 coupling=COUPLING_OF_LABEL[label], lam=self.lam, sign_map=S,
                                 Lambda=self.Lambda, Kp_right=self.Kp_right,
                                 Kd_right=self.Kd_right, enforce_theorem=enforce_theorem,
                                 delay_left=delays[0], delay_right=delays[1],
                                 modulate=self.delay_modulation, Kd_semidefinite=semi)
        else:
            raise ScenarioError(f"scenario {self.name!r} has law {self.law!r}; laws: "
                                f"{list(LAWS)}")
        loop = self._saturated(loop, enforce_theorem)
        loop = self._seen_by_camera(loop, enforce_theorem)
        barriers = [JointLimitBarrier.create(self.system, side, self.joint_limit_barrier,
                                             self.joint_limit_margin_rad)
                    for side in (0, 1)] if self.joint_limit_barrier > 0 else []
        for b in barriers:
            b.check_inside(self.q0()[self.system.q_slices[b.side]])
        extra = [*barriers, *friction]
        return loop.with_terms(*extra, enforce_theorem=enforce_theorem) if extra else loop

    def _saturated(self, loop: ClosedLoop, enforce_theorem: bool) -> ClosedLoop:
        """``loop`` with its task springs saturated when :attr:`saturate` is ``"spring"``.

        Raises
        ------
        OptionError
            ``"spring"`` without ``task_force_max`` > 0 or on the joint law (no task
            spring), or ``task_force_max`` without ``"spring"``; ``"clip"`` without a
            digital controller.
        """
        if self.saturate not in SATURATIONS:
            raise OptionError(f"saturate {self.saturate!r} of scenario {self.name!r} is "
                              f"unknown; saturations: {', '.join(SATURATIONS)}")
        if self.saturate == "clip" and not self.rate_hz:
            raise OptionError("saturate=clip clips the command of a digital controller, as "
                              "drives do; it needs rate_hz > 0 (e.g. rate_hz=1000), or use "
                              "saturate=spring for a continuous run")
        if self.saturate != "spring":
            if self.task_force_max:
                raise OptionError(f"task_force_max = {self.task_force_max:g} N sets the "
                                  "saturated task spring; add saturate=spring")
            return loop
        if self.law != "reaching":
            raise OptionError(f"saturate=spring saturates the task spring of the reaching "
                              f"law; scenario {self.name!r} uses the {self.law!r} law")
        if not self.task_force_max > 0:
            raise OptionError("saturate=spring needs the largest spring force task_force_max "
                              "> 0 [N], e.g. task_force_max=20")
        F = self.task_force_max
        return loop.replacing(lambda t: SaturatedTaskSpring.from_spring(t, F, self.system)
                              if isinstance(t, TaskSpring) else t, enforce_theorem)

    def camera_rig(self) -> CameraRig | None:
        """The scenario's camera rig as calibrated (true and believed cameras), or ``None``.

        Raises
        ------
        OptionError
            An unknown camera, one that does not fit the arms, or camera timing and noise
            without a digital controller.
        CameraError
            Invalid calibration errors, or the target or an end point not seen at t = 0.
        """
        timing = {n: getattr(self, n) for n in ("camera_rate_hz", "camera_latency_s",
                                                  "pixel_noise_px") if getattr(self, n)}
        if self.camera == "none":
            if timing or self.camera_rotation_error_deg or self.camera_scale_error \
                    or self.camera_center_error_px:
                raise OptionError("camera parameters are set but camera = none; choose a "
                                  "camera (top for planar arms, fixed or stereo in space)")
            return None
        if timing and not self.rate_hz:
            raise OptionError(f"{', '.join(timing)} set the camera of a digital controller; "
                              "add rate_hz (e.g. rate_hz=1000), or leave them out for an "
                              "ideal camera in continuous control")
        start = self.system.end_points(self.q0())
        rig = scenario_rig(self.camera, self.x_d, start, self.system.planar)
        smallest = min(min(c.image_size) for c in rig.cameras)
        if self.pixel_noise_px >= smallest:
            raise OptionError(f"pixel_noise_px = {self.pixel_noise_px:g} px is not below the "
                              f"image's {smallest} px: such a frame measures nothing; give a "
                              "noise of a few pixels at most")
        return rig.with_errors(self.camera_rotation_error_deg, self.camera_scale_error,
                               self.camera_center_error_px)

    def _seen_by_camera(self, loop: ClosedLoop, enforce_theorem: bool) -> ClosedLoop:
        """``loop`` with its task springs on what the camera sees (:attr:`camera`)."""
        rig = self.camera_rig()
        if rig is None:
            return loop
        if self.law != "reaching" or self.saturate == "spring":
            raise OptionError("camera feedback replaces the task spring of the reaching law; "
                              f"scenario {self.name!r} has law {self.law!r}, saturate "
                              f"{self.saturate!r} (use the reaching law, saturate none or clip)")
        rng = np.random.default_rng([self.camera_seed, 1])  # the target's measurement
        x_d = np.asarray(self.x_d, dtype=float)
        s_d = rig.features(x_d)
        if self.pixel_noise_px:
            mask = rig.pixel_rows()
            s_d[mask] += self.pixel_noise_px * rng.standard_normal(int(mask.sum()))

        def swap(t: Any) -> Any:
            if not isinstance(t, TaskSpring):
                return t
            k_bar = float(np.trace(t.Kp)) / len(t.x_d)
            return ImageSpaceSpring.create(self.system, t.side, rig,
                                           feature_stiffness(rig, k_bar, s_d), t.x_d, s_d)
        return loop.replacing(swap, enforce_theorem)

    def sampled_controller(self, loop: ClosedLoop) -> SampledController:
        """The digital controller of ``loop`` at :attr:`rate_hz` (SPEC §6.2).

        With :attr:`saturate` ``"clip"`` it clips at the arms' URDF effort limits, after
        checking they exceed gravity's need at the start and at the target
        (:func:`coopreach.sampled.check_effort_covers_gravity`).

        Raises
        ------
        OptionError
            An unknown :attr:`saturate`.
        GainError
            An effort limit below max ``|g_j|`` at the start or at the target.
        """
        if self.saturate not in SATURATIONS:
            raise OptionError(f"saturate {self.saturate!r} of scenario {self.name!r} is "
                              f"unknown; saturations: {', '.join(SATURATIONS)}")
        effort = None
        if self.saturate == "clip":
            system = self.system
            effort = system.join(system.left.effort_limit, system.right.effort_limit, "v")
            postures = {"the start posture": self.q0()}
            target = self.target_posture()
            if target is not None:
                postures["the target posture"] = target
            check_effort_covers_gravity(system, effort, postures)
        rig = self.camera_rig()
        visual = None if rig is None else VisualFeedback(
            rig, self.camera_rate_hz or self.rate_hz, self.camera_latency_s,
            self.pixel_noise_px, self.camera_seed, self.camera_prediction)
        return SampledController(loop, 1.0 / self.rate_hz,
                                 computation_delay=self.computation_delay,
                                 velocity_filter_hz=self.velocity_filter_hz or None,
                                 effort_limit=effort, visual=visual)

    def target_posture(self) -> Vector | None:
        """Both arms' posture at the target [rad], or ``None`` when no posture reaches it.

        The joint law's q_d; for the reaching law each arm's posture nearest its start with
        its end point at x_d (damped least squares from the start, to
        :data:`TARGET_IK_TOLERANCE`): the equilibrium the loop settles at when the arms agree.
        """
        system = self.system
        if self.law == "joint":
            n = system.left.nv
            q_d = np.zeros(n) if self.q_d is None else np.asarray(self.q_d, dtype=float)
            return system.join(q_d, q_d, "q")
        q, x_d = self.q0(), np.asarray(self.x_d, dtype=float)
        k = system.task_dim
        for _ in range(TARGET_IK_STEPS):
            errors = [x - x_d for x in system.end_points(q)]
            if max(float(np.linalg.norm(e)) for e in errors) < TARGET_IK_TOLERANCE:
                return q
            dq = np.zeros(system.nv)
            for J, e, sl in zip(system.jacobians(q), errors, system.v_slices, strict=True):
                dq[sl] = -J.T @ np.linalg.solve(J @ J.T + TARGET_IK_DAMPING * np.eye(k), e)
            q = system.integrate(q, dq)
        return None

    def _simulate_sampled(self, loop: ClosedLoop, info: dict[str, Any], t_final: float | None,
                          kwargs: dict[str, Any]) -> Trajectory:
        """A run of :func:`coopreach.sampled.simulate_sampled` (RK4 between samples).

        The plant is integrated with fixed-step RK4 between samples whatever the settings of
        a continuous run: ``method`` (an adaptive method, e.g. a sweep's default), ``rtol``
        and ``atol`` do not apply and are recorded as ``info["sampled_ignored"]``; the
        semi-implicit ``"euler"`` is refused (it would change the plant's integrator).
        """
        ignored = {k: kwargs.pop(k) for k in ("method", "rtol", "atol") if k in kwargs}
        if ignored.get("method") == "euler":
            raise OptionError(
                f"a sampled run (rate_hz = {self.rate_hz:g} Hz) integrates the plant with "
                "fixed-step RK4 between samples; received method='euler'; leave out method "
                "or set rate_hz = 0 for continuous control")
        if ignored:
            info["sampled_ignored"] = ignored
        encoders = Encoders(self.encoder_resolution_rad, self.encoder_noise_rad,
                            self.encoder_seed)
        keep = ("dt_out", "dt", "progress", "callback", "backend", "dynamics")
        extra = sorted(set(kwargs) - set(keep))
        if extra:
            raise OptionError(f"a sampled run does not take {', '.join(extra)}; it takes "
                              f"{', '.join(keep)}")
        dynamics = kwargs.pop("dynamics", None)  # the engine's (coopreach.codegen)
        with use_dynamics(dynamics) if dynamics is not None else nullcontext():
            return simulate_sampled(loop, self.q0(), np.zeros(self.system.nv),
                                    self.t_final if t_final is None else t_final,
                                    controller=self.sampled_controller(loop),
                                    encoders=encoders, info=info,
                                    sign_map=self.checked_sign_map, **kwargs)

    def delay_profiles(self) -> tuple[DelayProfile, DelayProfile]:
        """(T_RL, T_LR): the delays of the signals the left and the right arm receive."""
        return tuple(DelayProfile.create(self.delay_profile, T0, self.delay_amplitude,
                                         self.delay_omega, self.delay_rate_max,
                                         self.delay_seed + i)
                     for i, T0 in enumerate((self.delay_left, self.delay_right)))  # type: ignore[return-value]

    def run_info(self, coupling: str | None = None) -> dict[str, Any]:
        """Metadata of a run with ``coupling``, stored in ``Trajectory.info``."""
        return dict(scenario=self.name, coupling_label=coupling or self.default_coupling,
                    source=self.source, left_mass_scale=self.left_mass_scale,
                    right_mass_scale=self.right_mass_scale)

    def simulate(self, coupling: str | None = None, t_final: float | None = None,
                 enforce_theorem: bool = True, **kwargs: Any) -> Trajectory:
        """Run the scenario; keyword arguments go to :func:`coopreach.simulate`.

        The synchronisation error is measured with the scenario's mirror map whatever the
        coupling: one yardstick for every run.
        """
        label = coupling or self.default_coupling
        loop = self.closed_loop(label, enforce_theorem)
        info = self.run_info(label)
        info.update(kwargs.pop("info", {}))
        if self.rate_hz > 0:
            return self._simulate_sampled(loop, info, t_final, kwargs)
        if loop.has_delays:
            info.update(delay_left=self.delay_profiles()[0].describe(),
                        delay_right=self.delay_profiles()[1].describe())
        if label == "wave" and "method" not in kwargs:
            kwargs.update(method="rk4", dt=min(1e-3, loop.smallest_delay))
        return simulate(loop, self.q0(), np.zeros(self.system.nv),
                        self.t_final if t_final is None else t_final, info=info,
                        sign_map=self.checked_sign_map, **kwargs)
