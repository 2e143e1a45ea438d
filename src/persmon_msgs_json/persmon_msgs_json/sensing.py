"""Messages of sensing and of the simulated world's ground truth: ``detection_report`` and ``truth_events``.

See README "Sensors" for the interface a sensor node implements.  No ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

from ._base import (
    DEFAULT_LIMITS,
    Limits,
    Message,
    MessageError,
    _cap_entries,
    _dict,
    _int,
    _list,
    _num,
    _req,
    _short,
    _vid,
)


def _event_id(v: Any, path: str) -> Any:
    """An event id: an integer >= 0 or a non-empty string of at most 128 characters."""
    if isinstance(v, str):
        if not v or len(v) > 128:
            raise MessageError(f"{path}: expected a non-empty string of at most 128 characters, got {_short(v)}")
        return v
    return _int(v, path, minimum=0)


@dataclass
class DetectionReport(Message):
    """Robot ``robot`` standing at ``vertex`` detected the events ``events`` at ``time`` (simulated seconds).

    What a sensor reports (thesis 4.2: an event is detected when a robot arrives while it lasts), one
    message per sighting, with the ids of every event seen in it (an id: an integer >= 0 or a non-empty
    string of at most 128 characters).  Reports of one event by several robots (or twice) count once.
    A sensor node publishes these on ``/robot_<k>/sensed``; the robot forwards them, signed, on
    ``/persmon/detection_reports`` (README, "Sensors").
    """

    TYPE: ClassVar[str] = "detection_report"
    robot: int = 0
    vertex: Any = 0
    time: float = 0.0
    events: list[Any] = field(default_factory=list)

    @classmethod
    def sizes(cls, d: dict[str, Any], limits: Limits) -> None:
        _cap_entries(d, "events", limits)

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> DetectionReport:
        return cls(robot=_int(_req(d, "robot", ""), "robot", minimum=0),
                   vertex=_vid(_req(d, "vertex", ""), "vertex"),
                   time=_num(_req(d, "time", ""), "time", minimum=0.0),
                   events=[_event_id(e, f"events[{k}]")
                           for k, e in enumerate(_list(_req(d, "events", ""), "events", nonempty=True))])


def _events_fine(items: list, since: float, t: float) -> list[TruthEvent] | None:
    """The events of a TruthEvents document when every one is well formed, else None (the checking loop
    of :meth:`TruthEvents.parse` then finds the first fault and names it): the world sends thousands of
    events at a time, and building a path string per field was most of their parsing."""
    out = []
    bound = 2**63
    for e in items:
        if type(e) is not dict:
            return None
        try:
            i, v, start, dur = e["id"], e["vertex"], e["start"], e["duration"]
        except KeyError:
            return None
        ts, td, tv = type(start), type(dur), type(v)
        if (type(i) is not int or not 0 <= i < bound or not (tv is str or (tv is int and -bound <= v < bound))
                or not (ts is float or ts is int) or not (td is float or td is int)):
            return None
        try:
            start, dur = float(start), float(dur)
        except OverflowError:
            return None
        if not (since <= start <= t and 0.0 <= dur < math.inf):  # NaN fails both comparisons
            return None
        out.append(TruthEvent(id=i, vertex=v, start=start, duration=dur))
    return out


def _event(e: Any, p: str, since: float, t: float) -> TruthEvent:
    """One event of a TruthEvents document, checked field by field (``p``: its path in the document)."""
    e = _dict(e, p)
    start = _num(_req(e, "start", p + "."), f"{p}.start", minimum=0.0)
    if not since <= start <= t:
        raise MessageError(f"{p}.start: must lie in [since, time] = [{since}, {t}], got {start}")
    return TruthEvent(id=_int(_req(e, "id", p + "."), f"{p}.id", minimum=0),
                      vertex=_vid(_req(e, "vertex", p + "."), f"{p}.vertex"), start=start,
                      duration=_num(_req(e, "duration", p + "."), f"{p}.duration", minimum=0.0))


@dataclass
class TruthEvent:
    id: int
    vertex: Any
    start: float
    duration: float


@dataclass
class TruthEvents(Message):
    """Ground truth for evaluation only (``/persmon/truth/events``, published by the simulated world):
    the events that appeared in ``(since, time]`` (each with ``id``, ``vertex``, ``start``,
    ``duration``), ``rate``, the world's events per second per unit psi, and the true ``psi`` and
    ``duration_scale`` in force (objects by vertex id, relative to the instance; {} = the instance's).
    A real deployment has no such topic."""

    TYPE: ClassVar[str] = "truth_events"
    since: float = 0.0
    time: float = 0.0
    rate: float = 1.0
    events: list[TruthEvent] = field(default_factory=list)
    psi: dict[str, float] = field(default_factory=dict)
    duration_scale: dict[str, float] = field(default_factory=dict)

    def body(self) -> dict[str, Any]:  # asdict's deep copy is slow for tens of thousands of events
        return {"since": self.since, "time": self.time, "rate": self.rate,
                "events": [{"id": e.id, "vertex": e.vertex, "start": e.start, "duration": e.duration}
                           for e in self.events], "psi": dict(self.psi), "duration_scale": dict(self.duration_scale)}

    @classmethod
    def sizes(cls, d: dict[str, Any], limits: Limits) -> None:
        _cap_entries(d, "events", limits)

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> TruthEvents:
        since = _num(_req(d, "since", ""), "since", minimum=0.0)
        t = _num(_req(d, "time", ""), "time", minimum=0.0)
        if t < since:
            raise MessageError(f"time: must be >= since ({since}), got {t}")
        items = _list(_req(d, "events", ""), "events")
        evs = _events_fine(items, since, t)
        if evs is None:
            evs = [_event(e, f"events[{k}]", since, t) for k, e in enumerate(items)]
        params = {}
        for key in ("psi", "duration_scale"):
            params[key] = {k: _num(v, f"{key}.{k}", minimum=0.0) for k, v in _dict(d.get(key, {}), key).items()}
            if key == "duration_scale" and any(v == 0 for v in params[key].values()):
                raise MessageError("duration_scale: scales must be > 0")
        return cls(since=since, time=t, rate=_num(_req(d, "rate", ""), "rate", minimum=0.0), events=evs, **params)
