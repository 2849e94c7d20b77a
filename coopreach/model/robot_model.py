"""Robot models: URDF files and example-robot-data robots loaded into Pinocchio.

:func:`load_robot_model` returns a :class:`RobotModel`: a fixed-base
``pin.Model`` whose root sits at a given placement in the world frame, optionally reduced
to a set of active joints (all others locked at given values).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .._checks import Vector
from ..exceptions import CoopreachError, FrameNotFoundError, ModelError, UnknownNameError
from .planar import PLANAR_ARMS, URDF_DIR, planar_urdf
from .urdf_guard import UrdfLimits, check_urdf, mimic_joints

_FOREIGN_ERRORS = (ArithmeticError, LookupError, MemoryError, OSError, RuntimeError, TypeError,
                   ValueError, np.linalg.LinAlgError)
"""What Pinocchio, NumPy and the XML parser raise on bad input; the loader turns each into a
:class:`ModelError` naming the file (Pinocchio's parser errors are ``ValueError`` and
``RuntimeError``, ``std::bad_alloc`` becomes ``MemoryError``)."""

MASS_MATRIX_RTOL = 1e-10
"""A diagonal entry of M below this fraction of the largest one means a joint moves no
inertia (a singular mass matrix): round-off in CRBA is ~1e-16 relative, real arms have
ratios above 1e-6 (Talos wrist against shoulder)."""


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A fixed-base Pinocchio model placed in the world frame.

    Attributes
    ----------
    model : pinocchio.Model
        The kinematic tree; joint 0 is the world ("universe").
    name : str
        Human-readable name (URDF robot name or example-robot-data name).
    urdf_path : pathlib.Path
        The URDF file the model was built from.
    package_dirs : list of str
        Folders against which ``package://`` mesh paths resolve (installed wheels only).
    q_reference : ndarray, shape (nq,)
        Reference posture (the robot's SRDF posture when it has one, else neutral) [rad].
    visual_model : pinocchio.GeometryModel or None
        Visual geometry, only when loaded with ``with_visuals=True``.
    locked_values : mapping of str to tuple of float
        Each locked joint (full URDF name) and the coordinates it is locked at, as in the
        full model's q [rad or m] (a continuous joint: (cos θ, sin θ)); what
        ``pin.buildReducedModel`` froze, for rebuilding the same reduced model elsewhere
        (:mod:`coopreach.sim.mujoco_plant`).
    """

    model: pin.Model
    name: str
    urdf_path: Path
    package_dirs: list[str] = field(default_factory=list)
    q_reference: Vector = field(default_factory=lambda: np.zeros(0))
    visual_model: Any = None
    locked_values: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    def frame_id(self, frame: str) -> int:
        """Index of ``frame`` in the model, or a :class:`FrameNotFoundError` listing frames."""
        return frame_id(self.model, frame)


# --------------------------------------------------------------------------------------
# Sources: built-in planar arms, example-robot-data robots, URDF paths
# --------------------------------------------------------------------------------------
def builtin_urdf_path(name: str) -> Path:
    """Path of a built-in planar arm's URDF (``urdf/<name>.urdf``).

    When the repository's ``urdf/`` folder is absent (a non-editable install), the file is
    generated from :data:`coopreach.model.planar.PLANAR_ARMS` into a per-user cache folder.
    """
    if name not in PLANAR_ARMS:
        raise UnknownNameError(
            f"no built-in arm {name!r}; built-in arms: {sorted(PLANAR_ARMS)}"
        )
    path = URDF_DIR / f"{name}.urdf"
    if path.is_file():
        return path
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "coopreach"
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"{name}.urdf"
    text = planar_urdf(PLANAR_ARMS[name])
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_suffix(".tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


def example_robot_names() -> list[str]:
    """Names of the robots example-robot-data's loaders know (installed wheel, no download)."""
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def _example_robot_files(name: str) -> tuple[Path, list[str], Path | None, str, bool]:
    """URDF path, package dirs, SRDF path, reference posture name and rotor flag."""
    from example_robot_data.robots_loader import ROBOTS, getModelPath

    if name not in ROBOTS:
        raise UnknownNameError(
            f"no example-robot-data robot {name!r}; known robots: {example_robot_names()}; "
            "or pass the path of a URDF file"
        )
    cls = ROBOTS[name]
    if not cls.urdf_filename:
        raise ModelError(f"example-robot-data robot {name!r} ships SDF only; pass a URDF path")
    sub = os.path.join(cls.path, cls.urdf_subpath, cls.urdf_filename)
    root = Path(os.path.realpath(getModelPath(sub)))
    srdf = (
        root / cls.path / cls.srdf_subpath / cls.srdf_filename if cls.srdf_filename else None
    )
    return root / sub, [str(root.parent.parent), str(root)], srdf, cls.ref_posture, bool(
        cls.has_rotor_parameters
    )


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------
def _brief(q: Vector) -> str:
    """``q`` rounded to 4 decimals, at most 8 entries shown."""
    shown = np.round(q[:8], 4).tolist()
    return str(shown) if len(q) <= 8 else f"{str(shown)[:-1]}, ... ({len(q)} entries)]"


def check_mass_matrix(model: pin.Model, name: str, samples: int = 3, seed: int = 0,
                      q_reference: Vector | None = None) -> None:
    """Raise :class:`ModelError` if the model cannot move or its dynamics are unusable.

    Unusable: M(q) not finite or singular, or the accelerations under gravity (ABA at v = 0,
    τ = 0) not finite, at ``samples`` random postures and at ``q_reference`` when given.
    """
    if model.nv == 0:
        raise ModelError(
            f"{name!r} has no moving joint (nv = 0); an arm needs at least one revolute, "
            "prismatic or continuous joint: check the URDF or unlock some joints")
    data = model.createData()
    rng = np.random.default_rng(seed)
    postures = [pin.integrate(model, pin.neutral(model), rng.uniform(-np.pi, np.pi, model.nv))
                for _ in range(samples)]
    zero = np.zeros(model.nv)
    for q in postures + ([] if q_reference is None else [np.asarray(q_reference, float)]):
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        if not np.all(np.isfinite(M)):
            raise ModelError(
                f"the mass matrix of {name!r} is not finite at q = {_brief(q)} "
                f"({int(np.sum(~np.isfinite(M)))} entries inf or nan): its masses, inertias or "
                "link lengths overflow a double; check the numbers of the URDF")
        diag = np.diag(M)
        bad = np.flatnonzero(diag <= MASS_MATRIX_RTOL * max(float(diag.max()), 1e-300))
        if bad.size:
            joints = [model.names[j] for j in range(1, model.njoints)
                      if any(model.idx_vs[j] <= b < model.idx_vs[j] + model.nvs[j] for b in bad)]
            raise ModelError(
                f"the mass matrix of {name!r} is singular: joint(s) {joints} move no inertia "
                f"(M diagonal {np.round(diag[bad], 12).tolist()}); give the links they move a "
                "positive mass and inertia, or lock those joints"
            )
        if np.min(np.linalg.eigvalsh(M)) <= MASS_MATRIX_RTOL * float(diag.max()):
            raise ModelError(
                f"the mass matrix of {name!r} is singular at q = {_brief(q)}; "
                "check the inertias of its links"
            )
        a = pin.aba(model, data, q, zero, zero)
        if not np.all(np.isfinite(a)):
            raise ModelError(
                f"the accelerations of {name!r} under gravity are not finite at q = {_brief(q)}: "
                "its masses, inertias or link lengths overflow a double; check the numbers of "
                "the URDF")


def as_placement(value: Any, name: str = "base placement") -> pin.SE3:
    """Return ``value`` (``pin.SE3``, 4×4 matrix, or 3-vector translation) as a rigid transform.

    Raises
    ------
    ModelError
        If the matrix is not a rigid transform (rotation orthonormal with det +1 to 1e-9,
        last row ``[0, 0, 0, 1]``).
    """
    if value is None:
        return pin.SE3.Identity()
    if isinstance(value, pin.SE3):
        value = value.homogeneous
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(
            f"{name} must be a pin.SE3, a 4x4 homogeneous matrix or a translation (3,); "
            f"received {value!r}"
        ) from None
    if T.shape == (3,):
        T = np.vstack([np.hstack([np.eye(3), T[:, None]]), [0.0, 0.0, 0.0, 1.0]])
    if T.shape != (4, 4):
        raise ModelError(
            f"{name} must be a pin.SE3, a 4x4 homogeneous matrix or a translation (3,); "
            f"received an array of shape {T.shape}"
        )
    if not np.all(np.isfinite(T)):
        raise ModelError(f"{name} must be finite; received {np.round(T, 6).tolist()}")
    R = T[:3, :3]
    # 1e-9: a rotation typed or computed in double precision is orthonormal to ~1e-15.
    if (
        not np.allclose(R.T @ R, np.eye(3), atol=1e-9)
        or abs(np.linalg.det(R) - 1) > 1e-9
        or not np.allclose(T[3], [0, 0, 0, 1], atol=1e-12)
    ):
        raise ModelError(
            f"{name} is not a rigid transform: expected an orthonormal rotation with det +1 "
            f"and last row [0, 0, 0, 1]; received {np.round(T, 6).tolist()}"
        )
    return pin.SE3(R, T[:3, 3])


def frame_id(model: pin.Model, frame: str) -> int:
    """Index of a frame by name, or a :class:`FrameNotFoundError` that lists the frames."""
    if not isinstance(frame, str) or not model.existFrame(frame):
        names = [f.name for f in model.frames]
        raise FrameNotFoundError(
            f"frame {frame!r} not in model {model.name!r}; available frames: {names}"
        )
    return int(model.getFrameId(frame))


def joint_id(model: pin.Model, joint: str) -> int:
    """Index of a joint by name, or a :class:`FrameNotFoundError` that lists the joints."""
    if not isinstance(joint, str) or not model.existJointName(joint):
        raise FrameNotFoundError(
            f"joint {joint!r} not in model {model.name!r}; joints: {list(model.names)[1:]}"
        )
    return int(model.getJointId(joint))


# --------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------
def _resolve_source(source: Any) -> tuple[Path, list[str], Path | None, str, bool, str]:
    text = os.fspath(source) if isinstance(source, (str, os.PathLike)) else None
    if not isinstance(text, str) or "\0" in text:
        raise ModelError(
            f"the robot source must be a URDF path, a built-in arm {sorted(PLANAR_ARMS)} or an "
            f"example-robot-data name, as a str or path; received {source!r}")
    if text in PLANAR_ARMS:
        return builtin_urdf_path(text), [], None, "", False, text
    looks_like_path = text.endswith(".urdf") or os.sep in text or Path(text).exists()
    if looks_like_path:
        path = Path(text).expanduser()
        return path, [str(path.parent)], None, "", False, path.stem
    urdf, dirs, srdf, posture, rotor = _example_robot_files(text)
    return urdf, dirs, srdf, posture, rotor, text


def _lock_values(model: pin.Model, locked_joints: Any,
                 active_joints: Any) -> dict[str, float | None]:
    """Joint name -> lock value (``None``: the reference posture), every name and value checked."""
    if locked_joints is not None and not isinstance(locked_joints, Mapping):
        raise ModelError("locked_joints must be a mapping of joint name to value [rad or m]; "
                         f"received {locked_joints!r}")
    locked: dict[str, float | None] = {}
    for j, value in (locked_joints or {}).items():
        jid = joint_id(model, j)
        if value is not None:
            try:
                x = float(value)
            except (TypeError, ValueError):
                x = None
            if x is None or not np.isfinite(x):
                raise ModelError(f"locked joint {j!r} has value {value!r}; expected a finite "
                                 "number [rad or m] (or None for the reference posture)")
            if model.nqs[jid] != 1:
                raise ModelError(
                    f"joint {j!r} has {model.nqs[jid]} coordinates; lock it without a value")
            value = x
        locked[j] = value
    if active_joints is not None:
        if isinstance(active_joints, str) or not isinstance(active_joints, Sequence):
            raise ModelError("active_joints must be a sequence of joint names; received "
                             f"{active_joints!r}")
        for j in active_joints:
            joint_id(model, j)
        overlap = set(active_joints) & set(locked)
        if overlap:
            raise ModelError(f"joints {sorted(overlap)} are both active and locked; pick one")
        for j in list(model.names)[1:]:
            if j not in active_joints:
                locked.setdefault(j, None)
    return locked


def _check_mimics(model: pin.Model, mimics: Mapping[str, str], locked: Mapping[str, Any],
                  where: str) -> None:
    """Refuse a ``<mimic>`` joint that could move: coopreach does not model mimic joints.

    Pinocchio's URDF reader (as called here) drops ``<mimic>``, so a mimicking joint would
    become a free joint. A mimic is harmless when the follower is a fixed joint, or when it
    and the joint it follows are both locked (a Panda's fingers); any other is refused,
    naming the joint.
    """
    moving = set(list(model.names)[1:])  # fixed joints become frames, not joints
    for follower, leader in mimics.items():
        if follower not in moving or (follower in locked and (leader in locked
                                                              or leader not in moving)):
            continue
        free = follower if follower not in locked else leader
        raise ModelError(
            f"joint {follower!r} of {where} mimics joint {leader!r} (a <mimic> tag), and "
            f"{free!r} is not locked; coopreach does not model mimic joints, so "
            f"{follower!r} would not follow {leader!r}: lock both (locked_joints=, e.g. "
            "locked_joints=mimic_locks(source), or leave them out of active_joints=) or "
            "remove the <mimic> from the URDF")


def mimic_locks(source: str | os.PathLike[str]) -> dict[str, None]:
    """Both joints of every ``<mimic>`` pair of ``source``, to lock at the reference posture.

    ``load_robot_model(source, locked_joints=mimic_locks(source))`` loads a robot whose URDF
    has mimic joints (a Panda's fingers), which :func:`load_robot_model` refuses to leave
    free. Fixed joints (which do not move) are left out.

    Raises
    ------
    ModelError
        As :func:`coopreach.urdf_guard.check_urdf`.
    """
    import xml.etree.ElementTree as ET

    xml = check_urdf(_resolve_source(source)[0])
    kinds = {j.get("name"): j.get("type") for j in ET.fromstring(xml).findall("joint")}
    pairs = mimic_joints(xml)
    return {j: None for pair in pairs.items() for j in pair if kinds.get(j) != "fixed"}


def load_robot_model(
    source: str | os.PathLike[str],
    *,
    base_placement: Any = None,
    active_joints: Sequence[str] | None = None,
    locked_joints: Mapping[str, float] | None = None,
    with_visuals: bool = False,
    urdf_limits: UrdfLimits | None = None,
) -> RobotModel:
    """Load a fixed-base robot from a URDF path, a built-in arm or an example-robot-data name.

    The URDF is checked before Pinocchio parses it (:func:`coopreach.model.urdf_guard.check_urdf`):
    size limits, one tree of links and joints, finite numbers, complete inertias.

    Parameters
    ----------
    source : str or path
        A URDF file, a built-in planar arm (``"planar_2link_a"``, ``"planar_2link_b"``,
        ``"planar_4link"``) or an example-robot-data robot (``"panda"``, ``"talos"``, ...).
        Meshes resolve from the installed wheels; nothing is downloaded.
    base_placement : pin.SE3 or ndarray (4, 4) or (3,), optional
        Placement of the robot's root link in the world frame; ``None`` means identity.
    active_joints : sequence of str, optional
        Joints that stay free; every other joint is locked. ``None`` keeps all joints free
        except those in ``locked_joints``.
    locked_joints : mapping of str to float, optional
        Joints to lock and their values [rad or m]. Locked joints not listed here take the
        reference posture (SRDF) value.
    with_visuals : bool
        Also build the visual ``GeometryModel`` (for the viewer).
    urdf_limits : UrdfLimits, optional
        Size limits of the URDF (bytes, links, joints, chain depth, DOFs); ``None`` takes the
        ``COOPREACH_URDF_MAX_*`` environment variables, else the constants of
        :mod:`coopreach.model.urdf_guard`.

    Raises
    ------
    ModelError
        Missing, oversized or malformed URDF, invalid inertias or numbers, singular mass
        matrix, bad placement or lock value; also wraps any error Pinocchio raises.
    FrameNotFoundError
        Unknown robot name or joint name.
    """
    where = repr(source)[:200]
    try:
        urdf, package_dirs, srdf, posture, rotor, name = _resolve_source(source)
        where = repr(str(urdf))
        xml = check_urdf(urdf, urdf_limits)
        placement = as_placement(base_placement)
        model = pin.buildModelFromXML(xml)
        visual = None
        if with_visuals:
            visual = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL,
                                                 package_dirs=package_dirs)
        q_ref = pin.neutral(model)
        if srdf is not None:
            pin.loadReferenceConfigurations(model, str(srdf), False)
            if posture in model.referenceConfigurations:
                q_ref = np.array(model.referenceConfigurations[posture], dtype=float)
            if rotor:
                pin.loadRotorParameters(model, str(srdf), False)
        locked = _lock_values(model, locked_joints, active_joints)
        _check_mimics(model, mimic_joints(xml), locked, where)
        q_lock = q_ref.copy()
        for j, value in locked.items():
            if value is not None:
                q_lock[model.idx_qs[joint_id(model, j)]] = value
        locked_values: dict[str, tuple[float, ...]] = {}
        if locked:
            full = model
            ids = [joint_id(full, j) for j in locked]
            locked_values = {j: tuple(float(x) for x in q_lock[
                full.idx_qs[i]: full.idx_qs[i] + full.nqs[i]]) for j, i in zip(
                    locked, ids, strict=True)}
            if visual is not None:
                model, visual = pin.buildReducedModel(full, visual, ids, q_lock)
            else:
                model = pin.buildReducedModel(full, ids, q_lock)
            q_ref = _reduced_reference(full, model, q_lock)
        if not placement.isIdentity():
            world = pin.Model()
            world.name = model.name
            if visual is not None:
                model, visual = pin.appendModel(world, model, pin.GeometryModel(), visual, 0,
                                                placement)
            else:
                model = pin.appendModel(world, model, 0, placement)
            model.name = name
        model.name = model.name or name
        check_mass_matrix(model, name, q_reference=q_ref)
    except CoopreachError:
        raise
    except _FOREIGN_ERRORS as exc:
        raise ModelError(
            f"could not load the robot model from {where}: {type(exc).__name__}: "
            f"{str(exc)[:300]}; check the file (and its meshes when loading visuals)") from None
    return RobotModel(model=model, name=name, urdf_path=urdf, package_dirs=package_dirs,
                      q_reference=np.asarray(q_ref, dtype=float), visual_model=visual,
                      locked_values=locked_values)


def _reduced_reference(full: pin.Model, reduced: pin.Model, q_full: Vector) -> Vector:
    """The posture ``q_full`` of ``full`` restricted to the joints kept in ``reduced``."""
    q = pin.neutral(reduced)
    for jid in range(1, reduced.njoints):
        fid = full.getJointId(reduced.names[jid])
        q[reduced.idx_qs[jid]: reduced.idx_qs[jid] + reduced.nqs[jid]] = q_full[
            full.idx_qs[fid]: full.idx_qs[fid] + full.nqs[fid]
        ]
    return q


def prefixed(model: pin.Model, prefix: str) -> pin.Model:
    """A copy of ``model`` with ``prefix`` in front of every joint and frame name but the world."""
    out = pin.Model(model)
    for j in range(1, out.njoints):
        out.names[j] = prefix + out.names[j]
    for f in range(out.nframes):
        if out.frames[f].name != "universe":
            out.frames[f].name = prefix + out.frames[f].name
    return out


def scaled_inertias(model: pin.Model, factor: float,
                    joints: Sequence[int] | None = None) -> pin.Model:
    """A copy of ``model`` with each body's mass and rotational inertia times ``factor``.

    This is seed 001's "M_L, I_L = 5 M_L, 5 I_L": centres of mass stay where they are.
    ``joints`` (indices) limits the scaling to those joints' bodies; ``None`` means all.

    The scaled model goes through :func:`check_mass_matrix`, as a loaded one does: a factor
    such as 1e308 overflows M(q), 1e-308 makes it singular (subnormal inertias next to the
    unscaled arm), and either would give the integrator a non-finite right-hand side.

    Raises
    ------
    ModelError
        If ``factor`` is not a finite number > 0, or the scaled model's mass matrix is not
        finite or singular, or its accelerations under gravity are not finite.
    """
    if not np.isfinite(factor) or factor <= 0:
        raise ModelError(f"mass scale must be a finite number > 0; received {factor!r}")
    out = pin.Model(model)
    for j in range(1, out.njoints) if joints is None else joints:
        inertia = out.inertias[j]
        out.inertias[j] = pin.Inertia(inertia.mass * factor, inertia.lever,
                                      inertia.inertia * factor)
    if factor != 1.0:
        try:
            with np.errstate(all="ignore"):  # the overflow is reported, not warned about
                check_mass_matrix(out, out.name or "the model")
        except ModelError as exc:
            what = str(exc).split(";")[0]
            raise ModelError(f"mass scale {factor:g} makes the model unusable: {what}; use a "
                             "factor nearer 1") from None
    return out
