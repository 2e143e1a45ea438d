"""gbs, sebs, cbls: the Bayesian gains and decisions against the papers' formulas (Portugal & Rocha
2013, 2016) and the peer's algorithms.cpp, worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from graphs import graph, path, star

from persmon_planner.strategies import TeamMessage, make_strategy
from persmon_planner.strategies.bayesian import move_probability, state_probability


def test_move_probability_formula():
    G1, G2 = 0.1, 3.0
    assert move_probability(0.0, G1, G2) == pytest.approx(0.1)            # P(0) = G1
    assert move_probability(1.5, G1, G2) == pytest.approx(math.sqrt(0.1))  # G1 (1/G1)^(1/2)
    assert move_probability(3.0, G1, G2) == 1.0 and move_probability(7.0, G1, G2) == 1.0
    xs = np.linspace(0, 2.99, 50)
    ps = [move_probability(x, G1, G2) for x in xs]
    assert all(a < b for a, b in zip(ps, ps[1:]))                         # increasing below G2
    assert move_probability(2.999999, G1, G2) == pytest.approx(1.0, abs=1e-5)  # continuous at G2


def test_state_probability_formula():
    assert state_probability(0, 3) == 1.0
    assert state_probability(1, 2) == pytest.approx(2 / 3)     # 2^(2-1) / (2^2 - 1)
    assert state_probability(2, 3) == pytest.approx(2 / 7)     # 2^(3-2) / (2^3 - 1)
    assert state_probability(1, 4) == pytest.approx(8 / 15)


def _at(inst, name, visits, t, params=None, team=(0,)):
    s = make_strategy(name, inst, 0, list(team), params or {}, np.random.default_rng(0))
    s.start(0, 0.0)
    for v, tv in visits:
        s.on_message(TeamMessage(9 if 9 in team else team[-1], tv, "visit", {"vertex": v, "time": tv}), tv)
    return s


def test_gbs_gain_by_edge_and_saturation():
    inst = star((1, 2, 4))
    # team idleness at 10: leaf 1: 2, leaf 2: 6, leaf 3: 8 -> gains 2, 3, 2; with G2 = 3 leaf 2 saturates
    s = _at(inst, "gbs", [(3, 2.0), (2, 4.0), (1, 8.0)], 10.0, {"G1": 0.1, "G2": 3.0}, team=(0, 1))
    nb, p = s.probabilities(0, 10.0)
    assert nb == [1, 2, 3]
    assert p == pytest.approx([move_probability(2, 0.1, 3), 1.0, move_probability(2, 0.1, 3)])
    assert s.on_arrival(0, 10.0) == 2
    # edge_min: with edge_min = 4 every gain is idleness / 4 -> leaf 3 (8 / 4) wins over leaf 2 (6 / 4)
    s2 = _at(inst, "gbs", [(3, 2.0), (2, 4.0), (1, 8.0)], 10.0, {"G2": 100.0, "edge_min": 4.0}, team=(0, 1))
    assert s2.on_arrival(0, 10.0) == 3


def test_gbs_saturated_ties_go_to_the_rng():
    inst = star((1, 1, 1))
    picks = set()
    for k in range(30):
        s = make_strategy("gbs", inst, 0, [0], {"G2": 0.5}, np.random.default_rng(k))
        s.start(0, 0.0)
        picks.add(s.on_arrival(0, 10.0))   # all gains 10 >= G2: P = 1 for all three
    assert picks == {1, 2, 3}


def test_gbs_peer_table_for_its_maps():
    inst = graph([(0, 1, 1), (1, 2, 1)], name="grid")
    s = make_strategy("gbs", inst, 0, [0, 1, 2, 3], {}, np.random.default_rng(0))
    assert (s.G1, s.G2, s.edge_min) == (0.1, 11.15, 1.0)
    s = make_strategy("sebs", graph([(0, 1, 1)], name="cumberland"), 0, [0, 1], {}, np.random.default_rng(0))
    assert (s.G2, s.edge_min) == (100.4, 50.0)
    s = make_strategy("gbs", graph([(0, 1, 1)], name="other"), 0, [0], {"G2": 7}, np.random.default_rng(0))
    assert (s.G2, s.edge_min) == (7.0, 1.0)
    with pytest.raises(ValueError, match="params.G1"):
        make_strategy("gbs", inst, 0, [0], {"G1": 1.5}, np.random.default_rng(0))


def test_sebs_intentions_scale_the_probability():
    inst = star((1, 1, 1))
    s = _at(inst, "sebs", [(1, 4.0), (2, 4.0), (3, 6.0)], 10.0, {"G2": 100.0}, team=(0, 1, 2))
    # gains 6, 6, 4; robot 1 intends leaf 1 -> P(1) x 2^(3-1)/(2^3-1) = 4/7; leaf 2 wins
    s.on_message(TeamMessage(1, 9.0, "intention", {"vertex": 1}), 9.0)
    nb, p = s.probabilities(0, 10.0)
    g = lambda x: move_probability(x, 0.1, 100.0)  # noqa: E731
    assert p == pytest.approx([g(6) * 4 / 7, g(6), g(4)])
    assert s.on_arrival(0, 10.0) == 2
    assert [m.kind for m in s.outbox()] == ["visit", "intention"]
    # two robots intend leaf 2 as well: 2/7 < 4/7, and leaf 3 (gain 4) still loses to leaf 1?
    s.on_message(TeamMessage(1, 10.5, "intention", {"vertex": 2}), 10.5)
    s.on_message(TeamMessage(2, 10.5, "intention", {"vertex": 2}), 10.5)
    nb, p = s.probabilities(0, 11.0)
    assert p[1] == pytest.approx(g(7) * 2 / 7) and p[0] == pytest.approx(g(7))


def test_sebs_and_cbls_message_kinds_are_distinct():
    """The peer's SEBS_MSG_TYPE == CBLS_MSG_TYPE == 32; ours are different kinds, each ignores the other."""
    inst = star((1, 1))
    sebs = _at(inst, "sebs", [], 0.0, team=(0, 1))
    sebs.on_message(TeamMessage(1, 1.0, "cbls_intention", {"vertex": 1}), 1.0)
    assert sebs.intentions == {}
    cbls = _at(inst, "cbls", [], 0.0, team=(0, 1))
    cbls.on_message(TeamMessage(1, 1.0, "intention", {"vertex": 1}), 1.0)
    assert cbls.intentions == {}
    cbls.on_message(TeamMessage(1, 1.0, "cbls_intention", {"vertex": 1}), 1.0)
    assert cbls.intentions == {1: 1}
    assert sebs.intention_kind != cbls.intention_kind


def _cbls_path():
    inst = path(5)
    s = make_strategy("cbls", inst, 0, [0, 1], {}, np.random.default_rng(0))
    s.start(2, 0.0)
    for v, t in ((1, 2.0), (1, 3.0), (0, 4.0), (4, 1.0), (3, 6.0), (4, 9.0)):
        s.on_message(TeamMessage(1, t, "visit", {"vertex": v, "time": t}), t)
    return s


def test_cbls_lookahead_prior_posterior_and_entropy():
    s = _cbls_path()
    s.now = 10.0
    s.record_visit(0, 2, 10.0)
    # average idleness at 10 (closed intervals and the open one): a0 = (4+6)/2 = 5, a1 = (2+1+7)/3,
    # a2 = (10+0)/2 = 5, a3 = (6+4)/2 = 5, a4 = (1+8+1)/3
    a = s.avg_idleness(10.0)
    assert a == pytest.approx([5, 10 / 3, 5, 5, 10 / 3])
    cands, post = s.posterior(2, 10.0)
    prior1 = 0.75 * 10 / 3 + 0.25 * max(5, 5)       # lookahead: max over 1's neighbours 0, 2
    prior3 = 0.75 * 5 + 0.25 * max(5, 10 / 3)       # 3's neighbours 2, 4
    lik = 1 / 8                                      # 8 arcs, all weights 1
    assert cands == [1, 3]
    assert post == pytest.approx([prior1 / (prior1 + prior3) * lik, prior3 / (prior1 + prior3) * lik])
    s.own_last[2] = s.last[2] = 0.0  # undo the manual visit: let on_arrival record it
    s.count[2] -= 1
    s.idl_sum[2] -= 10.0
    assert s.on_arrival(2, 10.0) == 3
    q = np.array([prior1, prior3]) / (prior1 + prior3)
    assert s.entropy == pytest.approx(-(q * np.log2(q)).sum())


def test_cbls_claimed_neighbours_are_not_candidates():
    s = _cbls_path()
    s.on_message(TeamMessage(1, 9.5, "cbls_intention", {"vertex": 3}), 9.5)
    assert s.on_arrival(2, 10.0) == 1
    s.on_message(TeamMessage(1, 9.6, "cbls_intention", {"vertex": 1}), 9.6)  # robot 1 changed its mind
    cands, _ = s.posterior(2, 10.0)
    assert cands == [3]


def test_cbls_learning_counts_decide_idleness_breaks_ties():
    """Reward the least visited (per degree), punish the most visited - the peer's condition is always
    true, so there idleness alone decides; this case tells the two apart."""
    inst = path(5)
    s = make_strategy("cbls", inst, 0, [0], {}, np.random.default_rng(0))
    s.start(2, 0.0)
    s.prev, s.prev_cands, s.entropy = 2, [1, 3], 0.25
    s.count[:] = [0, 1, 0, 3, 0]          # per degree 0.5 and 1.5: reward 1, punish 3
    s.last[:] = [0, 9.0, 0, 2.0, 0]       # at 10: idleness of 1 is 1, of 3 is 8 (the peer would reward 3)
    s.learn(10.0)
    assert s.hist[(2, 1)] == pytest.approx(1.75) and s.hist[(2, 3)] == 0.5  # 1 - 0.75, clamped to 0.5
    for _ in range(10):
        s.learn(10.0)
    assert s.hist[(2, 1)] == 2.0 and s.hist[(2, 3)] == 0.5   # clamped to [0.5, 2]
    assert s.likelihood(2, 1) == pytest.approx(2.0 / (6 + 2.0 + 0.5))
    # equal counts: idleness decides (reward the most idle, punish the least idle)
    s2 = make_strategy("cbls", inst, 0, [0], {}, np.random.default_rng(0))
    s2.start(2, 0.0)
    s2.prev, s2.prev_cands, s2.entropy = 2, [1, 3], 0.0
    s2.count[:] = [0, 2, 0, 2, 0]
    s2.last[:] = [0, 9.0, 0, 2.0, 0]
    s2.learn(10.0)
    assert s2.hist[(2, 3)] == 2.0 and s2.hist[(2, 1)] == 0.5


def test_cbls_tie_goes_to_the_shortest_edge():
    inst = star((3, 1, 2))
    s = make_strategy("cbls", inst, 0, [0], {}, np.random.default_rng(0))
    s.start(0, 0.0)
    assert s.on_arrival(0, 0.0) == 2   # all priors uniform, likelihoods equal: leaf 2 has the shortest edge
