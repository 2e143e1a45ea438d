"""base_sim engine:=irsim: the robots' bases in one ir-sim world, driven over goal_pose / odom."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from rclpy.parameter import Parameter

from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json import topics
from persmon_msgs_json.ros import latched_qos, stream_qos, wrap
from persmon_planner.instance import instance_from_dict, instance_to_dict
from persmon_planner.latency.walks import TimedWalk
from persmon_planner.plans import walks_to_plan
from persmon_robot.base_sim_node import BaseSimNode
from persmon_robot.motion import WalkMotion
from persmon_robot.robot_node import RobotNode

RADIUS = 0.5


def P(name, value):
    return Parameter(name, value=value)


def square_instance():
    verts = [{"id": c, "x": x, "y": y, "latency": 200} for c, x, y in
             [("a", 0, 0), ("b", 20, 0), ("c", 20, 20), ("d", 0, 20)]]
    edges = [{"source": s, "target": t, "length": 20} for s, t in [("a", "b"), ("b", "c"), ("c", "d"), ("d", "a")]]
    return instance_from_dict({"name": "square", "vertices": verts, "edges": edges})


def test_missing_irsim_is_a_clear_error_naming_the_parameter(ros, monkeypatch):
    monkeypatch.setitem(sys.modules, "irsim", None)  # import irsim now raises ImportError
    with pytest.raises(ImportError, match=r"engine: 'irsim' needs the ir-sim package \(pip install ir-sim"):
        BaseSimNode(context=ros.context, node_name="base_x", parameter_overrides=[P("engine", "irsim")])


def test_bad_irsim_parameters_name_the_parameter(ros):
    pytest.importorskip("irsim", reason="ir-sim is not installed (pip install ir-sim; requirements-dev.txt has it)")
    with pytest.raises(ValueError, match="irsim_kinematics: one of diff, omni"):
        BaseSimNode(context=ros.context, node_name="base_y",
                    parameter_overrides=[P("engine", "irsim"), P("irsim_kinematics", "tank")])
    with pytest.raises(ValueError, match="engine: 'kinematic' or 'irsim'"):
        BaseSimNode(context=ros.context, node_name="base_z", parameter_overrides=[P("engine", "gazebo")])


def test_irsim_bases_reach_their_vertices_in_order_and_keep_the_schedule(ros):
    """Two robots, one base_sim process (robots:=2) with the ir-sim engine (diff drive, RVO):
    every vertex of each walk in the walk's order; each robot leaves at max(arrival, planned
    departure); the 20-unit edges take longer than 20 s (the base accelerates and turns at every
    corner) but not much longer; the odometry is ir-sim's (poses off the straight lines)."""
    pytest.importorskip("irsim", reason="ir-sim is not installed (pip install ir-sim; requirements-dev.txt has it)")
    inst = square_instance()
    walks = [TimedWalk([0, 1, 2, 3], [6.0] * 4), TimedWalk([2, 3, 0, 1], [6.0] * 4)]
    robots = [ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}", parameter_overrides=[
        P("robot_id", k), P("motion", "base"), P("initial_pose", True), P("arrival_radius", RADIUS)]))
        for k in range(2)]
    base = ros.add(BaseSimNode(context=ros.context, node_name="base_fleet", parameter_overrides=[
        P("engine", "irsim"), P("robots", 2), P("max_speed", 1.0), P("report_radius", RADIUS), P("seed", 3)]))
    visits = ros.listen(topics.VISITS, qos=stream_qos())
    pub_i = ros.publisher(topics.INSTANCE, latched_qos())
    pub_p = ros.publisher(topics.PLAN, latched_qos())
    ros.spin(0.2)
    pub_i.publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    pub_p.publish(wrap(walks_to_plan(inst, walks)))
    assert ros.spin_until(lambda: all(r.base.keeper is not None for r in robots) and base.fleet.world is not None,
                          timeout=20)
    ros.spin(0.3)
    horizon = 260.0
    ros.run_clock(horizon, dt=0.5)
    ros.spin_until(lambda: not any(r.outbox for r in robots), timeout=10)
    ros.spin(0.3)
    w = base.fleet.world
    assert w.n == 2 and base.rejected == 0 and base.fleet.goals[0] >= 8 and base.fleet.goals[1] >= 8
    for k, walk in enumerate(walks):
        got = [d for d in map(json.loads, visits) if d["robot"] == k]
        want = WalkMotion(inst, walk).visits(0.0, horizon + 100)
        n = len(got)
        assert n >= 8, (k, n)
        assert [inst.idx(g["vertex"]) for g in got] == want.vertex[:n].tolist(), k
        arr = np.array([g["arrive"] for g in got])
        dep = np.array([g["depart"] for g in got])
        assert np.allclose(dep, np.maximum(arr, want.depart[:n]), atol=1e-6)  # schedule keeping
        trav = arr[1:] - dep[:-1]
        assert trav.min() > 20.0 - RADIUS and trav.max() < 20.0 + 8.0, trav
        assert trav.mean() > 20.0, trav  # acceleration and the turn at each corner cost time
    # the base really is ir-sim's: it sits within the tolerance of a corner or is on its way
    x, y, _ = w.pose(0)
    assert -1.0 <= x <= 21.0 and -1.0 <= y <= 21.0


def test_scenario_with_irsim_runs_one_base_sim_for_all_robots():
    from persmon_planner.scenario import patrol_nodes

    specs = patrol_nodes(robots=3, motion="base", base_params={"engine": "irsim", "speed_cv": 0.1})
    bases = [s for s in specs if s.executable == "base_sim"]
    assert len(bases) == 1 and bases[0].namespace == "" and bases[0].parameters["robots"] == 3
    assert bases[0].parameters["engine"] == "irsim" and bases[0].parameters["speed_cv"] == 0.1
    robots = [s for s in specs if s.executable == "robot"]
    assert [s.namespace for s in robots] == ["robot_0", "robot_1", "robot_2"]
    clock = next(s for s in specs if s.executable == "clock")
    assert clock.parameters["wait_for"] == len(specs) - 1  # every node but the clock listens to /clock
    kin = patrol_nodes(robots=3, motion="base", base_params={"speed_cv": 0.1})
    assert sum(s.executable == "base_sim" for s in kin) == 3
    assert next(s for s in kin if s.executable == "clock").parameters["wait_for"] == len(kin) - 1


@pytest.mark.parametrize("await_goal", [0.0, 30.0])
def test_await_goal_holds_the_world_at_an_arrival_until_the_next_goal(ros, await_goal):
    """``await_goal`` (reactive plans): the world does not step past its start, nor past an arrival, until
    the robot's next goal comes, however far the clock runs; then it goes on from there, so the robot's
    wait for its decision costs no sim time.  Off (0), the world follows the clock and the robot stands
    at its vertex meanwhile."""
    pytest.importorskip("irsim", reason="ir-sim is not installed (pip install ir-sim; requirements-dev.txt has it)")
    from geometry_msgs.msg import PoseStamped

    base = ros.add(BaseSimNode(context=ros.context, node_name="base_fleet", parameter_overrides=[
        P("engine", "irsim"), P("robots", 1), P("max_speed", 1.0), P("await_goal", await_goal),
        P("start_vertex", "a")]))
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(
        square_instance()))))
    goal_pub = ros.driver.create_publisher(PoseStamped, "/robot_0/goal_pose", 10)
    assert ros.spin_until(lambda: base.fleet.world is not None, timeout=20)
    w = base.fleet.world

    def send(x, y):
        m = PoseStamped()
        m.header.frame_id = "map"
        m.pose.position.x, m.pose.position.y = float(x), float(y)
        m.pose.orientation.w = 1.0
        n = base.fleet.goals[0]
        goal_pub.publish(m)
        assert ros.spin_until(lambda: base.fleet.goals[0] > n, timeout=10)

    ros.run_clock(10.0, dt=5.0)
    assert w.t == (0.0 if await_goal else pytest.approx(10.0))  # waiting for its first goal
    send(20, 0)
    ros.run_clock(100.0, dt=5.0)
    if await_goal:  # stopped at the arrival, 20 units at most 1 unit/s plus accelerating
        assert w.goal[0] is None and 20.0 <= w.t <= 30.0, w.t
    else:
        assert w.t == pytest.approx(100.0)
    t_arrived = w.t
    send(20, 20)
    ros.run_clock(200.0, dt=5.0)
    assert w.goal[0] is None and w.pose(0)[:2] == pytest.approx((20, 20), abs=0.1)
    if await_goal:  # the second leg started where the first ended, not at the clock's 100
        assert t_arrived + 20.0 <= w.t <= t_arrived + 30.0, (t_arrived, w.t)
    else:
        assert w.t == pytest.approx(200.0)
