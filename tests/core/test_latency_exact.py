"""Exact latency (Definition 3.2.1) against the thesis' figure 3.1, a brute-force occupancy sampling of
the reference's timelines (integer data: equal, no tolerance), and, for periods without a common
period, the reference simulation over the same window and over a ten times longer horizon."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import timed_walks as ref

from persmon_planner.instance import instance_from_dict
from persmon_planner.instance.generate import random_knn_instance
from persmon_planner.instance.io import instance_to_dict
from persmon_planner.latency.walks import TimedWalk, expand, latency, periodic_feasible


def test_figure_3_1_single_robot(fig31):
    assert latency(fig31, [TimedWalk([0, 1, 0, 2, 0])]).tolist() == [2, 4, 4]


def test_figure_3_1_second_robot_lag_1_and_2(fig31):
    w = [0, 1, 0, 2, 0]
    # lag 1: the second robot is where the first was one time unit earlier
    assert latency(fig31, [TimedWalk(w), TimedWalk(w, phase=-1)]).tolist() == [1, 3, 3]
    lag2 = latency(fig31, [TimedWalk(w), TimedWalk(w, phase=-2)])
    assert lag2[0] == 2  # vertex a stays at 2


def test_explicitly_closed_walk_equals_implicit(fig31):
    a = latency(fig31, [TimedWalk([0, 1, 0, 2, 0], holds=[1, 0, 0, 0, 2])])
    b = latency(fig31, [TimedWalk([0, 1, 0, 2], holds=[3, 0, 0, 0])])
    assert np.allclose(a, b)


def test_unvisited_vertex_is_infinite(fig31):
    assert latency(fig31, [TimedWalk([0, 1])]).tolist() == [2, 2, np.inf]


def test_stationary_robot_has_zero_latency(fig31):
    L = latency(fig31, [TimedWalk([2], holds=[0.0]), TimedWalk([0, 1])])
    assert L.tolist() == [2, 2, 0]


def test_passing_through_counts_as_visit():
    """Walk b -> c in a path b - a - c passes a: a is visited twice per period of 4."""
    from persmon_planner.instance import instance_from_dict

    inst = instance_from_dict({"vertices": [{"id": "a"}, {"id": "b"}, {"id": "c"}],
                               "edges": [{"source": "a", "target": "b", "length": 1},
                                         {"source": "a", "target": "c", "length": 1}]})
    assert latency(inst, [TimedWalk([1, 2])]).tolist() == [2, 4, 4]


def brute_force_latency(doc, inst, walks) -> dict:
    """Independent check on integer data: sample occupancy at every half time unit and measure runs.

    The timeline of each robot is the reference's own (``ref.legs``: its Floyd-Warshall paths on the
    instance document, persmon's choice taken only where shortest paths tie, and checked to be one),
    not persmon's ``expand``.  With integer lengths, holds and phases every arrival and departure
    falls on an integer time, so a gap of g > 0 time units leaves exactly 2 g - 1 consecutive
    half-unit samples unoccupied: the latency is exact, with no tolerance.  The pattern repeats with
    the common period H (the lcm of the periods), so sampling [0, 4 H) sees every gap bounded on
    both sides.
    """
    g = ref.Graph(doc, ref.library_tie(inst))
    robots = [ref.Robot([inst.ids[v] for v in w.vertices], w.holds, w.phase) for w in walks]
    plans = [ref.legs(g, r) for r in robots]
    periods = [int(sum(h + t for _, h, t in lg)) for lg in plans]
    H = int(np.lcm.reduce([p for p in periods if p > 0] or [1]))
    samples = np.arange(0, 8 * H)  # time j / 2
    occ = np.zeros((g.n, len(samples)), dtype=bool)
    for lg, T, r in zip(plans, periods, robots):
        if T == 0:
            occ[lg[0][0]] = True
            continue
        base = np.mod(samples + 2 * int(r.phase), 2 * T)  # base-walk time, doubled
        s = 0
        for v, h, t in lg:
            occ[v] |= (base >= s) & (base <= s + 2 * int(h))
            s += 2 * int(h + t)
    out = {}
    for v in range(g.n):
        idx = np.flatnonzero(occ[v])
        if len(idx) == 0:
            out[g.ids[v]] = np.inf
            continue
        runs = np.diff(idx) - 1  # unoccupied samples between two occupied ones
        runs = runs[runs > 0]
        out[g.ids[v]] = (int(runs.max()) + 1) / 2 if len(runs) else 0.0
    return out


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), robots=st.integers(1, 3))
def test_exact_latency_matches_brute_force(seed, robots):
    """``latency`` equals a half-unit occupancy sampling of the reference's timelines, exactly."""
    rng = np.random.default_rng(seed)
    inst = random_knn_instance(6, k=2, seed=seed, size=6)  # small integer lengths
    walks = []
    for _ in range(robots):
        k = int(rng.integers(1, 5))
        verts = [int(x) for x in rng.choice(inst.n, size=k)]
        holds = [float(x) for x in rng.integers(0, 3, size=k)]
        if k == 1 and holds[0] == 0:
            holds[0] = 1.0
        walks.append(TimedWalk(verts, holds, phase=float(rng.integers(0, 7))))
    exact = latency(inst, walks)
    bf = brute_force_latency(instance_to_dict(inst), inst, walks)
    assert exact.tolist() == [bf[vid] for vid in inst.ids], (exact, bf)


def _incommensurate_case(rng):
    """Two or three robots whose periods have irrational ratios (lengths 1, sqrt 2, sqrt 3, pi ...)."""
    lengths = [1.0, math.sqrt(2), math.sqrt(3), math.pi / 2, math.e / 2]
    n = 5
    edges = [(0, k) for k in range(1, n)] + [(1, 2), (3, 4)]
    doc = {"name": "irr", "vertices": [{"id": k} for k in range(n)],
           "edges": [{"source": a, "target": b, "length": float(rng.choice(lengths)) * int(rng.integers(1, 3))}
                     for a, b in edges]}
    inst = instance_from_dict(doc)
    walks = []
    for _ in range(int(rng.integers(2, 4))):
        m = int(rng.integers(1, 4))
        verts = [0] + [int(x) for x in rng.choice(np.arange(1, n), size=m)]
        holds = [float(rng.choice([0.0, 0.5, math.sqrt(5) / 4])) for _ in verts]
        walks.append(TimedWalk(verts, holds, phase=float(rng.random() * 3)))
    return doc, inst, walks


def _reference_max_gaps(doc, inst, walks, t_from, t_to):
    """The reference simulation's largest gap per vertex among gaps whose arrival is in [t_from, t_to).

    Run from one largest period before ``t_from``, so the departure before each such gap is observed.
    """
    g = ref.Graph(doc)
    robots = [ref.Robot([inst.ids[v] for v in w.vertices], w.holds, w.phase) for w in walks]
    Tmax = max(ref.period(g, r) for r in robots)
    run = ref.simulate(g, robots, ref.exact(t_from) - 2 * Tmax, t_to)
    lo = ref.exact(t_from)
    visited = {v for _, v, _, _ in run.visits} | run.always
    return np.array([max((float(x) for t, x in run.gaps[v] if t >= lo), default=0.0) if v in visited else np.inf
                     for v in range(g.n)])


@pytest.mark.heavy(50)
def test_incommensurate_periods_fall_back_to_a_window_the_reference_confirms():
    """The fallback of ``latency`` for periods without a common period (or one over 200 Tmax).

    It returns, per vertex, the largest gap whose arrival lies in [H, 2 H) with H = 200 Tmax: a
    lower bound on the supremum of Definition 3.2.1.  Checked against the reference simulation
    (exact rational arithmetic on the same float data): the same value over the same window
    (relative 1e-9), never above the largest gap the reference sees over [0, 2000 Tmax) (a window
    holding the fallback's), and within 5 % of it: on these 8 cases it was short by 2.2 % at one
    vertex and by < 0.01 % elsewhere (and by at most 0.01 % with ``horizon_periods=2000``), so the
    fallback can under-report the supremum by a few percent.
    """
    from persmon_planner.latency.walks import _common_period, expand

    rng = np.random.default_rng(2027)
    rel_gap = []
    seen_shared = 0
    for _ in range(8):
        doc, inst, walks = _incommensurate_case(rng)
        periods = [expand(inst, w).period for w in walks]
        L = latency(inst, walks)
        Tmax = max(periods)
        H = _common_period(periods)  # floats: a rational approximation, with an lcm far over 200 Tmax
        assert H is None or H > 200 * Tmax  # the fallback is what runs
        H = 200 * Tmax
        want = _reference_max_gaps(doc, inst, walks, H, 2 * H)
        visited = np.isfinite(L)
        assert np.array_equal(visited, np.isfinite(want)), (L, want)
        assert np.allclose(L[visited], want[visited], rtol=1e-9, atol=1e-9), (L, want)
        long = _reference_max_gaps(doc, inst, walks, 0, 2000 * Tmax)
        assert np.all(L[visited] <= long[visited] + 1e-9), (L, long)
        rel = (long[visited] - L[visited]) / np.maximum(long[visited], 1e-12)
        assert np.all(rel <= 0.05), (L, long)
        rel_gap.append(float(rel.max()))
        shared = visited & (np.array([sum(v in w.vertices for w in walks) for v in range(inst.n)]) >= 2)
        seen_shared += bool(shared.any())
    assert seen_shared >= 6, rel_gap  # vertices that two robots share, where the gaps interleave


def test_fallback_on_two_incommensurate_robots_by_hand():
    """Hand-worked: robot A passes vertex 0 every a = 2 (0 <-> 1, length 1), robot B every
    b = 2 sqrt 2 (0 <-> 2, length sqrt 2), b / a irrational.  A's passes alone bound every gap at 0 by
    2; B passes less often than A, so some of A's intervals hold no pass of B and the gap 2 occurs:
    L(0) = 2, L(1) = 2, L(2) = 2 sqrt 2.  The fallback (200 and 2000 periods) gives these, and the
    reference the same over the fallback's window."""
    doc = {"name": "ab", "vertices": [{"id": 0}, {"id": 1}, {"id": 2}],
           "edges": [{"source": 0, "target": 1, "length": 1.0},
                     {"source": 0, "target": 2, "length": math.sqrt(2)}]}
    inst = instance_from_dict(doc)
    walks = [TimedWalk([0, 1]), TimedWalk([0, 2], phase=0.3)]
    for periods in (200, 2000):
        assert np.allclose(latency(inst, walks, horizon_periods=periods), [2, 2, 2 * math.sqrt(2)],
                           rtol=1e-9, atol=1e-9)
    H = 200 * 2 * math.sqrt(2)
    assert np.allclose(_reference_max_gaps(doc, inst, walks, H, 2 * H), [2, 2, 2 * math.sqrt(2)], rtol=1e-9)


def test_rational_periods_and_phases():
    """Periods 3 and 4.5 (lcm 9), fractional phase: exact value by hand."""
    from persmon_planner.instance import instance_from_dict

    inst = instance_from_dict({"vertices": [{"id": 0}, {"id": 1}, {"id": 2}],
                               "edges": [{"source": 0, "target": 1, "length": 1.5},
                                         {"source": 0, "target": 2, "length": 2.25}]})
    # robot A: 0 <-> 1, period 3, visits 0 at 0, 3, 6, ...; robot B: 0 <-> 2, period 4.5, at 0.75+...
    L = latency(inst, [TimedWalk([0, 1]), TimedWalk([0, 2], phase=-0.75)])
    # visits of 0 mod 9: A at 0,3,6 ; B at 0.75, 5.25  -> gaps 0.75,2.25,2.25,0.75,3.0 -> max 3
    assert L[0] == pytest.approx(3.0)
    assert L[1] == pytest.approx(3.0) and L[2] == pytest.approx(4.5)


def test_periodic_feasibility(fig31):
    r = np.array([2.0, 4.0, 4.0])
    assert periodic_feasible(fig31, TimedWalk([0, 1, 0, 2]), r)
    assert not periodic_feasible(fig31, TimedWalk([0, 1, 0, 2]), np.array([2.0, 3.9, 4.0]))
    # vertices off the walk are not checked
    assert periodic_feasible(fig31, TimedWalk([0, 1]), np.array([2.0, 2.0, 0.1]))


def test_minimal_walk_keeps_the_motion(fig31):
    from persmon_planner.latency.walks import minimal_walk

    w = TimedWalk([0, 1, 0, 2] * 3, holds=[1, 0, 0, 0] * 3, phase=0.5)
    m = minimal_walk(w)
    assert m.vertices == [0, 1, 0, 2] and expand(fig31, m).period == 5
    assert np.allclose(latency(fig31, [w]), latency(fig31, [m]))
    assert minimal_walk(TimedWalk([0, 1, 0, 2])).vertices == [0, 1, 0, 2]
