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
