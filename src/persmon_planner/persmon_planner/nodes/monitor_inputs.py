"""The monitor's measurement inputs: visits (one or a robot's batch), robots' detection reports, the
world's truth, attack outcomes.

A mixin of MonitorNode (its state lives there); the statistics are persmon_planner.monitoring's
LatencyTracker and persmon_planner.detections' DetectionLedger.
"""

from __future__ import annotations

from typing import Any

from persmon_msgs_json import Detection, DetectionReport, MessageError, TruthEvents, Visit, Visits, visit_list

from .. import measurement as ms
from ..instance import InstanceError
from ..message_checks import check_robot, check_time, horizon
from .common import check_visits, now_s, plan_robots


class MonitorInputs:
    """Callbacks of ``/persmon/visits``, ``/persmon/detection_reports``, ``/persmon/truth/events`` and
    ``/persmon/detections``."""

    ledger: Any
    truth_inst: Any
    tracker: Any
    early: list
    live: Any
    inst: Any
    markov: bool
    predicted: dict[str, Any]
    attack_results: list[dict[str, Any]]
    field: Any
    record_open: bool
    dedup: Any
    files: Any

    def taking_visits(self) -> bool:
        """Visits are recorded once the instance, a plan and the record (resumed or new) are in hand."""
        return self.inst is not None and self.tracker is not None and self.record_open

    def on_visit(self, v: Visit, live: bool = True) -> None:
        check_visits(self, [v], None, plan_robots(self))  # times within the horizon, a robot of the plan
        if not self.taking_visits():
            if len(self.early) >= 100_000:
                raise MessageError("visit: more than 100000 visits before the instance; dropped")
            self.early.append(v)
            return
        pos = self.inst.idx(v.vertex)  # raises (-> logged and dropped) on an unknown vertex
        if not self.dedup.seen(v.robot, pos, v.arrive, v.depart):  # else replayed, or in the resumed record
            self.tracker.add(pos, v.arrive, v.depart, v.robot, v.plan_id)
            self.field.add(pos, v.arrive, v.depart, v.robot)
            self.files.add(v.robot, self.inst.ids[pos], v.arrive, v.depart, v.plan_id)
        if live:  # the count of the robot's live stream (its progress reports how many it published there)
            self.live.visit(v.robot, v.arrive, v.depart)

    def on_visits(self, msg: Visit | Visits, live: bool = True) -> int:
        """A ``visit`` or a robot's ``visits`` batch: every vertex checked before any is recorded.  ``live``:
        from ``/persmon/visits`` (counted for liveness), not a replay.  Returns how many were new."""
        if isinstance(msg, Visit):
            n = len(self.tracker) if self.taking_visits() else 0
            self.on_visit(msg, live)
            return len(self.tracker) - n if self.taking_visits() else 0
        vs = msg.visits
        if not vs:
            return 0
        check_visits(self, visit_list(msg), None, plan_robots(self))  # every entry before any is recorded
        if not self.taking_visits():
            if len(self.early) + len(vs) > 100_000:
                raise MessageError("visits: more than 100000 visits before the instance; dropped")
            self.early.extend(vs if live else [])  # a replay before the record is open is asked for again
            return 0
        idx = self.inst.idx
        try:
            pos = [idx(v.vertex) for v in vs]
        except InstanceError as exc:
            raise MessageError(f"visits: {exc}") from None
        add, seen, log, ids, fadd = self.tracker.add, self.dedup.seen, self.files.add, self.inst.ids, self.field.add
        new = [(p, v) for p, v in zip(pos, vs) if not seen(v.robot, p, v.arrive, v.depart)]
        for p, v in new:
            add(p, v.arrive, v.depart, v.robot, v.plan_id)
            fadd(p, v.arrive, v.depart, v.robot)
            log(v.robot, ids[p], v.arrive, v.depart, v.plan_id)
        if live:
            self.live.visit(msg.robot, max(v.arrive for v in vs), max(v.depart for v in vs), count=len(vs))
        return len(new)

    def on_report(self, r: DetectionReport) -> None:
        """A robot's sensor saw ``r.events`` at ``r.vertex``: each event counted once."""
        self.need_instance("detection_report")
        check_time(r.time, "time", self.time_limit())
        check_robot(r.robot, plan_robots(self), "robot")
        self.ledger.add_report(self.inst.idx(r.vertex), r.time, r.events)
        self.end.touch()  # the final report waits for the reports still coming (measurement.EndHold)

    def on_truth(self, msg: TruthEvents) -> None:
        """The simulated world's ground truth (evaluation only): every event, detected or not."""
        self.need_instance("truth_events")
        limit = self.time_limit()
        check_time(msg.since, "since", limit)
        check_time(msg.time, "time", limit)
        for k, e in enumerate(msg.events):
            check_time(e.start, f"events[{k}].start", limit)
        evs = [(e.id, self.inst.idx(e.vertex), e.start, e.duration) for e in msg.events]  # raises before a change
        if msg.psi or msg.duration_scale:  # the objective is then evaluated under the truth
            self.truth_inst = ms.believed_instance(self.inst, {"psi": msg.psi, "duration_scale": msg.duration_scale})
        self.ledger.add_truth(msg.since, msg.time, msg.rate, evs)

    def time_limit(self) -> float:
        """The latest time a message may carry here (persmon_planner.message_checks.horizon)."""
        plan = getattr(self, "plan", None)
        return horizon(now_s(self), plan.start_time if plan is not None else 0.0)

    def need_instance(self, what: str) -> None:
        if self.ledger is None:
            raise MessageError(f"{what}: before the instance; dropped")

    def on_detection(self, d: Detection) -> None:
        """Attack outcomes (judged by the world) go into the summary; our own summaries come back too."""
        if d.kind == "attack" and d.data.get("outcome") in ("captured", "success"):
            self.attack_results.append(dict(d.data))

    def detections(self, now: float) -> Detection | None:
        """Detection statistics from the reports (and the truth) so far, beside the predicted f."""
        if not self.markov or self.ledger is None:
            return None
        return Detection(kind="summary", time=now, data={**self.ledger.summary(now), "predicted": self.predicted})
