"""4.7: vertex removal (4.13) / addition and the local moves return feasible chains; Algorithm 6 improves."""

from __future__ import annotations

import numpy as np
import pytest
from stoch_cases import connected_split, cycle_policy, random_instance, random_policy

from persmon_planner.stochastic import objective as ob
from persmon_planner.stochastic.local_moves import (
    add_vertex,
    distributed_improve,
    exchange_vertices,
    move_vertex,
    neighbouring_robots,
    remove_vertex,
    share_vertex,
    try_pair,
)


def _feasible(model, pol):
    space = model.space(pol.vertices)
    space.check(pol.matrix)  # rows sum to one, support on edges of the induced subgraph (+ stays)
    classes = space.closed_classes(pol.matrix)
    assert len(classes) == 1 and len(classes[0]) == len(pol.vertices)


def _dense_instance(seed):
    return random_instance(9, "uniform", seed, size=8.0)  # small square: many edges


@pytest.mark.parametrize("seed", range(4))
def test_remove_and_add_give_feasible_chains(seed):
    rng = np.random.default_rng(seed)
    inst = _dense_instance(seed)
    model = ob.as_model(inst)
    pol = random_policy(inst, rng, sparsity=0.0)
    done = 0
    for x in pol.vertices:
        out = remove_vertex(inst, pol, x)
        if out is not None:
            assert x not in out.vertices and len(out.vertices) == len(pol.vertices) - 1
            _feasible(model, out)
            back = add_vertex(inst, out, x)
            if back is not None:
                _feasible(model, back)
                assert sorted(back.vertices) == sorted(pol.vertices)
            done += 1
    assert done >= len(pol.vertices) // 2
    np.testing.assert_allclose(pol.matrix.sum(axis=1), 1.0)  # inputs untouched


def test_removal_from_a_tour_links_predecessor_to_successor():
    from persmon_planner.instance import instance_from_dict

    n = 6
    doc = {"vertices": [{"id": i, "duration": {"type": "fixed", "value": 5}} for i in range(n)],
           "edges": [{"source": i, "target": j, "length": 1} for i in range(n) for j in range(i + 1, n)]}
    inst = instance_from_dict(doc)
    tour = cycle_policy([0, 1, 2, 3, 4, 5])
    out = remove_vertex(inst, tour, 3)
    assert out.vertices == [0, 1, 2, 4, 5]
    a, b = out.vertices.index(2), out.vertices.index(4)
    assert out.matrix[a, b] == pytest.approx(1.0)
    assert set(np.unique(out.matrix)) == {0.0, 1.0}


def test_printed_addition_renormalisation_is_not_stochastic():
    rng = np.random.default_rng(1)
    inst = _dense_instance(1)
    model = ob.as_model(inst)
    sub = list(range(inst.n - 1))
    pol = random_policy(inst, rng, vertices=sub, sparsity=0.0)
    y = inst.n - 1
    printed = add_vertex(inst, pol, y, thesis_renormalisation=True)
    sums = printed.matrix.sum(axis=1)
    assert np.any(sums > 1 + 1e-3)  # 1 / (1 + p) + p > 1
    fixed = add_vertex(inst, pol, y)
    _feasible(model, fixed)


def test_local_moves_feasible_and_pure():
    rng = np.random.default_rng(4)
    inst = _dense_instance(6)
    model = ob.as_model(inst)
    A, B = connected_split(inst, (5, 4), seed=1)
    pr, pk = random_policy(inst, rng, vertices=A, sparsity=0.0), random_policy(inst, rng, vertices=B, sparsity=0.0)
    before = (pr.matrix.copy(), pk.matrix.copy())
    res1 = [move_vertex(inst, pr, pk, i) for i in A]
    res2 = [exchange_vertices(inst, pr, pk, i, j) for i in A for j in B]
    res3 = [share_vertex(inst, pr, pk, i) for i in A]
    for res in (res1, res2, res3):
        ok = [c for c in res if c is not None]
        assert ok
        for r2, k2 in ok:
            _feasible(model, r2)
            _feasible(model, k2)
    for r2, k2 in (c for c in res1 if c is not None):
        assert set(r2.vertices) | set(k2.vertices) == set(A) | set(B)
        assert not set(r2.vertices) & set(k2.vertices)
    for r2, k2 in (c for c in res3 if c is not None):
        assert sorted(r2.vertices) == A and len(set(k2.vertices) & set(A)) == 1
    np.testing.assert_array_equal(pr.matrix, before[0])
    np.testing.assert_array_equal(pk.matrix, before[1])


def test_algorithm_6_improves_the_team_objective():
    rng = np.random.default_rng(2)
    inst = _dense_instance(3)
    model = ob.as_model(inst)
    # a poor split: robot 0 gets almost everything
    A, B = connected_split(inst, (8, 1), seed=2)
    pols = [random_policy(inst, rng, vertices=A, sparsity=0.0), random_policy(inst, rng, vertices=B)]
    assert 1 in neighbouring_robots(inst, pols, 0)
    f0 = ob.expected_reward(model, pols)
    one = try_pair(inst, pols, 0, 1, moves=(1, 2))
    assert one is not None and ob.expected_reward(model, one) > f0
    # rel_tol: the move returned clears the relative threshold, and one no move can clear returns None
    subset = sorted(set(A) | set(B))
    base = ob.local_objective(model, pols, subset)
    gain = ob.local_objective(model, one, subset) - base
    assert try_pair(inst, pols, 0, 1, moves=(1, 2), rel_tol=0.5 * gain / base) is not None
    assert try_pair(inst, pols, 0, 1, moves=(1, 2), rel_tol=10.0) is None
    for objective in ("random", "adversarial-time"):
        out = distributed_improve(inst, pols, objective=objective, max_passes=3)
        key = {"random": "expected_reward", "adversarial-time": "f2"}[objective]
        assert ob.evaluate(model, out)[key] >= ob.evaluate(model, pols)[key]
        for p in out:
            _feasible(model, p)
    assert ob.local_objective(model, pols, range(inst.n)) == pytest.approx(f0)
