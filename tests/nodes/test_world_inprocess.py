"""The world node: answers visits with the events active there (the robots' simulated sensor), publishes
the ground truth on /persmon/truth/events, changes the truth on request, judges attacks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rclpy.parameter import Parameter

from persmon_msgs_json import DetectionReport, Status, TruthEvents, Visit, topics
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos, wrap
from persmon_planner.instance import instance_to_dict
from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.nodes.world_node import WorldNode
from persmon_planner.plans import markov_to_plan
from persmon_planner.replan import region_policies


def P(name, value):
    return Parameter(name, value=value)


def test_world_senses_for_the_robots_and_publishes_the_truth(ros):
    inst = random_stochastic_instance(6, seed=4, size=60)
    world = ros.add(WorldNode(context=ros.context, parameter_overrides=[
        P("event_rate", 0.5), P("event_seed", 2), P("truth_period", 10.0)]))
    sensed = [ros.listen(topics.sensed(k), qos=stream_qos()) for k in (0, 1)]
    truth = ros.listen(topics.TRUTH_EVENTS, qos=stream_qos())
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(markov_to_plan(inst, region_policies(inst, 2))))
    assert ros.spin_until(lambda: world.events is not None)
    visits = ros.publisher(topics.VISITS, stream_qos())
    rng = np.random.default_rng(0)
    sent = []
    for t in np.arange(10.0, 400.0, 10.0):
        ros.step(float(t))
        for k in (0, 1):
            v = Visit(robot=k, vertex=inst.ids[int(rng.integers(inst.n))], arrive=float(t) - 3.0, depart=float(t))
            sent.append(v)
            visits.publish(wrap(v))
        assert ros.quiesce()
    ros.step(410.0)
    assert ros.spin_until(lambda: len(world.visits) == len(sent) and sum(map(len, sensed)) == world.sensed)
    assert ros.quiesce()
    # independent check: every event of the truth, scanned for each visit's arrival
    evs = [e for m in truth for e in TruthEvents.from_json(m).events]
    assert evs and [e.id for e in evs] == list(range(len(evs)))  # ids in order, each once
    for k in (0, 1):
        got = sorted((r.vertex, r.time, e) for r in map(DetectionReport.from_json, sensed[k]) for e in r.events)
        want = sorted((v.vertex, v.arrive, e.id) for v in sent if v.robot == k for e in evs
                      if e.vertex == v.vertex and e.start <= v.arrive <= e.start + e.duration)
        assert got == want
    assert world.sensed > 20
    # truth windows tile the time line
    wins = [(m.since, m.time) for m in map(TruthEvents.from_json, truth)]
    assert all(b[0] == a[1] for a, b in zip(wins, wins[1:]))


def test_truth_changes_by_parameter_and_schedule(ros):
    inst = random_stochastic_instance(6, seed=4, size=60)
    world = ros.add(WorldNode(context=ros.context, parameter_overrides=[
        P("change_at", 200.0), P("change_psi_factor", 3.0), P("change_duration_factor", 2.0), P("truth_period", 10.0)]))
    truth = ros.listen(topics.TRUTH_EVENTS, qos=stream_qos())
    early = world.set_parameters([P("true_psi", [1.0] * inst.n)])[0]
    assert not early.successful and "no Markov plan" in early.reason
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(markov_to_plan(inst, region_policies(inst, 2))))
    assert ros.spin_until(lambda: world.events is not None)
    ros.run_clock(150.0, dt=10.0)
    assert np.allclose(world.events.model.psi, inst.psi)
    ros.run_clock(300.0, dt=10.0)
    assert np.allclose(world.events.model.psi, 3.0 * inst.psi) and world.change_at == 0.0
    assert ros.spin_until(lambda: truth and TruthEvents.from_json(truth[-1]).psi)
    last = TruthEvents.from_json(truth[-1])  # the truth in force travels with the events
    assert [last.psi[str(v)] for v in inst.ids] == pytest.approx(3.0 * inst.psi)
    assert set(last.duration_scale.values()) == {2.0}
    assert not TruthEvents.from_json(truth[0]).psi  # before the change: the instance's
    assert [d.support_max for d in world.events.model.durations] == [2.0 * d.support_max for d in inst.durations]
    res = world.set_parameters([P("true_psi", [0.5] * inst.n)])[0]
    assert res.successful and np.allclose(world.events.model.psi, 0.5)
    for bad in ([1.0, 2.0], [-1.0] * inst.n):
        res = world.set_parameters([P("true_psi", bad)])[0]
        assert not res.successful and "true_psi" in res.reason
    assert np.allclose(world.events.model.psi, 0.5)
    res = world.set_parameters([P("true_duration_scale", [3.0] * inst.n)])[0]
    assert res.successful and [d.support_max for d in world.events.model.durations] == pytest.approx(
        [3.0 * d.support_max for d in inst.durations])
    res = world.set_parameters([P("true_duration_scale", [0.0] * inst.n)])[0]
    assert not res.successful and "true_duration_scale" in res.reason
    bad = WorldNode(context=ros.context, node_name="w2", parameter_overrides=[
        P("change_at", 5.0), P("change_duration_factor", -1.0)])
    assert bad.change_at == 0.0  # logged and disabled
    bad.destroy_node()


def test_world_judges_an_announced_attack(ros):
    inst = random_stochastic_instance(4, seed=1, size=60)
    world = ros.add(WorldNode(context=ros.context, parameter_overrides=[P("event_rate", 0.0)]))
    dets = ros.listen(topics.DETECTIONS)
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    assert ros.spin_until(lambda: world.inst is not None)
    ids = inst.ids
    status = ros.publisher(topics.STATUS, stream_qos())
    status.publish(wrap(Status(event="attack", time=10.0, data={
        "vertex": ids[2], "when": ids[0], "start": 10.0, "L": 5.0, "phi": 3.0, "psi": 1.0, "rho": 2.0})))
    visits = ros.publisher(topics.VISITS, stream_qos())
    for v, a in [(0, 11.0), (1, 13.0), (3, 20.0)]:
        visits.publish(wrap(Visit(robot=0, vertex=ids[v], arrive=a, depart=a)))
    assert ros.spin_until(lambda: len(world.visits) == 3 and world.attacks.open)
    ros.run_clock(30.0, dt=5.0)
    assert ros.spin_until(lambda: dets)
    res = json.loads(dets[-1])["data"]
    assert res["outcome"] == "success" and res["attacker_payoff"] == 3.0 and res["defender_payoff"] == -3.0
