"""Reactive plans on the nodes in one executor: planner, robots and monitor; the test drives /clock.

What a robot hears of its team goes through its comm model on receipt: with ``comm_loss`` 1 it
hears nothing, with 0 everything the others sent (counted on the wire by the test).
"""

from __future__ import annotations

import json

import pytest
from rclpy.parameter import Parameter

from persmon_msgs_json import Plan, TeamMsg, topics
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_robot.robot_node import RobotNode

from .rostest import visits_drained


def P(name, value):
    return Parameter(name, value=value)


def start(ros, graph: str, algorithm: str, losses: list[float]):
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[
        P("instance", graph), P("algorithm", algorithm), P("robots", len(losses))]))
    assert planner.plan is not None and planner.plan.kind == "reactive", "planner published no reactive plan"
    robots = [ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}", parameter_overrides=[
        P("robot_id", k), P("comm_loss", float(loss)), P("visit_batch", 1)])) for k, loss in enumerate(losses)]
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[
        P("report_period", 100.0), P("loss_timeout", 1e9)]))
    assert ros.spin_until(lambda: monitor.plan is not None and monitor.inst is not None
                          and all(r.reactive.active for r in robots))
    return planner, robots, monitor


def test_comm_loss_one_hears_nothing_zero_hears_everything(ros, bench_maps):
    wire = ros.listen(topics.TEAM, qos=__import__("persmon_msgs_json.ros", fromlist=["x"]).stream_qos())
    planner, robots, monitor = start(ros, str(bench_maps / "grid.graph"), "cr", [0.0, 0.0, 1.0])
    ros.run_clock(1500.0, dt=25.0, settle=visits_drained(robots, monitor))
    sent = {}
    for doc in wire:
        m = TeamMsg.from_json(doc)
        sent[m.sender] = sent.get(m.sender, 0) + 1
    assert all(sent.get(k, 0) > 5 for k in range(3)), sent
    for k, r in enumerate(robots):
        st = r.reactive.agent.stats()
        others = sum(n for s, n in sent.items() if s != k)
        assert st["received"] == others, (k, st, sent)  # every message of the others reached the node
        if k == 2:
            assert st["dropped"] == others and st["delivered"] == 0 and st["queued"] == 0, st
            assert r.reactive.agent.strategy.visits_heard == 0
        else:
            assert st["dropped"] == 0 and st["delivered"] + st["queued"] == others, st
            assert r.reactive.agent.strategy.visits_heard == st["delivered"]  # every one was a visit (cr)
    # the monitor got every visit (measurement is not filtered) and its idleness block is there
    s = monitor.summary(ros.t, final=True)
    assert s["visits"] == sum(r.sent for r in robots) > 0
    assert s["idleness"]["intervals"] > 0 and s["interferences"]["count"] is not None
    assert Plan.from_json(json.dumps(s["plan"])).kind == "reactive"


@pytest.mark.parametrize("algorithm", ["cr"])
def test_reactive_robot_moves_along_edges_at_unit_speed(ros, bench_maps, algorithm):
    """Every robot's consecutive visits are neighbours, the time between them the edge's length."""
    planner, robots, monitor = start(ros, str(bench_maps / "grid.graph"), algorithm, [0.0, 0.0])
    ros.run_clock(1200.0, dt=40.0, settle=visits_drained(robots, monitor))
    tr = monitor.tracker
    L = monitor.inst.length_matrix
    for rid in range(2):
        seq = sorted((a, v) for v, a, r in zip(tr.vertex, tr.arrive, tr.robot) if r == rid)
        assert len(seq) > 5
        assert seq[0] == (0.0, monitor.inst.idx(planner.plan.robots[rid].start))
        for (a0, u), (a1, w) in zip(seq, seq[1:]):
            assert a1 - a0 == pytest.approx(L[u, w]), (u, w)
