"""motion:=base: robots drive base_sim bases through goal_pose/odom, keep their schedule, and survive bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter

from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json import topics
from persmon_msgs_json.ros import latched_qos, stream_qos, wrap
from persmon_planner.instance import instance_from_dict, instance_to_dict, save_instance
from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance
from persmon_planner.latency.walks import TimedWalk, _common_period, expand
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_planner.plans import evaluate_walk_plan, plan_to_walks, walks_to_plan
from persmon_robot.base_sim_node import BaseSimNode
from persmon_robot.motion import WalkMotion
from persmon_robot.robot_node import RobotNode

from .rostest import visits_drained

RADIUS, SPEED = 0.5, 1.0


def P(name, value):
    return Parameter(name, value=value)


def add_base_robot(ros, k, *, cv=0.0, seed=None, sim=True, **extra):
    robot = ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}", parameter_overrides=[
        P("robot_id", k), P("motion", "base"), P("initial_pose", True), P("arrival_radius", RADIUS),
        *[P(a, b) for a, b in extra.items()]]))
    base = None
    if sim:
        base = ros.add(BaseSimNode(context=ros.context, node_name=f"base_{k}", parameter_overrides=[
            P("robot_id", k), P("speed_cv", cv), P("max_speed", SPEED), P("seed", k if seed is None else seed)]))
    return robot, base


def robot_visits(buf, k):
    return [d for d in map(json.loads, buf) if d["robot"] == k]


@pytest.mark.parametrize("algorithm,robots", [("tsp-spacing", 3)])
def test_base_robots_reach_their_walks_in_order_and_match_evaluate(ros, tmp_path, algorithm, robots):
    """speed_cv 0: every vertex of each walk in order (the second robot starts mid-edge); observed
    max latency = persmon evaluate's within arrival_radius / max_speed."""
    inst = draw_latency_constraints(random_knn_instance(9, seed=11, size=40), seed=5)
    path = tmp_path / "inst.json"
    save_instance(inst, path)
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[
        P("instance", str(path)), P("algorithm", algorithm), P("robots", robots)]))
    plan = planner.plan
    bases, robots = [], []
    for k in range(len(plan.robots)):
        r, b = add_base_robot(ros, k)
        robots.append(r)
        bases.append(b)
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[P("report_period", 50.0),
                                                                         P("loss_timeout", 1e9)]))
    visits = ros.listen(topics.VISITS, qos=stream_qos())
    assert ros.spin_until(lambda: monitor.plan is not None and all(r.base.keeper is not None for r in robots)
                          and all(b.inst is not None for b in bases), timeout=30)
    ros.spin(0.3)  # initial poses reach the bases
    walks = plan_to_walks(inst, plan)
    periods = [expand(inst, w).period for w in walks.values()]
    horizon = 2 * _common_period(periods) + max(periods) + 1
    ros.run_clock(horizon, dt=1.0, settle=visits_drained(robots, monitor))
    assert ros.spin_until(lambda: len(monitor.tracker) == sum(r.sent for r in robots), timeout=30)
    for k, w in walks.items():
        got = robot_visits(visits, k)
        want = WalkMotion(inst, w).visits(0.0, horizon)
        n = len(got)
        assert n >= len(want.vertex) - 2, (k, n, len(want.vertex))
        assert [inst.idx(g["vertex"]) for g in got] == want.vertex[:n].tolist(), k
        assert np.allclose([g["arrive"] for g in got], want.arrive[:n], atol=RADIUS / SPEED + 1e-6)
        assert np.allclose([g["depart"] for g in got], want.depart[:n], atol=RADIUS / SPEED + 1e-6)
    rep = monitor.report(ros.t)
    offline = evaluate_walk_plan(inst, plan)
    got = {str(v.vertex): v.maximum for v in rep.vertices}
    for vid, pred in offline["latency"].items():
        assert got[vid] == pytest.approx(pred, abs=RADIUS / SPEED + 1e-6), vid
    assert all(b.goals > 10 for b in bases) and all(b.rejected == 0 for b in bases)


def square_instance():
    verts = [{"id": c, "x": x, "y": y, "latency": 200} for c, x, y in
             [("a", 0, 0), ("b", 20, 0), ("c", 20, 20), ("d", 0, 20)]]
    edges = [{"source": s, "target": t, "length": 20} for s, t in [("a", "b"), ("b", "c"), ("c", "d"), ("d", "a")]]
    return instance_from_dict({"name": "square", "vertices": verts, "edges": edges})


def publish_world(ros, inst, walks):
    pub_i = ros.publisher(topics.INSTANCE, latched_qos())
    pub_p = ros.publisher(topics.PLAN, latched_qos())
    ros.spin(0.2)
    pub_i.publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    pub_p.publish(wrap(walks_to_plan(inst, walks)))
    return pub_i, pub_p


def test_noisy_base_early_waits_late_catches_up(ros):
    inst = square_instance()
    walk = TimedWalk([0, 1, 2, 3], [6.0, 6.0, 6.0, 6.0])  # 6 s of slack at every vertex
    robot, base = add_base_robot(ros, 0, cv=0.3, seed=4)
    visits = ros.listen(topics.VISITS, qos=stream_qos())
    keep = publish_world(ros, inst, [walk])  # noqa: F841 - the publishers must outlive the test
    assert ros.spin_until(lambda: robot.base.keeper is not None and base.inst is not None, timeout=20)
    ros.spin(0.3)
    ros.run_clock(900.0, dt=3.0)
    ros.spin_until(lambda: not robot.outbox, timeout=10)
    ros.spin(0.3)
    got = robot_visits(visits, 0)
    want = WalkMotion(inst, walk).visits(0.0, 1000.0)
    n = len(got)
    assert n >= 25
    assert [inst.idx(g["vertex"]) for g in got] == want.vertex[:n].tolist()
    arr = np.array([g["arrive"] for g in got])
    dep = np.array([g["depart"] for g in got])
    pa, pd = want.arrive[:n], want.depart[:n]
    assert np.allclose(dep, np.maximum(arr, pd))  # the rule itself
    early = arr < pa - 1.0
    late = arr > pd + 1e-6
    assert early.sum() >= 3 and late.sum() >= 3, (early.sum(), late.sum())
    assert np.allclose(dep[early], pd[early])  # an early robot waits for its planned departure
    assert np.allclose(dep[late], arr[late])  # a late one leaves at once
    # ... and catches up: after a late visit a later one is back on schedule
    caught = [i for i in np.nonzero(late)[0] if any(arr[j] <= pd[j] for j in range(i + 1, n))]
    assert caught, "no late visit was followed by one on schedule"
    # the noise is there: traversal times vary around the nominal 20
    trav = arr[1:] - dep[:-1]
    assert trav.std() > 2.0 and abs(trav.mean() - 20.0) < 4.0
    # the heartbeats report lateness
    beats = ros.listen(topics.STATUS, qos=stream_qos())
    ros.run_clock(960.0, dt=3.0)

    def alive() -> list[dict]:
        return [json.loads(b) for b in beats if json.loads(b)["event"] == "alive"]

    # a robot beats at most every heartbeat_wall (0.5) wall s: a fast machine ran these 60 sim s in less (and the
    # new reader may not have been matched yet), so wait for a beat instead of a fixed 0.3 s
    assert ros.spin_until(lambda: bool(alive()), timeout=10), beats
    assert all("lateness" in a["data"] and a["data"]["lateness"] >= 0 for a in alive())


def test_bad_odometry_far_goal_and_a_silent_base(ros):
    inst = square_instance()
    walk = TimedWalk([0, 1, 2, 3], [0.0] * 4)
    r0, b0 = add_base_robot(ros, 0)
    r1, _ = add_base_robot(ros, 1, sim=False, stall_timeout=30.0)  # nobody drives robot 1's base
    status = ros.listen(topics.STATUS, qos=stream_qos())
    visits = ros.listen(topics.VISITS, qos=stream_qos())  # a reader: robots hold their visits while none is matched
    keep = publish_world(ros, inst, [walk, TimedWalk([2, 3, 0, 1], [0.0] * 4)])  # noqa: F841
    assert ros.spin_until(lambda: r0.base.keeper is not None and r1.base.keeper is not None
                          and b0.inst is not None, timeout=20)
    odom = ros.driver.create_publisher(Odometry, "/robot_0/odom", 10)
    goal = ros.driver.create_publisher(PoseStamped, "/robot_0/goal_pose", 10)
    ros.spin(0.3)
    ros.run_clock(10.0, dt=2.0)
    bad = Odometry()
    bad.pose.pose.position.x = math.nan
    bad.pose.pose.position.y = math.inf
    odom.publish(bad)
    far = PoseStamped()
    far.header.frame_id = "map"
    far.pose.position.x, far.pose.position.y = 1e6, -3.0
    goal.publish(far)
    nan_goal = PoseStamped()
    nan_goal.header.frame_id = "map"
    nan_goal.pose.position.x = math.nan
    goal.publish(nan_goal)
    ros.spin(0.3)
    ros.run_clock(80.0, dt=2.0)
    ros.spin(0.3)
    ev = [json.loads(s) for s in status]
    kinds = {(e["event"], e["data"].get("robot")) for e in ev}
    assert ("bad_odom", 0) in kinds
    assert sum(e["event"] == "base_goal_rejected" for e in ev) == 2
    assert ("stalled", 1) in kinds
    st = next(e for e in ev if e["event"] == "stalled")
    assert st["data"]["reason"] == "no odometry" and st["time"] >= 30.0
    assert not any(e["event"] == "stalled" and e["data"]["robot"] == 0 for e in ev)  # robot 0 is fine
    assert b0.rejected == 2 and r0.sent >= 3 and len(visits) >= 3  # robot 0 kept going


def test_a_stale_initial_pose_does_not_stop_the_goal_being_followed(ros):
    """An initial pose sent before a goal can be delivered after it (two topics, no order between them;
    under load a base took robot 0's first goal, then its initial pose, and stood still for good):
    base_sim ignores an initial pose stamped before the goal it follows."""
    from geometry_msgs.msg import PoseWithCovarianceStamped

    inst = square_instance()
    base = ros.add(BaseSimNode(context=ros.context, node_name="base_0", parameter_overrides=[
        P("robot_id", 0), P("max_speed", SPEED)]))
    pub_i = ros.publisher(topics.INSTANCE, latched_qos())
    init = ros.driver.create_publisher(PoseWithCovarianceStamped, "/robot_0/initialpose", 10)
    goal = ros.driver.create_publisher(PoseStamped, "/robot_0/goal_pose", 10)
    ros.spin(0.3)
    pub_i.publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    assert ros.spin_until(lambda: base.inst is not None, timeout=20)
    pose = PoseWithCovarianceStamped()  # at vertex a, stamped 0 as the robot node stamps plan 0's start
    pose.header.frame_id = "map"
    pose.pose.pose.orientation.w = 1.0
    init.publish(pose)
    assert ros.spin_until(lambda: base.placed, timeout=10)
    g = PoseStamped()
    g.header.frame_id = "map"
    g.header.stamp.nanosec = 1  # the robot's departure at t=0 (stamp 0 would mean "now")
    g.pose.position.x = 20.0  # vertex b
    goal.publish(g)
    assert ros.spin_until(lambda: base.goals == 1, timeout=10)
    init.publish(pose)  # the stale copy, after the goal
    ros.spin(0.3)
    ros.run_clock(30.0, dt=1.0)
    assert base.trav is None and np.allclose(base.pos, [20.0, 0.0]), base.pos  # it went on to b
    assert base.rest_since == pytest.approx(20.0)  # in the 20 s the edge takes, from the goal's stamp


def test_an_initial_pose_before_the_instance_is_placed_on_its_edge(ros):
    """The robot's initial pose can reach the base before the latched instance (seen in CI: a ros-engine run's
    first move then took another time than the sim engine's).  Placed mid-edge a -> b, whose length (40) is
    twice its drawn distance (20), the move on to b takes half the edge's length, not the straight line."""
    from geometry_msgs.msg import PoseWithCovarianceStamped

    verts = [{"id": c, "x": x, "y": y, "latency": 400} for c, x, y in [("a", 0, 0), ("b", 20, 0), ("c", 10, 10)]]
    edges = [{"source": s, "target": t, "length": 40} for s, t in [("a", "b"), ("b", "c"), ("c", "a")]]
    inst = instance_from_dict({"name": "long-edges", "vertices": verts, "edges": edges})
    base = ros.add(BaseSimNode(context=ros.context, node_name="base_0", parameter_overrides=[
        P("robot_id", 0), P("max_speed", SPEED)]))
    init = ros.driver.create_publisher(PoseWithCovarianceStamped, "/robot_0/initialpose", 10)
    goal = ros.driver.create_publisher(PoseStamped, "/robot_0/goal_pose", 10)
    pub_i = ros.publisher(topics.INSTANCE, latched_qos())
    assert ros.spin_until(lambda: init.get_subscription_count() > 0, timeout=20)
    pose = PoseWithCovarianceStamped()  # half-way from a to b, heading to b (+x)
    pose.header.frame_id = "map"
    pose.pose.pose.position.x = 10.0
    pose.pose.pose.orientation.w = 1.0
    init.publish(pose)
    ros.spin(0.5)  # delivered, before the instance
    pub_i.publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    assert ros.spin_until(lambda: base.placed, timeout=20)
    assert np.allclose(base.pos, [10.0, 0.0])
    g = PoseStamped()
    g.header.frame_id = "map"
    g.header.stamp.nanosec = 1
    g.pose.position.x = 20.0  # vertex b
    goal.publish(g)
    assert ros.spin_until(lambda: base.goals == 1, timeout=10)
    assert base.trav.t_end == pytest.approx(20.0)  # 40 * 10 / 20 at unit speed (the straight line: 10)
