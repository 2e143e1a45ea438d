"""The holder's turn of the token ring (thesis 4.7, Algorithm 6): take the token, optionally improve the own
chain (Algorithm 5), find and propose one local move, pass the token or declare convergence.

:class:`TurnPhase` is a mixin of :class:`persmon_robot.token_ring.LocalMoveAgent` (its state lives there);
:func:`classify_move` and :func:`team_objective` are pure.  No ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from persmon_msgs_json.schemas import Token
from persmon_planner.instance.model import Instance
from persmon_planner.stochastic.direct_search import direct_search
from persmon_planner.stochastic.local_moves import neighbouring_robots, try_pair
from persmon_planner.stochastic.mixing import is_admissible
from persmon_planner.stochastic.model import MarkovPolicy
from persmon_planner.stochastic.multi import RobotObjective
from persmon_planner.stochastic.objective import as_model, local_objective

from .token_wire import Tid, _AwaitAck, _entry, _Pending

MOVE_NAMES = {1: "remove", 2: "exchange", 3: "share"}


@dataclass(frozen=True)
class MoveInfo:
    """Which local move of 4.7.1 turned ``(V_r, V_k)`` into the new sets: ``kind`` 1 / 2 / 3, vertex ``i`` of
    ``V_r`` and (move 2) ``j`` of ``V_k``, as positions."""

    kind: int
    i: int
    j: int | None


def classify_move(old_r: MarkovPolicy, old_k: MarkovPolicy, new_r: MarkovPolicy, new_k: MarkovPolicy) -> MoveInfo:
    """Recover the local move from the vertex sets (try_pair returns only the new policies)."""
    vr, vk, nr, nk = set(old_r.vertices), set(old_k.vertices), set(new_r.vertices), set(new_k.vertices)
    gone, got = sorted(vr - nr), sorted(nr - vr)
    if not gone and not got and len(nk - vk) == 1:
        return MoveInfo(3, (nk - vk).pop(), None)
    if len(gone) == 1 and not got and nk - vk == {gone[0]}:
        return MoveInfo(1, gone[0], None)
    if len(gone) == 1 and len(got) == 1 and nk - vk == {gone[0]} and vk - nk == {got[0]}:
        return MoveInfo(2, gone[0], got[0])
    raise ValueError(f"not a local move: V_r {sorted(vr)} -> {sorted(nr)}, V_k {sorted(vk)} -> {sorted(nk)}")


def team_objective(inst: Instance, policies: list[MarkovPolicy], objective: str) -> float:
    """f / f2 / f3 of the whole team over all vertices (the local objective with ``V`` as the subset)."""
    model = as_model(inst)
    return float(local_objective(model, policies, range(model.n), objective))


class TurnPhase:
    """Token passing and the holder's turn (mixin of LocalMoveAgent)."""

    _on_propose: Any  # the commit phase's handlers (CommitPhase), for the type checker
    _resolve: Any
    _merge: Any
    _send: Any
    _tok: Any
    _team_payload: Any
    _state_msg: Any
    _schedule: Any

    # ------------------------------------------------------------------ token
    def _kick(self, now: float) -> list[Token]:
        self._last_activity = now
        self._clean = set()
        self._blocked = set()
        live = self.live()
        if live and live[0] == self.id:
            return self._regenerate(now)  # (if we are in doubt, the new token is passed on at once)
        return []

    def _regenerate(self, now: float) -> list[Token]:
        tid = (self._max_tid[0] + 1, 0, self.id)
        self._max_tid = tid
        self._last_activity = now
        self._clean = set()
        self.converged = False
        return self._turn(tid, now)

    def _on_token(self, msg: Token, tid: Tid, now: float) -> list[Token]:
        out = self._merge(msg.payload.get("team", {}), now)
        if msg.payload.get("done"):
            if tid >= self._max_tid and tid != self._done_tid:
                self._mark_converged(tid, msg.round, now)
            return out
        if msg.receiver != self.id or tid < self._max_tid or tid <= self._taken or tid == self._done_tid:
            return out  # not for us, stale, or a duplicate of a token we already took
        self._round = max(self._round, int(msg.round))
        self.stats["rounds"] = max(self.stats["rounds"], self._round)
        self._clean = {int(r) for r in msg.payload.get("clean", [])}
        self.converged = False
        return out + self._turn(tid, now)

    def _mark_converged(self, tid: Tid, rnd: int, now: float) -> None:
        self._done_tid = tid
        self.converged = True
        self._round = max(self._round, rnd)
        self.stats["rounds"] = max(self.stats["rounds"], self._round)
        self.stats["converged_at"] = now

    def _turn(self, tid: Tid, now: float) -> list[Token]:
        """Our turn with token ``tid``: Algorithm 6 with each neighbour in id order; propose the first move."""
        self._holding = tid
        self._taken = max(self._taken, tid)
        self._attempts = 0
        self.stats["turns"] += 1
        if self._pending is not None:  # in doubt (e.g. a regenerated token): we cannot propose, pass it on
            if self._blocked_on_silent_partner():  # nothing to do until it is heard: let the others converge
                self._clean.add(self.id)
            else:
                self._clean.discard(self.id)
            return self._pass(now)
        return self._try(now)

    def _try(self, now: float) -> list[Token]:
        tid = self._holding
        assert tid is not None
        out: list[Token] = []
        if self.chain_search and self._attempts == 0 and self._improve_chain(tid, now):
            out.append(self._state_msg(now, [self.id]))
        found = self._find_move()
        if found is None:
            if not out:
                self._clean.add(self.id)
            else:
                self._clean = set()
            return out + self._pass(now)
        k, new_r, new_k, info, before, after = found
        self._attempts += 1
        self.stats["proposals"] += 1
        pid = f"{self.gen}.{self.id}.{self.versions[self.id]}.{tid[0]}.{tid[1]}.{self._attempts}"
        switch = now + self.switch_delay
        er = _entry(new_r, self.versions[self.id] + 1, switch)
        ek = _entry(new_k, self.versions[k] + 1, switch)
        move = {"round": self._round, "r": self.id, "k": k, "move": info.kind, "i": info.i, "j": info.j,
                "objective_before": before, "objective_after": after, "switch_time": switch, "pid": pid}
        msg = self._send(Token(op="propose", sender=self.id, receiver=k, seq=tid[1], round=self._round,
                               payload={"gen": self.gen, "tok": self._tok(tid), "pid": pid,
                                        "vr": self.versions[self.id], "vk": self.versions[k], "r": er, "k": ek,
                                        "switch": switch, "move": move}))
        self._pending = _Pending(pid, k, msg, now + self.reply_timeout, er, move)
        return out + [msg]

    def _improve_chain(self, tid: Tid, now: float) -> bool:
        """Optional (``chain_search``): Algorithm 5 on our own chain over ``V_r``, the others fixed (the step of
        4.6.2 / Observation 4.6.1, done by the holder alone); adopted if the team objective rises by more than
        ``chain_tol`` (relative).  Only admissible patrol chains are admitted: one communicating class over all of
        ``V_r`` and the mixing bound of :mod:`persmon_planner.stochastic.mixing` (without it the search drifts
        to near-absorbing stays; see there)."""
        ids, pols = self.team_list()
        key = tuple((r, self.versions[r]) for r in ids)
        if key == self._searched:
            return False  # nothing changed since our last search found nothing
        self._searched = key
        me = self.policy
        others = [p for r, p in zip(ids, pols) if r != self.id]
        obj = RobotObjective(self.model, me.vertices, others, self.objective, tie_break=1e-3, patrol=True)
        space = obj.space
        if not is_admissible(space, me.matrix):
            return False  # Algorithm 5 needs an admissible start (plans and local moves give one)
        f = obj

        seed = int(np.random.default_rng([self.seed, self.id, tid[0], tid[1], self.versions[self.id]])
                   .integers(2**31))
        res = direct_search(f, space.mask, me.matrix, seed=seed, max_evaluations=self.chain_evaluations,
                            row_weights=obj.row_weights)
        new = MarkovPolicy(list(me.vertices), res.matrix)
        before = team_objective(self.inst, pols, self.objective)
        after = team_objective(self.inst, [new if r == self.id else p for r, p in zip(ids, pols)], self.objective)
        if not after > before + self.chain_tol * max(abs(before), 1e-12):
            return False
        v = self.versions[self.id] + 1
        switch = now + self.switch_delay
        self.team[self.id], self.versions[self.id], self.switch_times[self.id] = new, v, switch
        self._schedule(switch, new)
        self.stats["chain_updates"].append({"round": self._round, "r": self.id, "objective_before": before,
                                            "objective_after": after, "switch_time": switch, "version": v})
        return True

    def _find_move(self) -> tuple[int, MarkovPolicy, MarkovPolicy, MoveInfo, float, float] | None:
        ids, pols = self.team_list()
        if len(ids) < 2:
            return None
        ri = ids.index(self.id)
        for ki in sorted(neighbouring_robots(self.model, pols, ri), key=lambda a: ids[a]):
            if ids[ki] in self._blocked:
                continue
            new = try_pair(self.model, pols, ri, ki, objective=self.objective, moves=self.moves,
                           rel_tol=self.move_tol)
            if new is None:
                continue
            info = classify_move(pols[ri], pols[ki], new[ri], new[ki])
            before = team_objective(self.inst, pols, self.objective)
            after = team_objective(self.inst, list(new), self.objective)
            return ids[ki], new[ri], new[ki], info, before, after
        return None

    def _next_holder(self, tid: Tid) -> tuple[int, bool]:
        live = self.live()
        if self.scheme == "random":
            others = [r for r in live if r != self.id]
            rng = np.random.default_rng([self.seed, tid[0], tid[1], self.id])
            nxt = others[int(rng.integers(len(others)))]
            return nxt, nxt < self.id
        later = [r for r in live if r > self.id]
        return (later[0], False) if later else (live[0], True)

    def _pass(self, now: float) -> list[Token]:
        tid = self._holding
        assert tid is not None
        self._holding = None
        live = self.live()
        if tid < self._max_tid:
            return []  # our token is stale: someone holds a newer one
        if set(live) <= self._clean or len(live) < 2:
            self._mark_converged(tid, self._round, now)
            return [self._send(Token(op="token", sender=self.id, receiver=-1, seq=tid[1], round=self._round,
                                     payload={"gen": self.gen, "tok": self._tok(tid), "done": True,
                                              "clean": sorted(self._clean), "team": self._team_payload()}))]
        nxt, wrap = self._next_holder(tid)
        if wrap:
            self._round += 1
            self.stats["rounds"] = max(self.stats["rounds"], self._round)
        ntid = (tid[0], tid[1] + 1, nxt)
        self._max_tid = max(self._max_tid, ntid)
        self._last_activity = now
        msg = self._send(Token(op="token", sender=self.id, receiver=nxt, seq=ntid[1], round=self._round,
                               payload={"gen": self.gen, "tok": self._tok(ntid), "clean": sorted(self._clean),
                                        "team": self._team_payload()}))
        self._await = _AwaitAck(msg, ntid, now + self.reply_timeout)
        return [msg]
