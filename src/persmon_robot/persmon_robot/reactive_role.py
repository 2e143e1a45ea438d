"""The robot node's part in a ``reactive`` plan (the field's strategies) and its comm model.

The decisions are the library's (``persmon_planner.reactive.ReactiveAgent`` around a
``persmon_planner.strategies`` strategy, the same object the sim engine drives); this module wires
them to ROS:

* ideal motion: at every step the robot makes its arrivals up to now (``IdealReactive.advance``:
  arrival, the strategy's decision, the edge's length), publishes each as an exact visit
  (arrive = depart) on ``/persmon/visits`` and its strategy's messages on ``/persmon/team``;
* ``motion:=base``: :class:`ReactiveBase` sends the chosen vertex as the next ``goal_pose`` and
  decides again when odometry shows the base within ``arrival_radius`` (no hold: it leaves at once);
* messages on ``/persmon/team`` (``team`` JSON, signed with the team key like every message) go
  through the robot's CommModel when received: ``comm_loss``, ``comm_delay``, ``comm_range``
  (parameters, default 0; range between the sender's position in the message and this robot's
  position at receipt).  Visits reaching the monitor are measurement and not filtered;
* the same CommModel (its own stream) filters the heartbeats (``alive`` status) and tokens of the
  distributed chapter-4 algorithm on receipt (see :meth:`ReactiveRole.admit`); their senders'
  positions are the last ones their heartbeats carried (``xy``, sent when ``comm_range`` > 0);
* the team: the monitor's ``replan`` (``robots``: the live ones) and ``robot_lost`` status events
  tell the strategy who is left (``on_team_change``; ``ahpa`` recomputes its cells);
* a ``global_knowledge`` strategy (``hpcc``) also reads every robot's visits on ``/persmon/visits``
  (the assumption it makes; the others never see them).

Seeds: the strategy's tie-breaks and the comm model come from ``seed`` (the robot parameter),
the robot id and the plan id (``persmon_planner.reactive.agent_rngs``).
"""

from __future__ import annotations

import heapq
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from persmon_msgs_json import MessageError, Plan, Status, TeamMsg, Visit, topics
from persmon_msgs_json.ros import stream_qos
from persmon_planner.nodes.common import now_s, publish_json, subscribe_json

from .base_motion import BaseMotion
from .schedule import ScheduleKeeper, Target, vertex_positions

if TYPE_CHECKING:
    from .robot_node import RobotNode


class ReactiveRole:
    """Declares ``comm_loss``, ``comm_delay``, ``comm_range`` on the node; follows reactive plans."""

    def __init__(self, node: RobotNode) -> None:
        from persmon_planner.strategies import CommModel

        self.node = node
        p = {k: float(node.declare_parameter(k, 0.0).value) for k in ("comm_loss", "comm_delay", "comm_range")}
        self.comm_params = p
        # heartbeats and tokens of the distributed algorithm: the same model, a stream of its own
        self.link = CommModel.from_params(p, np.random.default_rng([node.seed, node.robot_id, 7]))
        self.link_queue: list[tuple[float, int, Any]] = []  # (delivery time, seq, thunk)
        self.link_seq = 0
        self.link_dropped = 0
        self.peer_xy: dict[int, tuple[float, float]] = {}
        self.agent = None
        self.ideal = None
        self.plan: Plan | None = None
        self.xy: np.ndarray | None = None
        self.team_pub = None
        self.subscribed = False
        self.sent = 0

    @property
    def active(self) -> bool:
        return self.agent is not None

    # ------------------------------------------------------------------ plans
    def on_plan(self, plan: Plan) -> None:
        """Take this robot's part of a reactive plan (a later one restarts the strategy where the robot is)."""
        from persmon_planner.plans import plan_to_reactive
        from persmon_planner.reactive import IdealReactive, ReactiveAgent

        node = self.node
        starts = plan_to_reactive(node.inst, plan)  # MessageError naming the field, before any change
        if node.robot_id not in starts:
            node.get_logger().warning(f"robot {node.robot_id}: plan {plan.plan_id} has no part for me; idle")
            return
        if self.xy is None:
            self.xy = vertex_positions(node.inst)[0]
        params = dict(plan.params)
        params.setdefault("start", [starts[r] for r in sorted(starts)])
        agent = ReactiveAgent(node.inst, node.robot_id, sorted(starts), plan.algorithm, params, seed=node.seed,
                              plan_id=plan.plan_id, comm=self.comm_params)
        start_v, start_t = starts[node.robot_id], float(plan.start_time)
        if self.ideal is not None and self.ideal.prev is not None:  # a later plan: from the next arrival on
            start_v, start_t = self.ideal.next_vertex, max(self.ideal.next_time, start_t)
        self.agent, self.plan = agent, plan
        self.subscribe()
        if node.base is None:
            self.ideal = IdealReactive(agent, start_v, start_t)
        else:
            if not isinstance(node.base, ReactiveBase):
                raise MessageError("kind: a reactive plan on a robot whose base driver is not ReactiveBase")
            node.base.start_reactive(agent, start_v, start_t, plan.plan_id)
        node.segments = [(start_t, None, plan.plan_id)]
        node.get_logger().info(f"robot {node.robot_id}: plan {plan.plan_id} from t={start_t:g} (reactive "
                               f"{plan.algorithm}, start {node.inst.ids[start_v]}, comm loss {self.link.loss:g} "
                               f"delay {self.link.delay:g} range {self.link.range:g})")

    def subscribe(self) -> None:
        if self.subscribed:
            return
        node = self.node
        self.subscribed = True
        self.team_pub = node.create_publisher(_string(), topics.TEAM, stream_qos())
        subscribe_json(node, TeamMsg, topics.TEAM, self.on_team, stream_qos(), drain=100)
        if not node.distributed:  # (a distributed robot's own status subscription calls on_status)
            subscribe_json(node, Status, topics.STATUS, self.on_status, stream_qos())
        if self.agent is not None and self.agent.global_knowledge:
            from persmon_msgs_json import Visits
            from persmon_planner.nodes.common import each_visit

            subscribe_json(node, (Visit, Visits), topics.VISITS, each_visit(node, self.on_global_visit), stream_qos())

    # ------------------------------------------------------------------ messages
    def position(self, t: float) -> tuple[float, float] | None:
        node = self.node
        if node.base is not None:
            return None if node.base.pose is None else (node.base.pose[1], node.base.pose[2])
        if self.ideal is not None and self.xy is not None:
            return self.ideal.position(t, self.xy)
        if node.last_vertex is not None and self.xy is not None:
            return float(self.xy[node.last_vertex][0]), float(self.xy[node.last_vertex][1])
        return None

    def on_team(self, m: TeamMsg) -> None:
        from persmon_planner.strategies import TeamMessage

        if self.agent is None or m.sender == self.node.robot_id or self.node.silent():
            return
        if self.plan is not None and m.plan_id != self.plan.plan_id:
            return  # of another plan
        now = now_s(self.node)
        self.agent.receive(TeamMessage(sender=m.sender, time=m.time, kind=m.kind, data=m.data), now,
                           m.xy or None, self.position(now))

    def send(self, msgs: list[Any], t: float) -> None:
        if not msgs or self.team_pub is None:
            return
        xy = self.position(t)
        pid = self.plan.plan_id if self.plan is not None else 0
        for m in msgs:
            publish_json(self.node, self.team_pub, TeamMsg(sender=m.sender, time=float(m.time), kind=m.kind,
                                                           data=dict(m.data), xy=list(xy) if xy else [], plan_id=pid))
            self.sent += 1

    def on_global_visit(self, v: Visit) -> None:
        if self.agent is not None and v.robot != self.node.robot_id:
            self.agent.visit_global(v.robot, self.node.inst.idx(v.vertex), v.arrive)

    def on_status(self, st: Status) -> None:
        """The team as the monitor sees it: ``replan`` (data.robots: the live robots), ``robot_lost``."""
        if self.agent is None:
            return
        team = None
        if st.event == "replan" and isinstance(st.data.get("robots"), list):
            ids = st.data["robots"]
            if not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in ids):
                raise MessageError("data.robots: expected a list of robot ids")
            team = set(ids)
        elif st.event == "robot_lost" and isinstance(st.data.get("robot"), int):
            team = set(self.agent.team) - {st.data["robot"]}
        elif st.event == "alive" and isinstance(st.data.get("robot"), int) and isinstance(st.data.get("xy"), list):
            self.note_xy(st.data["robot"], st.data["xy"])
            return
        if team is not None and self.node.robot_id in team | {self.node.robot_id}:
            now = now_s(self.node)
            if self.agent.team_change(sorted(team | {self.node.robot_id}), now):
                self.node.get_logger().info(f"robot {self.node.robot_id}: team now {sorted(self.agent.team)} "
                                            f"({st.event} at t={st.time:g})")

    def note_xy(self, robot: int, xy: Any) -> None:
        if len(xy) == 2 and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                                for c in xy):
            self.peer_xy[robot] = (float(xy[0]), float(xy[1]))

    # ------------------------------------------------------------------ the distributed algorithm's link
    def admit(self, sender: int, now: float, deliver) -> None:
        """A heartbeat or token from ``sender`` heard at ``now``: dropped by the comm model, or ``deliver()``
        now or, with ``comm_delay``, at the first step at or after ``now + comm_delay``."""
        from persmon_planner.strategies import TeamMessage

        if self.link.ideal:
            deliver()
            return
        when = self.link.deliver(TeamMessage(sender=sender, time=now, kind="link"), self.peer_xy.get(sender),
                                 self.position(now))
        if when is None:
            self.link_dropped += 1
            return
        if when <= now:
            deliver()
            return
        heapq.heappush(self.link_queue, (when, self.link_seq, deliver))
        self.link_seq += 1

    def step_link(self, t: float) -> None:
        while self.link_queue and self.link_queue[0][0] <= t:
            heapq.heappop(self.link_queue)[2]()

    # ------------------------------------------------------------------ ideal motion
    def step(self, t: float) -> None:
        """Ideal motion: every arrival up to ``t`` (visits queued, team messages sent)."""
        node = self.node
        if self.ideal is None or self.plan is None:
            return
        pid = self.plan.plan_id
        new = []
        for v, ta in self.ideal.advance(t):
            new.append(Visit(robot=node.robot_id, vertex=node.inst.ids[v], arrive=ta, depart=ta, plan_id=pid))
            self.send(self.agent.outbox(), ta)
            node.last_vertex, node.last_depart = v, ta
        if new:
            node.queue_visits(new)
        self.send(self.agent.outbox(), t)

    def heartbeat_data(self, t: float) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.link.range > 0:
            xy = self.position(t)
            if xy is not None:
                out["xy"] = [round(xy[0], 6), round(xy[1], 6)]
        if self.agent is not None:
            out["team"] = self.agent.stats()
        return out


def _string():
    from std_msgs.msg import String

    return String


class ReactiveBase(BaseMotion):
    """``motion:=base`` for reactive plans as well as walks: the base is driven to one decided vertex at a
    time.  The keeper (ScheduleKeeper) gets each next target as it is decided, planned for arrival after
    the edge's nominal length; an arrival is a visit with arrive = depart (no hold), then the strategy
    decides the next goal.  Walk plans go through BaseMotion unchanged."""

    def __init__(self, node: RobotNode) -> None:
        super().__init__(node)
        self.agent = None
        self.plan_id = 0
        # a reactive robot leaves at once: with ``arrive_at_rest`` it counts an arrival only from odometry of a
        # base at rest (twist 0; base_sim reports the exact moment it reaches a goal so), not while passing
        # within ``arrival_radius``: a goal sent while the base is still moving starts off the vertex
        self.at_rest_only = bool(node.declare_parameter("arrive_at_rest", False).value)
        self.moving = False

    def on_odom(self, msg) -> None:
        tw = msg.twist.twist  # turning on the spot is not at rest either
        self.moving = abs(float(tw.linear.x)) > 0.0 or abs(float(tw.angular.z)) > 0.0
        super().on_odom(msg)

    def start_reactive(self, agent: Any, vertex: int, t: float, plan_id: int) -> None:
        inst = self.node.inst
        if self.xy is None:
            self.xy, _own = vertex_positions(inst)
        self.agent, self.plan_id = agent, plan_id
        agent.start(vertex, t)
        first = Target(int(vertex), t, t, plan_id)
        if self.keeper is None:
            if self.initial_pose:
                self.init_p = self.xy[vertex].copy()
                self.publish_initial_pose(t, self.init_p, np.zeros(2))
            self.waiting_since = t
            self.keeper = ScheduleKeeper(lambda t0, t1: [], t, arrival_radius=self.radius,
                                         stall_timeout=self.stall_timeout, chunk=1e6, report_slack=self.odom_slack)
            if self.pose is not None:
                self.keeper.hear(self.pose[0])
        else:  # a later plan: the current goal stands; from its arrival on the new strategy decides
            self.keeper.queue.clear()
            if not self.keeper.travelling:
                self.keeper.leave_at = t
            else:
                return
        self.keeper.queue.append(first)

    def process(self, t: float) -> None:
        if self.agent is None:
            super().process(t)
            return
        k = self.keeper
        if k is None or self.pose is None or self.xy is None:
            return
        if k.travelling and k.current is not None:
            gx, gy = self.xy[k.current.vertex]
            d = math.hypot(self.pose[1] - gx, self.pose[2] - gy)
            if self.at_rest_only and self.moving:
                d = max(d, self.radius * (1 + 1e-9))  # progress, not yet an arrival
            v = k.observe(self.pose[0], d)
            if v is not None:
                v.depart = v.arrive  # a reactive robot does not hold
                k.leave_at = v.arrive
                self.publish_visit(v)
                role = self.node.reactive
                nxt = self.agent.arrive(v.vertex, v.arrive)
                role.send(self.agent.outbox(), v.arrive)
                p = v.arrive + float(self.node.inst.length_matrix[v.vertex, nxt])
                k.queue.append(Target(nxt, p, p, self.plan_id))
        self.send_due(t)
