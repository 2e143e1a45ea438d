"""A tiny ROS-free event loop for the strategy tests: robots on edges, messages through a CommModel.

Written for the tests (independent of the sim engine): each robot travels ``length_matrix[u, v]``
sim s per edge; at an arrival every message due by then is delivered first, then ``on_arrival``.
"""

from __future__ import annotations

import heapq

import numpy as np

from persmon_planner.strategies import CommModel, make_strategy, spread_starts


def run(inst, name, robots, horizon, *, seed=0, params=None, comm=None, attrition=(), starts=None):
    """Visits ``[(vertex, time, robot)]`` of ``robots`` robots running strategy ``name`` until ``horizon``."""
    params = dict(params or {})
    team = list(range(robots))
    starts = starts or spread_starts(inst, robots, seed)
    strat = {r: make_strategy(name, inst, r, team, params, np.random.default_rng([seed, r])) for r in team}
    comm = comm or CommModel()
    events = []  # (time, order, kind, robot, payload)
    order = 0
    for r in team:
        strat[r].start(starts[r], 0.0)
        heapq.heappush(events, (0.0, order, 1, r, starts[r]))
        order += 1
    for k, t in enumerate(attrition):
        heapq.heappush(events, (t, -1, 0, -1, k))
    visits, alive = [], set(team)
    pos = {r: inst.xy[starts[r]] for r in team}
    while events:
        t, _, kind, r, payload = heapq.heappop(events)
        if t > horizon:
            break
        if kind == 0:  # attrition: the lowest-id remaining robot stops
            if len(alive) > 1:
                alive.discard(min(alive))
                for q in alive:
                    strat[q].on_team_change(sorted(alive), t)
            continue
        if r not in alive:
            continue
        if kind == 2:  # a message delivery
            strat[r].on_message(payload, t)
            continue
        v = payload
        visits.append((v, t, r))
        pos[r] = inst.xy[v]
        if strat[r].global_knowledge:
            for q in alive - {r}:
                strat[q].on_visit_global(r, v, t)
        nxt = strat[r].on_arrival(v, t)
        assert nxt in inst.neighbours(v), (name, v, nxt)
        for msg in strat[r].outbox():
            assert msg.sender == r
            for q in alive - {r}:
                due = comm.deliver(msg, pos[r], pos[q])
                if due is not None:
                    heapq.heappush(events, (due, order, 2, q, msg))
                    order += 1
        heapq.heappush(events, (t + float(inst.length_matrix[v, nxt]), order, 1, r, nxt))
        order += 1
    return visits
