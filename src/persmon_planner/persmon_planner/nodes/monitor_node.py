"""monitor: measures the team from what it reports; it simulates nothing (the world node does).

Latencies from the visits; for Markov plans detection statistics from the robots' ``detection_report``
messages (against ``/persmon/truth/events`` when a simulated world publishes it; persmon_planner.detections);
the team view from tokens and heartbeats (persmon_planner.measurement); loss detection (monitor_loss).
Publishes ``/persmon/latency`` and a detection summary every ``report_period`` sim s; with ``output_dir``
it writes ``visits.csv`` and ``summary.json`` there at every report and at shutdown.

Restarts (docs/reliability.md): a monitor whose ``output_dir`` holds a record of the plan in force resumes it
(visits.csv read back and appended to, never rewritten; summary.json replaced atomically), asks the robots for
the visits it missed (``/persmon/replay_request``, answers on ``/persmon/visits_replay``) and drops repeats.
"""

from __future__ import annotations

import math
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from std_msgs.msg import String

from persmon_msgs_json import (
    Detection,
    DetectionReport,
    LatencyReport,
    MessageError,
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
from persmon_planner.nodes.params import DescribedNode

from .. import measurement as ms
from ..detections import DetectionLedger
from ..instance import InstanceError, instance_from_dict
from ..message_checks import check_robot, check_time
from ..monitoring import LatencyTracker, expected_gaps
from ..plans import plan_to_chains
from ..stochastic.model import check_team_view
from ..visit_log import VisitDedup, read_rows, same_plan, write_json_atomic
from .common import (
    VisitPublishers,
    guard,
    log_at_shutdown,
    now_s,
    plan_robots,
    publish_json,
    spin_node,
    subscribe_json,
    use_sim_time,
)
from .domain_watch import DomainWatch
from .liveness_ros import monitor_liveness
from .monitor_inputs import MonitorInputs


class MonitorNode(MonitorInputs, DescribedNode):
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
    speeds), ``field_period`` (wall s between recomputations while running; the final summary is exact).
    ``dedup_window`` (sim s: a robot's visits this close to its latest are recognised when repeated),
    ``replay_period`` (wall s between replay requests until every robot of the plan has answered; 0 = never);
    ``tick`` (wall s between the monitor's steps: liveness, reports, files, and its progress, which a
    lockstep clock paces by, so ``persmon demo`` keeps the default 0.02 there and takes 0.1 on a free clock)."""

    PARAM_DOCS = "monitor"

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
        self.dedup = VisitDedup(float(self.declare_parameter("dedup_window", 30_000.0).value))
        self.replay_period = float(self.declare_parameter("replay_period", 2.0).value)
        self.record_open = False
        self.resumed: list[dict[str, Any]] = []
        self.inst_doc: dict[str, Any] | None = None
        self.replay_pub = self.create_publisher(String, topics.REPLAY_REQUEST, stream_qos())
        self.replay_answered: set[int] = set()
        self.replay_back: set[int] = set()  # robots asked again when back: new replayed visits count as received
        self.recovered = 0
        self.replay_requests = 0
        self.replayed = 0
        self.last_replay_request = -math.inf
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
            subscribe_json(self, Visits, topics.VISITS_REPLAY, self.on_replayed, stream_qos(), drain=100),
            subscribe_json(self, Status, topics.STATUS, self.on_status, stream_qos()),
            subscribe_json(self, Token, topics.TOKEN, self.on_token, stream_qos()),
            subscribe_json(self, DetectionReport, topics.DETECTION_REPORTS, self.on_report, stream_qos()),
            subscribe_json(self, TruthEvents, topics.TRUTH_EVENTS, self.on_truth, stream_qos()),
            subscribe_json(self, Detection, topics.DETECTIONS, self.on_detection, 10),
        ]
        tick = float(self.declare_parameter("tick", 0.02).value)
        if not tick > 0:
            raise ValueError(f"tick must be > 0 wall s, got {tick}")
        self.timer = self.create_timer(tick, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------------ inputs
    def on_instance(self, msg: InstanceMsg) -> None:
        if self.inst is not None and msg.document == self.inst_doc:
            return  # the same instance again (a restarted planner): keep what was measured on it
        inst = instance_from_dict(msg.document)
        inst.require_connected()  # InstanceError (logged and dropped) before any state changes
        if self.plan is not None:
            self.check_plan(inst, self.plan)  # the plan in force must fit the new instance (Markov: its model too)
        self.inst = self.believed = inst
        self.inst_doc = msg.document
        self.tracker = LatencyTracker(inst.n)
        if self.ledger is None or self.ledger.inst.n != inst.n:
            self.ledger = DetectionLedger(inst, rate=self.event_rate, start=now_s(self), lag=self.decision_lag)
        self.watch.diameter = float(np.max(inst.distance))
        if self.plan is not None:
            self.on_plan(self.plan)
        self.take_early()

    def take_early(self) -> None:
        if not self.taking_visits():
            return
        early, self.early = self.early, []
        for v in early:  # the instance is taken: a buffered visit it refuses is dropped alone
            try:
                self.on_visit(v)
            except (MessageError, InstanceError) as exc:
                self.get_logger().warning(f"monitor: dropped a visit received before the instance: {exc}")

    # ------------------------------------------------------------------ the record (restarts)
    def open_record(self) -> None:
        """With ``output_dir``: resume a record of this plan found there, else move an unrelated one aside
        (``previous_<k>/``) and start a new one.  Called once, when the instance and the first plan are known."""
        self.record_open = True
        if not self.output_dir:
            return
        out = Path(self.output_dir)
        csv_path, sum_path = out / "visits.csv", out / "summary.json"
        prev = None
        if sum_path.is_file():
            try:
                import json

                prev = json.loads(sum_path.read_text())
            except (OSError, ValueError):
                prev = None
        ours = (prev is not None and isinstance(prev.get("plans"), list) and csv_path.is_file()
                and prev.get("instance") == self.inst.name
                and any(isinstance(p, dict) for p in prev["plans"])
                # the plan in force is in the record, or came after every plan in it (made while no monitor ran)
                and (any(isinstance(p, dict) and same_plan(p, self.plan.to_dict()) for p in prev["plans"])
                     or all(isinstance(p, dict) and isinstance(p.get("plan_id"), int)
                            and p["plan_id"] < self.plan.plan_id for p in prev["plans"])))
        rows = []
        if ours:
            try:
                rows = read_rows(csv_path)
                for r in rows:
                    self.inst.idx(r[1])
            except (OSError, ValueError, MessageError) as exc:
                self.get_logger().warning(f"monitor: {csv_path} cannot be resumed ({exc})")
                ours = False
            except Exception as exc:  # noqa: BLE001 - an InstanceError: a vertex this instance lacks
                self.get_logger().warning(f"monitor: {csv_path} is of another instance ({exc})")
                ours = False
        if not ours and (csv_path.exists() or sum_path.exists()):
            k = 0
            while (out / f"previous_{k}").exists():
                k += 1
            aside = out / f"previous_{k}"
            aside.mkdir(parents=True)
            for f in (csv_path, sum_path):
                if f.exists():
                    shutil.move(str(f), str(aside / f.name))
            self.get_logger().warning(f"monitor: {out} held a record of another plan or instance; moved to {aside}")
        self.files.open(resume=ours)
        if ours:
            for robot, vid, a, d, pid in rows:
                pos = self.inst.idx(vid)
                if not self.dedup.seen(robot, pos, a, d):
                    self.tracker.add(pos, a, d, robot, pid)
            known = [p for p in prev["plans"] if isinstance(p, dict)]
            self.plans = known + [p for p in self.plans if not any(same_plan(p, q) for q in known)]
            self.status_log = [e for e in prev.get("status", []) if isinstance(e, dict)] + self.status_log
            self.attack_results = list(prev.get("attacks") or []) + self.attack_results
            self.resumed = list((prev.get("record") or {}).get("resumed") or [])
            self.resumed.append({"time": now_s(self), "visits_read": len(rows),
                                 "torn_bytes": self.files.log.torn if self.files.log else 0})
            self.get_logger().info(f"monitor: resumed the record in {out}: {len(rows)} visits, "
                                   f"plans {[p.get('plan_id') for p in self.plans]}")
        self.write_outputs(now_s(self))

    def on_replayed(self, msg: Visits) -> None:
        """A robot's answer to a replay request: its recent visits, repeats dropped (visit_log.VisitDedup)."""
        if not self.taking_visits():
            return  # asked again once the record is open
        self.replay_answered.add(msg.robot)
        self.replayed += len(msg.visits)
        if msg.visits:
            new = self.on_visits(msg, live=False)
            if new and msg.robot in self.replay_back:
                # visits it published into a cut link (DDS dropped them with the lost reader): now received
                self.live.visit(msg.robot, max(v.arrive for v in msg.visits), max(v.depart for v in msg.visits),
                                count=new)
                self.recovered += new

    def request_replay(self) -> None:
        """Until every robot of the plan has answered: ask every ``replay_period`` wall s for recent visits."""
        if self.plan is None or self.replay_period <= 0 or not self.taking_visits():
            return
        missing = sorted({r.robot for r in self.plan.robots} - self.replay_answered)
        wall = time.monotonic()
        if not missing or wall - self.last_replay_request < self.replay_period:
            return
        self.last_replay_request = wall
        self.replay_requests += 1
        publish_json(self, self.replay_pub, Status(event="replay", time=now_s(self),
                                                   data={"monitor": self.get_fully_qualified_name(),
                                                         "robots": missing}))

    def on_plan(self, plan: Plan) -> None:
        check_time(plan.start_time, "start_time", self.time_limit())
        # everything that can refuse the plan (MessageError / InstanceError) before any state changes
        checked = None if self.inst is None else self.check_plan(self.inst, plan)
        if self.plan is not None and plan is not self.plan and same_plan(plan.to_dict(), self.plan.to_dict()):
            return  # the plan in force again (a restarted planner republishes it)
        if self.plan is not plan:
            self.plans.append(plan.to_dict())
            self.get_logger().info(f"monitor: plan {plan.plan_id} ({plan.kind}, {len(plan.robots)} robots)")
        self.plan = plan
        if checked is None:
            return
        gaps, predicted = checked
        if not self.record_open:
            self.open_record()
            self.watch_plan(plan, gaps)
            self.take_early()
        else:
            self.watch_plan(plan, gaps)
        if plan.kind == "markov":
            self.view.start(self.inst, plan)
            self.predicted = predicted
            if not self.markov and not self.ledger.has_truth:
                self.ledger.start = max(plan.start_time, now_s(self))
            self.markov = True

    @staticmethod
    def check_plan(inst, plan: Plan) -> tuple[Any, dict[str, Any] | None]:
        """The plan's expected gaps and (Markov) predicted objective on ``inst``: raises on a vertex, edge,
        chain or duration the instance cannot give it, before the monitor changes anything."""
        gaps = expected_gaps(inst, plan)
        if plan.kind != "markov":
            return gaps, None
        if any(d is None for d in inst.durations):  # a chapter-5 game instance: no event model, no f to predict
            plan_to_chains(inst, plan)  # the chains must still fit (MessageError naming the field)
            return gaps, {}
        return gaps, ms.predicted_objective(inst, plan)

    def on_status(self, st: Status) -> None:
        if st.event in ("stalled", "base_moving", "bad_odom", "base_goal_rejected", "params", "alive"):
            check_time(st.time, "time", self.time_limit())  # what the monitor keeps or acts on
        if st.event == "alive" and isinstance(st.data.get("robot"), int):
            check_robot(st.data["robot"], plan_robots(self), "data.robot")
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

    def watch_plan(self, plan: Plan, gaps: Any = None) -> None:
        gaps = expected_gaps(self.inst, plan) if gaps is None else gaps
        self.live.set_plan(gaps, max(now_s(self), plan.start_time))
        if plan.plan_id > 0:
            self.recovery = ms.recovery_record(self.inst, plan)

    def emit(self, event: str, now: float, **data: Any) -> None:
        if event == "robot_back" and isinstance(data.get("robot"), int):
            # back after a cut link (or a restart): ask it again for its recent visits, since what it published
            # while its readers were unmatched DDS dropped
            self.replay_answered.discard(data["robot"])
            self.replay_back.add(data["robot"])
            self.last_replay_request = -math.inf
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
        self.request_replay()
        self.live.tick(now)
        if self.end.due(now):
            self.last_report = -math.inf  # the final report goes out now
        if self.output_dir and self.live.settled(now):
            self.write_outputs(now, final=True)  # the clock stopped and every visit is in: the final state, on disk
        if now - self.last_report >= self.report_period:
            self.last_report = now
            if self.tracker is not None:
                self.files.fold(self.tracker, self.plan, now)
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
                "record": {"resumed": self.resumed, "duplicates_dropped": self.dedup.duplicates,
                           "replay_requests": self.replay_requests, "replay_answered": sorted(self.replay_answered),
                           "replayed_visits": self.replayed, "recovered_after_back": self.recovered},
                **self.field_metrics(now, final)}

    def write_outputs(self, now: float, rep: LatencyReport | None = None, final: bool = False) -> None:
        """visits.csv, then summary.json; nothing before the record is open (:meth:`open_record`): a monitor
        started again writing its empty state first would replace the summary that says the record there is of
        this plan, and the record would then be moved aside instead of resumed (the chaos test's ninth kill)."""
        if not self.record_open:
            return
        self.last_write = time.monotonic()
        out = Path(self.output_dir)
        out.mkdir(parents=True, exist_ok=True)
        self.files.write()  # the visits first: a summary never counts visits the file lacks
        write_json_atomic(out / "summary.json", self.summary(now, rep, final))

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
