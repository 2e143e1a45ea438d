"""estimator: online estimation of psi and of the event durations from what the team reports (thesis 4.7).

Fed by the visits and the ``detection_report`` messages the robots forward (persmon_planner.online,
``OnlineTracker``), never by the simulated world.  When the estimates move it publishes a ``params``
status (``psi``, ``duration_scale``), which restarts the robots' local moves.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from std_msgs.msg import String

from persmon_msgs_json import DetectionReport, MessageError, Plan, Status, Visit, Visits, topics
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.nodes.params import DescribedNode

from ..detections import DetectionLedger
from ..instance import instance_from_dict
from ..online import OnlineTracker
from .common import VisitPublishers, each_visit, now_s, publish_json, spin_node, subscribe_json, use_sim_time


class EstimatorNode(DescribedNode):
    """Parameters: ``event_rate`` (the model's events per sim s per unit psi), ``report_period`` (sim s
    between updates), ``decision_lag`` (sim s a report may take to arrive), ``estimate_strength``,
    ``estimate_threshold`` and ``estimate_durations`` (also a duration scale per vertex, GapEstimator;
    else psi only, ArrivalEstimator)."""

    PARAM_DOCS = "estimator"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "persmon_estimator"), **kwargs)
        use_sim_time(self)
        self.event_rate = float(self.declare_parameter("event_rate", 1.0).value)
        self.report_period = float(self.declare_parameter("report_period", 10.0).value)
        self.lag = float(self.declare_parameter("decision_lag", 5.0).value)
        self.strength = float(self.declare_parameter("estimate_strength", 50.0).value)
        self.threshold = float(self.declare_parameter("estimate_threshold", 0.25).value)
        self.durations = bool(self.declare_parameter("estimate_durations", True).value)
        self.inst = None
        self.plan: Plan | None = None
        self.visit_publishers = VisitPublishers(self, "estimator")
        self.tracker: OnlineTracker | None = None
        self.ledger: DetectionLedger | None = None
        self.vert: list[int] = []
        self.arr: list[float] = []
        self.published: list[dict[str, Any]] = []
        self.last_update = -float("inf")
        self.status_pub = self.create_publisher(String, topics.STATUS, stream_qos())
        self.subs = [
            subscribe_json(self, InstanceMsg, topics.INSTANCE, self.on_instance, latched_qos()),
            subscribe_json(self, Plan, topics.PLAN, self.on_plan, latched_qos()),
            subscribe_json(self, (Visit, Visits), topics.VISITS, each_visit(self, self.on_visit), stream_qos()),
            subscribe_json(self, DetectionReport, topics.DETECTION_REPORTS, self.on_report, stream_qos()),
        ]
        self.timer = self.create_timer(0.05, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_instance(self, msg: InstanceMsg) -> None:
        inst = instance_from_dict(msg.document)
        inst.require_connected()
        if self.inst is None:
            self.inst = inst
            if self.plan is not None:
                self.on_plan(self.plan)

    def on_plan(self, plan: Plan) -> None:
        """Estimation starts with the first Markov plan, on the instance's psi and durations as prior."""
        if plan is not self.plan:
            self.get_logger().info(f"estimator: plan {plan.plan_id}")
        self.plan = plan
        if self.tracker is not None or plan.kind != "markov" or self.inst is None:
            return
        start = max(plan.start_time, now_s(self))
        self.tracker = OnlineTracker(self.inst, rate=self.event_rate, start=start, lag=self.lag,
                                     strength=self.strength, threshold=self.threshold, durations=self.durations)
        self.ledger = DetectionLedger(self.inst, rate=self.event_rate, start=start, lag=self.lag)
        self.get_logger().info(f"estimator: from t={start:g}")

    def on_visit(self, v: Visit) -> None:
        if self.inst is None:
            raise MessageError("visit: before the instance; dropped")
        pos = self.inst.idx(v.vertex)
        self.vert.append(pos)
        self.arr.append(v.arrive)

    def on_report(self, r: DetectionReport) -> None:
        if self.ledger is None:
            raise MessageError("detection_report: before a Markov plan; dropped")
        self.ledger.add_report(self.inst.idx(r.vertex), r.time, r.events)

    def on_tick(self) -> None:
        now = now_s(self)
        self.visit_publishers.check(len(self.plan.robots) if self.plan is not None else 0)
        if self.tracker is None or now - self.last_update < self.report_period - 1e-6:  # clock ns rounding
            return
        self.last_update = now
        dv, dt = self.ledger.detections()
        data = self.tracker.update(now, np.asarray(self.vert, dtype=int), np.asarray(self.arr), dv, dt)
        if data is not None:
            self.published.append({"time": now, **data})
            publish_json(self, self.status_pub, Status(event="params", time=now, data=data))


def main(args: list[str] | None = None) -> int:
    return spin_node(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
