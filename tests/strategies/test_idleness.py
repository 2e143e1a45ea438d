"""The peer's idleness metrics (monitor.cpp) against an independent plain-loop computation from a visits.csv."""

from __future__ import annotations

import csv
import math
import random
import statistics

import numpy as np
import pytest

from persmon_planner.idleness import (
    idleness_stats,
    interference_counts,
    interference_events,
    interferences,
    sample_legs,
)


def _reference(path, n):
    """Plain loops over the csv rows: running sums per vertex as the peer's update_stats keeps them."""
    rows = sorted(((float(r["time"]), int(r["vertex"])) for r in csv.DictReader(open(path))), key=lambda p: p[0])
    count = [-1] * n
    last = [0.0] * n
    s0 = [0.0] * n
    s1 = [0.0] * n
    s2 = [0.0] * n
    every = []
    for t, v in rows:
        count[v] += 1
        if count[v] > 0:
            d = t - last[v]
            s0[v] += 1
            s1[v] += d
            s2[v] += d * d
            every.append(d)
        last[v] = t
    means = [s1[v] / s0[v] if s0[v] else 0.0 for v in range(n)]
    sds = [math.sqrt(max(0.0, s0[v] * s2[v] - s1[v] ** 2)) / s0[v] if s0[v] else 0.0 for v in range(n)]
    return {
        "means": means, "sds": sds, "visits": [max(c, 0) for c in count],
        "avg": sum(means) / n, "median": statistics.median(means), "stddev": statistics.pstdev(means),
        "worst_avg": max(means), "min": min(every), "max": max(every), "global_avg": statistics.fmean(every),
        "global_stddev": statistics.pstdev(every), "cycles": min(max(c, 0) for c in count),
    }


def _write(path, visits):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["robot", "vertex", "time"])
        for v, t, r in visits:
            w.writerow([r, v, t])


def test_hand_worked_first_visit_discarded(tmp_path):
    # vertex 0 at 1, 4, 10 (idleness 3, 6); vertex 1 at 2, 3 (1); vertex 2 only at 5 (no interval)
    visits = [(0, 1.0, 0), (1, 2.0, 1), (1, 3.0, 0), (0, 4.0, 1), (2, 5.0, 0), (0, 10.0, 0)]
    s = idleness_stats(visits, 3)
    assert s["vertices"][0] == {"mean": 4.5, "stddev": 1.5, "visits": 2}
    assert s["vertices"][1] == {"mean": 1.0, "stddev": 0.0, "visits": 1}
    assert s["vertices"][2] == {"mean": 0.0, "stddev": 0.0, "visits": 0}
    assert s["avg"] == pytest.approx(5.5 / 3)
    assert s["median"] == 1.0 and s["worst_avg"] == 4.5
    assert (s["min"], s["max"]) == (1.0, 6.0)
    assert s["global_avg"] == pytest.approx(10 / 3)
    assert s["cycles"] == 0 and s["vertices_without_interval"] == 1 and s["intervals"] == 3
    # the first visit of a vertex is not counted: the time from start (0) to it is no interval
    assert s["min"] != 1.0 or s["vertices"][1]["mean"] == 1.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_against_plain_loops_from_csv(tmp_path, seed):
    rnd = random.Random(seed)
    n = 7
    visits = [(rnd.randrange(n), round(rnd.uniform(0, 500), 3), rnd.randrange(3)) for _ in range(300)]
    path = tmp_path / "visits.csv"
    _write(path, visits)
    ref = _reference(path, n)
    s = idleness_stats(visits, n)
    for v in range(n):
        assert s["vertices"][v]["mean"] == pytest.approx(ref["means"][v])
        assert s["vertices"][v]["stddev"] == pytest.approx(ref["sds"][v], abs=1e-6)
        assert s["vertices"][v]["visits"] == ref["visits"][v]
    for key in ("avg", "median", "stddev", "worst_avg", "min", "max", "global_avg", "global_stddev", "cycles"):
        assert s[key] == pytest.approx(ref[key]), key


def test_window_and_bad_input():
    visits = [(0, 1.0, 0), (0, 3.0, 0), (0, 8.0, 0), (1, 2.0, 0)]
    s = idleness_stats(visits, 2, start=2.5, end=8.0)  # keeps 3.0 (first, dropped) and 8.0
    assert s["vertices"][0] == {"mean": 5.0, "stddev": 0.0, "visits": 1}
    assert s["min"] == 5.0 and s["cycles"] == 0
    empty = idleness_stats([], 2)
    assert empty["max"] is None and empty["avg"] == 0.0 and empty["cycles"] == 0
    with pytest.raises(ValueError, match=r"visits\[0\]\.vertex"):
        idleness_stats([(5, 1.0, 0)], 2)
    with pytest.raises(ValueError, match=r"visits\[1\]\.time"):
        idleness_stats([(0, 1.0, 0), (1, float("nan"), 0)], 2)


def test_interferences_once_per_encounter():
    # robots 0 and 1 approach, stay close for three samples, separate, meet again; robot 2 far away
    xs = [10, 3, 0.5, 0.4, 0.3, 5, 0.9, 8]
    tracks = [(float(k), {0: (0.0, 0.0), 1: (x, 0.0), 2: (100.0, 0.0)}) for k, x in enumerate(xs)]
    assert interference_events(tracks, 1.0) == [(2.0, 0, 1), (6.0, 0, 1)]
    assert interferences(tracks, 1.0) == 2
    assert interference_counts(tracks, 1.0) == {0: 2, 1: 2}
    assert interferences(tracks, 0.0) == 0
    # a robot absent from a snapshot breaks the contact
    gap = [(0.0, {0: (0, 0), 1: (0, 0)}), (1.0, {0: (0, 0)}), (2.0, {0: (0, 0), 1: (0, 0)})]
    assert interferences(gap, 1.0) == 2
    with pytest.raises(ValueError, match="distance"):
        interferences(tracks, -1.0)


def test_sample_legs_crossing_robots():
    # two robots cross on a 10 m segment in opposite directions, meeting at t = 5
    legs = [(0, 0.0, (0, 0), 10.0, (10, 0)), (1, 0.0, (10, 0), 10.0, (0, 0))]
    snaps = sample_legs(legs, 0.25)
    assert snaps[0][1] == {0: (0.0, 0.0), 1: (10.0, 0.0)}
    assert snaps[20][1][0] == pytest.approx((5.0, 0.0))
    ev = interference_events(snaps, 1.0)
    assert len(ev) == 1 and 4.5 <= ev[0][0] <= 5.0


def test_periodic_exact_against_cyclic_gaps_and_long_runs():
    from persmon_planner.idleness import periodic_idleness_stats

    period = 10.0
    one = [(0, 1.0, 0), (1, 2.0, 0), (0, 4.0, 1), (1, 9.0, 1), (0, 8.0, 0)]  # vertex 2 never visited
    s = periodic_idleness_stats(one, 3, period)
    # vertex 0 at 1, 4, 8: gaps 3, 4 and the wrap 1 + 10 - 8 = 3; vertex 1 at 2, 9: gaps 7 and 3
    assert s["vertices"][0] == {"mean": pytest.approx(10 / 3), "stddev": pytest.approx(math.sqrt(2 / 9)), "visits": 3}
    assert s["vertices"][1]["mean"] == 5.0 and s["vertices"][1]["stddev"] == 2.0
    assert s["vertices"][2] == {"mean": 0.0, "stddev": 0.0, "visits": 0} and s["cycles"] == 0
    assert (s["min"], s["max"], s["intervals"]) == (3.0, 7.0, 5)
    # the long-run limit: the peer's statistics over K repetitions tend to the periodic ones
    K = 400
    long = [(v, t + k * period, r) for k in range(K) for v, t, r in one]
    lim = idleness_stats(long, 3)
    assert lim["vertices"][0]["mean"] == pytest.approx(s["vertices"][0]["mean"], rel=1e-2)
    assert lim["global_avg"] == pytest.approx(s["global_avg"], rel=1e-2)
    assert (lim["min"], lim["max"]) == (s["min"], s["max"])
    with pytest.raises(ValueError, match="period"):
        periodic_idleness_stats([(0, 10.0, 0)], 1, period)


def test_vectorised_leg_interferences_equal_the_snapshot_loop():
    """``leg_interference_events`` (numpy, what the monitor runs) against ``sample_legs`` +
    ``interference_events`` (plain Python loops), on random walks of robots that appear and disappear."""
    from persmon_planner.idleness import leg_interference_events

    rng = np.random.default_rng(7)
    for trial in range(20):
        legs = []
        for r in rng.choice(40, size=int(rng.integers(2, 7)), replace=False):
            t, p = float(rng.uniform(0, 5)), rng.uniform(0, 10, 2)
            for _ in range(int(rng.integers(1, 12))):
                t1, q = t + float(rng.choice([0.0, rng.uniform(0.1, 4)])), rng.uniform(0, 10, 2)
                legs.append((int(r), t, tuple(p), t1, tuple(q if t1 > t else p)))
                t, p = t1 + float(rng.choice([0.0, 0.0, rng.uniform(0, 2)])), (q if t1 > t else p)
        dt, dist = float(rng.uniform(0.05, 0.5)), float(rng.uniform(0.5, 3))
        want = interference_events(sample_legs(legs, dt), dist)
        got = leg_interference_events(legs, dt, dist, chunk=int(rng.integers(1, 50)))
        assert got == want, trial
        lo, hi = 1.0, 9.0
        assert leg_interference_events(legs, dt, dist, start=lo, end=hi) == \
            interference_events(sample_legs(legs, dt, start=lo, end=hi), dist)
    assert leg_interference_events([(0, 0.0, (0, 0), 1.0, (1, 0))], 0.1, 1.0) == []  # one robot: none
    with pytest.raises(ValueError, match="distance"):
        leg_interference_events(legs, 0.1, -1.0)
