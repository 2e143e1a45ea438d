"""Monitor bookkeeping without ROS: latency from visits, loss detection, plan joins."""

from __future__ import annotations

import numpy as np
import pytest
from reference import timed_walks as ref

from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance
from persmon_planner.instance.io import instance_to_dict
from persmon_planner.latency.planners import plan_latency
from persmon_planner.latency.walks import expand
from persmon_planner.monitoring import LatencyTracker, RobotWatch, expected_gaps
from persmon_planner.plans import walks_to_plan
from persmon_robot.motion import JoinedMotion, WalkMotion


@pytest.fixture(scope="module")
def planned():
    inst = draw_latency_constraints(random_knn_instance(12, seed=3, size=40), seed=3)
    return inst, plan_latency(inst, "greedy").walks


def test_tracker_from_out_of_order_visits_equals_exact(planned):
    """The robots' motion and the monitor's bookkeeping together against the reference simulation."""
    inst, walks = planned
    doc = instance_to_dict(inst)
    robots = [ref.Robot([inst.ids[v] for v in w.vertices], w.holds, w.phase) for w in walks]
    periods = [ref.period(ref.Graph(doc, ref.library_tie(inst)), r) for r in robots]
    H = float(ref.common_period(periods))
    tr = LatencyTracker(inst.n)
    rng = np.random.default_rng(0)
    rows = []
    for k, w in enumerate(walks):
        b = WalkMotion(inst, w).visits(0.0, 2 * H + 1)
        rows += [(k, v, a, d) for v, a, d in zip(b.vertex, b.arrive, b.depart)]
    for i in rng.permutation(len(rows)):  # robots are separate processes: any arrival order
        k, v, a, d = rows[i]
        tr.add(v, a, d, k)
    st = tr.stats(2 * H + 1)
    truth = ref.latency(doc, robots, ref.library_tie(inst))  # integer lengths: ties
    assert np.allclose(st["max"], [ref.as_float(truth[vid]) for vid in inst.ids])


def test_expected_gaps_and_watch(planned):
    inst, walks = planned
    plan = walks_to_plan(inst, walks)
    gaps = expected_gaps(inst, plan)
    for rid, w in enumerate(walks):
        s = expand(inst, w)
        a = np.r_[s.arrive, s.arrive[0] + s.period]
        assert gaps[rid] == pytest.approx(np.diff(a).max())
    watch = RobotWatch(timeout=10.0)
    watch.set_plan({0: 1.0, 1: 1.0}, now=0.0)
    watch.seen(0, 0.0, now=0.0)
    watch.seen(1, 5.0, until=9.0, now=5.0)  # holding until 9
    assert watch.check(10.5) == [0]
    assert watch.check(18.0) == []  # robot 1 accounted for until 9 -> lost after 19
    assert watch.check(19.5) == [1]
    assert watch.seen(1, 25.0, visit=False, now=25.0) and 1 not in watch.lost  # back by heartbeat


def test_watch_waits_for_a_robot_that_has_not_started():
    watch = RobotWatch(timeout=10.0)
    watch.set_plan({0: 1.0}, now=0.0)
    assert watch.check(25.0) == []  # never heard: three timeouts
    assert watch.check(31.0) == [0]


def test_joined_motion_falls_in_step(planned):
    """After the transit and wait, the robot's visits are exactly the new walk's schedule."""
    inst, walks = planned
    w = walks[0]
    start = 100.0
    j = JoinedMotion(inst, w=inst.n - 1, a=103.0, walk=w, start=start)
    ref = WalkMotion(inst, w, start)
    T = expand(inst, w).period
    got = j.visits(j.t_join, j.t_join + 3 * T)
    exp = ref.visits(j.t_join, j.t_join + 3 * T)
    assert got.vertex.tolist() == exp.vertex.tolist() and np.allclose(got.arrive, exp.arrive)
    # before joining: a shortest path from the start vertex, then a wait
    pre = j.visits(0.0, j.t_join)
    assert pre.vertex[0] == inst.n - 1 and pre.arrive[0] == 103.0
    assert j.t_join >= 103.0 + inst.distance[inst.n - 1, pre.vertex[-1]] - 1e-9
    assert j.t_join - 103.0 <= inst.distance.max() + T  # never waits more than a period after arriving


def test_folded_history_gives_the_same_stats_as_the_full_record():
    """LatencyTracker.fold (bounded history) against the tracker that keeps every visit: random visits with
    overlaps, folds at random points behind the newest visit, every ``since``."""
    rng = np.random.default_rng(0)
    for trial in range(100):
        n, N = 3, 60
        v = rng.integers(0, n, N)
        a = np.sort(rng.uniform(0, 100, N))
        d = a + rng.uniform(0, 3, N)
        full, fo = LatencyTracker(n), LatencyTracker(n)
        archived = []
        for k in range(N):
            full.add(v[k], a[k], d[k])
            fo.add(v[k], a[k], d[k])
            if k % 7 == 6:
                archived += fo.fold(a[k] - rng.uniform(0, 10))
        for since in (-np.inf, 0, 20, 50, 90):
            s1, s2 = full.stats(110, since), fo.stats(110, since)
            for key in ("max", "current", "visits", "last"):
                np.testing.assert_allclose(s1[key], s2[key], err_msg=f"{trial} {since} {key}")
        assert len(fo) == N and len(archived) + len(fo.vertex) == N
        assert len(fo.vertex) < N  # something was forgotten
