"""monitor: latencies (and, for Markov plans, detections) from the robots' visits.

Publishes ``/persmon/latency`` every ``report_period`` simulated seconds; with ``output_dir``
set it writes ``visits.csv`` and ``summary.json`` there at shutdown (and every report), and it
logs a summary at shutdown.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import String

from persmon_msgs_json import (
    Detection,
    LatencyReport,
    MessageError,
    Plan,
    Status,
    Token,
    VertexLatency,
    Visit,
    topics,
)
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos

from ..detections import EventBook
from ..instance import instance_from_dict
from ..monitoring import LatencyTracker, expected_gaps
from ..online import ArrivalEstimator, GapEstimator, closed_gaps, visit_exposures
from ..stochastic.model import check_team_view
from ..visit_log import VisitCsv
from .common import guard, log_at_shutdown, now_s, publish_json, spin_node, subscribe_json, use_sim_time
from .liveness_ros import DEFAULT_LEASE, MonitorLiveness


def _num(x: float) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


class MonitorNode(Node):
    """Parameters: ``report_period`` (sim s), ``output_dir`` ('' = write nothing),
    ``warmup`` (sim s; gaps of visits arriving earlier are not counted in the maximum);
    for Markov plans ``event_rate`` (events per sim s per unit psi; 0 = no events),
    ``event_seed`` and ``decision_lag`` (sim s a missed event waits for late visits);
    loss detection (persmon_planner.liveness): ``lease`` (wall s, DDS liveliness of the robots'
    progress topics), ``stuck_timeout`` (wall s without progress), ``join_timeout`` (wall s),
    ``loss_timeout`` (sim s of a robot's own time without a visit; 0 = from its plan),
    ``replan`` (ask the planner for a new plan on a loss or return), ``replan_window`` (wall s; one
    re-plan per change of the live set within it), ``expected_lag`` (sim s of lag by design, e.g. a
    lockstep clock's window, before a robot is reported behind) and
    ``replan_delay`` (sim s between the request and the new plan's start time); ``history`` (sim s of
    visits kept one by one for walk plans, older ones folded into per-vertex statistics; 0 = all);
    online estimation
    (persmon_planner.online): ``estimate``, ``estimate_strength``, ``estimate_threshold`` and
    ``estimate_durations`` (also learn a duration scale per vertex, GapEstimator; else psi only,
    ArrivalEstimator); ``true_psi`` and ``true_duration_scale`` change the simulated truth mid-run, as
    do ``change_at`` (sim s; 0 = never) with ``change_psi_factor`` and ``change_duration_factor`` (every
    vertex's psi and event duration multiplied, once).  ``stop_at`` (sim s; 0 = none): the run's end;
    once simulated time has stood there for ``final_hold`` wall s (the last visits in), the monitor
    publishes a final latency report and detection summary, the same as its summary.json at
    shutdown, so a recording holds them (after a SIGINT rclpy can no longer publish)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "persmon_monitor"), **kwargs)
        use_sim_time(self)
        self.report_period = float(self.declare_parameter("report_period", 10.0).value)
        self.output_dir = str(self.declare_parameter("output_dir", "").value)
        self.warmup = float(self.declare_parameter("warmup", 0.0).value)
        self.event_rate = float(self.declare_parameter("event_rate", 1.0).value)
        self.event_seed = int(self.declare_parameter("event_seed", 0).value)
        self.decision_lag = float(self.declare_parameter("decision_lag", 5.0).value)
        self.loss_timeout = float(self.declare_parameter("loss_timeout", 0.0).value)
        self.replan = bool(self.declare_parameter("replan", True).value)
        self.replan_delay = float(self.declare_parameter("replan_delay", 5.0).value)
        self.live = MonitorLiveness(self, lease=float(self.declare_parameter("lease", DEFAULT_LEASE).value),
                                    stuck_timeout=float(self.declare_parameter("stuck_timeout", 10.0).value),
                                    join_timeout=float(self.declare_parameter("join_timeout", 30.0).value),
                                    timeout=self.loss_timeout,
                                    window=float(self.declare_parameter("replan_window", 1.0).value),
                                    expected_lag=float(self.declare_parameter("expected_lag", 0.0).value))
        self.watch = self.live.watch
        self.history = float(self.declare_parameter("history", 20000.0).value)
        self.csv: VisitCsv | None = None
        self.last_emit = 0.0
        self.estimate = bool(self.declare_parameter("estimate", True).value)
        self.est_strength = float(self.declare_parameter("estimate_strength", 50.0).value)
        self.est_threshold = float(self.declare_parameter("estimate_threshold", 0.25).value)
        self.est_durations = bool(self.declare_parameter("estimate_durations", True).value)
        self.declare_parameter("true_psi", [0.0])
        self.declare_parameter("true_duration_scale", [0.0])
        self.change_at = float(self.declare_parameter("change_at", 0.0).value)
        self.change_psi = float(self.declare_parameter("change_psi_factor", 1.0).value)
        self.change_duration = float(self.declare_parameter("change_duration_factor", 1.0).value)
        self.stop_at = float(self.declare_parameter("stop_at", 0.0).value)
        self.final_hold = float(self.declare_parameter("final_hold", 0.5).value)
        self.at_end_since: float | None = None  # steady time at which sim time first reached stop_at
        self.final_sent = False
        if self.change_at > 0 and not (self.change_psi >= 0 and self.change_duration > 0):
            self.get_logger().error(f"change_psi_factor must be >= 0 and change_duration_factor > 0, got "
                                    f"{self.change_psi!r} and {self.change_duration!r}; no change will be made")
            self.change_at = 0.0
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.estimator: ArrivalEstimator | GapEstimator | None = None
        self.gap_last: np.ndarray | None = None  # per vertex, the end of its last closed gap
        self.est_cut = 0.0
        self.det_pub = self.create_publisher(String, topics.DETECTIONS, 10)
        self.status_pub = self.create_publisher(String, topics.STATUS, stream_qos())
        self.status_log: list[dict[str, Any]] = []
        self.recovery: dict[str, Any] | None = None
        self.attacks: list[dict[str, Any]] = []
        self.team: dict[int, tuple[int, Any]] = {}  # robot -> (version, MarkovPolicy)
        self.token_stats: dict[str, Any] = {"messages": 0, "rounds": 0, "converged": False, "objective": []}
        self.attack_results: list[dict[str, Any]] = []
        self.events: EventBook | None = None
        self.predicted: dict[str, Any] = {}
        self.lat_pub = self.create_publisher(String, topics.LATENCY, 10)
        self.inst = None
        self.plan: Plan | None = None
        self.plans: list[dict[str, Any]] = []
        self.tracker: LatencyTracker | None = None
        self.early: list[Visit] = []
        self.last_report = 0.0
        self.dropped = 0
        self.heard = 0  # visit publishers matched when last logged (the demo starts the clock once all are)
        self.subs = [
            subscribe_json(self, InstanceMsg, topics.INSTANCE, self.on_instance, latched_qos()),
            subscribe_json(self, Plan, topics.PLAN, self.on_plan, latched_qos()),
            subscribe_json(self, Visit, topics.VISITS, self.on_visit, stream_qos(), drain=1000),
            subscribe_json(self, Status, topics.STATUS, self.on_status, stream_qos()),
            subscribe_json(self, Token, topics.TOKEN, self.on_token, stream_qos()),
        ]
        self.timer = self.create_timer(0.02, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------------ inputs
    def on_instance(self, msg: InstanceMsg) -> None:
        inst = instance_from_dict(msg.document)
        inst.require_connected()  # InstanceError (logged and dropped) before any state changes
        if self.plan is not None:
            expected_gaps(inst, self.plan)  # the plan in force must fit the new instance
        self.inst = inst
        self.tracker = LatencyTracker(self.inst.n)
        self.watch.diameter = float(np.max(self.inst.distance))
        if self.plan is not None:
            self.watch_plan(self.plan)
        if self.plan is not None and self.plan.kind == "markov":
            self.init_team(self.plan)
            if self.event_rate > 0:
                self.start_events(self.plan)
        early, self.early = self.early, []
        for v in early:
            self.on_visit(v)

    def on_plan(self, plan: Plan) -> None:
        if self.inst is not None:
            expected_gaps(self.inst, plan)  # MessageError on a vertex or edge the instance lacks, before any change
        self.plan = plan
        self.plans.append(plan.to_dict())
        self.get_logger().info(f"monitor: plan {plan.plan_id} ({plan.kind}, {len(plan.robots)} robots)")
        if self.inst is not None:
            self.watch_plan(plan)
        if plan.kind == "markov" and self.inst is not None:
            self.init_team(plan)
            if self.event_rate > 0:
                self.start_events(plan)

    def init_team(self, plan: Plan) -> None:
        """The team's chains as the plan gives them (version 0 of every robot's state)."""
        from ..plans import plan_to_chains
        from ..stochastic.api import MarkovPolicy

        self.team = {rid: (0, MarkovPolicy(v, P)) for rid, (v, P) in plan_to_chains(self.inst, plan).items()}
        self.token_stats.update(converged=False)

    def start_events(self, plan: Plan) -> None:
        """Events start with the Markov plan; f predicted by the library for this very plan."""
        from ..plans import plan_to_chains
        from ..stochastic.api import MarkovPolicy, evaluate_markov

        chains = plan_to_chains(self.inst, plan)
        ev = evaluate_markov(self.inst, [MarkovPolicy(v, P) for v, P in chains.values()])
        self.predicted = {"f": ev["expected_reward"], "f2": ev["f2"], "f3": ev["f3"],
                          "total_reward": ev["total_reward"]}
        if self.events is None:
            self.events = EventBook(self.inst, rate=self.event_rate, seed=self.event_seed,
                                    start=max(plan.start_time, now_s(self)), lag=self.decision_lag)
            self.est_cut = self.events.start
            self.believed = list(self.events.model.durations)  # the instance's: what the robots plan with
            if self.estimate and self.est_durations:
                self.estimator = GapEstimator(self.inst.psi, self.believed, rate=self.event_rate,
                                              strength=self.est_strength, threshold=self.est_threshold)
                self.gap_last = np.full(self.inst.n, self.events.start)
            elif self.estimate:
                self.estimator = ArrivalEstimator(self.inst.psi, self.est_strength, self.est_threshold)

    # ------------------------------------------------------------------ online estimation (4.7)
    def on_set_parameters(self, params):
        """``true_psi``: change the true arrival probabilities of the simulated events mid-run."""
        from rcl_interfaces.msg import SetParametersResult

        for prm in params:
            if prm.name in ("true_psi", "true_duration_scale"):
                try:
                    (self.set_true_arrivals if prm.name == "true_psi" else self.set_true_durations)(list(prm.value))
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def set_true_arrivals(self, psi: list[float]) -> None:
        if self.inst is None or self.events is None:
            raise ValueError("true_psi: no Markov plan with events running yet")
        if len(psi) != self.inst.n or min(psi) < 0:
            raise ValueError(f"true_psi: expected {self.inst.n} values >= 0, got {len(psi)}")
        self.events.set_true_arrivals(np.asarray(psi, dtype=float))
        self.get_logger().info(f"true arrival probabilities changed at t={now_s(self):g}")

    def set_true_durations(self, scale: list[float]) -> None:
        if self.inst is None or self.events is None:
            raise ValueError("true_duration_scale: no Markov plan with events running yet")
        if len(scale) != self.inst.n or min(scale) <= 0:
            raise ValueError(f"true_duration_scale: expected {self.inst.n} values > 0, got {len(scale)}")
        self.events.set_true_durations(np.asarray(scale, dtype=float))
        self.get_logger().info(f"true event durations scaled at t={now_s(self):g}")

    def update_estimate(self, now: float, vert: np.ndarray, arr: np.ndarray) -> None:
        """Feed events whose windows have closed to the estimator (``vert``, ``arr``: every visit so far,
        as positions and arrival times); publish psi and duration scales when they moved."""
        if self.estimator is None or self.events is None:
            return
        cut = now - self.decision_lag - self.events.max_duration
        if cut <= self.est_cut:
            return
        if isinstance(self.estimator, GapEstimator):
            ev = self.events
            lo = float(self.gap_last.min())  # nothing older matters: keep the per-vertex work to the recent part
            recent = arr > lo
            va, aa = vert[recent], arr[recent]
            k0 = int(np.searchsorted(ev.times, lo, side="right"))  # event times are generated in order
            et, evv, hit = ev.times[k0:], ev.verts[k0:], ev.status[k0:] == 1
            for j in range(self.inst.n):
                g, n, self.gap_last[j] = closed_gaps(aa[va == j], et[hit & (evv == j)], self.gap_last[j], cut)
                self.estimator.add_gaps(j, g, n)
        else:
            exposure = visit_exposures(self.believed, vert, arr, self.est_cut, cut, self.event_rate)
            self.estimator.observe(self.events.detected_between(self.est_cut, cut), exposure)
        self.est_cut = cut
        if self.estimator.changed():
            est = self.estimator.published
            data: dict[str, Any] = {"psi": {str(self.inst.ids[k]): float(est[k]) for k in range(self.inst.n)}}
            if isinstance(self.estimator, GapEstimator):
                sc = self.estimator.published_scale
                data["duration_scale"] = {str(self.inst.ids[k]): float(sc[k]) for k in range(self.inst.n)}
            self.emit("params", now, **data)

    def on_visit(self, v: Visit) -> None:
        if self.inst is None or self.tracker is None:
            if len(self.early) >= 100_000:
                raise MessageError("visit: more than 100000 visits before the instance; dropped")
            self.early.append(v)
            return
        pos = self.inst.idx(v.vertex)  # raises (-> logged and dropped) on an unknown vertex
        self.tracker.add(pos, v.arrive, v.depart, v.robot, v.plan_id)
        self.live.visit(v.robot, v.arrive, v.depart)

    def on_status(self, st: Status) -> None:
        if st.event in ("stalled", "base_moving", "bad_odom", "base_goal_rejected"):  # motion:=base robots
            self.status_log.append({"event": st.event, "time": st.time, **st.data})
            return
        if st.event == "attack":
            self.attacks.append(self.parse_attack(st))
            return
        if st.event == "alive" and isinstance(st.data.get("robot"), int):
            self.live.follow([st.data["robot"]])
            if isinstance(st.data.get("agent"), dict) and self.inst is not None:
                self.adopt_entries(check_team_view({str(st.data["robot"]): st.data["agent"]}, self.inst.n,
                                                   "data.agent"))

    # ------------------------------------------------------------------ distributed local moves (4.7)
    def on_token(self, msg: Token) -> None:
        """Follow the robots' team views; after each adopted move report the team objective."""

        team = msg.payload.get("team")
        if team is not None and self.inst is not None:
            check_team_view(team, self.inst.n)  # MessageError before any count changes
        st = self.token_stats
        st["messages"] += 1
        st["rounds"] = max(st["rounds"], msg.round)
        if msg.op == "token" and msg.payload.get("done"):
            st["converged"] = True
        if isinstance(team, dict) and self.inst is not None:
            self.adopt_entries(team)

    def adopt_entries(self, team: dict[str, Any]) -> None:
        """Take the newer robot states of a team view; report the objective when the view changed
        and covers every vertex (mid-move, one robot's new state may arrive before the other's)."""
        from ..stochastic.api import evaluate_markov
        from ..stochastic.model import policy_from_entry

        if not self.team:
            return
        st = self.token_stats
        changed = False
        for rid, e in check_team_view(team, self.inst.n).items():
            r = int(rid)
            if r in self.team and int(e["v"]) > self.team[r][0]:
                self.team[r] = policy_from_entry(e, self.inst.n)
                changed = True
        covered = {v for _, p in self.team.values() for v in p.vertices}
        if not changed or len(covered) < self.inst.n:
            return
        # the objective under the true parameters (the events' model, which a test may change)
        truth = self.events.model if self.events is not None else self.inst
        ev = evaluate_markov(truth, [p for _, p in self.team.values()])
        rec = {"time": now_s(self), "f": ev["expected_reward"], "f2": ev["f2"], "f3": ev["f3"],
               "messages": st["messages"], "round": st["rounds"],
               "partition": {str(r): [self.inst.ids[v] for v in p.vertices] for r, (_, p) in self.team.items()},
               "chains": {str(r): p.matrix.tolist() for r, (_, p) in self.team.items()}}  # over "partition"
        st["objective"].append(rec)
        self.emit("objective", rec["time"], **{k: v for k, v in rec.items() if k not in ("time", "chains")})

    # ------------------------------------------------------------------ attacks (chapter 5)
    def parse_attack(self, st: Status) -> dict[str, Any]:
        """attack-when(j, i) started at ``start``: validate the announcement (raises -> dropped)."""
        d = st.data
        if self.inst is None:
            raise MessageError("attack: announced before the instance is known")
        for key in ("vertex", "when", "start", "L", "phi", "psi", "rho"):
            if key not in d:
                raise MessageError(f"data.{key}: missing in attack announcement")
            if key not in ("vertex", "when") and (isinstance(d[key], bool) or not isinstance(d[key], (int, float))
                                                  or not np.isfinite(d[key]) or d[key] < 0):
                raise MessageError(f"data.{key}: expected a finite number >= 0, got {str(d[key])[:40]}")
        return {**d, "j": self.inst.idx(d["vertex"]), "i": self.inst.idx(d["when"]),
                "start": float(d["start"]), "L": float(d["L"])}

    def check_attacks(self, now: float) -> None:
        """Capture iff a robot reaches j in (start, start + L] (S(i, j) of thesis 5.2); else success."""
        from ..game.attacker import attack_outcome

        if not self.attacks or self.tracker is None:
            return
        visits = list(zip(self.tracker.vertex, self.tracker.arrive))
        for a in list(self.attacks):
            out = attack_outcome(visits, a["j"], a["i"], a["start"], a["L"], now=now - self.decision_lag)
            if not out.done:
                continue
            self.attacks.remove(a)
            captured = out.status == "captured"
            res = {k: v for k, v in a.items() if k not in ("i", "j")}
            res.update(outcome=out.status, end=out.t_end,
                       attacker_payoff=-a["psi"] if captured else a["phi"],
                       defender_payoff=a["rho"] if captured else -a["phi"])
            self.attack_results.append(res)
            self.get_logger().info(f"attack on {a['vertex']} at t={a['start']:g}: {out.status}")
            publish_json(self, self.det_pub, Detection(kind="attack", time=now, data=res))

    # ------------------------------------------------------------------ losing a robot
    def watch_plan(self, plan: Plan) -> None:
        from ..plans import evaluate_walk_plan

        now = now_s(self)
        self.live.set_plan(expected_gaps(self.inst, plan), max(now, plan.start_time))
        if plan.plan_id > 0:
            self.recovery = {"plan_id": plan.plan_id, "start_time": plan.start_time,
                             "robots": sorted(r.robot for r in plan.robots)}
            if plan.kind == "walks":
                pred = evaluate_walk_plan(self.inst, plan)
                self.recovery["predicted_max_latency"] = pred["max_latency"]
                self.recovery["predicted"] = pred["latency"]

    def emit(self, event: str, now: float, **data: Any) -> None:
        now = self.last_emit = max(now, self.last_emit)  # reported times never run backwards
        self.status_log.append({"event": event, "time": now, **data})
        publish_json(self, self.status_pub, Status(event=event, time=now, data=data))

    def recovery_stats(self, now: float) -> dict[str, Any] | None:
        """Steady-state latency after a re-plan: gaps that start once every robot can have joined
        (start time + graph diameter + one longest period), beside the plan's prediction."""
        if self.recovery is None or self.tracker is None or self.plan is None:
            return None
        rec = dict(self.recovery)
        gaps = expected_gaps(self.inst, self.plan)
        periods = [0.0]
        if self.plan.kind == "walks":
            from ..latency.walks import expand
            from ..plans import plan_to_walks

            periods = [expand(self.inst, w).period for w in plan_to_walks(self.inst, self.plan).values()]
        steady = rec["start_time"] + self.watch.diameter + max(periods + list(gaps.values()))
        st = self.tracker.stats(now, since=steady)
        arrive = np.asarray(self.tracker.arrive)
        vert = np.asarray(self.tracker.vertex, dtype=int)
        visited_after = np.zeros(self.inst.n, dtype=bool)
        visited_after[vert[arrive >= rec["start_time"]]] = True
        mx = st["max"]
        rec.update(steady_from=steady, observed_max_latency=_num(float(np.nanmax(mx))) if np.isfinite(mx).any()
                   else None, observed={str(self.inst.ids[k]): _num(mx[k]) for k in range(self.inst.n)},
                   every_vertex_visited_after=bool(visited_after.all()))
        return rec

    # ------------------------------------------------------------------ outputs
    def report(self, now: float) -> LatencyReport | None:
        if self.inst is None or self.tracker is None:
            return None
        st = self.tracker.stats(now, since=self.warmup)
        r = self.inst.r
        vs, viol = [], []
        for k in range(self.inst.n):
            mx, cur = st["max"][k], st["current"][k]
            cur_v = 0.0 if np.isnan(cur) else float(cur)
            vs.append(VertexLatency(vertex=self.inst.ids[k], constraint=_num(r[k]), current=cur_v,
                                    maximum=None if np.isnan(mx) else float(mx), visits=int(st["visits"][k])))
            if (not np.isnan(mx) and mx > r[k] + 1e-9) or (not np.isnan(cur) and cur > r[k] + 1e-9):
                viol.append(self.inst.ids[k])
        finite = st["max"][~np.isnan(st["max"])]
        return LatencyReport(time=now, vertices=vs, max_latency=float(finite.max()) if finite.size else None,
                             violations=viol)

    def on_tick(self) -> None:
        now = now_s(self)
        if self.plan is not None and self.heard < len(self.plan.robots):
            n = self.count_publishers(topics.VISITS)
            if n >= len(self.plan.robots):
                self.heard = n
                self.get_logger().info(f"monitor: hears {n} visit publishers")
        if self.change_at > 0 and now >= self.change_at and self.events is not None:
            self.change_at = 0.0  # once
            self.set_true_arrivals((self.inst.psi * self.change_psi).tolist())
            self.set_true_durations([self.change_duration] * self.inst.n)
        self.live.tick(now)
        if self.inst is not None:
            self.check_attacks(now)
        if self.stop_at > 0 and now >= self.stop_at and not self.final_sent:
            t_wall = time.monotonic()
            if self.at_end_since is None:
                self.at_end_since = t_wall
            if t_wall - self.at_end_since >= self.final_hold:
                self.final_sent = True
                self.last_report = -math.inf  # the final report goes out now
        if self.output_dir and self.live.settled(now):
            self.write_outputs(now)  # the clock stopped and every visit is in: the final state, on disk
        if now - self.last_report >= self.report_period:
            self.last_report = now
            if self.tracker is not None:
                self.fold_history(now)
            rep = self.report(now)
            if rep is not None:
                publish_json(self, self.lat_pub, rep)
                det = self.detections(now)
                if det is not None:
                    publish_json(self, self.det_pub, det)
                if self.output_dir:
                    self.write_outputs(now, rep)

    def detections(self, now: float) -> Detection | None:
        """Decide events from the visits so far; the running statistics beside the predicted f."""
        if self.events is None or self.tracker is None:
            return None
        vert, arr = np.asarray(self.tracker.vertex, dtype=int), np.asarray(self.tracker.arrive)
        self.events.advance(now, vert, arr)
        self.update_estimate(now, vert, arr)
        return Detection(kind="summary", time=now, data={**self.events.summary(), "predicted": self.predicted})

    def summary(self, now: float, rep: LatencyReport | None = None) -> dict[str, Any]:
        rep = rep or self.report(now)
        return {
            "time": now,
            "instance": self.inst.name if self.inst else None,
            "visits": len(self.tracker) if self.tracker else 0,
            "latency": rep.to_dict() if rep else None,
            "plan": self.plan.to_dict() if self.plan else None,
            "detections": self.detections(now).data if self.events is not None else None,
            "status": self.status_log,
            "attacks": self.attack_results,
            "distributed": self.token_stats,
            "recovery": self.recovery_stats(now),
            "liveness": self.live.summary(now),
            "plans": self.plans,
            "input": guard(self).summary(),
        }

    def write_outputs(self, now: float, rep: LatencyReport | None = None) -> None:
        out = Path(self.output_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(self.summary(now, rep), indent=1) + "\n")
        if self.tracker is not None and self.inst is not None:
            self.csv = self.csv or VisitCsv(out / "visits.csv", self.inst.ids)
            self.csv.write(self.tracker)

    def fold_history(self, now: float) -> None:
        """Bounded history for walk plans (Markov events and attacks read every visit): forget visits
        older than ``history`` sim s; their gaps stay in the tracker's statistics, rows go to visits.csv."""
        if self.history > 0 and self.plan is not None and self.plan.kind == "walks" and not self.attacks:
            rows = self.tracker.fold(now - self.history)
            if rows and self.output_dir:
                self.csv = self.csv or VisitCsv(Path(self.output_dir) / "visits.csv", self.inst.ids)
                self.csv.archive(rows)

    def on_shutdown(self) -> None:
        now = now_s(self)
        rep = self.report(now)
        if self.output_dir:
            self.write_outputs(now, rep)
        if rep is not None:
            msg = (f"monitor summary at t={now:g}: {len(self.tracker)} visits, max latency "
                   f"{rep.max_latency}, violations {rep.violations}")
            log_at_shutdown(self, msg)


def main(args: list[str] | None = None) -> int:
    return spin_node(MonitorNode, args, on_shutdown=lambda n: n.on_shutdown())


if __name__ == "__main__":
    raise SystemExit(main())
