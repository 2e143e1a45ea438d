"""In-process ROS test harness: a Context per test, one executor, the test drives /clock.

Progress is explicit, never a fixed wall interval: at each clock step the harness spins until
every node has received the new simulated time, runs each node's timer callback once on it (the
nodes' timers are wall-clock polls of simulated time, see ``run_clock``), then spins until the
caller's ``settle`` condition holds, with a generous wall limit that fails the test loudly.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String


class RosHarness:
    """Owns a Context, an executor and a driver node that publishes /clock and String topics."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.driver = Node("test_driver", context=self.context)
        self.clock_pub = self.driver.create_publisher(Clock, "/clock", 10)
        self.executor.add_node(self.driver)
        self.nodes: list[Node] = []
        self.handled = 0  # subscription callbacks run in the nodes under test
        self.received: dict[str, list[str]] = {}
        self.t = 0.0

    def add(self, node: Node) -> Node:
        """Add ``node``; its subscription callbacks are counted, so the harness can tell when the
        messages in flight have all been handled (:meth:`quiesce`)."""
        self.nodes.append(node)
        for sub in node.subscriptions:
            sub.callback = self._counted(sub.callback)
        self.executor.add_node(node)
        return node

    def pause(self, node: Node) -> None:
        """Take ``node`` out of the executor (it stops hearing and acting, like a stalled process)."""
        self.nodes.remove(node)
        self.executor.remove_node(node)

    def resume(self, node: Node) -> None:
        self.nodes.append(node)
        self.executor.add_node(node)

    def _counted(self, cb: Callable) -> Callable:
        def run(msg) -> None:
            self.handled += 1
            cb(msg)
        return run

    def quiesce(self, quiet: int = 2, timeout: float = 60.0) -> bool:
        """Spin until ``quiet`` successive short spins handled no message: what the nodes sent each
        other (replies to replies included) has been delivered and handled."""
        end = time.monotonic() + timeout
        still = 0
        while time.monotonic() < end:
            before = self.handled
            self.executor.spin_once(timeout_sec=0.002)
            still = still + 1 if self.handled == before else 0
            if still >= quiet:
                return True
        return False

    def listen(self, topic: str, qos=10) -> list[str]:
        buf: list[str] = []
        self.received[topic] = buf
        self.driver.create_subscription(String, topic, lambda m: buf.append(m.data), qos)
        return buf

    def publisher(self, topic: str, qos=10):
        return self.driver.create_publisher(String, topic, qos)

    def publish_clock(self, t: float) -> None:
        self.t = t
        msg = Clock()
        # from the rounded nanoseconds: t = 378.99999999999983 is 379 s, not 378 s + (1e9 % 1e9) ns
        msg.clock.sec, msg.clock.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
        self.clock_pub.publish(msg)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)

    def spin_until(self, cond: Callable[[], bool], timeout: float = 30.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return cond()

    def step(self, t: float, settle: Callable[[], bool] | None = None, timeout: float = 60.0) -> None:
        """Publish simulated time ``t``; spin until every node's clock reads ``t``; then node by node
        (in the order added: producers first) run its timer callbacks once at ``t`` (so each node
        acts at every step, however fast the machine), and spin until the messages it sent have
        been handled and ``settle`` holds.  Raises TimeoutError after ``timeout`` wall seconds."""
        self.publish_clock(t)

        def seen() -> bool:
            return all(n.get_clock().now().nanoseconds * 1e-9 >= t - 1e-9 for n in self.nodes)

        # /clock is BEST_EFFORT with depth 1 (rclpy's TimeSource): on a loaded machine one message can be
        # lost for every node at once, so the same time is published again until all have it (idempotent)
        end = time.monotonic() + timeout
        while not seen() and time.monotonic() < end:
            if not self.spin_until(seen, timeout=min(0.5, max(0.0, end - time.monotonic()))):
                self.publish_clock(t)
        if not seen():
            late = [n.get_name() for n in self.nodes if n.get_clock().now().nanoseconds * 1e-9 < t - 1e-9]
            raise TimeoutError(f"sim t={t:g}: /clock not received within {timeout:g} wall s by {late}")
        for n in self.nodes:
            for tmr in n.timers:
                tmr.callback()
            if not self.quiesce(timeout=timeout):
                raise TimeoutError(f"sim t={t:g}: messages still flowing after {timeout:g} wall s")
            if settle is not None and not self.spin_until(settle, timeout=timeout):
                raise TimeoutError(f"sim t={t:g}: settle condition not reached within {timeout:g} wall s")

    def run_clock(self, t_end: float, dt: float, settle: Callable[[], bool] | None = None,
                  timeout: float = 60.0) -> None:
        """Advance simulated time to ``t_end`` in steps of ``dt`` (coarse ticks on purpose), each step
        with :meth:`step`'s explicit progress condition.

        The nodes' timers are wall-clock polls of simulated time on purpose: everything they decide
        (heartbeats, reports, loss and token timeouts, the attacker's decision) compares simulated
        times, and the robots must keep flushing their queued visits while the clock stands still
        (after ``stop_at``), which a sim-time timer would not do.  So progress per simulated second
        is made machine-independent here, by ticking every node at every step, not by changing
        their clock.

        ``settle`` (e.g. every visit published so far has been received): all nodes share this one
        thread, and a burst bigger than a reader's history would be dropped by DDS's in-process
        delivery.
        """
        t = self.t
        while t < t_end:
            t = min(t + dt, t_end)
            self.step(t, settle=settle, timeout=timeout)

    def close(self) -> None:
        for n in self.nodes:
            self.executor.remove_node(n)
            n.destroy_node()
        self.driver.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)


def visits_drained(robots, monitor) -> Callable[[], bool]:
    """A ``settle`` condition: every robot's outbox is empty and the monitor has every visit sent."""
    return lambda: all(not r.outbox for r in robots) and len(monitor.tracker) == sum(r.sent for r in robots)


def reports_drained(robots, world, monitor) -> Callable[[], bool]:
    """A ``settle`` condition: the world has every visit sent (it senses on each), and every detection it
    sensed for a robot was forwarded and reached the monitor."""
    return lambda: (world.heard == sum(r.sent for r in robots) and all(not r.report_box for r in robots)
                    and world.sensed == sum(r.reported for r in robots) == monitor.ledger.reports)
