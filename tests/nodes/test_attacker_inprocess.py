"""Chapter 5 on the nodes: attacker, robot, world (the referee) and monitor in one executor reach a decision and
an outcome."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rclpy.parameter import Parameter

from persmon_msgs_json import Detection, Status, topics
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos, wrap
from persmon_planner.game.instances import chapter5_instance
from persmon_planner.instance import instance_to_dict
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.world_node import WorldNode
from persmon_planner.plans import markov_to_plan
from persmon_planner.stochastic.api import MarkovPolicy
from persmon_robot.attacker_node import AttackerNode
from persmon_robot.robot_node import RobotNode


def uniform_chain(inst) -> MarkovPolicy:
    L = inst.length_matrix.copy()
    np.fill_diagonal(L, np.inf)
    A = np.isfinite(L)
    return MarkovPolicy(list(range(inst.n)), A / A.sum(axis=1, keepdims=True))


def P(name, value):
    return Parameter(name, value=value)


@pytest.mark.parametrize("psi, L, T, expect_attack", [(0.5, 8, 100.0, True), (1e6, 200, 1500.0, False)])
def test_attacker_decides_and_monitor_reports(ros, psi, L, T, expect_attack):
    """A cheap capture (psi = 0.5) makes the attacker strike; after a long observation with
    L = 200 every vertex is seen to be reachable in time, so a huge penalty makes every u_ij
    negative and it reneges."""
    inst = chapter5_instance(1, seed=0)
    plan = markov_to_plan(inst, [uniform_chain(inst)])
    robot = ros.add(RobotNode(context=ros.context, parameter_overrides=[P("robot_id", 0), P("seed", 5)]))
    world = ros.add(WorldNode(context=ros.context, parameter_overrides=[P("event_rate", 0.0)]))
    monitor = ros.add(MonitorNode(context=ros.context))
    attacker = ros.add(AttackerNode(context=ros.context, parameter_overrides=[
        P("T", T), P("Lambda", 0.0), P("L", L), P("psi", psi), P("rho", 5.0), P("seed", 1)]))
    dets = ros.listen(topics.DETECTIONS)
    status = ros.listen(topics.STATUS, qos=stream_qos())
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(plan))
    assert ros.spin_until(lambda: robot.segments and attacker.spec is not None and monitor.inst is not None
                          and world.inst is not None)
    # the attacker decides on what it has heard: every visit the robot sent reaches it before it ticks
    ros.run_clock(T + 300.0, dt=5.0, settle=lambda: not robot.outbox and len(attacker.seen) == robot.sent)
    assert ros.spin_until(lambda: attacker.decision is not None and any(
        json.loads(d).get("kind") == "attack" for d in dets))
    assert attacker.decision.renege is (not expect_attack)
    outs = [Detection.from_json(d) for d in dets]
    attack_msgs = [d for d in outs if d.kind == "attack"]
    assert len(attack_msgs) == 1, [d.data for d in outs]
    res = attack_msgs[0].data
    # the attacker's decision equals rule (5.3) applied offline to the visits the monitor recorded
    from persmon_planner.game.attacker import decide
    from persmon_planner.game.estimation import counts_from_visits
    from persmon_planner.game.spec import GameSpec

    tr = monitor.tracker
    obs = sorted(zip(tr.vertex, tr.arrive), key=lambda x: x[1])
    counts = counts_from_visits(obs, inst.n, t_start=0.0, t_end=T)
    offline = decide(GameSpec.from_instance(inst, L=L, psi=psi, rho=5.0), counts, T, 0.0)
    assert (offline.renege, offline.vertex_j, offline.when_i) == (
        attacker.decision.renege, attacker.decision.vertex_j, attacker.decision.when_i)
    if not expect_attack:
        assert res["outcome"] == "renege" and res["attacker_payoff"] == 0.0
        return
    ann = [Status.from_json(s) for s in status if json.loads(s).get("event") == "attack"]
    assert len(ann) == 1 and ann[0].data["vertex"] == res["vertex"]
    # independent check of the outcome from the robot's own visits
    j, start = inst.idx(res["vertex"]), res["start"]
    hits = [a for v, a in zip(tr.vertex, tr.arrive) if v == j and start < a <= start + L]
    assert res["outcome"] == ("captured" if hits else "success")
    assert res["attacker_payoff"] == (-psi if hits else float(inst.phi[j]))
    assert res["defender_payoff"] == (5.0 if hits else -float(inst.phi[j]))
    # the attack started when the robot left vertex i, after the observation window
    i = inst.idx(res["when"])
    assert any(v == i and a == start for v, a in zip(tr.vertex, tr.arrive)) and start >= T


def _two_regions(inst):
    """A split of the vertices into two regions, each inducing a strongly connected subgraph."""
    from itertools import combinations

    from persmon_planner.game.defender import irreducible

    A = np.isfinite(inst.length_matrix)
    np.fill_diagonal(A, False)
    for k in range(3, inst.n - 2):
        for a in combinations(range(inst.n), k):
            b = [v for v in range(inst.n) if v not in a]
            if all(irreducible(A[np.ix_(r, r)].astype(float)) for r in (list(a), b)):
                return list(a), b
    raise AssertionError("no split into two strongly connected regions")


def test_attacker_watches_one_robot_of_a_team(ros):
    """Two robots on disjoint regions; an oracle attacker watching robot 1 plays the game on robot 1's
    region (from the plan), with that robot's jump chain (stays merged) as the oracle's truth."""
    from persmon_planner.game.attacker import decide
    from persmon_planner.game.team import jump_chain, region_counts, region_spec

    inst = chapter5_instance(1, seed=0)
    ra, rb = _two_regions(inst)
    pols = []
    for r in (ra, rb):
        A = np.isfinite(inst.length_matrix[np.ix_(r, r)]).astype(float)
        np.fill_diagonal(A, 1.0)  # chapter-4 chains may stay: the attacker must merge the stays
        pols.append(MarkovPolicy(r, A / A.sum(axis=1, keepdims=True)))
    plan = markov_to_plan(inst, pols)
    T, L, psi = 100.0, 8, 0.5
    robots = [ros.add(RobotNode(context=ros.context, parameter_overrides=[P("robot_id", k), P("seed", 5 + k)]))
              for k in (0, 1)]
    world = ros.add(WorldNode(context=ros.context, parameter_overrides=[P("event_rate", 0.0)]))
    monitor = ros.add(MonitorNode(context=ros.context))
    attacker = ros.add(AttackerNode(context=ros.context, parameter_overrides=[
        P("robot", 1), P("model", "oracle"), P("T", T), P("Lambda", 0.0), P("L", L), P("psi", psi),
        P("rho", 5.0), P("seed", 1)]))
    dets = ros.listen(topics.DETECTIONS)
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(plan))
    assert ros.spin_until(lambda: all(r.segments for r in robots) and attacker.plan_chain is not None
                          and monitor.inst is not None and world.inst is not None)
    assert attacker.region == rb
    ros.run_clock(T + 300.0, dt=5.0,
                  settle=lambda: all(not r.outbox for r in robots) and len(attacker.seen) == robots[1].sent)
    ros.spin(0.5)
    d = attacker.decision
    assert d is not None and not d.renege and d.vertex_j in rb and d.when_i in rb
    # offline: the same rule on robot 1's visits as the monitor recorded them, in the region game
    tr = monitor.tracker
    mine = [(v, a) for v, a, r in zip(tr.vertex, tr.arrive, tr.robot) if r == 1]
    assert {v for v, _ in mine} <= set(rb)
    spec = region_spec(inst, rb, L=L, psi=psi, rho=5.0)
    counts = region_counts(mine, rb, spec.adjacency, t_start=0.0, t_end=T)
    assert counts.sum() >= 5 and np.trace(counts) == 0
    # the clock waits for every visit to arrive, so the attacker decided on what the monitor recorded
    assert np.array_equal(attacker.counts, counts)
    off = decide(spec, attacker.counts, T, 0.0, model="oracle", P_true=jump_chain(pols[1].matrix))
    assert (rb[off.vertex_j], rb[off.when_i]) == (d.vertex_j, d.when_i)
    # the outcome is judged on every robot's visits (here only robot 1 visits its region)
    res = [Detection.from_json(x).data for x in dets if Detection.from_json(x).kind == "attack"]
    assert len(res) == 1 and res[0]["vertex"] == inst.ids[d.vertex_j]
    hits = [a for v, a in zip(tr.vertex, tr.arrive) if v == d.vertex_j and res[0]["start"] < a <= res[0]["start"] + L]
    assert res[0]["outcome"] == ("captured" if hits else "success")


# ----------------------------------------------------------------------------- rule (5.3) by hand
# Path 0 -1- 1 -2- 2, phi = (4, 2, 6).  The robot is seen at 0, 1, 0, 1, 0, 1, 2, 1, 0 at times
# 0, 1, 2, 3, 4, 5, 7, 9, 10: in (0, 10] it leaves 1 four times, three times to 0, once to 2, so the
# MLE row of 1 is (3/4, 0, 1/4); rows 0 and 2 have one neighbour each.
PATH = {"name": "path3", "vertices": [{"id": 0, "weight": 4}, {"id": 1, "weight": 2}, {"id": 2, "weight": 6}],
        "edges": [{"source": 0, "target": 1, "length": 1}, {"source": 1, "target": 2, "length": 2}]}
SEEN = [(0, 0.0), (1, 1.0), (0, 2.0), (1, 3.0), (0, 4.0), (1, 5.0), (2, 7.0), (1, 9.0), (0, 10.0)]


def decide_on_fixed_observation(ros, **params):
    from persmon_msgs_json import Visit

    attacker = ros.add(AttackerNode(context=ros.context, parameter_overrides=[
        P(k, v) for k, v in {"T": 10.0, "rho": 5.0, "seed": 1, **params}.items()]))
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=PATH)))
    assert ros.spin_until(lambda: attacker.spec is not None)
    pub = ros.publisher(topics.VISITS, stream_qos())
    for v, a in SEEN:
        pub.publish(wrap(Visit(robot=0, vertex=v, arrive=a, depart=a)))
    assert ros.spin_until(lambda: len(attacker.seen) == len(SEEN))
    ros.run_clock(13.0, dt=1.0)
    assert ros.spin_until(lambda: attacker.decision is not None)
    return attacker.decision


@pytest.mark.parametrize("model", ["mle", "bayes"])
def test_attacker_rule_53_by_hand_attacks_where_no_capture_is_possible(ros, model):
    """L = 3: a robot leaving 2 is back at 2 at the earliest at 2 + 2 = 4 > L, so S(2, 2) = 1 under every
    chain: u_22 = phi_2 = 6 with variance 0 (for the Bayesian attacker too: no posterior draw can
    change it).  Every other pair is below: leaving 0 or 1 the robot reaches 2 within 3 with
    probability 1/4 (u = 6 * 3/4 - 3/4 = 3.75), and 0 and 1 are reached with probability >= 3/4.
    Rule (5.3) with Lambda = 4: attack-when(2, 2), score 6."""
    d = decide_on_fixed_observation(ros, L=3, psi=3.0, Lambda=4.0, model=model)
    assert (d.renege, d.vertex_j, d.when_i) == (False, 2, 2)
    assert d.expected_payoff == pytest.approx(6.0, abs=1e-9) and d.variance == pytest.approx(0.0, abs=1e-9)
    assert d.score == pytest.approx(6.0, abs=1e-9)


def test_attacker_rule_53_by_hand_reneges_when_every_payoff_is_negative(ros):
    """L = 4, psi = 100: now leaving 2 the robot is back at 2 at time 4 with probability 1/4, and every
    u_ij is negative; the best pairs are (0, 2) and (2, 2) with u = 6 * 3/4 - 100 / 4 = -20.5 (leaving 0:
    at 1 at time 1, at 2 at time 3 with probability 1/4), so with Lambda = 0 the attacker reneges with
    score -20.5."""
    d = decide_on_fixed_observation(ros, L=4, psi=100.0, Lambda=0.0, model="mle")
    assert d.renege and d.vertex_j == 2 and d.when_i in (0, 2)
    assert d.score == pytest.approx(-20.5, abs=1e-9) and d.expected_payoff == pytest.approx(-20.5, abs=1e-9)
