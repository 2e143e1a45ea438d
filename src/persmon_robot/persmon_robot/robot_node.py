"""robot: follows its part of the plan in simulated time and publishes ``/persmon/visits``.

Its position is a pure function of simulated time (and, for Markov plans, of its seed), so each
visit carries exact arrive/depart times however coarse the clock is.  A new plan takes effect
at the plan's ``start_time``.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from persmon_msgs_json import DetectionReport, MessageError, Plan, Status, Token, Visit, Visits, number, topics
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.instance import instance_from_dict
from persmon_planner.message_checks import check_robot, check_time, horizon
from persmon_planner.nodes.common import now_s, publish_json, spin_node, subscribe_json, use_sim_time, wrap_for
from persmon_planner.nodes.liveness_ros import DEFAULT_LEASE, ProgressPublisher
from persmon_planner.nodes.params import DescribedNode
from persmon_planner.plans import plan_to_chains, plan_to_walks

from .base_motion import stamp_s
from .motion import JoinedMotion, MarkovMotion, WalkMotion
from .pose import interpolate, next_visit, yaw_quaternion
from .reactive_role import ReactiveBase, ReactiveRole
from .replay import VisitHistory, watch_first_clock
from .token_wire import check_payload


class RobotNode(DescribedNode):
    """Parameters: ``robot_id``; ``seed`` (Markov sampling; default robot_id); ``tick`` (wall s
    between publishing rounds); ``heartbeat`` (sim s between ``alive`` status messages; and, but for
    ``distributed`` robots, at least ``heartbeat_wall`` wall s);
    ``fail_at`` (sim s after which the robot falls silent, for failure tests; 0 = never);
    ``distributed`` (Markov plans: improve the team's chains by token passing, thesis 4.7) with
    ``objective`` (random|adversarial-time|adversarial-vertex), ``token_timeout``,
    ``switch_delay``, ``chain_search`` (see persmon_robot.token_ring), ``alive_timeout`` (sim s
    without a heartbeat before a robot counts as gone; 0 = max(6 heartbeat, 4 token_timeout)) and
    ``agent_log`` (a JSON-lines file: the agent's team view after every change, for checks); ``lease``
    (wall s, DDS liveliness of its progress topic ``/persmon/progress/robot_<id>``, which carries the
    simulated time up to which every visit has been published, and how many were).
    ``motion``: ``ideal`` (the position is a function of time, visits exact) or ``base`` (drive a base
    through ``goal_pose``/``odom`` with schedule keeping; see persmon_robot.base_motion).
    ``pose_period`` (ideal motion: wall s between ``/robot_<k>/pose`` messages, frame ``map``; 0 = none).
    ``outbox_limit``: messages kept while no reader of ``/persmon/visits`` is matched; ``visit_batch``: up to
    this many visits of one tick in one ``visits`` message (1: a ``visit`` message each);
    ``visit_readers``: how many readers to wait for before the first visit (monitor, recorder, viz).
    ``step_on_clock``: also step on every /clock message that moves time (for a lockstep clock, which
    publishes only when time moves: the robot answers a jump at once instead of at its next tick, so
    ``tick`` can be long and an idle team costs the machine few wake-ups).
    ``comm_loss``, ``comm_delay``, ``comm_range``: the comm model applied on receipt to what robots tell
    each other (reactive plans' team messages, the distributed algorithm's heartbeats and tokens; see
    persmon_robot.reactive_role, which also follows ``reactive`` plans).
    Restarts (docs/reliability.md): ``replay_keep`` (sim s of visits kept for a monitor's replay request,
    persmon_robot.replay; 0 = none); ``history_file`` (those visits also in this file: a robot started again
    loads it and sends them to the monitor, which drops repeats; '' = memory only); ``rejoin`` (a robot started
    while the team runs reports no visit before the first time it hears on /clock: it rejoins its schedule there
    instead of reporting its plan's visits from the plan's start, which a previous run of it already reported)."""

    PARAM_DOCS = "robot"

    def __init__(self, **kwargs: Any) -> None:
        robot_id = kwargs.pop("robot_id", None)
        super().__init__(kwargs.pop("node_name", "persmon_robot"), **kwargs)
        use_sim_time(self)
        self.robot_id = int(self.declare_parameter("robot_id", 0 if robot_id is None else robot_id).value)
        self.seed = int(self.declare_parameter("seed", -1).value)
        if self.seed < 0:
            self.seed = self.robot_id
        tick = float(self.declare_parameter("tick", 0.02).value)
        self.fail_at = float(self.declare_parameter("fail_at", 0.0).value)
        self.heartbeat = float(self.declare_parameter("heartbeat", 10.0).value)
        self.heartbeat_wall = float(self.declare_parameter("heartbeat_wall", 0.5).value)
        self.last_beat_wall = -float("inf")
        self.distributed = bool(self.declare_parameter("distributed", False).value)
        self.objective = str(self.declare_parameter("objective", "random").value)
        self.token_timeout = float(self.declare_parameter("token_timeout", 30.0).value)
        self.switch_delay = float(self.declare_parameter("switch_delay", 10.0).value)
        self.chain_search = bool(self.declare_parameter("chain_search", False).value)
        self.alive_timeout = float(self.declare_parameter("alive_timeout", 0.0).value)
        self.agent_log = str(self.declare_parameter("agent_log", "").value)
        self.agent_seen: tuple = ()
        if self.alive_timeout <= 0:
            self.alive_timeout = max(6 * self.heartbeat, 4 * self.token_timeout)
        self.motion_mode = str(self.declare_parameter("motion", "ideal").value)
        if self.motion_mode not in ("ideal", "base"):
            raise ValueError(f"motion: 'ideal' or 'base', got {self.motion_mode!r}")
        self.last_step = -float("inf")
        self.awake_since = 0.0
        self.agent = None
        self.beats: dict[int, float] = {}
        self.token_pub = self.create_publisher(String, topics.TOKEN, stream_qos())
        self.visit_pub = self.create_publisher(String, topics.VISITS, stream_qos())
        self.status_pub = self.create_publisher(String, topics.STATUS, stream_qos())
        self.last_beat = -float("inf")
        self.inst = None
        self.base_inst = None
        self.duration_scale: np.ndarray | None = None
        self.pending_plan: Plan | None = None
        self.segments: list[tuple[float, Any, int]] = []  # (start, motion or None, plan_id)
        self.run_robots: set[int] = set()  # the robots of every plan taken (heartbeats of others are refused)
        self.t_done = 0.0
        self.sent = 0
        self.outbox: deque[tuple[String, float, int]] = deque()  # (message, its first arrival, visits in it)
        self.visit_batch = max(1, int(self.declare_parameter("visit_batch", 1).value))
        self.outbox_limit = int(self.declare_parameter("outbox_limit", 100_000).value)
        self.had_reader = False
        self.step_on_clock = bool(self.declare_parameter("step_on_clock", False).value)
        # stepping on the clock, a robot reports each step's progress (a lockstep clock waits for it)
        self.progress = ProgressPublisher(self, f"robot_{self.robot_id}",
                                          float(self.declare_parameter("lease", DEFAULT_LEASE).value),
                                          period=0.0 if self.step_on_clock else 0.05)
        self.visit_readers = max(1, int(self.declare_parameter("visit_readers", 1).value))
        self.last_vertex: int | None = None
        self.last_depart = 0.0
        self.last_queued: tuple | None = None  # (vertex, arrive, depart) of the last visit queued
        self.history = VisitHistory(self.robot_id, float(self.declare_parameter("replay_keep", 10_000.0).value),
                                    path=str(self.declare_parameter("history_file", "").value) or None)
        self.resend_due = bool(self.history.loaded)
        if self.resend_due:
            self.get_logger().info(f"robot {self.robot_id}: {len(self.history.loaded)} visits of its previous run "
                                   f"in {self.history.path}, up to t={self.history.loaded[-1].arrive:g}")
        self.replay_pub = self.create_publisher(String, topics.VISITS_REPLAY, stream_qos())
        subscribe_json(self, Status, topics.REPLAY_REQUEST, self.on_replay_request, stream_qos())
        self.rejoin = bool(self.declare_parameter("rejoin", False).value)
        self.first_clock = watch_first_clock(self) if self.rejoin else None
        self.base = None
        self.reactive = ReactiveRole(self)
        if self.motion_mode == "base":
            self.base = ReactiveBase(self)  # BaseMotion for walk and Markov plans, one goal at a time for reactive
        subscribe_json(self, InstanceMsg, topics.INSTANCE, self.on_instance, latched_qos())
        subscribe_json(self, Plan, topics.PLAN, self.on_plan, latched_qos())
        # the robot's sensor (the world node in simulation, a sensor node on a real robot; README "Sensors")
        self.report_pub = self.create_publisher(String, topics.DETECTION_REPORTS, stream_qos())
        self.reported = 0
        self.report_box: deque[DetectionReport] = deque(maxlen=self.outbox_limit)  # until a reader is matched
        subscribe_json(self, DetectionReport, topics.sensed(self.robot_id), self.on_sensed, stream_qos())
        if self.distributed:
            subscribe_json(self, Token, topics.TOKEN, self.on_token, stream_qos())
            subscribe_json(self, Status, topics.STATUS, self.on_status, stream_qos())
        self.pose_period = float(self.declare_parameter("pose_period", 0.2).value)
        self.pose_pub = self.create_publisher(PoseStamped, f"/robot_{self.robot_id}/pose", 10)
        self.last_pose = -float("inf")
        self.heading = 0.0
        self.timer = self.create_timer(tick, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.clock_seen = -float("inf")
        self.clock_step_sub = None
        if self.step_on_clock:
            self.clock_step_sub = self.create_subscription(ClockMsg, topics.CLOCK, self.on_clock, 10)

    def on_clock(self, msg: ClockMsg) -> None:
        """``step_on_clock``: a step at the time the message carries (the node's own clock, set by rclpy's
        time source from the same message, may not have seen it yet)."""
        t = stamp_s(msg.clock)
        if t > self.clock_seen:
            self.clock_seen = t
            self.on_tick(t)

    def on_instance(self, msg: InstanceMsg) -> None:
        inst = instance_from_dict(msg.document)
        inst.require_connected()  # InstanceError (logged and dropped) before any state changes
        self.inst = self.base_inst = inst
        self.duration_scale = None
        if self.pending_plan is not None:
            plan, self.pending_plan = self.pending_plan, None
            self.on_plan(plan)

    def on_sensed(self, rep: DetectionReport) -> None:
        """What this robot's sensor detected: forwarded (signed) to the team on /persmon/detection_reports."""
        if rep.robot != self.robot_id:
            raise MessageError(f"robot: a report of robot {rep.robot} on robot {self.robot_id}'s sensor topic")
        check_time(rep.time, "time", self.time_limit())
        if self.silent():
            return
        self.report_box.append(rep)
        self.flush_reports()

    def on_replay_request(self, req: Status) -> None:
        """A (re)started monitor asks for the visits it may have missed (persmon_robot.replay)."""
        from rclpy._rclpy_pybind11 import RCLError

        if req.event != "replay" or self.silent():
            return
        for batch in self.history.answer(req, unpublished=sum(e[2] for e in self.outbox)):
            try:
                publish_json(self, self.replay_pub, batch)
            except RCLError:  # a full queue: the monitor asks again
                return

    def destroy_node(self) -> None:
        self.history.close()
        super().destroy_node()

    def resend_previous(self) -> None:
        """Once a monitor is matched: what this robot's previous run kept (``history_file``), unasked, on the
        replay topic (persmon_robot.replay: visits it was killed before sending to every reader)."""
        from rclpy._rclpy_pybind11 import RCLError

        if not self.resend_due or self.silent() or self.replay_pub.get_subscription_count() == 0:
            return
        try:
            for batch in self.history.resend():
                publish_json(self, self.replay_pub, batch)
        except RCLError:
            return  # a full queue: again next tick (the monitor drops the repeats)
        self.resend_due = False
        self.get_logger().info(f"robot {self.robot_id}: re-sent {len(self.history.loaded)} visits of its "
                               f"previous run")

    def flush_reports(self) -> None:
        while self.report_box and self.report_pub.get_subscription_count() > 0:
            publish_json(self, self.report_pub, self.report_box.popleft())
            self.reported += 1

    def on_plan(self, plan: Plan) -> None:
        """Take this robot's part of ``plan`` from its ``start_time``.

        The first plan places the robot on its walk (thesis 2.2: at time 0 each robot is at its
        walk's start, shifted by its phase).  A later plan is joined physically: the robot
        finishes its current edge, travels to the new walk and falls in step (JoinedMotion).
        """
        check_time(plan.start_time, "start_time", self.time_limit())
        if self.inst is None:
            self.pending_plan = plan
            return
        if any(pid == plan.plan_id for _, _, pid in self.segments):
            return  # duplicate of a plan already taken
        if plan.kind == "reactive":
            self.reactive.on_plan(plan)
            return
        walk = chain = None
        if plan.kind == "walks":
            walk = plan_to_walks(self.inst, plan).get(self.robot_id)
        else:
            chain = plan_to_chains(self.inst, plan).get(self.robot_id)
        seed = self.seed * 1000 + plan.plan_id
        start = max(plan.start_time, self.t_done)
        old = self.motion_at(start)
        if walk is None and chain is None:
            motion = None
            self.get_logger().warning(f"robot {self.robot_id}: plan {plan.plan_id} has no part for me; idle")
        elif old is None and self.last_vertex is None:
            motion = (WalkMotion(self.inst, walk, plan.start_time) if walk is not None
                      else MarkovMotion(self.inst, chain[0], chain[1], seed=seed, start=plan.start_time))
        else:
            if old is not None:
                nxt = old.visits(start, start + 10 * float(self.inst.distance.max()) + 1.0)
                w, a = int(nxt.vertex[0]), float(nxt.arrive[0])
            else:
                w, a = int(self.last_vertex), max(start, self.last_depart)
            motion = JoinedMotion(self.inst, w, a, walk=walk, start=plan.start_time, chain=chain, seed=seed)
            start = a
        self.segments = [sg for sg in self.segments if sg[0] < start] + [(start, motion, plan.plan_id)]
        self.run_robots |= {r.robot for r in plan.robots}
        if self.base is not None:
            self.base.on_plan(start, motion if isinstance(motion, WalkMotion) else None)
        self.get_logger().info(f"robot {self.robot_id}: plan {plan.plan_id} from t={start:g}")
        if self.distributed and plan.kind == "markov" and chain is not None:
            self.start_agent(plan)
        elif self.agent is not None:  # no part in this plan: leave the ring (a later plan starts a new agent)
            self.agent = None

    # ------------------------------------------------------------------ distributed local moves (4.7)
    def start_agent(self, plan: Plan) -> None:
        """(Re)start the token-passing agent on the plan's chains (Algorithm 6 between robots)."""
        from persmon_planner.stochastic.api import MarkovPolicy

        from .token_ring import LocalMoveAgent

        team = {rid: MarkovPolicy(v, P) for rid, (v, P) in plan_to_chains(self.inst, plan).items()}
        now = now_s(self)
        for rid in team:  # every robot of the plan gets alive_timeout to be heard
            self.beats[rid] = max(self.beats.get(rid, now), now)
        if self.agent is None:
            # the plan id is the generation: the same on every robot, whichever plans each one saw (a robot
            # cut off while a plan came and went counted one fewer, and the sides ignored each other)
            self.agent = LocalMoveAgent(self.robot_id, self.inst, team, objective=self.objective,
                                        token_timeout=self.token_timeout, switch_delay=self.switch_delay,
                                        seed=self.seed, chain_search=self.chain_search, gen=plan.plan_id)
            self.send_tokens(self.agent.start(now))
        else:
            self.send_tokens(self.agent.restart(now, team, gen=plan.plan_id))

    def send_tokens(self, msgs: list[Token]) -> None:
        for m in msgs:
            publish_json(self, self.token_pub, m)
        self.log_agent()

    def log_agent(self) -> None:
        """``agent_log``: one JSON line whenever the agent's generation, team view (versions), moves,
        liveness or convergence changed: the chains this robot holds for every robot, and the moves it took
        part in (tools/netns_patrol.py compares them across robots: both sides of a move hold the same
        chains)."""
        a = self.agent
        if not self.agent_log or a is None:
            return
        key = (id(a), a.gen, tuple(sorted(a.versions.items())), len(a.stats["moves"]), a.converged,
               tuple(sorted(a.alive)), a.in_doubt())
        if key == self.agent_seen:
            return
        old, self.agent_seen = self.agent_seen, key
        import json

        # an agent keeps its moves across generations; a new agent (a plan after one without us) starts afresh
        new_moves = a.stats["moves"][old[3]:] if old and old[0] == id(a) else a.stats["moves"]
        rec = {"t": now_s(self), "wall": time.time(), "robot": self.robot_id, "gen": a.gen,
               "plan_id": self.segments[-1][2] if self.segments else -1, "converged": a.converged,
               "alive": sorted(a.alive), "in_doubt": a.in_doubt(), "moves": new_moves,
               "team": a._team_payload(), "objective": a.team_value()}
        with open(self.agent_log, "a") as fh:
            fh.write(json.dumps(rec) + "\n")

    def on_token(self, msg: Token) -> None:
        if self.agent is not None and msg.sender != self.robot_id and not self.silent():
            check_payload(msg.op, msg.payload, self.inst.n)  # MessageError before the agent sees it
            # through the comm model (comm_loss / comm_delay / comm_range), as the robot receives it
            self.reactive.admit(msg.sender, now_s(self),
                                lambda: self.agent is not None and self.send_tokens(
                                    self.agent.on_message(msg, now_s(self))))

    def on_status(self, st: Status) -> None:
        """Heartbeats tell the agent who is alive (through the comm model); new parameters (psi, duration
        scales) restart it."""
        self.reactive.on_status(st)
        if st.event == "alive" and isinstance(st.data.get("robot"), int):
            check_time(st.time, "time", self.time_limit())
            r = check_robot(st.data["robot"], self.run_robots, "data.robot")
            if r == self.robot_id:
                self.beats[r] = st.time
            else:
                self.reactive.admit(r, now_s(self), lambda: self.beats.__setitem__(r, st.time))
        elif st.event == "params" and isinstance(st.data.get("psi"), dict) and self.agent is not None:
            from persmon_planner.online import with_arrivals, with_duration_scales

            base = self.base_inst
            psi = self.inst.psi.copy()
            scale = np.ones(base.n) if self.duration_scale is None else self.duration_scale.copy()
            # a bad id or value raises before any state changes; subscribe_json logs and drops the message
            for vid, val in st.data["psi"].items():
                psi[base.idx(vid)] = number(val, f"data.psi.{vid}", minimum=0.0)
            ds = st.data.get("duration_scale") or {}
            if not isinstance(ds, dict):
                raise MessageError("data.duration_scale: expected an object")
            for vid, val in ds.items():
                scale[base.idx(vid)] = number(val, f"data.duration_scale.{vid}", minimum=0.0, positive=True)
            inst = with_duration_scales(with_arrivals(base, psi), scale)  # scales are relative to the plan's
            self.inst, self.duration_scale = inst, scale
            self.agent.inst = self.inst
            from persmon_planner.stochastic.objective import as_model

            self.agent.model = as_model(self.inst)
            self.get_logger().info(f"robot {self.robot_id}: new arrival estimates; local moves resume")
            self.send_tokens(self.agent.restart(now_s(self)))

    def time_limit(self) -> float:
        """The latest time a message may carry here (persmon_planner.message_checks.horizon)."""
        return horizon(now_s(self), max([s for s, _, _ in self.segments], default=0.0))

    def silent(self) -> bool:
        return bool(self.fail_at) and now_s(self) >= self.fail_at

    def step_agent(self, t: float) -> None:
        """Liveness for the agent, then its timeouts and due switches.

        A robot is live while its last heartbeat is at most ``alive_timeout`` sim s old (generous: a robot
        busy with Algorithm 6 / 5 skips heartbeats).  The executor runs this timer before the messages that
        queued up while we were busy ourselves, so after a stall of our own (a gap of more than a heartbeat
        since the last step) nobody is judged until we have listened for one heartbeat interval.  A wrong
        "dead" is safe (the agent stays in doubt, see token_ring) but restarts the local moves."""
        if self.agent is None:
            return
        if t - self.last_step > self.heartbeat:
            self.awake_since = t
        self.last_step = t
        self.beats[self.robot_id] = t
        live = {r for r, tb in self.beats.items() if t - tb <= self.alive_timeout}
        if live and live != self.agent.alive and (t - self.awake_since >= self.heartbeat or live > self.agent.alive):
            self.send_tokens(self.agent.set_alive(live, t))
        self.send_tokens(self.agent.on_tick(t))
        for when, pol in self.agent.due_switches(t):
            self.switch_chain(max(when, self.t_done), pol)

    def switch_chain(self, when: float, pol) -> None:
        """Adopt an agreed chain at ``when``: finish the current edge, then walk the new chain."""
        old = self.motion_at(when)
        if old is None:
            return
        nxt = old.visits(when, when + 10 * float(self.inst.distance.max()) + 1.0)
        w, a = int(nxt.vertex[0]), float(nxt.arrive[0])
        pid = self.segments[-1][2] if self.segments else 0
        motion = JoinedMotion(self.inst, w, a, chain=(list(pol.vertices), pol.matrix),
                              seed=self.seed * 1000 + 7 * len(self.segments) + 1)
        self.segments = [sg for sg in self.segments if sg[0] < a] + [(a, motion, pid)]
        self.get_logger().info(f"robot {self.robot_id}: switching to a chain on {len(pol.vertices)} vertices "
                               f"at t={a:g}")

    def motion_at(self, t: float):
        """The motion in force at simulated time ``t`` (None if idle or before any plan)."""
        cur = None
        for s, m, _ in self.segments:
            if s <= t:
                cur = m
        return cur

    def flush(self, limit: int = 100) -> None:
        """Publish queued visits in order; a full DDS queue (a slow reader under KEEP_ALL) makes
        ``publish`` fail, and the rest wait for the next tick, so no visit is lost or reordered.
        While no reader is matched they wait too: before the first one (a base's first arrival at its
        start vertex can come before DDS has matched the monitor) and after the readers are gone (a
        link cut for longer than the DDS participant lease), and go out when a reader is matched
        (again); at most ``outbox_limit`` wait, the oldest dropped."""
        from rclpy._rclpy_pybind11 import RCLError

        if self.outbox:
            n = self.visit_pub.get_subscription_count()
            if n < (1 if self.had_reader else self.visit_readers):
                while len(self.outbox) > self.outbox_limit:
                    self.outbox.popleft()
                    self.get_logger().warning(f"robot {self.robot_id}: no reader of {topics.VISITS}; "
                                              f"dropping the oldest of {self.outbox_limit} waiting visits",
                                              throttle_duration_sec=5.0)
                return
            self.had_reader = True
        k = 0
        while self.outbox and k < limit:
            try:
                self.visit_pub.publish(self.outbox[0][0])
            except RCLError as exc:
                self.get_logger().warning(f"robot {self.robot_id}: visit queue full ({exc}); "
                                          f"{len(self.outbox)} visits wait", throttle_duration_sec=5.0)
                return
            self.sent += self.outbox.popleft()[2]
            k += 1

    def queue_visits(self, new: list[Visit]) -> None:
        """Into the outbox: one ``visit`` message each, or with ``visit_batch`` > 1 up to that many in one
        ``visits`` message (a single one stays a ``visit``)."""
        # at a plan switch the robot's arrival could come out of both the old and the new segment (same vertex,
        # arrival and departure, two plan ids): one visit, reported once
        new = [v for k, v in enumerate(new) if (v.vertex, v.arrive, v.depart) != (
            (new[k - 1].vertex, new[k - 1].arrive, new[k - 1].depart) if k else self.last_queued)]
        if new:
            self.last_queued = (new[-1].vertex, new[-1].arrive, new[-1].depart)
        b = self.visit_batch
        for i in range(0, len(new), b):
            chunk = new[i:i + b]
            msg = chunk[0] if len(chunk) == 1 else Visits(robot=self.robot_id, visits=chunk)
            self.outbox.append((wrap_for(self, topics.VISITS, msg), chunk[0].arrive, len(chunk)))
        self.history.add(new)

    def report_progress(self, t: float) -> None:
        """Processed up to ``t`` (driving a base: up to its latest odometry, BaseMotion.known_until); every
        visit published (``sent`` of them) up to ``complete``, which stops at the first visit still
        waiting in the outbox."""
        done = t
        if self.base is not None:
            t, done = self.base.known_until(t)
        self.progress.publish(t, sent=self.sent, complete=min(done, self.outbox[0][1]) if self.outbox else done)

    def on_tick(self, at: float | None = None) -> None:
        t = now_s(self) if at is None else max(at, now_s(self))
        self.flush()
        self.flush_reports()
        self.resend_previous()
        if self.fail_at and t >= self.fail_at:
            return  # fallen silent (failure injection)
        self.reactive.step_link(t)
        self.step_agent(t)
        # at most one heartbeat every heartbeat_wall wall s too (a fast clock would otherwise make the
        # planner and the monitor read hundreds a second); distributed robots judge each other by
        # heartbeats in simulated time, so theirs follow the simulated period only
        if t - self.last_beat >= self.heartbeat and (
                self.distributed or time.monotonic() - self.last_beat_wall >= self.heartbeat_wall):
            self.last_beat, self.last_beat_wall = t, time.monotonic()
            pid = self.segments[-1][2] if self.segments else -1
            data: dict[str, Any] = {"robot": self.robot_id, "plan_id": pid}
            if self.agent is not None:  # the agreed chain, so a monitor's view heals within a beat
                pol = self.agent.policy
                data["agent"] = {"v": int(self.agent.versions[self.robot_id]), "vertices": list(pol.vertices),
                                 "matrix": pol.matrix.tolist()}
            if self.base is not None:
                data.update(self.base.heartbeat_data(t))
            data.update(self.reactive.heartbeat_data(t))
            publish_json(self, self.status_pub, Status(event="alive", time=t, data=data))
        if self.base is not None:  # the base reports the visits; the plan only schedules them
            self.base.step(t)
            self.t_done = max(self.t_done, t)
            self.flush()
            self.report_progress(t)
            # a segment is done with once the keeper has pulled its planned visits
            while len(self.segments) > 1 and self.base.keeper is not None and \
                    self.segments[1][0] <= self.base.keeper.horizon:
                self.segments.pop(0)
            return
        if self.rejoin and self.first_clock is not None:  # a restarted robot: no visit before it was running
            if self.first_clock.value is None:
                return
            if self.t_done < self.first_clock.value:
                self.t_done = self.first_clock.value
                self.get_logger().info(f"robot {self.robot_id}: rejoining the schedule at t={self.t_done:g}")
        if t <= self.t_done or not self.segments:
            self.report_progress(t)
            return
        if self.reactive.active:  # ideal motion, reactive plan: arrivals and decisions up to t
            self.reactive.step(t)
            self.t_done = t
            self.flush()
            self.publish_pose(t)
            self.report_progress(t)
            return
        for k, (s, motion, pid) in enumerate(self.segments):
            e = self.segments[k + 1][0] if k + 1 < len(self.segments) else float("inf")
            lo, hi = max(s, self.t_done), min(e, t)
            if motion is None or hi <= lo:
                continue
            b = motion.visits(lo, hi)
            new = [Visit(robot=self.robot_id, vertex=self.inst.ids[int(v)], arrive=float(a), depart=float(d),
                         plan_id=pid) for v, a, d in zip(b.vertex, b.arrive, b.depart)]
            self.queue_visits(new)
            if new:
                self.last_vertex, self.last_depart = int(b.vertex[-1]), float(b.depart[-1])
        self.t_done = t
        self.flush()
        self.publish_pose(t)
        self.report_progress(t)
        # drop segments entirely in the past
        while len(self.segments) > 1 and self.segments[1][0] <= self.t_done:
            self.segments.pop(0)


    def publish_pose(self, t: float) -> None:
        """``/robot_<k>/pose`` at ``t`` from the schedule (persmon_robot.pose), at most every ``pose_period``."""
        wall = time.monotonic()
        if self.pose_period <= 0 or self.last_vertex is None or wall - self.last_pose < self.pose_period:
            return
        self.last_pose = wall
        ideal = self.reactive.ideal if self.reactive.active else None
        if ideal is not None:
            nxt = (ideal.next_vertex, ideal.next_time)
        else:
            motion = self.motion_at(t)
            nxt = None if motion is None else next_visit(motion, t, 10 * float(self.inst.distance.max()) + 1.0)
        x, y, self.heading = interpolate(self.inst.xy, (self.last_vertex, self.last_depart), nxt, t, self.heading)
        msg = PoseStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = "map"
        msg.pose.position.x, msg.pose.position.y = x, y
        q = yaw_quaternion(self.heading)
        msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = q
        self.pose_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    return spin_node(RobotNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
