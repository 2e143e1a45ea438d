"""``--engine sim``: one experiment cell as a discrete-event simulation, with no processes and no messages.

It runs the pieces the ROS nodes run, in one process:

* plans: the planner node's calls (``plan_latency`` / ``plan_latency_robust`` with the cell's seed,
  ``plan_markov`` / ``regions``), turned into a ``Plan`` and back (``plans.walks_to_plan`` /
  ``plan_to_walks``), as the robots receive them;
* robot motion: ``persmon_robot.motion`` (``WalkMotion``, ``MarkovMotion`` seeded as the robot node
  seeds it, ``JoinedMotion`` after a re-plan) and, for ``motion: base``, ``persmon_robot.schedule``'s
  ``ScheduleKeeper`` (the robot node's schedule keeping) driving a base whose every goal is drawn by
  ``latency.robustness.base_traversal``, the draw ``base_sim`` makes, from the base's seed
  (``seed * 100 + k``, as ``scenario.patrol_nodes`` seeds it);
* reactive strategies: ``persmon_planner.strategies`` decisions on arrival, their messages through
  ``strategies.comm.CommModel`` (loss, delay, range) in an event queue;
* attrition: the lowest-id robot left stops at each time; walk plans lose it as the monitor does
  (``monitoring.RobotWatch`` timeout, the monitor's ``replan_delay`` of 5 sim s) and re-plan with
  Algorithm 3 (the planner node's ``replan_algorithm``), the robots joining by ``JoinedMotion``;
  reactive teams are told at once (``on_team_change``);
* measurement: the visits go through the same code as the monitor's (``experiment.metrics``).

``persmon_robot`` is imported lazily (its motion and schedule modules have no ROS imports): the
package is part of every install of persmon.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..instance.model import Instance
from .config import Cell

MONITOR_REPLAN_DELAY = 5.0  # monitor_node's replan_delay (sim s between declaring a loss and the re-plan's start)


@dataclass
class Run:
    """What a run produced: every visit (positions, times, robot), and run facts for the results row."""

    vertex: list[int] = field(default_factory=list)
    arrive: list[float] = field(default_factory=list)
    depart: list[float] = field(default_factory=list)
    robot: list[int] = field(default_factory=list)
    robots_lost: int = 0
    replans: int = 0
    reward: float | None = None
    f: float | None = None
    info: dict[str, Any] = field(default_factory=dict)
    plan: str | None = None  # a walk cell's first plan (JSON), kept by the sweep for its plan key

    def add(self, v: int, a: float, d: float, r: int) -> None:
        self.vertex.append(int(v))
        self.arrive.append(float(a))
        self.depart.append(float(d))
        self.robot.append(int(r))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        order = np.lexsort((np.asarray(self.robot), np.asarray(self.arrive)))
        return (np.asarray(self.vertex, dtype=int)[order], np.asarray(self.arrive, dtype=float)[order],
                np.asarray(self.depart, dtype=float)[order], np.asarray(self.robot, dtype=int)[order])


def noise_of(cell: Cell):
    from ..latency.robustness import NoiseModel

    return NoiseModel(cell["speed_cv"], cell["stop_rate"], cell["stop_mean"])


def walk_plan(inst: Instance, cell: Cell, given: str | None = None):
    """The first plan the planner node publishes for a walk cell (``persmon demo`` with ``--seed``);
    ``given``: the plan's JSON made earlier for the same :func:`config.plan_key` (the sweep keeps
    them in ``DIR/plans``: the TSP behind several planners runs for a wall-clock budget, so planning
    twice may give another tour of the same length)."""
    from persmon_msgs_json import Plan

    from ..plans import walks_to_plan

    if given:
        return Plan.from_json(given)

    alg, robots, seed = cell["algorithm"], int(cell["robots"]), int(cell["seed"])
    if cell["risk"]:
        from ..latency.robustness import plan_latency_robust

        rp = plan_latency_robust(inst, alg, noise_of(cell), cell["risk"], robots=robots, seed=0)
        walks = rp.walks
    else:
        from ..latency.planners import plan_latency

        walks = plan_latency(inst, alg, robots=robots, seed=seed).walks
    return walks_to_plan(inst, walks, info={"algorithm": alg}, plan_id=0, start_time=0.0)


def run_cell(inst: Instance, cell: Cell, plan: str | None = None) -> Run:
    kind = cell.kind
    if kind == "walks":
        return run_walks(inst, cell, plan)
    if kind == "markov":
        return run_markov(inst, cell)
    return run_reactive(inst, cell)


# ---------------------------------------------------------------------------------------------- walks
class _Base:
    """A walk robot driving a simulated base with schedule keeping (robot node + base_sim, kinematic)."""

    def __init__(self, inst: Instance, k: int, seed: int, noise, planned, start: float, motion) -> None:
        from persmon_robot.schedule import ScheduleKeeper, scheduled_position

        self.inst, self.k, self.noise = inst, k, noise
        self.rng = np.random.default_rng(seed * 100 + k)
        self.at: int | None = None  # vertex the base stands at
        self.frac = 0.0  # mid-edge: fraction of the edge (u -> w) still to go
        self.edge: tuple[int, int] | None = None
        tau = start - motion.start + motion.sched.phase
        u, w, f, left = scheduled_position(motion.sched, tau)
        hold = start + left if math.isfinite(left) else None
        if u == w:
            self.at = u
        else:
            self.edge, self.frac = (u, w), 1.0 - f
        span = float(np.max(inst.distance[np.isfinite(inst.distance)])) if inst.n > 1 else 1.0
        self.keeper = ScheduleKeeper(planned, start, arrival_radius=1e-6, stall_timeout=1e18,
                                     chunk=max(span, 1.0), hold_until=hold, report_slack=0.0)

    def next_visit(self):
        """Send the next goal at the keeper's departure and drive it; the visit on arrival (or None)."""
        from ..latency.robustness import base_traversal

        k = self.keeper
        due = k.due(k.leave_at)
        if due is None:
            return None
        tgt, dep = due
        q = tgt.vertex
        if self.at is not None:
            length = float(self.inst.distance[self.at, q])
        elif self.edge is not None and self.edge[1] == q:
            length = float(self.inst.distance[self.edge[0], q]) * self.frac
        else:  # mid-edge towards another vertex: not produced by a walk's first goal
            length = float(self.inst.distance[self.edge[1], q]) if self.edge else 0.0
        move, stops = base_traversal(self.noise, self.rng, length)
        t_arr = dep + move + sum(d for _, d in stops)
        self.at, self.edge = q, None
        return k.observe(t_arr, 0.0)


def run_walks(inst: Instance, cell: Cell, given: str | None = None) -> Run:
    from persmon_robot.motion import JoinedMotion, WalkMotion

    from ..latency.planners import plan_latency
    from ..monitoring import RobotWatch, expected_gaps
    from ..plans import plan_to_walks, walks_to_plan

    T = float(cell["duration"])
    plan = walk_plan(inst, cell, given)
    walks = plan_to_walks(inst, plan)
    run = Run(info={"robots_planned": len(walks)}, plan=plan.to_json())
    seed = int(cell["seed"])
    base = cell["motion"] == "base"
    noise = noise_of(cell)
    attrition = list(cell["attrition"])
    if base and attrition:
        raise ValueError("attrition: with motion: base and a walk plan the sim engine does not re-plan yet")
    if base:
        for k, w in sorted(walks.items()):
            mot = WalkMotion(inst, w, 0.0)

            def planned(t0: float, t1: float, mot=mot):
                from persmon_robot.schedule import Target

                b = mot.visits(t0, t1)
                return [Target(int(v), float(a), float(d), 0) for v, a, d in zip(b.vertex, b.arrive, b.depart)]

            rb = _Base(inst, k, seed, noise, planned, 0.0, mot)
            while True:
                v = rb.next_visit()
                if v is None or v.arrive >= T:
                    break
                run.add(v.vertex, v.arrive, v.depart, k)
        return run
    # ideal motion: segments per robot (start, motion), as the robot node keeps them
    segs: dict[int, list[tuple[float, Any]]] = {k: [(0.0, WalkMotion(inst, w, 0.0))] for k, w in walks.items()}
    stop: dict[int, float] = {}
    team = sorted(walks)
    finite = inst.distance[np.isfinite(inst.distance)]
    watch = RobotWatch(diameter=float(finite.max()) if finite.size else 0.0)
    watch.set_plan(expected_gaps(inst, plan), 0.0)
    plan_id = 0

    def visits_of(k: int, t0: float, t1: float):
        out = []
        sg = segs[k]
        for i, (s, mot) in enumerate(sg):
            e = sg[i + 1][0] if i + 1 < len(sg) else math.inf
            lo, hi = max(s, t0), min(e, t1, stop.get(k, math.inf))
            if hi <= lo:
                continue
            b = mot.visits(lo, hi)
            out += list(zip(b.vertex.tolist(), b.arrive.tolist(), b.depart.tolist()))
        return out

    t_now = 0.0
    for t_loss in attrition + [T]:
        if t_loss >= T:
            break
        alive = [r for r in team if r not in stop]
        victim = alive[0]
        stop[victim] = t_loss
        run.robots_lost += 1
        # the monitor: the victim's last visit accounts for it until its departure, then its timeout
        last = [d for _v, _a, d in visits_of(victim, 0.0, t_loss)]
        seen = max(last) if last else 0.0
        detect = max(seen, watch.since) + watch.limits.get(victim, 0.0)
        detect = max(detect, t_loss)
        start = detect + MONITOR_REPLAN_DELAY
        if start >= T:
            continue
        ids = [r for r in team if r not in stop]
        res = plan_latency(inst, "latency-walks", robots=len(ids), seed=seed, check=False)
        plan_id += 1
        plan = walks_to_plan(inst, res.walks, plan_id=plan_id, start_time=start, robot_ids=ids)
        new = plan_to_walks(inst, plan)
        for r in ids:
            sg = segs[r]
            cur = [m for s, m in sg if s <= start][-1]
            nxt = cur.visits(start, start + 10 * float(inst.distance.max()) + 1.0)
            w, a = int(nxt.vertex[0]), float(nxt.arrive[0])
            segs[r] = [x for x in sg if x[0] < a] + [(a, JoinedMotion(inst, w, a, walk=new[r], start=start))]
        watch.set_plan(expected_gaps(inst, plan), start)
        run.replans += 1
        t_now = start
    del t_now
    for k in team:
        for v, a, d in visits_of(k, 0.0, T):
            run.add(v, a, d, k)
    return run


# ---------------------------------------------------------------------------------------------- markov
def run_markov(inst: Instance, cell: Cell) -> Run:
    from persmon_robot.motion import MarkovMotion

    from ..plans import markov_to_plan, plan_to_chains
    from ..stochastic.api import MarkovPolicy, evaluate_markov, plan_markov

    robots, seed, T = int(cell["robots"]), int(cell["seed"]), float(cell["duration"])
    if cell["attrition"]:
        raise ValueError("attrition: the sim engine re-plans walk plans and reactive teams, not Markov chains yet")
    if cell["algorithm"] == "regions":
        from ..replan import region_policies

        pols = region_policies(inst, robots)
    else:
        pols = plan_markov(inst, robots, objective="random", algorithm=cell["algorithm"], seed=seed)
    plan = markov_to_plan(inst, pols, plan_id=0, start_time=0.0)
    chains = plan_to_chains(inst, plan)
    run = Run()
    for k, (vs, P) in sorted(chains.items()):
        mot = MarkovMotion(inst, vs, P, seed=(seed * 100 + k) * 1000 + plan.plan_id, start=0.0)
        b = mot.visits(0.0, T)
        for v, a, d in zip(b.vertex, b.arrive, b.depart):
            run.add(v, a, d, k)
    ev = evaluate_markov(inst, [MarkovPolicy(v, P) for v, P in chains.values()])
    run.f = float(ev["expected_reward"])
    run.reward = observed_reward(inst, run, seed, T)
    return run


def observed_reward(inst: Instance, run: Run, seed: int, T: float) -> float | None:
    """The observed reward rate over ``[0, T]``, the estimate of f the monitor reports (``detections``
    ``f_estimate``: phi of the detected events / (event rate x span), event rate 1 as the demo's):
    events of the instance's model (``stochastic.simulate.generate_events``, seeded) detected by the
    visits (``detect_events``: a visit within an event's duration)."""
    from ..stochastic.simulate import detect_events, generate_events

    times, verts, durs = generate_events(inst, np.random.default_rng([seed, 7919]), 0.0, T)
    if len(times) == 0:
        return None
    v, a, _d, _r = run.arrays()
    det, _dec = detect_events(times, verts, durs, [(v, a)])
    return float(inst.phi[verts[det]].sum() / T)


# ---------------------------------------------------------------------------------------------- reactive
def run_reactive(inst: Instance, cell: Cell) -> Run:
    """Reactive strategies: one ``reactive.ReactiveAgent`` per robot (strategy, comm model and inbox,
    seeded as the robot node seeds them: robot seed ``seed * 100 + k``, plan 0), the planner's start
    vertices (``spread_starts`` with the cell's seed), arrival events ``(time, robot)`` in a heap.
    A message sent at an arrival is received by every other robot at once (``receive``: the receiver's
    comm model drops it or queues it for ``time + comm_delay``) and delivered before the receiver's
    next decision (``arrive``).  ``hpcc`` hears every visit at once (``visit_global``).  Attrition: the
    lowest-id robot left stops; the others are told at that time (``team_change``; the robot node
    learns it from the monitor's ``robot_lost``, a timeout later)."""
    from ..reactive import ReactiveAgent
    from ..strategies import spread_starts

    robots, seed, T = int(cell["robots"]), int(cell["seed"]), float(cell["duration"])
    team = list(range(robots))
    base = cell["motion"] == "base"
    noise = noise_of(cell)
    xy = _positions(inst)
    L = inst.length_matrix
    starts = [int(v) for v in spread_starts(inst, robots, seed)]
    comm = {"comm_loss": cell["comm_loss"], "comm_delay": cell["comm_delay"], "comm_range": cell["comm_range"]}
    agents = {k: ReactiveAgent(inst, k, team, cell["algorithm"], {"start": list(starts)}, seed=seed * 100 + k,
                               plan_id=0, comm=comm) for k in team}
    brng = {k: np.random.default_rng(seed * 100 + k) for k in team}  # the bases' own streams (base_sim)
    glob = any(a.global_knowledge for a in agents.values())
    where: dict[int, tuple[int, int, float, float]] = {}  # robot -> (from, to, t_leave, t_arrive)
    events: list[tuple[float, int, int]] = []  # (time, robot, vertex)
    run = Run()
    alive = set(team)
    attr = list(cell["attrition"])

    def pos(k: int, t: float) -> np.ndarray:
        u, w, t0, t1 = where[k]
        if t1 <= t0 or t >= t1:
            return xy[w]
        f = max(0.0, (t - t0) / (t1 - t0))
        return (1 - f) * xy[u] + f * xy[w]

    def send(k: int, t: float) -> None:
        for msg in agents[k].outbox():
            for j in sorted(alive):
                if j != k:
                    agents[j].receive(msg, t, xy[where[k][1]], pos(j, t))

    def travel(k: int, u: int, w: int, t: float) -> float:
        length = float(L[u, w])
        if base:
            from ..latency.robustness import base_traversal

            move, stops = base_traversal(noise, brng[k], length)
            return t + move + sum(d for _, d in stops)
        return t + max(length, 1e-9)

    for k in team:
        where[k] = (starts[k], starts[k], 0.0, 0.0)
        agents[k].start(starts[k], 0.0)
        heapq.heappush(events, (0.0, k, starts[k]))
    while events:
        t, k, v = heapq.heappop(events)
        while attr and attr[0] <= t:  # attrition: the lowest-id robot left stops; the others go on
            ta = attr.pop(0)
            alive.discard(min(alive))
            run.robots_lost += 1
            for j in sorted(alive):
                agents[j].team_change(sorted(alive), ta)
        if t >= T:
            break
        if k not in alive:
            continue
        run.add(v, t, t, k)
        if glob:
            for j in sorted(alive):
                agents[j].visit_global(k, v, t)
        nxt = agents[k].arrive(v, t)
        t1 = travel(k, v, nxt, t)
        where[k] = (v, nxt, t, t1)
        send(k, t)
        heapq.heappush(events, (t1, k, nxt))
    return run


def _positions(inst: Instance) -> np.ndarray:
    """The vertex positions the robots and bases use (``persmon_robot.schedule.vertex_positions``)."""
    from persmon_robot.schedule import vertex_positions

    return vertex_positions(inst)[0]
