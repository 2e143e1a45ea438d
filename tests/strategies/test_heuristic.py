"""hcr and hpcc: hand-worked decisions (Almeida et al. 2004; the peer's algorithms.cpp)."""

from __future__ import annotations

import numpy as np
from graphs import graph, star

from persmon_planner.strategies import TeamMessage, make_strategy


def test_hcr_normalised_idleness_plus_nearness():
    inst = star((1, 2, 4))
    s = make_strategy("hcr", inst, 0, [0, 1], {}, np.random.default_rng(0))
    s.start(0, 0.0)
    s.on_arrival(3, 2.0)
    s.on_arrival(2, 4.0)
    s.on_arrival(1, 8.0)
    # at t = 10 from the centre: own idleness 1: 2, 2: 6, 3: 8; d_max = 4
    # scores 1: (4-1)/4 + 2/8 = 1.0; 2: (4-2)/4 + 6/8 = 1.25; 3: 0 + 1 = 1.0
    s.on_message(TeamMessage(1, 9.0, "visit", {"vertex": 2, "time": 9.0}), 9.0)  # not its own: ignored
    assert s.on_arrival(0, 10.0) == 2


def test_hcr_equal_lengths_is_cr():
    inst = star((3, 3, 3))
    s = make_strategy("hcr", inst, 0, [0], {}, np.random.default_rng(0))
    s.start(0, 0.0)
    s.on_arrival(1, 1.0)
    s.on_arrival(3, 2.0)
    assert s.on_arrival(0, 5.0) == 2


def square_with_tail():
    # 0-1-2-3-0 unit square, 4 hangs off 2
    return graph([(0, 1, 1), (1, 2, 1), (2, 3, 1), (3, 0, 1), (2, 4, 1)])


def test_hpcc_goal_and_idleness_weighted_path():
    inst = square_with_tail()
    s = make_strategy("hpcc", inst, 0, [0, 1], {}, np.random.default_rng(0))
    assert s.global_knowledge
    s.start(0, 0.0)
    for v, t in ((1, 9.0), (3, 5.0), (4, 2.0)):   # the caller's ground truth of robot 1's visits
        s.on_visit_global(1, v, t)
    # at t = 10 at vertex 0: idleness 1: 1, 2: 10, 3: 5, 4: 8; distances 1, 2, 1, 3 (d_max 3)
    # scores 1: 2/3 + 0.1, 2: 1/3 + 1, 3: 2/3 + 0.5, 4: 0 + 0.8 -> goal 2
    # edge costs (10 - idl(w)) / 10 (all lengths equal): via 1: 0.9 + 0, via 3: 0.5 + 0 -> via 3
    assert s.on_arrival(0, 10.0) == 3
    assert s.goal_vertex == 2
    s.on_visit_global(1, 2, 10.5)   # the goal is visited meanwhile: hpcc keeps its path all the same
    assert s.on_arrival(3, 11.0) == 2
    nxt = s.on_arrival(2, 12.0)     # at the goal: a new decision
    assert nxt in inst.neighbours(2)


def test_hpcc_ties_by_rng():
    inst = star((1, 1, 1))
    picks = {make_strategy("hpcc", inst, 0, [0], {}, np.random.default_rng(k)).on_arrival(0, 0.0) for k in range(30)}
    assert picks == {1, 2, 3}
