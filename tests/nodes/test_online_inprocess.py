"""Online: the world's true arrival rates change mid-run; the estimator, fed only by the robots' visits and
detection reports, follows, and so do the robots' policies."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rclpy.parameter import Parameter

from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json import topics
from persmon_msgs_json.ros import latched_qos, stream_qos, wrap
from persmon_planner.instance import instance_to_dict
from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.nodes.estimator_node import EstimatorNode
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.world_node import WorldNode
from persmon_planner.online import with_arrivals
from persmon_planner.plans import markov_to_plan
from persmon_planner.replan import region_policies
from persmon_planner.stochastic.api import evaluate_markov
from persmon_robot.robot_node import RobotNode

from .rostest import reports_drained, visits_drained


def P(name, value):
    return Parameter(name, value=value)


def start_team(ros, *estimator_params: Parameter):
    """Two distributed robots on regions of a 12-vertex 4.9.1 instance, the world, the monitor and the estimator."""
    inst = random_stochastic_instance(12, seed=2, size=60)
    plan = markov_to_plan(inst, region_policies(inst, 2))
    robots = [ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}", parameter_overrides=[
        P("robot_id", k), P("distributed", True), P("token_timeout", 60.0)])) for k in range(2)]
    world = ros.add(WorldNode(context=ros.context, parameter_overrides=[P("event_rate", 1.0)]))
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[
        P("report_period", 50.0), P("loss_timeout", 1e9)]))
    est = ros.add(EstimatorNode(context=ros.context, parameter_overrides=[
        P("report_period", 50.0), P("event_rate", 1.0), *estimator_params]))
    status = ros.listen(topics.STATUS, qos=stream_qos())
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(plan))
    assert ros.spin_until(lambda: all(r.agent is not None for r in robots) and world.events is not None
                          and est.tracker is not None)
    drained, reported = visits_drained(robots, monitor), reports_drained(robots, world, monitor)

    def settle() -> bool:  # the estimator holds every visit and report sent so far
        return drained() and reported() and len(est.arr) == len(monitor.tracker) and est.ledger.reports == world.sensed

    return inst, robots, world, monitor, status, settle


@pytest.mark.heavy(47)
def test_policies_follow_a_change_of_arrival_rates(ros):
    # psi only: at rarely visited vertices only psi E[L] is identified (GapEstimator's docstring)
    inst, robots, world, monitor, status, drained = start_team(ros, P("estimate_threshold", 0.5),
                                                         P("estimate_durations", False))
    ros.run_clock(1500.0, dt=10.0, settle=drained)
    assert all(r.agent.converged for r in robots), [r.agent.stats for r in robots]
    before = [robots[k].agent.policy for k in range(2)]
    # the three least covered vertices become thirty times as eventful
    det = np.asarray(evaluate_markov(inst, before)["detection"])
    hot = np.argsort(det)[:3]
    psi = inst.psi.copy()
    psi[hot] *= 30.0
    n_status = len(status)
    # with the rates unchanged, 1500 s of switching chains raised no alarm (visit-based exposure)
    assert not [s for s in status[:n_status] if json.loads(s)["event"] == "params"]
    world.set_true_arrivals(psi.tolist())
    ros.run_clock(5000.0, dt=10.0, settle=drained)
    params = [json.loads(s) for s in status[n_status:] if json.loads(s)["event"] == "params"]
    assert params, "no new parameters published after the change"
    assert np.allclose(monitor.truth_inst.psi, psi)  # the world's truth topic told the monitor (objective)
    est = np.array([params[-1]["data"]["psi"][str(inst.ids[j])] for j in range(inst.n)])
    assert np.all(est[hot] > 2 * inst.psi[hot]), est[hot]  # moved towards 30x (slowly where rarely seen)
    after = [robots[k].agent.policy for k in range(2)]
    truth = with_arrivals(inst, psi)
    f_before = evaluate_markov(truth, before)["expected_reward"]
    f_after = evaluate_markov(truth, after)["expected_reward"]
    moves_after = [m for r in robots for m in r.agent.stats["moves"] if m.get("switch_time", 0) > 1500]
    assert moves_after, "no local move after the change"
    det_after = np.asarray(evaluate_markov(truth, after)["detection"])
    print(f"\nonline: psi x30 at {sorted(hot.tolist())}; estimate {np.round(est[hot], 3).tolist()}; f under the "
          f"new rates {f_before:.4f} -> {f_after:.4f}; detection there {det[hot].mean():.3f} -> "
          f"{det_after[hot].mean():.3f}")
    # the policies adapted to the new rates: better under them than the converged old policies
    # (the detection probability at the boosted vertices themselves is printed, not asserted: the
    # local moves may gain more by covering their neighbourhoods differently)
    assert f_after > f_before, (f_before, f_after)


def test_duration_scale_is_learnt_and_reaches_the_robots(ros):
    """Events at the three most visited vertices start lasting 2.5 times as long mid-run: the
    estimator's GapEstimator publishes a duration scale there (and 1 elsewhere), and the robots plan with it."""
    from persmon_planner.online import with_duration_scales

    inst, robots, world, monitor, status, drained = start_team(ros)
    ros.run_clock(1000.0, dt=10.0, settle=drained)
    n_status = len(status)
    assert not [s for s in status[:n_status] if json.loads(s)["event"] == "params"]  # nothing changed yet
    visits = np.bincount(np.asarray(monitor.tracker.vertex, dtype=int), minlength=inst.n)
    hot = np.argsort(-visits)[:3]
    scale = np.ones(inst.n)
    scale[hot] = 2.5
    world.set_true_durations(scale.tolist())
    ros.run_clock(9000.0, dt=10.0, settle=drained)
    params = [json.loads(s) for s in status[n_status:] if json.loads(s)["event"] == "params"]
    assert params, "no new parameters published after the change"
    got = np.array([params[-1]["data"]["duration_scale"][str(inst.ids[j])] for j in range(inst.n)])
    print(f"\nonline durations: x2.5 at {sorted(hot.tolist())}; published scales {np.round(got, 2).tolist()}")
    assert np.all(got[hot] > 1.3), got  # the estimate mixes 1000 s at x1 with 8000 s at x2.5 (seen: 1.68-2.21)
    assert np.all(got[[j for j in range(inst.n) if j not in hot]] == 1.0), got
    want = with_duration_scales(inst, got)
    for r in robots:
        assert [d.support_max for d in r.inst.durations] == pytest.approx([d.support_max for d in want.durations])
