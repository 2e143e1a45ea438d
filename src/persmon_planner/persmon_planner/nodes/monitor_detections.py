"""The monitor's detection inputs: robots' detection reports, the world's truth, attack outcomes.

A mixin of MonitorNode (``ledger``, ``inst``, ``markov``, ``predicted``, ``attack_results`` live there); the
statistics themselves are persmon_planner.detections.DetectionLedger's.
"""

from __future__ import annotations

from typing import Any

from persmon_msgs_json import Detection, DetectionReport, MessageError, TruthEvents


class DetectionInputs:
    """Callbacks of ``/persmon/detection_reports``, ``/persmon/truth/events`` and ``/persmon/detections``."""

    ledger: Any
    inst: Any
    markov: bool
    predicted: dict[str, Any]
    attack_results: list[dict[str, Any]]

    def on_report(self, r: DetectionReport) -> None:
        """A robot's sensor saw ``r.events`` at ``r.vertex``: each event counted once."""
        self.need_instance("detection_report")
        self.ledger.add_report(self.inst.idx(r.vertex), r.time, r.events)

    def on_truth(self, msg: TruthEvents) -> None:
        """The simulated world's ground truth (evaluation only): every event, detected or not."""
        self.need_instance("truth_events")
        evs = [(e.id, self.inst.idx(e.vertex), e.start, e.duration) for e in msg.events]  # raises before a change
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
