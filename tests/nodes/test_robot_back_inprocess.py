"""Walk plans at node level: a robot that stalls (alive, but stuck) is lost and the rest re-plan; when it
is heard again it is back and the full team re-plans.
The re-plans' latencies are held against the reference simulation."""

from __future__ import annotations

import json

import pytest
from rclpy.parameter import Parameter
from reference import timed_walks as ref

from persmon_msgs_json import Plan, topics
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_planner.scenario import default_instance_path
from persmon_robot.robot_node import RobotNode


def P(name, value):
    return Parameter(name, value=value)


def test_lost_robot_back_and_both_replans(ros):
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[
        P("algorithm", "tsp-spacing"), P("robots", 3)]))
    robots = [ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}", parameter_overrides=[P("robot_id", k)]))
              for k in range(3)]
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[
        P("report_period", 1e9), P("loss_timeout", 60.0), P("stuck_timeout", 1.5)]))
    plans = ros.listen(topics.PLAN, latched_qos())
    status = ros.listen(topics.STATUS, stream_qos())
    assert ros.spin_until(lambda: monitor.plan is not None and all(r.segments for r in robots))

    def events(name):
        return [json.loads(s) for s in status if json.loads(s)["event"] == name]

    ros.run_clock(100.0, dt=5.0)
    assert events("robot_lost") == []
    ros.pause(robots[2])  # robot 2 stalls: no visit, no heartbeat, no progress (its DDS participant lives on)
    ros.run_clock(110.0, dt=5.0)
    assert events("robot_lost") == []
    ros.spin(3.0)  # alive but stuck: its progress stands still for more than stuck_timeout wall s
    ros.run_clock(250.0, dt=5.0)
    lost = events("robot_lost")
    assert [e["data"]["robot"] for e in lost] == [2], [e["data"] for e in lost]
    # stuck_timeout < lease: found stuck, unless its lease (renewed only by writes between nodes of one
    # process, see liveness_ros.ProgressPublisher) ran out first
    # (the clock's steps of 5 from 110 reach 115.00000000000001)
    assert lost[0]["data"]["reason"].startswith(("stuck", "liveliness")) and 105.0 <= lost[0]["time"] <= 115.0 + 1e-9, \
        lost
    assert ros.spin_until(lambda: any(Plan.from_json(p).plan_id == 1 for p in plans))
    p1 = next(Plan.from_json(p) for p in plans if Plan.from_json(p).plan_id == 1)
    assert sorted(r.robot for r in p1.robots) == [0, 1]
    # the re-plan is evaluated exactly even with check=False: its reported latency is the reference's
    doc = json.loads(default_instance_path().read_text())
    truth = ref.latency(doc, ref.robots_from_plan(p1.to_dict()), ref.library_tie(planner.inst))
    assert p1.info["max_latency"] == pytest.approx(max(ref.as_float(x) for x in truth.values()), abs=1e-6)
    g = ref.Graph(doc)
    over = sorted(str(v) for v, x in truth.items() if g.latency[g.pos[v]] is not None and x > g.latency[g.pos[v]])
    assert sorted(p1.info["violations"]) == over
    ros.resume(robots[2])  # heard again
    ros.run_clock(300.0, dt=5.0)
    back = events("robot_back")
    assert [e["data"]["robot"] for e in back] == [2], back
    assert ros.spin_until(lambda: len(events("replan")) >= 2)  # debounced: replan_window wall s after the change
    replans = events("replan")
    assert [e["data"]["robots"] for e in replans] == [[0, 1], [0, 1, 2]], replans
    assert ros.spin_until(lambda: any(Plan.from_json(p).plan_id == 2 for p in plans))
    p2 = next(Plan.from_json(p) for p in plans if Plan.from_json(p).plan_id == 2)
    assert sorted(r.robot for r in p2.robots) == [0, 1, 2]
