"""dtag and dtap: hand-worked utilities, and the SSI auction of dtap as Farinelli et al. 2017 and the
peer's SSIPatrolAgent.cpp / DTASSIPart_Agent.cpp describe it (requests, bids, hysteresis, partition bids)."""

from __future__ import annotations

import numpy as np
from graphs import graph, path

from persmon_planner.strategies import TeamMessage, make_strategy
from persmon_planner.strategies.dta import hop_matrix


def line(n):
    return graph([(i, i + 1, 1) for i in range(n - 1)], xy=[(i, 0) for i in range(n)])


def _visits(s, sender, pairs):
    for v, t in pairs:
        s.on_message(TeamMessage(sender, t, "visit", {"vertex": v, "time": t}), t)


def test_dtag_utility_idleness_cost_origin():
    inst = line(4)
    s = make_strategy("dtag", inst, 0, [0, 1], {}, np.random.default_rng(0))
    s.start(0, 0.0)
    _visits(s, 1, [(1, 19.0), (2, 10.0)])
    # at 20 from 0 (origin 0): U = idl - 0.75 d - 5 |x|: v1 1 - .75 - 5, v2 10 - 1.5 - 10, v3 20 - 2.25 - 15
    assert s.on_arrival(0, 20.0) == 1 and s.goal == 3
    out = s.outbox()
    assert [m.kind for m in out] == ["visit", "dtag_state"] and out[1].data["goal"] == 3
    assert s.on_arrival(1, 21.0) == 2   # en route: no new decision
    far = make_strategy("dtag", inst, 0, [0, 1], {"theta_distance_from_origin": -10.0}, np.random.default_rng(0))
    far.start(0, 0.0)
    _visits(far, 1, [(1, 19.0), (2, 10.0)])
    # v1 1 - .75 - 10 = -9.75, v2 10 - 1.5 - 20 = -11.5, v3 20 - 2.25 - 30 = -12.25
    assert far.on_arrival(0, 20.0) == 1 and far.goal == 1


def test_dtag_gossip_and_conflict_rule():
    inst = line(4)
    s = make_strategy("dtag", inst, 2, [0, 1, 2], {}, np.random.default_rng(0))
    s.start(0, 0.0)
    _visits(s, 1, [(1, 19.0), (2, 10.0)])
    assert s.on_arrival(0, 20.0) == 1 and s.goal == 3
    # robot 1 (lower id) heads for 3 too and tells its table: 3 counts as visited at its send time
    s.on_message(TeamMessage(1, 20.5, "dtag_state", {"last": [0, 0, 15.0, 0], "goal": 3}), 20.5)
    assert s.last[2] == 15.0 and s.last[1] == 19.0 and s.last[3] == 20.5 and s.goal is None  # later time wins
    s.on_arrival(1, 21.0)
    assert s.goal != 3
    # a higher-id robot's equal goal does not make a lower-id robot give up
    s0 = make_strategy("dtag", inst, 0, [0, 1], {}, np.random.default_rng(0))
    s0.start(0, 0.0)
    _visits(s0, 1, [(1, 19.0), (2, 10.0)])
    s0.on_arrival(0, 20.0)
    s0.on_message(TeamMessage(1, 20.5, "dtag_state", {"last": [0, 0, 0, 0], "goal": 3}), 20.5)
    assert s0.goal == 3
    s0.on_message(TeamMessage(1, 20.6, "dtag_state", {"last": [0, 0], "goal": 3}), 20.6)  # malformed: dropped
    assert s0.goal == 3


def test_hop_matrix_brute_force():
    inst = graph([(0, 1, 1), (1, 2, 1), (0, 2, 5), (2, 3, 1)])
    H = hop_matrix(inst)
    for i in range(4):
        for j in range(4):
            assert H[i, j] == len(inst.path(i, j)) - 1


def test_dtap_partition_bid_and_center():
    inst = path(6)
    s = make_strategy("dtap", inst, 0, [0, 1], {}, np.random.default_rng(0))
    s.start(0, 0.0)
    s.current = 0
    s.force_bid(4, 3.0)
    s.force_bid(5, 3.0)
    # center: among the current vertex 0 and the tasks {4, 5}, least total distance: 4 (1) ties 5 (1), 0 has 9
    D = inst.distance
    sums = {c: D[c, 4] + D[c, 5] for c in (0, 4, 5)}
    assert s.center == 4 and sums[4] == min(sums.values())
    assert s.bid(2) == D[2, 4] * (2 + 1) == 6.0
    s.goal = 2
    assert s.bid(2) == 0.0   # its goal: it goes there anyway


def test_dtap_request_answered_by_a_better_bidder_with_hysteresis():
    inst = path(6)
    r1 = make_strategy("dtap", inst, 1, [0, 1], {}, np.random.default_rng(0))
    r1.start(5, 0.0)
    r1.current = 5
    r1.on_message(TeamMessage(0, 1.0, "dtap_request", {"vertex": 4, "bid": 10.0}), 1.0)
    # robot 1 has no task: center = its vertex 5, bid d(4, 5) x 1 = 1 < 10 -> it holds 4 and says so
    assert r1.bids[4] == (1.0, 1)
    assert [(m.kind, m.data) for m in r1.outbox()] == [("dtap_bid", {"vertex": 4, "bid": 1.0})]
    lazy = make_strategy("dtap", inst, 1, [0, 1], {"hist": 1.5}, np.random.default_rng(0))
    lazy.start(5, 0.0)
    lazy.current = 5
    lazy.on_message(TeamMessage(0, 1.0, "dtap_request", {"vertex": 4, "bid": 2.0}), 1.0)
    # hysteresis: 2 >= (1 + 1.5) x 1 is false, so robot 0 keeps vertex 4 and nobody answers
    assert lazy.bids[4] == (2.0, 0) and lazy.outbox() == []


def _dtap_robot0():
    inst = path(6)
    s = make_strategy("dtap", inst, 0, [0, 1], {}, np.random.default_rng(0))
    s.start(0, 0.0)
    _visits(s, 1, [(1, 9.0), (2, 8.0)])
    return s


def test_dtap_pipelined_auction_and_losing_the_next_goal():
    s = _dtap_robot0()
    # at 10 from 0, U = idl - 2 x 6 hops: v1 1 - 12, v2 2 - 24, v3 10 - 36 ... -> goal 1 (bid d(1,0) x 1 = 1);
    # next goal from 1: v2 2 - 12, v3 10 - 24 -> 2, bid d(2, center 1) x (1 + 1) = 2
    assert s.on_arrival(0, 10.0) == 1
    assert (s.goal, s.pending) == (1, 2)
    kinds = [(m.kind, m.data.get("vertex"), m.data.get("bid")) for m in s.outbox()]
    assert kinds[:3] == [("visit", 0, None), ("dtap_request", 1, 1.0), ("dtap_request", 2, 2.0)]
    twin = _dtap_robot0()
    twin.on_arrival(0, 10.0)
    assert twin.on_arrival(1, 11.0) == 2          # nobody outbid it: the next goal stands
    # robot 1 answers with a better bid for 2 while robot 0 travels
    s.on_message(TeamMessage(1, 10.5, "dtap_bid", {"vertex": 2, "bid": 0.5}), 10.5)
    assert s.bids[2] == (0.5, 1)
    # at 11 from 1: ranked 2 (3 - 12), 0 (1 - 12), 3 (11 - 24); 2 is robot 1's (0.5 < its bid 2) -> 0
    assert s.on_arrival(1, 11.0) == 0


def test_dtap_greedy_exception_and_zero_bid_conflict():
    inst = graph([(0, k, 1) for k in range(1, 6)])   # star: centre 0, leaves 1..5
    for zero, want_leaf1 in ((False, True), (True, False)):
        s = make_strategy("dtap", inst, 0, [0, 1], {}, np.random.default_rng(0))
        s.start(0, 0.0)
        _visits(s, 1, [(k, 10.0) for k in (2, 3, 4, 5)])
        s.on_message(TeamMessage(1, 10.0, "dtap_bid", {"vertex": 1, "bid": 0.0 if zero else 0.1}), 10.0)
        # idleness at 10: [0, 10, 0, 0, 0, 0]; leaf 1 is adjacent and above mean + 2 std (9.1)
        nxt = s.on_arrival(0, 10.0)
        assert (nxt == 1) == want_leaf1


def test_dtap_team_change_drops_the_lost_robots_bids():
    s = _dtap_robot0()
    s.on_message(TeamMessage(1, 1.0, "dtap_bid", {"vertex": 3, "bid": 0.1}), 1.0)
    s.on_team_change([0], 2.0)
    assert 3 not in s.bids
