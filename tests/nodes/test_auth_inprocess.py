"""A rogue node on the domain: with a team key its forged plan and forged "robot lost" change nothing.

The control run (no key) shows the same messages do take over the team, so the test measures the
authentication, not an attack that would have failed anyway.
"""

from __future__ import annotations

import json

import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import String

from persmon_msgs_json import Plan, RobotWalk, Status, topics
from persmon_msgs_json.auth import TeamAuth, write_key
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.nodes.common import guard
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_robot.robot_node import RobotNode


def P(name, value):
    return Parameter(name, value=value)


@pytest.mark.parametrize("with_key", [True, False], ids=["team-key", "control-no-key"])
def test_rogue_plan_and_robot_lost_change_nothing(ros, tmp_path, with_key):
    key = str(write_key(tmp_path / "team.key")) if with_key else ""
    kp = [P("team_key_file", key)] if key else []
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[P("robots", 3), *kp]))
    robots = [ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}", parameter_overrides=[
        P("robot_id", k), *kp])) for k in range(3)]
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[P("loss_timeout", 1e9), *kp]))
    genuine = ros.listen(topics.PLAN, qos=latched_qos())
    assert ros.spin_until(lambda: monitor.plan is not None and monitor.inst is not None
                          and all(r.segments for r in robots) and genuine)
    inst = monitor.inst
    assert planner.plan.plan_id == 0

    # the rogue: a plan that parks every robot at one vertex, a "robot lost" with the re-plan it would cause
    rogue_plan = Plan(kind="walks", plan_id=1, start_time=0.0,
                      robots=[RobotWalk(k, [inst.ids[0]], [0.0]) for k in range(3)])
    lost = Status(event="robot_lost", time=1.0, data={"robot": 1, "last_visit": 0.0})
    replan = Status(event="replan", time=1.0, data={"robots": [0, 2], "start_time": 2.0, "reason": "robots [1] lost"})
    mallory = TeamAuth(b"not the team key, but long enough", sender="/persmon_planner")  # impersonates the planner
    pubs = {topics.PLAN: ros.publisher(topics.PLAN, latched_qos()), topics.STATUS: ros.publisher(topics.STATUS,
                                                                                                stream_qos())}
    ros.spin(0.3)
    for topic, msg in [(topics.PLAN, rogue_plan), (topics.STATUS, lost), (topics.STATUS, replan)]:
        # one at a time: the plan topic keeps one sample per reader (latched QoS, depth 1)
        pubs[topic].publish(String(data=msg.to_json()))  # unsigned
        ros.spin(0.2)
        if with_key:
            pubs[topic].publish(String(data=mallory.sign_json(msg.to_json(), topic)))  # forged
            ros.spin(0.2)
    if with_key:
        pubs[topics.PLAN].publish(String(data=genuine[0]))  # a replay of the genuine plan
        assert json.loads(genuine[0])["auth"]["sender"] == "/persmon_planner"
    ros.run_clock(60.0, dt=5.0)
    ros.spin(0.5)

    if not with_key:  # control: the rogue took over
        assert ros.spin_until(lambda: all(r.segments[-1][2] == 1 for r in robots))
        assert sorted(r.robot for r in planner.plan.robots) == [0, 2]
        return
    assert planner.plan.plan_id == 0 and sorted(r.robot for r in planner.plan.robots) == [0, 1, 2]
    assert all({pid for _, _, pid in r.segments} == {0} for r in robots)
    assert monitor.plan.plan_id == 0 and len(monitor.plans) == 1
    assert not [e for e in monitor.status_log if e["event"] in ("robot_lost", "replan")]
    assert len(monitor.tracker) > 0  # the genuine team still reaches the monitor
    for r in robots:
        a = guard(r).summary()["auth"]
        assert a["unsigned"] >= 1 and a["forged"] >= 1 and a["replayed"] >= 1, a  # plan: unsigned, forged, replay
    a = guard(planner).summary()["auth"]
    assert a["unsigned"] >= 2 and a["forged"] >= 2, a  # robot_lost and replan, twice each
    s = monitor.summary(ros.t)["input"]
    assert s["errors"] == 0 and s["auth"]["forged"] >= 3 and s["auth"]["unsigned"] >= 3, s
