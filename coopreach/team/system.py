"""N arms in one world: one Pinocchio model for all, the stacked state and its per-arm slices.

A :class:`Team` is built like :meth:`DualArm.from_arms <coopreach.system.DualArm.from_arms>`:
each arm loaded on its own (its URDF or a catalogue robot, placed at its base), joint and frame
names prefixed ``arm0/``, ``arm1/``, …, so N copies of one URDF work. The stacked
configuration ``q`` (Σ nq_i,) and velocity ``v`` follow arm order; one ``aba`` call on the
combined model serves every arm.

:class:`ArmsView` shows one arm, or the pair (i, j) of an edge, to a term written for the
pair (:mod:`coopreach.terms`): its slices are those of the chosen arms inside the team's
stacked state, so a pair term reads and writes the team's arrays directly.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from .._checks import Vector, check_vector
from ..exceptions import DimensionError, ModelError, WrongTypeError
from ..model.robot_model import frame_id, prefixed
from ..system.arm import Arm
from ..system.dual_arm import MirrorPlane
from .graph import MIN_ARMS


def arm_prefix(i: int) -> str:
    """``"arm{i}/"``: the prefix of arm i's joint and frame names in the team's model."""
    return f"arm{i}/"


class Team:
    """N >= 2 arms placed in one world frame.

    Attributes
    ----------
    arms : tuple of Arm
        Each arm on its own (its own model and data).
    model : pinocchio.Model
        The combined model; ``data`` its own ``pin.Data``.
    q_slices, v_slices : tuple of slice
        Where arm i's coordinates sit in the stacked ``q`` and ``v``.
    ee_frame_ids : tuple of int
        Each arm's end-point frame in the combined model.
    task_dim : int
        k, common to every arm.
    """

    def __init__(self, arms: Sequence[Arm]) -> None:
        if isinstance(arms, (str, bytes, Arm)) or not hasattr(arms, "__iter__"):
            raise WrongTypeError(f"a Team takes a list of Arm objects (coopreach.load_arm(...)),"
                                 f" at least {MIN_ARMS}; received {repr(arms)[:60]} "
                                 f"({type(arms).__name__}); give e.g. [arm_a, arm_b, arm_c]")
        arms = tuple(arms)
        if len(arms) < MIN_ARMS:
            raise ModelError(f"a team needs at least {MIN_ARMS} arms; received {len(arms)}")
        for i, arm in enumerate(arms):
            if not isinstance(arm, Arm):
                raise WrongTypeError(
                    f"Team.from_arms needs Arm objects (coopreach.load_arm(...)); arm {i} is "
                    f"{repr(arm)[:60]} ({type(arm).__name__})")
        dims = {a.task_dim for a in arms}
        if len(dims) != 1:
            raise ModelError(f"the arms have task dimensions {[a.task_dim for a in arms]}; "
                             "every arm of a team must have the same k (2 planar, 3 spatial)")
        model = prefixed(arms[0].model, arm_prefix(0))
        for i, arm in enumerate(arms[1:], start=1):
            model = pin.appendModel(model, prefixed(arm.model, arm_prefix(i)), 0,
                                    pin.SE3.Identity())
        model.name = "+".join(a.model.name for a in arms)
        self.model = model
        self.data = model.createData()
        self.arms = arms
        self.n_arms = len(arms)
        self.task_dim = arms[0].task_dim
        qs, vs, start_q, start_v = [], [], 0, 0
        for arm in arms:  # appendModel keeps each arm's joints together, in arm order
            qs.append(slice(start_q, start_q + arm.nq))
            vs.append(slice(start_v, start_v + arm.nv))
            start_q, start_v = start_q + arm.nq, start_v + arm.nv
        self.q_slices, self.v_slices = tuple(qs), tuple(vs)
        self.nq, self.nv = int(model.nq), int(model.nv)
        if self.nv != start_v or self.nq != start_q:
            raise ModelError(f"the combined model has nv = {self.nv}, the arms {start_v}")
        self.ee_frames = tuple(arm_prefix(i) + a.ee_frame for i, a in enumerate(arms))
        self.ee_frame_ids = tuple(frame_id(model, f) for f in self.ee_frames)
        self.planar = all(a.planar for a in arms)
        roots = []
        for i in range(self.n_arms):
            ids = [j for j in range(1, model.njoints)
                   if model.names[j].startswith(arm_prefix(i))]
            roots.append(next(j for j in ids if model.parents[j] not in ids))
        self._arm_roots = tuple(roots)

    @classmethod
    def from_arms(cls, arms: Sequence[Arm]) -> Team:
        """Combine separately loaded arms (each already placed in the world)."""
        return cls(arms)

    def __repr__(self) -> str:
        return f"Team({self.n_arms} arms: {', '.join(a.model.name for a in self.arms)})"

    # ---- stacked state -----------------------------------------------------------------
    def split(self, x: Any, kind: str = "v") -> tuple[Vector, ...]:
        """Split a stacked vector (or (N, size) array) into one part per arm."""
        if kind not in ("q", "v"):
            raise DimensionError(f"kind must be 'q' or 'v'; received {kind!r}")
        x = np.asarray(x)
        size = self.nq if kind == "q" else self.nv
        if x.ndim == 0 or x.shape[-1] != size:
            raise DimensionError(f"stacked {kind} has shape {x.shape}, expected (..., {size}) = "
                                 f"the sum of the {self.n_arms} arms' n{kind}")
        slices = self.q_slices if kind == "q" else self.v_slices
        return tuple(x[..., sl] for sl in slices)

    def join(self, parts: Sequence[Any], kind: str = "v") -> Vector:
        """Stack one vector per arm; ``kind`` is ``"q"`` or ``"v"``."""
        if len(parts) != self.n_arms:
            raise DimensionError(f"join needs one {kind} per arm: {self.n_arms} arms, received "
                                 f"{len(parts)}")
        out = np.empty(self.nq if kind == "q" else self.nv)
        for i, (arm, part) in enumerate(zip(self.arms, parts, strict=True)):
            n = arm.nq if kind == "q" else arm.nv
            sl = (self.q_slices if kind == "q" else self.v_slices)[i]
            out[sl] = check_vector(part, n, f"{kind} of arm {i}", f"n{kind} of {arm.name!r}")
        return out

    def check_q(self, q: Any) -> Vector:
        """Stacked ``q`` checked against the combined model's nq."""
        return check_vector(q, self.nq, "stacked q", f"Σ nq of the team {self.model.name!r}")

    def check_v(self, v: Any, what: str = "stacked v") -> Vector:
        """Stacked ``v`` (or ``tau``) checked against the combined model's nv."""
        return check_vector(v, self.nv, what, f"Σ nv of the team {self.model.name!r}")

    # ---- quantities of the combined model ----------------------------------------------
    def end_points(self, q: Any) -> tuple[Vector, ...]:
        """Every arm's end point (k,), world frame [m]."""
        pin.forwardKinematics(self.model, self.data, self.check_q(q))
        k = self.task_dim
        return tuple(pin.updateFramePlacement(self.model, self.data, f).translation[:k].copy()
                     for f in self.ee_frame_ids)

    def jacobians(self, q: Any) -> tuple[Any, ...]:
        """Each arm's translational Jacobian (k, n_i), world-aligned [m/rad]."""
        pin.computeJointJacobians(self.model, self.data, self.check_q(q))
        pin.updateFramePlacements(self.model, self.data)
        return tuple(pin.getFrameJacobian(self.model, self.data, f, pin.LOCAL_WORLD_ALIGNED)
                     [: self.task_dim, sl].copy()
                     for f, sl in zip(self.ee_frame_ids, self.v_slices, strict=True))

    def mass_matrix(self, q: Any) -> Any:
        """M(q) of every arm, (nv, nv) [kg·m²], block-diagonal."""
        M = pin.crba(self.model, self.data, self.check_q(q))
        return np.triu(M) + np.triu(M, 1).T

    def gravity(self, q: Any) -> Vector:
        """g(q) of every arm (nv,) [N·m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.check_q(q)).copy()

    def gravity_potentials(self, q: Any) -> tuple[float, ...]:
        """Each arm's gravity potential P_i [J] (0 for planar teams), as for a DualArm."""
        if self.planar:
            return (0.0,) * self.n_arms
        pin.centerOfMass(self.model, self.data, self.check_q(q), True)
        grav = np.asarray(self.model.gravity.linear)
        d = self.data
        return tuple(-d.mass[r] * float(grav @ d.oMi[r].act(d.com[r])) for r in self._arm_roots)

    def forward_dynamics(self, q: Any, v: Any, tau: Any) -> Vector:
        """a = M⁻¹(τ − h) of every arm (one ABA call) (nv,) [rad/s²]."""
        return pin.aba(self.model, self.data, self.check_q(q), self.check_v(v),
                       self.check_v(tau, "stacked tau")).copy()

    def integrate(self, q: Vector, dq: Vector) -> Vector:
        """q ⊕ dq on the combined configuration manifold (``pin.integrate``)."""
        return pin.integrate(self.model, q, dq)

    @property
    def euclidean(self) -> bool:
        """True if every joint has nq = nv and integrates by addition (revolute, prismatic)."""
        return self.nq == self.nv and all(
            self.model.joints[j].shortname().startswith(("JointModelR", "JointModelP"))
            and "Unbounded" not in self.model.joints[j].shortname()
            for j in range(1, self.model.njoints))

    def view(self, arms: Sequence[int]) -> ArmsView:
        """The arms ``arms`` ((i, i) for one arm, (i, j) for an edge) as a pair term sees them."""
        return ArmsView(self, tuple(arms))


class ArmsView:
    """Two arms (i, j) of a team, shaped as a pair term reads a DualArm.

    ``q_slices``/``v_slices`` are the chosen arms' slices in the team's stacked state, ``nq``
    and ``nv`` the team's, ``left``/``right`` the chosen arms. One arm is shown as (i, i),
    so that a left-arm and a right-arm term both act on it.
    """

    def __init__(self, team: Team, arms: tuple[int, ...]) -> None:
        self.team = team
        self.arms = arms
        self.q_slices = tuple(team.q_slices[i] for i in arms)
        self.v_slices = tuple(team.v_slices[i] for i in arms)
        self.nq, self.nv = team.nq, team.nv
        self.left, self.right = team.arms[arms[0]], team.arms[arms[-1]]
        self.task_dim = team.task_dim
        self.model, self.data = team.model, team.data
        self.planar = team.planar
        self.euclidean = team.euclidean
        self.ee_frame_ids = tuple(team.ee_frame_ids[i] for i in arms)
        self.mirror_plane = MirrorPlane()

    def pick(self, values: Any) -> Any:
        """The chosen arms' entries of a per-arm tuple (``None`` stays ``None``)."""
        return None if values is None else tuple(values[i] for i in self.arms)

    def end_points(self, q: Any) -> tuple[Vector, ...]:
        """The chosen arms' end points [m]."""
        return self.pick(self.team.end_points(q))

    def jacobians(self, q: Any) -> tuple[Any, ...]:
        """The chosen arms' Jacobians [m/rad]."""
        return self.pick(self.team.jacobians(q))

    def mass_matrix(self, q: Any) -> Any:
        """The team's M(q) [kg·m²]."""
        return self.team.mass_matrix(q)

    def gravity(self, q: Any) -> Vector:
        """The team's g(q) [N·m]."""
        return self.team.gravity(q)

    def gravity_potentials(self, q: Any) -> tuple[float, ...]:
        """The chosen arms' gravity potentials [J]."""
        return self.pick(self.team.gravity_potentials(q))
