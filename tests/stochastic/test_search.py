"""Algorithm 5 (direct search, projection), the 4.6.2 ascent, Algorithm 4 and the plan API."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize
from stoch_cases import example_421, random_instance, ring

from persmon_planner.stochastic import objective as ob
from persmon_planner.stochastic.api import evaluate_markov, plan_markov, policies_from_plan, policies_to_plan
from persmon_planner.stochastic.direct_search import direct_search, project_rows, project_simplex
from persmon_planner.stochastic.multi import centralized_ascent
from persmon_planner.stochastic.tours import cycle_chain, greedy_orienteering_cycle, orienteering_policies


# ----------------------------------------------------------------------------- projection
@pytest.mark.parametrize("seed", range(5))
def test_project_simplex_matches_constrained_least_squares(seed):
    rng = np.random.default_rng(seed)
    v = rng.normal(0, 1, 7) * 2
    x = project_simplex(v)
    assert x.min() >= 0 and x.sum() == pytest.approx(1.0)
    res = minimize(lambda y: 0.5 * np.sum((y - v) ** 2), np.full(7, 1 / 7), jac=lambda y: y - v,
                   bounds=[(0, None)] * 7, constraints=[{"type": "eq", "fun": lambda y: y.sum() - 1}],
                   method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
    np.testing.assert_allclose(x, res.x, atol=1e-6)
    # KKT: v - x is the same constant on the support and no larger off it
    theta = (v - x)[x > 0]
    assert np.ptp(theta) < 1e-12 and np.all((v - theta[0])[x == 0] <= 1e-12)


def test_project_rows_respects_support():
    rng = np.random.default_rng(0)
    mask = rng.random((6, 6)) < 0.5
    mask[np.arange(6), np.arange(6)] = True
    Q = rng.normal(0, 1, (6, 6))
    P = project_rows(Q, mask)
    assert np.all(P[~mask] == 0) and np.all(P >= 0)
    np.testing.assert_allclose(P.sum(axis=1), 1.0)


# ----------------------------------------------------------------------------- direct search
def test_direct_search_converges_on_a_concave_toy_and_is_deterministic():
    rng = np.random.default_rng(1)
    mask = rng.random((5, 5)) < 0.6
    mask[np.arange(5), np.arange(5)] = True
    target = project_rows(rng.random((5, 5)), mask)
    f = lambda P: -float(np.sum((P - target) ** 2))  # noqa: E731
    P0 = mask / mask.sum(axis=1, keepdims=True)
    a = direct_search(f, mask, P0, seed=3, gamma_min=1e-5, M=1e-6)
    b = direct_search(f, mask, P0, seed=3, gamma_min=1e-5, M=1e-6)
    assert a.converged and np.abs(a.matrix - target).max() < 1e-3
    np.testing.assert_array_equal(a.matrix, b.matrix)
    assert a.evaluations == b.evaluations
    values = [v for _, _, v in a.history]
    assert all(y >= x for x, y in zip(values, values[1:]))  # an ascent method


def test_ascent_is_monotone_feasible_and_seeded():
    inst = random_instance(8, "uniform", 4, size=15.0)
    model = ob.as_model(inst)
    res = centralized_ascent(model, 2, "random", seed=5, max_rounds=2, gamma_min=0.01)
    team = [v for _, _, v in res.team_history]
    assert all(y >= x - 1e-12 for x, y in zip(team, team[1:]))
    assert res.history[0][3] <= res.value
    assert res.value == pytest.approx(ob.expected_reward(inst, res.policies))
    for p in res.policies:
        model.space(p.vertices).check(p.matrix)
    again = centralized_ascent(model, 2, "random", seed=5, max_rounds=2, gamma_min=0.01)
    for p, q in zip(res.policies, again.policies):
        np.testing.assert_array_equal(p.matrix, q.matrix)


@pytest.mark.parametrize("objective,key", [("random", "expected_reward"), ("adversarial-time", "f2"),
                                           ("adversarial-vertex", "f3")])
def test_ascent_improves_each_objective(objective, key):
    inst = random_instance(7, "pmf", 8, size=12.0)
    model = ob.as_model(inst)
    res = centralized_ascent(model, 2, objective, seed=1, max_rounds=2, gamma_min=0.01)
    start = res.history[0][3]
    ev = evaluate_markov(inst, res.policies)
    assert ev[key] == pytest.approx(res.value, abs=1e-9)
    assert res.value >= start


def test_example_421_search_finds_a_random_policy_better_than_any_cycle():
    inst = example_421()
    pols = plan_markov(inst, 1, seed=0, restarts=3)
    value = evaluate_markov(inst, pols)["expected_reward"]
    assert value > 1.0 + 0.05  # every deterministic cycle gives <= 1 (test_objective_exact)
    P = pols[0].matrix
    assert ((P > 1e-6) & (P < 1 - 1e-6)).any()  # genuinely random


def test_plan_is_irreducible_and_round_trips():
    inst = random_instance(9, "uniform", 2, size=14.0)
    pols = plan_markov(inst, 2, seed=3, max_rounds=1, gamma_min=0.02)
    model = ob.as_model(inst)
    for p in pols:
        classes = model.space(p.vertices).closed_classes(p.matrix)
        assert len(classes) == 1 and len(classes[0]) == len(p.vertices)
    doc = policies_to_plan(inst, pols)
    back = policies_from_plan(inst, doc)
    assert evaluate_markov(inst, back) == evaluate_markov(inst, pols)
    with pytest.raises(ValueError, match="objective"):
        plan_markov(inst, 1, objective="nope")
    with pytest.raises(ValueError, match="algorithm"):
        plan_markov(inst, 1, algorithm="nope")


def test_plan_patrol_chains_for_every_start_and_refuses_a_bad_choice():
    """``chains="patrol"``: every chain returned is an admissible patrol chain of its set (stochastic.mixing) for
    each start; the tours' start keeps the tours' vertex sets; Algorithm 4's tours pass as they are."""
    from persmon_planner.stochastic.mixing import patrol_violation

    inst = random_instance(9, "uniform", 2, size=14.0)
    model = ob.as_model(inst)
    tours = orienteering_policies(model, 2)
    for start in ("random", "partition", "orienteering-tours"):
        pols = plan_markov(inst, 2, seed=3, chains="patrol", start=start, max_rounds=1, max_evaluations=150)
        for r, p in enumerate(pols):
            assert patrol_violation(model.space(p.vertices), p.matrix) is None, (start, r)
            if start == "random":
                assert sorted(p.vertices) == list(range(9))  # no vertex pruned
            if start == "orienteering-tours":
                assert p.vertices == tours[r].vertices
    assert len(plan_markov(inst, 2, algorithm="orienteering-tours", chains="patrol")) == 2
    with pytest.raises(ValueError, match="chains"):
        plan_markov(inst, 1, chains="parked")


# ----------------------------------------------------------------------------- Algorithm 4
def _simple_cycles(model, allowed):
    L = model.lengths
    out = [[v] for v in allowed]
    for r in range(2, len(allowed) + 1):
        for sub in itertools.combinations(allowed, r):
            for perm in itertools.permutations(sub[1:]):
                cyc = [sub[0], *perm]
                if all(L[cyc[a], cyc[(a + 1) % r]] > 0 for a in range(r)):
                    out.append(cyc)
    return out


def _cycle_len(model, cyc):
    return 1 if len(cyc) == 1 else int(sum(model.lengths[cyc[a], cyc[(a + 1) % len(cyc)]] for a in range(len(cyc))))


@pytest.mark.parametrize("seed", range(4))
def test_tour_value_is_covered_weight_and_close_to_brute_force(seed):
    inst = random_instance(6, "fixed", seed, size=10.0)
    model = ob.as_model(inst)
    budget = 12.0
    tour = greedy_orienteering_cycle(model, list(range(6)), budget)
    assert _cycle_len(model, tour) <= budget
    best = max(model.weight[c].sum() for c in _simple_cycles(model, list(range(6))) if _cycle_len(model, c) <= budget)
    got = model.weight[tour].sum()
    assert got >= 0.6 * best
    # eq. 4.11: a tour no longer than every vertex's fixed duration sees every event on it
    from persmon_planner.instance import FixedDuration, instance_from_dict, instance_to_dict

    doc = instance_to_dict(inst)
    for v in doc["vertices"]:
        v["duration"] = FixedDuration(budget).to_dict()
    fixed = instance_from_dict(doc)
    assert ob.expected_reward(fixed, [cycle_chain(tour)]) == pytest.approx(got, rel=1e-12)


def test_algorithm_4_partitions_and_ring_tour():
    n = 12
    inst = ring(n, float(n))
    pols = orienteering_policies(ob.as_model(inst), 2)
    assert sorted(pols[0].vertices) == list(range(n))  # the whole ring fits in L = n
    assert ob.expected_reward(inst, pols[:1]) == pytest.approx(1.0)
    inst2 = random_instance(10, "fixed", 3, size=12.0)
    pols2 = plan_markov(inst2, 3, algorithm="orienteering-tours", tour_length=15)
    seen = [v for p in pols2 for v in p.vertices]
    assert len(seen) == len(set(seen))  # vertices removed once covered
    for p in pols2:
        assert np.all(p.matrix.sum(axis=1) == 1) and set(np.unique(p.matrix)) <= {0.0, 1.0}


def test_voronoi_partition_cells_are_connected_and_cover():
    from scipy.sparse.csgraph import connected_components

    from persmon_planner.stochastic.multi import voronoi_partition

    inst = random_instance(15, "uniform", 9, size=20.0)
    model = ob.as_model(inst)
    cells = voronoi_partition(model, 3, seed=0)
    assert sorted(v for c in cells for v in c) == list(range(15))
    adj = model.lengths > 0
    for c in cells:
        assert connected_components(adj[np.ix_(c, c)], directed=True, connection="strong")[0] == 1


def test_adversarial_vertex_plan_on_ring_sees_everything():
    """L = n on a ring: the full tour meets every adversary (f3 = 1); the search must find it."""
    inst = ring(8, 8.0, directed=False)
    pols = plan_markov(inst, 1, objective="adversarial-vertex", seed=0)
    ev = evaluate_markov(inst, pols)
    assert ev["f3"] == pytest.approx(1.0, abs=1e-6) and ev["f2"] == pytest.approx(1.0, abs=1e-6)


def test_best_start_keeps_the_better_of_random_and_tours():
    """``start="best"``: in the thesis' 100 x 100 square (n = 10, the bench's case) the random start stalls
    at a poor stay loop and the tours start wins; "best" returns exactly the better of the two plans."""
    from persmon_planner.instance.generate import random_stochastic_instance

    inst = random_stochastic_instance(10, seed=2010, size=100.0)
    runs = {st: plan_markov(inst, 1, seed=0, start=st) for st in ("random", "orienteering-tours", "best")}
    f = {st: evaluate_markov(inst, pols)["expected_reward"] for st, pols in runs.items()}
    assert f["best"] == pytest.approx(max(f["random"], f["orienteering-tours"]), rel=1e-12)
    assert f["orienteering-tours"] > f["random"], f  # the regime the option is for
