"""Every chapter 3 constraint planner against the exhaustive optimum on tiny integer instances.

Checks: every returned plan meets every r(v) by the exact evaluator; no planner beats the
exhaustive optimum and ``exact`` finds it; the partitioned planners (one robot per walk, disjoint
vertex sets; orienteering-greedy with ``shared=False``) never beat the partitioned optimum; the
lower bound never exceeds the optimum; and the partitioned planners match the optimum on most
instances (rates measured on a fixed set of 60 instances).
"""

from __future__ import annotations

import numpy as np
import pytest
from exhaustive_latency import min_robots, min_robots_partitioned
from hypothesis import given, settings
from hypothesis import strategies as st
from test_exhaustive_oracle import example_341
from tiny_instances import instance_from_matrix, random_tiny

from persmon_planner.latency.planners import ALGORITHMS, lower_bound, plan_latency
from persmon_planner.latency.walks import latency

CONSTRAINT = ["tsp-spacing", "approx", "greedy", "recursive-greedy", "orienteering-greedy", "bicriteria", "exact"]
PARTITIONED = ["greedy", "recursive-greedy", "orienteering-greedy"]
PARTITIONED_OPTS = {"orienteering-greedy": {"shared": False}}  # the shared-vertex step is not partitioned


VARIANTS = [("orienteering-greedy", {"expire": "path"}), ("orienteering-greedy", {"start": "random"}),
            ("orienteering-greedy", {"exact_max": 0}), ("recursive-greedy", {"start": "random"}),
            ("greedy", {"start": "random"}), ("approx", {"remark_334": False})]


def test_registry_names():
    assert set(ALGORITHMS) == set(CONSTRAINT) | {"latency-walks"}


def solve_all(inst, seed=0):
    return {a: plan_latency(inst, a, seed=seed) for a in CONSTRAINT}


def check_partitioned(inst, seed, part):
    for name in PARTITIONED:
        plan = plan_latency(inst, name, seed=seed, **PARTITIONED_OPTS.get(name, {}))
        assert plan.robots >= part, name
        vs = [set(w.vertices) for w in plan.walks]
        assert sum(map(len, vs)) == len(set().union(*vs)), "walks share designated vertices"


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(1, 5), p_free=st.sampled_from([0.0, 0.0, 0.3]))
def test_plans_feasible_and_never_below_optimum(seed, n, p_free):
    rng = np.random.default_rng(seed)
    L, r = random_tiny(rng, n, p_free=p_free)
    inst = instance_from_matrix(L, r)
    opt = min_robots(L, r)
    part = min_robots_partitioned(L, r)
    assert lower_bound(inst) <= opt <= part
    for name, plan in solve_all(inst, seed).items():
        assert np.all(latency(inst, plan.walks) <= r + 1e-9), name
        assert plan.robots >= opt, name
        if name == "exact":
            assert plan.robots == opt and plan.info["proven_optimal"], plan.info
    check_partitioned(inst, seed, part)
    for name, opts in VARIANTS:  # the documented alternatives to the defaults obey the same rules
        plan = plan_latency(inst, name, seed=seed, **opts)
        assert np.all(latency(inst, plan.walks) <= r + 1e-9), (name, opts)
        assert plan.robots >= (part if name in PARTITIONED and name not in PARTITIONED_OPTS else opt), (name, opts)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(2, 5))
def test_directed_plans_feasible_and_never_below_optimum(seed, n):
    """Asymmetric lengths and one-way arcs: same checks (the approximation bounds need undirected graphs)."""
    rng = np.random.default_rng(seed)
    L, r = random_tiny(rng, n, directed=True)
    inst = instance_from_matrix(L, r, directed=True)
    opt = min_robots(L, r)
    part = min_robots_partitioned(L, r)
    for name, plan in solve_all(inst, seed).items():
        assert np.all(latency(inst, plan.walks) <= r + 1e-9), name
        assert plan.robots >= opt, name
    assert plan_latency(inst, "exact").robots == opt
    for name in PARTITIONED:
        assert plan_latency(inst, name, seed=seed, **PARTITIONED_OPTS.get(name, {})).robots >= part, name


def match_rates(count=60):
    rng = np.random.default_rng(2024)
    hits = dict.fromkeys(CONSTRAINT, 0)
    for _ in range(count):
        n = int(rng.integers(3, 6))
        L, r = random_tiny(rng, n)
        opt = min_robots(L, r)
        inst = instance_from_matrix(L, r)
        for name, plan in solve_all(inst).items():
            hits[name] += plan.robots == opt
    return {k: v / count for k, v in hits.items()}


def test_partitioned_planners_match_optimum_on_most():
    rates = match_rates()
    # measured on these 60: exact 1.00, orienteering-greedy 1.00 (0.95 with shared=False),
    # recursive-greedy 0.90, greedy 0.83, bicriteria 0.65, approx 0.53, tsp-spacing 0.53
    for name in PARTITIONED:
        assert rates[name] >= 0.75, rates
    assert rates["orienteering-greedy"] >= 0.98, rates  # issue 13: with the shared-vertex step
    assert rates["exact"] == 1.0, rates
    assert rates["orienteering-greedy"] >= rates["greedy"], rates


def test_example_341_partitioned_planners_need_four():
    L, r = example_341()
    inst = instance_from_matrix(L, r)
    for name in PARTITIONED:
        assert plan_latency(inst, name, seed=1, **PARTITIONED_OPTS.get(name, {})).robots == 4, name
    # the shared-vertex step finds the thesis' 3 shared walks
    plan = plan_latency(inst, "orienteering-greedy", seed=1)
    assert plan.robots == 3 and plan.info["shared_saved"] == 1
    assert plan_latency(inst, "approx").robots >= 4  # cycles of Algorithm 1 are partitioned too


@pytest.mark.parametrize("seed", range(6))
def test_approx_needs_at_most_four_robots_per_mccp_cycle(seed):
    """Proof of Prop. 3.3.3: cycles <= r_min 2^(i+1) in part V_i (r >= r_min 2^(i-1)) take <= 4 robots."""
    from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance

    inst = draw_latency_constraints(random_knn_instance(40, seed=seed), seed=seed)
    plan = plan_latency(inst, "approx", remark_334=False)
    parts = plan.info["parts"]
    assert parts and all(p["method"] == "mccp" and p["max_robots_per_cycle"] <= 4 for p in parts)
    assert plan.robots == sum(p["mccp_robots"] for p in parts)
    assert plan_latency(inst, "approx").robots <= plan.robots  # Remark 3.3.4 only ever helps


def test_start_rule_and_seed():
    """``min-r``: the first walk starts at the vertex with the smallest r(v) (3.4.2: the most urgent
    first).  ``random``: the start follows the seed (over 12 seeds more than one first vertex
    occurs), the same seed gives the same plan, and every plan meets every r(v) by the exact
    evaluator."""
    rng = np.random.default_rng(5)
    L, r = random_tiny(rng, 6)
    inst = instance_from_matrix(L, r)
    first = plan_latency(inst, "orienteering-greedy", seed=3, start="min-r").walks[0]
    assert first.vertices[0] == int(np.argmin(inst.r))
    starts = set()
    for seed in range(12):
        a = plan_latency(inst, "orienteering-greedy", seed=seed, start="random")
        assert np.all(latency(inst, a.walks) <= inst.r + 1e-9), seed
        starts.add(a.walks[0].vertices[0])
        if seed == 3:
            b = plan_latency(inst, "orienteering-greedy", seed=3, start="random")
            assert [w.vertices for w in a.walks] == [w.vertices for w in b.walks]
    assert len(starts) > 1, starts
