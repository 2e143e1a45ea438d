"""ROS wiring of ``persmon_planner.liveness``: progress topics with DDS liveliness, and the monitor's side.

Each reporter (every robot, the monitor) publishes ``status`` ``progress`` messages (``time``: the
simulated time it has processed; robots add ``sent``, the visits published so far) on its own
topic ``/persmon/progress/<name>`` with liveliness AUTOMATIC and a lease of ``lease`` wall seconds.
The lease is asserted by the DDS participant's own threads, so a process busy in Python stays
alive; a killed process or a cut link lets it expire.  Measured with the PyPI Fast DDS wheels:
the liveliness-changed event fires only when the *reader's* requested lease is finite, and it is
the reader's lease that times the loss, so readers and writers take the same ``lease``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from std_msgs.msg import String

from persmon_msgs_json import Status, topics

from ..liveness import Debouncer, LivenessWatch
from .common import now_s, subscribe_json, wrap_for

DEFAULT_LEASE = 2.0


def progress_qos(lease: float = DEFAULT_LEASE):
    """RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 (only the newest progress matters, and a late reader such as
    the clock discovering topics gets it), liveliness AUTOMATIC with ``lease`` wall s."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      liveliness=LivelinessPolicy.AUTOMATIC, liveliness_lease_duration=Duration(seconds=lease))


class ProgressPublisher:
    """Publishes ``progress`` on ``/persmon/progress/<name>`` when the processed time advances or its data
    (a robot's ``sent`` and ``complete``) change, at most every ``period`` wall s (each message costs every
    reader an executor round), and at least every ``lease / 3`` wall s while it is called, advance or not:
    between nodes of one process (one DDS participant) Fast DDS renews an AUTOMATIC writer's liveliness only
    when it writes, so a clock standing still for a lease would otherwise look like the death of every node
    in it.

    Data that change at a time standing still go out too: the topic is TRANSIENT_LOCAL, so a reader matched
    late (a monitor discovering a restarted robot) gets the newest report; one saying ``sent=0``, delivered
    after the 15 visits the robot had sent since, left them out of the monitor's live count, so it waited for
    15 visits it had and held a lockstep clock to a crawl (the likely cause of one hang of the chaos test: a
    robot killed and respawned while time stood still)."""

    def __init__(self, node: Node, name: str, lease: float = DEFAULT_LEASE, period: float = 0.05) -> None:
        self.node = node
        self.topic = topics.progress_topic(name)
        self.pub = node.create_publisher(String, self.topic, progress_qos(lease))
        self.last = -float("inf")
        self.last_data: dict[str, Any] | None = None
        self.period = period
        self.wall = -float("inf")
        self.keepalive = lease / 3.0

    def publish(self, t: float, **data: Any) -> None:
        if not math.isfinite(t):  # nothing processed yet (e.g. the monitor holding no visit of a robot)
            return
        wall = time.monotonic()
        news = t > self.last or data != self.last_data
        if (news and wall - self.wall >= self.period) or wall - self.wall >= self.keepalive:
            self.last, self.last_data, self.wall = max(t, self.last), data, wall
            self.pub.publish(wrap_for(self.node, self.topic, Status(event="progress", time=self.last, data=data)))


def subscribe_progress(node: Node, name: str, on_progress: Callable[[Status], None],
                       on_alive: Callable[[bool], None], lease: float = DEFAULT_LEASE):
    """Progress of reporter ``name``; ``on_alive(alive)`` on every liveliness change of its writer."""
    def cb(info) -> None:
        on_alive(info.alive_count > 0)

    return subscribe_json(node, Status, topics.progress_topic(name), on_progress, progress_qos(lease),
                          event_callbacks=SubscriptionEventCallbacks(liveliness=cb))


class MonitorLiveness:
    """The monitor's loss detection: a LivenessWatch fed by the robots' progress topics, liveliness
    events and visits; lost / back / behind as status events; re-plans debounced (``Debouncer``).

    ``monitor`` provides ``emit(event, now, **data)``, ``replan`` (bool), ``replan_delay`` (sim s)
    and a logger.  ``progress_period``: wall s between the monitor's own progress reports, sent on its
    tick; 0 (a lockstep clock at full speed) reports also as soon as a robot's progress or visit moves what it
    holds, so the clock does not wait for the monitor's next tick to step."""

    def __init__(self, monitor: Node, *, lease: float, stuck_timeout: float, join_timeout: float,
                 timeout: float, window: float, expected_lag: float = 0.0, progress_period: float = 0.05) -> None:
        self.node = monitor
        self.lease = lease
        self.watch = LivenessWatch(stuck_timeout=stuck_timeout, join_timeout=join_timeout, timeout=timeout,
                                   expected_lag=expected_lag)
        self.debounce = Debouncer(window=window)
        self.subs: dict[int, Any] = {}
        self.own = ProgressPublisher(monitor, "monitor", lease, period=progress_period)
        self.eager = progress_period <= 0
        self.behind = 0  # episodes of a robot lagging by more than its limit
        self.still: tuple[float, float] = (-1.0, 0.0)  # (sim time, wall time it was first seen)
        self.settled_at: float | None = None

    def follow(self, robots) -> None:
        """Subscribe to the progress of robots not followed yet."""
        for r in robots:
            r = int(r)
            if r in self.subs:
                continue
            self.subs[r] = subscribe_progress(
                self.node, f"robot_{r}",
                lambda st, r=r: self.on_progress(r, st),
                lambda alive, r=r: self.watch.liveliness(r, alive, time.monotonic()), self.lease)

    def on_progress(self, r: int, st: Status) -> None:
        sent, complete = st.data.get("sent", 0), st.data.get("complete", st.time)
        if not isinstance(sent, int) or not isinstance(complete, (int, float)):
            raise ValueError(f"progress of robot {r}: data.sent must be an int and data.complete a number")
        self.watch.on_progress(r, st.time, sent, time.monotonic(), float(complete))
        if self.eager:
            self.report()

    def set_plan(self, gaps: dict[int, float], now: float) -> None:
        self.follow(gaps)
        self.watch.set_plan(gaps, now, time.monotonic())
        self.debounce.planned = frozenset(gaps)

    def visit(self, robot: int, arrive: float, depart: float, count: int = 1) -> None:
        if robot not in self.subs:
            self.follow([robot])
        self.watch.on_visit(robot, arrive, depart, time.monotonic(), count)
        if self.eager:
            self.report()

    def report(self, now: float | None = None) -> None:
        """The monitor's progress: the time up to which it holds every live robot's visits, at most ``now`` on
        its tick.  Reported on a robot's input (``now`` None) it is that time alone, with no live robot the
        monitor's own: every robot's progress, and with it what the monitor holds, is at most the clock's
        time, and the monitor's own clock may not have seen the /clock message the robots answered yet (its
        timer would then be what moved the lockstep clock on)."""
        held = self.watch.held_until()
        if now is None:
            now = held if math.isfinite(held) else now_s(self.node)
        self.own.publish(min(now, held))

    def tick(self, now: float) -> None:
        wall = time.monotonic()
        self.report(now)
        log = self.node.get_logger()
        changed = False
        for kind, r, t, why in self.watch.check(now, wall):
            st = self.watch.robots[r]
            if kind == "lost":
                log.warning(f"robot {r} lost at t={t:g}: {why}")
                last = st.last_visit if st.last_visit > -float("inf") else None
                self.node.emit("robot_lost", t, robot=r, last_visit=last, reason=why)
                changed = True
            elif kind == "back":
                log.warning(f"robot {r} is back at t={t:g} ({why})")
                self.node.emit("robot_back", t, robot=r)
                changed = True
            else:
                self.behind += 1
                log.warning(f"robot {r} is {why}", throttle_duration_sec=5.0)
        if changed:
            self.debounce.changed(wall)
        robots = self.debounce.poll(self.watch.live() & (set(self.watch.limits) | set(self.subs)), wall)
        if robots and self.node.replan:
            self.node.emit("replan", now, robots=sorted(robots), start_time=now + self.node.replan_delay,
                           reason="live robots changed")

    def settled(self, now: float, quiet: float = 0.5) -> bool:
        """True once per value of ``now`` that has stood still for ``quiet`` wall s with every visit in."""
        wall = time.monotonic()
        if now != self.still[0]:
            self.still = (now, wall)
            return False
        if self.settled_at == now or wall - self.still[1] < quiet or not self.watch.robots:
            return False
        if self.watch.caught_up(now):
            self.settled_at = now
            return True
        return False

    def summary(self, now: float) -> dict[str, Any]:
        return {"robots": self.watch.summary(), "caught_up": self.watch.caught_up(now),
                "behind_episodes": self.behind,
                "max_lag": max((st.max_lag for st in self.watch.robots.values()), default=0.0)}


def monitor_liveness(node: Node) -> MonitorLiveness:
    """The monitor's MonitorLiveness from its parameters ``lease``, ``stuck_timeout``, ``join_timeout``,
    ``loss_timeout``, ``replan_window``, ``expected_lag`` and ``progress_period`` (declared here)."""
    def p(name: str, default: float) -> float:
        return float(node.declare_parameter(name, default).value)

    return MonitorLiveness(node, lease=p("lease", DEFAULT_LEASE), stuck_timeout=p("stuck_timeout", 10.0),
                           join_timeout=p("join_timeout", 30.0), timeout=p("loss_timeout", 0.0),
                           window=p("replan_window", 1.0), expected_lag=p("expected_lag", 0.0),
                           progress_period=p("progress_period", 0.05))
