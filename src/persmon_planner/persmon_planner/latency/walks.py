"""Timed periodic walks and their exact latency (thesis Definitions 2.2.10 and 3.2.1).

A :class:`TimedWalk` is a closed walk ``(v_1, t_1), ..., (v_k, t_k)`` repeated forever (the
return ``v_k -> v_1`` is implicit) with a ``phase``: at time ``t`` the robot is where the base
walk is at time ``(t + phase) mod T``, ``T`` being the period.  Consecutive vertices that are not
adjacent are joined by a shortest path of the instance, and every vertex passed on the way
counts as a visit (arrive = depart).  A walk written explicitly closed, ``(a, b, a, c, a)``, is
read as the cycle ``(a, b, a, c)``; the hold of the repeated last vertex is added to the first's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..instance.model import Instance


@dataclass
class TimedWalk:
    """A periodic timed walk on vertex positions ``vertices`` with ``holds`` and ``phase``."""

    vertices: list[int]
    holds: list[float] = field(default_factory=list)
    phase: float = 0.0

    def __post_init__(self) -> None:
        self.vertices = [int(v) for v in self.vertices]
        if not self.vertices:
            raise ValueError("walk: must contain at least one vertex")
        if not self.holds:
            self.holds = [0.0] * len(self.vertices)
        self.holds = [float(h) for h in self.holds]
        if len(self.holds) != len(self.vertices):
            raise ValueError(f"holds: expected {len(self.vertices)} values, got {len(self.holds)}")
        if any(h < 0 for h in self.holds):
            raise ValueError("holds: must be >= 0")
        if len(self.vertices) > 1 and self.vertices[-1] == self.vertices[0]:
            self.holds[0] += self.holds[-1]
            self.vertices, self.holds = self.vertices[:-1], self.holds[:-1]


def minimal_walk(walk: TimedWalk) -> TimedWalk:
    """The same periodic motion written with its shortest period: a walk that is k repetitions
    of a shorter one (vertices and holds alike) becomes that one (same latency, smaller lcm)."""
    k = len(walk.vertices)
    for p in range(1, k):
        if k % p == 0 and walk.vertices == walk.vertices[:p] * (k // p) and walk.holds == walk.holds[:p] * (k // p):
            return TimedWalk(walk.vertices[:p], walk.holds[:p], walk.phase)
    return walk


@dataclass
class Schedule:
    """One period of a walk expanded into visits: ``vertex[k]`` occupied on ``[arrive[k], depart[k]]``.

    Times are in base-walk time ``[0, period)``; ``path`` lists the expanded vertex sequence.
    """

    vertex: np.ndarray
    arrive: np.ndarray
    depart: np.ndarray
    period: float
    phase: float


def expand(inst: Instance, walk: TimedWalk) -> Schedule:
    """Expand a walk into the visits of one period (shortest paths between walk vertices)."""
    D = inst.distance
    vs, arr, dep = [], [], []
    t = 0.0
    k = len(walk.vertices)
    for a in range(k):
        u, h = walk.vertices[a], walk.holds[a]
        vs.append(u)
        arr.append(t)
        t += h
        dep.append(t)
        w = walk.vertices[(a + 1) % k]
        if k == 1:
            break
        path = inst.path(u, w)
        for p, q in zip(path[:-2], path[1:-1]):
            t += D[p, q]
            vs.append(q)
            arr.append(t)
            dep.append(t)
        t += D[path[-2], path[-1]] if len(path) > 1 else 0.0
    return Schedule(np.array(vs, dtype=int), np.array(arr), np.array(dep), float(t), float(walk.phase))


def walk_length(inst: Instance, walk: TimedWalk) -> float:
    """l(W): travel plus hold time of one period (thesis 2.2)."""
    return expand(inst, walk).period


def _common_period(periods: list[float], max_den: int = 10**6, tol: float = 1e-9) -> float | None:
    """Least common multiple of the positive periods if they are commensurate (rational), else
    None; zero periods (stationary robots) are ignored, and with none positive the result is 0."""
    from fractions import Fraction
    from math import gcd, lcm

    periods = [p for p in periods if p > 0]
    if not periods:
        return 0.0
    fr = []
    for p in periods:
        f = Fraction(p).limit_denominator(max_den)
        if abs(float(f) - p) > tol * max(1.0, abs(p)):
            return None
        fr.append(f)
    den = lcm(*[f.denominator for f in fr])
    nums = [int(f * den) for f in fr]
    H = nums[0]
    for m in nums[1:]:
        H = H * m // gcd(H, m)
    return H / den


def visits_in(sched: Schedule, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All visits of a scheduled robot whose arrival lies in ``[t0, t1)``, in robot time.

    Robot time ``t`` corresponds to base-walk time ``t + phase``; returns (vertex, arrive, depart)
    sorted by arrival.  A robot with period 0 sits at its vertex forever: it is reported as one
    visit spanning ``[t0, t1]``, so consecutive windows join without a gap.
    """
    if sched.period <= 0:  # stationary: occupied throughout [t0, t1)
        return sched.vertex[:1], np.array([t0]), np.array([t1])
    T = sched.period
    b0 = t0 + sched.phase
    b1 = t1 + sched.phase
    c0, c1 = int(np.floor(b0 / T)), int(np.ceil(b1 / T))
    cycles = np.arange(c0, c1 + 1)
    arr = (sched.arrive[None, :] + cycles[:, None] * T).ravel() - sched.phase
    dep = (sched.depart[None, :] + cycles[:, None] * T).ravel() - sched.phase
    ver = np.tile(sched.vertex, len(cycles))
    keep = (arr >= t0) & (arr < t1)
    order = np.argsort(arr[keep], kind="stable")
    return ver[keep][order], arr[keep][order], dep[keep][order]


def merged_visits(ver: np.ndarray, arr: np.ndarray, dep: np.ndarray) -> tuple[np.ndarray, ...]:
    """Visits sorted by (vertex, arrival) with ``cm``, the running maximum of departures within
    each vertex, and ``starts``, True at each vertex's first visit: ``a[k+1] - cm[k]`` is the gap
    before visit k+1 where ``starts[k+1]`` is False (overlapping visits merge)."""
    order = np.lexsort((arr, ver))
    v, a, d = ver[order], arr[order], dep[order]
    # offset each vertex group above the previous ones so one global maximum.accumulate never
    # leaks across groups
    starts = np.r_[True, v[1:] != v[:-1]]
    grp = np.cumsum(starts) - 1
    span = d.max() - d.min() + 1.0
    cm = np.maximum.accumulate(d + grp * span) - grp * span
    return v, a, cm, starts


def _max_gaps(n: int, ver: np.ndarray, arr: np.ndarray, dep: np.ndarray, t_from: float) -> np.ndarray:
    """Per vertex, the largest ``arrive_next - max(depart so far)`` over arrivals >= t_from."""
    out = np.full(n, -np.inf)
    if len(ver) == 0:
        return out
    v, a, cm, starts = merged_visits(ver, arr, dep)
    gap = np.full(len(v), -np.inf)
    same = ~starts[1:]
    gap[1:][same] = a[1:][same] - cm[:-1][same]
    gap[a < t_from] = -np.inf
    np.maximum.at(out, v, gap)
    return out


def latency(
    inst: Instance,
    walks: list[TimedWalk],
    *,
    horizon_periods: float = 200.0,
) -> np.ndarray:
    """Exact latency L(W, v) of Definition 3.2.1 for every vertex (``inf`` if never visited).

    "Exact" means: with a common period H = lcm(T_r) <= ``horizon_periods`` * max T_r (always
    the case for integer or small-denominator rational lengths, holds and phases), the visits of
    every robot over two common periods are merged per vertex and the largest gap between a
    departure and the next arrival (by any robot) whose arrival falls in the second period is
    the latency, up to float rounding of the event times, since the visit pattern repeats with
    period H.  Otherwise (irrational period ratios; in floats, a rational approximation whose lcm
    exceeds ``horizon_periods`` * max T_r) the same sweep runs over [H, 2 H) with
    H = ``horizon_periods`` * max T_r and returns the largest gap seen there: a lower bound on
    the supremum, not the supremum.  Tested against the reference simulation
    (tests/core/test_latency_exact.py): equal over that window, short of the largest gap over a
    ten times longer horizon by up to 2.2 % at 200 periods (0.01 % at 2000) on the cases there.
    See docs/exact-latency.md.
    """
    scheds = [expand(inst, w) for w in walks]
    return latency_of_schedules(inst.n, scheds, horizon_periods=horizon_periods)


def latency_of_schedules(n: int, scheds: list[Schedule], *, horizon_periods: float = 200.0) -> np.ndarray:
    out = np.full(n, np.inf)
    if not scheds:
        return out
    stationary = [s for s in scheds if s.period <= 0]
    moving = [s for s in scheds if s.period > 0]
    periods = [s.period for s in moving]
    if moving:
        H = _common_period(periods)
        Tmax = max(periods)
        if H is None or H > horizon_periods * Tmax:
            H = horizon_periods * Tmax
        parts = [visits_in(s, 0.0, 2 * H) for s in moving]
        ver = np.concatenate([p[0] for p in parts])
        arr = np.concatenate([p[1] for p in parts])
        dep = np.concatenate([p[2] for p in parts])
        g = _max_gaps(n, ver, arr, dep, H)
        visited = np.isin(np.arange(n), ver)
        out = np.where(visited, np.maximum(g, 0.0), np.inf)
    for s in stationary:
        out[s.vertex[0]] = 0.0
    return out


def periodic_feasible(inst: Instance, walk: TimedWalk, r: np.ndarray | None = None) -> bool:
    """PeriodicFeasibility(W, G) of thesis 3.4.2: is L(Delta(W), v) <= r(v) on every v in V(W)?"""
    rr = inst.r if r is None else r
    L = latency(inst, [walk])
    vis = np.isfinite(L)
    return bool(np.all(L[vis] <= rr[vis] + 1e-9))
