"""Markov plans on the nodes: robots sample their chains, the world plays their sensors, and the monitor's
detection statistics, computed from the robots' reports against the world's truth, agree with f."""

from __future__ import annotations

import numpy as np
from rclpy.parameter import Parameter

from persmon_msgs_json import Detection, topics
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, wrap
from persmon_planner.instance import instance_to_dict
from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.world_node import WorldNode
from persmon_planner.plans import markov_to_plan
from persmon_planner.stochastic.api import MarkovPolicy, evaluate_markov
from persmon_robot.robot_node import RobotNode

from .rostest import reports_drained, visits_drained


def random_walk_policy(inst, vertices, stay: float) -> MarkovPolicy:
    """Uniform over out-neighbours within ``vertices`` with a self loop ``stay`` (one class)."""
    k = len(vertices)
    L = inst.length_matrix[np.ix_(vertices, vertices)]
    A = np.isfinite(L) & ~np.eye(k, dtype=bool)
    P = (1 - stay) * A / A.sum(axis=1, keepdims=True) + stay * np.eye(k)
    return MarkovPolicy(list(vertices), P)


def test_detections_agree_with_f_on_4_9_1_instance(ros):
    inst = random_stochastic_instance(20, seed=4)
    rng = np.random.default_rng(1)
    pols = [random_walk_policy(inst, list(range(inst.n)), stay=float(rng.uniform(0.05, 0.3))) for _ in range(3)]
    ev = evaluate_markov(inst, pols)
    plan = markov_to_plan(inst, pols)
    for k in range(3):
        ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}",
                          parameter_overrides=[Parameter("robot_id", value=k), Parameter("seed", value=10 + k)]))
    world = ros.add(WorldNode(context=ros.context, parameter_overrides=[
        Parameter("event_rate", value=0.1), Parameter("event_seed", value=3), Parameter("truth_period", value=100.0)]))
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[Parameter("report_period", value=1e9)]))
    dets = ros.listen(topics.DETECTIONS)
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(plan))
    assert ros.spin_until(lambda: world.events is not None and monitor.markov)
    horizon = 20_000.0  # 0.1 x 20000 x sum(psi) ~ 40000 events
    robots = [n for n in ros.nodes if isinstance(n, RobotNode)]
    drained, reported = visits_drained(robots, monitor), reports_drained(robots, world, monitor)
    ros.run_clock(horizon, dt=400.0, settle=lambda: drained() and reported())
    ok = ros.spin_until(lambda: len(monitor.tracker) == sum(r.sent for r in robots), timeout=180)
    assert ok, (len(monitor.tracker), [r.sent for r in robots])
    assert max(monitor.tracker.arrive) >= horizon - 100
    assert ros.spin_until(reported) and monitor.ledger.has_truth
    det = monitor.detections(horizon).data
    assert det["truth"] and det["reports"] == world.sensed == sum(r.reported for r in robots)
    f, f_hat, se = ev["expected_reward"], det["f_estimate"], det["f_se"]
    print(f"\nchapter 4 on the nodes: {len(monitor.tracker)} visits, {det['events']} events, {det['detected']} "
          f"detected ({world.sensed} reports); f {f:.4f}, observed {f_hat:.4f} +- {se:.4f}")
    assert det["events"] > 20_000
    assert abs(f_hat - f) <= 3 * se, (f, f_hat, se)
    # conditional check: per-vertex detection frequencies against the predicted probabilities
    pv = det["per_vertex"]
    freq = np.array([pv[str(inst.ids[j])]["detected"] / pv[str(inst.ids[j])]["events"] for j in range(inst.n)])
    assert np.max(np.abs(freq - np.asarray(ev["detection"]))) < 0.06, np.c_[freq, ev["detection"]]
    assert det["predicted"]["f"] == f
    # what goes out on /persmon/detections parses and carries the same numbers
    monitor.last_report = -1e18
    monitor.report_period = 0.0
    monitor.on_tick()
    assert ros.spin_until(lambda: len(dets) >= 1)
    msg = Detection.from_json(dets[-1])
    assert msg.kind == "summary" and msg.data["events"] >= det["events"]
