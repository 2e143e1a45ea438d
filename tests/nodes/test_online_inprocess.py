"""Online: the true arrival rates change mid-run; the estimate follows and so do the robots' policies."""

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
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.online import with_arrivals
from persmon_planner.plans import markov_to_plan
from persmon_planner.replan import region_policies
from persmon_planner.stochastic.api import evaluate_markov
from persmon_robot.robot_node import RobotNode

from .rostest import visits_drained


def P(name, value):
    return Parameter(name, value=value)


def start_team(ros, *monitor_params: Parameter):
    """Two distributed robots on regions of a 12-vertex 4.9.1 instance and a monitor with events."""
    inst = random_stochastic_instance(12, seed=2, size=60)
    plan = markov_to_plan(inst, region_policies(inst, 2))
    robots = [ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}", parameter_overrides=[
        P("robot_id", k), P("distributed", True), P("token_timeout", 60.0)])) for k in range(2)]
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[
        P("report_period", 50.0), P("event_rate", 1.0), P("loss_timeout", 1e9), *monitor_params]))
    status = ros.listen(topics.STATUS, qos=stream_qos())
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(plan))
    assert ros.spin_until(lambda: all(r.agent is not None for r in robots) and monitor.events is not None)
    return inst, robots, monitor, status, visits_drained(robots, monitor)


def test_policies_follow_a_change_of_arrival_rates(ros):
    # psi only: at rarely visited vertices only psi E[L] is identified (GapEstimator's docstring)
    inst, robots, monitor, status, drained = start_team(ros, P("estimate_threshold", 0.5),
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
    monitor.set_true_arrivals(psi.tolist())
    ros.run_clock(5000.0, dt=10.0, settle=drained)
    params = [json.loads(s) for s in status[n_status:] if json.loads(s)["event"] == "params"]
    assert params, "no new parameters published after the change"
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
    """Events at the three most visited vertices start lasting 2.5 times as long mid-run: the monitor's
    GapEstimator publishes a duration scale there (and 1 elsewhere), and the robots plan with it."""
    from persmon_planner.online import with_duration_scales

    inst, robots, monitor, status, drained = start_team(ros)
    ros.run_clock(1000.0, dt=10.0, settle=drained)
    n_status = len(status)
    assert not [s for s in status[:n_status] if json.loads(s)["event"] == "params"]  # nothing changed yet
    visits = np.bincount(np.asarray(monitor.tracker.vertex, dtype=int), minlength=inst.n)
    hot = np.argsort(-visits)[:3]
    scale = np.ones(inst.n)
    scale[hot] = 2.5
    monitor.set_true_durations(scale.tolist())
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


def test_scheduled_change_of_the_truth(ros):
    """``change_at`` with the two factors (the demo's --change-at): psi and durations change once, at that time."""
    inst = random_stochastic_instance(8, seed=1, size=60)
    plan = markov_to_plan(inst, region_policies(inst, 2))
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[
        P("report_period", 50.0), P("loss_timeout", 1e9), P("change_at", 200.0), P("change_psi_factor", 3.0),
        P("change_duration_factor", 2.0)]))
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(plan))
    assert ros.spin_until(lambda: monitor.events is not None)
    ros.run_clock(150.0, dt=10.0)
    assert np.allclose(monitor.events.model.psi, inst.psi)
    ros.run_clock(300.0, dt=10.0)
    assert np.allclose(monitor.events.model.psi, 3.0 * inst.psi)
    assert [d.support_max for d in monitor.events.model.durations] == pytest.approx(
        [2.0 * d.support_max for d in inst.durations])
    assert monitor.change_at == 0.0  # applied once


def test_bad_change_factor_is_refused_at_start(ros):
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[
        P("change_at", 200.0), P("change_duration_factor", -1.0)]))
    assert monitor.change_at == 0.0  # logged and disabled, the node keeps running


def test_true_psi_and_durations_through_the_parameter_service(ros):
    """What ``ros2 param set /persmon_monitor true_psi "[...]"`` does: the parameter callback changes the
    events' true rates (and ``true_duration_scale`` their durations); bad values are refused with the
    reason and change nothing."""
    inst = random_stochastic_instance(6, seed=4, size=60)
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[
        P("report_period", 50.0), P("loss_timeout", 1e9)]))
    early = monitor.set_parameters([P("true_psi", [1.0] * inst.n)])[0]
    assert not early.successful and "no Markov plan" in early.reason
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(markov_to_plan(inst, region_policies(inst, 2))))
    assert ros.spin_until(lambda: monitor.events is not None)
    psi = [0.5 * (k + 1) for k in range(inst.n)]
    res = monitor.set_parameters([P("true_psi", psi)])[0]
    assert res.successful and np.allclose(monitor.events.model.psi, psi)
    res = monitor.set_parameters([P("true_duration_scale", [3.0] * inst.n)])[0]
    assert res.successful and [d.support_max for d in monitor.events.model.durations] == pytest.approx(
        [3.0 * d.support_max for d in inst.durations])
    for bad, needle in (([1.0] * (inst.n - 1), f"expected {inst.n} values"), ([-1.0] * inst.n, ">= 0")):
        res = monitor.set_parameters([P("true_psi", bad)])[0]
        assert not res.successful and needle in res.reason, res.reason
    assert np.allclose(monitor.events.model.psi, psi)  # unchanged by the refused values
