"""A base-motion robot's reported progress against the monitor's loss detection, without ROS.

Issue 9's flaky CI run (the ``--risk`` demo at 17 of 70 gaps over r(v) instead of 0 of 137): a
base whose odometry came a few wall seconds late (its process starved on a loaded machine) made
the monitor's ``LivenessWatch`` declare the robot lost, "no visit in N sim s of its own time", as
the robot reported its own clock as processed; the re-plan dropped it for the rest of the run.
Here a ScheduleKeeper drives a small model of ``base_sim`` (constant travel time, a goal back-dated
to the departure it was sent for, as base_sim does) whose process stands still for 6 wall s at
60x, and a LivenessWatch judges what the robot reports.
"""

from __future__ import annotations

import math

from persmon_planner.liveness import LivenessWatch
from persmon_robot.schedule import ScheduleKeeper, Target

SPEED = 60.0  # sim s per wall s
TICK = 0.02  # wall s
TRAVEL, HOLD = 25.0, 5.0  # every edge takes exactly its planned 25 sim s; holds of 5 sim s
X = (0.0, 25.0)  # vertex positions
GAP = 2 * (TRAVEL + HOLD)  # the longest gap between the robot's visits to one vertex


def planned(t0: float, t1: float) -> list[Target]:
    """Visit k = 1, 2, ...: vertex k % 2, planned arrival 30 k - 5, departure 30 k (the base starts at vertex 0)."""
    k0 = max(1, math.ceil((t0 + HOLD) / (TRAVEL + HOLD)))
    out = []
    k = k0
    while (TRAVEL + HOLD) * k - HOLD < t1:
        a = (TRAVEL + HOLD) * k - HOLD
        if a >= t0:
            out.append(Target(k % 2, a, a + HOLD))
        k += 1
    return out


class ModelBase:
    """base_sim's timing: a goal starts at its stamp if the base has rested since before it (else at once)
    and takes TRAVEL; the exact arrival is reported, then the position at every tick.  ``blocked``: it
    never moves."""

    def __init__(self, blocked: bool = False) -> None:
        self.x, self.rest_since, self.trav, self.blocked = X[0], 0.0, None, blocked

    def tick(self, t: float, goals: list[tuple[float, int]]) -> list[tuple[float, float]]:
        out = self.advance(t)  # the worst order: the timer's report first, then the goals that queued up
        for stamp, v in goals:
            if not self.blocked:
                self.trav = (min(max(stamp, self.rest_since), t), self.x, X[v])
            out += self.advance(t)
        return out

    def advance(self, t: float) -> list[tuple[float, float]]:
        if self.trav is None:
            return [(t, self.x)]
        t0, x0, x1 = self.trav
        if t >= t0 + TRAVEL:
            self.x, self.rest_since, self.trav = x1, t0 + TRAVEL, None
            return [(t0 + TRAVEL, x1), (t, x1)]
        return [(t, x0 + (x1 - x0) * max(0.0, t - t0) / TRAVEL)]


def run(frozen: tuple[float, float] = (2.0, 8.0), *, own_clock: bool = False, blocked: bool = False,
        silent: bool = False, wall_end: float = 12.0, stop: float = math.inf):
    """Robot and monitor keep up; the base's process stands still over ``frozen`` (wall s; ``silent``:
    from its start on, for good); the clock stands still at ``stop``.  Returns (visits, the watch's
    events, the watch)."""
    keeper = ScheduleKeeper(planned, 0.0, arrival_radius=0.5, stall_timeout=120.0, chunk=60.0)
    base = ModelBase(blocked)
    watch = LivenessWatch(stuck_timeout=10.0, join_timeout=30.0)
    watch.set_plan({0: GAP}, now=0.0, wall=0.0)  # visit limit 2 GAP + 5 = 125 sim s
    watch.liveliness(0, True, wall=0.0)
    goals: list[tuple[float, int]] = []
    visits, events, sent = [], [], 0
    x_heard = X[0]
    for i in range(int(wall_end / TICK)):
        wall = i * TICK
        t = min(SPEED * wall, stop)
        if not (frozen[0] <= wall < frozen[1]) and not (silent and wall >= frozen[0]):
            reports, goals = base.tick(t, goals), []
        else:
            reports = []
        for stamp, x in reports:
            keeper.hear(stamp)
            x_heard = x
            if keeper.travelling:
                v = keeper.observe(stamp, abs(x - X[keeper.current.vertex]))
                if v is not None:
                    visits.append((v.vertex, v.arrive, v.depart))
                    sent += 1
                    watch.on_visit(0, v.arrive, v.depart, wall)
        due = keeper.due(t)
        if due is not None:  # as BaseMotion.send_due
            goals.append((due[1], due[0].vertex))
            keeper.sent_from(abs(X[due[0].vertex] - x_heard))
        proc, done = (t, t) if own_clock else keeper.known_until(t)
        watch.on_progress(0, proc, sent, wall, done)
        events += watch.check(t, wall)
    return visits, events, watch


def exact(visits) -> bool:
    """Every visit at its planned times (the base travels exactly as planned; an independent formula)."""
    return all(v == k % 2 and a == 30.0 * k - 5 and d == 30.0 * k for k, (v, a, d) in enumerate(visits, 1))


def test_a_late_base_makes_its_robot_behind_not_lost():
    visits, events, watch = run()
    assert [e[0] for e in events] == ["behind"], events  # 360 sim s late: reported once, not a loss
    assert watch.live() == {0} and watch.robots[0].max_lag >= 300
    assert len(visits) >= 23 and exact(visits)  # and the visits are the ones a base on time makes
    assert visits == run(frozen=(0.0, 0.0))[0][:len(visits)]


def test_the_robots_own_clock_as_progress_was_the_cause():
    """What the robot reported before: its own clock.  The same late base makes it lost (CI: then dropped)."""
    visits, events, _ = run(own_clock=True)
    lost = [e for e in events if e[0] == "lost"]
    assert lost and lost[0][3].startswith("no visit in"), events
    assert exact(visits)  # its visits were right all along


def test_a_blocked_base_and_a_silent_base_are_still_lost():
    # reports keep coming but never nearer the goal: after stall_timeout the missing visits count
    _, events, _ = run(frozen=(0.0, 0.0), blocked=True)
    assert [e[0] for e in events][:1] == ["lost"] and events[0][3].startswith("no visit in"), events
    # no report at all from 1 wall s on: the robot's progress stands, the monitor calls it stuck
    _, events, _ = run(frozen=(1.0, 1.0), silent=True, wall_end=14.0)
    lost = [e for e in events if e[0] == "lost"]
    assert lost and lost[0][3].startswith("stuck"), events


def test_a_run_ends_with_every_visit_known():
    """The clock stops at 600 while the base is 3 wall s late: it catches up at the last time (its goals
    back-dated) and the robot's reports then hold every visit up to 600, as the monitor's drain needs."""
    visits, events, watch = run(frozen=(7.0, 10.5), stop=600.0)
    assert [e[0] for e in events] == ["behind"], events
    assert watch.caught_up(600.0) and watch.robots[0].complete >= 600.0
    assert len(visits) == 20 and exact(visits)  # every planned arrival 30 k - 5 <= 600


def test_known_until_caps():
    k = ScheduleKeeper(planned, 0.0, arrival_radius=0.5, stall_timeout=120.0, report_slack=1.0)
    assert k.known_until(50.0) == (0.0, 0.0)  # nothing heard: the start
    k.hear(40.0)
    assert k.known_until(50.0) == (41.0, 0.0 + 1.0)  # holding, departure decided at 0 (leave_at)
    assert k.due(50.0) is not None  # a late departure at 0, sent at 50
    k.hear(45.0)  # a report after the goal, from before the base took it: the arrival may precede it
    assert k.known_until(50.0) == (46.0, 1.0)
    k.observe(45.0, 25.0)
    k.observe(46.0, 24.0)  # nearer: under way, later reports are of this move
    assert k.known_until(50.0) == (47.0, 47.0)
    assert k.known_until(46.5) == (46.5, 46.5)  # never past the robot's clock
    k.observe(48.0, 0.0)  # arrived at 48; holds until the planned departure 30
    assert k.due(49.0) is not None
    k.sent_from(25.0)  # where it stood when the goal went out
    k.observe(49.0, 25.0)
    assert k.known_until(50.0)[1] == 48.0 + 1.0  # a report from where it stood: not under way yet
    k.observe(50.0, 24.5)  # the first report nearer than where it stood
    assert k.known_until(50.0)[1] == 50.0
