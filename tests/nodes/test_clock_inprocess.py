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


def test_lockstep_clock_never_runs_a_window_past_the_slowest_reporter_and_sends_still_time_rarely(ros):
    """pace lockstep at full speed (speed 0): every /clock value is at most ``window`` past the progress
    reported before it; while the reporter stands still, time stands still and is re-sent only at the
    keepalive (not at ``rate``); time never runs backwards and ends at stop_at."""
    from persmon_msgs_json import Status
    from persmon_planner.nodes.common import wrap_for
    from persmon_planner.nodes.liveness_ros import progress_qos

    window, hold_at, hold_wall = 100.0, 300.0, 1.5
    pub = ros.driver.create_publisher(__import__("std_msgs.msg", fromlist=["String"]).String,
                                      "/persmon/progress/fake", progress_qos())
    state = {"progress": 0.0, "held_since": None}
    log: list[tuple[float, float, float]] = []  # (wall, clock value, progress reported before it)

    def report(t: float) -> None:
        state["progress"] = t
        pub.publish(wrap_for(ros.driver, "/persmon/progress/fake", Status(event="progress", time=t, data={})))

    def on_clock(m) -> None:
        t = m.clock.sec + m.clock.nanosec * 1e-9
        log.append((time.monotonic(), t, state["progress"]))
        if t >= hold_at and state["held_since"] is None:
            state["held_since"] = time.monotonic()  # the reporter stalls here for hold_wall s
        if state["held_since"] is None or time.monotonic() - state["held_since"] > hold_wall:
            report(t)

    ros.driver.create_subscription(Clock, "/clock", on_clock, 100)
    report(0.0)
    node = ros.add(ClockNode(context=ros.context, parameter_overrides=[
        Parameter("pace", value="lockstep"), Parameter("speed", value=0.0), Parameter("window", value=window),
        Parameter("rate", value=100.0), Parameter("participants", value=1), Parameter("stop_at", value=2000.0),
        Parameter("drain_timeout", value=5.0)]))
    t0 = time.monotonic()
    with pytest.raises(SystemExit):
        while time.monotonic() - t0 < 60:
            ros.executor.spin_once(timeout_sec=0.005)
            if state["held_since"] is not None and time.monotonic() - state["held_since"] > hold_wall \
                    and state["progress"] < log[-1][1]:
                report(log[-1][1])  # the reporter resumes and catches up with the clock
    assert node.done and log and log[-1][1] == 2000.0
    values = [t for _, t, _ in log]
    assert all(b >= a for a, b in zip(values, values[1:]))
    assert all(t <= p + window + 1e-9 for _, t, p in log), [x for x in log if x[1] > x[2] + window][:3]
    held = [t for w, t, _ in log if state["held_since"] + 0.1 <= w <= state["held_since"] + hold_wall - 0.1]
    # time stood still at most a window past the stalled reporter; at rate 100 Hz the 1.3 s would be 130
    # messages, the keepalive (0.5 s) re-sends it 2 or 3 times (late joiners hear it)
    assert held and len(set(held)) == 1 and held[0] <= hold_at + window, held
    assert 2 <= len(held) <= 4, len(held)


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
    ros.spin_until(lambda: got and got[-1] == 20.0, timeout=10)
    assert got and got[-1] == 20.0
