"""persmon_planner.reactive: one robot's strategy, comm model and inbox, without ROS (what the robot node
and the sim engine share): what is delivered when, what is dropped, moves along edges."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.instance import instance_from_dict
from persmon_planner.reactive import IdealReactive, ReactiveAgent
from persmon_planner.strategies import TeamMessage


def ring(n: int = 6, length: float = 2.0):
    return instance_from_dict({"name": "ring", "vertices": [{"id": i, "x": np.cos(2 * np.pi * i / n),
                                                             "y": np.sin(2 * np.pi * i / n)} for i in range(n)],
                               "edges": [{"source": i, "target": (i + 1) % n, "length": length}
                                         for i in range(n)]})


def visit(sender: int, v: int, t: float) -> TeamMessage:
    return TeamMessage(sender=sender, time=t, kind="visit", data={"vertex": v, "time": t})


def test_delivery_waits_for_comm_delay_and_never_precedes_receipt():
    a = ReactiveAgent(ring(), 0, [0, 1], "hcr", {}, seed=1, comm={"comm_delay": 5.0})
    a.start(0, 0.0)
    assert a.receive(visit(1, 3, 1.0), now=1.5)  # due at 1 + 5 = 6
    assert a.receive(visit(1, 4, 2.0), now=9.0)  # due at 7, but heard only at 9
    assert not a.receive(visit(0, 2, 1.0), now=1.0)  # its own: ignored
    assert a.deliver_due(5.9) == 0 and a.strategy.last[3] == 0.0
    assert a.deliver_due(6.0) == 1 and a.strategy.last[3] == 1.0
    assert a.deliver_due(8.9) == 0 and a.deliver_due(9.0) == 1 and a.strategy.last[4] == 2.0
    assert a.stats() == {"received": 2, "dropped": 0, "delivered": 2, "queued": 0}


@pytest.mark.parametrize("loss, heard", [(1.0, 0), (0.0, 200)])
def test_loss_one_drops_all_zero_none(loss, heard):
    a = ReactiveAgent(ring(), 0, [0, 1], "cr", {}, seed=1, comm={"comm_loss": loss})
    a.start(0, 0.0)
    for k in range(200):
        a.receive(visit(1, k % 6, float(k)), now=float(k))
    assert a.deliver_due(1e9) == heard and a.dropped == 200 - heard


def test_loss_half_is_a_fair_coin_reproducible_from_the_seed():
    def kept(seed):
        a = ReactiveAgent(ring(), 0, [0, 1], "cr", {}, seed=seed, comm={"comm_loss": 0.5})
        return [a.receive(visit(1, 0, float(k)), now=float(k)) for k in range(2000)]

    k = kept(3)
    assert k == kept(3) and k != kept(4)
    assert abs(sum(k) - 1000) < 4 * np.sqrt(2000 * 0.25)  # binomial(2000, 1/2) within 4 sigma


def test_range_uses_the_sender_position_in_the_message():
    a = ReactiveAgent(ring(), 0, [0, 1], "cr", {}, seed=1, comm={"comm_range": 1.0})
    assert a.receive(visit(1, 0, 0.0), 0.0, sender_xy=(0.5, 0.0), receiver_xy=(0.0, 0.0))
    assert not a.receive(visit(1, 0, 0.0), 0.0, sender_xy=(2.0, 0.0), receiver_xy=(0.0, 0.0))
    assert a.receive(visit(1, 0, 0.0), 0.0)  # positions unknown: heard


def test_ideal_motion_moves_along_edges_and_reports_every_arrival():
    inst = ring()
    ideal = IdealReactive(ReactiveAgent(inst, 0, [0], "hcr", {}, seed=2), 2, 10.0)
    assert ideal.advance(9.99) == []
    arr = ideal.advance(30.0)
    assert arr[0] == (2, 10.0) and [t for _, t in arr] == pytest.approx(np.arange(10.0, 30.1, 2.0))
    for (u, _), (w, _) in zip(arr, arr[1:]):
        assert (w - u) % 6 in (1, 5)  # a neighbour on the ring
    out = ideal.agent.outbox()
    assert [m.kind for m in out].count("visit") == len(arr)  # one visit message per arrival
    x, y = ideal.position(31.0, inst.xy)  # half way to the next vertex
    nxt, last = ideal.next_vertex, arr[-1][0]
    assert (x, y) == pytest.approx(tuple((inst.xy[last] + inst.xy[nxt]) / 2))


def test_team_change_reaches_the_strategy_once():
    a = ReactiveAgent(ring(), 1, [0, 1, 2], "ahpa", {}, seed=1)
    a.start(1, 0.0)
    assert a.team_change([1, 2], 10.0) and a.strategy.team == (1, 2)
    assert not a.team_change([2, 1], 11.0)  # the same team again
