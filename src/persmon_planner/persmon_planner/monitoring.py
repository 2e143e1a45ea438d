"""Latency bookkeeping from reported visits (no ROS): what the monitor node computes.

Visits may arrive out of order (robots are separate processes), so all visits are kept per
vertex and gaps are recomputed from the sorted record: the maximum observed latency of v is
the largest ``arrive_next - max(depart so far)`` between consecutive visits by any robot
(Definition 3.2.1 over the observed window), the same sweep the exact evaluator runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .latency.walks import merged_visits


@dataclass
class LatencyTracker:
    n: int
    vertex: list[int] = field(default_factory=list)
    arrive: list[float] = field(default_factory=list)
    depart: list[float] = field(default_factory=list)
    robot: list[int] = field(default_factory=list)
    plan: list[int] = field(default_factory=list)
    # folded history (``fold``): per vertex the visits no longer kept and the staircase of gaps
    # (start, length), each longer than every later folded gap, so "max over gaps starting >= since"
    # stays exact for any ``since``
    folded_count: np.ndarray | None = None
    stairs: dict[int, list[tuple[float, float]]] = field(default_factory=dict)
    boundary: float = -np.inf  # visits arriving before it have been folded

    def add(self, vertex: int, arrive: float, depart: float, robot: int = 0, plan_id: int = 0) -> None:
        self.vertex.append(int(vertex))
        self.arrive.append(float(arrive))
        self.depart.append(float(depart))
        self.robot.append(int(robot))
        self.plan.append(int(plan_id))

    def __len__(self) -> int:
        return len(self.vertex) + (int(self.folded_count.sum()) if self.folded_count is not None else 0)

    def fold(self, before: float) -> list[tuple[int, float, float, int, int]]:
        """Bounded history: forget the visits arriving before ``before`` but the last one of each vertex,
        keeping their gaps in ``stairs`` (stats stay exact) and their count.  Returns the forgotten
        visits (vertex, arrive, depart, robot, plan) in arrival order, for an archive.  Visits arriving
        later than ``before`` but dated earlier must not come afterwards (choose ``before`` well behind)."""
        if before <= self.boundary or not self.vertex:
            return []
        v, a, d = np.asarray(self.vertex), np.asarray(self.arrive), np.asarray(self.depart)
        order = np.lexsort((a, v))
        vs, as_, cm_v, starts = merged_visits(v, a, d)
        old = as_ < before
        last_old = old & ~np.r_[(vs[1:] == vs[:-1]) & old[1:], False]  # the last old visit of each vertex
        if self.folded_count is None:
            self.folded_count = np.zeros(self.n, dtype=int)
        gap_end = old[1:] & ~starts[1:]  # gaps between two old visits
        for k in np.nonzero(gap_end)[0]:
            st, g = float(cm_v[k]), float(as_[k + 1] - cm_v[k])
            stairs = self.stairs.setdefault(int(vs[k]), [])
            while stairs and stairs[-1][1] <= g:
                stairs.pop()
            stairs.append((st, g))
        drop = old & ~last_old
        np.add.at(self.folded_count, vs[drop], 1)
        keep_sorted = ~drop
        idx = order[keep_sorted]
        d_keep = np.where(last_old, cm_v, d[order])[keep_sorted]  # a kept last visit carries the running max
        out = [(int(self.vertex[k]), self.arrive[k], self.depart[k], self.robot[k], self.plan[k])
               for k in sorted(order[drop], key=lambda k: self.arrive[k])]
        self.vertex = [self.vertex[k] for k in idx]
        self.arrive = [self.arrive[k] for k in idx]
        self.depart = [float(x) for x in d_keep]
        self.robot = [self.robot[k] for k in idx]
        self.plan = [self.plan[k] for k in idx]
        self.boundary = before
        return out

    def stats(self, now: float, since: float = -np.inf) -> dict[str, np.ndarray]:
        """Per vertex: ``max`` gap among the gaps that start (a departure) at or after ``since``
        (nan if there is none),
        ``current`` = now - last departure (nan if never visited), ``visits`` count, ``last``."""
        v = np.asarray(self.vertex, dtype=int)
        a = np.asarray(self.arrive)
        d = np.asarray(self.depart)
        mx = np.full(self.n, np.nan)
        cur = np.full(self.n, np.nan)
        last = np.full(self.n, np.nan)
        cnt = np.bincount(v, minlength=self.n) if len(v) else np.zeros(self.n, dtype=int)
        if len(v):
            v, a, cm, starts = merged_visits(v, a, d)
            same = ~starts[1:]
            gaps = np.where(same & (cm[:-1] >= since), a[1:] - cm[:-1], -np.inf)
            tmp = np.full(self.n, -np.inf)
            np.maximum.at(tmp, v[1:], gaps)
            mx = np.where(np.isfinite(tmp), np.maximum(tmp, 0.0), np.nan)
            ends = np.r_[np.nonzero(starts)[0][1:] - 1, len(v) - 1]
            last[v[ends]] = cm[ends]
            cur = np.where(np.isnan(last), np.nan, np.maximum(now - last, 0.0))
        if self.folded_count is not None:
            cnt = cnt + self.folded_count
            for j, stairs in self.stairs.items():
                g = [gap for st, gap in stairs if st >= since]
                if g:
                    mx[j] = max(g[0], 0.0) if np.isnan(mx[j]) else max(mx[j], g[0])
        return {"max": mx, "current": cur, "visits": cnt, "last": last}


def expected_gaps(inst, plan) -> dict[int, float]:
    """Per robot of ``plan``, the longest time between two of its consecutive visits (any vertex):
    what "no visit for too long" is measured against when deciding a robot is lost."""
    from .latency.walks import expand
    from .plans import plan_to_chains, plan_to_reactive, plan_to_walks

    out: dict[int, float] = {}
    if plan.kind == "reactive":  # a strategy moves to a neighbour: at most the longest edge between visits
        L = inst.length_matrix
        off = ~np.eye(inst.n, dtype=bool) & np.isfinite(L)
        longest = float(L[off].max()) if off.any() else 0.0
        return {rid: longest for rid in plan_to_reactive(inst, plan)}
    if plan.kind == "walks":
        for rid, w in plan_to_walks(inst, plan).items():
            s = expand(inst, w)
            if s.period <= 0:
                out[rid] = 0.0
                continue
            nxt = np.r_[s.arrive[1:], s.arrive[0] + s.period]
            out[rid] = float(np.max(nxt - s.arrive))
    else:
        for rid, (vs, P) in plan_to_chains(inst, plan).items():
            L = inst.length_matrix[np.ix_(vs, vs)]
            L = np.where(np.eye(len(vs), dtype=bool), 1.0, L)
            out[rid] = float(np.max(np.where(P > 0, L, 0.0)))
    return out


@dataclass
class RobotWatch:
    """Declares a robot lost when it has published no visit for longer than its timeout.

    The timeout of robot r is ``timeout`` if given, else ``2 g_r + D_max + 5`` with g_r its
    plan's longest gap between consecutive visits and D_max the graph's diameter (a robot
    changing plans may travel that far before its next visit).  A visit counts until its
    departure (a robot holding at a vertex is accounted for).  The clock of a robot starts when
    the monitor first hears from it (a visit or a heartbeat): processes and DDS discovery come
    up at different speeds, and a robot that has not seen /clock yet has published nothing.  A
    robot never heard from is lost after three timeouts.  A lost robot that publishes a visit
    or a heartbeat again is back.
    """

    timeout: float = 0.0
    diameter: float = 0.0
    limits: dict[int, float] = field(default_factory=dict)
    last_seen: dict[int, float] = field(default_factory=dict)  # robot -> sim time accounted for
    heard: dict[int, float] = field(default_factory=dict)  # robot -> monitor time first heard
    since: float = 0.0  # monitor time the current plan was taken
    lost: dict[int, float] = field(default_factory=dict)  # robot -> time declared lost
    alive: set[int] = field(default_factory=set)

    def set_plan(self, gaps: dict[int, float], now: float) -> None:
        self.limits = {r: (self.timeout or 2 * g + self.diameter + 5.0) for r, g in gaps.items()}
        self.since = now
        for r in gaps:  # a plan change is a fresh start for every robot in it
            if r in self.last_seen:
                self.last_seen[r] = max(self.last_seen[r], now)

    def seen(self, robot: int, t: float, visit: bool = True, until: float | None = None,
             now: float | None = None) -> bool:
        """Record a visit (or, with ``visit=False``, a heartbeat); ``now`` is the monitor's time.
        True if the robot was lost and is now back."""
        self.alive.add(robot)
        self.heard.setdefault(robot, t if now is None else now)
        if visit:  # a robot holding at a vertex is accounted for until it departs
            last = t if until is None else max(t, until)
            self.last_seen[robot] = max(self.last_seen.get(robot, last), last)
        if robot in self.lost and (now if now is not None else t) > self.lost[robot]:
            del self.lost[robot]
            return True
        return False

    def check(self, now: float) -> list[int]:
        """Robots newly declared lost at ``now``."""
        out = []
        for r, lim in sorted(self.limits.items()):
            if r in self.lost:
                continue
            if r in self.heard:
                ref = max(self.last_seen.get(r, -np.inf), self.heard[r], self.since)
                late = now - ref > lim
            else:
                late = now - self.since > 3 * lim
            if late:
                self.lost[r] = now
                self.alive.discard(r)
                out.append(r)
        return out
