"""Typed JSON messages of persmon, with validation that names the field and the problem.

Every message is a JSON object with ``"type"`` (the class' ``TYPE``) and ``"schema_version"``.
``from_json`` accepts a string or a parsed dict and raises :class:`MessageError` (a ValueError)
whose text starts with the field path, and nothing else, whatever the input: text that is not
JSON, numbers too long for Python's int conversion, nesting deep enough to exhaust the recursion
limit, NaN/Infinity (not JSON, though Python's decoder accepts them), integers beyond 64 bits,
duplicated keys, and valid but absurd documents larger than the :class:`Limits` all become a
MessageError before any other work is done.  This module imports nothing from ROS.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

SCHEMA_VERSION = 1


class MessageError(ValueError):
    """A message document is malformed; the text names the field and the problem."""


@dataclass(frozen=True)
class Limits:
    """Size limits checked before any work on a received document (node parameters of the same names).

    ``max_message_bytes``: the UTF-8 length of the JSON text; ``max_depth``: nesting of objects and
    lists; ``max_vertices`` / ``max_edges``: of an instance document (its metric closure costs
    O(n^2) memory); ``max_robots``: entries of a plan; ``max_walk_length``: vertices of one robot's
    walk (also bounds a chain's vertices with ``max_vertices``).  The defaults are two orders of
    magnitude above the largest instance benchmarked (200 vertices, 20 robots).
    """

    max_message_bytes: int = 8 * 2**20
    max_depth: int = 32
    max_vertices: int = 2000
    max_edges: int = 100_000
    max_robots: int = 1000
    max_walk_length: int = 100_000


DEFAULT_LIMITS = Limits()
_INT_BOUND = 2**63


class _DupDict(dict):
    """A parsed JSON object that had a key twice (``dup``: the first such key); refused by check_tree."""

    dup: str = ""


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    d = dict(pairs)
    if len(d) != len(pairs):
        seen: set[str] = set()
        dd = _DupDict(d)
        dd.dup = next(k for k, _ in pairs if k in seen or seen.add(k))  # type: ignore[func-returns-value]
        return dd
    return d


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def check_tree(doc: Any, limits: Limits = DEFAULT_LIMITS) -> None:
    """Refuse what JSON cannot carry or what would hurt later: nesting deeper than ``max_depth``,
    NaN and Infinity, integers of more than 64 bits, duplicated keys.  Iterative (no recursion);
    raises MessageError naming the path (``robots[0].holds[2]: ...``)."""
    stack: list[tuple[Any, str, int]] = [(doc, "", 0)]
    while stack:
        v, path, depth = stack.pop()
        if isinstance(v, dict):
            if depth >= limits.max_depth:
                raise MessageError(f"{path or '<document>'}: nested deeper than max_depth={limits.max_depth}")
            if isinstance(v, _DupDict):
                raise MessageError(f"{_join(path, v.dup)}: duplicated key")
            for k, x in v.items():
                if not isinstance(k, str):
                    raise MessageError(f"{path or '<document>'}: object keys must be strings, got {k!r}")
                if isinstance(x, (dict, list, float, int)):
                    stack.append((x, _join(path, k), depth + 1))
        elif isinstance(v, (list, tuple)):
            if depth >= limits.max_depth:
                raise MessageError(f"{path or '<document>'}: nested deeper than max_depth={limits.max_depth}")
            for i, x in enumerate(v):
                if isinstance(x, (dict, list, tuple, float, int)):
                    stack.append((x, f"{path}[{i}]", depth + 1))
        elif isinstance(v, float):
            if not math.isfinite(v):
                raise MessageError(f"{path or '<document>'}: {v!r} is not a JSON number")
        elif isinstance(v, int) and not isinstance(v, bool) and not -_INT_BOUND <= v < _INT_BOUND:
            raise MessageError(f"{path or '<document>'}: integer out of range (more than 64 bits)")


def loads(doc: str | bytes, limits: Limits = DEFAULT_LIMITS, tree: bool = True) -> Any:
    """Parse JSON text for a message: every failure is a MessageError, checked in the order of their
    cost (size, then decoding, then check_tree unless ``tree`` is false: Message.admit runs it after
    the cheap size checks of the message type)."""
    if isinstance(doc, str):
        size = len(doc) if len(doc) * 4 <= limits.max_message_bytes else len(doc.encode("utf-8", "surrogatepass"))
    elif isinstance(doc, (bytes, bytearray)):
        size = len(doc)
    else:
        raise MessageError(f"<document>: expected JSON text, got {type(doc).__name__}")
    if size > limits.max_message_bytes:
        raise MessageError(f"<document>: {size} bytes, more than max_message_bytes={limits.max_message_bytes}")
    try:
        d = json.loads(doc, object_pairs_hook=_pairs)
    except json.JSONDecodeError as exc:
        raise MessageError(f"<document>: not valid JSON ({exc.msg} at char {exc.pos})") from None
    except RecursionError:
        raise MessageError(f"<document>: nested deeper than max_depth={limits.max_depth}") from None
    except ValueError as exc:  # e.g. an integer of more than sys.get_int_max_str_digits() digits, bad UTF-8
        raise MessageError(f"<document>: not valid JSON ({str(exc)[:120]})") from None
    if tree:
        check_tree(d, limits)
    return d


# ----------------------------------------------------------------------------- field checks
def _req(d: dict[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise MessageError(f"{where}{key}: missing")
    return d[key]


def _num(v: Any, path: str, *, minimum: float | None = None, allow_inf: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MessageError(f"{path}: expected a number, got {_short(v)}")
    try:
        v = float(v)
    except OverflowError:
        raise MessageError(f"{path}: expected a finite number, got an integer of {v.bit_length()} bits") from None
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise MessageError(f"{path}: expected a finite number, got {v!r}")
    if minimum is not None and v < minimum:
        raise MessageError(f"{path}: must be >= {minimum}, got {v!r}")
    return v


def _short(v: Any) -> str:
    """repr for an error message, cut short (a hostile value may be megabytes long)."""
    r = repr(v) if not isinstance(v, int) or v.bit_length() < 200 else f"an integer of {v.bit_length()} bits"
    return r if len(r) <= 80 else r[:77] + "..."


def _int(v: Any, path: str, *, minimum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise MessageError(f"{path}: expected an integer, got {_short(v)}")
    if not -_INT_BOUND <= v < _INT_BOUND:
        raise MessageError(f"{path}: integer out of range (more than 64 bits)")
    if minimum is not None and v < minimum:
        raise MessageError(f"{path}: must be >= {minimum}, got {v!r}")
    return v


def _vid(v: Any, path: str) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, str)):
        raise MessageError(f"{path}: expected a vertex id (integer or string), got {_short(v)}")
    if isinstance(v, int) and not -_INT_BOUND <= v < _INT_BOUND:
        raise MessageError(f"{path}: integer out of range (more than 64 bits)")
    return v


def _str(v: Any, path: str) -> str:
    if not isinstance(v, str):
        raise MessageError(f"{path}: expected a string, got {_short(v)}")
    return v


def _list(v: Any, path: str, *, nonempty: bool = False) -> list:
    if not isinstance(v, list):
        raise MessageError(f"{path}: expected a list, got {type(v).__name__}")
    if nonempty and not v:
        raise MessageError(f"{path}: must not be empty")
    return v


def _dict(v: Any, path: str) -> dict:
    if not isinstance(v, dict):
        raise MessageError(f"{path}: expected an object, got {type(v).__name__}")
    return v


def _finite_or_none(x: float) -> float | None:
    """JSON has no infinity: unbounded values travel as null."""
    return None if x is None or (isinstance(x, float) and math.isinf(x)) else x


class Message:
    """Base: ``to_json``/``from_json`` with a type tag and schema version."""

    TYPE: ClassVar[str] = ""

    def body(self) -> dict[str, Any]:
        return asdict(self)  # type: ignore[call-overload]

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.TYPE, "schema_version": SCHEMA_VERSION, **self.body()}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(",", ":"), allow_nan=False)

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> Message:  # pragma: no cover
        raise NotImplementedError

    @classmethod
    def from_json(cls, doc: str | bytes | dict[str, Any], limits: Limits | None = None):
        """Parse and validate; raises MessageError naming the field, and nothing else."""
        limits = limits or DEFAULT_LIMITS
        if isinstance(doc, (str, bytes, bytearray)):
            doc = loads(doc, limits, tree=False)
        return cls.from_doc(doc, limits)

    @classmethod
    def sizes(cls, d: dict[str, Any], limits: Limits) -> None:
        """The message type's size limits, checked before anything walks the document (any shape)."""

    @classmethod
    def admit(cls, doc: Any, limits: Limits = DEFAULT_LIMITS) -> dict[str, Any]:
        """Type tag, schema version, the size limits, then :func:`check_tree`: everything but the fields."""
        d = _dict(doc, "<document>")
        t = d.get("type", cls.TYPE)
        if t != cls.TYPE:
            raise MessageError(f"type: expected {cls.TYPE!r}, got {_short(t)}")
        ver = d.get("schema_version")
        if ver != SCHEMA_VERSION:
            raise MessageError(f"schema_version: expected {SCHEMA_VERSION}, got {_short(ver)}")
        cls.sizes(d, limits)
        check_tree(d, limits)
        return d

    @classmethod
    def from_doc(cls, doc: Any, limits: Limits = DEFAULT_LIMITS, admitted: bool = False):
        """``from_json`` of a decoded document (``admitted``: :meth:`admit` has already passed)."""
        d = doc if admitted else cls.admit(doc, limits)
        try:
            return cls.parse(d, limits)
        except RecursionError:  # cannot happen after check_tree; kept so that nothing but MessageError leaves
            raise MessageError("<document>: nested too deeply") from None


# ----------------------------------------------------------------------------- messages
@dataclass
class Instance(Message):
    """The problem instance as published on ``/persmon/instance``.

    ``document`` is the instance file's object (see the README's instance format); its deep
    validation is the planner library's (``persmon_planner.instance.instance_from_dict``).
    """

    TYPE: ClassVar[str] = "instance"
    document: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def sizes(cls, d: dict[str, Any], limits: Limits) -> None:
        doc = d.get("document")
        vs, es = (doc.get("vertices"), doc.get("edges")) if isinstance(doc, dict) else (None, None)
        if isinstance(vs, list) and len(vs) > limits.max_vertices:
            raise MessageError(f"document.vertices: {len(vs)} vertices, more than max_vertices={limits.max_vertices}")
        if isinstance(es, list) and len(es) > limits.max_edges:
            raise MessageError(f"document.edges: {len(es)} edges, more than max_edges={limits.max_edges}")

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> Instance:
        doc = _dict(_req(d, "document", ""), "document")
        _list(_req(doc, "vertices", "document."), "document.vertices", nonempty=True)
        _list(_req(doc, "edges", "document."), "document.edges")
        return cls(document=doc)


@dataclass
class RobotWalk:
    """One robot's periodic timed walk: vertex ids, hold times, phase (start offset)."""

    robot: int
    walk: list[Any]
    holds: list[float]
    phase: float = 0.0


@dataclass
class RobotChain:
    """One robot's Markov chain over ``vertices`` (row-stochastic ``matrix``)."""

    robot: int
    vertices: list[Any]
    matrix: list[list[float]]


@dataclass
class Plan(Message):
    """A patrol plan on ``/persmon/plan``: ``kind`` ``walks`` (chapter 3) or ``markov`` (4-5).

    ``start_time`` is the simulated time at which robots switch to this plan (walk phases are
    relative to it); ``plan_id`` increases with every re-plan.  ``info`` carries planner
    details (algorithm, runtime, predicted latencies...) and is not validated.
    """

    TYPE: ClassVar[str] = "plan"
    kind: str = "walks"
    robots: list[RobotWalk | RobotChain] = field(default_factory=list)
    plan_id: int = 0
    start_time: float = 0.0
    instance_name: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    def body(self) -> dict[str, Any]:
        return {
            "kind": self.kind, "plan_id": self.plan_id, "start_time": self.start_time,
            "instance_name": self.instance_name, "robots": [asdict(r) for r in self.robots],
            "info": self.info,
        }

    def robot(self, rid: int) -> RobotWalk | RobotChain | None:
        return next((r for r in self.robots if r.robot == rid), None)

    @classmethod
    def sizes(cls, d: dict[str, Any], limits: Limits) -> None:
        robots = d.get("robots")
        if not isinstance(robots, list):
            return
        if len(robots) > limits.max_robots:
            raise MessageError(f"robots: {len(robots)} robots, more than max_robots={limits.max_robots}")
        for k, r in enumerate(robots):
            if not isinstance(r, dict):
                continue
            for key, lim, name in (("walk", limits.max_walk_length, "max_walk_length"),
                                   ("vertices", limits.max_vertices, "max_vertices")):
                x = r.get(key)
                if isinstance(x, list) and len(x) > lim:
                    raise MessageError(f"robots[{k}].{key}: {len(x)} entries, more than {name}={lim}")

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> Plan:
        kind = _req(d, "kind", "")
        if kind not in ("walks", "markov"):
            raise MessageError(f"kind: expected 'walks' or 'markov', got {_short(kind)}")
        robots_raw = _list(_req(d, "robots", ""), "robots")
        robots: list[RobotWalk | RobotChain] = []
        seen: set[int] = set()
        for k, r in enumerate(robots_raw):
            p = f"robots[{k}]"
            r = _dict(r, p)
            rid = _int(_req(r, "robot", p + "."), f"{p}.robot", minimum=0)
            if rid in seen:
                raise MessageError(f"{p}.robot: duplicate robot id {rid}")
            seen.add(rid)
            if kind == "walks":
                walk = _list(_req(r, "walk", p + "."), f"{p}.walk", nonempty=True)
                walk = [_vid(v, f"{p}.walk[{i}]") for i, v in enumerate(walk)]
                holds = _list(r.get("holds", [0.0] * len(walk)), f"{p}.holds")
                if len(holds) != len(walk):
                    raise MessageError(
                        f"{p}.holds: expected {len(walk)} values (one per walk vertex), got {len(holds)}")
                holds = [_num(h, f"{p}.holds[{i}]", minimum=0.0) for i, h in enumerate(holds)]
                phase = _num(r.get("phase", 0.0), f"{p}.phase")
                robots.append(RobotWalk(rid, walk, holds, phase))
            else:
                verts = _list(_req(r, "vertices", p + "."), f"{p}.vertices", nonempty=True)
                verts = [_vid(v, f"{p}.vertices[{i}]") for i, v in enumerate(verts)]
                mat = _list(_req(r, "matrix", p + "."), f"{p}.matrix")
                if len(mat) != len(verts):
                    raise MessageError(f"{p}.matrix: expected {len(verts)} rows, got {len(mat)}")
                rows = []
                for i, row in enumerate(mat):
                    row = _list(row, f"{p}.matrix[{i}]")
                    if len(row) != len(verts):
                        raise MessageError(f"{p}.matrix[{i}]: expected {len(verts)} entries, got {len(row)}")
                    vals = [_num(x, f"{p}.matrix[{i}][{j}]", minimum=0.0) for j, x in enumerate(row)]
                    if abs(sum(vals) - 1.0) > 1e-6:
                        raise MessageError(f"{p}.matrix[{i}]: row must sum to 1, got {sum(vals):.9g}")
                    rows.append(vals)
                robots.append(RobotChain(rid, verts, rows))
        return cls(
            kind=kind, robots=robots,
            plan_id=_int(d.get("plan_id", 0), "plan_id", minimum=0),
            start_time=_num(d.get("start_time", 0.0), "start_time", minimum=0.0),
            instance_name=_str(d.get("instance_name", ""), "instance_name"),
            info=_dict(d.get("info", {}), "info"),
        )


@dataclass
class Visit(Message):
    """A robot was at ``vertex`` from ``arrive`` to ``depart`` (simulated seconds, exact)."""

    TYPE: ClassVar[str] = "visit"
    robot: int = 0
    vertex: Any = 0
    arrive: float = 0.0
    depart: float = 0.0
    plan_id: int = 0

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> Visit:
        arrive = _num(_req(d, "arrive", ""), "arrive", minimum=0.0)
        depart = _num(_req(d, "depart", ""), "depart", minimum=0.0)
        if depart < arrive:
            raise MessageError(f"depart: must be >= arrive ({arrive}), got {depart}")
        return cls(
            robot=_int(_req(d, "robot", ""), "robot", minimum=0),
            vertex=_vid(_req(d, "vertex", ""), "vertex"),
            arrive=arrive, depart=depart,
            plan_id=_int(d.get("plan_id", 0), "plan_id", minimum=0),
        )


@dataclass
class Visits(Message):
    """Several visits of one robot in one message (``visits``: its visits of one tick, in order), so a
    fast clock costs the readers one message per robot tick instead of one per visit.  Each entry is
    a ``visit`` without ``robot``: ``{vertex, arrive, depart, plan_id}``.  Readers of
    ``/persmon/visits`` accept both this and the single ``visit``; at most ``max_walk_length`` entries."""

    TYPE: ClassVar[str] = "visits"
    robot: int = 0
    visits: list[Visit] = field(default_factory=list)

    def body(self) -> dict[str, Any]:
        return {"robot": self.robot, "visits": [{"vertex": v.vertex, "arrive": v.arrive, "depart": v.depart,
                                                 "plan_id": v.plan_id} for v in self.visits]}

    @classmethod
    def sizes(cls, d: dict[str, Any], limits: Limits) -> None:
        vs = d.get("visits")
        if isinstance(vs, list) and len(vs) > limits.max_walk_length:
            raise MessageError(f"visits: {len(vs)} visits, more than max_walk_length={limits.max_walk_length}")

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> Visits:
        robot = _int(_req(d, "robot", ""), "robot", minimum=0)
        out = []
        for k, e in enumerate(_list(_req(d, "visits", ""), "visits")):
            p = f"visits[{k}]"
            e = _dict(e, p)
            arrive = _num(_req(e, "arrive", p + "."), f"{p}.arrive", minimum=0.0)
            depart = _num(_req(e, "depart", p + "."), f"{p}.depart", minimum=0.0)
            if depart < arrive:
                raise MessageError(f"{p}.depart: must be >= arrive ({arrive}), got {depart}")
            out.append(Visit(robot=robot, vertex=_vid(_req(e, "vertex", p + "."), f"{p}.vertex"), arrive=arrive,
                             depart=depart, plan_id=_int(e.get("plan_id", 0), f"{p}.plan_id", minimum=0)))
        return cls(robot=robot, visits=out)


def visit_list(msg: Visit | Visits) -> list[Visit]:
    """The visits a ``visit`` or ``visits`` message carries."""
    return msg.visits if isinstance(msg, Visits) else [msg]


@dataclass
class VertexLatency:
    vertex: Any
    constraint: float | None
    current: float
    maximum: float | None
    visits: int


@dataclass
class LatencyReport(Message):
    """Per-vertex latency at simulated ``time``: current time since last visit, max gap so far."""

    TYPE: ClassVar[str] = "latency_report"
    time: float = 0.0
    vertices: list[VertexLatency] = field(default_factory=list)
    max_latency: float | None = None
    violations: list[Any] = field(default_factory=list)

    def body(self) -> dict[str, Any]:
        vs = [dict(asdict(v), constraint=_finite_or_none(v.constraint), maximum=_finite_or_none(v.maximum))
              for v in self.vertices]
        return {"time": self.time, "vertices": vs, "max_latency": _finite_or_none(self.max_latency),
                "violations": self.violations}

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> LatencyReport:
        vs = []
        for k, v in enumerate(_list(_req(d, "vertices", ""), "vertices")):
            p = f"vertices[{k}]"
            v = _dict(v, p)
            c, m = v.get("constraint"), v.get("maximum")
            vs.append(VertexLatency(
                vertex=_vid(_req(v, "vertex", p + "."), f"{p}.vertex"),
                constraint=None if c is None else _num(c, f"{p}.constraint", minimum=0.0),
                current=_num(_req(v, "current", p + "."), f"{p}.current", minimum=0.0),
                maximum=None if m is None else _num(m, f"{p}.maximum", minimum=0.0),
                visits=_int(_req(v, "visits", p + "."), f"{p}.visits", minimum=0),
            ))
        ml = d.get("max_latency")
        return cls(time=_num(_req(d, "time", ""), "time", minimum=0.0), vertices=vs,
                   max_latency=None if ml is None else _num(ml, "max_latency", minimum=0.0),
                   violations=[_vid(x, f"violations[{i}]")
                               for i, x in enumerate(_list(d.get("violations", []), "violations"))])


@dataclass
class Detection(Message):
    """Event detection statistics (chapter 4) or an attack outcome (chapter 5).

    ``kind`` ``summary``: running totals of random events (``events``, ``detected``, ``reward``,
    ``available``) beside the predicted objective and a confidence interval.  ``kind``
    ``attack``: one attacker's outcome (``outcome`` ``captured``/``success``/``renege``).
    Extra statistics travel in ``data``.
    """

    TYPE: ClassVar[str] = "detection"
    kind: str = "summary"
    time: float = 0.0
    data: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> Detection:
        kind = _req(d, "kind", "")
        if kind not in ("summary", "event", "attack"):
            raise MessageError(f"kind: expected 'summary', 'event' or 'attack', got {_short(kind)}")
        return cls(kind=kind, time=_num(_req(d, "time", ""), "time", minimum=0.0),
                   data=_dict(d.get("data", {}), "data"))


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
        ev = d.get("events")
        if isinstance(ev, list) and len(ev) > limits.max_walk_length:
            raise MessageError(f"events: {len(ev)} entries, more than max_walk_length={limits.max_walk_length}")

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> DetectionReport:
        return cls(robot=_int(_req(d, "robot", ""), "robot", minimum=0),
                   vertex=_vid(_req(d, "vertex", ""), "vertex"),
                   time=_num(_req(d, "time", ""), "time", minimum=0.0),
                   events=[_event_id(e, f"events[{k}]")
                           for k, e in enumerate(_list(_req(d, "events", ""), "events", nonempty=True))])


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
        ev = d.get("events")
        if isinstance(ev, list) and len(ev) > limits.max_walk_length:
            raise MessageError(f"events: {len(ev)} entries, more than max_walk_length={limits.max_walk_length}")

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> TruthEvents:
        since = _num(_req(d, "since", ""), "since", minimum=0.0)
        t = _num(_req(d, "time", ""), "time", minimum=0.0)
        if t < since:
            raise MessageError(f"time: must be >= since ({since}), got {t}")
        evs = []
        for k, e in enumerate(_list(_req(d, "events", ""), "events")):
            p = f"events[{k}]"
            e = _dict(e, p)
            start = _num(_req(e, "start", p + "."), f"{p}.start", minimum=0.0)
            if not since <= start <= t:
                raise MessageError(f"{p}.start: must lie in [since, time] = [{since}, {t}], got {start}")
            evs.append(TruthEvent(id=_int(_req(e, "id", p + "."), f"{p}.id", minimum=0),
                                  vertex=_vid(_req(e, "vertex", p + "."), f"{p}.vertex"), start=start,
                                  duration=_num(_req(e, "duration", p + "."), f"{p}.duration", minimum=0.0)))
        params = {}
        for key in ("psi", "duration_scale"):
            params[key] = {k: _num(v, f"{key}.{k}", minimum=0.0) for k, v in _dict(d.get(key, {}), key).items()}
            if key == "duration_scale" and any(v == 0 for v in params[key].values()):
                raise MessageError("duration_scale: scales must be > 0")
        return cls(since=since, time=t, rate=_num(_req(d, "rate", ""), "rate", minimum=0.0), events=evs, **params)


@dataclass
class Token(Message):
    """Distributed local-move protocol message between robots (thesis 4.7, Algorithm 6).

    ``op`` is one of ``token`` (pass the token), ``propose``, ``accept``, ``reject``,
    ``commit``, ``state``; ``payload`` depends on ``op`` and is validated by the robot.
    """

    TYPE: ClassVar[str] = "token"
    op: str = "token"
    sender: int = 0
    receiver: int = -1
    seq: int = 0
    round: int = 0
    payload: dict[str, Any] = field(default_factory=dict)

    OPS: ClassVar[tuple[str, ...]] = ("token", "propose", "accept", "reject", "commit", "state", "abort")

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> Token:
        op = _req(d, "op", "")
        if op not in cls.OPS:
            raise MessageError(f"op: expected one of {list(cls.OPS)}, got {_short(op)}")
        return cls(op=op, sender=_int(_req(d, "sender", ""), "sender", minimum=0),
                   receiver=_int(d.get("receiver", -1), "receiver", minimum=-1),
                   seq=_int(d.get("seq", 0), "seq", minimum=0), round=_int(d.get("round", 0), "round", minimum=0),
                   payload=_dict(d.get("payload", {}), "payload"))


@dataclass
class Status(Message):
    """Robot / monitor status (``event``: ``robot_lost``, ``robot_back``, ``replan``, ``params``...)."""

    TYPE: ClassVar[str] = "status"
    event: str = ""
    time: float = 0.0
    data: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> Status:
        ev = _req(d, "event", "")
        if not isinstance(ev, str) or not ev:
            raise MessageError(f"event: expected a non-empty string, got {_short(ev)}")
        return cls(event=ev, time=_num(_req(d, "time", ""), "time", minimum=0.0),
                   data=_dict(d.get("data", {}), "data"))


MESSAGES: dict[str, type[Message]] = {
    c.TYPE: c for c in (Instance, Plan, Visit, Visits, LatencyReport, Detection, DetectionReport, TruthEvents, Token,
                         Status)
}


def parse_any(doc: str | bytes | dict[str, Any], limits: Limits | None = None) -> Message:
    """Parse a message of any known type from its ``type`` tag (MessageError on anything else)."""
    limits = limits or DEFAULT_LIMITS
    d = loads(doc, limits, tree=False) if isinstance(doc, (str, bytes, bytearray)) else doc
    t = d.get("type") if isinstance(d, dict) else None
    if not isinstance(t, str) or t not in MESSAGES:
        raise MessageError(f"type: expected one of {sorted(MESSAGES)}, got {_short(t if isinstance(d, dict) else d)}")
    return MESSAGES[t].from_doc(d, limits)
