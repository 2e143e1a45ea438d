"""The commit phase of the token ring (thesis 4.7, Algorithm 6): k decides a proposal once (the commit
point), r applies its half on ``accept`` or on a newer entry of its own, and retries or passes on ``reject``.

:class:`CommitPhase` is a mixin of :class:`persmon_robot.token_ring.LocalMoveAgent` (its state lives there).
No ROS.
"""

from __future__ import annotations

from typing import Any

from persmon_msgs_json.schemas import Token

from .token_wire import Tid, _entry


class CommitPhase:
    """Proposal handling as k (commit point) and as r (proposer); mixin of LocalMoveAgent."""

    _adopt: Any
    _send: Any
    _state_msg: Any
    _pass: Any
    _try: Any

    # ------------------------------------------------------------------ as k (commit point)
    def _on_propose(self, msg: Token, tid: Tid, now: float) -> list[Token]:
        if msg.receiver != self.id:
            return []
        pl = msg.payload
        pid = str(pl["pid"])
        if pid in self._decisions:
            return [self._send(self._decisions[pid])]  # duplicate: same answer
        r = int(msg.sender)
        reason = None
        if self._pending is not None:
            reason = "blocked" if self._blocked_on_silent_partner() else "busy"
        elif r not in self.versions or r not in self.alive:
            reason = "unknown"
        elif int(pl["vk"]) != self.versions[self.id]:
            reason = "version"
        elif int(pl["vr"]) < self.versions[r]:
            reason = "stale"
        if reason is None:
            # commit: both halves are decided here, once
            self._adopt(self.id, pl["k"], now)
            self._adopt(r, pl["r"], now)
            move = dict(pl["move"])
            move["role"] = "k"
            self.stats["moves"].append(move)
            self._clean = set()
            reply = Token(op="accept", sender=self.id, receiver=r, seq=msg.seq, round=msg.round,
                          payload={"gen": self.gen, "tok": pl["tok"], "pid": pid, "r": pl["r"], "k": pl["k"]})
            self._decisions[pid] = reply
            return [self._send(reply), self._state_msg(now, sorted({self.id, r}))]
        reply = Token(op="reject", sender=self.id, receiver=r, seq=msg.seq, round=msg.round,
                      payload={"gen": self.gen, "tok": pl["tok"], "pid": pid, "reason": reason,
                               "k": _entry(self.policy, self.versions[self.id], self.switch_times[self.id])})
        self._decisions[pid] = reply
        return [self._send(reply)]

    def _on_abort(self, msg: Token, tid: Tid, now: float) -> list[Token]:
        if msg.receiver != self.id:
            return []
        pid = str(msg.payload["pid"])
        if pid not in self._decisions:
            self._decisions[pid] = Token(op="reject", sender=self.id, receiver=msg.sender, seq=msg.seq,
                                         round=msg.round,
                                         payload={"gen": self.gen, "tok": msg.payload["tok"], "pid": pid,
                                                  "reason": "aborted",
                                                  "k": _entry(self.policy, self.versions[self.id],
                                                              self.switch_times[self.id])})
        return [self._send(self._decisions[pid])]

    # ------------------------------------------------------------------ as r (proposer)
    def _on_accept(self, msg: Token, tid: Tid, now: float) -> list[Token]:
        p = self._pending
        if msg.receiver != self.id or p is None or str(msg.payload["pid"]) != p.pid:
            return []  # a duplicate of an accept already handled, or not ours
        self._adopt(int(msg.sender), msg.payload["k"], now)
        self._adopt(self.id, msg.payload["r"], now)
        return self._resolve(committed=True, now=now)

    def _on_reject(self, msg: Token, tid: Tid, now: float) -> list[Token]:
        p = self._pending
        if msg.receiver != self.id or p is None or str(msg.payload["pid"]) != p.pid:
            return []
        self._adopt(int(msg.sender), msg.payload["k"], now)
        self.stats["rejected"] += 1
        if msg.payload.get("reason") == "blocked":  # k waits for a silent partner: no move with k this time
            self._blocked.add(int(msg.sender))
            self._attempts -= 1
        return self._resolve(committed=False, now=now)

    def _resolve(self, *, committed: bool, now: float) -> list[Token]:
        p = self._pending
        assert p is not None
        self._pending = None
        out: list[Token] = []
        if committed:
            move = dict(p.move)
            move["role"] = "r"
            self.stats["moves"].append(move)
            self._clean = set()
            out.append(self._state_msg(now, [self.id]))
        if self._holding is None:
            return out
        if self._holding < self._max_tid:  # our token went stale meanwhile: drop it
            self._holding = None
            return out
        if committed or self._attempts >= self.max_attempts:
            self._clean.discard(self.id)
            return out + self._pass(now)
        return out + self._try(now)  # rejected: retry with the refreshed view
