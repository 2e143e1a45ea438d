"""One description for every node parameter, attached where it is declared.

:class:`DescribedNode` is the base of every persmon node: its ``declare_parameter`` adds a
``ParameterDescriptor`` whose description comes from :data:`PARAMETERS` (by name) or
:data:`NODE_PARAMETERS` (by node and name, where one name means different things in two nodes), so
``ros2 param describe`` shows it and ``tools/node_docs.py`` writes the node pages of the docs from the
live declarations. ``tests/core/test_node_docs.py`` fails when a declared parameter has no
description or the docs lack it.
"""

from __future__ import annotations

from typing import Any, ClassVar

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node

_LIMIT = "refuse received documents larger than this, before any work (persmon_msgs_json.Limits)"

PARAMETERS: dict[str, str] = {
    # rclpy's own
    "use_sim_time": "run on /clock (set true by every persmon node but the clock)",
    "start_type_description_service": "rclpy: offer the type description service",
    # every node that receives messages (nodes/common.py InputGuard)
    "max_message_bytes": f"longest JSON text in bytes; {_LIMIT}",
    "max_depth": f"deepest nesting of objects and lists; {_LIMIT}",
    "max_vertices": f"most vertices of an instance or a chain; {_LIMIT}",
    "max_edges": f"most edges of an instance; {_LIMIT}",
    "max_robots": f"most robots of a plan or re-plan request; {_LIMIT}",
    "max_walk_length": f"most entries of a robot's walk or visit batch; {_LIMIT}",
    "team_key_file": "team key file: sign every message published and drop unsigned, forged and replayed ones "
                     "('' = unauthenticated; persmon demo makes one per run)",
    "lease": "DDS liveliness lease in wall s of the progress topics; a reporter whose lease ends is lost",
    # planner
    "instance": "instance file (.json, .yaml or patrolling_sim .graph; '' = the shipped default)",
    "kind": "plan kind: walks (chapter 3), markov (chapters 4-5) or reactive (the field's strategies)",
    "algorithm": "planning algorithm (persmon plan --help lists them; '' = the kind's default)",
    "graph_latency": "for .graph maps: r(v) for every vertex (0 = none)",
    "replan_algorithm": "walk planner for the robots left after a loss (Algorithm 3 by default)",
    "risk": "plan the first walk plan for this violation probability under noisy travel (0 = exact travel)",
    "speed_cv": "coefficient of variation of each goal's travel time (log-normal, mean 1)",
    "stop_rate": "rate of halts per sim s while moving (Poisson)",
    "stop_mean": "mean halt duration in sim s (exponential)",
    "risk_runs": "Monte Carlo runs per inflation tried when planning with risk",
    "plan_file": "publish this plan (persmon plan output) instead of planning",
    "state_file": "save every plan published here; a restarted planner republishes the plan in force from it",
    "params": "reactive plans: the strategy's parameters as a JSON object (e.g. start vertices)",
    # monitor
    "output_dir": "folder for visits.csv and summary.json ('' = none)",
    "write_period": "rewrite summary files at most every this many wall s (always at the end)",
    "warmup": "sim s of visits left out of the latency report",
    "replan": "ask the planner for a new plan when a robot is lost or back",
    "replan_delay": "sim s between the loss and the start of the new plan",
    "final_hold": "wall s to keep reporting after stop_at",
    "history": "sim s of visits held in full; older visits are folded into exact per-vertex statistics",
    "stuck_timeout": "wall s without progress (while others progress) before a robot is lost as stuck",
    "join_timeout": "wall s to wait for every planned robot to be heard before the team starts",
    "loss_timeout": "sim s without a visit before a robot is lost (0 = from its plan: 2 g + D + 5)",
    "replan_window": "wall s over which loss and return events are debounced into one re-plan",
    "expected_lag": "sim s a robot may lag behind the monitor before it is reported behind",
    "progress_period": "wall s between the monitor's progress reports (0 = also whenever a robot's progress or "
                       "visit moves it, for a lockstep clock)",
    "interference_distance": "two robots closer than this (in the instance's x, y units) interfere, once per encounter",
    "interference_dt": "sim s between snapshots of robot positions for interferences "
                       "(0 = a quarter of the time to cover the distance)",
    "dedup_window": "sim s: a robot's visits this close to its latest are recognised when repeated (replays, resumes)",
    "replay_period": "wall s between replay requests until every robot of the plan has answered (0 = never)",
    "field_period": "recompute the idleness and interference metrics at most every this many wall s",
    # clock
    "pace": "free (speed x wall time) or lockstep (never more than window ahead of the slowest reporter)",
    "window": "lockstep: sim s the clock may run ahead of the slowest live reporter",
    "participants": "lockstep: reporters to hear before time starts",
    "wait_for": "/clock subscriptions to wait for before time starts",
    "start_file": "time stands still, with no /clock sent, until this file exists ('' = no such wait)",
    "drain_timeout": "wall s to wait at stop_at for every live reporter to get there",
    # world
    "event_seed": "seed of the random events",
    "truth_period": "sim s between ground-truth messages",
    "true_psi": "the world's true arrival probabilities ([0.0] = the instance's)",
    "true_duration_scale": "the world's true event-duration scales ([0.0] = 1 everywhere)",
    "change_at": "sim s at which psi and durations change (0 = never)",
    "change_psi_factor": "factor applied to every true psi at change_at",
    "change_duration_factor": "factor applied to every true event duration at change_at",
    "event_rate": "events per sim s in all (each vertex j draws at event_rate x psi_j)",
    "decision_lag": "sim s a decision (detection, attack outcome) waits for late messages",
    # estimator
    "estimate_strength": "prior strength (pseudo-observations) of the psi estimates",
    "estimate_threshold": "relative change of psi that publishes new estimates",
    "estimate_durations": "estimate event-duration scales too (false: psi only, Gamma-Poisson)",
    # viz
    "static_period": "wall s between re-sends of edges, labels and supports",
    "frame": "frame id of the markers",
    # recorder
    "output": "bag directory to write (rosbag2, MCAP) - required",
    "topics": "regular expression of the topics recorded",
    # robot
    "robot_id": "this robot's id (robot k of the plan)",
    "fail_at": "sim s at which this robot stops (fault injection; 0 = never)",
    "heartbeat": "sim s between heartbeats on /persmon/status",
    "heartbeat_wall": "at most one heartbeat every this many wall s",
    "distributed": "take part in the distributed local moves (Algorithm 6) by token passing",
    "token_timeout": "sim s before a token is presumed lost and regenerated",
    "switch_delay": "sim s between agreeing a move and switching chains",
    "chain_search": "improve the own chain by Algorithm 5 before proposing moves",
    "alive_timeout": "sim s without a heartbeat before a peer is presumed gone (0 = from heartbeat and token_timeout)",
    "agent_log": "JSON-lines file of the token agent's team view after each change ('' = none; for checks)",
    "motion": "ideal (position a function of time) or base (drive a base via goal_pose / odom)",
    "visit_batch": "visits sent in one message at most",
    "outbox_limit": "visits held while no monitor is matched",
    "step_on_clock": "step on every /clock jump (lockstep) instead of the tick timer only (a base-driving robot "
                     "also reports progress on each odometry message)",
    "visit_readers": "visit readers to be matched before visits are sent",
    "comm_loss": "probability that this robot drops a message from another robot (strategy messages, heartbeats, "
                 "tokens; not visits to the monitor)",
    "comm_delay": "sim s added before this robot acts on a peer's message",
    "comm_range": "hear another robot only within this distance of their positions (0 = unlimited)",
    "arrive_at_rest": "motion base, reactive plans: count an arrival only from odometry of a base at rest",
    "replay_keep": "sim s of own visits kept for a monitor's replay request (0 = none)",
    "history_file": "the kept visits also in this file; a robot started again sends them to the monitor ('' = none)",
    "rejoin": "started while the team runs: report no visit before the first /clock time heard (rejoin the schedule)",
    "pose_period": "wall s between poses on /robot_<k>/pose",
    "arrival_radius": "motion base: distance within which a vertex counts as reached",
    "initial_pose": "motion base: send the start vertex as initial pose (false leaves AMCL alone)",
    "goal_stamp": "motion base: stamp goals with the planned departure or now",
    "odom_slack": "motion base: sim s of odometry lag tolerated before the robot counts as behind",
    # base_sim
    "engine": "kinematic (straight lines, noise model) or irsim (ir-sim: kinematics, other robots)",
    "max_speed": "length units per sim s",
    "goal_margin": "sim s early a goal may be reached (-1 = exactly at its time)",
    "start_vertex": "vertex id the base starts at ('' = from the robot's initial pose)",
    "irsim_kinematics": "irsim: diff (differential drive) or omni",
    "irsim_behavior": "irsim: rvo (steer around robots) or dash (straight)",
    "irsim_collision_mode": "irsim: contact (robots push) or ir-sim's other modes",
    "irsim_radius": "irsim: robot radius",
    "irsim_max_turn": "irsim: largest turn rate in rad/s",
    "irsim_accel": "irsim: acceleration limit in units/s^2",
    "irsim_turn_accel": "irsim: angular acceleration limit in rad/s^2",
    "step_time": "irsim: sim s per step",
    "goal_tolerance": "irsim: distance within which a goal is reached",
    "report_radius": "irsim: distance at which an arrival is reported (the robot's arrival_radius)",
    "irsim_beside": "irsim: a goal another robot is nearer to is reached within this distance (0 = off)",
    "await_goal": "irsim: wall s the world waits for a robot's next goal after an arrival (0 = off; reactive)",
    # attacker
    "attacker_id": "this attacker's id",
    "T": "observation time before deciding (chapter 5)",
    "Lambda": "renege threshold of rule 5.3",
    "L": "time the attack needs at the vertex",
    "psi": "reward of a successful attack",
    "rho": "penalty of a caught attack",
    "model": "attacker model: mle, oracle or bayes",
    "samples": "samples of the attacker's estimate",
    "region": "comma-separated vertex ids to watch ('' = the robot's chain)",
}

NODE_PARAMETERS: dict[str, dict[str, str]] = {
    "planner": {"robots": "team size (0 = fewest robots for walk planners that find it)",
                "objective": "Markov objective: random, adversarial f2/f3 ...",
                "seed": "seed of randomised planners"},
    "monitor": {"report_period": "sim s between latency and detection reports",
                "tick": "wall s between the monitor's steps (its lockstep progress among them)",
                "stop_at": "sim s at which the run ends and the files are final (0 = never)"},
    "clock": {"rate": "/clock messages per wall s", "speed": "sim s per wall s (0 in lockstep: as fast as possible)",
              "start": "first sim time", "stop_at": "sim s at which the clock stops (0 = never)",
              "stall_timeout": "lockstep: wall s a stuck reporter holds time before it is left behind"},
    "estimator": {"report_period": "sim s between estimate checks"},
    "viz": {"rate": "marker updates per wall s"},
    "recorder": {"robots": "robots whose poses are recorded"},
    "robot": {"seed": "seed of the Markov chain's sampling (-1 = robot_id)", "tick": "wall s between steps",
              "objective": "objective of the distributed local moves",
              "stall_timeout": "motion base: sim s without progress towards the goal before 'stalled'",
              "namespace": "motion base: namespace of goal_pose and odom ('' = own, or /robot_<k>)"},
    "base_sim": {"robot_id": "the robot this base serves", "seed": "seed of the travel noise (default robot_id)",
                 "tick": "wall s between odometry messages", "namespace": "namespace of goal_pose and odom",
                 "robots": "irsim: robots served by this one world (/robot_0 ..)"},
    "attacker": {"robot": "robot watched", "start": "sim s at which observation starts", "seed": "seed of the attack"},
}


def describe(node: str, name: str) -> str:
    """The description of parameter ``name`` of node ``node`` ('' when none is written)."""
    return NODE_PARAMETERS.get(node, {}).get(name) or PARAMETERS.get(name, "")


class DescribedNode(Node):
    """A Node whose parameters carry their descriptions (``PARAM_DOCS``: its key in NODE_PARAMETERS).

    Its publishers and subscriptions (rclpy's own among them: /parameter_events and the time source's
    /clock) are made without rclpy's default QoS-event handlers unless ``event_callbacks`` is given.  Those
    handlers only log an incompatible QoS or type, and rclpy's executor puts each of them (two per endpoint:
    26 on a robot, 32 on the monitor) in its wait set again at every wake-up: without them an idle robot
    costs 0.77 instead of 1.21 ms of CPU per wake-up here (``bench/node_wakeups.py``, bench/README.md).  A
    reader with incompatible QoS (``ros2 topic echo`` with the wrong durability, say) still logs the
    mismatch itself."""

    PARAM_DOCS: ClassVar[str] = ""

    def create_publisher(self, *args: Any, event_callbacks: PublisherEventCallbacks | None = None, **kwargs: Any):
        if event_callbacks is None:
            event_callbacks = PublisherEventCallbacks(use_default_callbacks=False)
        return super().create_publisher(*args, event_callbacks=event_callbacks, **kwargs)

    def create_subscription(self, *args: Any, event_callbacks: SubscriptionEventCallbacks | None = None,
                            **kwargs: Any):
        if event_callbacks is None:
            event_callbacks = SubscriptionEventCallbacks(use_default_callbacks=False)
        return super().create_subscription(*args, event_callbacks=event_callbacks, **kwargs)

    def declare_parameter(self, name: str, value: Any = None, descriptor: ParameterDescriptor | None = None,
                          ignore_override: bool = False):
        if descriptor is None:
            descriptor = ParameterDescriptor(description=describe(self.PARAM_DOCS, name))
        elif not descriptor.description:
            descriptor.description = describe(self.PARAM_DOCS, name)
        return super().declare_parameter(name, value, descriptor, ignore_override)
