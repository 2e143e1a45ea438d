"""Minimum cycle cover (MCCP): fewest cycles of length <= lam covering a vertex set.

Method (used by Algorithm 1, line 7): *tour splitting per threshold component*.

1. Two vertices u, v can share a cycle of length <= lam only if ``D[u,v] + D[v,u] <= lam``; the
   components of that threshold graph are covered separately (every optimal cycle lies in one).
2. Per component, a tour: the shorter of the fast-tsp tour and the shortcut doubled minimum
   spanning tree (the latter keeps the factor-2 TSP bound that the analysis needs).
3. The tour is cut into consecutive segments, each closed into a cycle of length <= lam, with the
   fewest segments over all rotations: for a fixed start, taking each segment as long as
   possible is optimal because a sub-segment of a feasible segment is feasible (triangle
   inequality), and we try every start.

Guarantee (undirected metric): a component holding k optimal cycles has an MST of weight below
1.5 k lam (k cycles of length <= lam joined by k - 1 edges of length <= lam/2), so its tour has
length below 3 k lam; cutting a tour greedily into paths of length <= lam/2 (each closes into a
cycle <= lam) uses at most 4 l(T) / lam + 1 < 12 k + 1 segments, and the best split is no worse.
So the cover uses at most 13 OPT cycles: alpha = 13 in Proposition 3.3.3.  This is not the 14/3
algorithm the thesis cites [96]; it is simpler, and in practice the segment count is close to
``l(T) / lam`` (see tests).  Complexity: one TSP per component plus O(m^2) for the split.
"""

from __future__ import annotations

import numpy as np

from .tsp import tour_length, tsp_tour

_EPS = 1e-9


def mst_tour(D: np.ndarray) -> list[int]:
    """Preorder of a minimum spanning tree of the symmetrised ``D``: a tour <= 2 MST (metric)."""
    from scipy.sparse.csgraph import depth_first_order, minimum_spanning_tree  # (scipy.sparse: 0.3 s to import)

    n = len(D)
    if n <= 2:
        return list(range(n))
    S = np.maximum(D, D.T).astype(float)
    S = np.where(S > 0, S, 1e-12)  # zero would mean "no edge" to scipy
    np.fill_diagonal(S, 0)
    T = minimum_spanning_tree(S)
    order, _ = depth_first_order(T + T.T, 0, directed=False)
    return [int(v) for v in order]


def best_tour(D: np.ndarray) -> list[int]:
    """The shorter of the fast-tsp tour and the MST preorder tour."""
    if len(D) <= 3:
        return list(range(len(D)))
    a, b = tsp_tour(D), mst_tour(D)
    return a if tour_length(D, a) <= tour_length(D, b) else b


def split_tour(D: np.ndarray, tour: list[int], lam: float) -> list[list[int]]:
    """Fewest consecutive segments of ``tour`` whose closed cycles have length <= lam."""
    m = len(tour)
    if m == 0:
        return []
    t = np.asarray(tour)
    if tour_length(D, list(t)) <= lam + _EPS:
        return [list(map(int, t))]
    tt = np.concatenate([t, t])
    step = D[tt[:-1], tt[1:]]
    cum = np.concatenate([[0.0], np.cumsum(step)])  # cum[k] = path length tt[0]..tt[k]
    # reach[i] = largest j (i <= j < i + m) with closed(i..j) <= lam; monotone in j
    reach = np.empty(2 * m, dtype=int)
    for i in range(2 * m):
        hi = min(i + m - 1, 2 * m - 1)
        js = np.arange(i, hi + 1)
        closed = cum[js] - cum[i] + D[tt[js], tt[i]]
        okj = np.nonzero(closed <= lam + _EPS)[0]
        # feasibility is monotone, so the ok set is a prefix
        reach[i] = i + (okj[-1] if len(okj) else 0)
    best: list[list[int]] | None = None
    for s in range(m):
        segs, i = [], s
        while i < s + m:
            j = min(reach[i], s + m - 1)
            segs.append([int(v) for v in tt[i:j + 1]])
            i = j + 1
            if best is not None and len(segs) >= len(best):
                break
        else:
            if best is None or len(segs) < len(best):
                best = segs
    assert best is not None
    return best


def cycle_cover(D: np.ndarray, verts: list[int], lam: float) -> list[list[int]]:
    """Cycles (vertex lists, closing edge implicit) of length <= lam covering ``verts``."""
    from scipy.sparse.csgraph import connected_components

    verts = [int(v) for v in verts]
    if not verts:
        return []
    V = np.asarray(verts)
    Dv = D[np.ix_(V, V)]
    adj = (Dv + Dv.T) <= lam + _EPS
    ncomp, lab = connected_components(adj.astype(int), directed=False)
    out: list[list[int]] = []
    for c in range(ncomp):
        idx = np.nonzero(lab == c)[0]
        sub = Dv[np.ix_(idx, idx)]
        tour = best_tour(sub)
        for seg in split_tour(sub, tour, lam):
            out.append([int(V[idx[k]]) for k in seg])
    return out


def cycle_length(D: np.ndarray, cyc: list[int]) -> float:
    return tour_length(D, cyc)
