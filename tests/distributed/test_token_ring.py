"""The distributed local-move protocol (thesis 4.7, Algorithm 6; 4.9.3) on the in-memory network of netsim.

Everything is checked against independent computations: the team objective is recomputed from scratch with
``evaluate_markov`` on the policies the agents own, coverage is checked on those policies, and the views
every agent holds are compared with the owners' policies.
"""

from __future__ import annotations

import numpy as np
import pytest
from netsim import Network

from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.replan import random_walk
from persmon_planner.replan import regions as _regions
from persmon_planner.stochastic.api import evaluate_markov
from persmon_planner.stochastic.mixing import MIXING_FACTOR, mean_hitting_times
from persmon_planner.stochastic.model import MarkovPolicy
from persmon_planner.stochastic.multi import centralized_ascent
from persmon_planner.stochastic.objective import as_model
from persmon_robot.token_ring import LocalMoveAgent, classify_move

INSTANCE_SEED = 1
KEYS = {"random": "expected_reward", "adversarial-time": "f2", "adversarial-vertex": "f3"}


# --------------------------------------------------------------------------- cases
def regions(inst, m: int = 3) -> list[list[int]]:
    return _regions(inst, m)


@pytest.fixture(scope="module")
def inst():
    return random_stochastic_instance(20, seed=INSTANCE_SEED)


@pytest.fixture(scope="module")
def start_team(inst) -> dict[int, MarkovPolicy]:
    return {r: random_walk(inst, vs) for r, vs in enumerate(regions(inst))}


def make_net(inst, team, *, objective="random", moves=(1, 2), seed=0, chain_search=False, **net) -> Network:
    agents = {r: LocalMoveAgent(r, inst, team, objective=objective, moves=moves, seed=seed, chain_search=chain_search)
              for r in team}
    return Network(agents, seed=seed, **net)


def own_policies(net: Network) -> list[MarkovPolicy]:
    return [net.agents[r].policy for r in sorted(net.agents) if r not in net.dead]


def check_consistent(net: Network) -> None:
    """All live agents hold the same view, equal to the owners' own policies, and it partitions V."""
    live = [r for r in sorted(net.agents) if r not in net.dead]
    for a in net.live_agents():
        for r in live:
            assert a.versions[r] == net.agents[r].versions[r], (a.id, r)
            assert a.team[r].vertices == net.agents[r].policy.vertices, (a.id, r)
            np.testing.assert_array_equal(a.team[r].matrix, net.agents[r].policy.matrix)
    covered = sorted(v for r in live for v in net.agents[r].policy.vertices)
    assert covered == list(range(net.agents[live[0]].model.n))  # each vertex by exactly one robot


def committed_state(net: Network) -> dict[int, tuple[int, MarkovPolicy]]:
    """Each live robot's (version, policy) as decided: its own, or, if it is in doubt about a proposal its
    partner has already accepted, the half the partner committed it to."""
    out = {}
    for a in net.live_agents():
        ver, pol = a.versions[a.id], a.policy
        p = a.pending_proposal()
        if p is not None and p[1] not in net.dead and net.agents[p[1]].decision(p[0]) == "accept":
            ver, pol = p[3], p[2]
        out[a.id] = (ver, pol)
    return out


def check_atomic(net: Network) -> None:
    """After every event: the decided states partition V (no move is half applied), and a view holding the same
    version as the decided state holds the same policy (one state per version)."""
    dec = committed_state(net)
    covered = sorted(v for _ver, pol in dec.values() for v in pol.vertices)
    assert covered == list(range(net.agents[min(dec)].model.n)), net.now
    for a in net.live_agents():
        for r, (ver, pol) in dec.items():
            assert a.versions[r] <= ver, (net.now, a.id, r)
            if a.versions[r] == ver:
                assert a.team[r].vertices == pol.vertices, (net.now, a.id, r)
                np.testing.assert_array_equal(a.team[r].matrix, pol.matrix)


def check_moves_both_sides(net: Network) -> None:
    """Every move committed by a k was applied by its r (same proposal id), and vice versa."""
    by_k = {m["pid"] for a in net.agents.values() for m in a.stats["moves"] if m["role"] == "k"}
    by_r = {m["pid"] for a in net.agents.values() for m in a.stats["moves"] if m["role"] == "r"}
    assert by_k == by_r


def check_converged(net: Network) -> None:
    """Every live agent converged, their views agree and partition V, and every move was applied on both sides."""
    assert net.all_converged(), f"not converged by t = {net.now}"
    check_consistent(net)
    check_moves_both_sides(net)


def run_to_convergence(net: Network, until: float = 20000.0) -> float:
    net.start()
    return net.run(until, stop=lambda n: n.all_converged())


# --------------------------------------------------------------------------- the headline result
@pytest.fixture(scope="module")
def centralised(inst):
    """4.6.2 under the same rules as the robots: each robot patrols its start region (admissible patrol
    chains, stochastic.mixing), starting from the same random walks.  Without the patrol rule the ascent
    reaches f = 21.53 by chains absorbed at one vertex each (diagonal 1.0), which patrol nothing."""
    return centralized_ascent(as_model(inst), 3, "random", seed=0, vertex_sets=regions(inst), patrol=True)


def test_converges_close_to_centralised_ascent(inst, start_team, centralised):
    """4.9.3 setting (moves 1 and 2, partitions only), f objective, each holder also improving its own chain
    with Algorithm 5 (``chain_search``): within 5 % of the centralised ascent of 4.6.2, every chain an admissible
    patrol chain of its set (irreducible, within the mixing bound)."""
    net = make_net(inst, start_team, chain_search=True)
    end = run_to_convergence(net)
    check_converged(net)
    f_start = evaluate_markov(inst, list(start_team.values()))["expected_reward"]
    f_dist = evaluate_markov(inst, own_policies(net))["expected_reward"]
    moves = net.committed_moves()
    chains = sum(len(a.stats["chain_updates"]) for a in net.agents.values())
    rounds = max(a.stats["rounds"] for a in net.agents.values())
    print(f"\n[4.9.3] start f = {f_start:.4f}; distributed f = {f_dist:.4f} ({len(moves)} moves, {chains} chain "
          f"updates, {rounds} token rounds, {net.sent} messages, {end:.1f} s simulated); centralised 4.6.2 "
          f"f = {centralised.value:.4f} ({centralised.rounds} rounds); ratio {f_dist / centralised.value:.4f}; "
          f"partition {[a.policy.vertices for a in net.agents.values()]}")
    assert f_dist > f_start
    assert f_dist >= 0.95 * centralised.value
    model = as_model(inst)
    for p in own_policies(net):
        space = model.space(p.vertices)
        H = mean_hitting_times(space, p.matrix).max()
        assert H <= MIXING_FACTOR * mean_hitting_times(space, random_walk(inst, p.vertices).matrix).max() + 1e-6
        assert np.diag(p.matrix).max() < 0.999, np.diag(p.matrix)  # no near-absorbing stay (was 0.9998)
    # each agent's reported objective is the team f recomputed from scratch
    for a in net.agents.values():
        assert a.team_value() == pytest.approx(f_dist, rel=1e-9)
    for m in moves:
        assert m["objective_after"] > m["objective_before"]


def test_local_moves_alone_improve_monotonically(inst, start_team, centralised):
    """Only the 4.7.2 chains (no Algorithm 5): every move improves the team f, each from the state the previous
    one left; the final f is reported against the centralised ascent (it depends on the order of the moves)."""
    net = make_net(inst, start_team)
    end = run_to_convergence(net)
    check_converged(net)
    f_start = evaluate_markov(inst, list(start_team.values()))["expected_reward"]
    f_dist = evaluate_markov(inst, own_policies(net))["expected_reward"]
    moves = net.committed_moves()
    rounds = max(a.stats["rounds"] for a in net.agents.values())
    print(f"\n[moves only] start f = {f_start:.4f}; distributed f = {f_dist:.4f} ({len(moves)} moves, {rounds} "
          f"rounds, {net.sent} messages, {end:.1f} s simulated); ratio to centralised {f_dist / centralised.value:.4f}")
    assert f_dist > f_start and len(moves) > 0
    for m, nxt in zip(moves, moves[1:]):
        assert m["objective_after"] > m["objective_before"]
        assert nxt["objective_before"] == pytest.approx(m["objective_after"], rel=1e-9)
    assert moves[-1]["objective_after"] == pytest.approx(f_dist, rel=1e-9)


def test_every_switch_keeps_the_running_policies_a_partition(inst, start_team):
    """Without loss both robots of a move switch at the agreed time: what the robots run is always a partition."""
    seen = []

    def partition(net: Network) -> None:
        covered = sorted(v for r in sorted(net.running) for v in net.running[r].vertices)
        assert covered == list(range(inst.n)), net.now
        seen.append(net.now)

    net = make_net(inst, start_team, checks=[partition])
    run_to_convergence(net)
    net.run(net.now + 20.0)  # let the last switches happen
    assert all(applied == agreed for _r, agreed, applied in net.switch_log)
    assert len(net.switch_log) == 2 * len(net.committed_moves()) > 0
    for r, a in net.agents.items():
        assert net.running[r] is a.policy or net.running[r].vertices == a.policy.vertices


# --------------------------------------------------------------------------- determinism
def move_list(net: Network) -> list[tuple]:
    return [(m["pid"], m["r"], m["k"], m["move"], m["i"], m["j"], m["objective_after"]) for m in net.committed_moves()]


def test_same_seeds_same_moves_in_the_same_order(inst, start_team):
    runs = []
    for _ in range(2):
        net = make_net(inst, start_team, loss=0.1, dup=0.1, seed=7)
        run_to_convergence(net)
        runs.append((move_list(net), [a.stats["messages_sent"] for a in net.agents.values()], net.now))
    assert runs[0] == runs[1]
    assert len(runs[0][0]) > 0


# --------------------------------------------------------------------------- loss, duplication, death
def test_loss_and_duplication_no_deadlock_and_agreement(inst, start_team):
    net = make_net(inst, start_team, loss=0.2, dup=0.1, seed=11, checks=[check_atomic])
    f_start = evaluate_markov(inst, list(start_team.values()))["expected_reward"]
    end = run_to_convergence(net, until=5000.0)
    check_converged(net)
    f_end = evaluate_markov(inst, own_policies(net))["expected_reward"]
    assert f_end > f_start
    for m in net.committed_moves():
        assert m["objective_after"] > m["objective_before"]
    print(f"\n[loss 20 %, dup 10 %] f {f_start:.4f} -> {f_end:.4f}, {len(net.committed_moves())} moves, "
          f"{net.sent} messages, {end:.1f} s simulated, regenerations "
          f"{sum(a.stats['regenerations'] for a in net.agents.values())}")


def test_lost_accepts_are_learnt_from_the_state_broadcast(inst, start_team):
    """Drop every ``accept``: r must still apply each committed move (k's ``state`` tells it), never half of one."""
    net = make_net(inst, start_team, drop=lambda m, r: m.op == "accept", checks=[check_atomic])
    run_to_convergence(net, until=5000.0)
    check_converged(net)
    assert len(net.committed_moves()) > 0


def test_lost_proposals_are_aborted_and_change_nothing(inst, start_team):
    """Drop every ``propose`` until t = 40: r aborts, k records the abort, nothing changes; afterwards it proceeds."""
    net = make_net(inst, start_team, drop=lambda m, r: m.op == "propose" and net.now < 40.0)
    net.start()
    net.run(39.0)
    assert net.committed_moves() == []
    assert sum(a.stats["aborts_sent"] for a in net.agents.values()) > 0
    for r, a in net.agents.items():
        assert a.versions[r] == 0 and a.policy.vertices == start_team[r].vertices
    net.run(20000.0, stop=lambda n: n.all_converged())
    check_converged(net)
    assert len(net.committed_moves()) > 0


def test_holder_killed_token_regenerated(inst, start_team):
    """Robot 1 dies right after taking the token (its messages lost): robot 0 regenerates it within
    token_timeout (+ one tick) of the last activity, and after the heartbeat drops robot 1 the others converge."""
    state = {"t_kill": None}

    def kill_holder(net: Network, r: int, msg) -> None:
        if r == 1 and msg.op == "token" and msg.receiver == 1 and state["t_kill"] is None and net.now > 1.0:
            net.kill_after.add(1)
            state["t_kill"] = net.now

    net = make_net(inst, start_team, before_deliver=kill_holder)
    net.start()
    net.run(200.0, stop=lambda n: n.agents[0].stats["regenerations"] > 0)
    t_kill = state["t_kill"]
    assert t_kill is not None and 1 in net.dead
    token_timeout = net.agents[0].token_timeout
    assert net.agents[0].stats["regenerations"] == 1
    assert net.now <= t_kill + token_timeout + net.tick + 1.0
    turns = {r: net.agents[r].stats["turns"] for r in (0, 2)}
    # the heartbeat notices robot 1 later; then the survivors converge without it
    for r in (0, 2):
        net.at(net.now + 3.0, lambda t, a=net.agents[r]: a.set_alive({0, 2}, t), r)
    net.run(net.now + 5000.0, stop=lambda n: all(a.converged for a in n.live_agents()))
    assert all(a.converged for a in net.live_agents())
    assert sum(net.agents[r].stats["turns"] - turns[r] for r in (0, 2)) > 0
    for a in (net.agents[0], net.agents[2]):
        assert a.live() == [0, 2]
        assert a.versions == net.agents[0].versions and a.team[2].vertices == net.agents[2].policy.vertices
        # a survivor may have proposed to robot 1 before the heartbeat dropped it: it waits, blocked
        assert a.pending_proposal() is None or a.pending_proposal()[1] == 1
    f = evaluate_markov(inst, own_policies(net))["expected_reward"]
    assert net.agents[0].team_value() == pytest.approx(f, rel=1e-9)
    # the planner's answer to a lost robot, a new plan for the survivors, ends any doubt and they converge
    survivors = {r: net.agents[r].policy for r in (0, 2)}
    survivors[0] = random_walk(inst, sorted(survivors[0].vertices + net.agents[1].policy.vertices))
    for r in (0, 2):
        net.at(net.now + 1.0, lambda t, a=net.agents[r]: a.restart(t, survivors), r)
    net.run(net.now + 5000.0, stop=lambda n: n.all_converged())
    assert net.all_converged()
    covered = sorted(v for r in (0, 2) for v in net.agents[r].policy.vertices)
    assert covered == list(range(inst.n))


# --------------------------------------------------------------------------- objectives f, f2, f3
@pytest.mark.parametrize(("objective", "size"), [("random", 100.0), ("adversarial-time", 15.0),
                                                  ("adversarial-vertex", 10.0)])
def test_objectives(objective, size):
    """f, f2, f3.  On the 4.9.1 scale (size 100) edges (20 - 40) outlast the events (<= 20), so f2 and f3 are 0
    for every chain that moves and no move can improve them; a smaller square (shorter edges) is used for them."""
    key = KEYS[objective]
    inst = random_stochastic_instance(20, seed=INSTANCE_SEED, size=size)
    team = {r: random_walk(inst, vs) for r, vs in enumerate(regions(inst))}
    net = make_net(inst, team, objective=objective, seed=3)
    run_to_convergence(net)
    check_converged(net)
    before = evaluate_markov(inst, list(team.values()))[key]
    after = evaluate_markov(inst, own_policies(net))[key]
    moves = net.committed_moves()
    print(f"\n[{objective}, size {size:g}] {key}: {before:.4f} -> {after:.4f} in {len(moves)} moves")
    assert after > before and len(moves) > 0
    for a in net.agents.values():
        assert a.team_value() == pytest.approx(after, rel=1e-9)
    for m in moves:  # f3 is a minimum: a move raises the local minimum, the team's may stay
        assert m["objective_after"] >= m["objective_before"] - 1e-12
    assert moves[-1]["objective_after"] == pytest.approx(after, rel=1e-9)


def test_classify_move(inst, start_team):
    from persmon_planner.stochastic.local_moves import exchange_vertices, move_vertex, share_vertex

    pr, pk = start_team[0], start_team[1]
    done = set()
    for i in pr.vertices:
        for kind, res in ((1, move_vertex(inst, pr, pk, i)), (3, share_vertex(inst, pr, pk, i))):
            if res is not None:
                info = classify_move(pr, pk, *res)
                assert (info.kind, info.i, info.j) == (kind, i, None)
                done.add(kind)
        for j in pk.vertices:
            res = exchange_vertices(inst, pr, pk, i, j)
            if res is not None:
                info = classify_move(pr, pk, *res)
                assert (info.kind, info.i, info.j) == (2, i, j)
                done.add(2)
    assert done == {1, 2, 3}


def test_partner_dies_while_proposal_in_doubt(inst, start_team):
    """k (robot 1) dies on receiving a proposal: r stays in doubt (it cannot know), the token still circulates;
    once the heartbeat drops robot 1, r counts as blocked, keeps its state, and the survivors converge with
    equal views.  (A new plan, which the planner publishes when the monitor declares robot 1 lost, ends the
    doubt: see test_restart_with_a_new_plan.)"""
    state: dict = {}

    def kill_k(net: Network, r: int, msg) -> None:
        if r == 1 and msg.op == "propose" and "t" not in state:
            net.dead.add(1)
            state.update(t=net.now, r=msg.sender, pid=msg.payload["pid"])

    net = make_net(inst, start_team, before_deliver=kill_k)
    net.start()
    net.run(120.0)
    assert "t" in state
    r = net.agents[state["r"]]
    assert r.in_doubt() and r.pending_proposal()[0] == state["pid"]
    old_version, old_vertices = r.versions[r.id], list(r.policy.vertices)
    assert sum(a.stats["regenerations"] for a in net.live_agents()) >= 1  # aborts alone do not hold the token
    for s in (0, 2):
        net.at(net.now + 1.0, lambda t, a=net.agents[s]: a.set_alive({0, 2}, t), s)
    aborts = r.stats["aborts_sent"]
    net.run(net.now + 5000.0, stop=lambda n: all(a.converged for a in n.live_agents()))
    assert all(a.converged for a in net.live_agents())
    assert r.in_doubt() and r.pending_proposal()[0] == state["pid"]  # still waiting, never presumed either way
    assert r.versions[r.id] == old_version and r.policy.vertices == old_vertices
    assert state["pid"] not in {m["pid"] for a in net.agents.values() for m in a.stats["moves"]}
    span = net.now - state["t"]
    assert r.stats["aborts_sent"] - aborts <= span / r.token_timeout + 2  # asks again only every token_timeout
    a0, a2 = net.agents[0], net.agents[2]
    for s in (0, 2):
        assert a0.versions[s] == a2.versions[s] == net.agents[s].versions[s]
        assert a0.team[s].vertices == a2.team[s].vertices == net.agents[s].policy.vertices


def test_restart_with_a_new_plan(inst, start_team):
    """After convergence a new plan (restart with a team) runs the algorithm again, in a new generation."""
    net = make_net(inst, start_team)
    run_to_convergence(net)
    first = move_list(net)
    t0 = net.now
    for r, a in net.agents.items():  # the agents hear of the new plan at slightly different times
        net.at(t0 + 1.0 + 0.1 * r, lambda t, a=a: a.restart(t, team=start_team), r)
    net.run(t0 + 1.05)
    assert not net.agents[0].converged and net.agents[0].gen == 1
    net.run(t0 + 5000.0, stop=lambda n: n.all_converged() and all(a.gen == 1 for a in n.agents.values()))
    assert net.all_converged()
    check_consistent(net)
    second = [m for m in move_list(net) if m[0].startswith("1.")]
    assert len(second) > 0 and len(first) > 0
    f = evaluate_markov(inst, own_policies(net))["expected_reward"]
    assert net.agents[1].team_value() == pytest.approx(f, rel=1e-9)
    assert f > evaluate_markov(inst, list(start_team.values()))["expected_reward"]


def test_a_robot_that_missed_a_plan_joins_the_next_one_by_its_id(inst, start_team):
    """A robot cut off while plan 1 came and went sees only plan 2.  With the generation counted locally it
    ended at generation 1 against the others' 2 and the two sides ignored each other for good (the ring never
    converged: tools/netns_patrol.py --scenario partition); with the plan id as ``gen`` they agree."""
    def run(gen_of):
        net = make_net(inst, start_team)
        run_to_convergence(net)
        t0 = net.now
        for r, a in net.agents.items():
            if r != 2:  # plan 1 (the same chains) reaches robots 0 and 1 only
                net.at(t0 + 1.0, lambda t, a=a: a.restart(t, team=start_team, gen=gen_of(1)), r)
        for r, a in net.agents.items():  # plan 2 reaches everyone
            net.at(t0 + 50.0, lambda t, a=a: a.restart(t, team=start_team, gen=gen_of(2)), r)
        net.run(t0 + 5000.0, stop=lambda n: n.now > t0 + 50.0 and n.all_converged())
        return net

    counted = run(lambda plan_id: None)
    assert [a.gen for a in counted.agents.values()] == [2, 2, 1]
    assert not counted.all_converged()  # the bug: robot 2 alone in generation 1
    net = run(lambda plan_id: plan_id)
    assert [a.gen for a in net.agents.values()] == [2, 2, 2]
    check_converged(net)
    assert any(m["pid"].startswith("2.") for a in net.agents.values() for m in a.stats["moves"])


def test_randomised_scheme_converges(inst, start_team):
    """The randomised next-holder option (in the spirit of [34]) also terminates with consistent views."""
    agents = {r: LocalMoveAgent(r, inst, start_team, scheme="random", seed=5) for r in start_team}
    net = Network(agents, loss=0.1, seed=5)
    run_to_convergence(net)
    check_converged(net)
    holders = {rec[3] for rec in net.trace if rec[2] == "token" and rec[3] >= 0}
    assert holders == {0, 1, 2}


def test_malformed_messages_are_ignored(inst, start_team):
    from persmon_msgs_json.schemas import Token

    a = LocalMoveAgent(1, inst, start_team)
    a.start(0.0)
    bad = Token(op="propose", sender=0, receiver=1, payload={"gen": 0, "tok": [1, 0, 0]})  # no pid, no entries
    assert a.on_message(bad, 1.0) == []
    assert a.stats["bad_messages"] == 1 and a.versions == {0: 0, 1: 0, 2: 0}


def _process_agent(r: int) -> LocalMoveAgent:
    inst = random_stochastic_instance(20, seed=INSTANCE_SEED)
    team = {k: random_walk(inst, vs) for k, vs in enumerate(regions(inst))}
    return LocalMoveAgent(r, inst, team, token_timeout=5.0, reply_timeout=1.0, switch_delay=0.5)


def test_separate_processes(inst, start_team):
    """The same agents, one process each, JSON through a relay (like the topic), real clocks."""
    from netsim import run_processes

    res, wall = run_processes([0, 1, 2], _process_agent, limit=60.0)
    assert all(v["converged"] and not v["in_doubt"] for v in res.values()), res
    views = {r: {int(k): (vs, m) for k, (vs, m) in v["team"].items()} for r, v in res.items()}
    for r in (1, 2):
        assert views[r] == views[0] and res[r]["versions"] == res[0]["versions"]
    pols = [MarkovPolicy(*views[0][r]) for r in (0, 1, 2)]
    assert sorted(v for p in pols for v in p.vertices) == list(range(inst.n))
    by_k = {m["pid"] for v in res.values() for m in v["moves"] if m["role"] == "k"}
    by_r = {m["pid"] for v in res.values() for m in v["moves"] if m["role"] == "r"}
    assert by_k == by_r and by_k
    f = evaluate_markov(inst, pols)["expected_reward"]
    f_start = evaluate_markov(inst, list(start_team.values()))["expected_reward"]
    print(f"\n[processes] f {f_start:.4f} -> {f:.4f}, {len(by_k)} moves, "
          f"{sum(v['messages_sent'] for v in res.values())} messages, {max(v['rounds'] for v in res.values())} "
          f"rounds, {wall:.1f} s wall")
    assert f > f_start


def test_partner_wrongly_declared_dead_after_committing(inst, start_team):
    """k (robot 1) commits a proposal, then falls silent for 40 s (a stalled process: its accept, its state and
    its heartbeats are lost) and the others' heartbeat drops it; then it is heard again.  r must not presume
    "no" (k did commit): it stays in doubt, learns the decision when k is back, and the states still partition V
    after every event.  This is the CI failure of session 1 (a vertex in two robots' sets), reproduced without
    ROS."""
    state: dict = {}

    def mute_k(net: Network, r: int, msg) -> None:
        if r == 1 and msg.op == "propose" and "t" not in state:
            state.update(t=net.now, r=msg.sender, pid=msg.payload["pid"])

    net = make_net(inst, start_team, before_deliver=mute_k, checks=[check_atomic],
                   drop=lambda m, r: "t" in state and m.sender == 1 and net.now < state["t"] + 40.0)
    net.start()
    net.run(200.0, stop=lambda n: "t" in state)
    assert "t" in state and net.agents[1].decision(state["pid"]) == "accept"
    r = net.agents[state["r"]]
    for s in (0, 2):
        net.at(net.now + 2.0, lambda t, a=net.agents[s]: a.set_alive({0, 2}, t), s)
    net.run(state["t"] + 39.0)
    assert r.in_doubt() and r.pending_proposal()[0] == state["pid"]  # it cannot know, so it waits
    for s in (0, 2):
        net.at(state["t"] + 41.0, lambda t, a=net.agents[s]: a.set_alive({0, 1, 2}, t), s)
    net.run(net.now + 20000.0, stop=lambda n: n.all_converged())
    check_converged(net)
    assert state["pid"] in {m["pid"] for m in r.stats["moves"]}  # r applied its half of k's commit
