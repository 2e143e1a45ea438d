"""The Bayesian family of Portugal and Rocha: ``gbs``, ``sebs`` and ``cbls``.

* ``gbs`` - Greedy Bayesian Strategy (D. Portugal, R. P. Rocha, "Distributed multi-robot patrol: a
  scalable and fault-tolerant framework", RAS 61(12), 2013; patrolling_sim ``GBS_Agent.cpp``,
  ``algorithms.cpp: greedy_bayesian_strategy``).  For each neighbour ``v`` the gain is
  ``g = idl(v) / max(c(u, v), edge_min)`` and ``P(move | g) = G1 exp(ln(1/G1) g / G2)`` for
  ``g < G2``, else 1; the robot goes to the neighbour of largest ``P`` (ties: rng).  The idleness
  is the team's (own visits and the peers' ``visit`` messages).
* ``sebs`` - State Exchange Bayesian Strategy (same paper; ``SEBS_Agent.cpp``,
  ``state_exchange_bayesian_strategy``): as gbs, and every robot also tells its next vertex (an
  ``intention`` message); a neighbour that ``k > 0`` other robots intend to visit has its
  probability multiplied by ``P(state | k) = 2^(R - k) / (2^R - 1)``, ``R`` the team size.
* ``cbls`` - Concurrent Bayesian Learning Strategy (D. Portugal, R. P. Rocha, "Cooperative
  multi-robot patrol with Bayesian learning", Autonomous Robots 40(5), 2016; ``CBLS_Agent.cpp``,
  ``learning_algorithm`` and ``update_likelihood_new``).  Each robot learns a likelihood over arcs
  ``u -> v`` (weights start at 1, kept in [0.5, 2], normalised over all arcs).  At a decision the
  candidates are the neighbours no other robot intends to visit (all, if every one is claimed);
  the prior of a candidate ``v`` is its look-ahead average idleness ``0.75 a(v) + 0.25 max a(w)``
  over its unclaimed neighbours ``w`` (``a`` = mean of the closed idleness intervals and the open
  one), normalised (uniform while all are ~0); posterior = prior x likelihood of ``u -> v``; the
  robot takes the largest posterior, ties to the shortest edge, then the rng.  The normalised
  entropy ``H`` of the posterior sets the step of the learning: at the next decision, from the
  new vertex, the arc from the previous vertex to the candidate of lowest visit count per degree
  (ties: highest idleness) is rewarded by ``1 - H`` and that to the highest (ties: lowest
  idleness) punished by ``1 - H``.

Our choices where the peer's code is not what its papers describe:

* The peer's ``update_likelihood_new`` tests ``node_min <= x + 0.001 || node_min >= x - 0.001``,
  which is always true, so every candidate ties for both the minimum and the maximum and only the
  idleness breaks the tie (reward the most idle, punish the least idle).  We compare with a
  tolerance, as intended: the visit count per degree chooses, idleness only breaks its ties.
* ``SEBS_MSG_TYPE`` and ``CBLS_MSG_TYPE`` are both 32 in the peer, so a SEBS robot reads a CBLS
  robot's messages as its own kind.  Ours are distinct strings: ``intention`` for sebs,
  ``cbls_intention`` for cbls; each ignores the other's.
* The peer stamps a peer's visit with the time the message is *received*; we use the visit time it
  carries (the same without delay; right with ``comm_delay``).
* ``G2``/``edge_min``: the peer's GBS hard-codes tuned values for its ``grid``, ``example`` and
  ``cumberland`` maps per team size (SEBS has the same table disabled with ``#if 0``); we apply the
  table to both gbs and sebs when the instance has one of those names, else ``G2 = 100``,
  ``edge_min = 1`` (the peer's defaults); ``params`` ``G1``, ``G2``, ``edge_min`` override.
"""

from __future__ import annotations

import math

import numpy as np

from .base import Strategy, TeamMessage, _param, register

# the peer's tuned (G2, edge_min) per map and team size (GBS_Agent.cpp)
_G2_TABLE: dict[str, tuple[dict[int, float], float]] = {
    "grid": ({1: 20.54, 2: 17.70, 4: 11.15, 6: 10.71, 8: 10.29, 12: 9.13}, 1.0),
    "example": ({1: 220.0, 2: 180.5, 4: 159.3, 6: 137.15, 8: 126.1, 12: 126.1}, 20.0),
    "cumberland": ({1: 152.0, 2: 100.4, 4: 80.74, 6: 77.0, 8: 63.5, 12: 63.5}, 50.0),
}


def move_probability(gain: float, G1: float, G2: float) -> float:
    """``P(move | gain) = G1 exp(ln(1/G1) gain / G2)`` below ``G2``, 1 from ``G2`` on (GBS)."""
    if gain >= G2:
        return 1.0
    return G1 * math.exp(math.log(1.0 / G1) / G2 * gain)


def state_probability(count: int, robots: int) -> float:
    """``P(state | k) = 2^(R - k) / (2^R - 1)`` for ``k > 0`` robots intending the vertex (SEBS); 1 for k = 0."""
    if count <= 0:
        return 1.0
    return 2.0 ** (robots - count) / (2.0 ** robots - 1.0)


class _GainStrategy(Strategy):
    """Shared by gbs and sebs: the gain parameters and the per-neighbour move probability."""

    def setup(self) -> None:
        table = _G2_TABLE.get(self.inst.name)
        g2, emin = 100.0, 1.0
        if table is not None:
            g2 = table[0].get(len(self.team), g2)
            emin = table[1]
        self.G1 = _param(self.params, "G1", 0.1, lo=1e-9, hi=1.0 - 1e-9)
        self.G2 = _param(self.params, "G2", g2, lo=1e-9)
        self.edge_min = _param(self.params, "edge_min", emin, lo=0.0)

    def gains(self, vertex: int, time: float) -> tuple[list[int], np.ndarray]:
        nb = self.neighbours(vertex)
        w = np.maximum(self.inst.length_matrix[vertex, nb], self.edge_min)
        return nb, self.idleness(time)[nb] / w

    def probabilities(self, vertex: int, time: float) -> tuple[list[int], np.ndarray]:
        nb, g = self.gains(vertex, time)
        return nb, np.array([move_probability(float(x), self.G1, self.G2) for x in g])

    def decide(self, vertex: int, time: float) -> int:
        nb, p = self.probabilities(vertex, time)
        return nb[self.argmax_choice(list(range(len(nb))), p, rtol=1e-12)]


@register
class GreedyBayesian(_GainStrategy):
    name = "gbs"


@register
class StateExchangeBayesian(_GainStrategy):
    name = "sebs"
    intention_kind = "intention"

    def setup(self) -> None:
        super().setup()
        self.intentions: dict[int, int] = {}

    def handle(self, msg: TeamMessage, now: float) -> None:
        if msg.kind == self.intention_kind:
            self.intentions[msg.sender] = self._vertex(msg.data.get("vertex"), f"{msg.kind} message: data.vertex")

    def team_changed(self, now: float) -> None:
        self.intentions = {r: v for r, v in self.intentions.items() if r in self.team}

    def probabilities(self, vertex: int, time: float) -> tuple[list[int], np.ndarray]:
        nb, p = super().probabilities(vertex, time)
        R = len(self.team)
        for k, v in enumerate(nb):
            c = sum(1 for r, t in self.intentions.items() if t == v and r != self.robot_id)
            p[k] *= state_probability(c, R)
        return nb, p

    def decide(self, vertex: int, time: float) -> int:
        nxt = super().decide(vertex, time)
        self.send(self.intention_kind, {"vertex": nxt})
        return nxt


@register
class ConcurrentBayesianLearning(Strategy):
    name = "cbls"
    intention_kind = "cbls_intention"
    w_first_layer = 0.75

    def setup(self) -> None:
        self.intentions: dict[int, int] = {}
        self.hist: dict[tuple[int, int], float] = {(u, v): 1.0 for u in range(self.n) for v in self.neighbours(u)}
        self.count = np.zeros(self.n, dtype=int)      # visits of each vertex (the team's, as heard)
        self.idl_sum = np.zeros(self.n)               # sum of the closed idleness intervals
        self.prev: int | None = None                  # the vertex of the previous decision
        self.prev_cands: list[int] = []
        self.entropy = 1.0

    # the team's visits feed the counts and the average idleness
    def record_visit(self, robot: int, vertex: int, time: float) -> None:
        if time >= self.last[vertex]:
            self.idl_sum[vertex] += time - self.last[vertex]
            self.count[vertex] += 1
        super().record_visit(robot, vertex, time)

    def handle(self, msg: TeamMessage, now: float) -> None:
        if msg.kind == self.intention_kind:
            self.intentions[msg.sender] = self._vertex(msg.data.get("vertex"), f"{msg.kind} message: data.vertex")

    def team_changed(self, now: float) -> None:
        self.intentions = {r: v for r, v in self.intentions.items() if r in self.team}

    def avg_idleness(self, time: float) -> np.ndarray:
        """Mean of the closed intervals and the open one (the peer's ``cur_avg_idleness``)."""
        return (self.idl_sum + (time - self.last)) / (self.count + 1)

    def likelihood(self, u: int, v: int) -> float:
        return self.hist[(u, v)] / sum(self.hist.values())

    def claimed(self, v: int) -> bool:
        return any(t == v for r, t in self.intentions.items() if r != self.robot_id)

    def learn(self, time: float) -> None:
        """Reward / punish the arcs of the previous decision (the peer's ``update_likelihood_new``)."""
        u, cands = self.prev, self.prev_cands
        if u is None or len(cands) <= 1:
            return
        norm = {v: self.count[v] / len(self.neighbours(v)) for v in cands}
        idl = self.idleness(time)
        lo, hi = min(norm.values()), max(norm.values())
        tol = 1e-9 * max(1.0, hi)
        mins = [v for v in cands if norm[v] <= lo + tol]
        maxs = [v for v in cands if norm[v] >= hi - tol]
        best_idl = max(idl[v] for v in mins)
        reward = [v for v in mins if idl[v] >= best_idl - 1e-9]
        worst_idl = min(idl[v] for v in maxs)
        punish = [v for v in maxs if idl[v] <= worst_idl + 1e-9]
        step = 1.0 - self.entropy
        sign = {v: 0 for v in cands}
        for v in punish:
            sign[v] -= 1
        for v in reward:
            sign[v] += 1
        for v in cands:
            self.hist[(u, v)] = min(2.0, max(0.5, self.hist[(u, v)] + sign[v] * step))

    def posterior(self, vertex: int, time: float) -> tuple[list[int], np.ndarray]:
        nb = self.neighbours(vertex)
        cands = [v for v in nb if not self.claimed(v)]
        all_claimed = not cands
        if all_claimed:
            cands = list(nb)
        a = self.avg_idleness(time)
        prior = np.zeros(len(cands))
        for k, v in enumerate(cands):
            second = [w for w in self.neighbours(v) if not all_claimed and not self.claimed(w)]
            m2 = max((a[w] for w in second), default=0.0)
            prior[k] = a[v] if m2 <= 1e-3 else self.w_first_layer * a[v] + (1 - self.w_first_layer) * m2
        s = prior.sum()
        prior = prior / s if s > 1e-3 else np.full(len(cands), 1.0 / len(cands))
        lik = np.array([self.likelihood(vertex, v) for v in cands])
        return cands, prior * lik

    def decide(self, vertex: int, time: float) -> int:
        self.learn(time)
        cands, post = self.posterior(vertex, time)
        if len(cands) == 1:
            nxt = cands[0]
            self.entropy = 1.0
        else:
            q = post / post.sum()
            h = -float(sum(x * math.log2(x) for x in q if x > 0))
            self.entropy = min(1.0, h / math.log2(len(cands)))
            best = float(post.max())
            ties = [cands[k] for k in range(len(cands)) if post[k] >= best * (1 - 1e-12)]
            L = self.inst.length_matrix[vertex]
            shortest = min(L[v] for v in ties)
            nxt = self.choose([v for v in ties if L[v] <= shortest + 1e-12])
        self.prev, self.prev_cands = vertex, cands
        self.send(self.intention_kind, {"vertex": nxt})
        return nxt
