"""The system without the simulator: no world node; a fake sensor node per robot publishes what "its camera"
saw on /robot_<k>/sensed (the sensor interface, README "Sensors"), the robots forward the reports to the
team, and the monitor counts them (each event once, however many robots report it)."""

from __future__ import annotations

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from persmon_msgs_json import Detection, DetectionReport, Visit, topics
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos, wrap
from persmon_planner.instance import instance_to_dict
from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.plans import markov_to_plan
from persmon_planner.replan import region_policies
from persmon_robot.robot_node import RobotNode

from .rostest import visits_drained


class FakeSensor(Node):
    """Robot ``robot``'s sensor: at every third arrival it "sees" an event named after the vertex and the
    arrival's 30 s slot (so two robots at one vertex within a slot see the same event), at others nothing."""

    def __init__(self, robot: int, **kwargs) -> None:
        super().__init__(f"fake_sensor_{robot}", **kwargs)
        self.robot, self.arrivals, self.sent = robot, 0, []
        self.pub = self.create_publisher(String, topics.sensed(robot), stream_qos())
        self.create_subscription(String, topics.VISITS, self.on_visit, stream_qos())

    def on_visit(self, msg: String) -> None:
        v = Visit.from_json(msg.data)
        if v.robot != self.robot:
            return
        self.arrivals += 1
        if self.arrivals % 3 == 0:
            rep = DetectionReport(robot=self.robot, vertex=v.vertex, time=v.arrive,
                                  events=[f"v{v.vertex}-slot{int(v.arrive // 30)}"])
            for _ in range(2):  # seen on two frames: the same event, reported twice
                self.pub.publish(wrap(rep))
                self.sent.append(rep)


def test_monitor_counts_what_fake_sensors_report(ros):
    inst = random_stochastic_instance(8, seed=5, size=40)
    robots = [ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}", parameter_overrides=[
        Parameter("robot_id", value=k), Parameter("seed", value=3 + k)])) for k in (0, 1)]
    sensors = [ros.add(FakeSensor(k, context=ros.context)) for k in (0, 1)]
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[
        Parameter("report_period", value=100.0), Parameter("event_rate", value=0.5),
        Parameter("loss_timeout", value=1e9)]))
    dets = ros.listen(topics.DETECTIONS)
    reports = ros.listen(topics.DETECTION_REPORTS, qos=stream_qos())
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(markov_to_plan(inst, region_policies(inst, 2))))
    assert ros.spin_until(lambda: all(r.segments for r in robots) and monitor.markov)
    drained = visits_drained(robots, monitor)

    def settle() -> bool:  # every report a sensor made went through its robot to the monitor
        return drained() and all(len(s.sent) == r.reported for s, r in zip(sensors, robots)) \
            and monitor.ledger.reports == sum(len(s.sent) for s in sensors)

    horizon = 2000.0
    ros.run_clock(horizon, dt=20.0, settle=settle)
    sent = [r for s in sensors for r in s.sent]
    # settle waits for the monitor; this test's own reader may be a message behind it (seen in a loaded CI run:
    # 295 of 296), so it gets a few wall s more, and a report seen twice would still fail the equality
    ros.spin_until(lambda: len(reports) >= len(sent), timeout=10)
    assert len(sent) > 30 and len(reports) == len(sent)  # the team saw each report once, from the robots
    # independent count: distinct events, each at its first report time, up to now - lag
    first: dict[str, tuple[object, float]] = {}
    for r in sent:
        for e in r.events:
            if e not in first or r.time < first[e][1]:
                first[e] = (r.vertex, r.time)
    counted = {e: vt for e, vt in first.items() if vt[1] <= horizon - monitor.decision_lag}
    det = monitor.detections(horizon).data
    assert det["truth"] is False and det["events"] is None and det["reports"] == len(sent)
    assert det["detected"] == len(counted) and 2 * len(first) <= len(sent)  # duplicates counted once
    per = {str(inst.ids[j]): 0 for j in range(inst.n)}
    for vid, _ in counted.values():
        per[str(vid)] += 1
    assert {k: v["detected"] for k, v in det["per_vertex"].items()} == per
    reward = sum(float(inst.phi[inst.idx(vid)]) for vid, _ in counted.values())
    assert np.isclose(det["reward"], reward)
    assert np.isclose(det["f_estimate"], reward / (0.5 * (horizon - monitor.decision_lag - monitor.ledger.start)))
    # and the summary went out on /persmon/detections
    assert ros.spin_until(lambda: any(Detection.from_json(d).kind == "summary" for d in dets))
    last = [Detection.from_json(d) for d in dets if Detection.from_json(d).kind == "summary"][-1]
    assert last.data["truth"] is False and last.data["detected"] > 0
