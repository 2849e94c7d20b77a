r"""Energy terms: a term given by its storage V and its Rayleigh function R, the rest derived.

A subclass of :class:`EnergyTerm` is a frozen dataclass whose fields are its parameters and
defines ``potential(self, a)`` (the storage V [J]) and/or ``rayleigh(self, a)`` (R ≥ 0 with
R(q, 0) = 0 [W], e.g. ½ vᵀ D v), written with Python arithmetic and :mod:`coopreach.sym` on
the symbols of ``a`` (:class:`EnergyArgs`): joint positions ``a.q_left``, ``a.q_right`` [rad],
velocities ``a.v_left``, ``a.v_right`` [rad/s] and end points ``a.x_left``, ``a.x_right``
(world frame [m]). coopreach differentiates them exactly (CasADi) and derives

.. math::

    \tau_\text{cons} = -\frac{\partial V}{\partial q} - J^T \frac{\partial V}{\partial x},
    \qquad \tau_\text{diss} = -\frac{\partial R}{\partial v}, \qquad
    \text{dissipation} = v^T \frac{\partial R}{\partial v}, \qquad \text{storage} = V,

J the translational end-point Jacobians of the loop (``LOCAL_WORLD_ALIGNED``). The storage
is then minus the potential of the conservative torque by construction, and the power of the
dissipative torque is minus the dissipation rate: the loop's power balance closes for any
V, and the term is passive whenever v·∂R/∂v ≥ 0 (true for R ≥ 0 convex in v).

The derivatives are built once per term and arm size, then evaluated numerically through
compiled C (:mod:`coopreach.sym.codegen`, cached on disk) or, without a C compiler, CasADi's
interpreter; :meth:`EnergyTerm.describe` (and so the run's ``info["terms"]``) says which.
Compiled, the term is an engine primitive (:class:`~coopreach.terms.primitives.EnergyBlock`:
the engine calls the generated ``engine`` function, torque and dissipation rate, by its
address, with the end points and Jacobians of its own kinematics); interpreted, its
:meth:`~EnergyTerm.primitives` are ``None`` and it runs on the Python reference path.

Checked when a loop is built with the term (:meth:`EnergyTerm.conditions`) on
:data:`N_SAMPLES` seeded states: V and R are scalars, V reads no velocity, R ≥ 0,
R(q, 0) = 0 and v·∂R/∂v ≥ 0, and every derivative is finite; at run time a non-finite
derivative (a kink such as ‖e‖ at e = 0) raises where it is met.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Vector
from ..exceptions import CoopreachError, DimensionError, GainError
from .base import Condition, LoopState, Samples, Term
from .primitives import EnergyBlock

if TYPE_CHECKING:
    from ..sym.codegen import Evaluator
    from ..system.dual_arm import DualArm

N_SAMPLES = 24
"""Seeded states on which a new term's V and R are checked (plus the state q = v = 0)."""
SAMPLE_TOL = 1e-12
"""R ≥ −tol, abs(R(q, 0)) ≤ tol and v·∂R/∂v ≥ −tol, tol relative to max(1, abs(R)) on the
samples: round-off of a few products of O(1) numbers is ~1e-15."""


@dataclass(frozen=True)
class EnergyArgs:
    """The symbols a term's ``potential`` and ``rayleigh`` read (CasADi column vectors).

    Attributes
    ----------
    q_left, q_right : casadi.SX, shape (n_left,), (n_right,)
        Joint positions [rad].
    v_left, v_right : casadi.SX
        Joint velocities [rad/s].
    x_left, x_right : casadi.SX, shape (k,)
        End points, world frame [m].
    n_left, n_right, k : int
        Joints per arm and task dimension.
    """

    q_left: Any
    q_right: Any
    v_left: Any
    v_right: Any
    x_left: Any
    x_right: Any
    n_left: int
    n_right: int
    k: int


@dataclass
class _Built:
    """The derived functions of one term on arms of one size, and what they read."""

    ev: Evaluator
    uses_x: bool
    sizes: tuple[int, int, int]
    validated: bool = False

    def __post_init__(self) -> None:
        f = self.ev.functions
        self.torque, self.storage, self.rate = f["torque"], f["storage"], f["rate"]
        self.direct = self.ev.direct or None  # ctypes calls of the compiled C, or None
        self.total = self.ev.direct.get("total")  # the hot path, compiled only
        nl, nr, k = self.sizes
        self.x0 = np.zeros(2 * k)
        self.J0 = (np.zeros((k, nl)), np.zeros((k, nr)))


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


@dataclass(frozen=True, eq=False)
class EnergyTerm(Term):
    """A term given by ``potential(a)`` (V [J]) and/or ``rayleigh(a)`` (R [W]); see the module.

    Subclass it as a frozen dataclass of the parameters::

        @dataclass(frozen=True)
        class HardeningSpring(EnergyTerm):
            k1: float = 20.0      # [N·m/rad]
            k3: float = 50.0      # [N·m/rad³]

            def potential(self, a):
                e = a.q_left + a.q_right          # mirror S = −I
                r2 = sym.dot(e, e)
                return 0.5 * self.k1 * r2 + 0.25 * self.k3 * r2 ** 2

    ``kind`` defaults to the class name in snake case; ``part`` (the storage part) to
    ``"coupling"`` (set ``part: ClassVar[str] = "left"`` for a term of one arm).
    """

    kind: ClassVar[str] = "energy_term"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "kind" not in cls.__dict__:
            cls.kind = _snake(cls.__name__)

    def __post_init__(self) -> None:
        cls = type(self)
        params = cls.__dict__.get("__dataclass_params__")
        if cls is not EnergyTerm and (params is None or not params.frozen):
            raise CoopreachError(
                f"the energy term {cls.__name__} is not a frozen dataclass; decorate it with "
                "@dataclasses.dataclass(frozen=True) (its fields are its parameters)")
        if (cls.potential is EnergyTerm.potential and cls.rayleigh is EnergyTerm.rayleigh):
            raise CoopreachError(f"the energy term {cls.__name__} defines neither potential(a) "
                                 "nor rayleigh(a); define at least one")

    # ---- what a subclass writes ----------------------------------------------------------
    def potential(self, a: EnergyArgs) -> Any:
        """The storage V [J] as an expression of ``a`` (0: no storage)."""
        return 0.0

    def rayleigh(self, a: EnergyArgs) -> Any:
        """The Rayleigh function R ≥ 0, R(q, 0) = 0 [W] as an expression of ``a`` (0: none)."""
        return 0.0

    # ---- derived -------------------------------------------------------------------------
    def fields(self) -> dict[str, Any]:
        """The parameters: ``{field name: value}``."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def _scalar(self, expr: Any, what: str) -> Any:
        import casadi as ca

        if isinstance(expr, int | float | np.floating | np.integer):
            return ca.SX(float(expr))
        if isinstance(expr, np.ndarray) and expr.size == 1:
            return ca.SX(float(expr.ravel()[0]))
        if not isinstance(expr, ca.SX | ca.DM):
            raise DimensionError(
                f"{type(self).__name__}.{what}(a) returned {type(expr).__name__}; expected a "
                "scalar expression of a's symbols (use coopreach.sym, not numpy or math)")
        expr = ca.SX(expr)
        if expr.shape != (1, 1):
            raise DimensionError(
                f"{type(self).__name__}.{what}(a) returned an expression of shape {expr.shape}; "
                f"expected a scalar [{'J' if what == 'potential' else 'W'}]; sum it, e.g. "
                "sym.sum(...) or sym.dot(e, e)")
        return expr

    def _build(self, system: DualArm) -> _Built:
        nl, nr, k = system.left.nv, system.right.nv, system.task_dim
        cache = self.__dict__.setdefault("_energy_built", {})
        key = (nl, nr, k)
        if key in cache:
            return cache[key]
        import casadi as ca  # imported at first use: `import coopreach` stays light

        from ..sym.codegen import evaluator

        qs, vs = system.q_slices, system.v_slices
        if (system.nq != system.nv or qs[0] != vs[0] or qs[1] != vs[1]
                or vs[0] != slice(0, nl) or vs[1] != slice(nl, nl + nr)):
            raise DimensionError(
                f"an energy term needs arms whose q and v have the same size and order (left "
                f"then right); received nq = {system.nq}, nv = {system.nv}, q slices {qs}, "
                f"v slices {vs}; use arms of revolute or prismatic joints")
        sx = ca.SX.sym
        a = EnergyArgs(sx("q_left", nl), sx("q_right", nr), sx("v_left", nl), sx("v_right", nr),
                       sx("x_left", k), sx("x_right", k), nl, nr, k)
        V = self._scalar(self.potential(a), "potential")
        R = self._scalar(self.rayleigh(a), "rayleigh")
        q, v = ca.vertcat(a.q_left, a.q_right), ca.vertcat(a.v_left, a.v_right)
        x = ca.vertcat(a.x_left, a.x_right)
        if ca.depends_on(V, v):
            raise DimensionError(
                f"{type(self).__name__}.potential(a) reads the velocities v; a storage of this "
                "kind is a function of q and x only (put velocity terms in rayleigh(a))")
        uses_x = bool(ca.depends_on(V, x) or ca.depends_on(R, x))
        J_left, J_right = sx("J_left", k, nl), sx("J_right", k, nr)
        dVdq, dVdx, dRdv = ca.gradient(V, q), ca.gradient(V, x), ca.gradient(R, v)
        cons = ca.densify(-(dVdq + ca.vertcat(J_left.T @ dVdx[:k], J_right.T @ dVdx[k:])))
        diss = ca.densify(-dRdv)
        V, rate, R = ca.densify(V), ca.densify(ca.dot(v, dRdv)), ca.densify(R)
        functions = {
            "total": ca.Function("total", [q, v, x, J_left, J_right], [cons + diss]),
            "engine": ca.Function("engine", [q, v, x, J_left, J_right], [cons + diss, rate]),
            "torque": ca.Function("torque", [q, v, x, J_left, J_right], [cons, diss],
                                  ["q", "v", "x", "J_left", "J_right"], ["cons", "diss"]),
            "storage": ca.Function("storage", [q, x], [V], ["q", "x"], ["V"]),
            "rate": ca.Function("rate", [q, v, x], [rate, R],
                                ["q", "v", "x"], ["rate", "R"]),
        }
        built = _Built(evaluator(functions), uses_x, key)
        cache[key] = built
        return built

    def _validate(self, system: DualArm, built: _Built) -> None:
        """The sample checks of the module docstring (once per arm size)."""
        if built.validated:
            return
        rng = np.random.default_rng(0)
        name = type(self).__name__
        states = [(np.zeros(system.nq), np.zeros(system.nv))]
        states += [(rng.uniform(-1.2, 1.2, system.nq), rng.uniform(-1.0, 1.0, system.nv))
                   for _ in range(N_SAMPLES)]
        for q, v in states:
            x = np.concatenate(system.end_points(q))
            JL, JR = system.jacobians(q)
            cons, diss = (np.asarray(o).ravel() for o in built.torque(q, v, x, JL, JR))
            rate, R = (float(o) for o in built.rate(q, v, x))
            R0 = float(built.rate(q, np.zeros_like(v), x)[1])
            V = float(built.storage(q, x))
            at = f"q = {np.round(q, 4).tolist()}, v = {np.round(v, 4).tolist()}"
            if not (np.all(np.isfinite(cons)) and np.all(np.isfinite(diss))
                    and np.isfinite(V) and np.isfinite(rate)):
                raise DimensionError(
                    f"{name}: a derivative of its potential or rayleigh is not finite at {at} "
                    "(not differentiable there); smooth the expression, e.g. "
                    "sym.sqrt(sym.dot(e, e) + eps**2) for ‖e‖")
            tol = SAMPLE_TOL * max(1.0, abs(R))
            for bad, what in ((R < -tol, f"R = {R:.3g} < 0"),
                              (abs(R0) > tol, f"R(q, 0) = {R0:.3g} ≠ 0"),
                              (rate < -tol, f"v·∂R/∂v = {rate:.3g} < 0 (it would inject power)")):
                if bad:
                    raise GainError(
                        f"{name}.rayleigh(a) is not a Rayleigh function: {what} at {at}; "
                        "expected R ≥ 0, R(q, 0) = 0 and v·∂R/∂v ≥ 0 (e.g. ½ vᵀ D v with "
                        "D ⪰ 0, or Σ c log cosh(v) with c ≥ 0)")
        built.validated = True

    def built(self, system: DualArm) -> _Built:
        """The derived functions on ``system``'s arm sizes (built and checked at first use)."""
        b = self._build(system)
        if not b.validated:
            self._validate(system, b)
        return b

    @property  # type: ignore[override]
    def needs(self) -> frozenset[str]:
        """``{"x", "J"}`` when V or R reads the end points, else nothing."""
        b = self.__dict__.get("_energy_built")
        if not b:
            return frozenset({"x", "J"})  # before the first build: ask for what it may read
        return frozenset({"x", "J"}) if next(iter(b.values())).uses_x else frozenset()

    def _x_J(self, s: LoopState, b: _Built, J: bool = True) -> tuple[Any, Any, Any]:
        if not b.uses_x:
            return b.x0, b.J0[0], b.J0[1]
        xs = s.x if s.x is not None else s.system.end_points(s.q)
        x = np.concatenate(xs)
        if not J:
            return x, b.J0[0], b.J0[1]
        Js = s.J if s.J is not None else s.system.jacobians(s.q)
        return x, Js[0], Js[1]

    def _not_finite(self, s: LoopState) -> DimensionError:
        return DimensionError(
            f"{type(self).__name__}: its torque is not finite at t = {s.t:.6g} s, "
            f"q = {np.round(s.q, 6).tolist()}, v = {np.round(s.v, 6).tolist()} (an "
            "expression not differentiable there, e.g. ‖e‖ at e = 0); smooth it, e.g. "
            "sym.sqrt(sym.dot(e, e) + eps**2)")

    def _torques(self, s: LoopState) -> tuple[Vector, Vector]:
        b = self.built(s.system)
        x, JL, JR = self._x_J(s, b)
        cons, diss = b.torque(s.q, s.v, x, JL, JR)
        cons, diss = cons.full().ravel(), diss.full().ravel()
        if not (np.all(np.isfinite(cons)) and np.all(np.isfinite(diss))):
            raise self._not_finite(s)
        return cons, diss

    def conservative(self, s: LoopState) -> Vector:
        """−∂V/∂q − Jᵀ ∂V/∂x (nv,) [N·m]."""
        return self._torques(s)[0]

    def dissipative(self, s: LoopState) -> Vector:
        """−∂R/∂v (nv,) [N·m]."""
        return self._torques(s)[1]

    def torque(self, s: LoopState) -> Vector:
        """Conservative plus dissipative (nv,) [N·m]."""
        cons, diss = self._torques(s)
        return cons + diss

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """In place: one call of the compiled C (or two of the interpreter)."""
        b = self.built(s.system)
        if b.total is None:
            cons, diss = self._torques(s)
            tau += cons
            tau += diss
            return
        x, JL, JR = self._x_J(s, b)
        # a matrix input is read column-major: Jᵀ's C-order data is J's
        out = b.total(np.ascontiguousarray(s.q, dtype=float),
                      np.ascontiguousarray(s.v, dtype=float), x,
                      np.ascontiguousarray(JL.T), np.ascontiguousarray(JR.T))[0]
        if not np.isfinite(out).all():
            raise self._not_finite(s)
        tau += out

    def storage(self, s: LoopState) -> float:
        """V [J]."""
        b = self.built(s.system)
        x = self._x_J(s, b, J=False)[0]
        if b.direct is not None:
            return float(b.direct["storage"](np.ascontiguousarray(s.q, dtype=float), x)[0][0])
        return float(b.storage(s.q, x))

    def storage_samples(self, samples: Samples) -> Vector:
        """V at every sample [J]."""
        b = self.built(samples.system)
        N = len(samples.t)
        X = np.hstack(samples.x) if b.uses_x else np.zeros((N, 2 * b.sizes[2]))
        if b.direct is not None:  # every sample in one C call
            return b.direct["storage"].rows(samples.q, X)[0][:, 0]
        if N == 0:
            return np.zeros(0)
        return np.asarray(b.storage.map(N)(samples.q.T, X.T)).ravel()

    def dissipation(self, s: LoopState) -> float:
        """v·∂R/∂v [W] (≥ 0 on the samples checked at first use)."""
        b = self.built(s.system)
        x = self._x_J(s, b, J=False)[0]
        if b.direct is not None:
            return float(b.direct["rate"](np.ascontiguousarray(s.q, dtype=float),
                                          np.ascontiguousarray(s.v, dtype=float), x)[0][0])
        return float(b.rate(s.q, s.v, x)[0])

    # ---- theory, compilation, description -----------------------------------------------
    def primitives(self, system: DualArm) -> tuple[EnergyBlock] | None:
        """The engine's block calling the compiled C, or ``None`` when it is interpreted."""
        b = self.built(system)
        call = (b.direct or {}).get("engine")
        if call is None:
            return None
        return (EnergyBlock(call.address, call.work, b.uses_x, call),)

    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """None: V and R are checked (raising) when ``system`` is given, see the module."""
        if system is not None:
            self.built(system)
        return ()

    def evaluation(self) -> str:
        """How the derived functions are evaluated: ``"compiled C …"`` or why interpreted."""
        b = self.__dict__.get("_energy_built")
        if not b:
            return "not built yet"
        return next(iter(b.values())).ev.note

    def describe(self) -> str:
        """``kind(part; energy term, compiled C | CasADi interpreter: why)``."""
        b = self.__dict__.get("_energy_built")
        how = ""
        if b:
            ev = next(iter(b.values())).ev
            how = "; compiled C" if ev.backend == "C" else f"; {ev.note}"
        return f"{self.kind}({self.part}; energy term{how})"
