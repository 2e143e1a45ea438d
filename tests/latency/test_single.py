"""The one-robot decision on real lengths (latency/single.py) against independent computations.

* the exhaustive oracle (``exhaustive_latency.feasible`` with one robot: positions inside edges,
  waiting allowed, integer time) on tiny integer instances, both answers, in exact-unit
  arithmetic and, scaled by sqrt(2) so no unit exists, in float arithmetic; and the bare search
  on all constraints (without the pair-bound shortcut and the subsets of fact 8);
* the heuristics on real-valued 3.6.1 instances: whenever a heuristic finds a one-robot plan
  that the exact evaluator accepts, the search must say feasible; its own plans pass the
  evaluator;
* the two-robot partition step against the oracle's partitioned optimum (best set partition of
  one-robot walks): a plan exactly when that optimum is <= 2;
* seed 8003 at n = 8 (the bench instance the grids could not decide): one robot, proven.
"""

from __future__ import annotations

import math

import numpy as np
from exhaustive_latency import feasible as oracle_feasible
from exhaustive_latency import min_robots_partitioned
from tiny_instances import instance_from_matrix, random_tiny

from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance
from persmon_planner.latency.bounds import exact_unit, lower_bound_report, pair_bound
from persmon_planner.latency.exact import feasible
from persmon_planner.latency.planners import plan_latency
from persmon_planner.latency.single import _search, single_robot, two_robot_partition


def _closure(L, r, directed):
    inst = instance_from_matrix(L, r, directed=directed)
    return inst.distance, inst.r


def test_agrees_with_oracle_on_tiny_instances_exact_and_float():
    rng = np.random.default_rng(11)
    answers = {True: 0, False: 0}
    searched = 0  # refutations by the search itself, not by the pair bound it checks first
    for k in range(160):
        n = int(rng.integers(2, 7))
        directed = k % 3 == 0
        L, r = random_tiny(rng, n, p_free=0.2 if k % 4 == 0 else 0.0, r_range=(3, 14), directed=directed)
        want = oracle_feasible(L, r, 1)
        answers[want] += 1
        searched += not want and pair_bound(*_closure(L, r, directed)) == 1
        for scale in (1.0, math.sqrt(2)):
            inst = instance_from_matrix(L * scale, r * scale, directed=directed)
            assert (exact_unit(inst) is None) == (scale != 1.0)
            res = single_robot(inst, time_limit=None)
            assert res.status == ("feasible" if want else "infeasible"), (L, r, scale, res)
            if want:
                assert feasible(inst, [res.walk]), (L, r, res.walk)
        if np.isfinite(r).sum() >= 2:  # the search alone on all constraints (no pair shortcut, no subsets)
            inst = instance_from_matrix(L, r, directed=directed)
            assert _search(inst, inst.r, exact_unit(inst), None, 10**7).status == (
                "feasible" if want else "infeasible"), (L, r)
    assert min(answers.values()) >= 30 and searched >= 10, (answers, searched)  # both answers


def test_never_contradicts_a_heuristic_one_robot_plan_on_real_instances():
    confirmed = refuted = 0
    for seed in range(24):
        n = 5 + seed % 4
        inst = draw_latency_constraints(random_knn_instance(n, seed=seed), seed=seed, integer=False)
        if seed % 2:  # looser constraints: more one-robot plans
            for v in inst.vertices:
                v.latency = None if v.latency is None else 2.5 * v.latency
            inst = type(inst)(inst.vertices, inst.edges, inst.directed, inst.name)
        res = single_robot(inst, time_limit=10)
        assert res.status in ("feasible", "infeasible"), (seed, res)
        if res.status == "feasible":
            assert feasible(inst, [res.walk])
        one = [p for p in ("tsp-spacing", "orienteering-greedy", "recursive-greedy")
               if (plan := plan_latency(inst, p, seed=seed)).robots == 1 and feasible(inst, plan.walks)]
        if one:
            assert res.status == "feasible", (seed, one)
            confirmed += 1
        refuted += res.status == "infeasible"
    assert confirmed >= 10 and refuted >= 3, (confirmed, refuted)


def test_seed_8003_one_robot_proven_optimal():
    """The n = 8 bench instance whose grids disagreed: exact now proves 1 robot, in seconds."""
    seed = 8003
    inst = draw_latency_constraints(random_knn_instance(8, seed=seed), seed=seed)
    plan = plan_latency(inst, "exact", time_limit=10)
    assert plan.robots == 1 and plan.info["proven_optimal"]
    assert np.all(plan.latency <= inst.r + 1e-9)
    rep = lower_bound_report(inst, time_limit=5)
    assert rep["lower_bound"] == 1 and rep["detail"]["single-robot-search"]["status"] == "feasible"


def test_bound_uses_the_search_where_pair_bound_is_one():
    """Tiny instances with pair bound 1 that one robot cannot serve: the bound becomes 2."""
    rng = np.random.default_rng(3)
    seen = 0
    for _ in range(300):
        n = int(rng.integers(3, 6))
        L, r = random_tiny(rng, n, r_range=(3, 12))
        inst = instance_from_matrix(L, r)
        if pair_bound(inst.distance, inst.r) != 1 or oracle_feasible(L, r, 1):
            continue
        rep = lower_bound_report(inst, time_limit=5)
        assert rep["bounds"]["single-robot-search"] == 2
        plan = plan_latency(inst, "exact", time_limit=10)
        assert plan.robots >= 2 and plan.info["lower_bound_proven"] >= 2
        seen += 1
        if seen >= 5:
            break
    assert seen >= 3


def test_two_robot_partition_matches_partitioned_oracle():
    rng = np.random.default_rng(21)
    found = missing = 0
    for k in range(60):
        n = int(rng.integers(3, 6))
        L, r = random_tiny(rng, n, r_range=(2, 9), p_free=0.2 if k % 4 == 0 else 0.0)
        inst = instance_from_matrix(L, r)
        if np.isfinite(r).sum() < 2:
            continue
        walks = two_robot_partition(inst, time_limit=None)
        want = min_robots_partitioned(L, r) <= 2
        assert (walks is not None) == want, (L, r)
        if walks is not None:
            assert len(walks) == 2 and feasible(inst, walks)
            found += 1
        else:
            missing += 1
    assert found >= 10 and missing >= 5, (found, missing)
