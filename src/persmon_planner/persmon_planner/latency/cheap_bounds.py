"""The cheap lower bounds on the robots of any plan: ``share``, ``pair`` and ``clique``.

Proofs in :mod:`.bounds` (the module of every bound, which re-exports these).  They need no
search: the share bound is one pass over the shortest edges, the pair bound one over the
constrained pairs, the clique bound a maximum clique of the (small) conflict graph.  Used by the
bounds, the exact solver, the one-robot search and the planners' reports alike, so they sit
below all of them.
"""

from __future__ import annotations

import math

import numpy as np

from ..instance.model import Instance


def share_bound(inst: Instance) -> int:
    """ceil(sum_v min(1, dmin(v) / r(v))) robots, dmin(v) the shortest edge into v.

    Every arrival at v costs a robot at least dmin(v) of travel and at most r(v) may pass between
    a departure and the next arrival, unless a robot stays at v (then it spends all its time
    there): so v takes at least a min(1, dmin/r) share of one robot.  Equals the bound of the
    benchmark protocol, ceil(sum dmin / r), whenever dmin(v) <= r(v).
    """
    L = inst.length_matrix.copy()
    np.fill_diagonal(L, np.inf)
    dmin = L.min(axis=0)
    r = inst.r
    share = np.where(np.isfinite(r) & np.isfinite(dmin), np.minimum(1.0, dmin / r), 0.0)
    return int(math.ceil(share.sum() - 1e-9))


def pair_bound(D: np.ndarray, r: np.ndarray) -> int:
    """2 if some constrained pair cannot share one robot (d(u,v) + d(v,u) > min r), else 1."""
    V = np.nonzero(np.isfinite(r))[0]
    if len(V) == 0:
        return 0
    sub = D[np.ix_(V, V)]
    rt = r[V]
    return 2 if bool(np.any(sub + sub.T > np.minimum(rt[:, None], rt[None, :]) + 1e-9)) else 1


def conflict_clique(D: np.ndarray, r: np.ndarray) -> list[int]:
    """A largest set of pairwise conflicting constrained vertices (centred windows, proof in :mod:`.bounds`)."""
    import networkx as nx

    V = np.nonzero(np.isfinite(r))[0]
    if len(V) == 0:
        return []
    half = (r[V][:, None] + r[V][None, :]) / 2
    sub = D[np.ix_(V, V)]
    conf = (sub > half + 1e-9) & (sub.T > half + 1e-9)
    G = nx.Graph()
    G.add_nodes_from(range(len(V)))
    G.add_edges_from(zip(*np.nonzero(np.triu(conf, 1))))
    clique, _ = nx.max_weight_clique(G, weight=None)
    return [int(V[k]) for k in clique]
