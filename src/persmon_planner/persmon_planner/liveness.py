"""Is a robot dead, or only late?  Loss detection that does not mistake lag for death (no ROS).

A robot is judged on three signals, each in the time base it is reliable in:

1. **Process / link** (wall time): every robot publishes its progress on its own topic with DDS
   liveliness AUTOMATIC and a lease in wall seconds.  DDS threads assert it whatever the Python
   side is doing, so a robot that is merely slow stays alive; a killed process or a cut link
   lets the lease expire, and the monitor's liveliness-changed callback calls ``liveliness``.
2. **Stuck** (wall time): alive, but the simulated time the robot reports having processed has
   not advanced for ``stuck_timeout`` wall seconds while the monitor's own time is past it and
   another robot did progress in that time (a hung robot, or ``fail_at`` silence inside a live
   process; every robot standing still at once is a stalled machine, measured at load 14 on 2
   cores: 12 wall s).
3. **No visits** (the robot's own simulated time): alive and progressing, every visit it says it
   sent has arrived, and yet for longer than its plan allows (``limit``, see
   ``monitoring.RobotWatch``) of *its own* processed time it has visited nothing.  Measured on
   the robot's clock, this cannot be caused by the robot or the monitor lagging.

Start-up is not loss: no robot is judged before the team has started (the monitor's time has moved
past the time it received the first plan at: while a demo's processes come up, time stands still)
nor before it has been heard from once (a liveliness lease that expires before the robot's first
progress report is its slow start, not its death); a robot of the plan never heard from at all is
lost ``join_timeout`` wall s after the team started.  (Measured: 50 robot processes on 2 cores, 15
were declared lost at t = 0 by expired leases and came back, and the planner re-planned 7 times
before the clock had moved.)

A robot that lags the monitor by more than its limit is *behind*: reported once per episode as
"the machine cannot keep up", never as a loss.  ``Debouncer`` turns changes of the live set
into at most one re-plan per ``window`` (wall s).  Times reported by ``LivenessWatch.check`` are
the monitor's time, never earlier than a time already reported.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

INF = float("inf")


@dataclass
class RobotLiveness:
    """What the monitor knows about one robot."""

    alive: bool | None = None  # DDS liveliness: None = never matched
    progress: float = -INF  # simulated time the robot reports as processed
    progress_wall: float = -INF  # wall time the progress last advanced
    waiting_wall: float | None = None  # wall time the monitor's time first passed that progress
    sent: int = 0  # visits the robot had published when it reported ``progress``
    complete: float = -INF  # simulated time up to which those ``sent`` visits are all its visits
    pending: deque = field(default_factory=deque)  # (sent, complete) reports not yet matched by visits
    have_until: float = -INF  # the monitor holds every visit of this robot up to this simulated time
    received: int = 0  # visits of this robot the monitor has received
    last_visit: float = -INF  # end (departure) of its latest visit, simulated
    heard_wall: float | None = None  # wall time first heard from
    lost: str | None = None  # why it is lost (None: live)
    lost_progress: float = -INF  # its progress when declared lost
    lost_visit: float = -INF  # its last visit when declared lost
    behind: bool = False  # currently lagging by more than its limit
    max_lag: float = 0.0
    progress_heard: bool = False  # a progress report of this robot's current process has been heard


@dataclass
class LivenessWatch:
    """Parameters: ``stuck_timeout`` (wall s without progress once the monitor's time is past it),
    ``join_timeout`` (wall s a robot of the plan may stay unheard), ``expected_lag`` (sim s of lag by
    design before "behind"), ``timeout`` (sim s, fixed visit limit; 0 = the plan's ``2 g + D + 5``),
    ``diameter`` (D)."""

    stuck_timeout: float = 10.0
    join_timeout: float = 30.0
    timeout: float = 0.0
    diameter: float = 0.0
    expected_lag: float = 0.0  # sim s a robot may lag by design (a lockstep clock's window) before it is "behind"
    robots: dict[int, RobotLiveness] = field(default_factory=dict)
    limits: dict[int, float] = field(default_factory=dict)
    plan_wall: float = 0.0
    last_time: float = -INF  # the latest time reported, so reported times never run backwards
    plan_time: float | None = None  # simulated time the first plan was received at
    started_wall: float | None = None  # wall time the team started (the monitor's time moved past plan_time)

    def robot(self, r: int) -> RobotLiveness:
        return self.robots.setdefault(int(r), RobotLiveness())

    # ------------------------------------------------------------------ inputs
    def set_plan(self, gaps: dict[int, float], now: float, wall: float) -> None:
        """A new plan: limits from its gaps; every robot in it gets a fresh start at ``now``."""
        self.limits = {r: (self.timeout or 2 * g + self.diameter + 5.0) for r, g in gaps.items()}
        self.plan_wall = wall
        if self.plan_time is None:
            self.plan_time = now
        for r in gaps:
            st = self.robot(r)
            st.last_visit = max(st.last_visit, now)

    def liveliness(self, r: int, alive: bool, wall: float) -> None:
        """DDS liveliness of the robot's progress writer.  A match alone is not "heard": the robot is
        judged only after its first progress report or visit."""
        self.robot(r).alive = alive

    def on_progress(self, r: int, t: float, sent: int, wall: float, complete: float | None = None) -> None:
        """The robot has processed up to ``t``; its ``sent`` visits are all it made up to ``complete``
        (default ``t``; earlier when visits wait in its outbox)."""
        st = self.robot(r)
        if st.alive is None:
            # a report is proof of a matched, live writer: the liveliness-changed event of a match can be missed
            # (seen once: a 12-robot start-up with a busy loop on each core left one robot at None for the whole
            # run, tests/core/test_fleet.py).  Not from False: a dead writer's last report may be handled after
            # the event of its death.
            st.alive = True
        c = t if complete is None else min(t, complete)
        if not st.progress_heard or int(sent) < st.sent:
            # the first report heard (a monitor started while the team runs), or a robot started again (its count
            # restarts at 0): the visits it published before count as received; a resumed record and the robots'
            # replay hold them (docs/reliability.md)
            st.received = max(st.received, int(sent)) if st.progress_heard is False and int(sent) >= st.sent \
                else int(sent)
            st.progress_heard = True
            st.sent = int(sent)
            st.pending.clear()
        if int(sent) >= st.sent:
            st.sent, st.complete = int(sent), max(st.complete, c)
            st.pending.append((st.sent, st.complete))
            self._settle(st)
        if st.heard_wall is None:
            st.heard_wall = wall
        if t > st.progress:
            st.progress, st.progress_wall, st.waiting_wall = t, wall, None

    def on_visit(self, r: int, arrive: float, depart: float, wall: float, count: int = 1) -> None:
        """``count`` visits of robot ``r`` arrived (a batch), the latest ending at ``max(arrive, depart)``."""
        st = self.robot(r)
        if st.heard_wall is None:
            st.heard_wall = wall
        st.received += int(count)
        st.last_visit = max(st.last_visit, arrive, depart)
        self._settle(st)

    @staticmethod
    def _settle(st: RobotLiveness) -> None:
        while st.pending and st.pending[0][0] <= st.received:
            st.have_until = max(st.have_until, st.pending.popleft()[1])

    def held_until(self) -> float:
        """The simulated time up to which the monitor holds every visit of every live robot (its own
        progress, for a lockstep clock; +inf with no robot)."""
        return min((st.have_until for st in self.robots.values() if st.lost is None and st.heard_wall is not None),
                   default=INF)

    # ------------------------------------------------------------------ decisions
    def live(self) -> set[int]:
        """Robots not declared lost (those of the plan and any heard from)."""
        return {r for r, st in self.robots.items() if st.lost is None and (r in self.limits or st.heard_wall)}

    def started(self, now: float, wall: float) -> bool:
        """Has the team started (the monitor's time moved past the first plan's arrival)?  Latched."""
        if self.started_wall is None and self.plan_time is not None and now > self.plan_time:
            self.started_wall = wall
        return self.started_wall is not None

    def _reason(self, r: int, st: RobotLiveness, now: float, wall: float) -> str | None:
        if st.heard_wall is None:  # not judged before its first report, whatever DDS says of its lease
            if r in self.limits and wall - max(self.plan_wall, self.started_wall) > self.join_timeout:
                return f"never heard from in {self.join_timeout:g} wall s"
            return None
        if st.alive is False:
            return "liveliness lease expired (process or link lost)"
        if st.progress > -INF and now > st.progress:
            # waiting since the monitor's time went past the robot's (not since time stood still)
            st.waiting_wall = wall if st.waiting_wall is None else st.waiting_wall
            if wall - max(st.progress_wall, st.waiting_wall) > self.stuck_timeout and self._others_move(r, wall):
                return f"stuck: no progress past t={st.progress:g} for {wall - st.waiting_wall:.1f} wall s"
        lim = self.limits.get(r)
        if lim is not None and st.received >= st.sent and st.complete - st.last_visit > lim:
            return f"no visit in {st.complete - st.last_visit:g} sim s of its own time (limit {lim:g})"
        return None

    def _others_move(self, r: int, wall: float) -> bool:
        """Another live robot progressed within ``stuck_timeout`` wall s (or there is no other): when every
        robot stands still at once, the machine (or the clock) stalled, and that is no robot's loss."""
        others = [o for q, o in self.robots.items() if q != r and o.lost is None and o.heard_wall is not None]
        return not others or any(wall - o.progress_wall <= self.stuck_timeout for o in others)

    def _back(self, st: RobotLiveness) -> bool:
        if st.alive is False or st.progress <= st.lost_progress:
            return False
        if st.lost.startswith("no visit"):
            return st.last_visit > st.lost_visit
        return True

    def check(self, now: float, wall: float) -> list[tuple[str, int, float, str]]:
        """Events at monitor time ``now`` (sim) and ``wall``: ``(kind, robot, time, detail)`` with kind
        ``lost``, ``back`` or ``behind`` (lagging by more than its limit: the machine cannot keep up)."""
        t = max(now, self.last_time)
        self.last_time = t
        out = []
        if not self.started(now, wall):
            return out  # start-up: nobody is lost, back or behind yet
        for r in sorted(self.robots.keys() | self.limits.keys()):
            st = self.robot(r)
            if st.lost is None:
                why = self._reason(r, st, now, wall)
                if why is not None:
                    st.lost, st.lost_progress, st.lost_visit = why, st.progress, st.last_visit
                    out.append(("lost", r, t, why))
                    continue
            elif self._back(st):
                st.lost = None
                out.append(("back", r, t, f"progress t={st.progress:g}"))
            if st.lost is None and st.progress > -INF:
                lag = max(0.0, now - st.progress)
                st.max_lag = max(st.max_lag, lag)
                lim = self.limits.get(r)
                late = lim is not None and lag > lim + self.expected_lag
                if late and not st.behind:
                    out.append(("behind", r, t, f"{lag:g} sim s behind (limit {lim:g}): the machine cannot "
                                                f"keep up at this speed; not a loss"))
                st.behind = late
        return out

    def caught_up(self, now: float) -> bool:
        """Every live robot has processed up to ``now`` and every visit it sent has arrived."""
        return all(st.complete >= now and st.received >= st.sent
                   for r, st in self.robots.items() if st.lost is None and st.heard_wall is not None)

    def summary(self) -> dict[str, dict[str, float | int | bool | None]]:
        return {str(r): {"alive": st.alive, "progress": st.progress if st.progress > -INF else None,
                         "sent": st.sent, "received": st.received, "max_lag": st.max_lag, "lost": st.lost}
                for r, st in sorted(self.robots.items())}


@dataclass
class Debouncer:
    """At most one re-plan per change of the live set within ``window`` wall seconds: changes that come
    within the window of each other are answered by one request for the set as it then stands, and
    none is made when the set is back to the one planned for."""

    window: float = 1.0
    planned: frozenset[int] = frozenset()
    due: float | None = None
    last: float = -INF

    def changed(self, wall: float) -> None:
        if self.due is None:
            self.due = max(wall + self.window, self.last + self.window)

    def poll(self, live: set[int], wall: float) -> frozenset[int] | None:
        """The set to re-plan for, when one is due and differs from the planned one."""
        if self.due is None or wall < self.due:
            return None
        self.due = None
        if frozenset(live) == self.planned or not live:
            return None
        self.last = wall
        self.planned = frozenset(live)
        return self.planned
