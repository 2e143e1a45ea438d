"""Every reactive strategy patrols every vertex of patrolling_sim maps (a ROS-free event loop)."""

from __future__ import annotations

import pytest
from loop import run

from persmon_planner.idleness import idleness_stats
from persmon_planner.instance.io import load_instance
from persmon_planner.strategies import REACTIVE_ALGORITHMS, STRATEGIES, CommModel


def _need(name):
    if name not in STRATEGIES:
        pytest.fail(f"{name}: not registered")


@pytest.mark.parametrize("name", REACTIVE_ALGORITHMS)
@pytest.mark.parametrize("mapname,robots", [("grid", 4), ("cumberland", 2)])
def test_patrols_every_vertex(bench_maps, name, mapname, robots):
    _need(name)
    inst = load_instance(bench_maps / f"{mapname}.graph")
    horizon = 60.0 * inst.n * 76.0 / robots
    visits = run(inst, name, robots, horizon, seed=3)
    seen = {v for v, _, _ in visits}
    assert seen == set(range(inst.n)), sorted(set(range(inst.n)) - seen)
    again = run(inst, name, robots, horizon, seed=3)
    assert again == visits  # reproducible from the seed
    s = idleness_stats(visits, inst.n)
    assert s["cycles"] >= 1


@pytest.mark.parametrize("name", REACTIVE_ALGORITHMS)
def test_lossy_comm_and_attrition(bench_maps, name):
    _need(name)
    inst = load_instance(bench_maps / "grid.graph")
    horizon = 60.0 * inst.n * 76.0 / 2
    comm = CommModel(loss=0.5, delay=5.0, rng=__import__("numpy").random.default_rng(1))
    visits = run(inst, name, 4, horizon, seed=1, comm=comm, attrition=(horizon / 4,))
    late = {v for v, t, _ in visits if t > horizon / 2}
    assert late == set(range(inst.n))  # three robots left still cover the graph
    assert not any(r == 0 for _, t, r in visits if t > horizon / 4)
