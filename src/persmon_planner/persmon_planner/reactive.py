"""One robot of a reactive plan, without ROS: what the robot node (and the sim engine) do at each arrival.

A reactive plan (``Plan`` kind ``reactive``: the field's strategies, ``persmon_planner.strategies``)
gives each robot a start vertex and a strategy; the robot decides its next vertex on arrival.
:class:`ReactiveAgent` holds one robot's strategy, its :class:`~persmon_planner.strategies.CommModel`
and its inbox, and says what the robot may know, as STRATEGY_API.md fixes it:

* a peer's message goes through the receiving robot's comm model when it is *received*
  (:meth:`ReactiveAgent.receive`): dropped (loss, range) or queued with its delivery time
  ``msg.time + comm_delay``, never earlier than its receipt (a message cannot be acted on before it
  is heard: between processes it comes a little after it was sent);
* on every arrival (:meth:`ReactiveAgent.arrive`) the inbox delivers every message due by then
  (``on_message``, in delivery order), then the strategy decides (``on_arrival``: the next
  neighbour); its messages (a ``visit`` each arrival, and the strategy's own) are drained by
  :meth:`ReactiveAgent.outbox` for the caller to send.

:class:`IdealReactive` adds ideal motion: an edge (u, v) takes ``inst.length_matrix[u, v]`` sim s,
so the arrivals up to any time follow from the decisions (:meth:`IdealReactive.advance`) and the
position is interpolated between the two vertices (:meth:`IdealReactive.position`).  A robot driving a
base uses :class:`ReactiveAgent` alone: the base reports the arrivals.

Ties are broken by the strategy's own stream, ``numpy.random.default_rng([seed, robot_id, plan_id])``,
and the comm model's loss by ``default_rng([seed, robot_id, plan_id, 1])``: a run is reproducible
from its seed (up to the order in which messages reach a robot between processes).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .instance.model import Instance


def agent_rngs(seed: int, robot_id: int, plan_id: int = 0) -> tuple[np.random.Generator, np.random.Generator]:
    """(strategy stream, comm-model stream) of one robot for one plan."""
    return (np.random.default_rng([int(seed), int(robot_id), int(plan_id)]),
            np.random.default_rng([int(seed), int(robot_id), int(plan_id), 1]))


class ReactiveAgent:
    """One robot's strategy, comm model and inbox (see the module docstring).

    ``comm``: a ``{comm_loss, comm_delay, comm_range}`` mapping or a CommModel (None: ideal)."""

    def __init__(self, inst: Instance, robot_id: int, team: Sequence[int], algorithm: str,
                 params: Mapping[str, Any] | None = None, *, seed: int = 0, plan_id: int = 0,
                 comm: Any = None) -> None:
        from .strategies import CommModel, make_strategy

        rng, comm_rng = agent_rngs(seed, robot_id, plan_id)
        self.inst = inst
        self.robot_id = int(robot_id)
        self.algorithm = algorithm
        self.strategy = make_strategy(algorithm, inst, self.robot_id, list(team), dict(params or {}), rng)
        if comm is None or isinstance(comm, Mapping):
            comm = CommModel.from_params(comm or {}, comm_rng)
        self.comm = comm
        self.inbox: list[tuple[float, int, Any]] = []  # heap of (delivery time, seq, TeamMessage)
        self.seq = 0
        self.received = 0
        self.dropped = 0
        self.delivered = 0
        self.team = tuple(sorted({int(r) for r in team}))

    @property
    def global_knowledge(self) -> bool:
        """The strategy assumes every robot's visits (``hpcc``): the caller feeds ``on_visit_global``."""
        return bool(getattr(self.strategy, "global_knowledge", False))

    def start(self, vertex: int, time: float) -> None:
        self.strategy.start(int(vertex), float(time))

    def receive(self, msg: Any, now: float, sender_xy: Sequence[float] | None = None,
                receiver_xy: Sequence[float] | None = None) -> bool:
        """A peer's message heard at ``now``: through the comm model into the inbox (False: dropped).
        Own messages and those of robots outside the team are ignored (False)."""
        if msg.sender == self.robot_id:
            return False
        self.received += 1
        when = self.comm.deliver(msg, sender_xy, receiver_xy)
        if when is None:
            self.dropped += 1
            return False
        heapq.heappush(self.inbox, (max(float(when), float(now)), self.seq, msg))
        self.seq += 1
        return True

    def deliver_due(self, t: float) -> int:
        """Hand the strategy every queued message due by ``t`` (in delivery order); how many."""
        k = 0
        while self.inbox and self.inbox[0][0] <= t:
            when, _, msg = heapq.heappop(self.inbox)
            self.strategy.on_message(msg, when)
            k += 1
        self.delivered += k
        return k

    def arrive(self, vertex: int, time: float) -> int:
        """At ``vertex`` at ``time``: deliver what is due, then the strategy's next vertex (a neighbour)."""
        self.deliver_due(time)
        nxt = int(self.strategy.on_arrival(int(vertex), float(time)))
        if nxt == vertex or not math.isfinite(float(self.inst.length_matrix[vertex, nxt])):
            raise RuntimeError(f"{self.algorithm}: robot {self.robot_id} chose {nxt} from {vertex}: not a neighbour")
        return nxt

    def visit_global(self, robot: int, vertex: int, time: float) -> None:
        """A visit of any robot, for a ``global_knowledge`` strategy only (measurement, not a message)."""
        if self.global_knowledge:
            self.strategy.on_visit_global(int(robot), int(vertex), float(time))

    def team_change(self, team: Sequence[int], now: float) -> bool:
        """The robots left (this one among them); True if the team changed."""
        t = tuple(sorted({int(r) for r in team} | {self.robot_id}))
        if t == self.team:
            return False
        self.team = t
        self.strategy.on_team_change(list(t), float(now))
        return True

    def outbox(self) -> list[Any]:
        return self.strategy.outbox()

    def stats(self) -> dict[str, int]:
        return {"received": self.received, "dropped": self.dropped, "delivered": self.delivered,
                "queued": len(self.inbox)}


class IdealReactive:
    """A reactive robot with ideal motion: arrivals follow from the decisions and the edge lengths.

    ``advance(t)`` makes every arrival up to ``t`` (inclusive) and returns them as ``(vertex, time)``;
    the first is the start vertex at the start time."""

    def __init__(self, agent: ReactiveAgent, start_vertex: int, start_time: float) -> None:
        self.agent = agent
        self.inst = agent.inst
        self.xy = None
        self.prev: tuple[int, float] | None = None  # (vertex, time) of the last arrival
        self.next_vertex = int(start_vertex)
        self.next_time = float(start_time)
        agent.start(self.next_vertex, self.next_time)

    def advance(self, t: float) -> list[tuple[int, float]]:
        out = []
        L = self.inst.length_matrix
        while self.next_time <= t:
            v, ta = self.next_vertex, self.next_time
            out.append((v, ta))
            nxt = self.agent.arrive(v, ta)
            self.prev = (v, ta)
            self.next_vertex, self.next_time = nxt, ta + max(float(L[v, nxt]), 1e-9)
        return out

    def position(self, t: float, xy: np.ndarray) -> tuple[float, float]:
        """Where the robot is at ``t`` (between its last arrival and the next; ``xy`` vertex positions)."""
        if self.prev is None:
            p = xy[self.next_vertex]
            return float(p[0]), float(p[1])
        u, tu = self.prev
        f = min(1.0, max(0.0, (t - tu) / max(self.next_time - tu, 1e-12)))
        p = (1 - f) * xy[u] + f * xy[self.next_vertex]
        return float(p[0]), float(p[1])
