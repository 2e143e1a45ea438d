"""The reactive-strategy interface shared by the robot node and the sim engine (STRATEGY_API.md).

A reactive strategy decides, each time its robot arrives at a vertex, which neighbour to go to
next (the peers' ``compute_next_vertex``, patrolling_sim ``PatrolAgent.cpp``).  The base class owns
what every strategy shares: the robot's view of the last visit times (its own visits and those its
peers told it about), the seeded random stream that breaks every tie, and the outbox of
:class:`TeamMessage` the caller sends through the comm model (``comm.py``).

Life cycle, as the callers drive it: ``start(v0, t0)`` once, then ``on_arrival(v0, t0)`` for the
first hop (``on_arrival`` also starts the strategy if ``start`` was not called); on every later
arrival at ``v`` at time ``t`` the caller first delivers every peer message due by ``t``
(``on_message``), then calls ``on_arrival(v, t)``, which records the visit, emits a ``visit``
message and returns a neighbour of ``v``; the caller then drains ``outbox()``.
Vertex ids are instance positions ``0..n-1`` throughout.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..instance.model import Instance

log = logging.getLogger("persmon.strategies")


class MessageError(ValueError):
    """A malformed team message (the receiver logs it and drops it)."""


@dataclass(frozen=True)
class TeamMessage:
    """What one robot tells the team (after the comm model: loss / delay / range, applied by the caller)."""

    sender: int
    time: float
    kind: str
    data: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"sender": self.sender, "time": self.time, "kind": self.kind, "data": self.data}

    @classmethod
    def from_dict(cls, doc: Any) -> TeamMessage:
        """Parse a JSON-decoded message; MessageError names the bad field."""
        if not isinstance(doc, Mapping):
            raise MessageError("team message: expected an object")
        try:
            sender = doc["sender"]
            time = doc["time"]
            kind = doc["kind"]
        except KeyError as exc:
            raise MessageError(f"team message: {exc.args[0]}: missing") from None
        if not isinstance(sender, int) or isinstance(sender, bool):
            raise MessageError(f"team message: sender: expected an integer robot id, got {sender!r}")
        if not isinstance(time, (int, float)) or isinstance(time, bool) or not math.isfinite(time):
            raise MessageError(f"team message: time: expected a finite number, got {time!r}")
        if not isinstance(kind, str) or not kind:
            raise MessageError(f"team message: kind: expected a non-empty string, got {kind!r}")
        data = doc.get("data", {})
        if not isinstance(data, Mapping):
            raise MessageError("team message: data: expected an object")
        return cls(sender=sender, time=float(time), kind=kind, data=dict(data))


def _param(params: Mapping[str, Any], key: str, default: float, *, lo: float | None = None,
           hi: float | None = None, integer: bool = False) -> Any:
    """A numeric strategy parameter, validated (ValueError naming ``params.<key>``)."""
    v = params.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"params.{key}: expected a finite number, got {v!r}")
    if integer and int(v) != v:
        raise ValueError(f"params.{key}: expected an integer, got {v!r}")
    if lo is not None and v < lo:
        raise ValueError(f"params.{key}: must be >= {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise ValueError(f"params.{key}: must be <= {hi}, got {v!r}")
    return int(v) if integer else float(v)


class Strategy:
    """Base class: the robot's idleness views, its rng, its outbox; subclasses override ``decide``.

    Two views of the last visit times, both starting at the start time (no vertex has been
    visited, so its idleness is the time since the plan started, as the peer's
    ``instantaneous_idleness`` starting at 0):

    * ``own_last`` - this robot's own visits only (the *conscientious* agents' individual idleness);
    * ``last`` - the shared view: own visits and every ``visit`` message heard from peers (and, for
      a ``global_knowledge`` strategy only, every visit fed by ``on_visit_global``).
    """

    name: ClassVar[str] = ""
    global_knowledge: ClassVar[bool] = False

    def __init__(self, inst: Instance, robot_id: int, team: Sequence[int],
                 params: Mapping[str, Any], rng: np.random.Generator) -> None:
        if not isinstance(inst, Instance):
            raise TypeError("inst: expected a persmon Instance")
        self.inst = inst
        self.n = inst.n
        self.robot_id = int(robot_id)
        self.team = self._check_team(team)
        self.params: dict[str, Any] = dict(params or {})
        self.rng = rng
        self.current: int | None = None
        self.now = 0.0
        self.start_time = 0.0
        self.started = False
        self.last = np.zeros(self.n)
        self.own_last = np.zeros(self.n)
        self.visits_heard = 0
        self._out: list[TeamMessage] = []
        self._nbrs = [inst.neighbours(i) for i in range(self.n)]
        for i, nb in enumerate(self._nbrs):
            if not nb:
                raise ValueError(f"instance {inst.name!r}: vertex {inst.ids[i]!r} has no out-neighbour; "
                                 "a reactive strategy needs every vertex to have one")
        self.initial_team = self.team
        self.setup()

    def setup(self) -> None:
        """Subclass hook: the strategy's own state and parameters (called at the end of ``__init__``)."""

    # ------------------------------------------------------------------ helpers
    def _check_team(self, team: Sequence[int]) -> tuple[int, ...]:
        t = tuple(sorted({int(r) for r in team}))
        if self.robot_id not in t:
            raise ValueError(f"team: robot {self.robot_id} is not in the team {list(t)}")
        return t

    def _vertex(self, v: Any, where: str) -> int:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= int(v) < self.n:
            raise ValueError(f"{where}: expected a vertex position 0..{self.n - 1}, got {v!r}")
        return int(v)

    def neighbours(self, v: int) -> list[int]:
        """Out-neighbours of ``v`` (positions, ascending)."""
        return self._nbrs[v]

    def idleness(self, now: float | None = None) -> np.ndarray:
        """Shared-view idleness of every vertex at ``now`` (default: the last arrival time)."""
        return (self.now if now is None else now) - self.last

    def own_idleness(self, now: float | None = None) -> np.ndarray:
        """Idleness from this robot's own visits only."""
        return (self.now if now is None else now) - self.own_last

    def choose(self, candidates: Sequence[int]) -> int:
        """One of ``candidates`` uniformly by the robot's rng (the tie-break of every strategy)."""
        c = sorted(candidates)
        if not c:
            raise ValueError("choose: no candidate")
        return c[0] if len(c) == 1 else int(c[int(self.rng.integers(len(c)))])

    def argmax_choice(self, candidates: Sequence[int], score: Mapping[int, float] | Sequence[float],
                      *, rtol: float = 1e-9) -> int:
        """The candidate of largest ``score``; ties (within ``rtol`` relative) by the rng."""
        vals = {c: float(score[c]) for c in candidates}
        best = max(vals.values())
        tol = rtol * max(1.0, abs(best))
        return self.choose([c for c, s in vals.items() if s >= best - tol])

    def team_starts(self) -> dict[int, int]:
        """Start vertex of every robot of the initial team: ``params["start"]`` (a list in team order,
        or a mapping robot -> vertex) if given, else the planner's spread
        ``spread_starts(inst, team_size, params.get("seed", 0))`` (STRATEGY_API.md)."""
        st = self.params.get("start")
        team = self.initial_team
        if st is None:
            sp = spread_starts(self.inst, len(team), int(self.params.get("seed", 0)))
            return {r: sp[k] for k, r in enumerate(team)}
        if isinstance(st, Mapping):
            out = {int(r): self._vertex(v, f"params.start[{r}]") for r, v in st.items()}
        elif isinstance(st, Sequence) and not isinstance(st, str):
            if len(st) != len(team):
                raise ValueError(f"params.start: expected {len(team)} start vertices (one per robot), got {len(st)}")
            out = {r: self._vertex(v, f"params.start[{k}]") for k, (r, v) in enumerate(zip(team, st))}
        else:
            raise ValueError(f"params.start: expected a list or a mapping of start vertices, got {st!r}")
        missing = [r for r in team if r not in out]
        if missing:
            raise ValueError(f"params.start: no start vertex for robots {missing}")
        return out

    def first_hop(self, vertex: int, target: int) -> int:
        """The next vertex on a shortest path from ``vertex`` to ``target`` (``target != vertex``)."""
        return self.inst.path(vertex, target)[1]

    def send(self, kind: str, data: dict[str, Any]) -> None:
        """Queue a message to the team (the caller applies the comm model)."""
        self._out.append(TeamMessage(sender=self.robot_id, time=self.now, kind=kind, data=data))

    def record_visit(self, robot: int, vertex: int, time: float) -> None:
        """Fold one visit into the views (a later visit time wins; older news changes nothing)."""
        if time > self.last[vertex]:
            self.last[vertex] = time
        if robot == self.robot_id and time > self.own_last[vertex]:
            self.own_last[vertex] = time

    # ------------------------------------------------------------------ interface
    def start(self, vertex: int, time: float) -> None:
        """The robot's initial vertex at plan start (no visit recorded: ``on_arrival`` does that)."""
        v = self._vertex(vertex, "start vertex")
        self.current = v
        self.now = self.start_time = float(time)
        np.maximum(self.last, self.start_time, out=self.last)  # news heard before the start is kept
        np.maximum(self.own_last, self.start_time, out=self.own_last)
        self.started = True
        self.on_start(v, float(time))

    def on_start(self, vertex: int, time: float) -> None:
        """Subclass hook: called once by ``start``."""

    def on_message(self, msg: TeamMessage, now: float) -> None:
        """A peer's message delivered at ``now``; malformed ones are logged and dropped."""
        if msg.sender == self.robot_id:
            return
        try:
            if msg.kind == "visit":
                v = self._vertex(msg.data.get("vertex"), "visit message: data.vertex")
                t = msg.data.get("time", msg.time)
                if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
                    raise MessageError(f"visit message: data.time: expected a finite number, got {t!r}")
                self.record_visit(msg.sender, v, float(t))
                self.visits_heard += 1
            self.handle(msg, now)
        except (ValueError, KeyError, TypeError) as exc:
            log.warning("robot %d (%s): dropped a malformed %r message from robot %d: %s",
                        self.robot_id, self.name, msg.kind, msg.sender, exc)

    def handle(self, msg: TeamMessage, now: float) -> None:
        """Subclass hook: a peer's message (``visit`` ones are already folded into ``last``)."""

    def on_visit_global(self, robot: int, vertex: int, time: float) -> None:
        """Any robot's visit, fed only to ``global_knowledge`` strategies (the caller's ground truth)."""
        self.record_visit(int(robot), self._vertex(vertex, "on_visit_global: vertex"), float(time))

    def on_arrival(self, vertex: int, time: float) -> int:
        """Record the visit, tell the team, and return the next vertex: a neighbour of ``vertex``."""
        v = self._vertex(vertex, "on_arrival: vertex")
        if not self.started:
            self.start(v, time)
        self.current = v
        self.now = float(time)
        self.record_visit(self.robot_id, v, self.now)
        self.send("visit", {"vertex": v, "time": self.now})
        nxt = int(self.decide(v, self.now))
        if nxt == v or nxt not in self._nbrs[v]:
            raise RuntimeError(f"{self.name}: decided {nxt} from {v}, which is not a neighbour")
        return nxt

    def decide(self, vertex: int, time: float) -> int:
        """Subclass hook: the next neighbour of ``vertex``."""
        raise NotImplementedError

    def on_team_change(self, team: Sequence[int], now: float) -> None:
        """Robots left (attrition or loss): ``team`` is the remaining team, this robot included."""
        self.team = self._check_team(team)
        self.now = max(self.now, float(now))
        self.team_changed(now)

    def team_changed(self, now: float) -> None:
        """Subclass hook after ``on_team_change``."""

    def outbox(self) -> list[TeamMessage]:
        """Drain the messages to send (all with this robot as sender)."""
        out, self._out = self._out, []
        return out


# ---------------------------------------------------------------------- registry
REACTIVE_ALGORITHMS: tuple[str, ...] = (
    "random", "cr", "hcr", "hpcc", "cgg", "msp", "gbs", "sebs", "cbls", "dtag", "dtap", "ahpa",
)
STRATEGIES: dict[str, type[Strategy]] = {}


def register(cls: type[Strategy]) -> type[Strategy]:
    """Class decorator: add a strategy to STRATEGIES under its ``name``."""
    if cls.name not in REACTIVE_ALGORITHMS:
        raise ValueError(f"register: {cls.name!r} is not in REACTIVE_ALGORITHMS")
    STRATEGIES[cls.name] = cls
    return cls


def make_strategy(name: str, inst: Instance, robot_id: int, team: Sequence[int],
                  params: Mapping[str, Any], rng: np.random.Generator) -> Strategy:
    """A strategy by its patrolling_sim name; ValueError naming ``algorithm`` when unknown."""
    from . import _load_all

    _load_all()
    cls = STRATEGIES.get(name)
    if cls is None:
        raise ValueError(f"algorithm: unknown reactive strategy {name!r} (known: {', '.join(REACTIVE_ALGORITHMS)})")
    return cls(inst, robot_id, team, params, rng)


def spread_starts(inst: Instance, team_size: int, seed: int = 0) -> list[int]:
    """``team_size`` start vertices spread over the graph: farthest-point sampling on the metric closure.

    The first is drawn by ``numpy.random.default_rng(seed)``; each next one maximises its distance
    (symmetrised, ``min(d(u,v), d(v,u))``) to those already chosen, ties to the lowest position.  With
    more robots than vertices the list wraps around (robots share start vertices).
    """
    if isinstance(team_size, bool) or not isinstance(team_size, (int, np.integer)) or team_size < 1:
        raise ValueError(f"team_size: expected an integer >= 1, got {team_size!r}")
    n = inst.n
    D = inst.distance
    D = np.minimum(D, D.T)
    D = np.where(np.isfinite(D), D, 1e18)
    order = [int(np.random.default_rng(seed).integers(n))]
    near = D[order[0]].copy()
    while len(order) < min(team_size, n):
        near[order] = -1.0
        k = int(np.argmax(near))
        order.append(k)
        near = np.minimum(near, D[k])
    return [order[i % n] for i in range(int(team_size))]
