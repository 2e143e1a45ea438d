"""Route-following strategies: ``cgg`` (one cycle for the team), ``msp`` (one cycle per part of a
balanced partition) and ``ahpa`` (one tour per Voronoi cell, recomputed on attrition).

* ``cgg`` - Cyclic algorithm for Generic Graphs (D. Portugal, R. P. Rocha, "On the performance
  and scalability of multi-robot patrolling algorithms", SSRR 2011; patrolling_sim
  ``Cyclic_Agent.cpp`` and ``algorithms.cpp: cyclic``).  The peer searches a Hamiltonian cycle
  (``UHC``) or else builds a covering closed walk; every robot follows the same cycle in the same
  direction from its own start.  Ours: a short TSP tour on the metric closure
  (``shared_tour``: deterministic, so every robot computes the same one) expanded into a closed
  walk along shortest paths (a Hamiltonian cycle when the tour finds one in the graph); every robot
  follows it from the first occurrence of its start vertex.  Robots do not coordinate their spacing, as in the peer.
* ``msp`` - Multilevel Subgraph Patrolling (D. Portugal, R. P. Rocha, "MSP algorithm: multi-robot
  patrolling based on territory allocation using balanced graph partitioning", ACM SAC 2010;
  ``MSP_Agent.cpp``).  The peer reads each robot's route from files computed offline (METIS
  multilevel partitioning, then a cycle per part).  Ours computes them: a balanced partition into
  one connected part per robot by region growing from the robots' start vertices (the smallest
  part takes, at each step, its adjacent unassigned vertex nearest its seed), then a TSP closed
  walk per part; each robot patrols its own part, walking there first if it starts outside it.
  When robots are lost the remaining ones re-partition the graph around their start vertices
  (our choice: the peer's routes are fixed, so a lost robot's part would never be visited again).
* ``ahpa`` - the attrition-aware agent of patrolling_sim's ``patrol_algorithms_ahpa/AhpaAgent.py``
  (NU-IDEAS Lab): graph Voronoi cells around the robots' origins (start vertices), a TSP tour per
  cell; when robots are lost (``on_team_change``) the cells are recomputed around the remaining
  robots' origins and each robot switches to its new tour, continuing from where it is (the peer
  keeps its index into the old tour, which points anywhere in the new one).  Voronoi ties go to
  the lowest robot id; the peer's Christofides tour is replaced by ``shared_tour``.

All three need every robot's start vertex: ``Strategy.team_starts`` (``params["start"]`` or the
planner's spread starts).  Robots sharing a start vertex (more robots than vertices) share its part.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..instance.model import Instance
from ..routing.cycle_cover import mst_tour
from ..routing.tsp import _or_opt, _two_opt, tour_length
from .base import Strategy, register


def shared_tour(D: np.ndarray) -> list[int]:
    """A deterministic short tour (every robot must compute the same one without talking): the
    better of the nearest-neighbour and the MST-preorder tours, each polished by 2-opt (symmetric
    ``D``) or or-opt (asymmetric).  The project's ``tsp_tour`` is time-budgeted local search, whose result
    can differ between two robots' runs, so it is not used here."""
    n = len(D)
    if n <= 3:
        return list(range(n))
    nn = [0]
    left = set(range(1, n))
    while left:
        u = nn[-1]
        w = min(left, key=lambda v: (D[u, v], v))
        nn.append(w)
        left.discard(w)
    best: list[int] | None = None
    sym = np.allclose(D, D.T)
    for t in (nn, mst_tour(D)):
        t = _two_opt(D, t) if sym else _or_opt(D, t)
        if best is None or tour_length(D, t) < tour_length(D, best) - 1e-9:
            best = t
    assert best is not None
    k = best.index(0)
    return best[k:] + best[:k]


_WALKS: dict[tuple[int, tuple[int, ...]], tuple[Instance, list[int]]] = {}


def closed_walk(inst: Instance, verts: Sequence[int]) -> list[int]:
    """A closed walk through ``verts`` (TSP order on the metric closure, expanded along shortest
    paths); consecutive entries, and the last and the first, are adjacent.  At least two entries.
    Cached per instance and vertex set (robots simulated in one process share the work)."""
    vs = sorted(set(int(v) for v in verts))
    key = (id(inst), tuple(vs))
    got = _WALKS.get(key)
    if got is not None and got[0] is inst:
        return list(got[1])
    walk = _closed_walk(inst, vs)
    if len(_WALKS) > 256:
        _WALKS.clear()
    _WALKS[key] = (inst, walk)
    return list(walk)


def _closed_walk(inst: Instance, vs: list[int]) -> list[int]:
    if not vs:
        raise ValueError("closed_walk: no vertex")
    if len(vs) == 1:
        v = vs[0]
        nb = min(inst.neighbours(v), key=lambda w: (inst.length_matrix[v, w] + inst.distance[w, v], w))
        return inst.path(v, nb)[:-1] + inst.path(nb, v)[:-1]
    D = inst.distance[np.ix_(vs, vs)]
    order = [vs[k] for k in shared_tour(D)]
    walk: list[int] = []
    for a, b in zip(order, order[1:] + order[:1]):
        walk.extend(inst.path(a, b)[:-1])
    return walk


def balanced_partition(inst: Instance, seeds: Sequence[int]) -> list[list[int]]:
    """One connected part per (distinct) seed, of balanced sizes, by region growing (see module doc)."""
    n = inst.n
    D = inst.distance
    adj = np.isfinite(inst.length_matrix) | np.isfinite(inst.length_matrix).T
    np.fill_diagonal(adj, False)
    owner = np.full(n, -1)
    parts: list[list[int]] = []
    for k, s in enumerate(seeds):
        owner[s] = k
        parts.append([int(s)])
    while (owner < 0).any():
        grown = False
        for k in sorted(range(len(parts)), key=lambda k: (len(parts[k]), k)):
            front = np.nonzero((owner < 0) & adj[parts[k]].any(axis=0))[0]
            if front.size:
                s = seeds[k]
                u = int(min(front, key=lambda u: (D[s, u], u)))
                owner[u] = k
                parts[k].append(u)
                grown = True
                break
        if not grown:  # a vertex no part touches (disconnected): the nearest seed takes it
            u = int(np.nonzero(owner < 0)[0][0])
            k = int(min(range(len(seeds)), key=lambda k: (D[seeds[k], u], k)))
            owner[u] = k
            parts[k].append(u)
    return [sorted(p) for p in parts]


def voronoi_cells(inst: Instance, origins: dict[int, int]) -> dict[int, list[int]]:
    """Graph Voronoi cells: each vertex to the robot whose origin is nearest (distance origin -> v);
    ties to the lowest robot id.  A robot whose origin another (lower id) robot shares gets that cell."""
    D = inst.distance
    robots = sorted(origins)
    cells: dict[int, list[int]] = {r: [] for r in robots}
    for v in range(inst.n):
        r = min(robots, key=lambda r: (D[origins[r], v], r))
        cells[r].append(v)
    for r in robots:
        if not cells[r]:
            owner = min(q for q in robots if origins[q] == origins[r] and cells[q])
            cells[r] = list(cells[owner])
    return cells


class RouteFollower(Strategy):
    """Follow a closed walk; from outside it, walk to its nearest vertex first."""

    walk: list[int]

    def setup(self) -> None:
        self.walk = []
        self.idx: int | None = None

    def set_walk(self, walk: list[int]) -> None:
        self.walk = list(walk)
        self.idx = None

    def decide(self, vertex: int, time: float) -> int:
        w = self.walk
        m = len(w)
        if self.idx is not None and w[self.idx] == vertex:
            pass
        elif vertex in w:
            self.idx = w.index(vertex)
        else:
            self.idx = None
            target = min(set(w), key=lambda u: (self.inst.distance[vertex, u], u))
            return self.first_hop(vertex, target)
        self.idx = (self.idx + 1) % m
        return w[self.idx]


@register
class CyclicGeneric(RouteFollower):
    name = "cgg"

    def setup(self) -> None:
        super().setup()
        self.set_walk(closed_walk(self.inst, range(self.n)))


@register
class MultilevelSubgraph(RouteFollower):
    name = "msp"

    def setup(self) -> None:
        super().setup()
        self.starts = self.team_starts()
        self._partition()

    def _partition(self) -> None:
        seeds: list[int] = []
        seed_of: dict[int, int] = {}
        for r in self.team:
            if self.starts[r] not in seeds:
                seeds.append(self.starts[r])
            seed_of[r] = seeds.index(self.starts[r])
        self.parts = balanced_partition(self.inst, seeds)
        self.part = self.parts[seed_of[self.robot_id]]
        self.set_walk(closed_walk(self.inst, self.part))

    def team_changed(self, now: float) -> None:
        self._partition()


@register
class AttritionAwareVoronoi(RouteFollower):
    name = "ahpa"

    def setup(self) -> None:
        super().setup()
        self.origins = self.team_starts()
        self._recompute()

    def _recompute(self) -> None:
        self.cells = voronoi_cells(self.inst, {r: self.origins[r] for r in self.team})
        self.cell = self.cells[self.robot_id]
        self.set_walk(closed_walk(self.inst, self.cell))

    def team_changed(self, now: float) -> None:
        self._recompute()
