"""Every strategy is registered, rejects bad parameters by name, and drops malformed messages."""

from __future__ import annotations

import numpy as np
import pytest
from graphs import graph

from persmon_planner.strategies import REACTIVE_ALGORITHMS, STRATEGIES, TeamMessage, make_strategy

KINDS = ("visit", "intention", "cbls_intention", "dtag_state", "dtap_state", "dtap_request", "dtap_bid")
BAD = ({}, {"vertex": -1}, {"vertex": 99}, {"vertex": "a"}, {"vertex": True}, {"vertex": 1, "time": "x"},
       {"vertex": 1, "bid": -3}, {"vertex": 1, "bid": float("nan")}, {"last": [1.0]}, {"last": "x"},
       {"last": [0.0, 0.0, 0.0, float("inf")]}, {"last": [0, 0, 0, 0], "goal": 17})


def square():
    return graph([(0, 1, 1), (1, 2, 1), (2, 3, 1), (3, 0, 1)])


def test_all_registered():
    assert sorted(STRATEGIES) == sorted(REACTIVE_ALGORITHMS)
    assert [n for n in REACTIVE_ALGORITHMS if STRATEGIES[n].global_knowledge] == ["hpcc"]


@pytest.mark.parametrize("name", REACTIVE_ALGORITHMS)
def test_malformed_messages_are_dropped(name, caplog):
    inst = square()
    s = make_strategy(name, inst, 0, [0, 1], {"start": [0, 2]}, np.random.default_rng(0))
    s.start(0, 0.0)
    before = s.last.copy()
    for kind in KINDS:
        for data in BAD:
            s.on_message(TeamMessage(1, 1.0, kind, dict(data)), 1.0)
    # only the well-formed visits among them ({"vertex": 1, "bid": ...}: a visit of 1 at the send time) count
    before[1] = 1.0
    assert np.array_equal(s.last, before)
    assert s.on_arrival(0, 2.0) in (1, 3)
    if name in ("sebs", "cbls", "dtag", "dtap"):
        assert "dropped a malformed" in caplog.text


@pytest.mark.parametrize("name,params,field", [
    ("gbs", {"G2": "big"}, "params.G2"), ("sebs", {"G1": 0}, "params.G1"),
    ("dtag", {"theta_idleness": float("nan")}, "params.theta_idleness"), ("dtap", {"hist": -1}, "params.hist"),
    ("msp", {"start": [0, 9]}, r"params.start\[1\]"), ("ahpa", {"start": "x"}, "params.start"),
])
def test_bad_params_name_the_field(name, params, field):
    with pytest.raises(ValueError, match=field):
        make_strategy(name, square(), 0, [0, 1], params, np.random.default_rng(0))


def test_dead_end_free_graph_required():
    directed = __import__("persmon_planner.instance", fromlist=["instance_from_dict"]).instance_from_dict(
        {"name": "sink", "directed": True, "vertices": [{"id": 0}, {"id": 1}],
         "edges": [{"source": 0, "target": 1, "length": 1}]})
    with pytest.raises(ValueError, match="no out-neighbour"):
        make_strategy("random", directed, 0, [0], {}, np.random.default_rng(0))
