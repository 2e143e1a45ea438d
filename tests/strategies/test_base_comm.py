"""The strategy base class (views, messages, registry, spread starts) and the comm model."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.instance import instance_from_dict
from persmon_planner.strategies import CommModel, TeamMessage, make_strategy, spread_starts
from persmon_planner.strategies.base import MessageError


def path_graph(n=4):
    return instance_from_dict({"name": f"path{n}", "vertices": [{"id": i, "x": float(i)} for i in range(n)],
                               "edges": [{"source": i, "target": i + 1, "length": 1.0} for i in range(n - 1)]})


def test_views_and_messages():
    inst = path_graph()
    s = make_strategy("cr", inst, 0, [0, 1], {}, np.random.default_rng(0))
    s.start(1, 0.0)
    assert s.on_arrival(1, 0.0) in (0, 2)
    out = s.outbox()
    assert out == [TeamMessage(0, 0.0, "visit", {"vertex": 1, "time": 0.0})] and s.outbox() == []
    s.on_message(TeamMessage(1, 2.0, "visit", {"vertex": 3, "time": 2.0}), 2.5)
    assert s.last[3] == 2.0 and s.own_last[3] == 0.0
    s.on_message(TeamMessage(1, 1.0, "visit", {"vertex": 3, "time": 1.0}), 2.6)  # older news
    assert s.last[3] == 2.0
    s.on_message(TeamMessage(1, 1.0, "visit", {"vertex": 9, "time": 1.0}), 2.6)  # malformed: dropped
    s.on_message(TeamMessage(1, 1.0, "visit", {"time": 1.0}), 2.6)
    assert s.visits_heard == 2  # the two well-formed ones (old news included)
    s.on_message(TeamMessage(0, 9.0, "visit", {"vertex": 2, "time": 9.0}), 9.0)  # own echo ignored
    assert s.last[2] == 0.0


def test_registry_errors():
    inst = path_graph()
    with pytest.raises(ValueError, match="algorithm: unknown reactive strategy 'nope'"):
        make_strategy("nope", inst, 0, [0], {}, np.random.default_rng(0))
    with pytest.raises(ValueError, match="team: robot 3"):
        make_strategy("cr", inst, 3, [0, 1], {}, np.random.default_rng(0))
    with pytest.raises(MessageError, match="time"):
        TeamMessage.from_dict({"sender": 1, "time": "x", "kind": "visit"})
    m = TeamMessage.from_dict({"sender": 1, "time": 2, "kind": "visit", "data": {"vertex": 0}})
    assert TeamMessage.from_dict(m.to_dict()) == m


def test_spread_starts_farthest_points():
    inst = path_graph(7)
    st = spread_starts(inst, 3, seed=0)
    assert len(set(st)) == 3
    first = st[0]
    # brute force: each next start maximises the distance to the chosen set (ties: lowest position)
    chosen = [first]
    D = inst.distance
    for _ in range(2):
        best = max((min(D[v, c] for c in chosen), -v) for v in range(7) if v not in chosen)
        chosen.append(-best[1])
    assert st == chosen
    assert spread_starts(inst, 9, seed=0)[7:] == st[:2] or len(spread_starts(inst, 9, seed=0)) == 9
    assert spread_starts(inst, 3, seed=0) == st  # reproducible
    with pytest.raises(ValueError, match="team_size"):
        spread_starts(inst, 0)


def test_comm_model():
    msg = TeamMessage(0, 10.0, "visit", {"vertex": 0, "time": 10.0})
    assert CommModel().deliver(msg) == 10.0
    assert CommModel(delay=2.5).deliver(msg) == 12.5
    ranged = CommModel(range=5.0)
    assert ranged.deliver(msg, (0, 0), (3, 4)) == 10.0
    assert ranged.deliver(msg, (0, 0), (3, 4.1)) is None
    assert CommModel(loss=1.0).deliver(msg) is None
    lossy = CommModel(loss=0.3, rng=np.random.default_rng(5))
    got = sum(lossy.deliver(msg) is None for _ in range(20000)) / 20000
    assert abs(got - 0.3) < 4 * (0.3 * 0.7 / 20000) ** 0.5  # binomial, 4 sigma
    a = [CommModel(loss=0.5, rng=np.random.default_rng(7)).deliver(msg) for _ in range(1)]
    b = [CommModel(loss=0.5, rng=np.random.default_rng(7)).deliver(msg) for _ in range(1)]
    assert a == b
    bad = (({"loss": 1.5}, "comm_loss"), ({"delay": -1}, "comm_delay"), ({"range": float("nan")}, "comm_range"))
    for kw, name in bad:
        with pytest.raises(ValueError, match=name):
            CommModel(**kw)
    assert CommModel.from_params({"comm_loss": 0.5, "comm_delay": 1, "comm_range": 3}).range == 3.0
