r"""Named team scenarios (N arms on a coupling graph), registered with the tag ``"team"``.

- ``linear-1dof-ring`` (SPEC §9): N unit-inertia 1-DOF arms (``urdf/linear_1dof.urdf``,
  turning about world z, g = 0) on a ring with unit weights; no reaching or regulation term;
  each arm damped by K_d, each edge a P+d spring of gain K_c whose far end is seen ``delay``
  late (own state current). Its exact delay margin is :func:`coopreach.team.ring_delay_margin`.
- ``panda4-table-ring``: four Pandas around a table, bases 0.55 m from its centre and 90°
  apart, each facing the centre, reach one point above it (0, 0, 0.4) m under gravity
  (g(q) compensated), on a ring whose every edge carries the mirror map about the bisector of
  its two bases (derived and checked: (−, +, −, +, −, +, −), the Panda pair's); the Panda
  pair's gains (K_p = 60 I N/m, K_d = diag(5, 5, 3, 3, 0.6, 0.6, 0.3), K_c = k_p λ = 6 I).
- ``planar2-three-ring``: three of seed 000's planar 2-link arms around one target, bases
  120° apart facing it, on a ring with seed 000's gains (K_p = 40 I N/m, K_d = diag(4, 1),
  K_c = k_p λ = 20 I N·m/rad); the rotation that carries one base onto the next carries one
  arm's motion onto the next arm's with the same joint angles, so S_ij = +I.

Every team scenario runs with every edge kind (``coopreach run NAME --coupling KIND``, KIND
one of ``none``, ``spring``, ``damper``, ``output``): a spring's gain is ``Kc``, a damper's
and an output coupling's ``Dc`` = K_d λ (λ the decks' 0.5, the Panda pair's 0.1), with
``Lambda``.

A team scenario is a :class:`TeamScenario`; :data:`SETTABLE` are the parameters of
:data:`coopreach.scenarios.settings.PARAMETERS` it takes from ``--set`` (each declared once
there), :data:`SETTABLE_RUN` the run settings.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from .._checks import Vector
from ..exceptions import CoopreachError, GainError, OptionError
from ..model.planar import URDF_DIR
from ..system.arm import load_arm
from ..team import (
    EDGE_KINDS,
    CouplingGraph,
    Team,
    TeamLoop,
    TeamTrajectory,
    ring_delay_margin,
    simulate_team,
    team_loop,
)
from ..team.mirror import with_mirror_maps
from .registry import register as _register_any

SETTABLE = ("n_arms", "graph", "edge_weights", "delay", "Kd", "Kc", "Dc", "Lambda", "t_final")
"""The parameters of :data:`~coopreach.scenarios.settings.PARAMETERS` a team scenario takes."""
SETTABLE_RUN = ("dt_out", "method", "rtol", "atol", "enforce_theorem")
"""The run settings it takes."""
TEAM_COUPLINGS = ("none", *EDGE_KINDS)
"""The edge kinds a team scenario's ``coupling`` takes."""
RING_START_6 = (0.1, -0.05, 0.02, 0.0, 0.03, -0.08)
"""The ring's start for N = 6 [rad]; for other N arm i starts at ``RING_START_6[i % 6]``."""


def _ring_start(n: int) -> Vector:
    return np.array([RING_START_6[i % len(RING_START_6)] for i in range(n)])


@dataclass(frozen=True, eq=False)
class TeamScenario:
    """N arms, their coupling graph, gains and start.

    Attributes
    ----------
    name, description, source, arms : str
    build_team : callable
        ``(n_arms, with_visuals=False) -> Team``; with visuals for the viewer
        (:meth:`viewer_system`).
    n_arms : int
        N.
    n_arms_range : tuple of int
        The N the scenario is defined for (inclusive).
    graph : str
        A named graph (:data:`coopreach.team.GRAPHS`).
    coupling : str
        The edges' kind (:data:`coopreach.team.EDGE_KINDS`).
    Kc : float or list
        Stiffness of a spring edge [N·m/rad].
    Dc : float or list
        Damping of a damper or output edge [N·m·s/rad] (``Lambda`` [1/s] the output's Λ).
    Kd : float or list
        Every arm's joint damping [N·m·s/rad].
    delay : float
        T [s]: every arm sees its neighbours' signals this late (own state current).
    law : str
        ``"none"``, ``"reaching"`` or ``"joint"``.
    Kp, x_d : optional
        The reaching law's stiffness [N/m] and target (world frame [m]).
    start : callable
        ``(n_arms) -> q0`` (stacked) [rad]; at rest, constant past.
    sign_map : float, list or "mirror"
        S of every edge, or ``"mirror"``: each edge's mirror map, derived from the arms.
    edge_weights : list of float or None
        w_ij > 0 of each edge, in the graph's edge order
        (:meth:`~coopreach.team.CouplingGraph.edge_order`); ``None``: every weight 1.
    t_final : float
        Default duration [s].
    """

    name: str
    description: str
    source: str
    arms: str
    build_team: Callable[..., Team]
    n_arms: int
    n_arms_range: tuple[int, int]
    graph: str
    coupling: str
    Kc: Any
    Kd: Any
    delay: float
    start: Callable[[int], Vector]
    law: str = "none"
    Kp: Any = None
    x_d: Any = None
    sign_map: Any = 1.0
    Dc: Any = None
    Lambda: Any = None
    t_final: float = 10.0
    edge_weights: Any = None
    settable: tuple[str, ...] = field(default=SETTABLE)
    oracle: Callable[[TeamScenario], dict[str, float]] | None = None
    """What theory predicts for this run (summary entries), or ``None``."""

    def __post_init__(self) -> None:
        lo, hi = self.n_arms_range
        n = self.n_arms
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not lo <= n <= hi:
            raise OptionError(f"scenario {self.name!r} takes n_arms from {lo} to {hi}; received "
                              f"{n!r}")
        if isinstance(self.delay, bool) or not isinstance(self.delay, (int, float)) or not (
                np.isfinite(self.delay) and self.delay >= 0):
            raise OptionError(f"scenario {self.name!r}: delay must be a number of seconds >= 0; "
                              f"received {self.delay!r}")
        for gain in ("Kc", "Kd", "Dc", "Lambda"):  # each checked, also when the coupling
            _check_gain_values(self.name, gain, getattr(self, gain))  # does not use it
        if self.edge_weights is not None:
            self._weighted(CouplingGraph.named(self.graph, int(n)))

    def _weighted(self, graph: CouplingGraph) -> CouplingGraph:
        """``graph`` with :attr:`edge_weights` (unchanged when ``None``).

        Raises
        ------
        OptionError
            Not one weight per edge (the message names the graph's edges in their order), or
            a weight that is not a finite number > 0.
        """
        if self.edge_weights is None:
            return graph
        weights = self.edge_weights
        if isinstance(weights, np.ndarray):
            weights = weights.tolist()
        try:
            return graph.with_weights(weights)
        except CoopreachError as exc:
            raise OptionError(f"scenario {self.name!r}: edge_weights: {exc}") from None

    @cached_property
    def system(self) -> Team:
        """The team of N arms."""
        return self.build_team(int(self.n_arms))

    def viewer_system(self) -> Team:
        """The team with its arms' visual geometry loaded (for the meshcat viewer)."""
        return self.build_team(int(self.n_arms), True)

    def coupling_graph(self) -> CouplingGraph:
        """The graph, with the scenario's sign map on every edge.

        ``"mirror"``: each edge's map derived from the arms' geometry
        (:mod:`coopreach.team.mirror`).
        """
        if isinstance(self.sign_map, str):
            return self._weighted(with_mirror_maps(self.system, CouplingGraph.named(
                self.graph, int(self.n_arms))))
        n = self.system.arms[0].nv
        S = np.broadcast_to(np.asarray(self.sign_map, dtype=float), (n,)).copy()
        return self._weighted(CouplingGraph.named(self.graph, int(self.n_arms), sign_map=S))

    def closed_loop(self, enforce_theorem: bool = True) -> TeamLoop:
        """The team's loop: damping and law on every arm, the coupling on every edge."""
        gain = self.Kc if self.coupling == "spring" else self.Dc
        if self.coupling in ("damper", "output") and gain is None:
            raise OptionError(f"scenario {self.name!r} gives no damping gain Dc for its "
                              f"{self.coupling} edges")
        return team_loop(self.system, self.coupling_graph(), self.coupling, gain, self.Kd,
                         law=self.law, Kp=self.Kp, x_d=self.x_d, Lambda=self.Lambda,
                         delay=float(self.delay), enforce_theorem=enforce_theorem)

    def q0(self) -> Vector:
        """The stacked start [rad] (at rest)."""
        return np.asarray(self.start(int(self.n_arms)), dtype=float)

    def simulate(self, t_final: float | None = None, *, enforce_theorem: bool = True,
                 **kwargs: Any) -> TeamTrajectory:
        """Run it from rest; keyword arguments go to :func:`coopreach.team.simulate_team`."""
        loop = self.closed_loop(enforce_theorem)
        info = dict(kwargs.pop("info", None) or {})
        info.setdefault("scenario", self.name)
        if self.oracle is not None:
            info["oracle"] = self.oracle(self)
        if self.edge_weights is not None:
            info.setdefault("edge_weights", [float(w) for w in np.ravel(self.edge_weights)])
        return simulate_team(loop, self.q0(), np.zeros(self.system.nv),
                             self.t_final if t_final is None else t_final, info=info, **kwargs)


def _check_gain_values(scenario: str, name: str, value: Any) -> None:
    """Refuse a gain that is not numbers, not finite, or a negative scalar (``None`` passes).

    The shapes are checked where the team is built (they depend on the arms); this check
    runs for every gain, so that a gain the coupling does not use (a damper's ``Dc`` on a
    spring ring) cannot hold a NaN or a string unnoticed.
    """
    if value is None:
        return

    def numbers(v: Any) -> list[float]:
        if isinstance(v, (str, bytes)):
            raise TypeError(v)
        if np.ndim(v) == 0 and not isinstance(v, (list, tuple)):
            return [float(v)]
        return [x for item in v for x in numbers(item)]

    try:
        flat = numbers(value)
    except (TypeError, ValueError):
        raise GainError(f"scenario {scenario!r}: {name} must be a number, a list or a matrix "
                        f"of numbers; received {value!r}; give e.g. {name}=2.0") from None
    if not all(np.isfinite(flat)):
        raise GainError(f"scenario {scenario!r}: {name} must be finite; received {value!r}; "
                        "give finite numbers")
    if np.ndim(value) == 0 and flat[0] < 0:
        raise GainError(f"scenario {scenario!r}: {name} must be >= 0; received {value!r}; give "
                        "a gain >= 0")


def configure_team(base: TeamScenario, values: dict[str, Any], *,
                   t_final: float | None = None) -> tuple[TeamScenario, str, float]:
    """``(scenario, coupling, t_final)`` of ``base`` with the checked parameter ``values``.

    The team's counterpart of :func:`coopreach.scenarios.settings.configure`, used by a
    sweep's runs: the :data:`SETTABLE` names (``n_arms``, ``graph``, ``edge_weights``,
    ``delay``, ``Kd``, ``Kc``, ``Dc``, ``Lambda``) replace the scenario's fields of that
    name, ``coupling`` its edge kind; the duration [s] is ``values``' ``t_final``, then
    ``t_final``, then the scenario's.

    Raises
    ------
    OptionError
        An ``n_arms`` outside the scenario's range, a coupling that is not an edge kind,
        ``edge_weights`` that are not one number > 0 per edge of the graph.
    """
    coupling = values.get("coupling", base.coupling)
    if coupling not in TEAM_COUPLINGS:
        raise OptionError(f"scenario {base.name!r} is a team: its coupling is one of "
                          f"{', '.join(TEAM_COUPLINGS)}; received {coupling!r}")
    fields_ = {k: v for k, v in values.items() if k in SETTABLE and k != "t_final"}
    sc = replace(base, coupling=coupling, **fields_)
    duration = values.get("t_final", base.t_final if t_final is None else t_final)
    return sc, coupling, float(duration)


def register(name: str) -> Callable[[Callable[[], TeamScenario]], Callable[[], TeamScenario]]:
    """Decorator registering a team scenario factory under ``name`` (once), tag ``team``."""
    return _register_any(name, tags=("team",))


# ---- the linear ring ---------------------------------------------------------------------
VIEW_RING_RADIUS = 0.6
"""Where the viewer draws the 1-DOF arms [m]: arm i's hub at this distance from the centre,
at the angle 2πi/N, its bar pointing outwards at q = 0. The model puts every hub at the
origin (their dynamics, about z with g = 0, do not depend on where it is), where they would
hide each other."""


def _one_dof_team(n: int, with_visuals: bool = False) -> Team:
    import pinocchio as pin

    path = URDF_DIR / "linear_1dof.urdf"
    arms = []
    for i in range(n):
        base = None
        if with_visuals:  # spread on a ring for the viewer (VIEW_RING_RADIUS)
            phi = 2.0 * np.pi * i / n
            base = pin.SE3(pin.utils.rotate("z", phi), VIEW_RING_RADIUS * np.array(
                [np.cos(phi), np.sin(phi), 0.0]))
        arms.append(load_arm(path, "end_point", name=f"arm{i}", base_placement=base,
                             with_visuals=with_visuals))
    return Team.from_arms(arms)


def _ring_oracle(sc: TeamScenario) -> dict[str, float]:
    """The exact margins of the ring and the graph condition's bound on the delay [s].

    Nothing when the gains are not one number each (the closed form is for equal arms), when
    the edges' weights differ (the closed form is for one weight w on every edge: the bound
    is then b / (2 w k_c)), or on another graph than the ring or another coupling than the
    spring (the closed form is the ring's P+d).
    """
    if sc.graph != "ring" or sc.coupling != "spring":
        return {}
    Kd, Kc = np.asarray(sc.Kd, dtype=float), np.asarray(sc.Kc, dtype=float)
    if Kd.size != 1 or Kc.size != 1:
        return {}
    w = 1.0
    if sc.edge_weights is not None:
        weights = np.asarray(sc.edge_weights, dtype=float).ravel()
        if not np.all(weights == weights[0]):
            return {}
        w = float(weights[0])
    b, k = float(Kd.ravel()[0]), float(Kc.ravel()[0])
    m = ring_delay_margin(int(sc.n_arms), Kd=b, Kc=k, weight=w)
    return {"delay_s": float(sc.delay), "delay_margin_sync_s": m.T_sync,
            "delay_margin_consensus_s": m.T_consensus,
            "delay_condition_bound_s": b / (2.0 * w * k)}


@register("linear-1dof-ring")
def linear_1dof_ring() -> TeamScenario:
    """SPEC §9: N unit inertias on a ring of delayed P+d springs, whose margin is exact."""
    return TeamScenario(
        name="linear-1dof-ring",
        description="N 1-DOF unit inertias on a ring of P+d springs, far ends delayed (the "
                    "exact oracle of delays on a graph)",
        source="Nuño, Ortega, Basañez & Hill 2011 (P+d on a graph), SPEC §9",
        arms="N x 1-DOF unit inertia",
        build_team=_one_dof_team,
        n_arms=6,
        n_arms_range=(3, 12),
        graph="ring",
        coupling="spring",
        Kc=1.0,
        Kd=1.0,
        Dc=1.0,
        Lambda=1.0,
        delay=0.0,
        start=_ring_start,
        t_final=120.0,
        oracle=_ring_oracle,
    )


# ---- three planar arms around one target ---------------------------------------------------
THREE_RADIUS = 0.3
"""Distance of each base from the common target [m] (seed 000: target 0.3 m from the base)."""
THREE_START = ((-np.pi / 2, 0.0), (80 * np.pi / 180, 0.0), (np.pi / 6, np.pi / 3))
"""Start postures [rad]: seed 000's left (−90°, 0°) and right (80°, 0°), and (30°, 60°)."""


def _bases_around(n: int, radius: float) -> list[Any]:
    """``n`` base placements (world frame) evenly on a circle of ``radius`` [m].

    Arm i stands at the angle 2 pi i / n about the origin, turned to face the centre.
    """
    import pinocchio as pin

    bases = []
    for i in range(n):
        phi = 2.0 * np.pi * i / n
        bases.append(pin.SE3(pin.utils.rotate("z", phi + np.pi),
                             np.array([radius * np.cos(phi), radius * np.sin(phi), 0.0])))
    return bases


def _three_planar_team(n: int, with_visuals: bool = False) -> Team:
    return Team.from_arms([load_arm("planar_2link_a", "end_point", name=f"arm{i}",
                                    base_placement=base, with_visuals=with_visuals)
                           for i, base in enumerate(_bases_around(n, THREE_RADIUS))])


@register("planar2-three-ring")
def planar2_three_ring() -> TeamScenario:
    """Three seed 000 arms around one target, bases 120° apart, on a ring (S = +I)."""
    return TeamScenario(
        name="planar2-three-ring",
        description="three planar 2-link arms around one target, bases 120° apart, ring "
                    "spring coupling with seed 000's gains",
        source="seed 000 (000-eq7, eq9) on a ring of three",
        arms="3 x planar 2-link A",
        build_team=_three_planar_team,
        n_arms=3,
        n_arms_range=(3, 3),
        graph="ring",
        coupling="spring",
        Kc=20.0,
        Kd=[4.0, 1.0],
        Dc=[2.0, 0.5],
        Lambda=5.0,
        delay=0.0,
        start=lambda n: np.concatenate([np.asarray(q) for q in THREE_START[:n]]),
        law="reaching",
        Kp=40.0,
        x_d=np.zeros(2),
        t_final=60.0,
    )


# ---- four Pandas around a table -----------------------------------------------------------
TABLE_RADIUS = 0.55
"""Distance of each Panda's base from the table's centre [m] (the Panda pair's target is
0.58 m from each base)."""
PANDA_LOCKED = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
PANDA_STARTS = ((0.20, -0.60, -0.10, -2.20, 0.10, 1.70, -0.60),
                (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398),
                (-0.15, -0.90, 0.10, -2.50, -0.10, 1.45, 0.50),
                (0.10, -0.70, 0.20, -2.00, 0.20, 1.90, -0.30))
"""Start postures [rad], inside the limits: the Panda pair's two, and two more; none is the
mirror of its neighbour, so synchronisation has work to do."""


def _panda_table_team(n: int, with_visuals: bool = False) -> Team:
    return Team.from_arms([load_arm("panda", "panda_hand", name=f"panda{i}",
                                    base_placement=base, locked_joints=PANDA_LOCKED,
                                    with_visuals=with_visuals)
                           for i, base in enumerate(_bases_around(n, TABLE_RADIUS))])


@register("panda4-table-ring")
def panda4_table_ring() -> TeamScenario:
    """Four Pandas around a table reach one point, mirror maps per edge, on a ring."""
    return TeamScenario(
        name="panda4-table-ring",
        description="four 7-DOF Pandas around a table reach one point in 3-D under gravity, "
                    "ring of mirror springs (maps derived per edge)",
        source="beyond the decks (a multi-arm cell), Panda pair's gains",
        arms="4 x 7-DOF Panda",
        build_team=_panda_table_team,
        n_arms=4,
        n_arms_range=(4, 4),
        graph="ring",
        coupling="spring",
        Kc=6.0,
        Kd=[5.0, 5.0, 3.0, 3.0, 0.6, 0.6, 0.3],
        Dc=[0.5, 0.5, 0.3, 0.3, 0.06, 0.06, 0.03],
        Lambda=5.0,
        delay=0.0,
        start=lambda n: np.concatenate([np.asarray(q) for q in PANDA_STARTS[:n]]),
        law="reaching",
        Kp=60.0,
        x_d=np.array([0.0, 0.0, 0.4]),
        sign_map="mirror",
        t_final=15.0,
    )
