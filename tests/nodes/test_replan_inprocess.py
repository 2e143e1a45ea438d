"""The planner re-plans a Markov team from the chains the robots agreed on (heartbeats), not from its own plan."""

from __future__ import annotations

import numpy as np
from rclpy.parameter import Parameter

from persmon_msgs_json import Plan, Status, topics
from persmon_msgs_json.ros import latched_qos, stream_qos, wrap
from persmon_planner.instance import save_instance
from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_planner.plans import plan_to_chains
from persmon_planner.stochastic.local_moves import move_vertex
from persmon_planner.stochastic.model import MarkovPolicy


def P(name, value):
    return Parameter(name, value=value)


def entry(pol: MarkovPolicy, v: int) -> dict:
    return {"v": v, "vertices": list(pol.vertices), "matrix": pol.matrix.tolist()}


def start(ros, tmp_path):
    inst = random_stochastic_instance(14, seed=5, size=40)
    path = tmp_path / "s14.json"
    save_instance(inst, path)
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[
        P("instance", str(path)), P("kind", "markov"), P("algorithm", "regions"), P("robots", 3)]))
    assert planner.plan is not None
    plans = ros.listen(topics.PLAN, latched_qos())
    status = ros.publisher(topics.STATUS, stream_qos())
    team = {r: MarkovPolicy(v, m) for r, (v, m) in plan_to_chains(planner.inst, planner.plan).items()}
    return planner, plans, status, team


def replan(ros, planner, plans, status, beats: list[dict]) -> dict[int, MarkovPolicy]:
    assert ros.spin_until(lambda: status.get_subscription_count() > 0)
    for data in beats:  # one reliable keep-all publisher: they arrive before the request below
        status.publish(wrap(Status(event="alive", time=50.0, data=data)))
    status.publish(wrap(Status(event="replan", time=60.0, data={"robots": [0, 1], "start_time": 60.0})))
    assert ros.spin_until(lambda: plans and Plan.from_json(plans[-1]).plan_id == 1)
    got = Plan.from_json(plans[-1])  # what went out on the topic
    return {r: MarkovPolicy(v, m) for r, (v, m) in plan_to_chains(planner.inst, got).items()}


def test_replan_starts_from_the_agreed_chains(ros, tmp_path):
    planner, plans, status, team = start(ros, tmp_path)
    n = planner.inst.n
    moved = next(res for i in team[0].vertices if (res := move_vertex(planner.inst, team[0], team[1], i)))
    agreed = {0: moved[0], 1: moved[1], 2: team[2]}  # a local move the robots made after plan 0
    assert set(agreed[1].vertices) != set(team[1].vertices)
    beats = [{"robot": r, "plan_id": 0, "agent": entry(agreed[r], 1 if r < 2 else 0)} for r in (0, 1, 2)]
    beats.append({"robot": 1, "plan_id": 0, "agent": {"v": 0, "vertices": team[1].vertices,  # older: ignored
                                                       "matrix": team[1].matrix.tolist()}})
    beats.append({"robot": 0, "plan_id": 0, "agent": {"v": 5, "vertices": [0, 1], "matrix": [[1.0]]}})  # malformed
    new = replan(ros, planner, plans, status, beats)
    assert sorted(new) == [0, 1]
    assert sorted(v for p in new.values() for v in p.vertices) == list(range(n))  # robot 2's vertices re-assigned
    for r in (0, 1):
        assert set(agreed[r].vertices) <= set(new[r].vertices)
        assert np.allclose(new[r].matrix.sum(axis=1), 1.0)
    # robot 1 got none of robot 2's vertices only if it could not: at least its agreed chain is kept where
    # nothing was added
    if set(new[1].vertices) == set(agreed[1].vertices):
        np.testing.assert_allclose(new[1].matrix, agreed[1].matrix)


def test_replan_falls_back_to_the_plan_when_views_do_not_partition(ros, tmp_path):
    """Only robot 1's new chain is known (robot 0's matching half was not heard): the mix would hold a vertex
    twice, so the planner uses its own plan's chains."""
    planner, plans, status, team = start(ros, tmp_path)
    moved = next(res for i in team[0].vertices if (res := move_vertex(planner.inst, team[0], team[1], i)))
    new = replan(ros, planner, plans, status, [{"robot": 1, "plan_id": 0, "agent": entry(moved[1], 1)}])
    assert sorted(v for p in new.values() for v in p.vertices) == list(range(planner.inst.n))
    for r in (0, 1):
        assert set(team[r].vertices) <= set(new[r].vertices)


def test_walk_replan_with_risk_keeps_the_noise_model_and_its_lead(ros, tmp_path):
    """A walks planner with ``risk``: the re-plan after a loss is made under the noise model (its info
    says the violation probability, checked here by a fresh Monte Carlo), and a re-plan that ends after
    the time it was asked to start at is moved later by the lead the request gave."""
    from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance
    from persmon_planner.latency.robustness import NoiseModel, evaluate_robustness
    from persmon_planner.plans import plan_to_walks

    inst = draw_latency_constraints(random_knn_instance(10, seed=7, size=30), seed=7)
    path = tmp_path / "n10.json"
    save_instance(inst, path)
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[
        P("instance", str(path)), P("algorithm", "orienteering-greedy"), P("risk", 0.05), P("speed_cv", 0.2),
        P("risk_runs", 500)]))
    assert planner.plan is not None and planner.plan.info["risk"] == 0.05
    team = sorted(r.robot for r in planner.plan.robots)
    plans = ros.listen(topics.PLAN, latched_qos())
    status = ros.publisher(topics.STATUS, stream_qos())
    assert ros.spin_until(lambda: status.get_subscription_count() > 0 and plans)
    ros.publish_clock(500.0)  # the planner's time is already past the requested start
    assert ros.spin_until(lambda: planner.get_clock().now().nanoseconds >= 500e9)
    keep = team[:-1] + [team[-1] + 1]  # the last robot lost, a fresh one (another id) in its place
    status.publish(wrap(Status(event="replan", time=100.0, data={"robots": keep, "start_time": 105.0})))
    assert ros.spin_until(lambda: Plan.from_json(plans[-1]).plan_id == 1, timeout=60)
    got = Plan.from_json(plans[-1])
    assert sorted(r.robot for r in got.robots) == keep
    assert got.start_time >= 505.0 - 1e-9  # 500 (its clock) + the 5 s lead, not 105
    assert got.info["risk"] == 0.05 and got.info["risk_met"] is True, got.info
    walks = list(plan_to_walks(planner.inst, got).values())
    fresh = evaluate_robustness(planner.inst, walks, NoiseModel(0.2), runs=1500, seed=99)
    assert fresh["max_violation_probability"] <= 0.08, fresh["max_violation_probability"]
