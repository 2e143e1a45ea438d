"""persmon_robot.irsim_world.run_walks (the bench's ir-sim patrol, no ROS) against the plan it drives."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.instance import instance_from_dict
from persmon_planner.latency.robustness import NoiseModel
from persmon_planner.latency.walks import TimedWalk
from persmon_robot.motion import WalkMotion

pytest.importorskip("irsim", reason="ir-sim is not installed (pip install ir-sim; requirements-dev.txt has it)")


def square():
    verts = [{"id": c, "x": x, "y": y, "latency": 200} for c, x, y in
             [("a", 0, 0), ("b", 20, 0), ("c", 20, 20), ("d", 0, 20)]]
    edges = [{"source": s, "target": t, "length": 20} for s, t in [("a", "b"), ("b", "c"), ("c", "d"), ("d", "a")]]
    return instance_from_dict({"name": "square", "vertices": verts, "edges": edges})


@pytest.mark.parametrize("cv", [0.0, 0.3])
def test_run_walks_visits_in_order_with_schedule_keeping(cv):
    from persmon_robot.irsim_world import run_walks

    inst = square()
    walks = [TimedWalk([0, 1, 2, 3], [4.0] * 4), TimedWalk([2, 3, 0, 1], [4.0] * 4, phase=30.0)]
    r, v, a, d, pd = run_walks(inst, walks, 200.0, noise=NoiseModel(cv), seed=1)
    for k, w in enumerate(walks):
        m = r == k
        plan = WalkMotion(inst, w).visits(-1e-9, 400.0)
        n = int(m.sum())
        assert n >= 7
        assert v[m].tolist() == plan.vertex[:n].tolist()  # the walk's vertices in its order
        assert np.all(np.diff(a[m]) > 0) and np.allclose(d[m], np.maximum(a[m], plan.depart[:n]))
        assert np.allclose(pd[m], plan.depart[:n])
        trav = a[m][1:] - d[m][:-1]
        if cv == 0:  # no noise: never faster than max_speed over the edge (less the arrival radius), and only
            assert trav.min() > 20 - 0.5 - 1e-9  # turning and accelerating on top, a few seconds per edge at most
            assert trav.max() < 20 + 5 and trav.mean() > 20
        else:  # the speed noise is there, both ways: a draw X < 1 drives faster than max_speed (RVO used to cap it)
            assert trav.std() > 1.0 and trav.min() < 20 - 0.5, trav


def drive(world, goals, until, out=None):
    """Send robot k to ``goals[k]`` and step until every robot arrived or ``until``: {k: (t, distance)}."""
    for k, g in enumerate(goals):
        world.set_goal(k, *g)
    got = {} if out is None else out
    while world.t < until and len(got) < len(goals):
        for k in world.step():
            got[k] = (world.t, float(np.hypot(*(np.array(world.pose(k)[:2]) - goals[k]))))
            assert world.linear_speed(k) == 0.0 and world.angular_speed(k) == 0.0  # at rest on arrival
    return got


def test_a_slow_base_takes_its_length_not_rvos_grid():
    """At 0.075 units/s (grid.graph's drawing per unit of length) one base on a straight 5.7-unit leg takes
    5.7 / 0.075 = 76 s (measured: 78.7 s; RVO slows it near the goal), and a leg with a quarter turn that
    plus its turn.  ir-sim's RVO picks velocities on a 0.05-unit grid, so without the world's scaling
    (IrsimWorld.scale) the same legs took 458 and 434 s (measured on the previous code)."""
    from persmon_robot.irsim_world import IrsimWorld

    w = IrsimWorld(np.array([[0.0, 0.0, 0.0]]), 0.075, bounds=(np.zeros(2), np.array([6.0, 6.0])))
    try:
        assert w.scale == pytest.approx(1 / 0.075)
        (t, d), = drive(w, [np.array([5.7, 0.0])], 400.0).values()
        assert d <= 0.1 and 5.6 / 0.075 <= t <= 1.08 * 5.7 / 0.075, t
        (t2, _), = drive(w, [np.array([5.7, 5.7])], 400.0).values()  # a quarter turn first
        assert 5.6 / 0.075 <= t2 - t <= 1.08 * 5.7 / 0.075 + 2.0, t2 - t
        assert w.pose(0)[:2] == pytest.approx((5.7, 5.7), abs=0.1)  # positions in the instance's units
    finally:
        w.close()


@pytest.mark.parametrize("beside", [0.0, 0.7])
def test_robots_sent_to_one_vertex_all_arrive_from_beside(beside):
    """Three bases of radius 0.3 sent to one point from 3 units away: one reaches it within the tolerance
    (0.1) or none does, and with ``beside`` 0.7 each arrives within 0.7 of it once another robot is that
    near too, while without it they wait round it (the deadlock seen in ir-sim runs of ``random``)."""
    from persmon_robot.irsim_world import IrsimConfig, IrsimWorld

    ang = np.deg2rad([0.0, 120.0, 240.0])
    starts = np.c_[3 * np.cos(ang), 3 * np.sin(ang), ang + np.pi]
    w = IrsimWorld(starts, 1.0, IrsimConfig(beside=beside), bounds=(np.full(2, -3.0), np.full(2, 3.0)))
    try:
        got = drive(w, [np.zeros(2)] * 3, 200.0)
    finally:
        w.close()
    d = sorted(dist for _t, dist in got.values())
    if beside:
        assert len(got) == 3 and all(x <= 0.7 for x in d) and d[1] > 0.1, got
    else:
        assert len(got) < 3, got


def test_no_halt_starts_within_beside_of_the_goal():
    """A base within ``beside`` of its goal at rest has arrived, so no noise halt may start there: with a
    halt rate of 1 per sim s a base still stops on the way, but never inside the last 0.7 units."""
    from persmon_robot.irsim_world import IrsimConfig, IrsimWorld

    w = IrsimWorld(np.array([[0.0, 0.0, 0.0]]), 1.0, IrsimConfig(beside=0.7),
                   noise=NoiseModel(0.0, 1.0, 0.5), seed=2, bounds=(np.zeros(2), np.array([10.0, 1.0])))
    try:
        w.set_goal(0, 10.0, 0.0)
        halted_at = []
        while w.goal[0] is not None and w.t < 200:
            if w.halt_until[0] > w.t:
                halted_at.append(w.distance_to_goal(0))
            w.step()
    finally:
        w.close()
    assert w.goal[0] is None and halted_at and min(halted_at) > 0.7, halted_at
