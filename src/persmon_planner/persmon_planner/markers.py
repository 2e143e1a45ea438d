"""What the ``viz`` node draws, as plain data (no ROS): colours and marker geometry.

The node (``nodes/viz_node.py``) only turns these into ``visualization_msgs/Marker``.  Every
marker has a namespace and an id, as RViz and Foxglove key markers by (ns, id):

- ``vertices``: one sphere per vertex (id = vertex position), coloured by latency / r(v);
- ``labels``: the vertex id as text above each sphere;
- ``edges``: the graph's edges as one line list;
- ``robots``: robot k's support (id k): its expanded walk, or the transitions i -> j (i != j)
  of its chain with positive probability, each as a line list in the robot's colour.

The latency shown is the *current* latency of Definition 3.2.1 as seen from the visits so far:
the time since the latest departure from v (0 while a robot is there), and, before the first
visit, the time since the patrol started (our choice: an unvisited vertex is as stale as the
patrol is old).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GREY = (0.55, 0.55, 0.55, 1.0)
#: robot colours (matplotlib's tab10), so the PNG plots and the live view agree
ROBOT_COLOURS = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
                 (0.58, 0.4, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5),
                 (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)]


def latency_fraction(current: float, r: float) -> float | None:
    """latency / r(v), or None when v is unconstrained (r infinite or not positive)."""
    if not np.isfinite(r) or r <= 0:
        return None
    return max(0.0, float(current)) / float(r)


def latency_colour(current: float, r: float) -> tuple[float, float, float, float]:
    """RGBA from green (just visited) through yellow (half of r(v)) to red (r(v) reached or
    exceeded); grey when v is unconstrained."""
    f = latency_fraction(current, r)
    if f is None:
        return GREY
    f = min(f, 1.0)
    # piecewise linear: (0, 0.8, 0) -> (1, 0.85, 0) at 0.5 -> (0.85, 0, 0) at 1
    if f <= 0.5:
        s = f / 0.5
        return (s, 0.8 + 0.05 * s, 0.0, 1.0)
    s = (f - 0.5) / 0.5
    return (1.0 - 0.15 * s, 0.85 * (1.0 - s), 0.0, 1.0)


def current_latency(n: int, vertex: np.ndarray, depart: np.ndarray, now: float, start: float = 0.0) -> np.ndarray:
    """Per vertex: ``now - max(depart)`` over its visits (clipped at 0), ``now - start`` if never visited."""
    last = np.full(n, -np.inf)
    if len(vertex):
        np.maximum.at(last, np.asarray(vertex, dtype=int), np.asarray(depart, dtype=float))
    ref = np.where(np.isfinite(last), last, start)
    return np.maximum(now - ref, 0.0)


@dataclass
class MarkerSpec:
    """One marker: ``kind`` is sphere, text, or line_list (points taken in pairs)."""

    ns: str
    id: int
    kind: str
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    colour: tuple[float, float, float, float] = GREY
    text: str = ""
    points: list[tuple[float, float, float]] = field(default_factory=list)


def _scale(xy: np.ndarray) -> float:
    """A size for spheres and lines: a fraction of the shortest distance between two vertices."""
    if len(xy) < 2:
        return 1.0
    d = np.sqrt(((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1))
    d = d[d > 0]
    return float(0.3 * d.min()) if d.size else 1.0


def vertex_markers(xy: np.ndarray, current: np.ndarray, r: np.ndarray) -> list[MarkerSpec]:
    """One sphere per vertex (id = position), coloured by :func:`latency_colour`."""
    s = _scale(xy)
    return [MarkerSpec("vertices", k, "sphere", (float(xy[k, 0]), float(xy[k, 1]), 0.0), s,
                       latency_colour(current[k], r[k])) for k in range(len(xy))]


def static_markers(xy: np.ndarray, ids: list, edges: list[tuple[int, int]],
                   supports: dict[int, list[tuple[int, int]]]) -> list[MarkerSpec]:
    """Labels, edges and each robot's support (pairs of vertex positions)."""
    s = _scale(xy)
    out = [MarkerSpec("labels", k, "text", (float(xy[k, 0]), float(xy[k, 1]), 1.2 * s), 0.8 * s,
                      (0.1, 0.1, 0.1, 1.0), str(ids[k])) for k in range(len(xy))]

    def pts(pairs, z):
        return [p for i, j in pairs for p in ((float(xy[i, 0]), float(xy[i, 1]), z),
                                              (float(xy[j, 0]), float(xy[j, 1]), z))]

    out.append(MarkerSpec("edges", 0, "line_list", scale=0.15 * s, colour=(0.7, 0.7, 0.7, 1.0),
                          points=pts(edges, 0.0)))
    for k, (rid, pairs) in enumerate(sorted(supports.items())):
        c = ROBOT_COLOURS[rid % len(ROBOT_COLOURS)]
        out.append(MarkerSpec("robots", rid, "line_list", scale=0.3 * s, colour=(*c, 0.8),
                              points=pts(pairs, 0.05 * s * (k + 1))))
    return out


def walk_support(path: list[int]) -> list[tuple[int, int]]:
    """Consecutive pairs of a closed expanded walk (the return to its start included)."""
    if len(path) < 2:
        return []
    return [(int(a), int(b)) for a, b in zip(path, list(path[1:]) + [path[0]]) if a != b]


def chain_support(vertices: list[int], P: np.ndarray) -> list[tuple[int, int]]:
    """Transitions ``vertices[i] -> vertices[j]`` (i != j) with positive probability."""
    P = np.asarray(P, dtype=float)
    a, b = np.nonzero(P > 0)
    return [(int(vertices[i]), int(vertices[j])) for i, j in zip(a, b) if i != j]


def changed(old: list[tuple[float, ...]] | None, new: list[tuple[float, ...]], tol: float = 0.01) -> list[int]:
    """Positions whose colour moved by more than ``tol`` in any channel (all of them without ``old``)."""
    if old is None or len(old) != len(new):
        return list(range(len(new)))
    return [k for k, (a, b) in enumerate(zip(old, new)) if max(abs(x - y) for x, y in zip(a, b)) > tol]
