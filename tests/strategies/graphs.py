"""Tiny graphs for the hand-worked strategy tests."""

from __future__ import annotations

from persmon_planner.instance import instance_from_dict


def graph(edges, n=None, name="tiny", xy=None):
    """Undirected instance on vertices 0..n-1 from ``(u, v, length)`` edges."""
    n = n if n is not None else 1 + max(max(u, v) for u, v, _ in edges)
    verts = [{"id": i, "x": float(xy[i][0]) if xy else 0.0, "y": float(xy[i][1]) if xy else 0.0} for i in range(n)]
    return instance_from_dict({"name": name, "vertices": verts,
                               "edges": [{"source": u, "target": v, "length": float(w)} for u, v, w in edges]})


def star(lengths=(1, 2, 4)):
    """Centre 0, leaf k at edge length lengths[k-1]."""
    return graph([(0, k + 1, w) for k, w in enumerate(lengths)])


def path(n, length=1.0):
    return graph([(i, i + 1, length) for i in range(n - 1)])
