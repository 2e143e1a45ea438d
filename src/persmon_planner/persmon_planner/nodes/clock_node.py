"""persmon-clock: publishes simulated time on /clock at a wall ``rate`` and a ``speed``-up.

With ``pace:=lockstep`` it never runs more than ``window`` simulated seconds ahead of the
progress the robots and the monitor report (``/persmon/progress/<name>``, see
``liveness_ros``), so a speed the machine cannot keep up with slows the clock down instead of
making the nodes fall behind.  ``speed:=0`` (lockstep only) is "as fast as possible": the clock then
also steps by a whole window as soon as a progress report shows every reporter at the time it sent, not
only on its timer, so time moves as fast as the chain clock -> nodes -> progress -> clock goes round
instead of once or twice per ``rate`` tick (a step on every report would cut the window into small steps,
each of which wakes every node).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from persmon_msgs_json import Status, topics
from persmon_planner.nodes.params import DescribedNode

from .common import spin_node
from .liveness_ros import DEFAULT_LEASE, subscribe_progress


@dataclass
class Reporter:
    alive: bool | None = None
    progress: float | None = None
    wall: float = 0.0  # wall time the progress last advanced


def lockstep_target(t: float, reporters: dict[str, Reporter], window: float, wall: float,
                    stall_timeout: float) -> float:
    """The furthest the clock may go from ``t``: ``window`` past the slowest reporter that counts.

    A reporter counts while DDS says it is alive and it is not stalled: one whose progress has not
    moved for ``stall_timeout`` wall s while it holds the clock back is left behind (the monitor
    declares it stuck), so one hung node cannot stop time for the others.  Never below ``t``."""
    counted = [p.progress for p in reporters.values()
               if p.alive is not False and p.progress is not None
               and not (wall - p.wall > stall_timeout and p.progress + window <= t)]
    return max(t, min(counted) + window) if counted else t


class ClockNode(DescribedNode):
    """Simulated clock: sim time advances by ``speed`` seconds per wall second.

    Parameters: ``rate`` (Hz, wall), ``speed``, ``start`` (sim s), ``stop_at`` (sim s; the node
    exits after publishing it, 0 = run forever), ``wait_for`` (time stands still at ``start``
    until this many subscribers are matched on /clock, so no node misses the start of time
    however slowly DDS discovery goes), ``pace`` (``free`` or ``lockstep``), ``window`` (sim s,
    lockstep), ``participants`` (progress reporters to hear before time starts; at ``stop_at`` the
    clock also waits, up to ``drain_timeout`` wall s, until every live reporter has reached it),
    ``lease`` and ``stall_timeout`` (wall s), ``start_file`` (a path: before anything else, time stands still
    and no /clock is sent until that file exists; ``persmon demo`` starts the clock with the other nodes, so
    its discovery of them overlaps their start-up, and creates the file once they all hold the plan).

    ``use_sim_time:=true`` (which every other persmon node takes) is ignored with a one-line warning:
    the clock is the source of simulated time, and on /clock it would wait for itself forever.
    """

    PARAM_DOCS = "clock"

    def __init__(self, **kwargs) -> None:
        super().__init__("persmon_clock", **kwargs)
        if self.get_parameter("use_sim_time").value:
            self.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, False)])
            self.get_logger().warning("clock: use_sim_time:=true ignored (the clock publishes /clock from wall "
                                      "time; on sim time it would wait for itself)")
        self.rate = float(self.declare_parameter("rate", 50.0).value)
        self.speed = float(self.declare_parameter("speed", 10.0).value)
        self.start = float(self.declare_parameter("start", 0.0).value)
        self.stop_at = float(self.declare_parameter("stop_at", 0.0).value)
        self.wait_for = int(self.declare_parameter("wait_for", 0).value)
        self.pace = str(self.declare_parameter("pace", "free").value)
        self.window = float(self.declare_parameter("window", 100.0).value)
        self.participants = int(self.declare_parameter("participants", 0).value)
        self.all_heard = False
        self.lease = float(self.declare_parameter("lease", DEFAULT_LEASE).value)
        self.stall_timeout = float(self.declare_parameter("stall_timeout", 10.0).value)
        self.drain_timeout = float(self.declare_parameter("drain_timeout", 30.0).value)
        self.start_file = str(self.declare_parameter("start_file", "").value)
        if self.pace not in ("free", "lockstep"):
            raise ValueError(f"pace must be 'free' or 'lockstep', got {self.pace!r}")
        if self.rate <= 0 or self.speed < 0 or (self.speed == 0 and self.pace == "free"):
            raise ValueError(f"rate must be > 0 and speed > 0 (or 0 with pace lockstep); rate={self.rate}, "
                             f"speed={self.speed}")
        if self.pace == "lockstep" and not self.window > 0:
            raise ValueError(f"window must be > 0, got {self.window}")
        self.pub = self.create_publisher(Clock, topics.CLOCK, 10)
        self.reporters: dict[str, Reporter] = {}
        self.subs: dict[str, object] = {}
        self.t0 = time.monotonic()
        self.t = self.start
        self.last_wall = self.t0
        self.started = False
        self.all_heard = False
        self.done = False
        self.drain_since: float | None = None
        self.max_lag = 0.0
        self.last_sent, self.last_sent_wall = -math.inf, -math.inf
        self.keepalive = 0.5
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.timer = self.create_timer(1.0 / self.rate, self.tick, clock=steady)
        if self.participants:
            self.discover()
            self.discovery = self.create_timer(0.5, self.discover, clock=steady)
        self.get_logger().info(f"clock: {self.pace}, {self.speed or 'max'}x at {self.rate} Hz, "
                               f"stop_at={self.stop_at or 'never'}")
        if self.start_file:
            self.get_logger().info(f"clock: holding time at {self.start:g} until {self.start_file} exists")

    # ------------------------------------------------------------------ progress reporters
    def discover(self) -> None:
        prefix = topics.PROGRESS + "/"
        for name, _types in self.get_topic_names_and_types():
            if name.startswith(prefix) and name not in self.subs:
                rep = self.reporters[name] = Reporter()
                self.subs[name] = subscribe_progress(
                    self, name[len(prefix):], lambda st, r=rep: self.on_progress(r, st),
                    lambda alive, r=rep: setattr(r, "alive", alive), self.lease)

    def on_progress(self, rep: Reporter, st: Status) -> None:
        if rep.progress is None or st.time > rep.progress:
            rep.progress, rep.wall = st.time, time.monotonic()
            if self.speed == 0 and self.pace == "lockstep" and self.started and not self.done and \
                    lockstep_target(self.t, self.reporters, self.window, rep.wall, self.stall_timeout) >= \
                    self.t + self.window:
                self.tick()  # as fast as possible: a whole window's step once every reporter has reached now

    def heard(self) -> int:
        return sum(p.progress is not None and p.alive is not False for p in self.reporters.values())

    # ------------------------------------------------------------------ time
    def sim_now(self) -> float:
        return self.start + (time.monotonic() - self.t0) * self.speed

    def advance(self) -> float:
        wall = time.monotonic()
        dt, self.last_wall = wall - self.last_wall, wall
        if self.pace == "free":
            return self.sim_now()
        if not self.all_heard:  # time starts once every participant has reported; a reporter lost later
            if self.heard() < self.participants:  # (killed, its lease expired) must not stop it again
                return self.t
            self.all_heard = True
        target = lockstep_target(self.t, self.reporters, self.window, wall, self.stall_timeout)
        return target if self.speed == 0 else min(self.t + self.speed * dt, target)

    def tick(self) -> None:
        if not self.started:
            if self.start_file and not os.path.exists(self.start_file):
                return  # started before the team holds its plan (persmon demo), silent until told
            if self.wait_for and self.pub.get_subscription_count() < self.wait_for:
                self.t0 = self.last_wall = time.monotonic()  # hold time at `start`
                self.publish(self.t)
                return
            self.get_logger().info(f"clock: {self.pub.get_subscription_count()} subscribers, starting")
            self.started = True
            # time starts from `start` itself: the subscriber whose match started it has heard no held time,
            # and a robot with ``rejoin`` takes its first /clock for the time it joined (a first message of
            # start + 13 us * speed once cost a robot its visit at t = 0)
            self.t0 = self.last_wall = time.monotonic()
            self.last_sent, self.last_sent_wall = self.t, self.t0
            self.publish(self.t)
            return
        if not self.done:
            self.t = max(self.t, self.advance())
            if self.stop_at and self.t >= self.stop_at:
                self.t = self.stop_at
                self.done = True
                self.drain_since = time.monotonic()
        live = [p.progress for p in self.reporters.values() if p.alive is not False and p.progress is not None]
        if live:
            self.max_lag = max(self.max_lag, self.t - min(live))
        wall = time.monotonic()
        # lockstep: time that stands still is re-sent only every `keepalive` wall s (late joiners), since
        # every /clock message wakes every node of the team
        if self.pace == "free" or self.t != self.last_sent or wall - self.last_sent_wall >= self.keepalive:
            self.last_sent, self.last_sent_wall = self.t, wall
            self.publish(self.t)
        if self.done and self.drained():
            self.get_logger().info(f"clock: reached stop_at={self.stop_at}; largest lag of a reporter "
                                   f"{self.max_lag:g} sim s")
            raise SystemExit(0)

    def drained(self) -> bool:
        """At ``stop_at``: every live reporter got there (or ``drain_timeout`` passed)."""
        if not self.participants:
            return True
        late = [n for n, p in self.reporters.items()
                if p.alive is not False and (p.progress is None or p.progress < self.stop_at)]
        if late and time.monotonic() - self.drain_since > self.drain_timeout:
            self.get_logger().warning(f"clock: {late} did not reach stop_at within {self.drain_timeout:g} wall s")
            return True
        return not late

    def publish(self, t: float) -> None:
        self.pub.publish(clock_message(t))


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
