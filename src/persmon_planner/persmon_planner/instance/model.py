"""The problem instance: a weighted graph with per-vertex monitoring data (thesis 3.2, 4.2).

Stay (inspection) times are folded in as thesis 3.2 prescribes: the stay s(v) is added to the
length of every edge into v and to r(v).  Everything downstream (latency, planners, robots,
monitor) works in that folded model, so a robot's "arrival" at v is the end of its inspection
and every reported latency is a folded latency, to be compared with ``r(v) + s(v)``.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from .durations import Duration, InstanceError

VertexId = Hashable


@dataclass
class Vertex:
    """One location: r(v) = ``latency`` (None: unconstrained), phi = ``weight``, psi = ``arrival``."""

    id: VertexId
    x: float = 0.0
    y: float = 0.0
    latency: float | None = None
    weight: float = 1.0
    arrival: float | None = None
    duration: Duration | None = None
    stay: float = 0.0


@dataclass
class Edge:
    source: VertexId
    target: VertexId
    length: float


SMALL_APSP = 150  # vertices up to which :func:`dijkstra_all` (numpy, no scipy import) gives the metric closure


def dijkstra_all(L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shortest paths from every source at once (Dijkstra, one settled vertex per source and step, each
    step a numpy operation over all sources); ``L[i, j]`` the length of edge i -> j, ``inf`` where none (the
    diagonal too).  Returns distances (``inf`` if unreachable, zero diagonal) and predecessors (-9999 where
    none), as ``scipy.sparse.csgraph.shortest_path(method="D", return_predecessors=True)`` does.  Each
    distance is the same floating-point sum, in the same order (the settled vertex's distance plus the
    edge), so the two agree exactly for non-negative lengths (tests/core/test_apsp.py); on an exact tie
    between two paths the predecessor may be the other one.  O(n^3) element operations: for small n only."""
    n = len(L)
    d = np.full((n, n), np.inf)
    np.fill_diagonal(d, 0.0)
    pred = np.full((n, n), -9999, dtype=np.int32)
    done = np.zeros((n, n), dtype=bool)
    rows = np.arange(n)
    for _ in range(n):
        masked = np.where(done, np.inf, d)
        u = masked.argmin(axis=1)
        du = masked[rows, u]
        live = np.isfinite(du)
        if not live.any():
            break
        r, uu = rows[live], u[live]
        done[r, uu] = True
        cand = du[live][:, None] + L[uu]
        better = (cand < d[r]) & ~done[r]
        d[r] = np.where(better, cand, d[r])
        pred[r] = np.where(better, uu[:, None], pred[r])
    return d, pred


@dataclass
class Instance:
    """A directed (or undirected) weighted graph with latency constraints and event data.

    Vertices are addressed by position ``0..n-1`` in every array; ``ids[k]`` is the file's id.
    An undirected instance has each edge in both directions.  ``arrival`` defaults to 1/n.
    """

    vertices: list[Vertex]
    edges: list[Edge]
    directed: bool = False
    name: str = "instance"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    # ----------------------------------------------------------------- identity
    @property
    def n(self) -> int:
        return len(self.vertices)

    @cached_property
    def ids(self) -> list[VertexId]:
        return [v.id for v in self.vertices]

    @cached_property
    def index(self) -> dict[VertexId, int]:
        return {v.id: k for k, v in enumerate(self.vertices)}

    def idx(self, vid: VertexId) -> int:
        """Position of vertex id ``vid``; accepts ``"3"`` for an integer id 3 and vice versa; InstanceError for
        anything else, an unhashable value (a list from a message) included."""
        try:
            hash(vid)
        except TypeError:
            raise InstanceError(f"unknown vertex id {vid!r}") from None
        if vid in self.index:
            return self.index[vid]
        alt: Any = str(vid) if not isinstance(vid, str) else (int(vid) if vid.lstrip("-").isdigit() else None)
        if alt is not None and alt in self.index:
            return self.index[alt]
        raise InstanceError(f"unknown vertex id {vid!r}")

    # ----------------------------------------------------------------- checks
    def validate(self) -> None:
        """Raise InstanceError naming the field when anything is inconsistent."""
        if not self.vertices:
            raise InstanceError("vertices: must not be empty")
        seen: set = set()
        for k, v in enumerate(self.vertices):
            if v.id in seen:
                raise InstanceError(f"vertices[{k}].id: duplicate id {v.id!r}")
            seen.add(v.id)
            for name in ("latency", "weight", "arrival", "stay"):
                val = getattr(v, name)
                if val is None:
                    continue
                if not np.isfinite(val) and not (name == "latency" and val == np.inf):
                    raise InstanceError(f"vertices[{k}].{name}: must be finite, got {val!r}")
                if val < 0 or (name == "latency" and val == 0):
                    bound = "> 0" if name == "latency" else ">= 0"
                    raise InstanceError(f"vertices[{k}].{name}: must be {bound}, got {val!r}")
        for k, e in enumerate(self.edges):
            for end in ("source", "target"):
                if getattr(e, end) not in seen:
                    raise InstanceError(f"edges[{k}].{end}: unknown vertex {getattr(e, end)!r}")
            if not np.isfinite(e.length) or e.length < 0:
                raise InstanceError(f"edges[{k}].length: must be a finite number >= 0, got {e.length!r}")
            if e.length == 0 and e.source != e.target:
                raise InstanceError(f"edges[{k}].length: must be > 0 between distinct vertices")

    # ----------------------------------------------------------------- arrays
    @cached_property
    def stay(self) -> np.ndarray:
        return np.array([v.stay for v in self.vertices], dtype=float)

    @cached_property
    def length_matrix(self) -> np.ndarray:
        """Direct edge lengths with stays folded in; ``inf`` where there is no edge.

        The diagonal is ``inf`` unless a self loop is listed.  Parallel edges keep the shortest.
        """
        L = np.full((self.n, self.n), np.inf)
        for e in self.edges:
            i, j = self.index[e.source], self.index[e.target]
            w = e.length + self.stay[j]
            L[i, j] = min(L[i, j], w)
            if not self.directed:
                wr = e.length + self.stay[i]
                L[j, i] = min(L[j, i], wr)
        return L

    @cached_property
    def _apsp(self) -> tuple[np.ndarray, np.ndarray]:
        L = self.length_matrix.copy()
        np.fill_diagonal(L, np.inf)
        if self.n <= SMALL_APSP:
            return dijkstra_all(L)
        # imported here: scipy.sparse costs 0.3-0.6 s of every node's start-up (every robot, the monitor, the
        # planner and the world load an instance), so only a large instance pays it
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import shortest_path

        finite = np.isfinite(L)
        g = csr_matrix((L[finite], np.nonzero(finite)), shape=L.shape)
        d, pred = shortest_path(g, method="D", directed=True, return_predecessors=True)
        return d, pred

    @property
    def distance(self) -> np.ndarray:
        """Metric closure: shortest-path lengths (``inf`` if unreachable), zero diagonal."""
        return self._apsp[0]

    def path(self, i: int, j: int) -> list[int]:
        """Vertex positions on a shortest path from ``i`` to ``j``, both ends included."""
        if i == j:
            return [i]
        d, pred = self._apsp
        if not np.isfinite(d[i, j]):
            raise InstanceError(f"no path from {self.ids[i]!r} to {self.ids[j]!r}")
        out = [j]
        while out[-1] != i:
            out.append(int(pred[i, out[-1]]))
        return out[::-1]

    @cached_property
    def strongly_connected(self) -> bool:
        return bool(np.isfinite(self.distance).all())

    @cached_property
    def r(self) -> np.ndarray:
        """Latency constraints r(v) + s(v) (folded stays); ``inf`` where unconstrained."""
        return np.array([np.inf if v.latency is None else v.latency + v.stay for v in self.vertices])

    @cached_property
    def phi(self) -> np.ndarray:
        return np.array([v.weight for v in self.vertices], dtype=float)

    @cached_property
    def psi(self) -> np.ndarray:
        return np.array([1.0 / self.n if v.arrival is None else v.arrival for v in self.vertices])

    @property
    def durations(self) -> list[Duration | None]:
        return [v.duration for v in self.vertices]

    @cached_property
    def xy(self) -> np.ndarray:
        return np.array([[v.x, v.y] for v in self.vertices], dtype=float)

    def neighbours(self, i: int) -> list[int]:
        """Out-neighbours of position ``i`` (self loop excluded)."""
        row = self.length_matrix[i]
        return [int(j) for j in np.nonzero(np.isfinite(row))[0] if j != i]

    def require_connected(self) -> None:
        """Raise unless every vertex can reach every other (needed for any periodic patrol)."""
        if not self.strongly_connected:
            bad = np.argwhere(~np.isfinite(self.distance))[0]
            raise InstanceError(
                f"edges: graph is not strongly connected (no path from {self.ids[bad[0]]!r} "
                f"to {self.ids[bad[1]]!r}); latency constraints cannot be met"
            )
