"""``motion:=base``: the robot node drives a mobile base through standard ROS 2 messages.

In its namespace (parameter ``namespace``; default the node's own namespace, or ``/robot_<k>`` for
a node in the root namespace) the robot publishes each next vertex as ``geometry_msgs/PoseStamped``
on ``goal_pose`` (frame ``map``; the topic Nav2's ``bt_navigator`` and RViz's "2D Goal Pose" use;
the orientation faces the vertex after it, so the base does not turn on the spot when it leaves;
the stamp is the departure time it was sent for), reads ``nav_msgs/Odometry`` on ``odom`` (its
pose taken as map coordinates; the stamp as the time of the pose) and counts a vertex reached
within ``arrival_radius``.  The visit it publishes carries the time it actually got there and the
time it left, decided by :class:`persmon_robot.schedule.ScheduleKeeper`.  With ``initial_pose``
it also publishes the pose its plan has at the start on ``initialpose``
(``PoseWithCovarianceStamped``; for simulators: on a localised real robot leave it off).

The progress the robot reports (``/persmon/progress/robot_<k>``: processed time, visits complete up
to) follows its base's odometry, not its own clock: it knows of an arrival only from odometry
stamped at it, so with the base's reports late (its process starved on a loaded machine) the robot
is late with them, which the monitor reports as *behind* ("the machine cannot keep up"), and a base
that sends nothing at all leaves the robot's progress standing, which the monitor declares *stuck*
after its ``stuck_timeout`` wall s.  (Judged on the robot's own clock, 3 wall s of late odometry at
60x looked like "no visit for longer than the plan allows": the robot was dropped from the plan.)
``odom_slack`` (sim s, default 1): odometry this much older than the robot's clock still counts as
current (a base stamps it in steps).

Status events on ``/persmon/status``: ``stalled`` (no progress for ``stall_timeout`` sim s, data:
robot, vertex, distance, since), ``base_moving`` (progress again), ``bad_odom`` (a non-finite
odometry message, dropped; at most one event per ``stall_timeout``).  Heartbeats gain
``lateness`` (sim s behind schedule) and ``base`` (``travelling``, ``holding`` or ``stalled``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry

from persmon_msgs_json import Status, Visit, topics
from persmon_planner.nodes.common import now_s, publish_json, wrap_for

from .pose import yaw_quaternion  # noqa: F401 (base_sim and the ir-sim fleet import it from here)
from .schedule import ScheduleKeeper, Target, scheduled_position, vertex_positions

if TYPE_CHECKING:
    from .robot_node import RobotNode


def stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def set_stamp(header, t: float) -> None:
    t = max(0.0, t)
    header.stamp.sec = int(t)
    header.stamp.nanosec = min(int(round((t - int(t)) * 1e9)), 999_999_999)


class BaseMotion:
    """The robot node's hook for ``motion:=base`` (parameters documented in the module docstring)."""

    def __init__(self, node: RobotNode) -> None:
        self.node = node
        ns = str(node.declare_parameter("namespace", "").value)
        if not ns:
            own = node.get_namespace()
            ns = own if own not in ("", "/") else f"/robot_{node.robot_id}"
        self.ns = ns.rstrip("/")
        self.radius = float(node.declare_parameter("arrival_radius", 0.5).value)
        self.stall_timeout = float(node.declare_parameter("stall_timeout", 60.0).value)
        self.initial_pose = bool(node.declare_parameter("initial_pose", False).value)
        self.goal_stamp = str(node.declare_parameter("goal_stamp", "departure").value)
        self.odom_slack = float(node.declare_parameter("odom_slack", 1.0).value)
        if self.radius <= 0 or not math.isfinite(self.radius):
            raise ValueError(f"arrival_radius: must be a finite number > 0, got {self.radius}")
        if self.goal_stamp not in ("departure", "now"):
            raise ValueError(f"goal_stamp: 'departure' or 'now', got {self.goal_stamp!r}")
        self.goal_pub = node.create_publisher(PoseStamped, f"{self.ns}/goal_pose", 10)
        self.init_pub = node.create_publisher(PoseWithCovarianceStamped, f"{self.ns}/initialpose", 10)
        self.odom_sub = node.create_subscription(Odometry, f"{self.ns}/odom", self.on_odom_message, 50)
        self.keeper: ScheduleKeeper | None = None
        self.xy: np.ndarray | None = None
        self.pose: tuple[float, float, float] | None = None  # (t, x, y) of the last good odometry
        self.last_bad = -math.inf
        self.odom_count = 0
        self.was_stalled = False
        self.ready = False  # the base has answered (and, with initial_pose, stands where the plan starts)
        self.init_p: np.ndarray | None = None
        self.init_msg: PoseWithCovarianceStamped | None = None
        self.waiting_since = 0.0
        self.silent_reported = False
        self.ticks = 0
        node.get_logger().info(f"robot {node.robot_id}: base motion on {self.ns}/goal_pose, {self.ns}/odom")

    # ------------------------------------------------------------------ plans
    def planned(self, t0: float, t1: float) -> list[Target]:
        """The plan's visits with planned arrival in [t0, t1), from the robot node's segments."""
        out: list[Target] = []
        segs = self.node.segments
        for k, (s, motion, pid) in enumerate(segs):
            e = segs[k + 1][0] if k + 1 < len(segs) else math.inf
            lo, hi = max(s, t0), min(e, t1)
            if motion is None or hi <= lo:
                continue
            b = motion.visits(lo, hi)
            out += [Target(int(v), float(a), float(d), pid) for v, a, d in zip(b.vertex, b.arrive, b.depart)]
        return out

    def on_plan(self, start: float, walk_motion: Any | None) -> None:
        """A plan takes effect from planned time ``start``; ``walk_motion`` is set for the first plan of a walk."""
        inst = self.node.inst
        if self.xy is None:
            self.xy, own = vertex_positions(inst)
            if not own:
                self.node.get_logger().warning(
                    f"robot {self.node.robot_id}: instance has no distinct vertex positions; driving to a "
                    "layout of the metric closure (classical MDS)")
        if self.keeper is None:
            hold = None
            if walk_motion is not None and hasattr(walk_motion, "sched"):
                tau = start - walk_motion.start + walk_motion.sched.phase
                u, w, f, left = scheduled_position(walk_motion.sched, tau)
                hold = start + left if math.isfinite(left) else None
                if self.initial_pose:
                    self.init_p = (1 - f) * self.xy[u] + f * self.xy[w]
                    self.publish_initial_pose(start, self.init_p, self.xy[w] - self.xy[u])
            span = float(np.max(inst.distance[np.isfinite(inst.distance)])) if inst.n > 1 else 1.0
            self.waiting_since = start
            self.keeper = ScheduleKeeper(self.planned, start, arrival_radius=self.radius,
                                         stall_timeout=self.stall_timeout, chunk=max(span, 1.0), hold_until=hold,
                                         report_slack=self.odom_slack)
            if self.pose is not None:
                self.keeper.hear(self.pose[0])
        else:
            self.keeper.replan(start)

    def publish_initial_pose(self, t: float, p: np.ndarray, heading: np.ndarray) -> None:
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = "map"
        set_stamp(msg.header, t)
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(p[0]), float(p[1])
        yaw = math.atan2(heading[1], heading[0]) if np.hypot(*heading) > 0 else 0.0
        q = yaw_quaternion(yaw)
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = q
        self.init_msg = msg
        self.init_pub.publish(msg)

    # ------------------------------------------------------------------ messages
    def status(self, event: str, t: float, **data: Any) -> None:
        publish_json(self.node, self.node.status_pub, Status(event=event, time=max(0.0, t),
                                                             data={"robot": self.node.robot_id, **data}))

    def on_odom_message(self, msg: Odometry) -> None:
        """:meth:`on_odom`; a robot stepping on the clock (lockstep) then reports its progress at once: it moves
        with the odometry, and the clock waits for it."""
        self.on_odom(msg)
        node = self.node
        if getattr(node, "step_on_clock", False):
            node.flush()
            node.report_progress(max(now_s(node), node.clock_seen))

    def on_odom(self, msg: Odometry) -> None:
        """Validate, then let the keeper see the pose (arrival at its stamp)."""
        t_now = now_s(self.node)
        p = msg.pose.pose.position
        t = stamp_s(msg.header.stamp)
        vals = (p.x, p.y, t)
        if not all(math.isfinite(v) for v in vals):
            self.node.get_logger().warning(f"robot {self.node.robot_id}: dropped odometry with non-finite values "
                                           f"(x={p.x}, y={p.y})", throttle_duration_sec=5.0)
            if t_now - self.last_bad >= self.stall_timeout:
                self.last_bad = t_now
                self.status("bad_odom", t_now, reason="non-finite position or stamp")
            return
        if t <= 0:
            t = t_now  # an unstamped message: now
        self.odom_count += 1
        self.pose = (t, float(p.x), float(p.y))
        if self.keeper is not None:
            self.keeper.hear(t)
        if not self.ready:
            if self.initial_pose and self.keeper is None:
                return  # the initial pose comes with the plan: ready once the base stands there
            if self.init_p is not None and math.hypot(p.x - self.init_p[0], p.y - self.init_p[1]) > self.radius:
                return  # not placed yet (initialpose re-sent each tick until it is)
            if self.goal_pub.get_subscription_count() == 0:
                return  # its goal_pose reader not matched yet: a goal sent now would be lost (seen under load)
            self.ready = True
            self.node.get_logger().info(f"robot {self.node.robot_id}: base ready on {self.ns}/odom at t={t:g}")
        self.process(t)

    def process(self, t: float) -> None:
        k = self.keeper
        if k is None or self.pose is None or self.xy is None:
            return
        if k.travelling and k.current is not None:
            gx, gy = self.xy[k.current.vertex]
            v = k.observe(self.pose[0], math.hypot(self.pose[1] - gx, self.pose[2] - gy))
            if v is not None:
                self.publish_visit(v)
        self.send_due(t)

    def publish_visit(self, v) -> None:
        node = self.node
        visit = Visit(robot=node.robot_id, vertex=node.inst.ids[v.vertex], arrive=float(v.arrive),
                      depart=float(v.depart), plan_id=v.plan_id)
        node.outbox.append((wrap_for(node, topics.VISITS, visit), float(v.arrive), 1))
        node.history.add([visit])
        node.last_vertex, node.last_depart = v.vertex, float(v.depart)
        node.flush()

    def send_due(self, t: float) -> None:
        k = self.keeper
        if k is None or not self.ready:
            return
        due = k.due(t)
        if due is None:
            return
        tgt, dep = due
        after = k.peek()
        goal = self.xy[tgt.vertex]
        if self.pose is not None:  # where the base stands: progress (and having taken the goal) is judged from it
            k.sent_from(float(math.hypot(goal[0] - self.pose[1], goal[1] - self.pose[2])))
        if after is not None and after.vertex != tgt.vertex:
            head = self.xy[after.vertex] - goal
        elif self.pose is not None:
            head = goal - np.array(self.pose[1:])
        else:
            head = np.zeros(2)
        msg = PoseStamped()
        msg.header.frame_id = "map"
        set_stamp(msg.header, max(dep if self.goal_stamp == "departure" else t, 1e-9))  # stamp 0 means "now"
        msg.pose.position.x, msg.pose.position.y = float(goal[0]), float(goal[1])
        yaw = math.atan2(head[1], head[0]) if np.hypot(*head) > 0 else 0.0
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = yaw_quaternion(yaw)
        self.goal_pub.publish(msg)

    # ------------------------------------------------------------------ every tick
    def step(self, t: float) -> None:
        k = self.keeper
        if k is None:
            return
        self.ticks += 1
        if not self.ready:  # the first goal waits until the base answers where the plan starts
            if self.init_msg is not None and self.ticks % 10 == 0:
                self.init_pub.publish(self.init_msg)
            if not self.silent_reported and t - self.waiting_since > self.stall_timeout:
                self.silent_reported = True
                why = ("no odometry" if self.odom_count == 0 else "no reader of goal_pose"
                       if self.goal_pub.get_subscription_count() == 0 else "base not at the initial pose")
                self.node.get_logger().warning(f"robot {self.node.robot_id}: base stalled ({why}) for "
                                               f"{t - self.waiting_since:g} sim s; first goal not sent")
                self.status("stalled", t, vertex=None, distance=None, since=self.waiting_since, reason=why)
            return
        self.send_due(t)
        ref = self.pose[0] if self.pose is not None else t
        silent = k.travelling and not k.stalled and t - max(ref, k.last_progress) > self.stall_timeout
        if silent:
            k.stalled = True
        if silent or k.check_stall(ref):
            cur = k.current
            dist = None
            if self.pose is not None and cur is not None:
                dist = float(math.hypot(self.pose[1] - self.xy[cur.vertex][0], self.pose[2] - self.xy[cur.vertex][1]))
            why = "no odometry" if silent else "no progress towards the goal"
            self.node.get_logger().warning(f"robot {self.node.robot_id}: base stalled ({why}) since "
                                           f"t={k.last_progress:g} on the way to "
                                           f"{self.node.inst.ids[cur.vertex] if cur else '?'}")
            self.status("stalled", t, vertex=str(self.node.inst.ids[cur.vertex]) if cur else None,
                        distance=dist, since=k.last_progress, reason=why)
            self.was_stalled = True
        elif self.was_stalled and not k.stalled:
            self.was_stalled = False
            self.status("base_moving", t, lateness=k.lateness(t))

    def known_until(self, t: float) -> tuple[float, float]:
        """(processed, complete) to report at ``t``: from the base's odometry (ScheduleKeeper.known_until),
        so a lagging base makes the robot *behind*, not visit-less; ``(t, t)`` before any plan, the
        plan's start until the base is ready (placed, and its ``goal_pose`` reader matched)."""
        if self.keeper is None:
            return t, t
        if not self.ready:  # waiting for the base: it stands, and a base that never answers leaves the robot stuck
            s = min(t, self.keeper.start)
            return s, s
        return self.keeper.known_until(t)

    def heartbeat_data(self, t: float) -> dict[str, Any]:
        k = self.keeper
        if k is None:
            return {"lateness": 0.0, "base": "idle"}
        state = "stalled" if k.stalled else ("travelling" if k.travelling else "holding")
        return {"lateness": round(float(k.lateness(t)), 6), "base": state}
