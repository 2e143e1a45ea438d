"""The kinematic base engine against the Monte Carlo of latency/robustness.py ("its exact twin").

The claim: ``base_sim engine:=kinematic`` (travel time ``l X``, X log-normal with CV ``speed_cv``,
halts of a Poisson process of ``stop_rate`` lasting Exp(``stop_mean``)) driven by the robot's
schedule keeping (leave at ``max(actual arrival, planned departure)``) gives the visit process the
Monte Carlo samples.  Here the real pieces run without processes, event by event: the base's own
``BaseSimNode._moving`` (its random draws, from its seeded generator as the node has it),
``BaseSimNode.nominal`` (the length of a move, part-way along an edge included) and
``Traversal`` (moving time plus halts), and the robot's ``ScheduleKeeper`` fed by ``WalkMotion``'s
planned visits, as ``base_motion`` wires them.  An event-driven loop replaces the clock and the
topics: each goal starts at the departure the keeper decides (what ``base_sim`` does with the
goal's stamp) and the arrival is reported at the traversal's end (the base's odometry at the exact
moment of arrival).  What the loop leaves out (ticks, messages) is what
``test_kinematic_driver_equals_an_inprocess_run`` checks on one seed with the real nodes.

The comparison: the violation count (gaps over r(v) among visits arriving in [0, horizon], the
quantity ``observed_violations`` counts in a run's visits.csv) over seeds 0..S-1, each seed one
run, against the Monte Carlo's distribution of that count for the same plan and noise (its own
per-run gaps): the means agree within 4 standard errors of their difference, and so does the
fraction of runs without a violation, and a chi-square test does not reject equal distributions
of the count (p > 1e-3); measured: 3.60 violations per run (sd 1.59) over 200 seeds against the
Monte Carlo's 3.70 (sd 1.63) over 4000 runs, z = -0.9.  The test has power: halts left out of the engine
(stop_rate 0) are far outside that band.
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np

from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance
from persmon_planner.latency.planners import plan_latency
from persmon_planner.latency.robustness import (
    NoiseModel,
    gaps_per_vertex,
    observed_violations,
    planned_stream,
    simulate_streams,
)
from persmon_planner.latency.walks import TimedWalk, expand
from persmon_robot.base_sim_node import BaseSimNode, Traversal
from persmon_robot.motion import WalkMotion
from persmon_robot.schedule import ScheduleKeeper, Target, scheduled_position, vertex_positions

NOISE = NoiseModel(speed_cv=0.15, stop_rate=0.02, stop_mean=4.0)
HORIZON = 400.0


def kinematic_run(inst, walks: list[TimedWalk], noise: NoiseModel, seeds: list[int], horizon: float):
    """Visits (robot, vertex, arrive, depart) of one run of the robots' schedule keeping on kinematic
    bases (robot k's base seeded ``seeds[k]``), every robot on schedule at time 0."""
    xy, _ = vertex_positions(inst)
    out = []
    for k, w in enumerate(walks):
        motion = WalkMotion(inst, w)
        base = SimpleNamespace(noise=noise, max_speed=1.0, rng=np.random.default_rng(seeds[k]), inst=inst, xy=xy,
                               edge_from=None)
        base.vertex_at = lambda p, b=base: BaseSimNode.vertex_at(b, p)

        def planned(t0, t1, m=motion):
            b = m.visits(t0, t1)
            return [Target(int(v), float(a), float(d)) for v, a, d in zip(b.vertex, b.arrive, b.depart)]

        u, v, f, left = scheduled_position(motion.sched, motion.sched.phase)  # where the plan has it at 0
        pos = (1 - f) * xy[u] + f * xy[v]
        base.edge_from = u
        hold = left if math.isfinite(left) else None
        span = float(np.max(inst.distance[np.isfinite(inst.distance)]))
        keeper = ScheduleKeeper(planned, 0.0, arrival_radius=0.5, stall_timeout=1e9, chunk=max(span, 1.0),
                                hold_until=hold)
        if motion.sched.period <= 0:
            continue
        while True:
            due = keeper.due(keeper.leave_at)
            if due is None:
                break
            tgt, dep = due
            if dep > horizon:
                break
            goal = xy[tgt.vertex]
            length = BaseSimNode.nominal(base, pos, tgt.vertex, goal)
            moving, stops = BaseSimNode._moving(base, length)
            trav = Traversal(dep, pos.copy(), goal, moving, stops)
            if base.vertex_at(pos) is not None:
                base.edge_from = base.vertex_at(pos)
            keeper.sent_from(float(np.hypot(*(goal - pos))))
            visit = keeper.observe(trav.t_end, 0.0)
            assert visit is not None
            out.append((k, visit.vertex, visit.arrive, visit.depart))
            pos = goal.copy()
    return out


def _count(inst, visits, horizon):
    v = np.array([x[1] for x in visits], dtype=int)
    a = np.array([x[2] for x in visits])
    d = np.array([x[3] for x in visits])
    ex, cnt = observed_violations(inst, v, a, d, horizon)
    return int(ex.sum()), int(cnt.sum())


def montecarlo_counts(inst, walks, noise, runs, seed, horizon):
    """Per Monte Carlo run: the violation count (its gaps over r(v)) and the number of gaps."""
    streams = [planned_stream(inst, w, horizon) for w in walks]
    sims = simulate_streams(streams, noise, runs, np.random.default_rng(seed))
    gaps = gaps_per_vertex(inst, streams, sims, horizon)
    over = np.zeros(runs, dtype=int)
    total = np.zeros(runs, dtype=int)
    for v, g in gaps.items():
        if g is None or g.size == 0:
            continue
        over += np.sum(np.nan_to_num(g, nan=-np.inf) > inst.r[v] + 1e-9, axis=1)
        total += np.sum(np.isfinite(g), axis=1)
    return over, total


def _plan():
    inst = draw_latency_constraints(random_knn_instance(8, seed=4, size=30), seed=4)
    res = plan_latency(inst, "orienteering-greedy", seed=0)
    return inst, res.walks


def _z(a: np.ndarray, b: np.ndarray) -> float:
    se = math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    return float((a.mean() - b.mean()) / se)


def test_kinematic_engine_violations_follow_the_montecarlo():
    inst, walks = _plan()
    assert any(expand(inst, w).period > 0 for w in walks)
    S = 200
    eng = np.array([_count(inst, kinematic_run(inst, walks, NOISE, [1000 * s + k for k in range(len(walks))],
                                               HORIZON), HORIZON) for s in range(S)])
    mc_over, mc_total = montecarlo_counts(inst, walks, NOISE, 4000, 7, HORIZON)
    # the same gaps are counted: the number of gaps per run has the same distribution too
    assert abs(_z(eng[:, 1].astype(float), mc_total.astype(float))) < 4
    z_mean = _z(eng[:, 0].astype(float), mc_over.astype(float))
    p_e, p_m = float(np.mean(eng[:, 0] == 0)), float(np.mean(mc_over == 0))
    z_zero = (p_e - p_m) / math.sqrt(p_e * (1 - p_e) / S + p_m * (1 - p_m) / len(mc_over) + 1e-12)
    print(f"engine: {eng[:, 0].mean():.2f} violations/run (sd {eng[:, 0].std():.2f}), {eng[:, 1].mean():.1f} gaps, "
          f"P(0) {p_e:.3f}; Monte Carlo: {mc_over.mean():.2f} (sd {mc_over.std():.2f}), {mc_total.mean():.1f} gaps, "
          f"P(0) {p_m:.3f}; z {z_mean:.2f}, {z_zero:.2f}")
    assert 0.5 < mc_over.mean() and p_m < 0.9  # violations occur: the comparison is not of zeros
    assert abs(z_mean) < 4 and abs(z_zero) < 4, (z_mean, z_zero)
    # the whole distribution of the count: chi-square on the 2 x K table (bins with >= 5 expected)
    from scipy.stats import chi2_contingency

    top = int(np.quantile(mc_over, 0.97))
    table = np.array([[np.sum(np.minimum(x, top) == c) for c in range(top + 1)] for x in (eng[:, 0], mc_over)])
    p_chi = chi2_contingency(table)[1]
    assert p_chi > 1e-3, (table, p_chi)
    # power: the same engine without its halts is far from the Monte Carlo with them
    calm = NoiseModel(NOISE.speed_cv, 0.0, 0.0)
    no_halts = np.array([_count(inst, kinematic_run(inst, walks, calm, [1000 * s + k for k in range(len(walks))],
                                                    HORIZON), HORIZON)[0] for s in range(S)], dtype=float)
    z_calm = _z(no_halts, mc_over.astype(float))
    print(f"without halts: {no_halts.mean():.2f} violations/run, z {z_calm:.1f}; chi-square p {p_chi:.3f}")
    assert z_calm < -6


def test_kinematic_driver_equals_an_inprocess_run():
    """One seed with the real nodes in one process on a lockstep clock (robot motion:=base and
    base_sim engine:=kinematic over goal_pose / odom, halts included): the same visits as the
    event-driven driver above, whatever the speed of the machine.  The arrival radius is 1e-3 so
    that an odometry tick just short of the vertex does not count as the arrival."""
    from nodes.rostest import RosHarness
    from rclpy.parameter import Parameter

    from persmon_msgs_json import Instance as InstanceMsg
    from persmon_msgs_json import topics
    from persmon_msgs_json.ros import latched_qos, stream_qos, wrap
    from persmon_planner.instance import instance_from_dict, instance_to_dict
    from persmon_planner.plans import walks_to_plan
    from persmon_robot.robot_node import RobotNode

    verts = [{"id": c, "x": x, "y": y, "latency": 70} for c, x, y in
             [("a", 0, 0), ("b", 20, 0), ("c", 20, 20), ("d", 0, 20)]]
    edges = [{"source": s, "target": t, "length": 20} for s, t in [("a", "b"), ("b", "c"), ("c", "d"), ("d", "a")]]
    inst = instance_from_dict({"name": "square", "vertices": verts, "edges": edges})
    walk = TimedWalk([0, 1, 2, 3], [2.0, 0.0, 2.0, 0.0], phase=5.0)  # starts mid-edge a -> b
    noise = NoiseModel(speed_cv=0.2, stop_rate=0.05, stop_mean=3.0)
    horizon, seed = 500.0, 4
    want = kinematic_run(inst, [walk], noise, [seed], horizon)
    ros = RosHarness()
    try:
        P = Parameter
        robot = ros.add(RobotNode(context=ros.context, node_name="robot_0", parameter_overrides=[
            P("robot_id", value=0), P("motion", value="base"), P("initial_pose", value=True),
            P("arrival_radius", value=1e-3), P("stall_timeout", value=1e6)]))
        base = ros.add(BaseSimNode(context=ros.context, node_name="base_0", parameter_overrides=[
            P("robot_id", value=0), P("speed_cv", value=noise.speed_cv), P("stop_rate", value=noise.stop_rate),
            P("stop_mean", value=noise.stop_mean), P("max_speed", value=1.0), P("seed", value=seed)]))
        visits = ros.listen(topics.VISITS, qos=stream_qos())
        pub_i = ros.publisher(topics.INSTANCE, latched_qos())
        pub_p = ros.publisher(topics.PLAN, latched_qos())
        ros.spin(0.2)
        pub_i.publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
        pub_p.publish(wrap(walks_to_plan(inst, [walk])))
        assert ros.spin_until(lambda: robot.base.keeper is not None and base.inst is not None, timeout=30)
        ros.spin(0.3)  # the initial pose reaches the base
        ros.run_clock(horizon + 60, dt=2.0)
        ros.spin_until(lambda: not robot.outbox, timeout=10)
        ros.spin(0.3)
        got = [(inst.idx(d["vertex"]), d["arrive"], d["depart"]) for d in map(json.loads, visits)
               if d["robot"] == 0 and d["arrive"] <= horizon]
    finally:
        ros.close()
    ref = [(v, a, d) for _, v, a, d in want if a <= horizon]
    assert len(got) == len(ref) >= 20, (len(got), len(ref))
    assert [g[0] for g in got] == [r[0] for r in ref]
    assert np.allclose([g[1:] for g in got], [r[1:] for r in ref], atol=1e-3 + 1e-6)
    trav = np.array([ref[k + 1][1] - ref[k][2] for k in range(len(ref) - 1)])
    assert trav.max() > 30 and trav.std() > 3  # halts and speed noise were in the run
