"""Independent reference for timed periodic walks: an event-by-event simulation in exact arithmetic.

It shares no code with persmon: it reads the instance as the JSON document (vertices, edges,
``directed``, ``stay``), folds the stays in itself (thesis 3.2: s(v) is added to every edge into
v), computes its own shortest paths (Floyd-Warshall over Fractions), and moves every robot edge
by edge on its own event queue and clock.  A vertex is occupied from a robot's arrival to its
departure (pass-through vertices: arrive == depart); latency (Definition 3.2.1) is the longest
time a vertex is left unoccupied, measured by counting occupants as the events happen.

The walk convention (persmon's TimedWalk docstring, restated here, not imported): a walk
``(v_1, h_1), ..., (v_k, h_k)`` is a closed cycle (the return ``v_k -> v_1`` is implicit), joined
by shortest paths whose inner vertices are visits; a walk written explicitly closed
(``v_k == v_1``) is the cycle without its last vertex, whose hold is added to the first's; at
robot time t the robot is where the base walk is at base time ``t + phase`` (mod the period),
and a robot whose plan starts at ``start`` runs on robot time ``t - start``.

Shortest paths with ties make the inner vertices ambiguous: :class:`AmbiguousPath` is raised
so a test cannot pass or fail on a tie-break, unless the caller passes ``tie(u, j, candidates)``
choosing the next vertex among the ones the reference found on a shortest way (tests on
integer instances use the library's choice there, checked to be one of the candidates; timing,
visits and gaps stay the reference's own).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

INF = None  # unreachable / never visited


class AmbiguousPath(ValueError):
    """Two shortest paths between consecutive walk vertices pass different vertices."""


def exact(x: Any) -> Fraction:
    """The exact value of a JSON number as written: a float is read from its shortest decimal form
    (12.34 is 1234/100, as in the file), an int or a Fraction as it is."""
    if isinstance(x, float):
        return Fraction(repr(x))
    return Fraction(x)


class Graph:
    """The folded graph of an instance document, with Floyd-Warshall distances."""

    def __init__(self, doc: dict[str, Any], tie: Any = None) -> None:
        self.tie = tie
        self.ids = [v["id"] for v in doc["vertices"]]
        self.pos = {vid: k for k, vid in enumerate(self.ids)}
        for vid in list(self.ids):  # "3" and 3 name the same vertex in messages
            self.pos.setdefault(str(vid), self.pos[vid])
        n = self.n = len(self.ids)
        stay = [exact(v.get("stay", 0) or 0) for v in doc["vertices"]]
        self.latency = [None if v.get("latency") is None else exact(v["latency"]) + stay[k]
                        for k, v in enumerate(doc["vertices"])]
        self.edge: list[list[Fraction | None]] = [[None] * n for _ in range(n)]

        def put(i: int, j: int, w: Fraction) -> None:
            if i != j and (self.edge[i][j] is None or w < self.edge[i][j]):
                self.edge[i][j] = w

        for e in doc["edges"]:
            i, j, w = self.pos[e["source"]], self.pos[e["target"]], exact(e["length"])
            put(i, j, w + stay[j])
            if not doc.get("directed", False):
                put(j, i, w + stay[i])
        d: list[list[Fraction | None]] = [[self.edge[i][j] for j in range(n)] for i in range(n)]
        for i in range(n):
            d[i][i] = Fraction(0)
        for k in range(n):
            for i in range(n):
                if d[i][k] is None:
                    continue
                for j in range(n):
                    if d[k][j] is not None and (d[i][j] is None or d[i][k] + d[k][j] < d[i][j]):
                        d[i][j] = d[i][k] + d[k][j]
        self.dist = d

    def path(self, i: int, j: int) -> list[int]:
        """The unique shortest path i -> j (both ends); AmbiguousPath if it is not unique."""
        if self.dist[i][j] is None:
            raise ValueError(f"no path {self.ids[i]!r} -> {self.ids[j]!r}")
        out = [i]
        while out[-1] != j:
            u = out[-1]
            nxt = [k for k in range(self.n) if self.edge[u][k] is not None and self.dist[k][j] is not None
                   and self.edge[u][k] + self.dist[k][j] == self.dist[u][j]]
            if len(nxt) > 1 and self.tie is not None:
                k = self.tie(u, j, nxt)
                if k not in nxt:
                    raise AmbiguousPath(f"tie-break {self.ids[u]!r} -> {self.ids[k]!r} is not on a shortest way "
                                        f"to {self.ids[j]!r} ({[self.ids[x] for x in nxt]})")
                nxt = [k]
            if len(nxt) != 1:
                raise AmbiguousPath(f"{len(nxt)} shortest ways {self.ids[u]!r} -> {self.ids[j]!r}")
            out.append(nxt[0])
        return out


@dataclass
class Robot:
    """One robot: walk (vertex ids), holds, phase, and the plan's start time."""

    walk: list[Any]
    holds: list[Any] | None = None
    phase: Any = 0
    start: Any = 0
    name: int = 0


def legs(g: Graph, r: Robot) -> list[tuple[int, Fraction, Fraction]]:
    """One period as (vertex, hold, travel time to the next leg's vertex), edge by edge."""
    vs = [g.pos[v] for v in r.walk]
    hs = [exact(h) for h in (r.holds or [0] * len(vs))]
    if len(vs) > 1 and vs[-1] == vs[0]:
        hs[0] += hs[-1]
        vs, hs = vs[:-1], hs[:-1]
    out = []
    for a, (u, h) in enumerate(zip(vs, hs)):
        if len(vs) == 1:
            return [(u, h, Fraction(0))]
        p = g.path(u, vs[(a + 1) % len(vs)])
        out.append((u, h, g.edge[p[0]][p[1]] if len(p) > 1 else Fraction(0)))
        for x, y in zip(p[1:-1], p[2:]):
            out.append((x, Fraction(0), g.edge[x][y]))
    return out


def period(g: Graph, r: Robot) -> Fraction:
    return sum((h + t for _, h, t in legs(g, r)), Fraction(0))


def common_period(periods: list[Fraction]) -> Fraction:
    """lcm of positive rationals: lcm of the numerators over the gcd of the denominators (reduced)."""
    ps = [p for p in periods if p > 0]
    if not ps:
        return Fraction(0)
    num, den = ps[0].numerator, ps[0].denominator
    for p in ps[1:]:
        num = num * p.numerator // math.gcd(num, p.numerator)
        den = math.gcd(den, p.denominator)
    return Fraction(num, den)


@dataclass
class Run:
    """What the simulation saw: visits (robot, vertex, arrive, depart) with arrival in the window,
    and per vertex the gaps (arrival time, length) between an observed departure and the next
    observed arrival when the vertex had been left empty."""

    visits: list[tuple[int, int, Fraction, Fraction]]
    gaps: dict[int, list[tuple[Fraction, Fraction]]]
    always: set[int]  # vertices a stationary robot occupies throughout


def simulate(g: Graph, robots: list[Robot], t_from: Any, t_to: Any) -> Run:
    """Run every robot from the far past; observe arrivals in ``[t_from, t_to)``.

    Each robot's first event is its arrival at its walk's first vertex at robot time ``-phase``
    shifted back by whole periods to before ``t_from``.  Events are processed in time order,
    arrivals before departures at equal times (a hand-over leaves no gap, a pass-through is
    occupied for an instant).  Departures of visits that arrived before ``t_from`` are not
    observed, so the observed gaps are those a monitor listening from ``t_from`` can measure.
    """
    t_from, t_to = exact(t_from), exact(t_to)
    heap: list[tuple[Fraction, int, int, int, int]] = []  # (time, 0 arrive / 1 depart, seq, robot, leg)
    seq = 0
    plans = []
    always: set[int] = set()
    for k, r in enumerate(robots):
        lg = legs(g, r)
        T = sum((h + t for _, h, t in lg), Fraction(0))
        plans.append(lg)
        if T == 0:
            always.add(lg[0][0])
            continue
        t0 = exact(r.start) - exact(r.phase)
        t0 -= T * (math.floor((t0 - t_from) / T) + 1)  # strictly before the window
        heapq.heappush(heap, (t0, 0, seq, k, 0))
        seq += 1
    occupants = [0] * g.n
    observed: dict[tuple[int, int], bool] = {}  # (robot, leg) of the current visit: arrival observed?
    free_since: list[Fraction | None] = [None] * g.n
    visits: list[tuple[int, int, Fraction, Fraction]] = []
    open_visit: dict[int, int] = {}
    gaps: dict[int, list[tuple[Fraction, Fraction]]] = {v: [] for v in range(g.n)}
    while heap:
        t, kind, _, k, i = heapq.heappop(heap)
        v, hold, travel = plans[k][i]
        if kind == 0:
            if t >= t_to:
                continue  # the robot stops here: nothing after the window is observed
            seen = t >= t_from
            observed[(k, i)] = seen
            if seen:
                if occupants[v] == 0 and free_since[v] is not None:
                    gaps[v].append((t, t - free_since[v]))
                occupants[v] += 1
                open_visit[k] = len(visits)
                visits.append((robots[k].name, v, t, t + hold))
            heapq.heappush(heap, (t + hold, 1, seq, k, i))
        else:
            if observed.pop((k, i)):
                occupants[v] -= 1
                if occupants[v] == 0:
                    free_since[v] = t
            nxt = (i + 1) % len(plans[k])
            heapq.heappush(heap, (t + travel, 0, seq, k, nxt))
        seq += 1
    return Run(visits, gaps, always)


def latency(doc: dict[str, Any], robots: list[Robot], tie: Any = None) -> dict[Any, Fraction | None]:
    """Definition 3.2.1 per vertex id: the longest gap in the periodic regime (None: never visited).

    The pattern of all robots repeats with the common period H, so observing from one longest
    period before 0 and taking the gaps that end in ``[0, H + T_max]`` sees every gap there is.
    """
    g = Graph(doc, tie)
    Ts = [period(g, r) for r in robots]
    H = common_period(Ts)
    Tmax = max(Ts) if Ts else Fraction(0)
    run = simulate(g, robots, -2 * Tmax - 1, H + 2 * Tmax + 1)
    visited = {v for _, v, _, _ in run.visits} | run.always
    out: dict[Any, Fraction | None] = {}
    for v in range(g.n):
        if v in run.always:
            out[g.ids[v]] = Fraction(0)
        elif v not in visited:
            out[g.ids[v]] = INF
        else:
            gs = [gap for t, gap in run.gaps[v] if 0 <= t <= H + Tmax]
            out[g.ids[v]] = max(gs, default=Fraction(0))
    return out


def observed_max(doc: dict[str, Any], robots: list[Robot], t_from: Any, t_to: Any,
                 tie: Any = None) -> dict[Any, Fraction | None]:
    """The largest gap a monitor hearing exactly the visits arriving in ``[t_from, t_to)`` measures
    per vertex id (None: fewer than two observed visits with a gap between)."""
    g = Graph(doc, tie)
    run = simulate(g, robots, t_from, t_to)
    return {g.ids[v]: (max(x for _, x in run.gaps[v]) if run.gaps[v] else None) for v in range(g.n)}


def robots_from_plan(plan: dict[str, Any]) -> list[Robot]:
    """Robots from a ``plan`` message document (kind walks) as it goes over the wire."""
    assert plan["kind"] == "walks", plan["kind"]
    return [Robot(r["walk"], r.get("holds"), r.get("phase", 0), plan.get("start_time", 0), r["robot"])
            for r in plan["robots"]]


def library_tie(inst: Any):
    """A tie-break taking persmon's choice (``inst.path``) where the reference finds several
    shortest ways; the reference still checks that choice is one of them."""
    return lambda u, j, cands: inst.path(u, j)[1]


def as_float(x: Fraction | None) -> float:
    return math.inf if x is None else float(x)


def gaps_of_visits(visits: list[tuple[Any, Any, Any]], since: Any = None) -> dict[Any, list[tuple[Fraction, Fraction]]]:
    """Per vertex, the gaps (arrival, length) a monitor hearing exactly these visits measures.

    ``visits`` are (vertex, arrive, depart) in any order, read exactly (:func:`exact`).  As in
    :func:`simulate`: a vertex is occupied from each arrival to its departure, events in time
    order with arrivals before departures at equal times (a hand-over leaves no gap), and a gap
    runs from the moment the vertex is left empty to the next arrival.  ``since``: only gaps
    starting (the vertex left empty) at or after it.
    """
    events = sorted([(exact(a), 0, k, v) for k, (v, a, _) in enumerate(visits)]
                    + [(exact(d), 1, k, v) for k, (v, _, d) in enumerate(visits)], key=lambda e: e[:3])
    occupants: dict[Any, int] = {}
    free_since: dict[Any, Fraction] = {}
    gaps: dict[Any, list[tuple[Fraction, Fraction]]] = {}
    lo = None if since is None else exact(since)
    for t, kind, _, v in events:
        gaps.setdefault(v, [])
        if kind == 0:
            if occupants.get(v, 0) == 0 and v in free_since and (lo is None or free_since[v] >= lo):
                gaps[v].append((t, t - free_since[v]))
            occupants[v] = occupants.get(v, 0) + 1
        else:
            occupants[v] -= 1
            if occupants[v] == 0:
                free_since[v] = t
    return gaps
