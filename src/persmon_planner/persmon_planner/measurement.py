"""What the monitor measures besides latencies and detections, without ROS: the team view from tokens and
heartbeats (thesis 4.7), the latency report, and the steady state after a re-plan.

The monitor node (``nodes/monitor_node.py``) only routes messages to these and to
:class:`~persmon_planner.monitoring.LatencyTracker`, :class:`~persmon_planner.monitoring.RobotWatch` and
:class:`~persmon_planner.detections.DetectionLedger`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from persmon_msgs_json import LatencyReport, VertexLatency

from .monitoring import LatencyTracker, expected_gaps


def num(x: float | None) -> float | None:
    """A finite float, or None (JSON has no NaN or infinity)."""
    return None if x is None or not np.isfinite(x) else float(x)


class TeamView:
    """The robots' agreed chains as their tokens and heartbeats tell them (versions per robot), and
    the team objective after each adopted move (f, f2, f3 of eq. 4.3 and chapter 4.8, under
    ``model``: the instance, or the latest published estimates)."""

    def __init__(self) -> None:
        self.team: dict[int, tuple[int, Any]] = {}  # robot -> (version, MarkovPolicy)
        self.stats: dict[str, Any] = {"messages": 0, "rounds": 0, "converged": False, "objective": []}

    def start(self, inst, plan) -> None:
        """The plan's chains, version 0 of every robot."""
        from .plans import plan_to_chains
        from .stochastic.api import MarkovPolicy

        self.team = {rid: (0, MarkovPolicy(v, P)) for rid, (v, P) in plan_to_chains(inst, plan).items()}
        self.stats.update(converged=False)

    def on_token(self, op: str, rnd: int, payload: dict[str, Any], n: int) -> dict[str, Any] | None:
        """Count a token message (checked first: MessageError before any count changes); adopt its view."""
        from .stochastic.model import check_team_view

        team = payload.get("team")
        if team is not None:
            check_team_view(team, n)
        st = self.stats
        st["messages"] += 1
        st["rounds"] = max(st["rounds"], rnd)
        if op == "token" and payload.get("done"):
            st["converged"] = True
        return team if isinstance(team, dict) else None

    def adopt(self, team: dict[str, Any], model, now: float) -> dict[str, Any] | None:
        """Take the newer robot states of a team view; when the view changed and covers every vertex
        (mid-move one robot's new state may arrive before the other's), the objective record."""
        from .stochastic.api import evaluate_markov
        from .stochastic.model import check_team_view, policy_from_entry

        if not self.team:
            return None
        n = model.n
        changed = False
        for rid, e in check_team_view(team, n).items():
            r = int(rid)
            if r in self.team and int(e["v"]) > self.team[r][0]:
                self.team[r] = policy_from_entry(e, n)
                changed = True
        covered = {v for _, p in self.team.values() for v in p.vertices}
        if not changed or len(covered) < n:
            return None
        ev = evaluate_markov(model, [p for _, p in self.team.values()])
        st = self.stats
        rec = {"time": now, "f": ev["expected_reward"], "f2": ev["f2"], "f3": ev["f3"], "messages": st["messages"],
               "round": st["rounds"],
               "partition": {str(r): [model.ids[v] for v in p.vertices] for r, (_, p) in self.team.items()},
               "chains": {str(r): p.matrix.tolist() for r, (_, p) in self.team.items()}}  # over "partition"
        st["objective"].append(rec)
        return rec


def latency_report(inst, tracker: LatencyTracker, now: float, warmup: float = 0.0) -> LatencyReport:
    """Current and maximum latency per vertex (gaps starting after ``warmup``) beside r(v), violations."""
    st = tracker.stats(now, since=warmup)
    r = inst.r
    vs, viol = [], []
    for k in range(inst.n):
        mx, cur = st["max"][k], st["current"][k]
        vs.append(VertexLatency(vertex=inst.ids[k], constraint=num(r[k]), current=0.0 if np.isnan(cur) else float(cur),
                                maximum=None if np.isnan(mx) else float(mx), visits=int(st["visits"][k])))
        if (not np.isnan(mx) and mx > r[k] + 1e-9) or (not np.isnan(cur) and cur > r[k] + 1e-9):
            viol.append(inst.ids[k])
    finite = st["max"][~np.isnan(st["max"])]
    return LatencyReport(time=now, vertices=vs, max_latency=float(finite.max()) if finite.size else None,
                         violations=viol)


def recovery_stats(inst, plan, tracker: LatencyTracker, recovery: dict[str, Any], diameter: float,
                   now: float) -> dict[str, Any]:
    """Steady-state latency after a re-plan: gaps that start once every robot can have joined (start
    time + graph diameter + one longest period), beside the plan's prediction."""
    rec = dict(recovery)
    gaps = expected_gaps(inst, plan)
    periods = [0.0]
    if plan.kind == "walks":
        from .latency.walks import expand
        from .plans import plan_to_walks

        periods = [expand(inst, w).period for w in plan_to_walks(inst, plan).values()]
    steady = rec["start_time"] + diameter + max(periods + list(gaps.values()))
    st = tracker.stats(now, since=steady)
    arrive = np.asarray(tracker.arrive)
    vert = np.asarray(tracker.vertex, dtype=int)
    visited_after = np.zeros(inst.n, dtype=bool)
    visited_after[vert[arrive >= rec["start_time"]]] = True
    mx = st["max"]
    rec.update(steady_from=steady, observed_max_latency=num(float(np.nanmax(mx))) if np.isfinite(mx).any() else None,
               observed={str(inst.ids[k]): num(mx[k]) for k in range(inst.n)},
               every_vertex_visited_after=bool(visited_after.all()))
    return rec


def predicted_objective(inst, plan) -> dict[str, float]:
    """f, f2, f3 and the total reward the library predicts for a Markov plan (eq. 4.3, chapter 4.8)."""
    from .plans import plan_to_chains
    from .stochastic.api import MarkovPolicy, evaluate_markov

    ev = evaluate_markov(inst, [MarkovPolicy(v, P) for v, P in plan_to_chains(inst, plan).values()])
    return {"f": ev["expected_reward"], "f2": ev["f2"], "f3": ev["f3"], "total_reward": ev["total_reward"]}


def recovery_record(inst, plan) -> dict[str, Any]:
    """What a re-plan (plan id > 0) is measured against: its robots and, for walks, the predicted latency."""
    from .plans import evaluate_walk_plan

    rec: dict[str, Any] = {"plan_id": plan.plan_id, "start_time": plan.start_time,
                           "robots": sorted(r.robot for r in plan.robots)}
    if plan.kind == "walks":
        pred = evaluate_walk_plan(inst, plan)
        rec.update(predicted_max_latency=pred["max_latency"], predicted=pred["latency"])
    return rec


def believed_instance(inst, data: dict[str, Any]):
    """``inst`` with the estimates of a ``params`` status (``psi``, ``duration_scale`` by vertex id);
    MessageError naming the field on a bad id or value."""
    import math

    from persmon_msgs_json import MessageError

    from .online import with_arrivals, with_duration_scales

    psi, scale = inst.psi.copy(), np.ones(inst.n)
    for key, arr in (("psi", psi), ("duration_scale", scale)):
        vals = data.get(key) or {}
        if not isinstance(vals, dict):
            raise MessageError(f"data.{key}: expected an object")
        for vid, x in vals.items():
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0 \
                    or (key == "duration_scale" and x == 0):
                raise MessageError(f"data.{key}.{vid}: expected a finite number >= 0 (> 0 for a scale)")
            arr[inst.idx(vid)] = float(x)
    return with_duration_scales(with_arrivals(inst, psi), scale)


class VisitFiles:
    """``visits.csv`` in ``output_dir`` ('' = none), append-only (visit_log.VisitLog: each accepted visit written
    once, flushed and fsynced at every :meth:`write`), and the tracker's bounded history: walk-plan visits older
    than ``history`` sim s (0 = keep all) are folded into its statistics (memory only: the file has them)."""

    def __init__(self, output_dir: str, history: float) -> None:
        self.output_dir, self.history = output_dir, float(history)
        self.log = None

    def open(self, resume: bool) -> None:
        from pathlib import Path

        from .visit_log import VisitLog

        if self.output_dir and self.log is None:
            self.log = VisitLog(Path(self.output_dir) / "visits.csv", resume=resume)

    def add(self, robot: int, vertex, arrive: float, depart: float, plan_id: int) -> None:
        if self.log is not None:
            self.log.add(robot, vertex, arrive, depart, plan_id)

    def fold(self, tracker: LatencyTracker, plan, now: float) -> None:
        if self.history > 0 and plan is not None and plan.kind == "walks":
            tracker.fold(now - self.history)

    def write(self) -> None:
        if self.log is not None:
            self.log.flush()


class EndHold:
    """The run's end (``stop_at`` sim s; 0 = none): :meth:`due` is True once, when simulated time has stood
    there for ``hold`` wall s (the last visits in), so the final report goes out while rclpy can publish.
    :meth:`touch` (a detection report received) restarts the hold once time is there: the reports come two
    hops after the visits (world, robot), and under CI load half of them once arrived after a final report
    sent 0.5 s after stop_at, so that report and summary.json disagreed."""

    def __init__(self, stop_at: float, hold: float) -> None:
        self.stop_at, self.hold = float(stop_at), float(hold)
        self.since: float | None = None  # steady time at which sim time first reached stop_at
        self.sent = False

    def due(self, now: float) -> bool:
        import time

        if self.stop_at <= 0 or now < self.stop_at or self.sent:
            return False
        t_wall = time.monotonic()
        self.since = t_wall if self.since is None else self.since
        self.sent = t_wall - self.since >= self.hold
        return self.sent

    def touch(self) -> None:
        """Something the final report counts arrived: wait ``hold`` wall s more (only once at ``stop_at``)."""
        import time

        if self.since is not None and not self.sent:
            self.since = time.monotonic()
