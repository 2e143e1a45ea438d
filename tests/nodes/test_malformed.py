"""A malformed message on any topic is logged and dropped; the node keeps running."""

from __future__ import annotations

import json

from rclpy.parameter import Parameter
from std_msgs.msg import String

from persmon_msgs_json import Visit, topics
from persmon_msgs_json.ros import latched_qos, stream_qos, wrap
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_robot.robot_node import RobotNode

BAD = [
    "not json at all",
    "[]",
    json.dumps({"type": "visit", "schema_version": 1, "robot": 0, "vertex": 0, "arrive": 5, "depart": 1}),
    json.dumps({"type": "visit", "schema_version": 1, "robot": 0, "vertex": "no-such-vertex", "arrive": 1,
                "depart": 1}),
    json.dumps({"type": "plan", "schema_version": 1, "kind": "walks",
                "robots": [{"robot": 0, "walk": ["ghost"], "holds": [0]}]}),
    json.dumps({"type": "plan", "schema_version": 1, "kind": "markov",
                "robots": [{"robot": 0, "vertices": [0, 1], "matrix": [[1]]}]}),
    json.dumps({"type": "instance", "schema_version": 1, "document": {"vertices": [{"id": 0}],
                "edges": [{"source": 0, "target": 7, "length": 1}]}}),
]


def test_nodes_survive_malformed_messages(ros):
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[Parameter("robots", value=3)]))
    robot = ros.add(RobotNode(context=ros.context, parameter_overrides=[Parameter("robot_id", value=0)]))
    monitor = ros.add(MonitorNode(context=ros.context))
    assert ros.spin_until(lambda: monitor.inst is not None and robot.segments != [])
    good_plan = robot.segments[-1]
    pubs = {t: ros.publisher(t, q) for t, q in [(topics.VISITS, stream_qos()), (topics.STATUS, stream_qos())]}
    # a volatile publisher on the latched topics still reaches the (transient-local) subscribers
    pubs[topics.PLAN] = ros.publisher(topics.PLAN, latched_qos())
    pubs[topics.INSTANCE] = ros.publisher(topics.INSTANCE, latched_qos())
    assert ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()))
    for doc in BAD:
        for p in pubs.values():
            p.publish(String(data=doc))
        ros.quiesce()
    assert ros.spin_until(lambda: sum(s.persmon_dropped["dropped"] for s in monitor.subs) >= len(BAD))
    # still alive and still correct: the good state survived, a valid visit is still taken
    n_before = len(monitor.tracker)
    pubs[topics.VISITS].publish(wrap(Visit(robot=0, vertex=monitor.inst.ids[0], arrive=1.0, depart=1.0)))
    assert ros.spin_until(lambda: len(monitor.tracker) == n_before + 1)
    assert robot.segments[-1] is good_plan
    assert monitor.inst.n == 12 and planner.plan is not None
    dropped = sum(s.persmon_dropped["dropped"] for s in monitor.subs)
    assert dropped >= len(BAD)
