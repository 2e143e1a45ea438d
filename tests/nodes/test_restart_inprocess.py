"""Restarts without loss (issue 23), in one executor with the test's clock: a monitor killed and started again
on the same output_dir resumes its record and gets the visits made while it was down; a planner started again
publishes the plan in force; a robot started while the team runs rejoins its schedule at the current time."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rclpy.parameter import Parameter

from persmon_msgs_json import Plan, Status, Visit, Visits, loads, topics
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.instance import load_instance
from persmon_planner.nodes.common import wrap_for
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_planner.scenario import default_instance_path
from persmon_planner.visit_log import read_rows
from persmon_robot.robot_node import RobotNode


def P(name, value):
    return Parameter(name, value=value)


def visits_of(texts: list[str]) -> list[tuple[int, str, float, float, int]]:
    out = []
    for text in texts:
        doc = loads(text, tree=False)
        m = (Visits if doc.get("type") == "visits" else Visit).from_doc(doc)
        out += [(v.robot, str(v.vertex), v.arrive, v.depart, v.plan_id) for v in (m.visits if isinstance(m, Visits)
                                                                                   else [m])]
    return out


def max_gaps(inst, visits) -> dict[str, float]:
    """Independent: per vertex, the largest arrive - (latest departure before it) over its sorted visits."""
    out = {}
    for j, vid in enumerate(inst.ids):
        vs = sorted((a, d) for _, v, a, d, _ in visits if inst.idx(v) == j)
        best, last = None, None
        for a, d in vs:
            if last is not None:
                best = max(best or 0.0, a - last)
            last = d if last is None else max(last, d)
        out[str(vid)] = best
    return out


def recorded_team(ros, tmp_path, until: float, planner_params=(), robot_params=()):
    """A planner, two robots and a monitor recording in ``tmp_path/rec`` up to ``until`` sim s, every visit in.
    Returns the robots, the record's folder, the monitor's parameters and the monitor."""
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=list(planner_params)))
    robots = [ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}", parameter_overrides=[
        P("robot_id", k), *robot_params])) for k in range(2)]
    out = tmp_path / "rec"
    mon_params = [P("output_dir", str(out)), P("loss_timeout", 1e9), P("report_period", 50.0),
                  P("write_period", 0.0)]
    a = ros.add(MonitorNode(context=ros.context, parameter_overrides=mon_params))
    assert ros.spin_until(lambda: a.record_open and len(a.replay_answered) == 2, timeout=30)
    ros.run_clock(until, dt=10.0, settle=lambda: len(a.tracker) == sum(r.sent for r in robots))
    return planner, robots, out, mon_params, a


def test_killed_monitor_resumes_its_record_and_gets_the_visits_made_while_it_was_down(ros, tmp_path):
    sent = ros.listen(topics.VISITS, stream_qos())  # what the robots published, heard independently
    _, robots, out, mon_params, a = recorded_team(ros, tmp_path, 400.0, robot_params=[P("visit_batch", 5)])
    written = (out / "visits.csv").read_bytes()
    ros.pause(a)  # killed: no shutdown hook, what it held but had not written is gone
    a.destroy_node()
    assert written.count(b"\n") > 10
    ros.run_clock(800.0, dt=10.0, settle=lambda: all(not r.outbox for r in robots) and len(visits_of(sent))
                  == sum(r.sent for r in robots))
    b = ros.add(MonitorNode(context=ros.context, parameter_overrides=mon_params))
    assert ros.spin_until(lambda: b.record_open and len(b.replay_answered) == 2
                          and len(b.tracker) == sum(r.sent for r in robots), timeout=30), (
        len(b.tracker), sum(r.sent for r in robots))
    ros.run_clock(1200.0, dt=10.0, settle=lambda: len(b.tracker) == sum(r.sent for r in robots))
    b.on_shutdown()
    final = (out / "visits.csv").read_bytes()
    assert final.startswith(written)  # appended to, never rewritten
    rows = read_rows(out / "visits.csv")
    genuine = visits_of(sent)
    assert len(genuine) == sum(r.sent for r in robots) and max(v[2] for v in genuine) > 1100
    assert sorted(rows) == sorted(genuine)  # every visit published, once
    s = json.loads((out / "summary.json").read_text())
    assert [r["visits_read"] for r in s["record"]["resumed"]] == [written.count(b"\n") - 1]
    assert s["record"]["replayed_visits"] > 0 and s["visits"] == len(genuine) and len(s["plans"]) == 1
    inst = load_instance(default_instance_path())
    exp = max_gaps(inst, genuine)
    got = {str(v["vertex"]): v["maximum"] for v in s["latency"]["vertices"]}
    assert got == pytest.approx(exp, abs=1e-9)


def test_restarted_planner_publishes_the_plan_in_force(ros, tmp_path):
    state = tmp_path / "planner_state.json"
    p1 = ros.add(PlannerNode(context=ros.context, parameter_overrides=[P("state_file", str(state))]))
    monitor = ros.add(MonitorNode(context=ros.context, parameter_overrides=[P("loss_timeout", 1e9)]))
    pub = ros.publisher(topics.STATUS, stream_qos())
    assert ros.spin_until(lambda: monitor.plan is not None)
    ros.step(50.0)
    pub.publish(wrap_for(ros.driver, topics.STATUS, Status(event="replan", time=50.0,
                                                             data={"robots": [0], "start_time": 100.0})))
    assert ros.spin_until(lambda: p1.plan.plan_id == 1 and monitor.plan.plan_id == 1, timeout=30)
    in_force = p1.plan.to_dict()
    ros.pause(p1)
    p1.destroy_node()
    p2 = ros.add(PlannerNode(context=ros.context, parameter_overrides=[P("state_file", str(state))]))
    assert p2.plan.to_dict() == in_force and p2.plan_id == 2
    got = ros.listen(topics.PLAN, latched_qos())
    assert ros.spin_until(lambda: len(got) == 1, timeout=20)
    assert Plan.from_json(got[0]).plan_id == 1 and Plan.from_json(got[0]).start_time == 100.0
    ros.spin(0.5)
    assert [p["plan_id"] for p in monitor.plans] == [0, 1]  # the plan again is not a new plan


def test_robot_started_while_the_team_runs_rejoins_at_the_current_time(ros):
    ros.add(PlannerNode(context=ros.context))
    ros.run_clock(500.0, dt=100.0)
    sent = ros.listen(topics.VISITS, stream_qos())
    late = ros.add(RobotNode(context=ros.context, node_name="robot_0", parameter_overrides=[
        P("robot_id", 0), P("rejoin", True)]))
    control = ros.add(RobotNode(context=ros.context, node_name="robot_1", parameter_overrides=[P("robot_id", 1)]))
    ros.run_clock(700.0, dt=10.0, settle=lambda: all(not r.outbox for r in (late, control)))
    assert ros.spin_until(lambda: len(visits_of(sent)) == late.sent + control.sent, timeout=20)
    vs = visits_of(sent)
    mine = np.array([a for r, _, a, _, _ in vs if r == 0])
    theirs = np.array([a for r, _, a, _, _ in vs if r == 1])
    assert len(mine) > 3 and mine.min() >= 500.0  # from the first time it heard, on its schedule
    assert theirs.min() < 500.0  # the control, started without rejoin, reports the plan's visits since t=0


@pytest.mark.parametrize("history", [True, False])
def test_visits_a_killed_robot_never_sent_reach_the_monitor_from_its_next_run(ros, tmp_path, history):
    """Robot 0 waits for 5 readers (there are 2), so everything it queues stays in its outbox; SIGKILLed (paused
    and destroyed), started again with ``rejoin`` on the same ``history_file``, it sends those visits to the
    monitor unasked.  Control without the file: they are lost, which is what the chaos test once saw."""
    ros.add(PlannerNode(context=ros.context))
    out = tmp_path / "rec"
    mon = ros.add(MonitorNode(context=ros.context, parameter_overrides=[
        P("loss_timeout", 1e9), P("replay_period", 0.0),  # no replay request: the re-send is unasked
        P("output_dir", str(out)), P("write_period", 0.0)]))
    hist = [P("history_file", str(tmp_path / "robot_0_history.jsonl"))] if history else []
    a = ros.add(RobotNode(context=ros.context, node_name="robot_0", parameter_overrides=[
        P("robot_id", 0), P("visit_readers", 5), *hist]))
    ros.run_clock(300.0, dt=10.0)
    held = [v for m, _, _ in a.outbox for v in visits_of([m.data])]
    assert a.sent == 0 and len(held) > 5 and mon.tracker is not None and len(mon.tracker) == 0
    ros.pause(a)
    a.destroy_node()
    live = ros.listen(topics.VISITS, stream_qos())
    b = ros.add(RobotNode(context=ros.context, node_name="robot_0", parameter_overrides=[
        P("robot_id", 0), P("rejoin", True), *hist]))
    ros.run_clock(600.0, dt=10.0, settle=lambda: not b.outbox)
    theirs = {(r, v, a_, d) for r, v, a_, d, _ in held}
    later = {(r, v, a_, d) for r, v, a_, d, _ in visits_of(live)}
    want = (theirs | later) if history else later
    ros.spin_until(lambda: len(mon.tracker) >= len(want), timeout=10 if history else 2)
    mon.on_shutdown()  # its rows written
    rows = [(r, v, a_, d) for r, v, a_, d, _ in read_rows(out / "visits.csv")]
    assert len(later) > 5 and min(a_ for _, _, a_, _ in later) >= 300.0 and not theirs & later
    assert sorted(rows) == sorted(want) and b.resend_due is False, (
        sorted(set(want) - set(rows)), sorted(set(rows) - set(want)))


def test_a_monitor_started_again_before_the_plan_is_back_does_not_clobber_the_record(ros, tmp_path):
    """The chaos test's ninth kill: monitor and planner both down; the monitor started again ticks (and, with the
    clock stopped, writes its 'final' state) before any plan reaches it.  Its empty summary must not replace
    the record's, or the record is moved aside instead of resumed when the planner is back."""
    state = tmp_path / "planner_state.json"
    planner, _, out, mon_params, a = recorded_team(ros, tmp_path, 300.0, planner_params=[P("state_file", str(state))])
    a.on_shutdown()
    written = (out / "visits.csv").read_bytes()
    for n in (a, planner):  # both killed
        ros.pause(n)
        n.destroy_node()
    b = ros.add(MonitorNode(context=ros.context, parameter_overrides=mon_params))
    ros.spin(3.0)  # ticks with no plan, the clock standing still
    assert not b.record_open
    ros.add(PlannerNode(context=ros.context, parameter_overrides=[P("state_file", str(state))]))
    assert ros.spin_until(lambda: b.record_open, timeout=30)
    b.on_shutdown()
    s = json.loads((out / "summary.json").read_text())
    assert not (out / "previous_0").exists()
    assert (out / "visits.csv").read_bytes().startswith(written) and len(s["record"]["resumed"]) == 1, s["record"]
