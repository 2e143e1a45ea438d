"""detection_report and truth_events: round trips, and errors that name the field."""

from __future__ import annotations

import json

import pytest

from persmon_msgs_json import DetectionReport, MessageError, TruthEvent, TruthEvents, parse_any, topics


def test_round_trips():
    for m in (DetectionReport(robot=2, vertex="a", time=12.5, events=[7, 9]),
              DetectionReport(robot=0, vertex=3, time=0.0, events=["cam0-000017"]),
              TruthEvents(since=10.0, time=20.0, rate=0.05,
                          events=[TruthEvent(id=4, vertex="a", start=11.0, duration=3.5)]),
              TruthEvents(since=0.0, time=0.0, rate=1.0),
              TruthEvents(since=0.0, time=1.0, rate=1.0, psi={"a": 0.5}, duration_scale={"a": 2.0})):
        doc = m.to_json()
        assert type(m).from_json(doc) == m
        assert parse_any(doc) == m
        assert json.loads(doc)["type"] in ("detection_report", "truth_events")
    assert json.loads(DetectionReport(robot=1, vertex="b", time=1.0, events=[3]).to_json()) == {
        "type": "detection_report", "schema_version": 1, "robot": 1, "vertex": "b", "time": 1.0, "events": [3]}
    assert topics.sensed(3) == "/robot_3/sensed"
    assert topics.TRUTH_EVENTS == "/persmon/truth/events"


REPORT = {"type": "detection_report", "schema_version": 1, "robot": 0, "vertex": "a", "time": 1.0, "events": [1, "x"]}
TRUTH = {"type": "truth_events", "schema_version": 1, "since": 0.0, "time": 5.0, "rate": 1.0,
         "events": [{"id": 0, "vertex": "a", "start": 1.0, "duration": 2.0}]}


@pytest.mark.parametrize("cls, base, change, field", [
    (DetectionReport, REPORT, {"robot": -1}, "robot: must be >= 0"),
    (DetectionReport, REPORT, {"robot": True}, "robot: expected an integer"),
    (DetectionReport, REPORT, {"vertex": [1]}, "vertex: expected a vertex id"),
    (DetectionReport, REPORT, {"time": -2.0}, "time: must be >= 0"),
    (DetectionReport, REPORT, {"time": "now"}, "time: expected a number"),
    (DetectionReport, REPORT, {"events": [-3]}, "events[0]: must be >= 0"),
    (DetectionReport, REPORT, {"events": [1, ""]}, "events[1]: expected a non-empty string"),
    (DetectionReport, REPORT, {"events": ["x" * 129]}, "events[0]: expected a non-empty string of at most 128"),
    (DetectionReport, REPORT, {"events": [1.5]}, "events[0]: expected an integer"),
    (DetectionReport, REPORT, {"events": [None]}, "events[0]: expected an integer"),
    (DetectionReport, REPORT, {"events": 3}, "events: expected a list"),
    (DetectionReport, REPORT, {"events": []}, "events: must not be empty"),
    (TruthEvents, TRUTH, {"time": -1.0}, "time: must be >= 0"),
    (TruthEvents, TRUTH, {"since": 6.0}, "time: must be >= since"),
    (TruthEvents, TRUTH, {"rate": -1}, "rate: must be >= 0"),
    (TruthEvents, TRUTH, {"events": {}}, "events: expected a list"),
    (TruthEvents, TRUTH, {"psi": {"a": -1}}, "psi.a: must be >= 0"),
    (TruthEvents, TRUTH, {"psi": [1]}, "psi: expected an object"),
    (TruthEvents, TRUTH, {"duration_scale": {"a": 0}}, "duration_scale: scales must be > 0"),
    (TruthEvents, TRUTH, {"events": [{"id": 0, "vertex": "a", "start": 9.0, "duration": 1.0}]},
     "events[0].start: must lie in [since, time]"),
    (TruthEvents, TRUTH, {"events": [{"id": 0, "vertex": "a", "start": 1.0}]}, "events[0].duration: missing"),
    (TruthEvents, TRUTH, {"events": [{"id": -1, "vertex": "a", "start": 1.0, "duration": 1.0}]},
     "events[0].id: must be >= 0"),
    (TruthEvents, TRUTH, {"events": [{"id": 0, "vertex": "a", "start": 1.0, "duration": -1.0}]},
     "events[0].duration: must be >= 0"),
])
def test_errors_name_the_field(cls, base, change, field):
    doc = dict(base, **change)
    with pytest.raises(MessageError) as exc:
        cls.from_json(json.dumps(doc))
    assert str(exc.value).startswith(field), str(exc.value)
    base_ok = cls.from_json(json.dumps(base))  # the unchanged document parses
    assert isinstance(base_ok, cls)


def test_missing_fields_are_named():
    for key in ("robot", "vertex", "time", "events"):
        with pytest.raises(MessageError, match=f"^{key}: missing"):
            DetectionReport.from_json(json.dumps({k: v for k, v in REPORT.items() if k != key}))
    for key in ("since", "time", "rate", "events"):
        with pytest.raises(MessageError, match=f"^{key}: missing"):
            TruthEvents.from_json(json.dumps({k: v for k, v in TRUTH.items() if k != key}))
