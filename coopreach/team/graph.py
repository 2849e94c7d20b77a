r"""The coupling graph of a team: edges (i, j) with weights w_ij and sign maps S_ij (SPEC §9).

An **undirected** edge {i, j} couples both arms: arm i receives arm j's signal and arm j
receives arm i's, with one weight and one sign map (S_ji = S_ij⁻¹ = S_ij for ±1 maps). A
**directed** edge (i, j) means that arm i receives arm j's signal only: a_ij = w, a_ji = 0.
The adjacency A (N, N) has a_ij = the weight with which arm i receives arm j, the degree
d_i = Σ_j a_ij, and the Laplacian L = D − A, so that a spring coupling on every edge is

.. math:: \tau_i = -\sum_j a_{ij} K_c (q_i - S_{ij} q_j)

(for one joint with S = +1: τ = −k_c L q). Named graphs: ``ring``, ``path``, ``star`` (arm 0
the hub) and ``complete``; :meth:`CouplingGraph.from_edges` takes an explicit edge list.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._checks import Matrix, Vector
from ..exceptions import DimensionError, GainError, ModelError, OptionError, WrongTypeError

GRAPHS = ("ring", "path", "star", "complete")
"""The graphs known by name."""
MIN_ARMS = 2
"""A team has at least two arms."""
MAX_ARMS = 1000
"""At most this many arms: the adjacency and Laplacian are dense (N, N) arrays."""


def _check_n_arms(n_arms: Any) -> int:
    """``n_arms`` as an int in [MIN_ARMS, MAX_ARMS], or the error that says what to give."""
    if isinstance(n_arms, bool) or not isinstance(n_arms, (int, np.integer)):
        raise WrongTypeError(f"n_arms must be an integer from {MIN_ARMS} to {MAX_ARMS}; "
                             f"received {n_arms!r} ({type(n_arms).__name__}); give a whole "
                             "number such as 3")
    if n_arms < MIN_ARMS:
        raise ModelError(f"a team needs at least {MIN_ARMS} arms; received n_arms = "
                         f"{n_arms}; add arms (a single arm has nothing to synchronise "
                         "with)")
    if n_arms > MAX_ARMS:
        raise ModelError(f"a team has at most {MAX_ARMS} arms (its adjacency and Laplacian "
                         f"are dense N x N arrays); received n_arms = {n_arms}; use fewer "
                         "arms")
    return int(n_arms)


@dataclass(frozen=True, eq=False)
class Edge:
    """One edge of a coupling graph.

    Attributes
    ----------
    i, j : int
        The arms it joins: arm i receives arm j's signal (and j receives i's if undirected).
    weight : float
        w_ij > 0 [-], a factor on the coupling's gain.
    sign_map : ndarray, shape (n,) or None
        Diagonal of S_ij (±1); ``None``: +1 on every joint (plain synchronisation).
    directed : bool
        True: only arm i receives (a_ij = w, a_ji = 0).
    """

    i: int
    j: int
    weight: float = 1.0
    sign_map: Vector | None = None
    directed: bool = False

    def signs(self, n: int) -> Vector:
        """S_ij as a vector of n entries (+1 when the edge has none)."""
        return np.ones(n) if self.sign_map is None else np.asarray(self.sign_map, dtype=float)

    def describe(self) -> str:
        """``"0-1"`` (undirected) or ``"0<-1"`` (directed: 0 receives 1)."""
        return f"{self.i}{'<-' if self.directed else '-'}{self.j}"


class CouplingGraph:
    """N arms and the edges that couple them.

    Parameters
    ----------
    n_arms : int
        N >= 2.
    edges : sequence of Edge or of tuples
        Each an :class:`Edge`, or ``(i, j)``, ``(i, j, w)`` or ``(i, j, w, S)``.
    directed : bool
        Whether tuple edges are directed (``(i, j)``: i receives j).

    Raises
    ------
    ModelError
        N < 2, an edge to an arm that does not exist, a self loop, a repeated edge, or no
        edge at all.
    GainError
        A weight that is not a finite number > 0.
    DimensionError
        A sign map with entries other than ±1.
    """

    def __init__(self, n_arms: int, edges: Sequence[Any], directed: bool = False,
                 name: str = "edges") -> None:
        self.n_arms = _check_n_arms(n_arms)
        self.name = name
        if edges is None or isinstance(edges, (str, bytes, dict)) \
                or not hasattr(edges, "__iter__"):
            raise WrongTypeError(f"edges must be a sequence of (i, j), (i, j, w), (i, j, w, S) "
                                 f"or Edge; received {edges!r} ({type(edges).__name__}); give "
                                 "e.g. [(0, 1), (1, 2)]")
        self.edges = tuple(self._edge(e, directed) for e in edges)
        if not self.edges:
            raise ModelError(f"the coupling graph of {self.n_arms} arms has no edge; give at "
                             f"least one (i, j), or a named graph: {', '.join(GRAPHS)}")
        seen: dict[tuple[int, int], Edge] = {}
        for e in self.edges:
            for key in self._keys(e):
                if key in seen:
                    raise ModelError(f"edge {e.describe()} repeats {seen[key].describe()} "
                                     f"(arm {key[0]} already receives arm {key[1]}); give each "
                                     "pair once, with its weight")
                seen[key] = e

    @staticmethod
    def _keys(e: Edge) -> list[tuple[int, int]]:
        return [(e.i, e.j)] if e.directed else [(e.i, e.j), (e.j, e.i)]

    def _edge(self, raw: Any, directed: bool) -> Edge:
        if isinstance(raw, Edge):
            e = raw
        else:
            try:
                parts = tuple(raw)
            except TypeError:
                raise WrongTypeError(f"an edge is (i, j), (i, j, w), (i, j, w, S) or an Edge; "
                                     f"received {raw!r} ({type(raw).__name__})") from None
            if not 2 <= len(parts) <= 4:
                raise WrongTypeError(f"an edge is (i, j), (i, j, w) or (i, j, w, S); received "
                                     f"{raw!r} with {len(parts)} entries")
            i, j = parts[0], parts[1]
            w = parts[2] if len(parts) > 2 else 1.0
            S = parts[3] if len(parts) > 3 else None
            e = Edge(i, j, w, S, directed)
        for end in (e.i, e.j):
            if isinstance(end, bool) or not isinstance(end, (int, np.integer)):
                raise WrongTypeError(f"edge ends are arm indices (int); received {end!r} in "
                                     f"({e.i!r}, {e.j!r})")
            if not 0 <= end < self.n_arms:
                raise ModelError(f"edge ({e.i}, {e.j}) names arm {end}, but the team has arms "
                                 f"0 … {self.n_arms - 1}; use indices below n_arms = "
                                 f"{self.n_arms}")
        if e.i == e.j:
            raise ModelError(f"edge ({e.i}, {e.j}) is a self loop: an arm is not coupled to "
                             "itself; remove it (an arm's own damping is its law's)")
        try:
            w = float(e.weight)
        except (TypeError, ValueError):
            raise GainError(f"edge ({e.i}, {e.j}) has weight {e.weight!r}; expected a number "
                            "> 0") from None
        if not np.isfinite(w) or w <= 0:
            raise GainError(f"edge ({e.i}, {e.j}) has weight w = {w!r}; the weight of an edge "
                            "must be a finite number > 0 (leave the edge out for w = 0)")
        S = None
        if e.sign_map is not None:
            S = np.atleast_1d(np.asarray(e.sign_map, dtype=float)).copy()
            if S.ndim != 1 or not np.all(np.abs(S) == 1.0):
                raise DimensionError(f"edge ({e.i}, {e.j}) has sign map {S.tolist()}; expected "
                                     "±1 per joint (the diagonal of S_ij)")
            S.setflags(write=False)
        return Edge(int(e.i), int(e.j), w, S, bool(e.directed))

    # ---- construction by name -----------------------------------------------------------
    @classmethod
    def named(cls, name: str, n_arms: int, weight: float = 1.0,
              sign_map: Any = None) -> CouplingGraph:
        """``ring``, ``path``, ``star`` (hub 0) or ``complete``, undirected, one weight.

        Raises
        ------
        OptionError
            An unknown name (the message lists :data:`GRAPHS`), or a ring of 2 arms (it
            would repeat the edge 0-1: use ``path``).
        """
        if name not in GRAPHS:
            raise OptionError(f"no graph {name!r}; named graphs: {', '.join(GRAPHS)}, or give "
                              "an explicit edge list (CouplingGraph.from_edges)")
        N = _check_n_arms(n_arms)
        if name == "ring":
            if N == 2:
                raise OptionError("a ring of 2 arms would have the edge 0-1 twice; use the "
                                  "graph 'path' (one edge) for a pair")
            pairs = [(i, (i + 1) % N) for i in range(N)]
        elif name == "path":
            pairs = [(i, i + 1) for i in range(N - 1)]
        elif name == "star":
            pairs = [(0, i) for i in range(1, N)]
        else:
            pairs = [(i, j) for i in range(N) for j in range(i + 1, N)]
        return cls(N, [(i, j, weight, sign_map) for i, j in pairs], name=name)

    @classmethod
    def from_edges(cls, n_arms: int, edges: Sequence[Any], directed: bool = False
                   ) -> CouplingGraph:
        """An explicit edge list: ``(i, j)``, ``(i, j, w)``, ``(i, j, w, S)`` or Edges."""
        return cls(n_arms, edges, directed, name="edges")

    def with_sign_maps(self, maps: Sequence[Any]) -> CouplingGraph:
        """The same graph with S_ij of edge k replaced by ``maps[k]`` (one per edge)."""
        if isinstance(maps, (str, bytes)) or not hasattr(maps, "__len__") \
                or len(maps) != len(self.edges):
            got = (f"{len(maps)} maps" if hasattr(maps, "__len__")
                   and not isinstance(maps, (str, bytes)) else repr(maps))
            raise DimensionError(f"with_sign_maps needs one sign map per edge: {len(self.edges)}"
                                 f" edges in the order {self.edge_order()}, received {got}; "
                                 "give one list of ±1 per edge")
        return CouplingGraph(self.n_arms, [Edge(e.i, e.j, e.weight, S, e.directed)
                                           for e, S in zip(self.edges, maps, strict=True)],
                             name=self.name)

    def with_weights(self, weights: Sequence[Any]) -> CouplingGraph:
        """The same graph with w of edge k replaced by ``weights[k]`` (one per edge).

        The edges keep their order (:meth:`edge_order`), ends, sign maps and directions.

        Raises
        ------
        DimensionError
            Not one weight per edge (the message names the edges in their order).
        GainError
            A weight that is not a finite number > 0.
        """
        if isinstance(weights, (str, bytes)) or not hasattr(weights, "__len__") \
                or len(weights) != len(self.edges):
            got = (f"{len(weights)} weights" if hasattr(weights, "__len__")
                   and not isinstance(weights, (str, bytes)) else repr(weights))
            raise DimensionError(f"expected one weight per edge: the graph {self.name!r} of "
                                 f"{self.n_arms} arms has {len(self.edges)} edges, in the "
                                 f"order {self.edge_order()}; received {got}; give "
                                 f"{len(self.edges)} numbers > 0 in that order")
        return CouplingGraph(self.n_arms, [Edge(e.i, e.j, w, e.sign_map, e.directed)
                                           for e, w in zip(self.edges, weights, strict=True)],
                             name=self.name)

    def edge_order(self) -> str:
        """The edges in their order, ``"[0-1, 1-2, 2-0]"`` (the order of per-edge values)."""
        return "[" + ", ".join(e.describe() for e in self.edges) + "]"

    def __repr__(self) -> str:
        return (f"CouplingGraph({self.name!r}, n_arms={self.n_arms}, edges="
                f"[{', '.join(e.describe() for e in self.edges)}])")

    # ---- matrices ----------------------------------------------------------------------
    def receptions(self) -> list[tuple[int, int, float, Edge]]:
        """Every (receiver i, sender j, a_ij, edge): both directions of undirected edges."""
        out = []
        for e in self.edges:
            out.append((e.i, e.j, e.weight, e))
            if not e.directed:
                out.append((e.j, e.i, e.weight, e))
        return out

    def adjacency(self) -> Matrix:
        """A (N, N): a_ij = weight with which arm i receives arm j [-]."""
        A = np.zeros((self.n_arms, self.n_arms))
        for i, j, w, _ in self.receptions():
            A[i, j] = w
        return A

    def degrees(self) -> Vector:
        """d_i = Σ_j a_ij (N,) [-]."""
        return self.adjacency().sum(axis=1)

    def laplacian(self) -> Matrix:
        """L = D − A (N, N) [-]."""
        A = self.adjacency()
        return np.diag(A.sum(axis=1)) - A

    def signed_laplacian(self, joint: int) -> Matrix:
        """L_S (N, N) of one joint: d_i on the diagonal, −a_ij S_ij[joint] off it.

        The spring on every edge gives that joint τ = −k_c L_S q (one joint per arm).
        """
        if isinstance(joint, bool) or not isinstance(joint, (int, np.integer)) or joint < 0:
            raise WrongTypeError(f"joint must be a joint index (an int >= 0); received "
                                 f"{joint!r} ({type(joint).__name__})")
        for e in self.edges:
            if e.sign_map is not None and joint >= len(e.sign_map):
                raise DimensionError(f"joint {joint} is past edge {e.describe()}'s sign map of "
                                     f"{len(e.sign_map)} joints; use an index below "
                                     f"{len(e.sign_map)}")
        L = np.diag(self.degrees())
        for i, j, w, e in self.receptions():
            S = 1.0 if e.sign_map is None else float(e.sign_map[joint])
            L[i, j] -= w * S
        return L

    def neighbours(self, i: int) -> list[int]:
        """The arms arm i receives from."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) \
                or not 0 <= i < self.n_arms:
            raise ModelError(f"arm {i!r} is not in the team: it has arms 0 … {self.n_arms - 1};"
                             " give an index below n_arms")
        return [j for r, j, _, _ in self.receptions() if r == i]

    @property
    def balanced(self) -> bool:
        """True when every arm's in-degree equals its out-degree (Chopra & Spong)."""
        A = self.adjacency()
        return bool(np.allclose(A.sum(axis=0), A.sum(axis=1)))

    @property
    def strongly_connected(self) -> bool:
        """True when every arm's signal reaches every other arm along the receptions."""
        A = self.adjacency() > 0  # A[i, j]: arm i receives arm j

        def reached(M: Any) -> set[int]:
            seen, todo = {0}, [0]
            while todo:
                k = todo.pop()
                for m in np.flatnonzero(M[:, k]):  # the arms that receive arm k
                    if int(m) not in seen:
                        seen.add(int(m))
                        todo.append(int(m))
            return seen

        return len(reached(A)) == len(reached(A.T)) == self.n_arms

    @property
    def undirected(self) -> bool:
        """True when no edge is directed."""
        return not any(e.directed for e in self.edges)

    def check_sign_maps(self, n_joints: Sequence[int]) -> None:
        """Each edge's S_ij has as many entries as arm i has joints (= arm j's).

        Raises
        ------
        DimensionError
            A sign map of the wrong length, or an edge between arms of unequal joint counts.
        """
        for e in self.edges:
            ni, nj = n_joints[e.i], n_joints[e.j]
            if ni != nj:
                raise DimensionError(f"edge {e.describe()} joins arm {e.i} ({ni} joints) and "
                                     f"arm {e.j} ({nj} joints); a joint-space coupling needs "
                                     "equal joint counts")
            if e.sign_map is not None and len(e.sign_map) != ni:
                raise DimensionError(f"edge {e.describe()} has sign map of length "
                                     f"{len(e.sign_map)} ({e.sign_map.tolist()}); expected {ni}"
                                     f" = the joints of arms {e.i} and {e.j}")
