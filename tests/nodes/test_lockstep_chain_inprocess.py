"""A lockstep clock at full speed waits for a chain of messages, not for timers: the clock steps a whole
window once every reporter has caught up, the monitor reports its progress as robots' progress moves it,
a kinematic base stepping on the clock sends odometry at each jump, and its robot reports progress at
each odometry message.  Each node's own timer is made too slow here to be what moved anything."""

from __future__ import annotations

import json
import time

import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json import Status, topics
from persmon_msgs_json.ros import latched_qos, wrap
from persmon_planner.instance import instance_to_dict
from persmon_planner.latency.walks import TimedWalk
from persmon_planner.nodes.clock_node import ClockNode
from persmon_planner.nodes.common import wrap_for
from persmon_planner.nodes.liveness_ros import MonitorLiveness, progress_qos
from persmon_planner.nodes.params import DescribedNode
from persmon_robot.base_motion import stamp_s
from persmon_robot.base_sim_node import BaseSimNode

from .test_base_inprocess import add_base_robot, publish_world, square_instance


def P(name, value):
    return Parameter(name, value=value)


def report(ros, pub, name: str, t: float, **data) -> None:
    topic = topics.progress_topic(name)
    pub.publish(wrap_for(ros.driver, topic, Status(event="progress", time=t, data=data)))
    pub.last_report = time.monotonic()


def keep_alive(ros, pub, name: str, t: float) -> None:
    """Report ``t`` again after 0.5 wall s of silence: between nodes of one process a writer's liveliness is
    renewed only by writing (ProgressPublisher's keepalive does the same)."""
    if time.monotonic() - getattr(pub, "last_report", 0.0) > 0.5:
        report(ros, pub, name, t)


def test_full_speed_clock_steps_a_whole_window_as_soon_as_the_reporter_catches_up(ros):
    """rate 0.25 Hz: its timer alone would need 4 wall s a step, 80 s for the 20 windows to stop_at; the
    loop gives up after 60 (time starts at the clock's second tick, once its reporter has been heard).
    Every value is a whole window (full steps, not one per report), never more than a window past the
    progress reported before it."""
    window, stop = 100.0, 2000.0
    pub = ros.driver.create_publisher(String, topics.progress_topic("fake"), progress_qos())
    state = {"progress": 0.0}
    log: list[tuple[float, float]] = []  # (clock value, progress reported before it)

    def on_clock(m) -> None:
        t = m.clock.sec + m.clock.nanosec * 1e-9
        log.append((t, state["progress"]))
        if t > state["progress"]:
            state["progress"] = t
            report(ros, pub, "fake", t)

    ros.driver.create_subscription(Clock, "/clock", on_clock, 100)
    report(ros, pub, "fake", 0.0)
    node = ros.add(ClockNode(context=ros.context, parameter_overrides=[
        P("pace", "lockstep"), P("speed", 0.0), P("window", window), P("rate", 0.25), P("participants", 1),
        P("stop_at", stop), P("drain_timeout", 5.0)]))
    ticks = []
    tick = node.timer.callback
    node.timer.callback = lambda: (ticks.append(node.t), tick())[1]
    t0 = time.monotonic()
    with pytest.raises(SystemExit):
        while time.monotonic() - t0 < 60:
            ros.executor.spin_once(timeout_sec=0.01)
            keep_alive(ros, pub, "fake", state["progress"])
    values = sorted({t for t, _ in log})
    assert node.done and values[-1] == stop
    assert values == [window * k for k in range(len(values))], values  # whole windows
    assert all(t <= p + window + 1e-9 for t, p in log)
    assert len(ticks) < len(values) / 2, (len(ticks), len(values))  # not the timer's doing


def test_clock_with_a_speed_does_not_step_on_progress(ros):
    """The control: at speed 1000 (a cap) the clock steps on its timer only, so at 0.5 Hz it has made at most
    two steps in 3 wall s although every report it heard would allow the next window."""
    pub = ros.driver.create_publisher(String, topics.progress_topic("fake"), progress_qos())
    seen: list[float] = []

    def on_clock(m) -> None:
        t = m.clock.sec + m.clock.nanosec * 1e-9
        seen.append(t)
        report(ros, pub, "fake", t)

    ros.driver.create_subscription(Clock, "/clock", on_clock, 100)
    report(ros, pub, "fake", 0.0)
    node = ros.add(ClockNode(context=ros.context, parameter_overrides=[
        P("pace", "lockstep"), P("speed", 1000.0), P("window", 100.0), P("rate", 0.5), P("participants", 1)]))
    assert ros.spin_until(lambda: node.started, timeout=20)
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        ros.executor.spin_once(timeout_sec=0.01)
        keep_alive(ros, pub, "fake", seen[-1] if seen else 0.0)
    assert len(set(seen)) <= 3, sorted(set(seen))


@pytest.mark.parametrize("period", [0.0, 0.05])
def test_monitor_reports_progress_when_a_robot_moves_it(ros, period):
    """``progress_period`` 0 (a lockstep demo): a robot's progress moves what the monitor holds, and the
    monitor's own progress goes out at once, with no tick of it; with the default 0.05 (the control) it goes
    out on the monitor's tick only, which never runs here."""
    node = ros.add(DescribedNode("monitor_under_test", context=ros.context))
    live = MonitorLiveness(node, lease=2.0, stuck_timeout=10.0, join_timeout=30.0, timeout=0.0, window=1.0,
                           progress_period=period)
    live.follow([0])
    got = ros.listen(topics.progress_topic("monitor"), qos=progress_qos())
    pub = ros.driver.create_publisher(String, topics.progress_topic("robot_0"), progress_qos())
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0 and
                          ros.driver.count_publishers(topics.progress_topic("monitor")) > 0, timeout=20)
    for t in (10.0, 25.0):
        report(ros, pub, "robot_0", t, sent=0, complete=t)
        if period == 0.0:
            assert ros.spin_until(lambda t=t: got and json.loads(got[-1])["time"] == t, timeout=20), got
    if period > 0:
        ros.spin(1.0)
        assert got == [] and live.watch.held_until() == 25.0  # held, but told only on a tick


def _odometry(ros, ns: str) -> list[tuple[float, float, float]]:
    got: list[tuple[float, float, float]] = []
    ros.driver.create_subscription(Odometry, f"{ns}/odom", lambda m: got.append(
        (stamp_s(m.header.stamp), m.pose.pose.position.x, m.twist.twist.linear.x)), 50)
    return got


def test_base_stepping_on_the_clock_sends_odometry_at_each_jump_and_shows_a_back_dated_goal(ros):
    """``step_on_clock`` with a 100 s tick (its timer never runs): /clock 5 gives odometry at 5 at rest; a goal
    stamped 2 (a departure the robot decided before the base's last report) starts at 2, so the base sends its
    pose at 5 again, 3 along the edge (before, nothing showed the move until time went on: at a stopped clock
    the robot never saw its base underway); /clock 30 gives the exact arrival at 22, then rest at 30."""
    base = ros.add(BaseSimNode(context=ros.context, node_name="base_0", parameter_overrides=[
        P("robot_id", 0), P("max_speed", 1.0), P("step_on_clock", True), P("tick", 100.0)]))
    odom = _odometry(ros, "/robot_0")
    pub_i = ros.publisher(topics.INSTANCE, latched_qos())
    goal = ros.driver.create_publisher(PoseStamped, "/robot_0/goal_pose", 10)
    assert ros.spin_until(lambda: goal.get_subscription_count() > 0 and pub_i.get_subscription_count() > 0, 20)
    pub_i.publish(wrap(InstanceMsg(document=instance_to_dict(square_instance()))))
    assert ros.spin_until(lambda: base.inst is not None, timeout=20)
    ros.publish_clock(5.0)
    assert ros.spin_until(lambda: odom and odom[-1][0] == 5.0, timeout=20), odom
    assert odom[-1][1] == 0.0 and odom[-1][2] == 0.0
    g = PoseStamped()
    g.header.frame_id = "map"
    g.header.stamp.sec = 2
    g.pose.position.x = 20.0  # vertex b, 20 along the edge
    goal.publish(g)
    assert ros.spin_until(lambda: base.goals == 1 and odom[-1][1] > 0, timeout=20), odom
    assert odom[-1][0] == 5.0 and odom[-1][1] == pytest.approx(3.0) and odom[-1][2] == pytest.approx(1.0)
    ros.publish_clock(30.0)
    assert ros.spin_until(lambda: odom[-1][0] == 30.0, timeout=20), odom
    assert [o[:2] for o in odom[-2:]] == [(pytest.approx(22.0), 20.0), (30.0, 20.0)]


def test_a_base_driving_robot_stepping_on_the_clock_reports_progress_at_each_odometry(ros):
    """The robot's progress follows its base's odometry (known_until): with ``step_on_clock`` and a 100 s
    tick it goes out when the odometry comes, not on a tick.  The base (driven by the test here) reports 12
    while the robot's time is 20: the robot's progress is 12 + odom_slack (1) at once."""
    inst = square_instance()
    robot, _ = add_base_robot(ros, 0, sim=False, step_on_clock=True, tick=100.0)
    progress = ros.listen(topics.progress_topic("robot_0"), qos=progress_qos())
    odom = ros.driver.create_publisher(Odometry, "/robot_0/odom", 50)
    ros.listen(topics.VISITS)
    keep = publish_world(ros, inst, [TimedWalk([0, 1, 2, 3], [0.0] * 4)])  # noqa: F841
    ros.driver.create_subscription(PoseStamped, "/robot_0/goal_pose", lambda m: None, 10)  # a goal reader
    assert ros.spin_until(lambda: robot.base.keeper is not None and odom.get_subscription_count() > 0, 20)

    def send(t: float, x: float) -> None:
        m = Odometry()
        m.header.frame_id = "odom"
        m.header.stamp.sec, m.header.stamp.nanosec = int(t), int(round((t - int(t)) * 1e9))
        m.pose.pose.position.x = x
        odom.publish(m)

    send(1e-9, 0.0)  # at the start vertex: the base is ready
    assert ros.spin_until(lambda: robot.base.ready, timeout=20)
    ros.publish_clock(20.0)
    assert ros.spin_until(lambda: robot.clock_seen == 20.0, timeout=20)
    last = json.loads(progress[-1])["time"] if progress else None
    send(12.0, 12.0)  # on the way to b (the goal went out at 0)
    assert ros.spin_until(lambda: progress and json.loads(progress[-1])["time"] == 13.0, timeout=20), \
        (last, progress[-3:])
