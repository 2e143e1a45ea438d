"""The field's idleness metrics, as patrolling_sim's monitor defines them (``monitoring_control/src/monitor.cpp``,
``update_stats`` / ``write_results``), and a robot-interference count that the peer never makes.

Definitions (visits in time order; a visit is ``(vertex, time, robot)``):

* the idleness of a visit is the time since the previous visit of that vertex by *any* robot; the
  first visit of each vertex is not counted (the peer's ``number_of_visits`` starts at -1);
* per vertex: ``mean`` and ``stddev`` (population, 1/N) of its idleness values and ``visits``, the
  number of counted visits (the peer's ``number_of_visits``: all visits but the first);
* over the graph: ``avg`` (mean of the vertex means), ``median`` and ``stddev`` (population) of the
  vertex means, ``worst_avg`` (the largest vertex mean); as in the peer every vertex enters these,
  a vertex without a counted visit with mean 0 (``vertices_without_interval`` says how many);
* over all counted intervals: ``min``, ``global_avg``, ``global_stddev`` (population), ``max``
  (None when there is no interval);
* ``cycles``: complete patrol cycles, the smallest ``visits`` over the vertices.

Where we differ from the peer's code, deliberately: ``min`` is the true minimum (the peer's test
``current < min || min < 0.1`` replaces any minimum below 0.1 s by the next value); ``median`` is the
usual one (mean of the two middle values for an even count); an unvisited vertex makes ``cycles`` 0
(the peer's cast of -1 to ``uint`` skips it).

Interferences (persmon's definition; the peer's ``PatrolAgent::check_interference`` returns false on
its first line, so its monitor always reports 0): two robots interfere when they come within
``distance`` of each other; each encounter counts once, from the sample at which the pair comes
within ``distance`` until they are farther apart again.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from itertools import combinations
from typing import Any

import numpy as np


def _visit_list(visits: Iterable[Sequence[Any]], n: int, start: float, end: float | None) -> list[tuple[float, int]]:
    out: list[tuple[float, int]] = []
    for k, rec in enumerate(visits):
        try:
            v, t = rec[0], rec[1]
        except (TypeError, IndexError):
            raise ValueError(f"visits[{k}]: expected (vertex, time, robot), got {rec!r}") from None
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= int(v) < n:
            raise ValueError(f"visits[{k}].vertex: expected a position 0..{n - 1}, got {v!r}")
        if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)) or not math.isfinite(t):
            raise ValueError(f"visits[{k}].time: expected a finite number, got {t!r}")
        t = float(t)
        if t < start or (end is not None and t > end):
            continue
        out.append((t, int(v)))
    out.sort(key=lambda p: p[0])
    return out


def idleness_stats(visits: Iterable[Sequence[Any]], n: int, *, start: float = 0.0,
                   end: float | None = None) -> dict[str, Any]:
    """The peer's idleness block from visits ``(vertex_pos, time, robot)`` within ``[start, end]``.

    O(V log V) for V visits.  Returns plain JSON-able data (see the module docstring).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n: expected a vertex count >= 1, got {n!r}")
    vis = _visit_list(visits, int(n), float(start), end)
    last: list[float | None] = [None] * n
    per: list[list[float]] = [[] for _ in range(n)]
    for t, v in vis:
        if last[v] is not None:
            per[v].append(t - last[v])
        last[v] = t
    return _summary(per, [len(p) for p in per])


def _summary(per: list[list[float]], visits: list[int]) -> dict[str, Any]:
    n = len(per)
    vertices = []
    means = np.zeros(n)
    for v in range(n):
        a = np.asarray(per[v])
        m = float(a.mean()) if a.size else 0.0
        means[v] = m
        vertices.append({"mean": m, "stddev": float(a.std()) if a.size else 0.0, "visits": int(visits[v])})
    allint = np.concatenate([np.asarray(p, dtype=float) for p in per])
    have = allint.size > 0
    return {
        "vertices": vertices,
        "avg": float(means.mean()),
        "median": float(np.median(means)),
        "stddev": float(means.std()),
        "worst_avg": float(means.max()),
        "min": float(allint.min()) if have else None,
        "global_avg": float(allint.mean()) if have else None,
        "global_stddev": float(allint.std()) if have else None,
        "max": float(allint.max()) if have else None,
        "cycles": int(min(visits)),
        "intervals": int(allint.size),
        "vertices_without_interval": int(sum(1 for p in per if not p)),
    }


def periodic_idleness_stats(visits: Iterable[Sequence[Any]], n: int, period: float) -> dict[str, Any]:
    """The same block, exact, for a schedule that repeats with ``period`` (a walk plan's hyperperiod).

    ``visits`` are those of one period, times in ``[0, period)``.  In the long run every visit has
    a predecessor, its cyclic one (the last visit of the vertex one period earlier wraps around),
    so the intervals are the cyclic gaps, each once; the discarded first visit weighs nothing in
    the limit.  ``visits`` per vertex and ``cycles`` are per period.  A vertex never visited has no
    interval (mean 0, counted in ``vertices_without_interval``; its idleness grows without bound).
    """
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise ValueError(f"period: expected a finite number > 0, got {period!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n: expected a vertex count >= 1, got {n!r}")
    vis = _visit_list(visits, int(n), 0.0, None)
    for t, _ in vis:
        if t >= period:
            raise ValueError(f"visits: time {t} is not in [0, period = {period})")
    times: list[list[float]] = [[] for _ in range(n)]
    for t, v in vis:
        times[v].append(t)
    per = [[b - a for a, b in zip(ts, ts[1:])] + ([ts[0] + period - ts[-1]] if ts else []) for ts in times]
    return _summary(per, [len(ts) for ts in times])


# ---------------------------------------------------------------------- interferences
Snapshot = tuple[float, Mapping[int, Sequence[float]]]


def interference_events(tracks: Iterable[Snapshot], distance: float) -> list[tuple[float, int, int]]:
    """Encounters ``(time, robot_a, robot_b)`` (a < b) from position snapshots ``(time, {robot: (x, y)})``.

    Snapshots in time order; a pair is in contact at a snapshot when both are present and within
    ``distance``; an encounter starts at the first snapshot of each run of contacts.  O(S R^2).
    """
    if isinstance(distance, bool) or not isinstance(distance, (int, float)) or not math.isfinite(distance) \
            or distance < 0:
        raise ValueError(f"interference distance: expected a finite number >= 0, got {distance!r}")
    events: list[tuple[float, int, int]] = []
    touching: set[tuple[int, int]] = set()
    prev_t = -math.inf
    for k, (t, pos) in enumerate(tracks):
        if t < prev_t:
            raise ValueError(f"tracks[{k}].time: snapshots must be in time order ({t} after {prev_t})")
        prev_t = t
        now: set[tuple[int, int]] = set()
        for a, b in combinations(sorted(pos), 2):
            pa, pb = pos[a], pos[b]
            if math.dist((pa[0], pa[1]), (pb[0], pb[1])) <= distance:
                now.add((a, b))
                if (a, b) not in touching:
                    events.append((float(t), int(a), int(b)))
        touching = now
    return events


def interferences(tracks: Iterable[Snapshot], distance: float) -> int:
    """Number of encounters (see :func:`interference_events`)."""
    return len(interference_events(tracks, distance))


def interference_counts(tracks: Iterable[Snapshot], distance: float) -> dict[int, int]:
    """Encounters per robot (each encounter counts for both robots)."""
    out: dict[int, int] = {}
    for _, a, b in interference_events(tracks, distance):
        out[a] = out.get(a, 0) + 1
        out[b] = out.get(b, 0) + 1
    return out


def leg_interference_events(legs: Iterable[tuple[int, float, Sequence[float], float, Sequence[float]]],
                            dt: float, distance: float, *, start: float | None = None, end: float | None = None,
                            chunk: int = 4096) -> list[tuple[float, int, int]]:
    """``interference_events(sample_legs(legs, dt, start=start, end=end), distance)``, vectorised.

    The same snapshots (times ``start + k dt``; a robot on the first of its legs, in time order, that
    ends at or after the snapshot, present if that leg has begun) and the same encounters, computed
    with numpy over blocks of ``chunk`` snapshots and every pair of robots at once: O(S R^2) work in
    C instead of Python (the monitor recomputes this at every write; 50 robots made it 73 % of its
    time).  Legs of one robot must not overlap (``legs_from_visits`` makes them so)."""
    if isinstance(distance, bool) or not isinstance(distance, (int, float)) or not math.isfinite(distance) \
            or distance < 0:
        raise ValueError(f"interference distance: expected a finite number >= 0, got {distance!r}")
    if not dt > 0 or not math.isfinite(dt):
        raise ValueError(f"dt: expected a finite number > 0, got {dt!r}")
    by_robot: dict[int, list[tuple[float, float, float, float, float, float]]] = {}
    for k, (r, t0, a, t1, b) in enumerate(legs):
        if not (math.isfinite(t0) and math.isfinite(t1)) or t1 < t0:
            raise ValueError(f"legs[{k}]: expected finite t0 <= t1, got {t0!r}, {t1!r}")
        by_robot.setdefault(int(r), []).append((float(t0), float(a[0]), float(a[1]), float(t1), float(b[0]),
                                                float(b[1])))
    if len(by_robot) < 2:
        return []
    ids = sorted(by_robot)
    arrs = []
    for r in ids:
        g = np.array(sorted(by_robot[r], key=lambda x: x[0]))
        arrs.append(g)
    lo = min(g[0, 0] for g in arrs) if start is None else start
    hi = max(g[-1, 3] for g in arrs) if end is None else end
    n_snap = int(math.floor((hi - lo) / dt + 1e-9)) + 1
    ia, ib = np.triu_indices(len(ids), 1)
    events: list[tuple[float, int, int]] = []
    prev = np.zeros(len(ia), dtype=bool)
    for c0 in range(0, max(n_snap, 0), chunk):
        times = lo + dt * np.arange(c0, min(c0 + chunk, n_snap))
        X = np.full((len(times), len(ids)), np.nan)
        Y = np.full_like(X, np.nan)
        for j, g in enumerate(arrs):
            i = np.searchsorted(g[:, 3], times, side="left")  # the first leg ending at or after t
            ok = i < len(g)
            i = np.minimum(i, len(g) - 1)
            t0, t1 = g[i, 0], g[i, 3]
            ok &= t0 <= times
            span = t1 - t0
            f = np.where(span > 0, (times - t0) / np.where(span > 0, span, 1.0), 0.0)
            X[:, j] = np.where(ok, g[i, 1] + f * (g[i, 4] - g[i, 1]), np.nan)
            Y[:, j] = np.where(ok, g[i, 2] + f * (g[i, 5] - g[i, 2]), np.nan)
        d = np.hypot(X[:, ia] - X[:, ib], Y[:, ia] - Y[:, ib])
        with np.errstate(invalid="ignore"):
            touch = d <= distance  # NaN (a robot absent): no contact
        start_ = touch & ~np.vstack([prev[None, :], touch[:-1]])
        prev = touch[-1]
        ks, ps = np.nonzero(start_)
        events += [(float(times[k]), ids[ia[p]], ids[ib[p]]) for k, p in zip(ks.tolist(), ps.tolist())]
    return events


def sample_legs(legs: Iterable[tuple[int, float, Sequence[float], float, Sequence[float]]],
                dt: float, *, start: float | None = None, end: float | None = None) -> list[Snapshot]:
    """Snapshots every ``dt`` from straight-line legs ``(robot, t0, xy0, t1, xy1)``.

    A robot is at ``xy0`` at ``t0`` and moves at constant speed to ``xy1`` at ``t1`` (``t1 == t0``: a
    point); it is absent from a snapshot outside all its legs.  For interference counts of walk plans
    and simulations; pick ``dt`` no larger than ``distance`` / (2 x speed) to miss no crossing.
    """
    if not dt > 0 or not math.isfinite(dt):
        raise ValueError(f"dt: expected a finite number > 0, got {dt!r}")
    by_robot: dict[int, list[tuple[float, tuple[float, float], float, tuple[float, float]]]] = {}
    for k, (r, t0, a, t1, b) in enumerate(legs):
        if not (math.isfinite(t0) and math.isfinite(t1)) or t1 < t0:
            raise ValueError(f"legs[{k}]: expected finite t0 <= t1, got {t0!r}, {t1!r}")
        by_robot.setdefault(int(r), []).append((float(t0), (float(a[0]), float(a[1])), float(t1),
                                                (float(b[0]), float(b[1]))))
    if not by_robot:
        return []
    for lst in by_robot.values():
        lst.sort(key=lambda g: g[0])
    lo = min(g[0] for lst in by_robot.values() for g in lst) if start is None else start
    hi = max(g[2] for lst in by_robot.values() for g in lst) if end is None else end
    times = lo + dt * np.arange(int(math.floor((hi - lo) / dt + 1e-9)) + 1)
    idx = {r: 0 for r in by_robot}
    out: list[Snapshot] = []
    for t in times:
        snap: dict[int, tuple[float, float]] = {}
        for r, lst in by_robot.items():
            i = idx[r]
            while i < len(lst) and lst[i][2] < t:
                i += 1
            idx[r] = i
            if i < len(lst) and lst[i][0] <= t:
                t0, a, t1, b = lst[i]
                f = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
                snap[r] = (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
        out.append((float(t), snap))
    return out
