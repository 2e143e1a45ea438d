"""The exact latency evaluator, a robot's visits (WalkMotion) and the monitor's LatencyTracker held
against the independent event simulation of tests/reference/timed_walks.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from persmon_planner.instance import instance_from_dict
from persmon_planner.latency.walks import TimedWalk, latency
from persmon_planner.monitoring import LatencyTracker
from persmon_robot.motion import WalkMotion
from reference import timed_walks as ref


def lib_walk(inst, r: ref.Robot) -> TimedWalk:
    return TimedWalk([inst.idx(v) for v in r.walk], list(map(float, r.holds or [])), float(r.phase))


def lib_latency(doc, robots):
    inst = instance_from_dict(doc)
    L = latency(inst, [lib_walk(inst, r) for r in robots])
    return {vid: float(L[k]) for k, vid in enumerate(inst.ids)}


def ref_latency(doc, robots):
    return {vid: ref.as_float(x) for vid, x in ref.latency(doc, robots).items()}


@st.composite
def cases(draw, max_robots: int = 3):
    """A connected graph (tree + extra edges, integer lengths, some stays) and 1-3 timed walks with
    holds in halves and phases in quarters (exact in binary floating point), unique shortest paths."""
    n = draw(st.integers(3, 6))
    edges = {}
    for v in range(1, n):
        edges[(draw(st.integers(0, v - 1)), v)] = draw(st.integers(1, 9))
    for _ in range(draw(st.integers(0, n))):
        a, b = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
        if a != b:
            edges[(min(a, b), max(a, b))] = draw(st.integers(1, 9))
    stays = [draw(st.sampled_from([0, 0, 0, 1, 2])) for _ in range(n)]
    doc = {"name": "h", "vertices": [{"id": f"v{k}", "stay": s} for k, s in enumerate(stays)],
           "edges": [{"source": f"v{a}", "target": f"v{b}", "length": w} for (a, b), w in edges.items()]}
    robots = []
    for k in range(draw(st.integers(1, max_robots))):
        m = draw(st.integers(1, 5))
        walk = [f"v{draw(st.integers(0, n - 1))}" for _ in range(m)]
        holds = [draw(st.integers(0, 6)) / 2 for _ in range(m)]
        robots.append(ref.Robot(walk, holds, draw(st.integers(0, 120)) / 4, 0, k))
    g = ref.Graph(doc)
    try:
        Ts = [ref.period(g, r) for r in robots]
    except ref.AmbiguousPath:
        assume(False)
    assume(max(Ts) > 0)
    assume(ref.common_period(Ts) <= 20 * max(Ts))  # the evaluator is exact only up to 200 periods
    return doc, robots


@settings(max_examples=150, deadline=None)
@given(cases())
def test_exact_latency_equals_the_event_simulation(case):
    doc, robots = case
    got, exp = lib_latency(doc, robots), ref_latency(doc, robots)
    for vid in exp:
        assert got[vid] == pytest.approx(exp[vid], abs=1e-9) or got[vid] == exp[vid] == math.inf, (vid, got, exp)


@settings(max_examples=100, deadline=None)
@given(cases(max_robots=1), st.integers(0, 40), st.integers(-20, 60))
def test_walk_motion_visits_equal_the_event_simulation(case, start2, t0):
    """The robot node's motion: every visit (pass-through vertices included) with its exact times,
    for a plan starting at ``start`` and a window anywhere, even before the start."""
    doc, (r,) = case
    inst = instance_from_dict(doc)
    r.start = start2 / 2
    T = ref.period(ref.Graph(doc), r)
    assume(T > 0)
    t1 = t0 + 3 * float(T)
    b = WalkMotion(inst, lib_walk(inst, r), float(r.start)).visits(float(t0), t1)
    got = sorted(zip((inst.ids[int(v)] for v in b.vertex), b.arrive.tolist(), b.depart.tolist()))
    run = ref.simulate(ref.Graph(doc), [r], t0, t1)
    exp = sorted((doc["vertices"][v]["id"], float(a), float(d)) for _, v, a, d in run.visits)
    assert [g[0] for g in got] == [e[0] for e in exp]
    assert np.allclose([g[1:] for g in got], [e[1:] for e in exp], atol=1e-9) if exp else not got


@settings(max_examples=100, deadline=None)
@given(cases(), st.randoms(use_true_random=False), st.integers(5, 200))
def test_tracker_max_equals_the_event_simulation(case, rnd, window):
    """The monitor's bookkeeping, fed the reference's visits in any order (robots are separate processes),
    measures the gaps the reference saw, vertex by vertex."""
    doc, robots = case
    g = ref.Graph(doc)
    run = ref.simulate(g, robots, 0, window)
    tr = LatencyTracker(g.n)
    rows = list(run.visits)
    rnd.shuffle(rows)
    for rid, v, a, d in rows:
        tr.add(v, float(a), float(d), rid)
    mx = tr.stats(float(window))["max"]
    exp = ref.observed_max(doc, robots, 0, window)
    for v, vid in enumerate(g.ids):
        if v in run.always:
            continue  # a stationary robot publishes no visits
        if exp[vid] is None:
            assert np.isnan(mx[v]) or mx[v] == 0.0, (vid, mx[v])  # merged visits only, or none
        else:
            assert mx[v] == pytest.approx(float(exp[vid]), abs=1e-9), vid


# ----------------------------------------------------------------------------- hand cases

LINE = {"name": "line", "vertices": [{"id": x} for x in "abcd"],
        "edges": [{"source": "a", "target": "b", "length": 2}, {"source": "b", "target": "c", "length": 3},
                  {"source": "c", "target": "d", "length": 1}]}


def test_reference_pass_through_by_hand():
    """a -> d on the line passes b and c: one robot (a, d) has period 12; b is passed at base times
    2 and 10, c at 5 and 7: gaps 8/4 at b, 10/2 at c, a and d are left for 12."""
    lat = ref.latency(LINE, [ref.Robot(["a", "d"])])
    assert lat == {"a": 12, "b": 8, "c": 10, "d": 12}
    assert lib_latency(LINE, [ref.Robot(["a", "d"])]) == {"a": 12.0, "b": 8.0, "c": 10.0, "d": 12.0}


def test_reference_holds_phases_and_a_shared_vertex_by_hand():
    """Two robots on the line, both through b.  Robot 0 walks a(hold 1) -> b -> a: at a on [0, 1],
    b at 3, back at a at 5: period 5.
    Robot 1 walks c(hold 2) -> b -> c, phase 1: base c on [0, 2], b at 5, c at 8, period 8;
    robot time = base - 1, so b at 4, 12, 20, ...  Robot 0 is at b at 3, 8, 13, ...
    Merged at b over the lcm 40: arrivals 3,4,8,12,13,18,20,23,28,33,36,38 and period: the largest gap
    is 5 (23 -> 28 and 28 -> 33).  a: held [5k, 5k+1]: gap 4.  c: held [8k-1, 8k+1]: gap 6.  d never: inf."""
    robots = [ref.Robot(["a", "b"], [1, 0]), ref.Robot(["c", "b"], [2, 0], phase=1)]
    lat = ref.latency(LINE, robots)
    assert lat == {"a": 4, "b": 5, "c": 6, "d": None}
    got = lib_latency(LINE, robots)
    assert got == {"a": 4.0, "b": 5.0, "c": 6.0, "d": math.inf}


def test_reference_closed_walk_stays_and_a_stationary_robot():
    """(a, b, a) with holds (1, 0, 2) is the cycle (a, b) with a's hold 3; a stay of 1 at b is added to
    the edge into b: period 3 + 3 + 2 = 8, so b's latency is 8 and a's 5.  A stationary robot at d
    makes d's latency 0; c is passed by nobody."""
    doc = {**LINE, "vertices": [{"id": "a"}, {"id": "b", "stay": 1}, {"id": "c"}, {"id": "d"}]}
    robots = [ref.Robot(["a", "b", "a"], [1, 0, 2]), ref.Robot(["d"], [0])]
    assert ref.latency(doc, robots) == {"a": 5, "b": 8, "c": None, "d": 0}
    assert lib_latency(doc, robots) == {"a": 5.0, "b": 8.0, "c": math.inf, "d": 0.0}


def test_reference_directed_cycle():
    """A directed triangle a -> b -> c -> a (1, 2, 4): the walk (a, c) goes a -> b -> c and back c -> a,
    period 7, every vertex once per period."""
    doc = {"name": "tri", "directed": True, "vertices": [{"id": x} for x in "abc"],
           "edges": [{"source": "a", "target": "b", "length": 1}, {"source": "b", "target": "c", "length": 2},
                     {"source": "c", "target": "a", "length": 4}]}
    robots = [ref.Robot(["a", "c"])]
    assert ref.latency(doc, robots) == {"a": 7, "b": 7, "c": 7}
    assert lib_latency(doc, robots) == {"a": 7.0, "b": 7.0, "c": 7.0}


def test_reference_refuses_ties():
    sq = {"name": "sq", "vertices": [{"id": x} for x in "abcd"],
          "edges": [{"source": "a", "target": "b", "length": 1}, {"source": "b", "target": "c", "length": 1},
                    {"source": "c", "target": "d", "length": 1}, {"source": "d", "target": "a", "length": 1}]}
    with pytest.raises(ref.AmbiguousPath):
        ref.latency(sq, [ref.Robot(["a", "c"])])
