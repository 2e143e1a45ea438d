"""The sim engine against hand-worked runs and independent recomputations (no ROS)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from persmon_planner.experiment.config import parse_config
from persmon_planner.experiment.metrics import metrics
from persmon_planner.experiment.runner import load_map, run_one
from persmon_planner.experiment.sim import run_cell, walk_plan
from persmon_planner.latency.robustness import NoiseModel, base_traversal


@pytest.fixture
def triangle(tmp_path):
    """a -1- b -2- c -3- a, unit speed: one robot's tour takes 6 sim s."""
    doc = {"name": "tri", "vertices": [{"id": v, "x": x, "y": y, "latency": 10} for v, x, y in
                                       (("a", 0, 0), ("b", 1, 0), ("c", 1, 2))],
           "edges": [{"source": s, "target": t, "length": w} for s, t, w in (("a", "b", 1), ("b", "c", 2),
                                                                               ("c", "a", 3))]}
    p = tmp_path / "tri.json"
    p.write_text(json.dumps(doc))
    return p


def one(doc: dict):
    (cell,) = parse_config(doc).cells()
    return load_map(cell), cell


def test_walk_on_a_triangle_by_hand(triangle):
    inst, cell = one({"maps": str(triangle), "algorithms": "tsp-spacing", "robots": 1, "duration": 60})
    run = run_cell(inst, cell)
    v, a, d, r = run.arrays()
    assert len(v) == 30  # 3 visits per 6 s tour, 10 tours in [0, 60)
    for k in range(3):  # every vertex every 6 s exactly
        assert np.allclose(np.diff(a[v == k]), 6.0)
    m = metrics(inst, v, a, d, r, 60.0)
    # idleness (peer): every interval after a vertex's first visit is 6 s
    assert m["idleness.avg"] == pytest.approx(6.0) and m["idleness.max"] == pytest.approx(6.0)
    assert m["idleness.stddev"] == pytest.approx(0.0)
    assert m["latency.max"] == pytest.approx(6.0) and m["latency.max_weighted"] == pytest.approx(0.6)
    assert m["violations"] == 0 and m["visits"] == 30
    # two robots spaced on the same tour: every vertex every 3 s
    inst, cell = one({"maps": str(triangle), "algorithms": "tsp-spacing", "robots": 2, "duration": 60})
    v, a, d, r = run_cell(inst, cell).arrays()
    m = metrics(inst, v, a, d, r, 60.0)
    assert m["idleness.avg"] == pytest.approx(3.0) and m["idleness.max"] == pytest.approx(3.0)


def test_base_motion_is_schedule_keeping_on_base_sims_draws(maps):
    doc = {"maps": str(maps / "example.graph"), "graph_latency": 2000, "algorithms": "tsp-spacing", "robots": 2,
           "seeds": 3, "duration": 2000}
    inst, ideal = one(doc)
    plan = walk_plan(inst, ideal).to_json()
    iv = run_cell(inst, ideal, plan).arrays()
    # no noise: base motion is the plan, visit for visit
    _, still = one({**doc, "motion": "base"})
    bv = run_cell(inst, still, plan).arrays()
    assert np.array_equal(iv[0], bv[0]) and np.allclose(iv[1], bv[1]) and np.allclose(iv[2], bv[2])
    # noise: the Lindley rule (leave at max(arrival, planned departure)) on base_sim's stream, recomputed here
    _, noisy = one({**doc, "motion": "base", "speed_cv": 0.3, "stop_rate": 0.02, "stop_mean": 4})
    nv = run_cell(inst, noisy, plan).arrays()
    noise = NoiseModel(0.3, 0.02, 4)
    for k in (0, 1):
        ideal_k = [(x, p, q) for x, p, q, rr in zip(*iv) if rr == k]  # planned visits (the ideal run)
        got = [(x, p, q) for x, p, q, rr in zip(*nv) if rr == k]
        rng = np.random.default_rng(3 * 100 + k)
        dep, prev = 0.0, None
        if ideal_k[0][1] <= 0:  # holding at its first vertex at time 0: that visit is on time
            assert got[0] == ideal_k[0]
            base_traversal(noise, rng, 0.0)  # its goal is the vertex it stands at: a zero move, still drawn
            dep, prev = ideal_k[0][2], ideal_k[0][0]
        for i in range(0 if prev is None else 1, len(got)):
            # mid-edge at time 0: the rest of the edge, which at unit speed is the planned arrival
            length = ideal_k[i][1] if prev is None else inst.distance[prev, ideal_k[i][0]]
            move, stops = base_traversal(noise, rng, float(length))
            arr = dep + move + sum(s for _, s in stops)
            dep, prev = max(arr, ideal_k[i][2]), ideal_k[i][0]
            assert got[i][0] == ideal_k[i][0]
            assert got[i][1] == pytest.approx(arr, abs=1e-9) and got[i][2] == pytest.approx(dep, abs=1e-9)
        assert len(got) > 20
    assert not np.allclose(nv[1][:20], iv[1][:20])


def test_reactive_moves_along_edges_and_attrition(maps):
    doc = {"maps": str(maps / "grid.graph"), "algorithms": "hcr", "robots": 3, "seeds": 5, "duration": 3000}
    inst, cell = one(doc)
    run = run_cell(inst, cell)
    v, a, _d, r = run.arrays()
    L = inst.length_matrix
    for k in range(3):
        vk, ak = v[r == k], a[r == k]
        assert vk.size > 20
        assert all(np.isfinite(L[x, y]) and x != y for x, y in zip(vk[:-1], vk[1:]))  # neighbours
        assert np.allclose(np.diff(ak), L[vk[:-1], vk[1:]])  # unit speed, no waiting
    again = run_cell(inst, cell).arrays()
    assert all(np.array_equal(x, y) for x, y in zip(run.arrays(), again))  # reproducible from the seed
    inst, cell = one({**doc, "attrition": [[1000, 2000]]})  # one setting of two losses
    run = run_cell(inst, cell)
    v, a, _d, r = run.arrays()
    assert run.robots_lost == 2
    assert a[r == 0].max() < 1000 and a[r == 1].max() < 2000 and a[r == 2].max() > 2900  # lowest id first


def test_failed_cell_is_a_row_not_a_crash(triangle):
    (cell,) = parse_config({"maps": str(triangle), "algorithms": "regions", "robots": 1, "duration": 10}).cells()
    res = run_one(cell.params, "sim")
    assert res["row"]["status"] == "failed" and "duration" in res["row"]["reason"]  # no event data for Markov
