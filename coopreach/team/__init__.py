"""Teams of arms: N arms synchronised over a coupling graph, with delays per edge (SPEC §9).

Modules: :mod:`~.graph` (the coupling graph, its adjacency and Laplacian), :mod:`~.system`
(:class:`Team`: N arms in one world, the stacked state), :mod:`~.coupling` (pair terms on one
arm or one edge, delays per edge and direction), :mod:`~.compact` (energy and user terms on an
edge's pair-shaped state), :mod:`~.mirror` (mirror maps per edge), :mod:`~.conditions` (the
graph's P+d condition and its Krasovskii storage), :mod:`~.loop` (:class:`TeamLoop`),
:mod:`~.simulate` (:func:`simulate_team`, on the compiled engine or the Python path),
:mod:`~.trajectory` (:class:`TeamTrajectory`), :mod:`~.results` (the run folder and plot) and
:mod:`~.ring` (the exact delay margin of the linear ring).
"""

from .compact import OnPairCompact, on_edge_compact
from .conditions import directed_graph_condition, graph_delay_condition, krasovskii_samples
from .coupling import (
    EDGE_KINDS,
    OnArms,
    arm_damping,
    arm_joint_spring,
    arm_task_spring,
    edge_terms,
    on_arm,
    on_edge,
    reception_delays,
)
from .graph import GRAPHS, CouplingGraph, Edge
from .loop import TeamLoop, team_loop
from .ring import RingMargin, ring_delay_margin, ring_mode_eigenvalues
from .simulate import simulate_team
from .system import ArmsView, Team
from .trajectory import TeamTrajectory

__all__ = [
    "EDGE_KINDS",
    "GRAPHS",
    "ArmsView",
    "CouplingGraph",
    "Edge",
    "OnArms",
    "OnPairCompact",
    "RingMargin",
    "Team",
    "TeamLoop",
    "TeamTrajectory",
    "arm_damping",
    "arm_joint_spring",
    "arm_task_spring",
    "directed_graph_condition",
    "edge_terms",
    "graph_delay_condition",
    "krasovskii_samples",
    "on_arm",
    "on_edge",
    "on_edge_compact",
    "reception_delays",
    "ring_delay_margin",
    "ring_mode_eigenvalues",
    "simulate_team",
    "team_loop",
]
