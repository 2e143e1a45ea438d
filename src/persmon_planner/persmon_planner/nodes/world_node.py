"""world: the simulated truth, the part a real deployment replaces with the real world (persmon_planner.world).

Once a Markov plan and the instance are known it draws the random events (Poisson at ``event_rate`` x
psi_j, durations g_j, ids in time order).  It answers every visit (the robot's "where I stand") with the
events active there at the arrival, as ``detection_report`` messages on ``/robot_<k>/sensed``: the
simulated sensor of robot k, which forwards them to the team.  It publishes the events themselves
only on the ground-truth topic ``/persmon/truth/events`` (for evaluation), and it judges announced
attacks (``attack`` status; outcome as a ``detection`` of kind ``attack`` on ``/persmon/detections``).
"""

from __future__ import annotations

from collections import deque
from typing import Any

from rclpy.clock import Clock, ClockType
from std_msgs.msg import String

from persmon_msgs_json import (
    Detection,
    DetectionReport,
    MessageError,
    Plan,
    Status,
    TruthEvent,
    TruthEvents,
    Visit,
    Visits,
    topics,
)
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.nodes.params import DescribedNode

from ..instance import instance_from_dict
from ..world import AttackJudge, EventWorld, parse_attack
from .common import VisitPublishers, each_visit, now_s, publish_json, spin_node, subscribe_json, use_sim_time

TRUTH_CHUNK = 10_000  # events per truth message (well below max_walk_length)


class WorldNode(DescribedNode):
    """Parameters: ``event_rate`` (events per sim s per unit psi; 0 = none), ``event_seed``,
    ``truth_period`` (sim s between ``/persmon/truth/events`` messages), ``decision_lag`` (sim s an
    attack's outcome waits for late visits); ``true_psi`` and ``true_duration_scale`` change the truth
    mid-run (``ros2 param set /persmon_world true_psi "[...]"``), as do ``change_at`` (sim s; 0 = never)
    with ``change_psi_factor`` and ``change_duration_factor`` (every vertex's psi and duration, once)."""

    PARAM_DOCS = "world"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "persmon_world"), **kwargs)
        use_sim_time(self)
        self.event_rate = float(self.declare_parameter("event_rate", 1.0).value)
        self.event_seed = int(self.declare_parameter("event_seed", 0).value)
        self.truth_period = float(self.declare_parameter("truth_period", 50.0).value)
        self.decision_lag = float(self.declare_parameter("decision_lag", 5.0).value)
        self.declare_parameter("true_psi", [0.0])
        self.declare_parameter("true_duration_scale", [0.0])
        self.change_at = float(self.declare_parameter("change_at", 0.0).value)
        self.change_psi = float(self.declare_parameter("change_psi_factor", 1.0).value)
        self.change_duration = float(self.declare_parameter("change_duration_factor", 1.0).value)
        if self.change_at > 0 and not (self.change_psi >= 0 and self.change_duration > 0):
            self.get_logger().error(f"change_psi_factor must be >= 0 and change_duration_factor > 0, got "
                                    f"{self.change_psi!r} and {self.change_duration!r}; no change will be made")
            self.change_at = 0.0
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.inst = None
        self.plan: Plan | None = None
        self.events: EventWorld | None = None
        self.attacks = AttackJudge()
        self.visits: list[tuple[int, float]] = []
        self.early: list[Visit] = []
        self.sensed = 0  # detection reports sent to the robots' sensor topics
        self.sightings = 0  # (report, event) pairs in them
        self.last_truth = -float("inf")
        self.sensor_pubs: dict[int, tuple[Any, deque]] = {}  # robot -> (publisher, reports waiting for a reader)
        self.heard = 0  # visits received
        self.visit_publishers = VisitPublishers(self, "world")
        self.truth_pub = self.create_publisher(String, topics.TRUTH_EVENTS, stream_qos())
        self.det_pub = self.create_publisher(String, topics.DETECTIONS, 10)
        self.subs = [
            subscribe_json(self, InstanceMsg, topics.INSTANCE, self.on_instance, latched_qos()),
            subscribe_json(self, Plan, topics.PLAN, self.on_plan, latched_qos()),
            subscribe_json(self, (Visit, Visits), topics.VISITS, each_visit(self, self.on_visit), stream_qos()),
            subscribe_json(self, Status, topics.STATUS, self.on_status, stream_qos()),
        ]
        self.timer = self.create_timer(0.05, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------------ inputs
    def on_instance(self, msg: InstanceMsg) -> None:
        inst = instance_from_dict(msg.document)
        inst.require_connected()  # InstanceError (logged and dropped) before any state changes
        if self.events is not None:
            return  # the events run on the instance they started with
        self.inst = inst
        self.maybe_start()
        early, self.early = self.early, []
        for v in early:
            self.on_visit(v)

    def on_plan(self, plan: Plan) -> None:
        self.plan = plan
        self.get_logger().info(f"world: plan {plan.plan_id}")
        for r in plan.robots:  # early, so DDS has matched each robot before its first report
            self.sensor(r.robot)
        self.maybe_start()

    def sensor(self, robot: int) -> tuple[Any, deque]:
        """Robot ``robot``'s simulated sensor topic (publisher and the reports not yet sent)."""
        if robot not in self.sensor_pubs:
            self.sensor_pubs[robot] = (self.create_publisher(String, topics.sensed(robot), stream_qos()),
                                       deque(maxlen=100_000))
        return self.sensor_pubs[robot]

    def flush(self) -> None:
        """Send waiting reports to each robot whose sensor topic has a reader (before that they would be lost)."""
        for pub, box in self.sensor_pubs.values():
            while box and pub.get_subscription_count() > 0:
                publish_json(self, pub, box.popleft())

    def maybe_start(self) -> None:
        """Events start with the first Markov plan (walk plans have none, as in chapter 3)."""
        if self.events is None and self.inst is not None and self.plan is not None and self.plan.kind == "markov" \
                and self.event_rate > 0:
            self.events = EventWorld(self.inst, rate=self.event_rate, seed=self.event_seed,
                                     start=max(self.plan.start_time, now_s(self)))
            self.get_logger().info(f"world: events from t={self.events.start:g} at rate {self.event_rate:g}")

    def on_visit(self, v: Visit) -> None:
        """Robot ``v.robot`` arrived at ``v.vertex``: it senses the events active there at the arrival."""
        if self.inst is None:
            if len(self.early) >= 100_000:
                raise MessageError("visit: more than 100000 visits before the instance; dropped")
            self.early.append(v)
            return
        pos = self.inst.idx(v.vertex)  # raises (-> logged and dropped) on an unknown vertex
        self.visits.append((pos, v.arrive))
        self.heard += 1
        if self.events is None:
            return
        seen = self.events.active(pos, v.arrive)
        if seen:  # one report of every event the robot's sensor sees on arrival
            self.sensor(v.robot)[1].append(DetectionReport(robot=v.robot, vertex=v.vertex, time=v.arrive, events=seen))
            self.sensed += 1
            self.sightings += len(seen)
        self.flush()

    def on_status(self, st: Status) -> None:
        if st.event == "attack":
            if self.inst is None:
                raise MessageError("attack: announced before the instance is known")
            self.attacks.add(parse_attack(st.data, self.inst))

    # ------------------------------------------------------------------ truth changes (4.7)
    def on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult

        for prm in params:
            if prm.name in ("true_psi", "true_duration_scale"):
                try:
                    (self.set_true_arrivals if prm.name == "true_psi" else self.set_true_durations)(list(prm.value))
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def set_true_arrivals(self, psi: list[float]) -> None:
        if self.events is None:
            raise ValueError("true_psi: no Markov plan with events running yet")
        self.events.generate_to(now_s(self))
        self.events.set_true_arrivals(psi)
        self.get_logger().info(f"true arrival probabilities changed at t={now_s(self):g}")

    def set_true_durations(self, scale: list[float]) -> None:
        if self.events is None:
            raise ValueError("true_duration_scale: no Markov plan with events running yet")
        self.events.generate_to(now_s(self))
        self.events.set_true_durations(scale)
        self.get_logger().info(f"true event durations scaled at t={now_s(self):g}")

    # ------------------------------------------------------------------ outputs
    def publish_truth(self, now: float) -> None:
        ev = self.events
        ev.generate_to(now)
        since, until, new = ev.new_events()
        for k in range(0, max(len(new), 1), TRUTH_CHUNK):
            part = new[k:k + TRUTH_CHUNK]
            lo = since if k == 0 else part[0]["start"]
            hi = until if k + TRUTH_CHUNK >= len(new) else new[k + TRUTH_CHUNK]["start"]
            publish_json(self, self.truth_pub, TruthEvents(since=lo, time=hi, rate=ev.rate,
                                                           events=[TruthEvent(**e) for e in part], **ev.truth()))

    def on_tick(self) -> None:
        now = now_s(self)
        self.flush()
        self.visit_publishers.check(len(self.plan.robots) if self.plan is not None else 0)
        if self.change_at > 0 and now >= self.change_at and self.events is not None:
            self.change_at = 0.0  # once
            self.set_true_arrivals((self.inst.psi * self.change_psi).tolist())
            self.set_true_durations([self.change_duration] * self.inst.n)
        if self.events is not None and now - self.last_truth >= self.truth_period:
            self.last_truth = now
            self.publish_truth(now)
        if not self.attacks.open and len(self.visits) > 100_000:  # only attacks read old visits
            self.visits = [x for x in self.visits if x[1] >= now - 1000.0]
        for res in self.attacks.judge(self.visits, now - self.decision_lag):
            self.get_logger().info(f"attack on {res['vertex']} at t={res['start']:g}: {res['outcome']}")
            publish_json(self, self.det_pub, Detection(kind="attack", time=now, data=res))


def main(args: list[str] | None = None) -> int:
    return spin_node(WorldNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
