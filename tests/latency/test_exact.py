"""The exact planner, the lower bounds and the shared-vertex step against the exhaustive oracle.

The oracle (``exhaustive_latency.min_robots``) is an independent search over positions and
counters on the direct edges; ``exact`` runs our model checker on the pruned closure grid and
returns walks that the exact evaluator checks.  Every lower bound of ``persmon bound`` must stay at
or below the oracle's optimum on hundreds of random tiny instances, and at or below the proven
optimum of ``exact`` on bigger ones.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from exhaustive_latency import min_robots
from hypothesis import given, settings
from hypothesis import strategies as st
from test_exhaustive_oracle import example_341, path_graph
from tiny_instances import instance_from_matrix, random_tiny

from persmon_planner.latency.bounds import conflict_clique, exact_unit, lower_bound_report, pair_bound
from persmon_planner.latency.exact import exact_walks
from persmon_planner.latency.planners import plan_latency
from persmon_planner.latency.timegrid import horizon_model, make_grid, periodic_model, periodic_walks, solve
from persmon_planner.latency.walks import latency

NO_ORTOOLS = "OR-Tools is not installed (pip install ortools; requirements-dev.txt has it)"


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(1, 5), p_free=st.sampled_from([0.0, 0.3]),
       directed=st.booleans())
def test_exact_equals_oracle_and_is_proven(seed, n, p_free, directed):
    rng = np.random.default_rng(seed)
    L, r = random_tiny(rng, n, p_free=p_free, directed=directed and n > 1)
    inst = instance_from_matrix(L, r, directed=directed and n > 1)
    plan = plan_latency(inst, "exact")
    assert plan.robots == min_robots(L, r)
    assert plan.info["proven_optimal"] and plan.info["grid_exact"]
    assert np.all(latency(inst, plan.walks) <= inst.r + 1e-9)


def test_example_341_exact_three_shared():
    L, r = example_341()
    inst = instance_from_matrix(L, r)
    plan = plan_latency(inst, "exact")
    assert plan.robots == 3 and plan.info["proven_optimal"]
    vs = [set(w.vertices) for w in plan.walks]
    assert sum(map(len, vs)) > len(set().union(*vs)), "3 robots need shared vertices here"


def test_issue_conflict_rule_is_not_a_bound_with_sharing():
    """2 d(u, v) > min(r(u), r(v)) for every pair of Example 3.4.1, yet 3 robots suffice, not 4."""
    L, r = example_341()
    inst = instance_from_matrix(L, r)
    D = inst.distance
    pairs = [(u, v) for u in range(4) for v in range(u + 1, 4)]
    assert all(2 * D[u, v] > min(r[u], r[v]) for u, v in pairs)
    assert min_robots(L, r) == 3
    assert pair_bound(D, r) == 2  # what the rule does give: one robot is not enough
    assert len(conflict_clique(D, r)) <= 3


def test_clique_bound_by_hand():
    """Three far corners with r = 4 and edges 10: centred windows conflict pairwise, 3 robots."""
    L = np.full((4, 4), np.inf)
    for k in range(3):
        L[k, 3] = L[3, k] = 5.0  # a star: corners 10 apart through the hub
    r = np.array([4.0, 4.0, 4.0, np.inf])
    inst = instance_from_matrix(L, r)
    assert len(conflict_clique(inst.distance, inst.r)) == 3
    assert min_robots(L, r) == 3
    assert lower_bound_report(inst)["lower_bound"] == 3


def random_tinies(count, seed, n_range=(2, 6)):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        n = int(rng.integers(*n_range))
        yield random_tiny(rng, n, p_free=0.2 if rng.random() < 0.3 else 0.0, r_range=(2, 10))


def test_bound_never_above_oracle_on_hundreds():
    higher = 0
    for L, r in random_tinies(200, 13):
        inst = instance_from_matrix(L, r)
        rep = lower_bound_report(inst, time_limit=5)
        opt = min_robots(L, r)
        assert rep["lower_bound"] <= opt, (L, r, rep)
        assert all(v <= opt for v in rep["bounds"].values()), rep
        higher += rep["lower_bound"] > rep["bounds"]["share"]
    assert higher > 0  # stronger than the share bound somewhere


def test_bound_never_above_exact_on_bigger():
    """n = 6, 7 random integer instances: bound <= the proven optimum of exact."""
    rng = np.random.default_rng(5)
    proven = 0
    for _ in range(8):
        n = int(rng.integers(6, 8))
        L, r = random_tiny(rng, n, r_range=(3, 9))
        inst = instance_from_matrix(L, r)
        plan = plan_latency(inst, "exact", time_limit=20)
        rep = lower_bound_report(inst, time_limit=3)
        assert rep["lower_bound"] <= plan.robots
        assert plan.info["lower_bound_proven"] <= plan.robots
        proven += plan.info["proven_optimal"]
    assert proven >= 6


def test_exact_on_real_valued_instance_brackets_the_heuristic():
    """Non-integer data: plans from the upper grid, proofs from the lower one; lb <= robots <= og."""
    from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance

    inst = draw_latency_constraints(random_knn_instance(7, seed=3), seed=3, integer=False)
    assert exact_unit(inst) is None  # real-valued r: two grids
    plan = plan_latency(inst, "exact", time_limit=10)
    og = plan_latency(inst, "orienteering-greedy")
    assert plan.info["lower_bound_proven"] <= plan.robots <= og.robots
    assert np.all(plan.latency <= inst.r * (1 + 1e-9))


def test_time_limit_returns_plan_and_bound():
    rng = np.random.default_rng(7)
    L, r = random_tiny(rng, 5, r_range=(3, 9))
    inst = instance_from_matrix(L, r)
    plan = plan_latency(inst, "exact", time_limit=1e-6)
    assert plan.robots >= plan.info["lower_bound_proven"] >= 1
    assert np.all(plan.latency <= inst.r + 1e-9)


@pytest.mark.parametrize("backend", ["highs", "cp-sat"])
def test_integer_programs_agree_with_oracle(backend):
    """The time-expanded programs on cases small enough for them: same optimum, walks decomposed."""
    if backend == "cp-sat":
        pytest.importorskip("ortools", reason=NO_ORTOOLS)
    for L, r in [(path_graph([1, 1]), np.array([3.0, 2.0, 4.0])), (path_graph([2]), np.array([3.0, 4.0])),
                 (path_graph([1, 1]), np.array([4.0, 2.0, 4.0]))]:
        inst = instance_from_matrix(L, r)
        opt = min_robots(L, r)
        plan = plan_latency(inst, "exact", backend=backend, time_limit=60)
        assert plan.robots == opt
        # the periodic program itself (no heuristic start) at a period with an optimal plan
        grid = make_grid(inst.distance, inst.r, 1.0, side="upper")
        prog, lay = periodic_model(grid, 4)
        sol = solve(prog, backend=backend, time_limit=30)
        walks = periodic_walks(grid, lay, sol.x)
        assert len(walks) == round(sol.objective) == opt
        assert np.all(latency(inst, walks) <= inst.r + 1e-9)
        hp, _ = horizon_model(make_grid(inst.distance, inst.r, 1.0, side="lower"), 12)
        hs = solve(hp, backend=backend, time_limit=30)
        assert round(hs.objective) <= opt


def test_cli_bound_and_exact(tmp_path, capsys):
    from persmon_planner.cli import main

    L, r = example_341()
    inst = instance_from_matrix(L, r)
    from persmon_planner.instance.io import instance_to_dict

    f = tmp_path / "i.json"
    f.write_text(json.dumps(instance_to_dict(inst)))
    assert main(["bound", str(f)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["lower_bound"] == 3 and isinstance(out["method"], str)
    assert main(["plan", "latency", str(f), "--algorithm", "exact", "--time-limit", "5", "-o",
                 str(tmp_path / "p.json")]) == 0
    plan = json.loads((tmp_path / "p.json").read_text())
    assert len(plan["robots"]) == 3
    assert main(["bound", str(f), "--time-limit", "-1"]) == 2


def test_cpsat_agrees_with_highs_and_the_model_checker():
    """CP-SAT (OR-Tools, requirements-dev) against HiGHS and the model checker on tiny instances.

    Per period H both solvers must find the same optimum of the periodic program; the best over
    the periods tried is a real plan (decomposed and checked by the exact evaluator), so it is at
    least the optimum of the exhaustive oracle and of the model checker, and the horizon program
    (a relaxation of every plan) is at most it.  ``exact_walks`` on either program, with no heuristic
    plan to start from, returns that optimum.
    """
    pytest.importorskip("ortools", reason=NO_ORTOOLS)
    rng = np.random.default_rng(2026)
    hit = 0
    for _ in range(6):
        n = int(rng.integers(2, 5))
        L, r = random_tiny(rng, n, max_len=2, r_range=(2, 6))
        inst = instance_from_matrix(L, r)
        opt = min_robots(L, r)
        mc = plan_latency(inst, "exact")
        assert mc.robots == opt and mc.info["proven_optimal"]
        grid = make_grid(inst.distance, inst.r, 1.0, side="upper")
        rmax = int(r.max())
        best = np.inf
        for H in sorted({2, 3, 4, rmax, 2 * rmax}):
            prog, lay = periodic_model(grid, H)
            hi = solve(prog, backend="highs", time_limit=30)
            cp = solve(prog, backend="cp-sat", time_limit=30)
            assert hi.status == cp.status and cp.status in ("optimal", "infeasible"), (H, hi, cp)
            if cp.status == "optimal":
                assert round(cp.objective) == round(hi.objective), (L, r, H)
                walks = periodic_walks(grid, lay, cp.x)
                assert len(walks) == round(cp.objective) >= opt
                assert np.all(latency(inst, walks) <= inst.r + 1e-9)
                best = min(best, len(walks))
        hit += best == opt
        hp, _ = horizon_model(make_grid(inst.distance, inst.r, 1.0, side="lower"), 2 * rmax)
        hz = [solve(hp, backend=b, time_limit=30) for b in ("highs", "cp-sat")]
        assert round(hz[0].objective) == round(hz[1].objective) <= opt
        for b in ("highs", "cp-sat"):  # the whole search on the programs, no heuristic plan to start from
            walks, info = exact_walks(inst, backend=b, time_limit=30, incumbent=False)
            assert len(walks) == opt and info["proven_optimal"], (b, info)
            assert np.all(latency(inst, walks) <= inst.r + 1e-9)
    assert hit >= 5  # a period in {2, 3, 4, max r, 2 max r} reaches the optimum (measured 6 of 6)


def test_periodic_walks_keep_the_phase_when_a_wait_follows_the_first_arrival():
    """Regression: a cycle whose first travel arc is followed by waits got its phase shifted by them.

    The circulation (2 robots, H = 12, every window covered) is one CP-SAT returned for a 4-vertex
    instance; its second cycle waits one step right after the arrival the walk starts from.
    """
    L = np.full((4, 4), np.inf)
    for u, v in [(0, 1), (0, 3), (1, 2), (1, 3), (2, 3)]:
        L[u, v] = L[v, u] = 1.0
    r = np.array([4.0, 4.0, 6.0, 3.0])
    inst = instance_from_matrix(L, r)
    grid = make_grid(inst.distance, inst.r, 1.0, side="upper")
    prog, lay = periodic_model(grid, 12)
    flow = {(0, 1): [1, 3, 7, 11], (1, 0): [2, 6, 10], (1, 2): [0], (1, 3): [2, 5, 8], (2, 1): [1, 7],
            (2, 3): [11], (3, 0): [0], (3, 1): [3], (3, 2): [6, 9], (1, 1): [4, 4, 5, 8, 9], (2, 2): [10]}
    x = np.zeros(lay.nx)
    index = {(u, v): a for a, (u, v, _s) in enumerate(lay.arcs)}
    for (u, v), ts in flow.items():
        for t in ts:
            x[index[u, v] * 12 + t] += 1
    occupied = np.zeros((4, 12), dtype=bool)  # every r(v) consecutive steps hold a visit of v
    for (_u, v), ts in flow.items():
        occupied[v, [(t + 1) % 12 for t in ts]] = True
    assert all(occupied[v, [(t + k) % 12 for k in range(int(r[v]))]].any() for v in range(4) for t in range(12))
    assert round(prog.c[:lay.nx] @ x[:lay.nx]) == 2
    walks = periodic_walks(grid, lay, x)
    assert len(walks) == 2
    assert np.all(latency(inst, walks) <= inst.r + 1e-9), latency(inst, walks)


@pytest.mark.parametrize("backend", ["highs", "cp-sat"])
def test_cli_exact_backend(backend, tmp_path):
    """``plan latency --algorithm exact --backend B`` writes a plan with the oracle's robot count."""
    if backend == "cp-sat":
        pytest.importorskip("ortools", reason=NO_ORTOOLS)
    from persmon_planner.cli import main
    from persmon_planner.instance.io import instance_to_dict

    L, r = path_graph([1, 1]), np.array([3.0, 2.0, 4.0])
    f = tmp_path / "i.json"
    f.write_text(json.dumps(instance_to_dict(instance_from_matrix(L, r))))
    out = tmp_path / "p.json"
    assert main(["plan", "latency", str(f), "--algorithm", "exact", "--backend", backend, "--time-limit", "30",
                 "-o", str(out)]) == 0
    assert len(json.loads(out.read_text())["robots"]) == min_robots(L, r)
