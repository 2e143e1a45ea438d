"""``base_sim`` with ``engine:=irsim``: one process, one ir-sim world, every robot's base in it.

Robots can block each other only if they share a world, so this engine serves ``robots`` bases
(namespaces ``/robot_0`` .. ``/robot_<robots-1>``; ``robots`` 0: only the node's own robot, in
its namespace) from one process, where the kinematic engine runs one process per robot.  Each
base has the kinematic engine's interface: ``goal_pose`` and ``initialpose`` in, ``odom`` out,
``base_goal_rejected`` status events for bad goals.  The world (``persmon_robot.irsim_world``)
steps ``step_time`` sim s at a time up to the ROS clock on every wall ``tick``; odometry goes out
every tick, and at the exact step at which a base first comes within ``report_radius`` of its
goal (set it to the robot's ``arrival_radius``), so the arrival the robot records is not a tick late.
Odometry carries the base's linear and (differential drive) angular speed, both 0 at rest.

``await_goal`` (wall s, default 0 = off; the reactive demo sets it): ir-sim cannot back-date a goal as the
kinematic engine does, so a robot that decides its next vertex only on arrival (a reactive plan) would
stand still for as long as its decision takes to come back, in sim s: up to the lockstep window (half the
shortest edge) per leg at ``--speed max``.  With ``await_goal`` the world does not step past an arrival,
or past its start, until that robot has its next goal or ``await_goal`` wall s have passed (a robot
stopped for good costs that once).  The robots' progress follows this odometry, so a lockstep clock
waits with the world.  Leave it off for walk plans: their robots hold at vertices on purpose.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry

from persmon_planner.nodes.common import now_s

from .base_motion import set_stamp, stamp_s, yaw_quaternion
from .irsim_world import IrsimConfig, IrsimWorld, import_irsim
from .schedule import vertex_positions

if TYPE_CHECKING:
    from .base_sim_node import BaseSimNode


class IrsimFleet:
    """The ir-sim engine's ROS side for ``node`` (parameters in the module docstring)."""

    def __init__(self, node: BaseSimNode, robots: int) -> None:
        import_irsim()  # fail at start-up, naming the parameter, not at the first instance
        p = node.declare_parameter
        self.node = node
        self.cfg = IrsimConfig(
            kinematics=str(p("irsim_kinematics", "diff").value), behavior=str(p("irsim_behavior", "rvo").value),
            collision_mode=str(p("irsim_collision_mode", "contact").value), radius=float(p("irsim_radius", 0.3).value),
            max_turn=float(p("irsim_max_turn", 2.0).value), accel=float(p("irsim_accel", 1.0).value),
            turn_accel=float(p("irsim_turn_accel", 4.0).value), step_time=float(p("step_time", 0.1).value),
            goal_tolerance=float(p("goal_tolerance", 0.1).value), beside=float(p("irsim_beside", 0.0).value))
        self.report_radius = float(p("report_radius", 0.5).value)
        self.await_goal = float(p("await_goal", 0.0).value)
        if not (math.isfinite(self.await_goal) and self.await_goal >= 0):
            raise ValueError(f"await_goal: must be a finite number >= 0 (wall s), got {self.await_goal!r}")
        if robots > 0:
            self.ids = list(range(robots))
            self.ns = [f"/robot_{k}" for k in self.ids]
        else:
            self.ids, self.ns = [node.robot_id], [node.ns]
        self.world: IrsimWorld | None = None
        self.pending: dict[int, tuple[str, object]] = {}  # messages that came before the instance
        self.reported = [False] * len(self.ids)  # odometry sent at the report radius for the current goal
        self.goals = [0] * len(self.ids)
        self.goal_stamps: dict[int, float] = {}  # robot index -> stamp of its latest accepted goal
        self.awaiting: dict[int, float] = {}  # robot index -> wall time since which the world waits for its goal
        self.odom_pubs = [node.create_publisher(Odometry, f"{ns}/odom", 50) for ns in self.ns]
        for i, ns in enumerate(self.ns):
            node.create_subscription(PoseStamped, f"{ns}/goal_pose", lambda m, i=i: self.on_goal(i, m), 10)
            node.create_subscription(PoseWithCovarianceStamped, f"{ns}/initialpose",
                                     lambda m, i=i: self.on_initial_pose(i, m), 10)

    def on_instance(self, inst) -> None:
        """Build the world: robot i at vertex ``start_vertex`` (robot 0) or i mod n until placed."""
        if self.world is not None:
            return
        xy, _ = vertex_positions(inst)
        k0 = inst.idx(self.node.start_vertex) if self.node.start_vertex else 0
        starts = np.array([[*xy[(k0 + i) % inst.n], 0.0] for i in range(len(self.ids))])
        self.world = IrsimWorld(starts, self.node.max_speed, self.cfg, noise=self.node.noise,
                                seed=int(self.node.rng.integers(2 ** 31)), bounds=(xy.min(0), xy.max(0)))
        self.world.t = max(now_s(self.node), 0.0)
        for i, (kind, msg) in sorted(self.pending.items()):
            (self.on_initial_pose if kind == "pose" else self.on_goal)(i, msg)
        self.pending.clear()
        if self.await_goal > 0:
            wall = time.monotonic()
            self.awaiting = {i: wall for i in range(len(self.ids)) if self.world.goal[i] is None}
        for i in range(len(self.ids)):
            self.publish_odom(i, self.world.t)

    def on_initial_pose(self, i: int, msg: PoseWithCovarianceStamped) -> None:
        if self.world is None:
            self.pending[i] = ("pose", msg)
            return
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        if not (math.isfinite(p.x) and math.isfinite(p.y)):
            self.node.get_logger().warning(f"base {self.ns[i]}: initial pose with non-finite values dropped")
            return
        st = stamp_s(msg.header.stamp)
        if st <= self.goal_stamps.get(i, -math.inf):  # stale: sent before the goal being followed (base_sim)
            self.node.get_logger().warning(f"base {self.ns[i]}: initial pose stamped {st:g}, before the goal "
                                           "being followed, ignored", throttle_duration_sec=5.0)
            return
        yaw = 2 * math.atan2(q.z, q.w) if math.isfinite(q.z) and math.isfinite(q.w) else 0.0
        self.world.place(i, p.x, p.y, yaw)
        self.publish_odom(i, self.world.t)

    def on_goal(self, i: int, msg: PoseStamped) -> None:
        node = self.node
        if self.world is None:
            self.pending[i] = ("goal", msg)
            return
        t = now_s(node)
        p = msg.pose.position
        why = node.goal_problem(msg)
        if why:
            node.reject(why, t, robot=self.ids[i], ns=self.ns[i])
            return
        q = msg.pose.orientation
        yaw = 2 * math.atan2(q.z, q.w) if math.isfinite(q.z) and math.isfinite(q.w) else 0.0
        self.world.set_goal(i, p.x, p.y, yaw)
        st = stamp_s(msg.header.stamp)
        self.goal_stamps[i] = max(self.goal_stamps.get(i, -math.inf), st if st > 0 else t)
        self.reported[i] = False
        self.awaiting.pop(i, None)
        self.goals[i] += 1
        node.goals += 1

    def publish_odom(self, i: int, t: float) -> None:
        x, y, yaw = self.world.pose(i)
        msg = Odometry()
        msg.header.frame_id = "odom"
        msg.child_frame_id = "base_link"
        set_stamp(msg.header, t)
        msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = yaw_quaternion(yaw)
        msg.twist.twist.linear.x = self.world.linear_speed(i)
        msg.twist.twist.angular.z = self.world.angular_speed(i)
        self.odom_pubs[i].publish(msg)

    def on_tick(self) -> None:
        w = self.world
        if w is None:
            return
        now = now_s(self.node)
        dt = self.cfg.step_time
        if now < w.t - 1.0:  # the clock went back (a restarted simulation): follow it
            w.t = now
        while w.t + dt <= now + 1e-9 and not self.held():
            arrived = set(w.step())
            for i in range(len(self.ids)):
                if i in arrived or (not self.reported[i] and w.goal[i] is not None
                                    and w.distance_to_goal(i) <= self.report_radius):
                    self.reported[i] = True
                    self.publish_odom(i, w.t)
            if self.await_goal > 0 and arrived:
                wall = time.monotonic()
                self.awaiting.update((i, wall) for i in arrived)
        for i in range(len(self.ids)):
            self.publish_odom(i, w.t)

    def held(self) -> bool:
        """The world waits for a robot's next goal (``await_goal``); waits that ran out are dropped."""
        if not self.awaiting:
            return False
        wall = time.monotonic()
        for i, since in list(self.awaiting.items()):
            if wall - since >= self.await_goal:
                del self.awaiting[i]
                self.node.get_logger().info(f"base {self.ns[i]}: no goal {self.await_goal:g} wall s after its "
                                            f"arrival at t={self.world.t:g}; the world goes on without it")
        return bool(self.awaiting)

    def close(self) -> None:
        if self.world is not None:
            self.world.close()
