"""The monitor's measurement inputs: visits (one or a robot's batch), robots' detection reports, the
world's truth, attack outcomes.

A mixin of MonitorNode (its state lives there); the statistics are persmon_planner.monitoring's
LatencyTracker and persmon_planner.detections' DetectionLedger.
"""

from __future__ import annotations

from typing import Any

from persmon_msgs_json import Detection, DetectionReport, MessageError, TruthEvents, Visit, Visits

from .. import measurement as ms
from ..instance import InstanceError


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

    def on_visit(self, v: Visit) -> None:
        if self.inst is None or self.tracker is None:
            if len(self.early) >= 100_000:
                raise MessageError("visit: more than 100000 visits before the instance; dropped")
            self.early.append(v)
            return
        pos = self.inst.idx(v.vertex)  # raises (-> logged and dropped) on an unknown vertex
        self.tracker.add(pos, v.arrive, v.depart, v.robot, v.plan_id)
        self.field.add(pos, v.arrive, v.depart, v.robot)
        self.live.visit(v.robot, v.arrive, v.depart)

    def on_visits(self, msg: Visit | Visits) -> None:
        """A ``visit`` or a robot's ``visits`` batch: every vertex checked before any is recorded."""
        if isinstance(msg, Visit):
            self.on_visit(msg)
            return
        vs = msg.visits
        if not vs:
            return
        if self.inst is None or self.tracker is None:
            if len(self.early) + len(vs) > 100_000:
                raise MessageError("visits: more than 100000 visits before the instance; dropped")
            self.early.extend(vs)
            return
        idx = self.inst.idx
        try:
            pos = [idx(v.vertex) for v in vs]
        except InstanceError as exc:
            raise MessageError(f"visits: {exc}") from None
        add = self.tracker.add
        fadd = self.field.add
        for p, v in zip(pos, vs):
            add(p, v.arrive, v.depart, v.robot, v.plan_id)
            fadd(p, v.arrive, v.depart, v.robot)
        self.live.visit(msg.robot, max(v.arrive for v in vs), max(v.depart for v in vs), count=len(vs))

    def on_report(self, r: DetectionReport) -> None:
        """A robot's sensor saw ``r.events`` at ``r.vertex``: each event counted once."""
        self.need_instance("detection_report")
        self.ledger.add_report(self.inst.idx(r.vertex), r.time, r.events)

    def on_truth(self, msg: TruthEvents) -> None:
        """The simulated world's ground truth (evaluation only): every event, detected or not."""
        self.need_instance("truth_events")
        evs = [(e.id, self.inst.idx(e.vertex), e.start, e.duration) for e in msg.events]  # raises before a change
        if msg.psi or msg.duration_scale:  # the objective is then evaluated under the truth
            self.truth_inst = ms.believed_instance(self.inst, {"psi": msg.psi, "duration_scale": msg.duration_scale})
        self.ledger.add_truth(msg.since, msg.time, msg.rate, evs)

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
