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

from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

from ._base import (  # noqa: F401 (re-exported: the message API lives here)
    _INT_BOUND,
    DEFAULT_LIMITS,
    SCHEMA_VERSION,
    Limits,
    Message,
    MessageError,
    _cap_entries,
    _dict,
    _finite_or_none,
    _int,
    _join,
    _list,
    _num,
    _req,
    _short,
    _str,
    _vid,
    check_tree,
    loads,
    number,
)
from .sensing import DetectionReport, TruthEvent, TruthEvents  # noqa: F401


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
class RobotReactive:
    """One robot of a reactive plan: its vertex id at the plan's start."""

    robot: int
    start: Any


@dataclass
class Plan(Message):
    """A patrol plan on ``/persmon/plan``: ``kind`` ``walks`` (chapter 3), ``markov`` (4-5) or ``reactive``
    (the field's strategies: each robot picks its next vertex on arrival; ``algorithm`` names the strategy,
    ``params`` its parameters, each robot entry ``{robot, start}``; ``algorithm``/``params`` are in the
    document of reactive plans only).

    ``start_time`` is the simulated time at which robots switch to this plan (walk phases are
    relative to it); ``plan_id`` increases with every re-plan.  ``info`` carries planner
    details (algorithm, runtime, predicted latencies...) and is not validated.
    """

    TYPE: ClassVar[str] = "plan"
    kind: str = "walks"
    robots: list[RobotWalk | RobotChain | RobotReactive] = field(default_factory=list)
    plan_id: int = 0
    start_time: float = 0.0
    instance_name: str = ""
    info: dict[str, Any] = field(default_factory=dict)
    algorithm: str = ""  # reactive plans: the strategy's name
    params: dict[str, Any] = field(default_factory=dict)  # reactive plans: the strategy's parameters

    KINDS: ClassVar[tuple[str, ...]] = ("walks", "markov", "reactive")

    def body(self) -> dict[str, Any]:
        out = {
            "kind": self.kind, "plan_id": self.plan_id, "start_time": self.start_time,
            "instance_name": self.instance_name, "robots": [asdict(r) for r in self.robots],
            "info": self.info,
        }
        if self.kind == "reactive":
            out.update(algorithm=self.algorithm, params=self.params)
        return out

    def robot(self, rid: int) -> RobotWalk | RobotChain | RobotReactive | None:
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
        if kind not in cls.KINDS:
            raise MessageError(f"kind: expected 'walks', 'markov' or 'reactive', got {_short(kind)}")
        algorithm, params = "", {}
        if kind == "reactive":
            algorithm = _str(_req(d, "algorithm", ""), "algorithm")
            if not algorithm:
                raise MessageError("algorithm: must not be empty")
            params = _dict(d.get("params", {}), "params")
        robots_raw = _list(_req(d, "robots", ""), "robots")
        robots: list[RobotWalk | RobotChain | RobotReactive] = []
        seen: set[int] = set()
        for k, r in enumerate(robots_raw):
            p = f"robots[{k}]"
            r = _dict(r, p)
            rid = _int(_req(r, "robot", p + "."), f"{p}.robot", minimum=0)
            if rid in seen:
                raise MessageError(f"{p}.robot: duplicate robot id {rid}")
            seen.add(rid)
            if kind == "reactive":
                robots.append(RobotReactive(rid, _vid(_req(r, "start", p + "."), f"{p}.start")))
            elif kind == "walks":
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
            info=_dict(d.get("info", {}), "info"), algorithm=algorithm, params=params,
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
        _cap_entries(d, "visits", limits, "visits")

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


@dataclass
class TeamMsg(Message):
    """A reactive strategy's message to the team on ``/persmon/team`` (the library's
    ``strategies.base.TeamMessage`` on the wire): ``sender`` robot id, ``time`` (sim s sent), ``kind``
    (``visit``, ``intention``, ``bid``, ...), ``data`` (the strategy's payload; vertex ids are instance
    positions, checked by the receiving robot), ``xy`` the sender's position when it sent it (for the
    receiver's ``comm_range``) and ``plan_id`` (messages of another plan are dropped)."""

    TYPE: ClassVar[str] = "team"
    sender: int = 0
    time: float = 0.0
    kind: str = ""
    data: dict[str, Any] = field(default_factory=dict)
    xy: list[float] = field(default_factory=list)
    plan_id: int = 0

    @classmethod
    def parse(cls, d: dict[str, Any], limits: Limits = DEFAULT_LIMITS) -> TeamMsg:
        kind = _req(d, "kind", "")
        if not isinstance(kind, str) or not kind:
            raise MessageError(f"kind: expected a non-empty string, got {_short(kind)}")
        xy = _list(d.get("xy", []), "xy")
        if len(xy) not in (0, 2):
            raise MessageError(f"xy: expected [x, y] or [], got {len(xy)} values")
        return cls(sender=_int(_req(d, "sender", ""), "sender", minimum=0),
                   time=_num(_req(d, "time", ""), "time", minimum=0.0), kind=kind,
                   data=_dict(d.get("data", {}), "data"), xy=[_num(x, f"xy[{i}]") for i, x in enumerate(xy)],
                   plan_id=_int(d.get("plan_id", 0), "plan_id", minimum=0))


MESSAGES: dict[str, type[Message]] = {
    c.TYPE: c for c in (Instance, Plan, Visit, Visits, LatencyReport, Detection, DetectionReport, TruthEvents, Token,
                         Status, TeamMsg)
}


def parse_any(doc: str | bytes | dict[str, Any], limits: Limits | None = None) -> Message:
    """Parse a message of any known type from its ``type`` tag (MessageError on anything else)."""
    limits = limits or DEFAULT_LIMITS
    d = loads(doc, limits, tree=False) if isinstance(doc, (str, bytes, bytearray)) else doc
    t = d.get("type") if isinstance(d, dict) else None
    if not isinstance(t, str) or t not in MESSAGES:
        raise MessageError(f"type: expected one of {sorted(MESSAGES)}, got {_short(t if isinstance(d, dict) else d)}")
    return MESSAGES[t].from_doc(d, limits)
