"""The clock node: time from ``start`` at ``speed``, never backwards, and exit at ``stop_at``."""

from __future__ import annotations

import time

import pytest
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from persmon_planner.nodes.clock_node import ClockNode, clock_message


def test_clock_message_carries_into_the_seconds():
    for t, exp in [(1.5, (1, 500_000_000)), (2.9999999999999996, (3, 0)), (378.99999999999983, (379, 0)),
                   (0.0, (0, 0)), (7.000000001, (7, 1))]:
        m = clock_message(t)
        assert (m.clock.sec, m.clock.nanosec) == exp, t


def test_clock_runs_from_start_and_exits_at_stop_at(ros):
    got: list[float] = []
    ros.driver.create_subscription(Clock, "/clock", lambda m: got.append(m.clock.sec + m.clock.nanosec * 1e-9), 100)
    node = ros.add(ClockNode(context=ros.context, parameter_overrides=[
        Parameter("start", value=10.0), Parameter("speed", value=200.0), Parameter("rate", value=100.0),
        Parameter("stop_at", value=50.0)]))
    t0 = time.monotonic()
    with pytest.raises(SystemExit) as exc:
        while time.monotonic() - t0 < 60:
            ros.executor.spin_once(timeout_sec=0.01)
    assert exc.value.code == 0 and node.done
    ros.spin_until(lambda: got and got[-1] == 50.0, timeout=10)
    assert got and got[0] >= 10.0 and got[-1] == 50.0, got[:3] + got[-3:]
    assert all(b >= a for a, b in zip(got, got[1:]))  # never backwards
    assert max(got) == 50.0  # nothing after stop_at


def test_time_starts_from_start_itself_for_a_subscriber_matched_last(ros):
    """``wait_for`` 1: the one subscriber's match starts time, so it may have heard no held time; its first
    /clock is ``start`` exactly, never start plus the wall time of one tick (a robot with ``rejoin`` takes its
    first /clock for the time it joined, and skipped its visits at ``start``: seen in ``persmon demo``).  Fails
    on the old clock, whose first message after the start was start + 13 us * speed."""
    node = ros.add(ClockNode(context=ros.context, parameter_overrides=[
        Parameter("start", value=5.0), Parameter("speed", value=1000.0), Parameter("rate", value=50.0),
        Parameter("wait_for", value=1)]))
    ros.spin(0.3)  # held at start, nobody listening
    assert not node.started
    got: list[float] = []
    ros.driver.create_subscription(Clock, "/clock", lambda m: got.append(m.clock.sec + m.clock.nanosec * 1e-9), 100)
    assert ros.spin_until(lambda: node.started, timeout=20)
    assert ros.spin_until(lambda: got and got[-1] > 5.0, timeout=10)
    assert got[0] == 5.0 and all(b >= a for a, b in zip(got, got[1:])), got[:3]


def test_clock_with_a_start_file_is_silent_and_still_until_the_file_exists(ros, tmp_path):
    """``start_file`` (how ``persmon demo`` starts the clock with the team): no /clock at all, and no start, while
    the file is missing, however long and with its subscriber matched; once it exists time starts from
    ``start`` itself and runs."""
    go = tmp_path / "clock.go"
    got: list[float] = []
    ros.driver.create_subscription(Clock, "/clock", lambda m: got.append(m.clock.sec + m.clock.nanosec * 1e-9), 100)
    node = ros.add(ClockNode(context=ros.context, parameter_overrides=[
        Parameter("start", value=5.0), Parameter("speed", value=1000.0), Parameter("rate", value=50.0),
        Parameter("wait_for", value=1), Parameter("start_file", value=str(go))]))
    assert ros.spin_until(lambda: node.pub.get_subscription_count() >= 1, timeout=20)
    ros.spin(1.0)  # 50 ticks with the subscriber matched
    assert not node.started and got == []
    go.touch()
    assert ros.spin_until(lambda: node.started, timeout=20)
    assert ros.spin_until(lambda: got and got[-1] > 5.0, timeout=10)
    assert got[0] == 5.0 and all(b >= a for a, b in zip(got, got[1:])), got[:3]


def test_lockstep_clock_never_runs_a_window_past_the_slowest_reporter_and_sends_still_time_rarely(ros):
    """pace lockstep at full speed (speed 0): every /clock value is at most ``window`` past the progress
    reported before it; while the reporter stands still, time stands still and is re-sent only at the
    keepalive (not at ``rate``); time never runs backwards and ends at stop_at.

    Load-independent: the re-sends are timed where the clock sends them (not when this executor gets
    round to delivering them), and the reporter resumes only after ``hold_wall`` s *and* two re-sends
    of the held time (an explicit progress condition instead of a wall window to count in)."""
    from persmon_msgs_json import Status
    from persmon_planner.nodes.common import wrap_for
    from persmon_planner.nodes.liveness_ros import progress_qos

    window, hold_at, hold_wall, rate = 100.0, 300.0, 1.5, 100.0
    pub = ros.driver.create_publisher(__import__("std_msgs.msg", fromlist=["String"]).String,
                                      "/persmon/progress/fake", progress_qos())
    state = {"progress": 0.0, "held_since": None, "released": False}
    log: list[tuple[float, float, float]] = []  # (wall, clock value, progress reported before it)
    sends: list[tuple[float, float]] = []  # (wall, value) of every /clock the node sent

    def report(t: float) -> None:
        state["progress"] = t
        pub.publish(wrap_for(ros.driver, "/persmon/progress/fake", Status(event="progress", time=t, data={})))

    def holding() -> bool:  # stalled: from hold_at until hold_wall s passed and the held time was re-sent twice
        if state["held_since"] is None or state["released"]:
            return False
        resends = sum(v == log[-1][1] for _, v in sends) - 1
        state["released"] = time.monotonic() - state["held_since"] > hold_wall and resends >= 2
        return not state["released"]

    def on_clock(m) -> None:
        t = m.clock.sec + m.clock.nanosec * 1e-9
        log.append((time.monotonic(), t, state["progress"]))
        if t >= hold_at and state["held_since"] is None:
            state["held_since"] = time.monotonic()  # the reporter stalls here for hold_wall s
        if not holding():
            report(t)

    ros.driver.create_subscription(Clock, "/clock", on_clock, 100)
    report(0.0)
    node = ros.add(ClockNode(context=ros.context, parameter_overrides=[
        Parameter("pace", value="lockstep"), Parameter("speed", value=0.0), Parameter("window", value=window),
        Parameter("rate", value=rate), Parameter("participants", value=1), Parameter("stop_at", value=2000.0),
        Parameter("drain_timeout", value=5.0)]))
    send = node.publish
    node.publish = lambda t: (sends.append((time.monotonic(), t)), send(t))[1]
    t0 = time.monotonic()
    with pytest.raises(SystemExit):
        while time.monotonic() - t0 < 60:
            ros.executor.spin_once(timeout_sec=0.005)
            if state["held_since"] is not None and not holding() and state["progress"] < log[-1][1]:
                report(log[-1][1])  # the reporter resumes and catches up with the clock
    assert node.done and log and log[-1][1] == 2000.0
    values = [t for _, t, _ in log]
    assert all(b >= a for a, b in zip(values, values[1:]))
    assert all(t <= p + window + 1e-9 for _, t, p in log), [x for x in log if x[1] > x[2] + window][:3]
    # time stood still at most a window past the stalled reporter, as one value
    held = [t for w, t, _ in log if state["held_since"] + 0.1 <= w <= state["held_since"] + hold_wall - 0.1]
    assert held and len(set(held)) == 1 and held[0] <= hold_at + window, held
    # while it stood still the clock re-sent it at the keepalive, never at `rate`: consecutive sends of the
    # held value are >= keepalive apart (at 100 Hz they would be 0.01 s), and it was re-sent (late joiners)
    walls = [w for w, v in sends if v == held[0]]
    gaps = [b - a for a, b in zip(walls, walls[1:])]
    assert len(walls) >= 3 and min(gaps) >= node.keepalive - 1e-3, gaps
    assert len(walls) <= (walls[-1] - walls[0]) / node.keepalive + 1, (len(walls), walls[-1] - walls[0])


def test_lockstep_clock_goes_on_when_a_participant_is_lost_after_the_start(ros):
    """``participants`` gates the start of time only: a reporter whose writer disappears later (a killed
    robot) leaves the live set, and the clock runs on to stop_at with the one left (it stood still for
    ever when the count of live reporters fell below ``participants``)."""
    from std_msgs.msg import String

    from persmon_msgs_json import Status
    from persmon_planner.nodes.common import wrap_for
    from persmon_planner.nodes.liveness_ros import progress_qos

    pubs = {n: ros.driver.create_publisher(String, f"/persmon/progress/{n}", progress_qos()) for n in ("a", "b")}
    latest = [0.0]

    def report(t: float) -> None:
        for n, p in list(pubs.items()):
            p.publish(wrap_for(ros.driver, f"/persmon/progress/{n}", Status(event="progress", time=t, data={})))

    def on_clock(m) -> None:
        latest[0] = m.clock.sec + m.clock.nanosec * 1e-9
        if latest[0] >= 300.0 and "b" in pubs:
            ros.driver.destroy_publisher(pubs.pop("b"))  # reporter b dies at t = 300
        report(latest[0])

    ros.driver.create_subscription(Clock, "/clock", on_clock, 100)
    report(0.0)
    node = ros.add(ClockNode(context=ros.context, parameter_overrides=[
        Parameter("pace", value="lockstep"), Parameter("speed", value=0.0), Parameter("window", value=50.0),
        Parameter("rate", value=100.0), Parameter("participants", value=2), Parameter("stop_at", value=1000.0),
        Parameter("stall_timeout", value=600.0), Parameter("drain_timeout", value=5.0)]))
    t0 = time.monotonic()
    with pytest.raises(SystemExit):
        while time.monotonic() - t0 < 60:
            ros.executor.spin_once(timeout_sec=0.005)
    assert node.done and latest[0] == 1000.0 and "b" not in pubs
    assert node.reporters["/persmon/progress/b"].alive is False


def test_clock_ignores_use_sim_time_with_one_warning(ros):
    """``use_sim_time:=true`` (an easy slip: every other node takes it) would make the clock wait for its own
    /clock forever; it is switched off with one warning, and time runs to ``stop_at``."""
    got: list[float] = []
    ros.driver.create_subscription(Clock, "/clock", lambda m: got.append(m.clock.sec + m.clock.nanosec * 1e-9), 100)
    node = ros.add(ClockNode(context=ros.context, parameter_overrides=[
        Parameter("use_sim_time", value=True), Parameter("speed", value=200.0), Parameter("rate", value=100.0),
        Parameter("stop_at", value=20.0)]))
    assert node.get_parameter("use_sim_time").value is False
    t0 = time.monotonic()
    with pytest.raises(SystemExit):
        while time.monotonic() - t0 < 60:
            ros.executor.spin_once(timeout_sec=0.01)
    assert node.done
    # its timer would end the spin below again (SystemExit at its next tick: seen once in CI, the last /clock
    # message not yet at the driver), so the driver alone waits for that message
    ros.pause(node)
    ros.spin_until(lambda: got and got[-1] == 20.0, timeout=10)
    node.destroy_node()
    assert got and got[-1] == 20.0
