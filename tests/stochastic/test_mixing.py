"""Admissible patrol chains (stochastic.mixing): the hitting times against an independent computation, the
bound refusing near-absorbing and reducible chains everywhere chains are searched, and f of a sticky chain
against a simulation of the problem statement (f is right for such chains; the bound is a patrol rule)."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.replan import random_walk, regions
from persmon_planner.stochastic import objective as ob
from persmon_planner.stochastic.local_moves import try_pair
from persmon_planner.stochastic.mixing import (
    MIXING_FACTOR,
    check_patrol,
    is_admissible,
    mean_hitting_times,
    patrol_violation,
    random_walk_bound,
)
from persmon_planner.stochastic.model import MarkovPolicy
from persmon_planner.stochastic.multi import RobotObjective, centralized_ascent
from persmon_planner.stochastic.simulate import monte_carlo


@pytest.fixture(scope="module")
def inst():
    return random_stochastic_instance(20, seed=1)


@pytest.fixture(scope="module")
def sets(inst):
    return regions(inst, 3)


def expanded_hitting_times(lengths: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Independent reference: Lemma 4.3.4's unit-step chain (l - 1 dummy states per edge) and the fundamental
    matrix, m_ij = (Z_jj - Z_ij) / pi_j with Z = (I - Q + 1 pi)^-1 (steps = time units)."""
    k = len(P)
    states = k
    succ: list[list[tuple[int, float]]] = [[] for _ in range(k)]
    for i in range(k):
        for j in range(k):
            if P[i, j] <= 0:
                continue
            length = int(lengths[i, j]) if i != j else 1
            prev, p = i, P[i, j]
            for _ in range(length - 1):
                succ.append([])
                succ[prev].append((states, p))
                prev, p, states = states, 1.0, states + 1
            succ[prev].append((j, p))
    Q = np.zeros((states, states))
    for s, out in enumerate(succ):
        for t, p in out:
            Q[s, t] += p
    w, v = np.linalg.eig(Q.T)
    pi = np.real(v[:, np.argmin(np.abs(w - 1))])
    pi /= pi.sum()
    Z = np.linalg.inv(np.eye(states) - Q + np.outer(np.ones(states), pi))
    return ((np.diag(Z)[None, :] - Z) / pi[None, :])[:k, :k]


def test_hitting_times_match_the_expanded_chain(inst, sets):
    model = ob.as_model(inst)
    rng = np.random.default_rng(0)
    for vs in sets:
        space = model.space(vs)
        P = np.where(space.mask, rng.random((space.k, space.k)), 0.0)
        P /= P.sum(axis=1, keepdims=True)
        L = model.lengths[np.ix_(space.vs, space.vs)]
        np.testing.assert_allclose(mean_hitting_times(space, P), expanded_hitting_times(L, P), rtol=1e-8, atol=1e-8)


def test_the_bound_admits_walks_and_tours_and_refuses_stays(inst, sets):
    model = ob.as_model(inst)
    vs = sets[0]
    space = model.space(vs)
    rw = random_walk(inst, vs).matrix
    assert is_admissible(space, rw)
    assert random_walk_bound(space) == pytest.approx(MIXING_FACTOR * mean_hitting_times(space, rw).max())
    # a chain that stays with probability 0.9998 at its heaviest vertex (what the unconstrained search found)
    heavy = int(np.argmax(space.weight))
    sticky = rw.copy()
    sticky[heavy] *= 0.0002 / (1.0 - rw[heavy, heavy]) if rw[heavy, heavy] < 1 else 1.0
    sticky[heavy, heavy] = 0.9998
    sticky[heavy] /= sticky[heavy].sum()
    assert len(space.closed_classes(sticky)) == 1 and len(space.closed_classes(sticky)[0]) == space.k  # irreducible
    why = patrol_violation(space, sticky)
    assert why is not None and "mixing bound" in why
    with pytest.raises(ValueError, match="plan.matrix: worst mean first-passage time"):
        check_patrol(space, sticky, what="plan.matrix")
    # reducible on the set: absorbed at one vertex
    absorbed = rw.copy()
    absorbed[heavy] = 0.0
    absorbed[heavy, heavy] = 1.0
    assert "not irreducible" in patrol_violation(space, absorbed)
    # the search refuses both
    obj = RobotObjective(model, vs, [random_walk(inst, s) for s in sets[1:]], patrol=True)
    assert np.isfinite(obj(rw)) and obj(sticky) == -np.inf and obj(absorbed) == -np.inf
    assert np.isfinite(RobotObjective(model, vs, [random_walk(inst, s) for s in sets[1:]])(sticky))  # rule off


def test_local_moves_only_propose_admissible_chains(inst, sets):
    """try_pair from random walks, every ordered pair: each chain of a move it returns is admissible, and at
    least one pair has an improving move (so the check is not vacuous)."""
    model = ob.as_model(inst)
    team = [random_walk(inst, s) for s in sets]
    found = 0
    for r in range(3):
        for k in range(3):
            if r == k:
                continue
            new = try_pair(inst, team, r, k)
            if new is not None:
                found += 1
                assert all(is_admissible(model.space(p.vertices), p.matrix) for p in new)
    assert found > 0


def test_patrol_ascent_keeps_the_rule_and_costs_f(inst, sets):
    """4.6.2 with patrol=True on fixed regions: every chain admissible, f above the random walks, and below
    the unconstrained optimum that sits still (about 21.5 with chains absorbed at one vertex)."""
    model = ob.as_model(inst)
    res = centralized_ascent(model, 3, "random", seed=0, vertex_sets=sets, patrol=True, max_rounds=1,
                             max_evaluations=300)
    for p in res.policies:
        assert is_admissible(model.space(p.vertices), p.matrix)
    f_rw = ob.expected_reward(inst, [random_walk(inst, s) for s in sets])
    assert res.value > f_rw
    assert res.value == pytest.approx(ob.expected_reward(inst, res.policies), rel=1e-9)


def test_f_of_a_sticky_chain_matches_a_long_simulation(inst, sets):
    """f is the long-run reward: for a chain that stays 0.95 at every vertex (slow, but mixing within the
    window), the formula and a simulation of 4.2 over windows ~100 mixing times agree; the stickiness raises
    f here (edges long against event durations), which is why the search drifts to stays."""
    model = ob.as_model(inst)
    vs = sets[1]
    space = model.space(vs)
    rw = random_walk(inst, vs).matrix
    st = 0.95
    P = rw * (1 - st) / (1 - np.diag(rw))[:, None]
    np.fill_diagonal(P, st)
    pol = MarkovPolicy(vs, P)
    H = mean_hitting_times(space, P).max()
    f = ob.expected_reward(inst, [pol])
    mc = monte_carlo(inst, [pol], replicas=24, window=60 * H, burn_in=5 * H, events_per_vertex=300, seed=3)
    assert abs(mc.f - f) <= 4 * mc.f_se, (mc.f, mc.f_se, f)
    assert f > ob.expected_reward(inst, [random_walk(inst, vs)])


def test_dense_closed_classes_equal_scipys_strong_components():
    """``closed_classes_dense`` (the transitive closure used up to ``SMALL_CLOSURE`` vertices) against scipy's
    strongly connected components with the closed ones kept, on random sparse digraphs with and without self
    loops, 1 to 40 vertices."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    from persmon_planner.stochastic.model import closed_classes_dense

    rng = np.random.default_rng(7)
    kinds = set()
    for trial in range(400):
        k = int(rng.integers(1, 41))
        support = rng.random((k, k)) < rng.choice([0.02, 0.06, 0.15, 0.4])
        if trial % 2:
            support |= np.eye(k, dtype=bool)
        n, lab = connected_components(csr_matrix(support), directed=True, connection="strong")
        r, c = np.nonzero(support)
        leaving = np.zeros(n, dtype=bool)
        leaving[lab[r][lab[r] != lab[c]]] = True
        want = sorted(tuple(np.nonzero(lab == cc)[0]) for cc in range(n) if not leaving[cc])
        got = [tuple(c) for c in closed_classes_dense(support)]
        assert got == sorted(got) and got == want, (k, got, want)
        kinds.add(min(len(want), 3))
    assert kinds == {1, 2, 3}  # one, two and several closed classes all occurred


def test_hitting_times_from_one_inverse_equal_the_k_solves():
    """``hitting_times_irreducible`` (patrol_violation's fast path) against ``mean_hitting_times`` (a linear
    system per target) on random irreducible chains of 2-12 vertices of a 4.9.1 instance, sticky ones too."""
    from persmon_planner.stochastic.mixing import hitting_times_irreducible

    inst = random_stochastic_instance(20, seed=3)
    model = ob.as_model(inst)
    rng = np.random.default_rng(11)
    tested = sticky = 0
    for _ in range(1200):
        k = int(rng.integers(2, 13))
        vs = sorted(rng.choice(inst.n, size=k, replace=False).tolist())
        space = model.space(vs)
        W = np.where(space.mask, rng.random((k, k)) ** 3, 0.0)
        if rng.random() < 0.3:  # sticky: the mixing the bound is there to catch
            W += np.diag(rng.random(k) * 500.0)
        P = W / W.sum(axis=1, keepdims=True)
        classes = space.closed_classes(P)
        if len(classes) != 1 or len(classes[0]) != k:
            continue
        want = mean_hitting_times(space, P)
        got = hitting_times_irreducible(space, P)
        # both lose digits on chains that barely mix (hitting times of 1e9: 3e-7 relative; of 1e15: 1 %); where
        # the mixing bound decides (hundreds to thousands of time units here) they agree to 1e-9
        if want.max() < 1e8:
            rtol = 1e-9 if want.max() < 1e5 else 1e-5
            assert np.allclose(got, want, rtol=rtol, atol=rtol * want.max()), (vs, np.abs(got - want).max())
        bound = random_walk_bound(space)
        assert (got.max() <= bound) == (want.max() <= bound)
        tested += 1
        sticky += want.max() > 1e5
    assert tested > 200 and sticky > 10, (tested, sticky)
