"""Algorithm 4 (ApproximationAlgorithm): greedy orienteering cycles as deterministic chains (thesis 4.5).

For robot r = 1..m: find a cycle of length at most ``L`` in the graph induced by the remaining
vertices maximising the collected weight ``phi_i psi_i`` (the cycle variant of the orienteering
problem, 2.2.2), make it a deterministic chain, remove its vertices.

Choices (the thesis leaves them open):

* A first-order deterministic chain has one successor per vertex, so the tour must be a *simple
  cycle of the given graph* (consecutive vertices joined by an edge; a single vertex is its one-unit
  stay loop).  Shortest-path shortcuts through other vertices would revisit them and need memory.
  Proposition 4.5.1's guarantee is for metric graphs; on others this is a heuristic.
* Orienteering is solved greedily (:func:`greedy_orienteering_cycle`): from the heaviest
  vertices (alone: the stay loop) repeatedly replace a tour arc by the shortest simple detour
  through uncovered vertices with the best added-weight / added-length ratio while the length
  stays ``<= L``; keep the best tour.  (The thesis uses an ILP; we have no ILP solver.)
* ``L``: the common fixed duration if every vertex has the same fixed duration; otherwise
  ``tour_length`` must be given or defaults to the ``phi psi``-weighted mean duration (a heuristic;
  Proposition 4.5.4 only covers the fixed case).
* When no vertex is left for a robot, it patrols the best remaining tour on all vertices (the
  extra robot then shares vertices; it cannot lower f).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..instance.durations import FixedDuration
from .model import MarkovPolicy, StochasticModel


def default_tour_length(model: StochasticModel) -> float:
    """The common fixed duration, else the phi psi-weighted mean duration."""
    durs = model.durations
    if all(isinstance(d, FixedDuration) for d in durs) and len({float(d.value) for d in durs}) == 1:
        return float(durs[0].value)
    w = model.weight
    means = np.array([d.mean for d in durs])
    return float((w @ means) / w.sum()) if w.sum() > 0 else float(means.mean())


def _tour_length(L: np.ndarray, tour: list[int]) -> int:
    if len(tour) == 1:
        return 1
    return int(sum(L[tour[a], tour[(a + 1) % len(tour)]] for a in range(len(tour))))


def _path_insertions(L: np.ndarray, x: int, y: int, free: list[int]) -> list[tuple[list[int], int]]:
    """For every free vertex u: the shortest simple path ``x -> ... u ... -> y`` through free vertices.

    Returns ``(inner vertices, path length)`` pairs (the arc x -> y itself excluded).
    """
    m = len(free)
    if m == 0:
        return []
    # nodes: 0 = x (source), 1..m = free, m+1 = y (sink copy, so x == y gives a cycle)
    W = np.zeros((m + 2, m + 2))
    f = np.asarray(free)
    W[0, 1:m + 1] = L[x, f]
    W[1:m + 1, 1:m + 1] = L[np.ix_(f, f)]
    np.fill_diagonal(W, 0.0)
    W[1:m + 1, m + 1] = L[f, y]
    # imported here: scipy.sparse.csgraph costs about 0.4 s, and every node that takes a Markov plan imports this
    # module (stochastic.api) but only the planner's orienteering tours call it
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    G = csr_matrix(W)
    d1, p1 = dijkstra(G, indices=0, return_predecessors=True)
    d2, p2 = dijkstra(G.T.tocsr(), indices=m + 1, return_predecessors=True)
    out = []
    for u in range(1, m + 1):
        if not (np.isfinite(d1[u]) and np.isfinite(d2[u])):
            continue
        head, c = [], u
        while c != 0:
            head.append(c)
            c = p1[c]
        tail, c = [], p2[u]
        while c != m + 1:
            tail.append(c)
            c = p2[c]
        inner = head[::-1] + tail
        if len(set(inner)) != len(inner):
            continue  # the two halves cross: not a simple path
        out.append(([free[c - 1] for c in inner], int(d1[u] + d2[u])))
    return out


def greedy_orienteering_cycle(model: StochasticModel, allowed: Sequence[int], budget: float,
                              weight: np.ndarray | None = None, starts: int = 8) -> list[int]:
    """A simple cycle (positions, in order) of length ``<= budget`` in the graph induced by ``allowed``.

    Greedy insertion: replace a tour arc ``x -> y`` by the shortest simple path through uncovered
    vertices ``x -> ... u ... -> y`` with the best added-weight / added-length ratio, while the
    length stays within ``budget``.  Started from the ``starts`` heaviest vertices (each alone, i.e.
    its stay loop); the heaviest tour is kept (ties: shorter).  Returns ``[]`` if ``allowed`` is empty.
    """
    L = model.lengths
    w = model.weight if weight is None else np.asarray(weight, dtype=float)
    allowed = [int(v) for v in allowed]
    if not allowed:
        return []
    order = sorted(allowed, key=lambda v: -w[v])[: max(1, starts)]
    best, best_key = [], (-np.inf, 0)
    for s0 in order:
        tour = [s0]
        length = 1
        while True:
            free = [v for v in allowed if v not in set(tour)]
            cand, cand_key = None, (-np.inf, 0.0)
            k = len(tour)
            for pos in range(k):
                x, y = tour[pos], tour[(pos + 1) % k]
                base = 1 if k == 1 else int(L[x, y])
                for inner, plen in _path_insertions(L, x, y, free):
                    add = plen - base
                    gain = float(w[inner].sum())
                    if length + add > budget or gain <= 0:
                        continue
                    key = (gain / max(add, 1e-9), -add)
                    if key > cand_key:
                        cand_key, cand = key, (pos, inner, add)
            if cand is None:
                break
            pos, inner, add = cand
            tour = tour[:pos + 1] + inner + tour[pos + 1:]
            length += add
        key = (float(w[tour].sum()), -length)
        if key > best_key:
            best, best_key = tour, key
    return best


def cycle_chain(tour: Sequence[int]) -> MarkovPolicy:
    """The deterministic chain following ``tour`` cyclically (a single vertex stays)."""
    k = len(tour)
    P = np.zeros((k, k))
    for a in range(k):
        P[a, (a + 1) % k] = 1.0
    return MarkovPolicy(list(tour), P)


def orienteering_policies(model: StochasticModel, robots: int, tour_length: float | None = None) -> list[MarkovPolicy]:
    """Algorithm 4: ``robots`` greedy orienteering cycles on the remaining vertices, as deterministic chains."""
    budget = default_tour_length(model) if tour_length is None else float(tour_length)
    remaining = list(range(model.n))
    out: list[MarkovPolicy] = []
    for _ in range(robots):
        tour = greedy_orienteering_cycle(model, remaining, budget)
        if not tour:
            tour = greedy_orienteering_cycle(model, list(range(model.n)), budget)
        out.append(cycle_chain(tour))
        covered = set(tour)
        remaining = [v for v in remaining if v not in covered]
    return out
