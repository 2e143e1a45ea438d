"""Loss detection that does not mistake lag for death (persmon_planner.liveness), and the re-plan debouncer."""

from __future__ import annotations

from persmon_planner.liveness import Debouncer, LivenessWatch


def watch(robots=(0, 1), **kw) -> LivenessWatch:
    w = LivenessWatch(stuck_timeout=5.0, join_timeout=20.0, **kw)
    w.set_plan({r: 10.0 for r in robots}, now=0.0, wall=0.0)  # limits 2 * 10 + 0 + 5 = 25 sim s
    for r in robots:
        w.liveliness(r, True, wall=0.0)
        w.on_progress(r, 0.0, 0, wall=0.0)
    return w


def test_lag_is_not_death_but_is_reported_once_as_behind():
    w = watch()
    # robot 1 keeps up; robot 0 lags 1000 sim s behind the monitor but progresses and visits
    for k in range(1, 50):
        wall = 0.1 * k
        w.on_progress(1, 100.0 * k, k, wall)
        w.on_visit(1, 100.0 * k - 1, 100.0 * k, wall)
        t0 = max(0.0, 100.0 * k - 1000)
        w.on_visit(0, t0, t0, wall)
        w.on_progress(0, t0, k, wall)
        ev = w.check(100.0 * k, wall)
        assert all(kind == "behind" and r == 0 for kind, r, _, _ in ev), ev
    assert w.live() == {0, 1}
    assert w.check(4900.0, 5.0) == []  # "behind" is reported once per episode
    assert w.robots[0].behind and w.robots[0].max_lag >= 1000


def test_liveliness_loss_and_return():
    w = watch(robots=(0,))
    w.liveliness(0, False, wall=1.0)
    (ev,) = w.check(10.0, 1.0)
    assert ev[:3] == ("lost", 0, 10.0) and "liveliness" in ev[3]
    w.liveliness(0, True, wall=2.0)
    assert w.check(11.0, 2.0) == []  # alive again but no progress yet: not back
    w.on_progress(0, 11.0, 0, wall=2.5)
    assert [e[:2] for e in w.check(12.0, 2.5)] == [("back", 0)]


def test_a_report_makes_an_unmatched_robot_alive_but_does_not_revive_a_dead_one():
    w = LivenessWatch(stuck_timeout=5.0, join_timeout=20.0)
    w.set_plan({0: 10.0}, now=0.0, wall=0.0)
    assert w.robots[0].alive is None
    w.on_progress(0, 1.0, 0, wall=0.5)  # its match event never came: the report is proof enough
    assert w.robots[0].alive is True and w.check(1.0, 0.5) == []
    w.liveliness(0, False, wall=1.0)
    w.on_progress(0, 2.0, 0, wall=1.1)  # a report handled after the event of its writer's death
    assert w.robots[0].alive is False
    assert [e[:2] for e in w.check(3.0, 1.2)] == [("lost", 0)]


def test_stuck_counts_wall_time_from_when_the_monitor_passed_the_robot():
    w = watch(timeout=1000.0)  # no visit limit in play
    # time stood still (clock waiting) for a long wall while: nobody is stuck
    assert w.check(0.0, 100.0) == []
    w.on_progress(1, 50.0, 0, 100.0)
    assert w.check(50.0, 101.0) == []  # robot 0 is behind from wall 101 on
    assert w.check(50.0, 105.5) == []
    w.on_progress(1, 60.0, 0, 106.0)
    ev = w.check(60.0, 106.5)
    assert [e[:2] for e in ev] == [("lost", 0)] and ev[0][3].startswith("stuck")


def test_every_robot_standing_still_at_once_is_a_stalled_machine_not_a_loss():
    w = watch(timeout=1000.0)
    for r in (0, 1):
        w.on_progress(r, 50.0, 0, 1.0)
    # the clock went on to 200 while neither robot progressed for 12 wall s (measured at load 14)
    assert w.check(200.0, 2.0) == [] and w.check(200.0, 14.0) == []
    assert w.live() == {0, 1}
    w.on_progress(1, 210.0, 0, 14.5)  # robot 1 moves again, robot 0 does not: now robot 0 is stuck
    ev = w.check(210.0, 15.0)
    assert [e[:2] for e in ev] == [("lost", 0)] and ev[0][3].startswith("stuck"), ev
    one = watch(robots=(0,), timeout=1000.0)  # a robot alone is judged by its own progress
    one.on_progress(0, 50.0, 0, 1.0)
    one.check(200.0, 2.0)
    assert [e[:2] for e in one.check(200.0, 8.0)] == [("lost", 0)]


def test_no_visit_is_measured_on_the_robots_own_time_and_only_with_every_visit_in():
    w = watch(robots=(0,))
    w.on_visit(0, 1.0, 2.0, 0.1)
    w.on_progress(0, 40.0, sent=2, wall=0.2)  # 38 s of its time without a visit, but one visit in flight
    assert w.check(40.0, 0.2) == []
    w.on_visit(0, 30.0, 30.0, 0.3)  # the visit arrives
    assert w.check(40.0, 0.3) == []
    w.on_progress(0, 60.0, sent=2, wall=0.4)  # 30 s since its last visit > 25
    ev = w.check(60.0, 0.4)
    assert [e[:2] for e in ev] == [("lost", 0)] and ev[0][3].startswith("no visit")
    w.on_progress(0, 70.0, sent=2, wall=0.5)
    assert w.check(70.0, 0.5) == []  # progress alone does not bring it back: it needs a new visit
    w.on_visit(0, 65.0, 66.0, 0.6)
    assert [e[:2] for e in w.check(70.0, 0.6)] == [("back", 0)]


def test_outbox_limits_what_the_robot_vouches_for():
    w = watch(robots=(0,), expected_lag=1000.0)
    w.on_progress(0, 100.0, sent=0, wall=0.1, complete=10.0)  # visits after t=10 still queued
    assert w.check(100.0, 0.1) == []


def test_never_heard_robot_is_lost_join_timeout_after_the_team_started():
    w = LivenessWatch(stuck_timeout=5.0, join_timeout=20.0)
    w.set_plan({0: 10.0}, now=0.0, wall=0.0)
    assert w.check(0.0, 100.0) == []  # time still stands at the plan's arrival: start-up, however long
    assert w.check(1000.0, 119.0) == []  # started at wall 119
    assert w.check(1000.0, 138.0) == []
    assert [e[:2] for e in w.check(1000.0, 140.0)] == [("lost", 0)]


def test_start_up_is_not_loss():
    """Issue 22: no robot is declared lost before it has been heard once and the team has started."""
    w = LivenessWatch(stuck_timeout=5.0, join_timeout=20.0)
    w.set_plan({0: 10.0, 1: 10.0, 2: 10.0}, now=0.0, wall=0.0)
    for r in (0, 1, 2):
        w.liveliness(r, True, 0.1)  # matched by DDS only: not heard
    w.on_progress(0, 0.0, 0, wall=0.2)
    w.liveliness(0, False, 3.0)  # robot 0's lease expires before time starts (a starved process)
    w.liveliness(1, False, 3.0)  # robot 1's too, never having reported
    assert w.check(0.0, 5.0) == [] and w.live() == {0, 1, 2}
    w.liveliness(0, True, 6.0)
    w.on_progress(1, 0.0, 0, wall=6.0)
    w.liveliness(1, True, 6.0)
    w.on_progress(2, 0.0, 0, wall=6.0)
    assert w.check(0.0, 7.0) == []
    for k in range(1, 5):  # the team runs: still nobody lost
        for r in (0, 1, 2):
            w.on_visit(r, 4.0 * k, 4.0 * k, 7.0 + k)
            w.on_progress(r, 5.0 * k, k, wall=7.0 + k)
        assert w.check(5.0 * k, 7.0 + k) == []
    w.liveliness(2, False, 12.0)  # heard, team started: now an expired lease is a loss
    assert [e[:2] for e in w.check(20.0, 12.1)] == [("lost", 2)]


def test_reported_times_never_run_backwards():
    w = watch()
    w.check(100.0, 0.1)
    w.liveliness(1, False, 0.2)
    (ev,) = w.check(90.0, 0.2)  # the monitor's clock stepped back (e.g. a restarted clock)
    assert ev[2] == 100.0


def test_caught_up():
    w = watch(expected_lag=1000.0)
    w.on_progress(0, 50.0, sent=3, wall=0.1)
    w.on_progress(1, 50.0, sent=0, wall=0.1)
    for k in range(2):
        w.on_visit(0, 10.0 * k, 10.0 * k, 0.1)
    assert not w.caught_up(50.0)
    w.on_visit(0, 20.0, 20.0, 0.2)
    assert w.caught_up(50.0) and not w.caught_up(51.0)


def test_debouncer_one_replan_per_change_within_the_window():
    d = Debouncer(window=1.0, planned=frozenset({0, 1, 2}))
    # all three "lost" then back one by one within the window: no re-plan at all
    d.changed(0.0)
    assert d.poll({0}, 0.5) is None
    d.changed(0.6)
    assert d.poll({0, 1, 2}, 1.1) is None
    # one robot lost for good: exactly one request, for the set as it stands when the window closes
    d.changed(2.0)
    d.changed(2.3)
    assert d.poll({0, 1}, 2.5) is None
    assert d.poll({0, 1}, 3.0) == {0, 1}
    assert d.poll({0, 1}, 3.5) is None
    # the next change waits a full window
    d.changed(3.6)
    assert d.poll({0, 1, 2}, 4.5) is None and d.poll({0, 1, 2}, 4.6) == {0, 1, 2}


def test_held_until_follows_the_visits_the_monitor_holds():
    """The monitor's own progress (what a lockstep clock waits for): the time up to which it holds every
    visit of every live robot, from the robots' (sent, complete) reports matched against visits received."""
    w = watch(expected_lag=1000.0)
    w.on_progress(0, 10.0, sent=2, wall=0.1)
    w.on_progress(1, 10.0, sent=0, wall=0.1)
    w.on_progress(0, 20.0, sent=3, wall=0.2)
    assert w.held_until() == 0.0  # robot 0's visits are not in yet
    w.on_visit(0, 1.0, 1.0, 0.3)
    w.on_visit(0, 5.0, 5.0, 0.3)
    assert w.held_until() == 10.0
    w.on_visit(0, 15.0, 15.0, 0.4)
    assert w.held_until() == 10.0  # robot 1 reported only up to 10
    w.on_progress(1, 30.0, sent=0, wall=0.5)
    assert w.held_until() == 20.0
