"""The estimator node learns from visits and detection reports alone (no world): psi raised at one vertex
is published, and what it publishes equals the library's OnlineTracker on the same input."""

from __future__ import annotations

import json

import numpy as np
from rclpy.parameter import Parameter

from persmon_msgs_json import DetectionReport, Visit, topics
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos, wrap
from persmon_planner.detections import DetectionLedger
from persmon_planner.instance import instance_to_dict
from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.nodes.estimator_node import EstimatorNode
from persmon_planner.online import OnlineTracker
from persmon_planner.plans import markov_to_plan
from persmon_planner.replan import region_policies
from persmon_planner.world import EventWorld


def test_estimator_publishes_params_from_reports(ros):
    inst = random_stochastic_instance(5, seed=6, size=60)
    est = ros.add(EstimatorNode(context=ros.context, parameter_overrides=[
        Parameter("report_period", value=500.0), Parameter("estimate_durations", value=False),
        Parameter("event_rate", value=0.2)]))
    status = ros.listen(topics.STATUS, qos=stream_qos())
    ros.publisher(topics.INSTANCE, latched_qos()).publish(wrap(InstanceMsg(document=instance_to_dict(inst))))
    # the plan has the 3 robots of the record (visits of a robot no plan has are refused)
    ros.publisher(topics.PLAN, latched_qos()).publish(wrap(markov_to_plan(inst, region_policies(inst, 3))))
    assert ros.spin_until(lambda: est.tracker is not None)
    # a record made offline: 3 robots hopping at random, psi x5 at vertex 0, what their sensors saw
    rng = np.random.default_rng(1)
    world = EventWorld(inst, rate=0.2, seed=3)
    world.set_true_arrivals(inst.psi * np.r_[5.0, np.ones(inst.n - 1)])
    visits, reports = [], []
    for k in range(3):
        t = 0.0
        while t < 6000.0:
            t += float(rng.uniform(4.0, 12.0))
            visits.append(Visit(robot=k, vertex=inst.ids[int(rng.integers(inst.n))], arrive=t, depart=t))
    visits.sort(key=lambda v: v.arrive)
    for v in visits:
        seen = world.active(inst.idx(v.vertex), v.arrive)
        reports += [DetectionReport(robot=v.robot, vertex=v.vertex, time=v.arrive, events=seen)] if seen else []
    vpub, rpub = ros.publisher(topics.VISITS, stream_qos()), ros.publisher(topics.DETECTION_REPORTS, stream_qos())
    ref = OnlineTracker(inst, rate=0.2, durations=False)
    led = DetectionLedger(inst)
    want = []
    for now in np.arange(500.0, 6001.0, 500.0):
        for k, v in enumerate([v for v in visits if now - 500.0 < v.arrive <= now]):
            vpub.publish(wrap(v))
            if k % 50 == 49:  # bursts a KEEP_ALL reader in the same thread can take
                ros.quiesce()
        for k, r in enumerate([r for r in reports if now - 500.0 < r.time <= now]):
            rpub.publish(wrap(r))
            if k % 50 == 49:
                ros.quiesce()
            led.add_report(inst.idx(r.vertex), r.time, r.events)
        n_rep, n_vis = sum(r.time <= now for r in reports), sum(v.arrive <= now for v in visits)
        assert ros.spin_until(lambda nv=n_vis, nr=n_rep: len(est.arr) == nv and est.ledger.reports == nr)
        assert ros.quiesce()
        ros.step(float(now))
        pv = np.array([inst.idx(v.vertex) for v in visits if v.arrive <= now])
        pa = np.array([v.arrive for v in visits if v.arrive <= now])
        data = ref.update(float(now), pv, pa, *led.detections())
        if data is not None:
            want.append(data)

    got = [json.loads(s)["data"] for s in status if json.loads(s)["event"] == "params"]
    assert got and len(got) == len(want), (len(reports), got)
    for g, w in zip(got, want):
        assert g.keys() == w.keys() == {"psi"}
        assert np.allclose([g["psi"][k] for k in w["psi"]], list(w["psi"].values()), rtol=1e-12)
    assert got[-1]["psi"][str(inst.ids[0])] > 3 * inst.psi[0]
