"""The field's metrics on persmon's visit records (no ROS): idleness and interferences.

The definitions are ``persmon_planner.idleness`` (patrolling_sim's ``monitor.cpp`` for idleness,
persmon's for interferences); this module feeds them from what persmon measures:

* **idleness** from the visits' *arrival* times (the peer counts goals reached), within the run
  from the first plan's start;
* **interferences** need the robots' positions.  The monitor has no pose stream of its own, so it
  rebuilds each robot's track from its visits (:func:`legs_from_visits`): at the vertex from arrival
  to departure, on the straight segment between two consecutive visits' vertices at constant speed
  from the one's departure to the other's arrival (exactly the ideal robot's motion,
  ``persmon_robot.pose``; for a base it is the nominal line between the vertices, whatever its actual
  path).  Positions are the instance's x, y (an instance without distinct coordinates has no
  positions: ``count`` None).  Snapshots every ``dt`` (default: the time to cover a quarter of
  ``distance`` at the fastest speed any leg needs) feed ``idleness.interference_events``: an
  encounter is a run of snapshots with the pair within ``distance`` (the peer's
  ``INTERFERENCE_DISTANCE`` is 2 map units).  The same function serves the monitor's
  ``summary.json``, ``persmon export --format patrolling_sim`` (from ``visits.csv``) and
  ``persmon evaluate`` (a walk plan's own visits), so all three agree;
* a walk plan's idleness is exact over its hyperperiod H (:func:`walk_plan_idleness`): the visits of
  one period [H, 2H) with, for each vertex, its last visit before H as the (discarded) first one, so
  every interval of the periodic pattern is counted once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .instance.model import Instance

INTERFERENCE_DISTANCE = 2.0  # the peer's PatrolAgent.h default, in map units


Leg = tuple[int, float, tuple[float, float], float, tuple[float, float]]


def legs_from_visits(xy: np.ndarray, robot: Sequence[int], vertex: Sequence[int], arrive: Sequence[float],
                     depart: Sequence[float]) -> list[Leg]:
    """Straight-line legs ``(robot, t0, xy0, t1, xy1)`` of every robot from its visits (see the module
    docstring): a hold leg per visit, a travel leg between consecutive visits."""
    by: dict[int, list[tuple[float, float, int]]] = {}
    for r, v, a, d in zip(robot, vertex, arrive, depart):
        by.setdefault(int(r), []).append((float(a), float(d), int(v)))
    legs = []
    for r, vs in by.items():
        vs.sort()
        prev = None
        for a, d, v in vs:
            p = (float(xy[v][0]), float(xy[v][1]))
            if prev is not None and a >= prev[0]:
                legs.append((r, prev[0], prev[1], a, p))
            legs.append((r, a, p, max(a, d), p))
            prev = (max(a, d), p)
    return legs


def interference_summary(xy: np.ndarray, robot: Sequence[int], vertex: Sequence[int], arrive: Sequence[float],
                         depart: Sequence[float], distance: float = INTERFERENCE_DISTANCE, dt: float = 0.0,
                         end: float | None = None, count_from: float = -math.inf, max_snapshots: int = 2_000_000,
                         max_events: int | None = 1000) -> dict[str, Any]:
    """``{distance, dt, count, per_robot, events}`` (events: ``[time, robot_a, robot_b]`` from ``count_from``
    on, the first ``max_events``; None: all).  ``count`` is None when the vertices have no distinct
    coordinates (no positions)."""
    from .idleness import leg_interference_events

    out: dict[str, Any] = {"distance": float(distance), "dt": None, "count": 0, "per_robot": {}, "events": []}
    if len(xy) > 1:
        d = np.sqrt(((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1))
        np.fill_diagonal(d, np.inf)
        if d.min() <= 1e-9:
            return dict(out, count=None, reason="the instance's vertices have no distinct x, y")
    legs = legs_from_visits(xy, robot, vertex, arrive, depart)
    if not legs or len({lg[0] for lg in legs}) < 2:
        return out
    if end is not None:
        legs = [lg for lg in legs if lg[1] <= end]
    if dt <= 0:
        vmax = max((math.dist(a, b) / (t1 - t0) for _, t0, a, t1, b in legs if t1 > t0), default=0.0)
        dt = distance / (4 * vmax) if vmax > 0 and distance > 0 else 1.0
    lo = min(lg[1] for lg in legs)
    hi = max(lg[3] for lg in legs) if end is None else end
    dt = max(dt, (hi - lo) / max_snapshots)
    events = [e for e in leg_interference_events(legs, dt, distance, start=lo, end=hi) if e[0] >= count_from]
    per: dict[str, int] = {}
    for _, a, b in events:
        per[str(a)] = per.get(str(a), 0) + 1
        per[str(b)] = per.get(str(b), 0) + 1
    out.update(dt=float(dt), count=len(events), per_robot=per,
               events=[[float(t), a, b] for t, a, b in events[:max_events]])
    return out


def run_metrics(inst: Instance, robot: Sequence[int], vertex: Sequence[int], arrive: Sequence[float],
                depart: Sequence[float], *, start: float = 0.0, end: float | None = None,
                distance: float = INTERFERENCE_DISTANCE, dt: float = 0.0) -> dict[str, Any]:
    """``{"idleness": ..., "interferences": ...}`` of a run's visits (vertex positions), from ``start``."""
    from .idleness import idleness_stats

    xy = inst.xy
    idl = idleness_stats(((v, a, r) for r, v, a in zip(robot, vertex, arrive)), inst.n, start=start, end=end)
    idl = dict(idl, vertices={str(inst.ids[k]): e for k, e in enumerate(idl["vertices"])}, start=float(start))
    return {"idleness": idl,
            "interferences": interference_summary(xy, robot, vertex, arrive, depart, distance, dt, end=end)}


def walk_plan_idleness(inst: Instance, walks: list[Any], *, distance: float = INTERFERENCE_DISTANCE
                       ) -> dict[str, Any]:
    """The idleness block of a walk plan, exact over its hyperperiod H, and its interferences over [H, 2H)
    (see the module docstring).  Walks whose periods have no common period (irrational ratios): the
    block over 10 times the longest period, ``exact`` False (also when one hyperperiod holds more than
    a million visits)."""
    from .idleness import idleness_stats
    from .latency.walks import _common_period, expand, visits_in

    scheds = [expand(inst, w) for w in walks]
    periods = [s.period for s in scheds if s.period > 0]
    H = _common_period(periods) if periods else None
    if H is not None and sum(len(sc.vertex) * 2 * H / sc.period for sc in scheds if sc.period > 0) > 2e6:
        H = None  # a hyperperiod of more than a million visits: approximate
    exact = H is not None
    if H is None:
        H = 10 * max(periods) if periods else 1.0
    rows = []  # (robot, vertex, arrive, depart) over [0, 2H)
    for r, s in enumerate(scheds):
        v, a, d = visits_in(s, 0.0, 2 * H)
        rows += [(r, int(x), float(y), float(z)) for x, y, z in zip(v, a, d)]
    last_before: dict[int, float] = {}
    for _, v, a, _ in rows:
        if a < H and a > last_before.get(v, -math.inf):
            last_before[v] = a
    vis = [(v, a, r) for r, v, a, _ in rows if a >= H] + [(v, a, -1) for v, a in last_before.items()]
    start = min([H] + list(last_before.values()))
    idl = idleness_stats(vis, inst.n, start=start, end=2 * H - 1e-9 * max(1.0, H))
    idl = dict(idl, vertices={str(inst.ids[k]): e for k, e in enumerate(idl["vertices"])}, hyperperiod=float(H),
               exact=exact)
    inter = interference_summary(inst.xy, [x[0] for x in rows], [x[1] for x in rows], [x[2] for x in rows],
                                 [x[3] for x in rows], distance, end=2 * H, count_from=H)
    inter["window"] = [float(H), float(2 * H)]  # the encounters of one hyperperiod (starting in [H, 2H))
    return {"idleness": idl, "interferences": inter}


class FieldLog:
    """Every visit a monitor holds, for the field's metrics (the latency tracker folds its history; these
    need the whole run): :meth:`metrics` at most every ``period`` wall s, else the last result."""

    def __init__(self, distance: float = INTERFERENCE_DISTANCE, dt: float = 0.0, period: float = 5.0) -> None:
        self.robot: list[int] = []
        self.vertex: list[int] = []
        self.arrive: list[float] = []
        self.depart: list[float] = []
        self.distance, self.dt, self.period = float(distance), float(dt), float(period)
        self.cache: tuple[int, float, dict[str, Any] | None] = (-1, -math.inf, None)  # (visits, wall, result)
        self.cost = 0.0  # wall s the last recomputation took

    def add(self, vertex: int, arrive: float, depart: float, robot: int) -> None:
        self.vertex.append(int(vertex))
        self.arrive.append(float(arrive))
        self.depart.append(float(depart))
        self.robot.append(int(robot))

    def metrics(self, inst: Instance, start: float, now: float, *, force: bool = False) -> dict[str, Any] | None:
        import time

        n, wall, res = self.cache
        w = time.monotonic()
        # between forced (final) results at most one recomputation every ``period`` wall s, and never more
        # often than 10 times its own cost: the metrics take at most a tenth of the monitor's time
        if res is not None and (n == len(self.vertex) or (not force and w - wall < max(self.period, 10 * self.cost))):
            return res
        res = run_metrics(inst, self.robot, self.vertex, self.arrive, self.depart, start=start, end=now,
                          distance=self.distance, dt=self.dt)
        self.cache = (len(self.vertex), w, res)
        self.cost = time.monotonic() - w
        return res
