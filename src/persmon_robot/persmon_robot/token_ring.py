"""The online distributed local-move algorithm of thesis 4.7 (Algorithm 6) as a pure protocol state machine.

Split along the protocol's phases: this module holds the agent's state, its public API and view merging;
:mod:`.token_turn` the holder's turn (pass, propose, converge), :mod:`.token_commit` the decision of a
proposal (k as commit point, r as proposer), :mod:`.token_wire` the payload format and its checks.

One :class:`LocalMoveAgent` runs in each robot's process; the node feeds it the messages it sees on
``/persmon/token`` (JSON :class:`~persmon_msgs_json.Token`, all broadcast: every agent sees every message and
ignores what is not for it), calls :meth:`LocalMoveAgent.on_tick` periodically and applies the policy changes
returned by :meth:`LocalMoveAgent.due_switches`.  No ROS, no wall clock, no unseeded randomness: the same
messages in the same order give the same moves in the same order.

Token scheme
    A ring by robot id over the live robots (the default, ``scheme="ring"``): the holder passes the token to
    the next larger live id, wrapping to the smallest (a wrap ends a *round*).  ``scheme="random"`` passes it to
    a uniformly random other live robot drawn from a generator seeded by ``(seed, epoch, seq)`` (in the spirit of
    the randomised scheme of the thesis' reference [34]; not the default, and only tested lightly).  The holder
    ``r`` tries its neighbours ``k`` (robots patrolling a vertex of ``V_r`` or adjacent to it, 4.7 / [99]) in id
    order with Algorithm 6 (:func:`~persmon_planner.stochastic.local_moves.try_pair`: local moves 1, 2 and
    optionally 3, new chains by the 4.7.2 formulas, first improvement of the objective on ``V_r ∪ V_k``) and
    proposes the first improving move to ``k``; one move per turn.  The token carries the set of robots whose
    last turn improved nothing since the last change; when it holds every live robot (a full round without an
    improvement) the holder broadcasts ``done`` and everyone is :attr:`converged`.  :meth:`restart` (new plan or
    parameters) and a change of :meth:`set_alive` start the algorithm again.

Messages (``Token.op``; vertices are instance *positions*, matrices nested lists; every payload carries
``gen``, the plan generation, and ``tok = [epoch, seq, holder]``, the token it was sent under)
    ``token``    pass (``receiver`` = next holder) or ``done`` (broadcast); carries ``clean`` and the sender's
                 team view ``team`` (``{id: entry}``, entry = ``{v, vertices, matrix, switch}``), so views heal.
    ``propose``  ``r -> k``: ``pid``, the versions ``vr`` / ``vk`` used, the new entries ``r`` / ``k``, ``switch``
                 (``now + switch_delay``) and the move (kind, i, j, objective before / after).
    ``accept``   ``k -> r``: ``pid`` and the committed entries.  ``reject``: ``pid``, ``reason`` and k's entry.
    ``abort``    ``r -> k``: ``pid`` (r asks k to decide "no" if it has not decided yet).
    ``state``    broadcast after a change: the sender's own entry (and, from k, r's committed entry).

Why a move is applied by both robots or by neither (under loss, duplication and reordering)
    ``k`` is the *commit point*: for each proposal id it decides once (accept iff the proposal's ``vk`` equals
    its own version, ``vr`` is not older than what it knows of ``r``, and it has no proposal of its own in doubt)
    and records the decision; a duplicate ``propose`` or an ``abort`` gets the recorded answer again, and an
    ``abort`` for an undecided id records "reject".  ``r`` changes nothing until it learns the decision: it
    applies its half on ``accept`` (or on any newer entry of its own state, which only k's commit can produce,
    seen in a ``state``/``token``), discards the proposal only on ``reject``, and while it waits ("in doubt")
    it re-sends ``abort`` every ``reply_timeout``, rejects proposals made to it (so its state cannot move
    under the proposal) and passes on any token it is given.  Versions are per robot and raised only by a
    commit involving that robot or (``chain_search``) by the robot itself when not in doubt; a proposal is made
    from the proposer's current version only, so one version never names two states while both robots live
    (``tests/distributed`` checks this, and that the decided states partition ``V``, after every event under
    loss, duplication and reordering).  If ``k`` falls silent, ``r`` stays in doubt: it cannot tell a dead
    ``k`` from a stalled one that has already committed.  Once the heartbeat removes ``k`` (:meth:`set_alive`),
    ``r`` counts as clean (blocked), answers proposals with ``reject`` reason ``blocked`` (which takes it out of
    the proposer's moves until the next restart, so the others can converge) and asks ``k`` again every
    ``token_timeout``; when ``k`` is heard again, ``r`` learns the recorded decision.  A ``k`` that really died
    is handled above this protocol: the monitor declares it lost and the planner publishes a new plan (a new
    generation, which ends every doubt). Switches happen at the proposal's ``switch`` time on the shared (simulated)
    clock; a robot that learns the commit later switches as soon as it learns it.

Chain search (option, off by default)
    The 4.7.2 formulas only patch chains; with ``chain_search=True`` the holder first improves its own chain on
    ``V_r`` with Algorithm 5 (the others fixed, Observation 4.6.1 — the 4.6.2 step done locally, at most
    ``chain_evaluations`` evaluations, about 0.4 s on the 20-vertex instance) and keeps it if the team objective
    rises by more than ``chain_tol`` (relative); a turn with such a change is not clean.
    A local move is proposed only when it raises the objective on ``V_r ∪ V_k`` by more than ``move_tol``
    (relative, default 1e-4).  With an absolute 1e-12 a 20-vertex team with chain search kept adopting
    moves worth < 1e-3 of f, shifting vertices one by one for 20 rounds, and never converged in 1800 s
    (tests/core/test_distributed_processes).

Token loss, duplicates, holder death
    A pass is re-sent (same ``tok``) up to ``token_retries`` times, every ``reply_timeout``, until a message under
    a token at least as new is seen.  If no live token message is seen for ``token_timeout`` the live robot of
    rank ``q`` (0 = lowest id) regenerates the token after ``token_timeout + q * reply_timeout`` with a higher
    epoch; messages under an older ``tok`` are stale: a stale holder stops after its proposal is decided, stale
    passes are ignored, so duplicates die out.  ``abort`` re-sends do not count as token activity.

Switching the objective (``objective``: ``random`` = f, ``adversarial-time`` = f2, ``adversarial-vertex`` = f3)
is a parameter change: call :meth:`restart` after changing :attr:`objective`.
"""

from __future__ import annotations

import heapq
from typing import Any

from persmon_msgs_json.schemas import Token
from persmon_planner.instance.model import Instance
from persmon_planner.stochastic.model import MarkovPolicy, policy_from_entry
from persmon_planner.stochastic.multi import check_objective
from persmon_planner.stochastic.objective import as_model

from .token_commit import CommitPhase
from .token_turn import MOVE_NAMES, MoveInfo, TurnPhase, classify_move, team_objective
from .token_wire import NO_TOKEN, Tid, _AwaitAck, _entry, _Pending, _tid, check_payload

__all__ = ["LocalMoveAgent", "MoveInfo", "classify_move", "team_objective", "check_payload", "MOVE_NAMES"]


class LocalMoveAgent(TurnPhase, CommitPhase):
    """One robot's side of the distributed local-move algorithm (thesis 4.7, Algorithm 6); see the module doc.

    ``team`` maps robot ids to their current policies (the same dict on every robot at the start);
    ``moves`` are the local moves tried (4.9.3 uses 1 and 2: partitions only).
    """

    def __init__(self, robot_id: int, inst: Instance, team: dict[int, MarkovPolicy], *, objective: str = "random",
                 moves: tuple[int, ...] = (1, 2), token_timeout: float = 30.0, reply_timeout: float = 5.0,
                 switch_delay: float = 10.0, seed: int = 0, scheme: str = "ring", token_retries: int = 3,
                 max_attempts: int = 3, chain_search: bool = False, chain_tol: float = 1e-3,
                 chain_evaluations: int = 400, move_tol: float = 1e-4, gen: int = 0) -> None:
        if robot_id not in team:
            raise ValueError(f"robot_id {robot_id} is not in team {sorted(team)}")
        if scheme not in ("ring", "random"):
            raise ValueError(f"scheme: expected 'ring' or 'random', got {scheme!r}")
        if not set(moves) <= {1, 2, 3}:
            raise ValueError(f"moves: expected a subset of (1, 2, 3), got {moves!r}")
        self.id = int(robot_id)
        self.inst = inst
        self.model = as_model(inst)
        self.objective = check_objective(objective)
        self.moves = tuple(moves)
        self.token_timeout = float(token_timeout)
        self.reply_timeout = float(reply_timeout)
        self.switch_delay = float(switch_delay)
        self.seed = int(seed)
        self.scheme = scheme
        self.token_retries = int(token_retries)
        self.max_attempts = int(max_attempts)
        self.chain_search = bool(chain_search)
        self.chain_tol = float(chain_tol)
        self.chain_evaluations = int(chain_evaluations)
        self.move_tol = float(move_tol)
        self.gen = int(gen)  # the plan generation (the node: the plan id), in every message; see restart
        self.alive: set[int] = set(team)
        self.stats: dict[str, Any] = {"rounds": 0, "messages_sent": 0, "moves": [], "turns": 0, "proposals": 0,
                                      "rejected": 0, "aborts_sent": 0, "regenerations": 0, "restarts": 0,
                                      "chain_updates": [], "converged_at": None}
        self._reset_team(team)
        self._running = False

    # ------------------------------------------------------------------ state
    def _reset_team(self, team: dict[int, MarkovPolicy]) -> None:
        self.team: dict[int, MarkovPolicy] = {int(r): MarkovPolicy(list(p.vertices), p.matrix.copy())
                                              for r, p in team.items()}
        self.versions: dict[int, int] = {r: 0 for r in self.team}
        self.switch_times: dict[int, float] = {r: 0.0 for r in self.team}
        self.converged = False
        self._pending: _Pending | None = None
        self._decisions: dict[str, Token] = {}  # as k: pid -> our recorded reply
        self._switches: list[tuple[float, int, MarkovPolicy]] = []  # heap of (time, counter, policy)
        self._switch_counter = 0
        self._holding: Tid | None = None  # token we hold (only while a proposal of ours is in doubt)
        self._taken: Tid = NO_TOKEN  # newest token we took
        self._searched: tuple = ()  # team versions at our last chain search without improvement
        self._clean: set[int] = set()
        self._round = 0
        self._attempts = 0
        self._max_tid: Tid = NO_TOKEN
        self._last_activity = 0.0
        self._await: _AwaitAck | None = None
        self._done_tid: Tid = NO_TOKEN
        self._blocked: set[int] = set()  # robots that said they are in doubt with a partner gone silent

    @property
    def policy(self) -> MarkovPolicy:
        """Own current (agreed) policy; the robot switches to it at its switch time (:meth:`due_switches`)."""
        return self.team[self.id]

    def live(self) -> list[int]:
        """Live robots with a known policy, in id order."""
        return sorted(r for r in self.alive if r in self.team)

    def team_list(self) -> tuple[list[int], list[MarkovPolicy]]:
        ids = self.live()
        return ids, [self.team[r] for r in ids]

    def team_value(self) -> float:
        """The selected objective of the live team, from this agent's view."""
        _ids, pols = self.team_list()
        return team_objective(self.inst, pols, self.objective)

    def in_doubt(self) -> bool:
        return self._pending is not None

    def _blocked_on_silent_partner(self) -> bool:
        """In doubt about a proposal whose partner the heartbeat no longer hears (we wait, blocked)."""
        return self._pending is not None and self._pending.k not in self.alive

    def pending_proposal(self) -> tuple[str, int, MarkovPolicy, int] | None:
        """Our proposal in doubt, if any: ``(pid, k, our new policy if k commits, its version)``."""
        p = self._pending
        if p is None:
            return None
        v, pol = policy_from_entry(p.new_r)
        return p.pid, p.k, pol, v

    def decision(self, pid: str) -> str | None:
        """As k: ``"accept"`` / ``"reject"`` if we decided proposal ``pid``, else None."""
        d = self._decisions.get(pid)
        return None if d is None else d.op

    # ------------------------------------------------------------------ public API
    def start(self, now: float) -> list[Token]:
        """Begin: the lowest live id creates the first token and takes the first turn."""
        self._running = True
        return self._kick(now)

    def restart(self, now: float, team: dict[int, MarkovPolicy] | None = None, *, gen: int | None = None
                ) -> list[Token]:
        """Something changed (a new plan ``team``, or parameters such as :attr:`objective`): run again.

        ``gen``: the new plan's generation, the same on every robot (the node passes the plan id).  Without
        it a new ``team`` counts up from our own last generation, which agrees across robots only if each
        saw every plan: a robot cut off while a plan came and went (netns partition, tools/netns_patrol.py)
        counted one generation fewer than the others, and the two sides ignored each other for good."""
        self.stats["restarts"] += 1
        if team is not None:
            self.gen = self.gen + 1 if gen is None else int(gen)
            self._reset_team(team)
            self.alive &= set(self.team) | {self.id}
        self.converged = False
        self.stats["converged_at"] = None
        self._running = True
        return self._kick(now)

    def set_alive(self, robots: set[int], now: float) -> list[Token]:
        """The node's heartbeat view of the live robots; a change restarts the algorithm."""
        robots = {int(r) for r in robots} | {self.id}
        if robots == self.alive:
            return []
        self.alive = robots
        # A partner that left while our proposal is in doubt may have committed before it fell silent, or may
        # only look dead (a stalled process): presuming "no" here put one vertex in two robots' sets (CI,
        # session 1).  So we stay in doubt, keep running our current chain, and keep asking (less often).
        if not self._running:
            return []
        return self.restart(now)

    def on_tick(self, now: float) -> list[Token]:
        """Timeouts: re-send abort for a proposal in doubt, re-send an unacknowledged pass, regenerate a lost token."""
        out: list[Token] = []
        if not self._running:
            return out
        p = self._pending
        if p is not None and now >= p.deadline:
            p.aborts += 1
            p.deadline = now + (self.token_timeout if self._blocked_on_silent_partner() else self.reply_timeout)
            self.stats["aborts_sent"] += 1
            out.append(self._send(Token(op="abort", sender=self.id, receiver=p.k, seq=p.msg.seq, round=p.msg.round,
                                        payload={"gen": self.gen, "tok": p.msg.payload["tok"], "pid": p.pid})))
        a = self._await
        if a is not None and now >= a.deadline:
            if a.tid < self._max_tid or a.tries >= self.token_retries:
                self._await = None
            else:
                a.tries += 1
                a.deadline = now + self.reply_timeout
                out.append(self._send(a.msg))
        if not self.converged and self._pending is None:
            live = self.live()
            rank = live.index(self.id)
            if now - self._last_activity >= self.token_timeout + rank * self.reply_timeout:
                self.stats["regenerations"] += 1
                out.extend(self._regenerate(now))
        return out

    def due_switches(self, now: float) -> list[tuple[float, MarkovPolicy]]:
        """Pop the own-policy changes whose agreed switch time has come, oldest first."""
        out = []
        while self._switches and self._switches[0][0] <= now:
            t, _c, pol = heapq.heappop(self._switches)
            out.append((t, pol))
        return out

    def next_switch_time(self) -> float | None:
        """When the next own-policy change is due (for the node's timer), or None."""
        return self._switches[0][0] if self._switches else None

    def on_message(self, msg: Token, now: float) -> list[Token]:
        """Handle one message seen on the topic (our own echoes and other generations are ignored)."""
        if msg.sender == self.id or msg.payload.get("gen") != self.gen or not self._running:
            return []
        tid = _tid(msg.payload.get("tok"))
        if tid >= self._max_tid:
            self._max_tid = tid
            if msg.op != "abort":  # an abort re-sent to a dead partner must not keep the token "alive"
                self._last_activity = now
        if self._await is not None and tid >= self._await.tid:
            self._await = None
        handler = {"token": self._on_token, "propose": self._on_propose, "accept": self._on_accept,
                   "reject": self._on_reject, "abort": self._on_abort, "state": self._on_state}.get(msg.op)
        if handler is None:
            return []
        try:
            return handler(msg, tid, now)
        except (KeyError, TypeError, ValueError, IndexError) as exc:  # a malformed payload must not stop the node
            self.stats["bad_messages"] = self.stats.get("bad_messages", 0) + 1
            self.stats["last_error"] = f"{msg.op} from {msg.sender}: {exc!r}"
            return []

    # ------------------------------------------------------------------ sending
    def _send(self, msg: Token) -> Token:
        self.stats["messages_sent"] += 1
        return msg

    def _tok(self, tid: Tid) -> list[int]:
        return [int(tid[0]), int(tid[1]), int(tid[2])]

    def _team_payload(self, ids: list[int] | None = None) -> dict[str, Any]:
        ids = sorted(self.team) if ids is None else ids
        return {str(r): _entry(self.team[r], self.versions[r], self.switch_times[r]) for r in ids}

    def _state_msg(self, now: float, ids: list[int]) -> Token:
        tid = self._holding or self._max_tid
        return self._send(Token(op="state", sender=self.id, receiver=-1, seq=max(tid[1], 0), round=self._round,
                                payload={"gen": self.gen, "tok": self._tok(tid), "team": self._team_payload(ids)}))

    # ------------------------------------------------------------------ view merging
    def _adopt(self, r: int, entry: dict[str, Any], now: float) -> bool:
        """Take ``entry`` for robot ``r`` if newer; for ourselves that means a commit we learn late."""
        if r not in self.versions or int(entry["v"]) <= self.versions[r]:
            return False
        v, pol = policy_from_entry(entry, self.model.n)
        self.team[r], self.versions[r], self.switch_times[r] = pol, v, float(entry["switch"])
        if r == self.id:
            self._schedule(float(entry["switch"]), pol)
        return True

    def _merge(self, team: dict[str, Any], now: float) -> list[Token]:
        """Adopt the newer entries of a team view; a newer entry of our own decides a proposal in doubt."""
        for r, e in sorted(team.items(), key=lambda kv: int(kv[0])):
            self._adopt(int(r), e, now)
        p = self._pending
        if p is not None and self.versions[self.id] >= int(p.new_r["v"]):
            return self._resolve(committed=True, now=now)  # k committed: we learnt it from someone's view
        return []

    def _schedule(self, when: float, pol: MarkovPolicy) -> None:
        self._switch_counter += 1
        heapq.heappush(self._switches, (when, self._switch_counter, pol))

    def _on_state(self, msg: Token, tid: Tid, now: float) -> list[Token]:
        return self._merge(msg.payload.get("team", {}), now)
