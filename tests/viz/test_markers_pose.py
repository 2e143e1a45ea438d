"""Pure viz logic: latency colours, marker geometry, robot positions from the schedule (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner import markers as mk
from persmon_planner.instance.generate import random_knn_instance
from persmon_planner.latency.walks import TimedWalk, expand
from persmon_robot.motion import MarkovMotion, WalkMotion
from persmon_robot.pose import interpolate, next_visit


def test_colour_scale_green_to_red_and_grey_when_unconstrained():
    assert mk.latency_colour(0.0, 10.0) == pytest.approx((0.0, 0.8, 0.0, 1.0))
    assert mk.latency_colour(10.0, 10.0) == pytest.approx((0.85, 0.0, 0.0, 1.0))
    assert mk.latency_colour(25.0, 10.0) == mk.latency_colour(10.0, 10.0)  # violations stay red
    assert mk.latency_colour(3.0, np.inf) == mk.GREY and mk.latency_fraction(3.0, np.inf) is None
    # redness share r / (r + g) rises strictly with latency / r(v)
    f = np.linspace(0, 1, 101)
    red = [c[0] / (c[0] + c[1]) for c in (mk.latency_colour(x * 40.0, 40.0) for x in f)]
    assert np.all(np.diff(red) > 0)


def test_current_latency_against_a_loop():
    rng = np.random.default_rng(3)
    n = 6
    v = rng.integers(0, n - 1, 40)  # vertex n-1 is never visited
    a = np.sort(rng.uniform(0, 100, 40))
    d = a + rng.uniform(0, 5, 40)
    now = 90.0
    got = mk.current_latency(n, v, d, now, start=2.0)
    for k in range(n):
        deps = [d[i] for i in range(40) if v[i] == k]
        want = max(0.0, now - max(deps)) if deps else now - 2.0
        assert got[k] == pytest.approx(want)


def test_marker_geometry():
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    specs = mk.vertex_markers(xy, np.array([0.0, 5.0, 1.0]), np.array([10.0, 10.0, np.inf]))
    assert [s.id for s in specs] == [0, 1, 2] and all(s.kind == "sphere" for s in specs)
    assert specs[2].colour == mk.GREY and specs[1].position == (10.0, 0.0, 0.0)
    st = mk.static_markers(xy, ["a", "b", "c"], [(0, 1), (1, 2)], {0: mk.walk_support([0, 1, 2])})
    labels = [s for s in st if s.ns == "labels"]
    assert [s.text for s in labels] == ["a", "b", "c"] and all(s.kind == "text" for s in labels)
    edges = next(s for s in st if s.ns == "edges")
    assert edges.kind == "line_list" and len(edges.points) == 4
    robot = next(s for s in st if s.ns == "robots")
    assert len(robot.points) == 6  # 0-1, 1-2, 2-0 closing the walk
    assert mk.chain_support([4, 7], np.array([[0.5, 0.5], [1.0, 0.0]])) == [(4, 7), (7, 4)]
    assert mk.changed(None, [(0, 0, 0, 1)]) == [0]
    assert mk.changed([(0, 0, 0, 1), (0, 0, 0, 1)], [(0, 0.005, 0, 1), (0, 0.5, 0, 1)]) == [1]


def _on_segment(p, a, b, tol=1e-9):
    ab, ap = b - a, p - a
    L2 = float(ab @ ab)
    s = 0.0 if L2 == 0 else float(np.clip(ap @ ab / L2, 0, 1))
    return np.linalg.norm(a + s * ab - p) < tol, s


def test_walk_positions_lie_on_the_edges_at_unit_speed():
    """Between two consecutive visits the robot is on the segment joining them, at the fraction of
    the edge's length (instance metric) travelled since it left."""
    inst = random_knn_instance(9, seed=4, size=30)
    walk = TimedWalk([0, 4, 7, 2], holds=[2.0, 0.0, 3.0, 0.0], phase=5.0)
    motion = WalkMotion(inst, walk)
    sched = expand(inst, walk)
    all_v = motion.visits(-sched.period, 3 * sched.period + 1)
    xy, D = inst.xy, inst.distance
    rng = np.random.default_rng(0)
    for t in rng.uniform(0, 2 * sched.period, 200):
        k = int(np.searchsorted(all_v.arrive, t, side="right") - 1)
        u, dep = int(all_v.vertex[k]), float(all_v.depart[k])
        nxt = next_visit(motion, t, 10 * float(D.max()) + 1)
        x, y, _ = interpolate(xy, (u, dep), nxt, t)
        v = nxt[0]
        assert nxt[1] == pytest.approx(dep + D[u, v])  # one edge, at unit speed
        on, s = _on_segment(np.array([x, y]), xy[u], xy[v])
        assert on
        want = 0.0 if t <= dep else (t - dep) / D[u, v]
        if np.linalg.norm(xy[v] - xy[u]) > 0:
            assert s == pytest.approx(want, abs=1e-9)


def test_markov_positions_follow_the_chain_edges():
    inst = random_knn_instance(6, seed=2, size=20)
    vs = [0, 1, 2, 3]
    L = inst.length_matrix[np.ix_(vs, vs)]
    P = np.where(np.isfinite(L) & ~np.eye(4, dtype=bool), 1.0, 0.0) + np.eye(4)
    P /= P.sum(1, keepdims=True)
    m = MarkovMotion(inst, vs, P, seed=1)
    b = m.visits(0, 200)
    for t in np.linspace(1, 150, 60):
        k = int(np.searchsorted(b.arrive, t, side="right") - 1)
        nxt = next_visit(m, t, 50)
        x, y, _ = interpolate(inst.xy, (int(b.vertex[k]), float(b.depart[k])), nxt, t)
        assert _on_segment(np.array([x, y]), inst.xy[b.vertex[k]], inst.xy[nxt[0]])[0]
