"""persmon-clock: publishes simulated time on /clock at a wall ``rate`` and a ``speed``-up."""

from __future__ import annotations

import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from persmon_msgs_json import topics

from .common import spin_node


class ClockNode(Node):
    """Simulated clock: sim time advances by ``speed`` seconds per wall second.

    Parameters: ``rate`` (Hz, wall), ``speed``, ``start`` (sim s), ``stop_at`` (sim s; the node
    exits after publishing it, 0 = run forever), ``wait_for`` (time stands still at ``start``
    until this many subscribers are matched on /clock, so no node misses the start of time
    however slowly DDS discovery goes).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("persmon_clock", **kwargs)
        self.rate = float(self.declare_parameter("rate", 50.0).value)
        self.speed = float(self.declare_parameter("speed", 10.0).value)
        self.start = float(self.declare_parameter("start", 0.0).value)
        self.stop_at = float(self.declare_parameter("stop_at", 0.0).value)
        self.wait_for = int(self.declare_parameter("wait_for", 0).value)
        if self.rate <= 0 or self.speed <= 0:
            raise ValueError(f"rate and speed must be > 0 (rate={self.rate}, speed={self.speed})")
        self.pub = self.create_publisher(Clock, topics.CLOCK, 10)
        self.t0 = time.monotonic()
        self.done = False
        self.timer = self.create_timer(1.0 / self.rate, self.tick)
        self.get_logger().info(f"clock: {self.speed}x at {self.rate} Hz, stop_at={self.stop_at or 'never'}")

    def sim_now(self) -> float:
        return self.start + (time.monotonic() - self.t0) * self.speed

    def tick(self) -> None:
        if self.wait_for and self.pub.get_subscription_count() < self.wait_for:
            self.t0 = time.monotonic()  # hold time at `start`
        elif self.wait_for:
            self.get_logger().info(f"clock: {self.pub.get_subscription_count()} subscribers, starting")
            self.wait_for = 0
        t = self.sim_now()
        if self.stop_at and t >= self.stop_at:
            t = self.stop_at
            self.done = True
        self.pub.publish(clock_message(t))
        if self.done:
            self.get_logger().info(f"clock: reached stop_at={self.stop_at}")
            raise SystemExit(0)


def clock_message(t: float) -> Clock:
    """/clock at ``t`` s, split from the rounded nanoseconds (t = 2.9999999999999996 is 3 s, where
    ``int(t)`` s + ``round(frac * 1e9) % 1e9`` ns would be 2 s: time going back by a second)."""
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
    return msg


def main(args: list[str] | None = None) -> int:
    return spin_node(ClockNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
