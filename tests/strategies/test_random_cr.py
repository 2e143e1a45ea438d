"""random and cr: hand-worked decisions on tiny graphs and the seeded tie-break."""

from __future__ import annotations

import numpy as np

from persmon_planner.instance import instance_from_dict
from persmon_planner.strategies import TeamMessage, make_strategy


def star():
    """Centre 0 with leaves 1, 2, 3 (unit edges)."""
    return instance_from_dict({"name": "star", "vertices": [{"id": i} for i in range(4)],
                               "edges": [{"source": 0, "target": k, "length": 1.0} for k in (1, 2, 3)]})


def test_random_uniform_over_neighbours():
    inst = star()
    s = make_strategy("random", inst, 0, [0], {}, np.random.default_rng(1))
    picks = [s.on_arrival(0, float(k)) for k in range(3000)]
    counts = np.bincount(picks, minlength=4)
    assert counts[0] == 0 and all(abs(c - 1000) < 4 * (3000 * (1 / 3) * (2 / 3)) ** 0.5 for c in counts[1:])
    again = make_strategy("random", inst, 0, [0], {}, np.random.default_rng(1))
    assert [again.on_arrival(0, float(k)) for k in range(50)] == picks[:50]


def test_cr_own_idleness_only():
    inst = star()
    s = make_strategy("cr", inst, 0, [0, 1], {}, np.random.default_rng(0))
    s.start(0, 0.0)
    # own visits: leaf 1 at 2, leaf 3 at 4 -> at time 6, own idleness 1: 4, 2: 6, 3: 2
    s.on_arrival(1, 2.0)
    s.on_arrival(3, 4.0)
    # a peer's visit of leaf 2 does not count for a conscientious agent
    s.on_message(TeamMessage(1, 5.0, "visit", {"vertex": 2, "time": 5.0}), 5.0)
    assert s.on_arrival(0, 6.0) == 2
    # ties among the maxima go to the rng: at the start every leaf ties
    firsts = {make_strategy("cr", inst, 0, [0], {}, np.random.default_rng(k)).on_arrival(0, 0.0) for k in range(40)}
    assert firsts == {1, 2, 3}
