"""``hcr`` and ``hpcc``: the heuristic agents of Almeida et al., "Recent advances on multi-agent
patrolling", SBIA 2004 (patrolling_sim ``Heuristic_Conscientious_Reactive_Agent.cpp``,
``Conscientious_Cognitive_Agent.cpp`` and ``algorithms.cpp``).

Both score a vertex by normalised idleness plus normalised nearness,
``(d_max - d(v)) / d_max + idl(v) / idl_max``.

* ``hcr`` (Heuristic Conscientious Reactive) scores the neighbours of the current vertex with the
  edge length as ``d`` and this robot's *own* idleness (as the peer, whose HCR sends nothing).
* ``hpcc`` (Heuristic Pathfinder Conscientious Cognitive) scores every vertex with the
  shortest-path distance as ``d``, picks the best as a goal and follows the path of least
  ``(idl_max - idl(w)) / idl_max + (c(u,w) - c_min) / (c_max - c_min)`` per edge ``u -> w`` to it,
  deciding again only when the goal is reached.  **It assumes global knowledge**: its idleness is the
  true one, every robot's visit being fed to it by the caller (``on_visit_global``), as a
  blackboard agent.  The peer's code reads its own-visit idleness here; the issue asks for the
  global-knowledge variant, which is what the name's "cognitive" agents of Almeida et al. share.
  Ties: the robot's rng (the peer's random pick among the maxima).  With ``d_max = 0`` (all
  neighbours at the same distance from a vertex - impossible for hpcc) the distance term is 0.
"""

from __future__ import annotations

import heapq

import numpy as np

from .base import Strategy, register


def heuristic_scores(idl: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """``(d_max - d) / d_max + idl / idl_max`` elementwise (a zero maximum makes its term 0)."""
    dmax = float(dist.max()) if dist.size else 0.0
    imax = float(idl.max()) if idl.size else 0.0
    nd = (dmax - dist) / dmax if dmax > 0 else np.zeros_like(dist)
    ni = idl / imax if imax > 0 else np.zeros_like(idl)
    return nd + ni


@register
class HeuristicConscientiousReactive(Strategy):
    name = "hcr"

    def decide(self, vertex: int, time: float) -> int:
        nb = self.neighbours(vertex)
        idl = self.own_idleness(time)[nb]
        dist = self.inst.length_matrix[vertex, nb]
        score = heuristic_scores(idl, dist)
        return nb[self.argmax_choice(list(range(len(nb))), score)]


@register
class HeuristicPathfinderCognitive(Strategy):
    name = "hpcc"
    global_knowledge = True

    def setup(self) -> None:
        self.route: list[int] = []
        L = self.inst.length_matrix
        fin = L[np.isfinite(L)]
        self._cmin, self._cmax = float(fin.min()), float(fin.max())

    def goal(self, vertex: int, time: float) -> int:
        """The vertex of best heuristic score (distance = shortest path from ``vertex``), not ``vertex``."""
        idl = self.idleness(time)
        dist = self.inst.distance[vertex]
        score = heuristic_scores(idl, dist)
        cands = [v for v in range(self.n) if v != vertex]
        return self.argmax_choice(cands, score)

    def path_to(self, vertex: int, goal: int, time: float) -> list[int]:
        """Least-cost path under the idleness-and-length edge costs (Dijkstra, ties to lower positions)."""
        idl = self.idleness(time)
        imax = float(idl.max())
        L = self.inst.length_matrix
        span = self._cmax - self._cmin
        dist = {vertex: 0.0}
        prev: dict[int, int] = {}
        heap = [(0.0, vertex)]
        done: set[int] = set()
        while heap:
            d, u = heapq.heappop(heap)
            if u in done:
                continue
            done.add(u)
            if u == goal:
                break
            for w in self.neighbours(u):
                ni = (imax - idl[w]) / imax if imax > 0 else 0.0
                nd = (L[u, w] - self._cmin) / span if span > 0 else 0.0
                nd_ = d + ni + nd
                if nd_ < dist.get(w, np.inf) - 1e-12:
                    dist[w] = nd_
                    prev[w] = u
                    heapq.heappush(heap, (nd_, w))
        out = [goal]
        while out[-1] != vertex:
            out.append(prev[out[-1]])
        return out[::-1]

    def decide(self, vertex: int, time: float) -> int:
        """Follow the path to the goal; at the goal (or off the path) choose a new goal."""
        if self.route and self.route[0] == vertex:
            self.route.pop(0)
        else:
            self.route = []
        if not self.route:
            self.goal_vertex = self.goal(vertex, time)
            self.route = self.path_to(vertex, self.goal_vertex, time)[1:]
        return self.route[0]
