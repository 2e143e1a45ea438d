"""Instance files: JSON, YAML, patrolling_sim maps, stays, validation, generators."""

from __future__ import annotations

import json

import numpy as np
import pytest

from persmon_planner.instance import InstanceError, instance_from_dict, instance_to_dict, load_instance, save_instance
from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance
from persmon_planner.routing.tsp import tour_length, tsp_tour

DOC = {"name": "t", "vertices": [{"id": "a", "latency": 10, "stay": 2}, {"id": "b", "weight": 3},
                                 {"id": "c", "duration": {"type": "pmf", "values": [1, 2], "probs": [0.5, 0.5]}}],
       "edges": [{"source": "a", "target": "b", "length": 3}, {"source": "b", "target": "c", "length": 4}]}


def test_json_yaml_round_trip(tmp_path):
    inst = instance_from_dict(DOC)
    for suffix in (".json", ".yaml"):
        p = tmp_path / f"i{suffix}"
        save_instance(inst, p)
        back = load_instance(p)
        assert instance_to_dict(back) == instance_to_dict(inst)


def test_metric_closure_and_paths():
    inst = instance_from_dict(DOC)
    # stay at a (2) folds into edges into a: b->a = 3 + 2
    assert inst.length_matrix[1, 0] == 5 and inst.length_matrix[0, 1] == 3
    assert inst.distance[2, 0] == 4 + 5
    assert inst.path(2, 0) == [2, 1, 0]
    assert inst.r[0] == 12 and np.isinf(inst.r[1])  # r(a) + stay(a)


def test_stay_folding_matches_explicit_holds():
    """A robot holding s at v in the original graph has the same latency as the folded walk."""
    from persmon_planner.latency.walks import TimedWalk, latency

    base = {"vertices": [{"id": 0}, {"id": 1}, {"id": 2}],
            "edges": [{"source": 0, "target": 1, "length": 2}, {"source": 1, "target": 2, "length": 3}]}
    folded = json.loads(json.dumps(base))
    folded["vertices"][1]["stay"] = 1.5
    plain = instance_from_dict(base)
    fold = instance_from_dict(folded)
    walk = [0, 1, 2, 1]
    L_hold = latency(plain, [TimedWalk(walk, holds=[0, 1.5, 0, 1.5])])
    L_fold = latency(fold, [TimedWalk(walk)])
    # folded latency of v = original latency + stay(v) (thesis 3.2); others unchanged
    assert L_fold[1] == pytest.approx(L_hold[1] + 1.5)
    assert L_fold[0] == pytest.approx(L_hold[0]) and L_fold[2] == pytest.approx(L_hold[2])


@pytest.mark.parametrize("mut, msg", [
    (lambda d: d["edges"][0].update(length=-1), "edges[0].length: must be a finite number >= 0"),
    (lambda d: d["edges"][0].update(target="zz"), "edges[0].target: unknown vertex 'zz'"),
    (lambda d: d["vertices"][0].update(latency=0), "vertices[0].latency: must be > 0"),
    (lambda d: d["vertices"][1].update(id="a"), "vertices[1].id: duplicate id 'a'"),
    (lambda d: d["vertices"][0].update(colour=1), "vertices[0]: unknown field(s) ['colour']"),
    (lambda d: d["vertices"][2]["duration"].update(probs=[0.5, 0.4]), "vertices[2].duration.probs: must sum to 1"),
    (lambda d: d["vertices"][2].update(duration={"type": "normal"}), "vertices[2].duration.type"),
    (lambda d: d["edges"][1].pop("length"), "edges[1].length: missing"),
    (lambda d: d.update(vertices=[]), "vertices: expected a non-empty list"),
])
def test_bad_instances_name_the_field(mut, msg):
    d = json.loads(json.dumps(DOC))
    mut(d)
    with pytest.raises(InstanceError) as exc:
        instance_from_dict(d)
    assert msg in str(exc.value)


def test_disconnected_graph_is_reported():
    d = {"vertices": [{"id": 0}, {"id": 1}, {"id": 2}], "edges": [{"source": 0, "target": 1, "length": 1}]}
    with pytest.raises(InstanceError, match="not strongly connected"):
        instance_from_dict(d).require_connected()


def test_patrolling_sim_maps_load(bench_maps):
    for p in sorted(bench_maps.glob("*.graph")):
        inst = load_instance(p, latency=1000.0)
        assert inst.n > 1 and inst.strongly_connected, p.name
        assert np.all(inst.r == 1000.0)
    ex = load_instance(bench_maps / "example.graph")
    assert ex.n == 29


def test_knn_generator_integer_connected():
    for seed in range(5):
        inst = random_knn_instance(25, seed=seed)
        assert inst.strongly_connected
        L = np.array([e.length for e in inst.edges])
        assert np.all(L == np.round(L)) and np.all(L >= 1)
        deg = np.isfinite(inst.length_matrix).sum(axis=1)
        assert deg.min() >= 4


def test_latency_constraints_rule():
    inst = random_knn_instance(15, seed=3)
    out = draw_latency_constraints(inst, seed=4, integer=False)
    tsp, k = out.meta["tsp_length"], out.meta["k"]
    assert 4 <= k <= 8
    assert np.all(out.r >= tsp / k - 1e-9) and np.all(out.r <= k * tsp + 1e-9)
    assert tsp == pytest.approx(tour_length(inst.distance, tsp_tour(inst.distance)), rel=0.05)


def test_tsp_tour_optimal_on_small_instances():
    """fast-tsp is exact for n <= 20; compare with brute force on n = 7."""
    from itertools import permutations

    for seed in range(3):
        D = random_knn_instance(7, seed=seed).distance
        best = min(tour_length(D, [0, *p]) for p in permutations(range(1, 7)))
        assert tour_length(D, tsp_tour(D)) == pytest.approx(best)


def test_an_unhashable_vertex_id_is_an_instance_error(fig31):
    """A message's vertex may be any JSON value: a list is refused as an unknown vertex (InstanceError, which
    the nodes log and drop), not a TypeError (a node bug; hypothesis found it through the world's attacks)."""
    import pytest

    from persmon_planner.instance import InstanceError

    for bad in ([], {"a": 1}, [1]):
        with pytest.raises(InstanceError, match="unknown vertex id"):
            fig31.idx(bad)
    assert fig31.idx("b") == 1
