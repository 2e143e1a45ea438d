"""viz: the patrol as ``visualization_msgs/MarkerArray`` on ``/persmon/markers`` (frame ``map``).

One sphere per vertex coloured by its current latency / r(v) (green to red, grey when
unconstrained), the edges as a line list, each robot's walk or chain support, and the vertex
labels (``persmon_planner.markers`` builds them, without ROS).  Every ``1/rate`` wall seconds it
sends the spheres whose colour changed; the static markers go out once, again when the
instance, the plan or an agreed chain changes, when a new subscriber appears, and every
``static_period`` wall seconds (for recordings and viewers that join late).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from visualization_msgs.msg import Marker, MarkerArray

from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json import Plan, Status, Visit, Visits, topics
from persmon_msgs_json.ros import latched_qos, stream_qos

from .. import markers as mk
from ..instance import instance_from_dict
from .common import each_visit, now_s, spin_node, subscribe_json, use_sim_time

MARKERS = "/persmon/markers"
_KIND = {"sphere": Marker.SPHERE, "text": Marker.TEXT_VIEW_FACING, "line_list": Marker.LINE_LIST}


class VizNode(Node):
    """Parameters: ``rate`` (wall Hz of colour updates), ``static_period`` (wall s between
    repeats of the static markers; 0 = only on change), ``frame`` (default ``map``)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "persmon_viz"), **kwargs)
        use_sim_time(self)
        rate = float(self.declare_parameter("rate", 5.0).value)
        self.static_period = float(self.declare_parameter("static_period", 5.0).value)
        self.frame = str(self.declare_parameter("frame", "map").value)
        if not rate > 0:
            self.get_logger().error(f"rate must be > 0, got {rate!r}; using 5")
            rate = 5.0
        self.pub = self.create_publisher(MarkerArray, MARKERS, 10)
        self.inst = None
        self.start = 0.0
        self.supports: dict[int, list[tuple[int, int]]] = {}
        self.agent_versions: dict[int, int] = {}
        self.vertex: list[int] = []
        self.depart: list[float] = []
        self.pending: list[Visit] = []
        self.colours: list[tuple[float, ...]] | None = None
        self.static_dirty = True
        self.last_static = -float("inf")
        self.subscribers = 0
        self.sent_arrays = 0
        subscribe_json(self, InstanceMsg, topics.INSTANCE, self.on_instance, latched_qos())
        subscribe_json(self, Plan, topics.PLAN, self.on_plan, latched_qos())
        subscribe_json(self, (Visit, Visits), topics.VISITS, each_visit(self, self.on_visit), stream_qos())
        subscribe_json(self, Status, topics.STATUS, self.on_status, stream_qos())
        self.plan: Plan | None = None
        self.timer = self.create_timer(1.0 / rate, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------------ inputs
    def on_instance(self, msg: InstanceMsg) -> None:
        self.inst = instance_from_dict(msg.document)
        self.vertex, self.depart, self.colours = [], [], None
        self.static_dirty = True
        if self.plan is not None:
            self.on_plan(self.plan)
        pending, self.pending = self.pending, []
        for v in pending:
            self.on_visit(v)

    def on_plan(self, plan: Plan) -> None:
        from ..latency.walks import expand
        from ..plans import plan_to_chains, plan_to_walks

        self.plan = plan
        if self.inst is None:
            return
        if self.start == 0.0 or plan.plan_id == 0:
            self.start = plan.start_time
        if plan.kind == "walks":
            self.supports = {rid: mk.walk_support(expand(self.inst, w).vertex.tolist())
                             for rid, w in plan_to_walks(self.inst, plan).items()}
        elif plan.kind == "markov":
            self.supports = {rid: mk.chain_support(vs, P) for rid, (vs, P) in plan_to_chains(self.inst, plan).items()}
        else:  # reactive: no fixed support, the robots choose as they go
            self.supports = {}
        self.agent_versions = {}
        self.static_dirty = True

    def on_visit(self, v: Visit) -> None:
        if self.inst is None:
            self.pending.append(v)
            return
        self.vertex.append(self.inst.idx(v.vertex))
        self.depart.append(v.depart)

    def on_status(self, st: Status) -> None:
        """A heartbeat carrying a robot's agreed chain (distributed local moves) updates its support."""
        agent = st.data.get("agent") if st.event == "alive" else None
        if self.inst is None or not isinstance(agent, dict) or not isinstance(st.data.get("robot"), int):
            return
        rid, ver = st.data["robot"], int(agent.get("v", 0))
        if self.agent_versions.get(rid, -1) >= ver:
            return
        sup = mk.chain_support([self.inst.idx(x) for x in agent["vertices"]], np.asarray(agent["matrix"]))
        self.agent_versions[rid] = ver
        if sup != self.supports.get(rid):
            self.supports[rid] = sup
            self.static_dirty = True

    # ------------------------------------------------------------------ output
    def to_msg(self, spec: mk.MarkerSpec, stamp) -> Marker:
        m = Marker()
        m.header.frame_id = self.frame
        m.header.stamp = stamp
        m.ns, m.id, m.type, m.action = spec.ns, spec.id, _KIND[spec.kind], Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = spec.position
        m.pose.orientation.w = 1.0
        if spec.kind == "line_list":
            m.scale.x = spec.scale
        elif spec.kind == "text":
            m.scale.z = spec.scale
        else:
            m.scale.x = m.scale.y = m.scale.z = spec.scale
        m.color.r, m.color.g, m.color.b, m.color.a = (float(c) for c in spec.colour)
        m.text = spec.text
        if spec.points:
            from geometry_msgs.msg import Point

            m.points = [Point(x=p[0], y=p[1], z=p[2]) for p in spec.points]
        return m

    def current(self, now: float) -> np.ndarray:
        return mk.current_latency(self.inst.n, np.asarray(self.vertex, dtype=int), np.asarray(self.depart), now,
                                  self.start)

    def on_tick(self) -> None:
        if self.inst is None:
            return
        now = now_s(self)
        wall = time.monotonic()
        subs = self.pub.get_subscription_count()
        static = (self.static_dirty or subs > self.subscribers
                  or (self.static_period > 0 and wall - self.last_static >= self.static_period))
        self.subscribers = subs
        specs = mk.vertex_markers(self.inst.xy, self.current(now), self.inst.r)
        cols = [s.colour for s in specs]
        send = list(range(len(specs))) if static else mk.changed(self.colours, cols)
        out = [specs[k] for k in send]
        if self.colours is None or static:
            self.colours = list(cols)
        for k in send:  # compared with what was last *sent*, so a slow drift is sent once it adds up
            self.colours[k] = cols[k]
        if static:
            edges = sorted({(min(i, j), max(i, j)) for e in self.inst.edges
                            for i, j in [(self.inst.idx(e.source), self.inst.idx(e.target))] if i != j})
            out += mk.static_markers(self.inst.xy, self.inst.ids, edges, self.supports)
            self.static_dirty, self.last_static = False, wall
        if not out:
            return
        stamp = self.get_clock().now().to_msg()
        arr = MarkerArray()
        if static:  # robots that left the plan: their old support must go
            clear = Marker()
            clear.header.frame_id, clear.ns, clear.action = self.frame, "robots", Marker.DELETEALL
            arr.markers.append(clear)
        arr.markers += [self.to_msg(s, stamp) for s in out]
        self.pub.publish(arr)
        self.sent_arrays += 1


def main(args: list[str] | None = None) -> int:
    return spin_node(VizNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
