"""monitor: measures the team from what it reports; it simulates nothing (the world node does).

Latencies from the visits; for Markov plans detection statistics from the robots' ``detection_report``
messages (against ``/persmon/truth/events`` when a simulated world publishes it; persmon_planner.detections);
the team view from tokens and heartbeats (persmon_planner.measurement); loss detection (monitor_loss).
Publishes ``/persmon/latency`` and a detection summary every ``report_period`` sim s; with ``output_dir``
it writes ``visits.csv`` and ``summary.json`` there at every report and at shutdown.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import String

from persmon_msgs_json import (
    Detection,
    DetectionReport,
    LatencyReport,
    Plan,
    Status,
    Token,
    TruthEvents,
    Visit,
    Visits,
    topics,
)
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos

from .. import measurement as ms
from ..detections import DetectionLedger
from ..instance import instance_from_dict
from ..monitoring import LatencyTracker, expected_gaps
from ..stochastic.model import check_team_view
from .common import (
    VisitPublishers,
    guard,
    log_at_shutdown,
    now_s,
    publish_json,
    spin_node,
    subscribe_json,
    use_sim_time,
)
from .domain_watch import DomainWatch
from .liveness_ros import monitor_liveness
from .monitor_inputs import MonitorInputs


class MonitorNode(MonitorInputs, Node):
    """Parameters: ``report_period`` (sim s), ``output_dir`` ('' = write nothing), ``warmup`` (sim s; earlier
    gaps are not in the maximum); ``event_rate`` (per sim s per unit psi, for f when no truth gives it),
    ``decision_lag`` (sim s a report may take); ``write_period`` (wall s: the files in ``output_dir`` are
    rewritten with a report at most this often, and always when the clock stops and at shutdown, so a
    fast clock does not spend the monitor on rewriting visits.csv);
    loss detection (persmon_planner.liveness, nodes/liveness_ros):
    ``lease``, ``stuck_timeout``, ``join_timeout`` (wall s), ``loss_timeout`` (sim s; 0 = from the plan),
    ``replan``, ``replan_window`` (wall s), ``expected_lag`` and ``replan_delay`` (sim s); ``history`` (sim s
    of walk-plan visits kept one by one; 0 = all); ``stop_at`` and ``final_hold`` (measurement.EndHold);
    the field's metrics in ``summary.json`` (persmon_planner.field_metrics): ``interference_distance``
    (map units; default 2, the peer's), ``interference_dt`` (sim s between position samples; 0 = from the
    speeds), ``field_period`` (wall s between recomputations while running; the final summary is exact)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "persmon_monitor"), **kwargs)
        use_sim_time(self)
        self.report_period = float(self.declare_parameter("report_period", 10.0).value)
        self.output_dir = str(self.declare_parameter("output_dir", "").value)
        self.write_period = float(self.declare_parameter("write_period", 1.0).value)
        self.last_write = -math.inf
        self.warmup = float(self.declare_parameter("warmup", 0.0).value)
        self.event_rate = float(self.declare_parameter("event_rate", 1.0).value)
        self.decision_lag = float(self.declare_parameter("decision_lag", 5.0).value)
        self.replan = bool(self.declare_parameter("replan", True).value)
        self.replan_delay = float(self.declare_parameter("replan_delay", 5.0).value)
        self.end = ms.EndHold(self.declare_parameter("stop_at", 0.0).value,
                              self.declare_parameter("final_hold", 0.5).value)
        self.det_pub = self.create_publisher(String, topics.DETECTIONS, 10)
        self.status_pub = self.create_publisher(String, topics.STATUS, stream_qos())
        self.lat_pub = self.create_publisher(String, topics.LATENCY, 10)
        self.live = monitor_liveness(self)
        self.watch = self.live.watch
        self.files = ms.VisitFiles(self.output_dir, self.declare_parameter("history", 20000.0).value)
        from ..field_metrics import INTERFERENCE_DISTANCE, FieldLog

        self.field = FieldLog(float(self.declare_parameter("interference_distance", INTERFERENCE_DISTANCE).value),
                              float(self.declare_parameter("interference_dt", 0.0).value),
                              float(self.declare_parameter("field_period", 5.0).value))
        self.last_emit = 0.0
        self.status_log: list[dict[str, Any]] = []
        self.recovery: dict[str, Any] | None = None
        self.view = ms.TeamView()
        self.believed = None  # the instance with the latest published estimates, and the truth when known:
        self.truth_inst = None  # the team objective is evaluated under the truth, else the estimates
        self.attack_results: list[dict[str, Any]] = []
        self.ledger: DetectionLedger | None = None
        self.markov = False
        self.predicted: dict[str, Any] = {}
        self.inst = None
        self.plan: Plan | None = None
        self.plans: list[dict[str, Any]] = []
        self.tracker: LatencyTracker | None = None
        self.early: list[Visit] = []
        self.last_report = 0.0
        self.visit_publishers = VisitPublishers(self, "monitor")
        self.domain = DomainWatch(self)  # a second team on this ROS domain
        self.subs = [
            subscribe_json(self, InstanceMsg, topics.INSTANCE, self.on_instance, latched_qos()),
            subscribe_json(self, Plan, topics.PLAN, self.on_plan, latched_qos()),
            subscribe_json(self, (Visit, Visits), topics.VISITS, self.on_visits, stream_qos(), drain=1000),
            subscribe_json(self, Status, topics.STATUS, self.on_status, stream_qos()),
            subscribe_json(self, Token, topics.TOKEN, self.on_token, stream_qos()),
            subscribe_json(self, DetectionReport, topics.DETECTION_REPORTS, self.on_report, stream_qos()),
            subscribe_json(self, TruthEvents, topics.TRUTH_EVENTS, self.on_truth, stream_qos()),
            subscribe_json(self, Detection, topics.DETECTIONS, self.on_detection, 10),
        ]
        self.timer = self.create_timer(0.02, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------------ inputs
    def on_instance(self, msg: InstanceMsg) -> None:
        inst = instance_from_dict(msg.document)
        inst.require_connected()  # InstanceError (logged and dropped) before any state changes
        if self.plan is not None:
            expected_gaps(inst, self.plan)  # the plan in force must fit the new instance
        self.inst = self.believed = inst
        self.tracker = LatencyTracker(inst.n)
        if self.ledger is None or self.ledger.inst.n != inst.n:
            self.ledger = DetectionLedger(inst, rate=self.event_rate, start=now_s(self), lag=self.decision_lag)
        self.watch.diameter = float(np.max(inst.distance))
        if self.plan is not None:
            self.on_plan(self.plan)
        early, self.early = self.early, []
        for v in early:
            self.on_visit(v)

    def on_plan(self, plan: Plan) -> None:
        if self.inst is not None:
            expected_gaps(self.inst, plan)  # MessageError on a vertex or edge the instance lacks, before any change
        if self.plan is not plan:
            self.plans.append(plan.to_dict())
            self.get_logger().info(f"monitor: plan {plan.plan_id} ({plan.kind}, {len(plan.robots)} robots)")
        self.plan = plan
        if self.inst is None:
            return
        self.watch_plan(plan)
        if plan.kind == "markov":
            self.view.start(self.inst, plan)
            self.predicted = ms.predicted_objective(self.inst, plan)
            if not self.markov and not self.ledger.has_truth:
                self.ledger.start = max(plan.start_time, now_s(self))
            self.markov = True

    def on_status(self, st: Status) -> None:
        if st.event in ("stalled", "base_moving", "bad_odom", "base_goal_rejected"):  # motion:=base robots
            self.status_log.append({"event": st.event, "time": st.time, **st.data})
        elif st.event == "params" and isinstance(st.data.get("psi"), dict) and self.inst is not None:
            self.believed = ms.believed_instance(self.inst, st.data)  # raises on a bad id or value first
            self.status_log.append({"event": st.event, "time": st.time, **st.data})
        elif st.event == "alive" and isinstance(st.data.get("robot"), int):
            self.live.follow([st.data["robot"]])
            if isinstance(st.data.get("agent"), dict) and self.inst is not None:
                self.adopt(check_team_view({str(st.data["robot"]): st.data["agent"]}, self.inst.n, "data.agent"))

    def on_token(self, msg: Token) -> None:
        """Follow the robots' team views (distributed local moves, 4.7)."""
        team = None if self.inst is None else self.view.on_token(msg.op, msg.round, msg.payload, self.inst.n)
        if team is not None:
            self.adopt(team)

    def adopt(self, team: dict[str, Any]) -> None:
        rec = self.view.adopt(team, self.truth_inst or self.believed, now_s(self))
        if rec is not None:
            self.emit("objective", rec["time"], **{k: v for k, v in rec.items() if k not in ("time", "chains")})

    def watch_plan(self, plan: Plan) -> None:
        self.live.set_plan(expected_gaps(self.inst, plan), max(now_s(self), plan.start_time))
        if plan.plan_id > 0:
            self.recovery = ms.recovery_record(self.inst, plan)

    def emit(self, event: str, now: float, **data: Any) -> None:
        now = self.last_emit = max(now, self.last_emit)  # reported times never run backwards
        self.status_log.append({"event": event, "time": now, **data})
        publish_json(self, self.status_pub, Status(event=event, time=now, data=data))

    # ------------------------------------------------------------------ outputs
    def report(self, now: float) -> LatencyReport | None:
        return None if self.tracker is None else ms.latency_report(self.inst, self.tracker, now, self.warmup)

    def on_tick(self) -> None:
        now = now_s(self)
        self.visit_publishers.check(len(self.plan.robots) if self.plan is not None else 0)
        self.domain.check()
        self.live.tick(now)
        if self.end.due(now):
            self.last_report = -math.inf  # the final report goes out now
        if self.output_dir and self.live.settled(now):
            self.write_outputs(now, final=True)  # the clock stopped and every visit is in: the final state, on disk
        if now - self.last_report >= self.report_period:
            self.last_report = now
            if self.tracker is not None:
                self.files.fold(self.tracker, self.plan, self.inst.ids, now)
            rep = self.report(now)
            if rep is not None:
                publish_json(self, self.lat_pub, rep)
                det = self.detections(now)
                if det is not None:
                    publish_json(self, self.det_pub, det)
                if self.output_dir and time.monotonic() - self.last_write >= self.write_period:
                    self.write_outputs(now, rep)

    def field_metrics(self, now: float, final: bool) -> dict[str, Any]:
        """``idleness`` and ``interferences`` (persmon_planner.field_metrics) from the first plan's start."""
        if self.inst is None or not self.plans:
            return {"idleness": None, "interferences": None}
        try:
            return self.field.metrics(self.inst, float(self.plans[0].get("start_time", 0.0)), now, force=final)
        except ValueError as exc:  # e.g. a visit of a vertex the instance has no longer
            self.get_logger().warning(f"monitor: field metrics: {exc}", throttle_duration_sec=5.0)
            return {"idleness": None, "interferences": None}

    def summary(self, now: float, rep: LatencyReport | None = None, final: bool = False) -> dict[str, Any]:
        rep = rep or self.report(now)
        det = self.detections(now)
        rec = None if self.recovery is None or self.tracker is None or self.plan is None else ms.recovery_stats(
            self.inst, self.plan, self.tracker, self.recovery, self.watch.diameter, now)
        return {"time": now, "instance": self.inst.name if self.inst else None,
                "visits": len(self.tracker) if self.tracker else 0, "latency": rep.to_dict() if rep else None,
                "plan": self.plan.to_dict() if self.plan else None, "detections": det.data if det else None,
                "status": self.status_log, "attacks": self.attack_results, "distributed": self.view.stats,
                "recovery": rec, "liveness": self.live.summary(now), "plans": self.plans,
                "input": guard(self).summary(), "domain": self.domain.summary(),
                **self.field_metrics(now, final)}

    def write_outputs(self, now: float, rep: LatencyReport | None = None, final: bool = False) -> None:
        self.last_write = time.monotonic()
        out = Path(self.output_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(self.summary(now, rep, final), indent=1) + "\n")
        if self.tracker is not None and self.inst is not None:
            self.files.write(self.tracker, self.inst.ids)

    def on_shutdown(self) -> None:
        now = now_s(self)
        rep = self.report(now)
        if self.output_dir:
            self.write_outputs(now, rep, final=True)
        if rep is not None:
            log_at_shutdown(self, f"monitor summary at t={now:g}: {len(self.tracker)} visits, max latency "
                                  f"{rep.max_latency}, violations {rep.violations}")


def main(args: list[str] | None = None) -> int:
    return spin_node(MonitorNode, args, on_shutdown=lambda n: n.on_shutdown())


if __name__ == "__main__":
    raise SystemExit(main())
