"""base_sim: a stand-in for Nav2 + a simulator, one process per robot, in the robot's namespace.

It takes ``geometry_msgs/PoseStamped`` goals on ``goal_pose`` (and ``initialpose`` to place the
robot), drives a point robot along the straight line to the goal and publishes
``nav_msgs/Odometry`` on ``odom`` (frame ``odom``, identical to ``map`` here; stamped in simulated
time).  ``engine:=kinematic`` is the noise model of ``persmon_planner.latency.robustness`` exactly:

* a goal at a vertex ``q`` reached from a vertex ``p`` takes ``l X / max_speed`` of moving, ``l`` the
  instance's (folded) length from ``p`` to ``q`` (a base part-way along the edge ``p -> q``, as
  placed by ``initialpose``, travels that fraction of it), X log-normal with mean 1 and CV
  ``speed_cv``, drawn afresh for every goal; a goal not at a vertex takes its straight-line
  distance ``x X / max_speed``.  The point moves at the constant speed that covers the line in that
  time, so the timing is the instance's whatever the geometry;
* while moving it halts at the events of a Poisson process of ``stop_rate`` per sim s, for
  Exp(mean ``stop_mean``) sim s each.

Vertex positions: ``persmon_robot.schedule.vertex_positions`` (the robot node uses the same).  A
base at rest since before a goal's stamp starts at the stamp (the robot node stamps a goal with
the departure it decided, which at high simulation speed can be a tick in the past); otherwise at
once.  Odometry goes out every ``tick`` wall s and at the exact moment of each arrival; with
``step_on_clock`` (kinematic engine, for a lockstep clock) also at every /clock message that moves time, so
the robot's progress, which waits for the odometry, does not wait for this node's next tick.

A goal or an initial pose that comes before the instance (the latched topics are not ordered with each
other, nor with the robot's topics) waits for it: on a Euclidean length instead of the graph's, or
placed with no vertex or edge under it, the first move took the wrong time.

An initial pose stamped at or before the latest goal's stamp is stale (sent before that goal,
delivered after it: the two topics are not ordered with each other) and ignored with a warning.

Bad input is logged and dropped, with a ``base_goal_rejected`` status event: a goal with
non-finite values, in a frame other than ``map``, or farther than ``goal_margin`` (default: half
the diagonal of the vertices' bounding box, at least 10) outside that box.

One process per robot, because that is how ROS 2 runs a fleet (each robot's stack in its own
namespace, as Nav2's multi-robot bring-up does): a simulated base replaced by a real one changes
nothing else, a robot killed in a failure test takes only its own base with it, and each base has
its own random stream (``seed``).  The cost is one more small process per robot.

``engine:=irsim`` drives the bases in ir-sim instead (``persmon_robot.irsim_world``: turning,
acceleration, robots steering around and blocking each other), all robots in one world and so in
one process (parameter ``robots``; see ``persmon_robot.irsim_fleet``).  ir-sim is an optional
dependency, imported only for this engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json import Status, topics
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.instance import instance_from_dict
from persmon_planner.latency.robustness import NoiseModel, base_traversal
from persmon_planner.nodes.common import now_s, publish_json, spin_node, subscribe_json, use_sim_time
from persmon_planner.nodes.params import DescribedNode

from .base_motion import set_stamp, stamp_s, yaw_quaternion
from .schedule import vertex_positions


@dataclass
class Traversal:
    """A straight move from ``p0`` to ``p1`` starting at ``t0``: ``moving`` sim s of motion with halts
    ``stops`` = [(moving time at which it halts, duration)]."""

    t0: float
    p0: np.ndarray
    p1: np.ndarray
    moving: float
    stops: list[tuple[float, float]] = field(default_factory=list)

    @property
    def t_end(self) -> float:
        return self.t0 + self.moving + sum(d for _, d in self.stops)

    def moved(self, t: float) -> float:
        """Moving time done by ``t``."""
        el, m = t - self.t0, 0.0
        if el <= 0:
            return 0.0
        for at, d in self.stops:
            if el <= at - m:
                return min(m + el, self.moving)
            el -= at - m
            m = at
            if el <= d:
                return m
            el -= d
        return min(m + el, self.moving)

    def position(self, t: float) -> np.ndarray:
        if self.moving <= 0 or t >= self.t_end:
            return self.p1.copy()
        f = self.moved(t) / self.moving
        return self.p0 + f * (self.p1 - self.p0)

    def speed(self, t: float) -> float:
        if self.moving <= 0 or t >= self.t_end or t < self.t0:
            return 0.0
        m = self.moved(t)
        if any(abs(m - at) < 1e-12 for at, _ in self.stops):
            return 0.0
        return float(np.hypot(*(self.p1 - self.p0)) / self.moving)


class BaseSimNode(DescribedNode):
    """Parameters: ``robot_id`` and ``namespace`` (default: own namespace, else ``/robot_<k>``),
    ``engine`` (kinematic), ``max_speed`` (length units per sim s; the plan's timeline is at 1),
    ``speed_cv``, ``stop_rate``, ``stop_mean``, ``seed``, ``tick`` (wall s), ``goal_margin``,
    ``start_vertex`` (id where the base starts before any ``initialpose``; default the first), ``step_on_clock``;
    with ``engine:=irsim`` also ``robots`` and the ``irsim_*`` parameters of ``irsim_fleet``."""

    PARAM_DOCS = "base_sim"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "persmon_base_sim"), **kwargs)
        use_sim_time(self)
        self.robot_id = int(self.declare_parameter("robot_id", 0).value)
        ns = str(self.declare_parameter("namespace", "").value)
        if not ns:
            own = self.get_namespace()
            ns = own if own not in ("", "/") else f"/robot_{self.robot_id}"
        self.ns = ns.rstrip("/")
        self.engine = str(self.declare_parameter("engine", "kinematic").value)
        if self.engine not in ("kinematic", "irsim"):
            raise ValueError(f"engine: 'kinematic' or 'irsim', got {self.engine!r}")
        self.max_speed = float(self.declare_parameter("max_speed", 1.0).value)
        if not (self.max_speed > 0 and math.isfinite(self.max_speed)):
            raise ValueError(f"max_speed: must be a finite number > 0, got {self.max_speed}")
        self.noise = NoiseModel(float(self.declare_parameter("speed_cv", 0.0).value),
                                float(self.declare_parameter("stop_rate", 0.0).value),
                                float(self.declare_parameter("stop_mean", 0.0).value))
        self.rng = np.random.default_rng(int(self.declare_parameter("seed", self.robot_id).value))
        tick = float(self.declare_parameter("tick", 0.02).value)
        self.goal_margin = float(self.declare_parameter("goal_margin", -1.0).value)
        self.start_vertex = str(self.declare_parameter("start_vertex", "").value)
        self.inst = None
        self.xy: np.ndarray | None = None
        self.pos = np.zeros(2)
        self.heading = 0.0
        self.rest_since = 0.0
        self.placed = False
        self.trav: Traversal | None = None
        self.goal_vertex: int | None = None
        self.at_vertex: int | None = None  # the vertex the base is at (rest) or left from
        self.edge_from: int | None = None
        self.last_pub = -math.inf
        self.last_goal = -math.inf  # stamp of the latest accepted goal (an initial pose stamped before it is stale)
        self.goals = 0
        self.pending_goal: PoseStamped | None = None  # a goal that came before the instance
        self.pending_pose: PoseWithCovarianceStamped | None = None  # an initial pose that came before it
        self.rejected = 0
        self.box: tuple[np.ndarray, np.ndarray] | None = None
        self.status_pub = self.create_publisher(String, topics.STATUS, stream_qos())
        self.fleet = None
        if self.engine == "irsim":
            from .irsim_fleet import IrsimFleet

            self.fleet = IrsimFleet(self, int(self.declare_parameter("robots", 0).value))
        else:
            self.odom_pub = self.create_publisher(Odometry, f"{self.ns}/odom", 50)
            self.create_subscription(PoseStamped, f"{self.ns}/goal_pose", self.on_goal, 10)
            self.create_subscription(PoseWithCovarianceStamped, f"{self.ns}/initialpose", self.on_initial_pose, 10)
        subscribe_json(self, InstanceMsg, topics.INSTANCE, self.on_instance, latched_qos())
        self.timer = self.create_timer(tick, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.clock_step_sub = None
        if bool(self.declare_parameter("step_on_clock", False).value) and self.fleet is None:
            self.clock_step_sub = self.create_subscription(ClockMsg, topics.CLOCK, self.on_clock, 10)

    def on_clock(self, msg: ClockMsg) -> None:
        """``step_on_clock``: odometry at the time the message carries (the node's own clock, set by rclpy's
        time source from the same message, may not have seen it yet)."""
        self.advance(stamp_s(msg.clock))

    # ------------------------------------------------------------------ world
    def on_instance(self, msg: InstanceMsg) -> None:
        self.inst = instance_from_dict(msg.document)
        self.xy, _ = vertex_positions(self.inst)
        if not self.placed:
            k = self.inst.idx(self.start_vertex) if self.start_vertex else 0
            self.pos, self.at_vertex = self.xy[k].copy(), k
        lo, hi = self.xy.min(0), self.xy.max(0)
        diag = float(np.hypot(*(hi - lo)))
        margin = self.goal_margin if self.goal_margin >= 0 else max(10.0, diag / 2)
        self.box = (lo - margin, hi + margin)
        if self.fleet is not None:
            self.fleet.on_instance(self.inst)
            return
        if self.pending_pose is not None:
            pose, self.pending_pose = self.pending_pose, None
            self.on_initial_pose(pose)
        if self.pending_goal is not None:
            goal, self.pending_goal = self.pending_goal, None
            self.on_goal(goal)

    def vertex_at(self, p: np.ndarray) -> int | None:
        if self.xy is None:
            return None
        d = np.hypot(*(self.xy - p).T)
        k = int(np.argmin(d))
        return k if d[k] <= 1e-6 * max(1.0, float(np.abs(self.xy).max())) else None

    def nominal(self, p: np.ndarray, q: int | None, goal: np.ndarray) -> float:
        """Nominal length of the move from ``p`` to ``goal`` (vertex ``q`` or None), see the module docstring."""
        dist = float(np.hypot(*(goal - p)))
        if q is None or self.inst is None:
            return dist
        here = self.vertex_at(p)
        if here is not None:
            return float(self.inst.distance[here, q])
        src = self.edge_from
        if src is not None and src != q:  # part-way along the segment src -> q: that fraction of its length
            a, b = self.xy[src], self.xy[q]
            full = float(np.hypot(*(b - a)))
            rel = p - a
            perp = abs(rel[0] * (b - a)[1] - rel[1] * (b - a)[0]) / full if full > 0 else math.inf
            if perp <= 1e-6 * max(1.0, float(np.abs(self.xy).max())) and dist <= full * (1 + 1e-9):
                return float(self.inst.distance[src, q]) * dist / full
        return dist

    # ------------------------------------------------------------------ messages
    def reject(self, why: str, t: float, robot: int | None = None, ns: str | None = None) -> None:
        self.rejected += 1
        self.get_logger().warning(f"base {ns or self.ns}: goal rejected: {why}")
        publish_json(self, self.status_pub, Status(event="base_goal_rejected", time=max(t, 0.0),
                                                   data={"robot": self.robot_id if robot is None else robot,
                                                         "reason": why}))

    def goal_problem(self, msg: PoseStamped) -> str:
        """Why a goal is refused ('' if it is not): non-finite, another frame, far outside the graph."""
        p = msg.pose.position
        if not (math.isfinite(p.x) and math.isfinite(p.y)):
            return f"non-finite position ({p.x}, {p.y})"
        if msg.header.frame_id not in ("map", ""):
            return f"frame {msg.header.frame_id!r}: only 'map' is known"
        goal = np.array([p.x, p.y], dtype=float)
        if self.box is not None and (np.any(goal < self.box[0]) or np.any(goal > self.box[1])):
            return f"({p.x:g}, {p.y:g}) is far outside the graph"
        return ""

    def on_initial_pose(self, msg: PoseWithCovarianceStamped) -> None:
        p = msg.pose.pose.position
        if not (math.isfinite(p.x) and math.isfinite(p.y)):
            self.get_logger().warning(f"base {self.ns}: initial pose with non-finite values dropped")
            return
        if self.xy is None:  # which vertex or edge it stands on needs the graph: placed when the instance comes
            self.pending_pose = msg  # (seen under load: placed before it, a mid-edge start took the wrong time)
            return
        t = now_s(self)
        st = stamp_s(msg.header.stamp)
        if st <= self.last_goal:  # sent before a goal we already follow, delivered after it (another topic)
            self.get_logger().warning(f"base {self.ns}: initial pose stamped {st:g}, before the goal being "
                                      f"followed ({self.last_goal:g}), ignored", throttle_duration_sec=5.0)
            return
        self.pos = np.array([p.x, p.y], dtype=float)
        self.trav, self.placed, self.rest_since = None, True, st if 0 < st <= t else t
        here = self.vertex_at(self.pos)
        q = msg.pose.pose.orientation
        self.heading = 2 * math.atan2(q.z, q.w) if math.isfinite(q.z) and math.isfinite(q.w) else 0.0
        self.at_vertex = here
        # between vertices: remember which vertex it came from (the one behind it on its heading)
        self.edge_from = None
        if here is None and self.xy is not None:
            # the vertex behind: on the line through pos opposite to the heading, the nearest such
            h = np.array([math.cos(self.heading), math.sin(self.heading)])
            rel = self.xy - self.pos
            along = rel @ h
            perp = np.abs(rel[:, 0] * h[1] - rel[:, 1] * h[0])
            cand = np.nonzero((along < 0) & (perp <= 1e-6 * max(1.0, float(np.abs(self.xy).max()))))[0]
            if cand.size:
                self.edge_from = int(cand[np.argmax(along[cand])])
        self.publish_odom(t)

    def on_goal(self, msg: PoseStamped) -> None:
        if self.inst is None:  # its nominal length needs the graph: start it when the instance comes
            self.pending_goal = msg  # (its stamp back-dates the start, so nothing is lost)
            return
        t = max(now_s(self), self.last_pub)  # stepping on /clock, the odometry sent may be ahead of the node's clock
        p = msg.pose.position
        why = self.goal_problem(msg)
        if why:
            self.reject(why, t)
            return
        goal = np.array([p.x, p.y], dtype=float)
        stamp = stamp_s(msg.header.stamp)
        self.last_goal = max(self.last_goal, stamp if stamp > 0 else t)
        if self.trav is not None and t < self.trav.t_end:  # pre-empt: start from where it is now
            start = t
            self.pos = self.trav.position(t)  # still on the segment from edge_from
        else:
            if self.trav is not None:
                self.pos = self.trav.p1.copy()
            start = min(max(stamp, self.rest_since), t) if stamp > 0 else t
        q = self.vertex_at(goal)
        length = self.nominal(self.pos, q, goal)
        moving = self._moving(length)
        self.trav = Traversal(start, self.pos.copy(), goal, moving[0], moving[1])
        if self.vertex_at(self.pos) is not None:
            self.edge_from = self.vertex_at(self.pos)
        self.goal_vertex = q
        if np.hypot(*(goal - self.pos)) > 0:
            self.heading = math.atan2(goal[1] - self.pos[1], goal[0] - self.pos[0])
        self.goals += 1
        # a back-dated move may be over already: report the arrival without waiting a tick; one begun before
        # the latest odometry sent has moved the base since: its pose at that stamp again (at a stopped clock,
        # t = stop_at, nothing else would show the robot its base underway, and its visits known to t)
        self.advance(t, moved=start < t)

    def _moving(self, length: float) -> tuple[float, list[tuple[float, float]]]:
        """Moving time of a nominal ``length`` (X log-normal) and its halts (the robustness noise model,
        drawn by ``latency.robustness.base_traversal``, which the experiment's sim engine shares)."""
        return base_traversal(self.noise, self.rng, length, self.max_speed)

    # ------------------------------------------------------------------ odometry
    def publish_odom(self, t: float, pos: np.ndarray | None = None, speed: float = 0.0) -> None:
        p = self.pos if pos is None else pos
        msg = Odometry()
        msg.header.frame_id = "odom"
        msg.child_frame_id = "base_link"
        set_stamp(msg.header, t)
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(p[0]), float(p[1])
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = yaw_quaternion(self.heading)
        msg.twist.twist.linear.x = float(speed)
        self.odom_pub.publish(msg)
        self.last_pub = t

    def on_tick(self) -> None:
        if self.fleet is not None:
            self.fleet.on_tick()
            return
        self.advance(now_s(self))

    def advance(self, t: float, moved: bool = False) -> None:
        """Publish odometry at ``t`` (and at the exact arrival, if the move ended since the last report), only
        when ``t`` is past the last one sent (or ``moved``: a back-dated goal changed the pose at ``t``): the
        timer runs at 50 Hz and a lockstep clock at 49x moved about 10 times a wall s, so a moving base sent
        each pose about 5 times (its robot, the clock and the monitor woke for each; a lockstep 1200 sim s run
        with 2 bases: 30.2 CPU s before)."""
        tr = self.trav
        if tr is not None:
            if t >= tr.t_end:  # arrived since the last tick: odometry at the exact moment, then rest
                self.pos = tr.p1.copy()
                self.publish_odom(tr.t_end)
                self.pos, self.rest_since, self.trav = tr.p1.copy(), tr.t_end, None
                self.at_vertex = self.goal_vertex
            else:
                if t > self.last_pub or moved:  # a stamp sent says nothing new (the pose is a function of t)
                    self.publish_odom(t, tr.position(t), tr.speed(t))
                return
        if t > self.last_pub:
            self.publish_odom(t)


def main(args: list[str] | None = None) -> int:
    return spin_node(BaseSimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
