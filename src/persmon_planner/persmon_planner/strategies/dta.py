"""Dynamic Task Assignment: ``dtag`` (greedy) and ``dtap`` (SSI auctions with partitions).

A. Farinelli, L. Iocchi, D. Nardi, "Distributed on-line dynamic task assignment for multi-robot
patrolling", Autonomous Robots 41(6), 2017; patrolling_sim ``DTAGreedy_Agent.cpp``,
``SSIPatrolAgent.cpp``, ``DTASSIPart_Agent.cpp`` and ``params/DTA/*.params``.

Both keep the team's idleness estimate and share it: on every arrival a robot sends a state
message with its whole last-visit table and its goal (``dtag_state`` / ``dtap_state``); a receiver
keeps the later of each pair of times (the peer's ``min`` of idleness values) and takes the
sender's goal as visited now (the peer zeroes its idleness), so the table spreads by gossip and
survives lost messages.  Goals are far vertices; the robot walks the shortest path to its goal
(visiting the vertices on the way) and decides again when it gets there.

* ``dtag``: goal = argmax over vertices ``v != u`` of ``theta_idleness idl(v) + theta_navigation
  d(u, v) + theta_distance_from_origin |xy(v) - xy(origin)|`` (peer defaults 1, -0.75, -5; the
  origin is the robot's start vertex).  When a peer announces the same goal as this robot's, the
  robot drops its goal and chooses again at its next vertex (the peer cancels and re-plans at
  once; a moving robot here decides at vertices).  If both announced it, the lower robot id keeps
  it (the peer has both re-plan).
* ``dtap``: sequential single-item (SSI) auctions.  The utility of a candidate goal ``v`` from
  ``u`` is ``theta_idleness idl(v) + theta_hop hops(u, v) n`` (peer defaults 1, -2).  A robot's bid
  for ``v`` is 0 for its current goal and its next one (it goes there anyway), else
  ``d(v, center) (k + 1)`` with ``k`` its tasks (the vertices whose best known bid is its own) and
  ``center`` the vertex among its current vertex and its tasks of least total distance to its
  tasks; so tasks cluster into territories (the partitions).  The best bid is the lowest; a new
  bid replaces the best one only if ``best >= (1 + hist) bid`` (hysteresis, peer default 0).
  A task request ``dtap_request {vertex, bid}`` makes each receiver record the sender's bid,
  compute its own and, if its own is now the best, answer ``dtap_bid {vertex, bid}``.
  The auction is pipelined as in the peer (``next_next_vertex``): on reaching its goal, the robot
  takes the next goal it requested on the previous leg if it still holds the best bid for it;
  otherwise it walks the candidates in order of utility and takes the first whose known best bid
  it beats (or holds), or one passing the peer's greedy test (adjacent, idleness above mean +
  2 std, no zero bid of another robot), and requests it; then it requests its next goal after
  that.  The peer instead waits ``timeout`` seconds for bids while standing still, and re-auctions;
  a robot here never waits (its bids come in while it travels).  Bids of robots that left the team
  are dropped (``on_team_change``), so their territories are re-auctioned.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..instance.model import Instance
from .base import Strategy, TeamMessage, _param, register

_HOPS: dict[int, tuple[Instance, np.ndarray]] = {}


def hop_matrix(inst: Instance) -> np.ndarray:
    """Number of edges on the shortest (by length) path between every pair (the peer's ``compute_hops``)."""
    got = _HOPS.get(id(inst))
    if got is not None and got[0] is inst:
        return got[1]
    d, pred = inst._apsp
    n = inst.n
    H = np.zeros((n, n), dtype=int)
    for i in range(n):
        for j in np.argsort(d[i], kind="stable"):
            if j != i and np.isfinite(d[i, j]):
                H[i, j] = H[i, pred[i, j]] + 1
    if len(_HOPS) > 32:
        _HOPS.clear()
    _HOPS[id(inst)] = (inst, H)
    return H


class _DTABase(Strategy):
    """Goal following and the shared last-visit table (gossip) of both DTA strategies."""

    state_kind = ""

    def setup(self) -> None:
        self.goal: int | None = None

    def merge_state(self, msg: TeamMessage) -> int | None:
        last = msg.data.get("last")
        if not isinstance(last, list) or len(last) != self.n:
            raise ValueError(f"{msg.kind} message: data.last: expected {self.n} visit times")
        arr = np.asarray(last, dtype=float)
        if not np.isfinite(arr).all():
            raise ValueError(f"{msg.kind} message: data.last: expected finite numbers")
        np.maximum(self.last, arr, out=self.last)
        g = msg.data.get("goal")
        if g is None:
            return None
        g = self._vertex(g, f"{msg.kind} message: data.goal")
        self.last[g] = max(self.last[g], msg.time)
        return g

    def send_state(self) -> None:
        self.send(self.state_kind, {"last": [float(x) for x in self.last], "goal": self.goal})

    def choose_goal(self, vertex: int, time: float) -> int:
        raise NotImplementedError

    def decide(self, vertex: int, time: float) -> int:
        if self.goal is None or self.goal == vertex:
            self.goal = self.choose_goal(vertex, time)
            self.send_state()
        return self.first_hop(vertex, self.goal)


@register
class DTAGreedy(_DTABase):
    name = "dtag"
    state_kind = "dtag_state"

    def setup(self) -> None:
        super().setup()
        self.theta_idl = _param(self.params, "theta_idleness", 1.0)
        self.theta_cost = _param(self.params, "theta_navigation", -0.75)
        self.theta_odist = _param(self.params, "theta_distance_from_origin", -5.0)
        self.origin: np.ndarray | None = None

    def on_start(self, vertex: int, time: float) -> None:
        self.origin = self.inst.xy[vertex]

    def utility(self, vertex: int, time: float) -> np.ndarray:
        odist = np.linalg.norm(self.inst.xy - self.origin, axis=1)
        return (self.theta_idl * self.idleness(time) + self.theta_cost * self.inst.distance[vertex]
                + self.theta_odist * odist)

    def choose_goal(self, vertex: int, time: float) -> int:
        u = self.utility(vertex, time)
        return self.argmax_choice([v for v in range(self.n) if v != vertex], u)

    def handle(self, msg: TeamMessage, now: float) -> None:
        if msg.kind != self.state_kind:
            return
        g = self.merge_state(msg)
        if g is not None and g == self.goal and g != self.current and msg.sender < self.robot_id:
            self.goal = None  # the peer's conflict rule: give the goal up, choose again at the next vertex


@register
class DTASSIPartition(_DTABase):
    name = "dtap"
    state_kind = "dtap_state"
    request_kind = "dtap_request"
    bid_kind = "dtap_bid"

    def setup(self) -> None:
        super().setup()
        self.theta_idl = _param(self.params, "theta_idleness", 1.0)
        self.theta_hop = _param(self.params, "theta_hop", -2.0)
        self.hist = _param(self.params, "hist", 0.0, lo=0.0)
        self.hops = hop_matrix(self.inst)
        self.bids: dict[int, tuple[float, int]] = {}
        self.pending: int | None = None
        self.center: int | None = None

    # ---------------------------------------------------------------- bids and tasks
    def tasks(self) -> list[int]:
        return sorted(v for v, (_, r) in self.bids.items() if r == self.robot_id)

    def compute_center(self) -> int:
        """Among the current vertex and the tasks, the one of least total distance to the tasks."""
        tasks = self.tasks()
        here = self.current if self.current is not None else 0
        if not tasks:
            return here
        D = self.inst.distance
        cands = [here] + [t for t in tasks if t != here]
        return min(cands, key=lambda c: (sum(D[c, t] for t in tasks), cands.index(c)))

    def bid(self, v: int) -> float:
        """0 for the goal and the next goal; else ``d(v, center) (k + 1)``."""
        if v == self.goal or v == self.pending:
            return 0.0
        if self.center is None:
            self.center = self.compute_center()
        return float(self.inst.distance[v, self.center]) * (len(self.tasks()) + 1)

    def update_bids(self, v: int, value: float, robot: int) -> None:
        """Keep the lowest bid, replaced only when ``best >= (1 + hist) value``."""
        cur = self.bids.get(v)
        if cur is None or cur[0] >= (1.0 + self.hist) * value:
            before = cur is not None and cur[1] == self.robot_id
            self.bids[v] = (float(value), int(robot))
            if before != (robot == self.robot_id):
                self.center = self.compute_center()

    def force_bid(self, v: int, value: float) -> None:
        before = v in self.bids and self.bids[v][1] == self.robot_id
        self.bids[v] = (float(value), self.robot_id)
        if not before:
            self.center = self.compute_center()

    def utility(self, frm: int, time: float) -> np.ndarray:
        return self.theta_idl * self.idleness(time) + self.theta_hop * self.hops[frm] * self.n

    def greedy_ok(self, frm: int, v: int, time: float) -> bool:
        """The peer's ``greedy_best_bid``: adjacent, idleness above mean + 2 std, no zero bid of another."""
        idl = self.idleness(time)
        high = idl[v] > idl.mean() + 2.0 * idl.std()
        b = self.bids.get(v)
        conflict = b is not None and b[0] == 0.0 and b[1] != self.robot_id
        return bool(self.hops[frm, v] <= 1 and high and not conflict)

    def ranked(self, frm: int, exclude: set[int], time: float) -> list[int]:
        """Candidates by decreasing utility from ``frm``; equal utilities in the rng's order."""
        u = self.utility(frm, time)
        cands = [v for v in range(self.n) if v not in exclude]
        perm = self.rng.permutation(len(cands))
        shuffled = [cands[k] for k in perm]
        return sorted(shuffled, key=lambda v: -u[v])

    def auction(self, frm: int, exclude: set[int], time: float) -> int:
        """The first candidate from ``frm`` this robot wins on what it knows (or greedy); requested."""
        ranked = self.ranked(frm, exclude, time)
        for c in ranked:
            if self.greedy_ok(frm, c, time):
                return c
            mine = self.bid(c)
            cur = self.bids.get(c)
            if cur is None or cur[1] == self.robot_id or cur[0] >= (1.0 + self.hist) * mine:
                self.force_bid(c, mine)
                self.send(self.request_kind, {"vertex": c, "bid": mine})
                return c
        return ranked[0]

    def choose_goal(self, vertex: int, time: float) -> int:
        p, self.pending, self.goal = self.pending, None, None
        if p is not None and p != vertex and self.bids.get(p, (0.0, -1))[1] == self.robot_id:
            goal = p
        else:
            goal = self.auction(vertex, {vertex}, time)
        self.goal = goal
        self.pending = self.auction(goal, {vertex, goal}, time) if self.n > 2 else None
        return goal

    # ---------------------------------------------------------------- messages
    def handle(self, msg: TeamMessage, now: float) -> None:
        if msg.kind == self.state_kind:
            self.merge_state(msg)
        elif msg.kind in (self.request_kind, self.bid_kind):
            v = self._vertex(msg.data.get("vertex"), f"{msg.kind} message: data.vertex")
            b = _number(msg.data.get("bid"), f"{msg.kind} message: data.bid")
            self.update_bids(v, b, msg.sender)
            if msg.kind == self.request_kind:
                self.update_bids(v, self.bid(v), self.robot_id)
                if self.bids[v][1] == self.robot_id:
                    self.send(self.bid_kind, {"vertex": v, "bid": self.bids[v][0]})

    def team_changed(self, now: float) -> None:
        self.bids = {v: b for v, b in self.bids.items() if b[1] in self.team}
        self.center = self.compute_center()


def _number(x: Any, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0:
        raise ValueError(f"{where}: expected a finite number >= 0, got {x!r}")
    return float(x)
