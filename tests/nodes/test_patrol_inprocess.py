"""Planner, robots and monitor in one executor; the test publishes /clock itself."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from reference import timed_walks as ref

from persmon_msgs_json import LatencyReport, Plan, topics
from persmon_planner.instance import load_instance, save_instance
from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_robot.robot_node import RobotNode

from .rostest import visits_drained


def P(name, value):
    return Parameter(name, value=value)


def start_patrol(ros, instance: str, algorithm: str, robots: int, report_period: float = 50.0, visit_batch: int = 1):
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[
        P("instance", instance), P("algorithm", algorithm), P("robots", robots)]))
    assert planner.plan is not None, "planner published no plan"
    n_robots = len(planner.plan.robots)
    for k in range(n_robots):
        ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}", parameter_overrides=[
            P("robot_id", k), P("visit_batch", visit_batch)]))
    # the clock jumps far ahead of the visits on purpose: no loss detection here
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[
        P("report_period", report_period), P("loss_timeout", 1e9)]))
    assert ros.spin_until(lambda: monitor.plan is not None and monitor.inst is not None)
    return planner, monitor


@pytest.mark.parametrize("algorithm, visit_batch", [("tsp-spacing", 1), ("orienteering-greedy", 1),
                                                    ("tsp-spacing", 20)])
def test_monitor_max_latency_equals_offline_evaluation(ros, tmp_path, algorithm, visit_batch):
    inst = draw_latency_constraints(random_knn_instance(10, seed=11, size=40), seed=5)
    path = tmp_path / "inst.json"
    save_instance(inst, path)
    reports = ros.listen(topics.LATENCY)
    planner, monitor = start_patrol(ros, str(path), algorithm, 0, visit_batch=visit_batch)
    plan = planner.plan
    doc = json.loads(path.read_text())
    # the reference: the plan as it went over the wire, simulated event by event (no library code)
    truth = ref.latency(doc, ref.robots_from_plan(plan.to_dict()), ref.library_tie(inst))
    g = ref.Graph(doc, ref.library_tie(inst))
    periods = [ref.period(g, r) for r in ref.robots_from_plan(plan.to_dict())]
    H = float(ref.common_period(periods))
    horizon = 2 * H + float(max(periods)) + 1
    robots = [n for n in ros.nodes if isinstance(n, RobotNode)]
    ros.run_clock(horizon, dt=horizon / 60,  # deliberately coarse clock ticks
                  settle=visits_drained(robots, monitor))
    assert ros.spin_until(lambda: all(r.t_done >= horizon and not r.outbox for r in robots)
                          and len(monitor.tracker) == sum(r.sent for r in robots), timeout=60), (
        len(monitor.tracker), [(r.sent, len(r.outbox), r.t_done) for r in robots])
    rep = monitor.report(ros.t)
    got = {str(v.vertex): v.maximum for v in rep.vertices}
    for vid, exp in truth.items():
        assert got[str(vid)] == pytest.approx(ref.as_float(exp), abs=1e-6), vid
    assert all(exp <= g.latency[g.pos[vid]] for vid, exp in truth.items() if g.latency[g.pos[vid]] is not None)
    assert rep.violations == [], [
        (v.vertex, v.current, v.constraint, v.maximum) for v in rep.vertices if v.vertex in rep.violations]
    assert reports, "monitor published no latency report"
    LatencyReport.from_json(reports[-1])  # what it publishes is valid


def test_late_joiner_gets_plan_and_instance(ros):
    ros.add(PlannerNode(context=ros.context))
    ros.spin(0.2)
    got = ros.listen(topics.PLAN, qos=__import__("persmon_msgs_json.ros", fromlist=["x"]).latched_qos())
    assert ros.spin_until(lambda: len(got) == 1)
    plan = Plan.from_json(got[0])
    assert plan.kind == "walks" and len(plan.robots) >= 1


def test_invalid_instance_publishes_nothing(ros, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"vertices": [{"id": 0}], "edges": [{"source": 0, "target": 9, "length": 1}]}))
    node = ros.add(PlannerNode(context=ros.context, parameter_overrides=[P("instance", str(bad))]))
    from persmon_msgs_json.ros import latched_qos

    got = ros.listen(topics.PLAN, qos=latched_qos())
    ros.spin(0.5)
    assert node.plan is None and got == []


@pytest.mark.parametrize("visit_batch", [1, 8])
def test_robot_visits_are_exact_under_coarse_clock(ros, visit_batch):
    """Visits from one robot equal the schedule of its walk, whatever the clock step; with
    ``visit_batch`` > 1 the visits of one tick travel in one ``visits`` message."""
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[P("robots", 3)]))
    robot = ros.add(RobotNode(context=ros.context, parameter_overrides=[P("robot_id", 1),
                                                                         P("visit_batch", visit_batch)]))
    msgs = ros.listen(topics.VISITS)

    def expanded():
        out = []
        for m in map(json.loads, msgs):
            assert m["type"] == ("visits" if "visits" in m else "visit")
            out += [dict(e, robot=m["robot"]) for e in m["visits"]] if m["type"] == "visits" else [m]
        return out

    ros.spin_until(lambda: robot.segments != [])
    ros.run_clock(200.0, dt=37.3)
    assert ros.spin_until(lambda: robot.t_done >= 200.0 and not robot.outbox and len(expanded()) == robot.sent)
    batches = [len(json.loads(m).get("visits", [None])) for m in msgs]
    assert max(batches) <= visit_batch
    if visit_batch > 1:
        assert max(batches) > 1 and len(msgs) < robot.sent  # fewer messages than visits
    doc = json.loads(Path(planner.instance_path).read_text())
    mine = [r for r in ref.robots_from_plan(planner.plan.to_dict()) if r.name == 1]
    inst = load_instance(planner.instance_path)
    run = ref.simulate(ref.Graph(doc, ref.library_tie(inst)), mine, 0, 200)  # the reference robot, moved edge by edge
    got = expanded()
    assert [str(g["vertex"]) for g in got] == [str(doc["vertices"][v]["id"]) for _, v, _, _ in run.visits]
    assert np.allclose([(g["arrive"], g["depart"]) for g in got], [(float(a), float(d)) for *_, a, d in run.visits])
    assert all(g["robot"] == 1 for g in got)


def test_robot_stepping_on_the_clock_answers_a_jump_before_its_timer(ros, tmp_path):
    """``step_on_clock``: a robot whose timer would fire only after 30 wall s publishes its visits up to a
    /clock jump as soon as the jump arrives, and they are exactly the plan's visits up to then."""
    inst = draw_latency_constraints(random_knn_instance(8, seed=3, size=40), seed=3)
    path = tmp_path / "inst.json"
    save_instance(inst, path)
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[
        P("instance", str(path)), P("algorithm", "tsp-spacing"), P("robots", 0)]))
    assert planner.plan is not None and len(planner.plan.robots) >= 1
    robot = ros.add(RobotNode(context=ros.context, node_name="robot_0", parameter_overrides=[
        P("robot_id", 0), P("tick", 30.0), P("step_on_clock", True), P("visit_batch", 50)]))
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[P("loss_timeout", 1e9)]))
    assert ros.spin_until(lambda: monitor.plan is not None and bool(robot.segments), timeout=20)
    ros.spin(0.2)
    t_jump = 500.0
    t0 = __import__("time").monotonic()
    ros.publish_clock(t_jump)
    assert ros.spin_until(lambda: robot.t_done >= t_jump and len(monitor.tracker) == robot.sent > 0, timeout=10)
    assert __import__("time").monotonic() - t0 < 10  # well before the 30 s timer
    # every visit of the robot's schedule up to the jump went out (the walk semantics are tested above
    # against the reference; here: nothing is held back for the timer)
    b = robot.segments[-1][1].visits(0.0, t_jump)
    assert sorted(monitor.tracker.arrive) == pytest.approx(sorted(b.arrive.tolist()), abs=1e-9)
    longest_hold = max(planner.plan.robots[0].holds or [0])
    assert len(b.arrive) > 5 and max(b.arrive) > t_jump - inst.distance.max() - longest_hold - 1e-9


def test_lockstep_scenario_counts_every_clock_subscription_it_waits_for():
    """``patrol_nodes``: ideal-motion walk robots step on the clock, lockstep or free (two /clock
    subscriptions each: rclpy's time source and their own), so the clock waits for one more per robot;
    Markov robots and robots driving bases on a free clock keep one.  On a lockstep clock kinematic bases and
    their robots both step on it (one more each), and the monitor reports progress as soon as it moves."""
    from persmon_planner.scenario import patrol_nodes

    lock = patrol_nodes(robots=3, pace="lockstep", window=1000.0, viz=False)
    robots = [s for s in lock if s.executable == "robot"]
    assert all(s.parameters["step_on_clock"] and s.parameters["tick"] == 0.25 for s in robots)
    clock = next(s for s in lock if s.executable == "clock")
    assert clock.parameters["wait_for"] == (len(lock) - 1) + len(robots)
    free = patrol_nodes(robots=3, viz=False)
    assert all(s.parameters["step_on_clock"] and s.parameters["tick"] == 0.25 for s in free if s.executable == "robot")
    assert next(s for s in free if s.executable == "clock").parameters["wait_for"] == len(free) - 1 + 3
    base = patrol_nodes(robots=3, viz=False, motion="base")
    assert not any(s.parameters.get("step_on_clock") for s in base if s.executable in ("robot", "base_sim"))
    assert next(s for s in base if s.executable == "clock").parameters["wait_for"] == len(base) - 1
    assert "progress_period" not in next(s for s in base if s.executable == "monitor").parameters
    base_lock = patrol_nodes(robots=3, viz=False, motion="base", pace="lockstep", window=5.0, speed=0.0)
    stepping = [s for s in base_lock if s.executable in ("robot", "base_sim")]
    assert len(stepping) == 6 and all(s.parameters["step_on_clock"] and s.parameters["tick"] == 0.25
                                      for s in stepping)
    assert next(s for s in base_lock if s.executable == "clock").parameters["wait_for"] == len(base_lock) - 1 + 6
    # at full speed the monitor reports as its input moves it and ticks as on a free clock; at a capped speed
    # (the clock steps on its timer only) it ticks at its default 50 Hz and reports on the tick
    mon = next(s for s in base_lock if s.executable == "monitor").parameters
    assert mon["progress_period"] == 0.0 and mon["tick"] == 0.1
    assert not {"progress_period", "tick"} & set(next(s for s in lock if s.executable == "monitor").parameters)
    # one ir-sim world for every robot steps on its own timer; its robots step on the clock and the odometry
    irs = patrol_nodes(robots=3, viz=False, motion="base", pace="lockstep", base_params={"engine": "irsim"})
    assert all(s.parameters["step_on_clock"] for s in irs if s.executable == "robot")
    assert not next(s for s in irs if s.executable == "base_sim").parameters.get("step_on_clock")
    assert next(s for s in irs if s.executable == "clock").parameters["wait_for"] == len(irs) - 1 + 3
    base_markov = patrol_nodes(robots=3, kind="markov", viz=False, motion="base", pace="lockstep")
    assert not any(s.parameters.get("step_on_clock") for s in base_markov)
    markov = patrol_nodes(robots=3, kind="markov", pace="lockstep", viz=False)
    assert not any(s.parameters.get("step_on_clock") for s in markov if s.executable == "robot")
    # /clock rates (scenario.py): walks 25 Hz lockstep and 10 free; Markov teams 50 and 20
    rate = {name: next(s for s in specs if s.executable == "clock").parameters["rate"]
            for name, specs in (("lock", lock), ("free", free), ("markov", markov),
                                ("markov-free", patrol_nodes(robots=3, kind="markov", viz=False)))}
    assert rate == {"lock": 25.0, "free": 10.0, "markov": 50.0, "markov-free": 20.0}
    assert next(s for s in markov if s.executable == "clock").parameters["wait_for"] == len(markov) - 1
    monitor = next(s for s in lock if s.executable == "monitor")
    assert monitor.parameters["write_period"] == 5.0
