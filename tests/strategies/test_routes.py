"""cgg, msp, ahpa: shared tours, partitions and Voronoi cells against brute force on tiny graphs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from graphs import graph, path

from persmon_planner.routing.tsp import tour_length
from persmon_planner.strategies import make_strategy
from persmon_planner.strategies.routes import balanced_partition, closed_walk, shared_tour, voronoi_cells


def _is_closed_walk(inst, w):
    return len(w) >= 2 and all(b in inst.neighbours(a) for a, b in zip(w, w[1:] + w[:1]))


@pytest.mark.parametrize("seed", range(5))
def test_shared_tour_near_brute_force_and_deterministic(seed):
    rng = np.random.default_rng(seed)
    P = rng.uniform(0, 10, (7, 2))
    D = np.linalg.norm(P[:, None] - P[None], axis=2)
    t = shared_tour(D)
    assert sorted(t) == list(range(7)) and t[0] == 0
    best = min(tour_length(D, [0, *p]) for p in itertools.permutations(range(1, 7)))
    assert tour_length(D, t) <= 1.1 * best + 1e-9
    assert shared_tour(D) == t


def test_cgg_every_robot_follows_the_same_cycle():
    # a 6-cycle with a chord: the tour is the Hamiltonian 6-cycle
    inst = graph([(0, 1, 1), (1, 2, 1), (2, 3, 1), (3, 4, 1), (4, 5, 1), (5, 0, 1), (0, 3, 5)])
    w = closed_walk(inst, range(6))
    assert _is_closed_walk(inst, w) and sorted(w) == list(range(6))
    a = make_strategy("cgg", inst, 0, [0, 1], {}, np.random.default_rng(0))
    b = make_strategy("cgg", inst, 1, [0, 1], {}, np.random.default_rng(1))
    assert a.walk == b.walk == w
    seq, v = [], 2
    for t in range(7):
        v = a.on_arrival(v, float(t))
        seq.append(v)
    k = w.index(2)
    assert seq == [w[(k + 1 + i) % 6] for i in range(7)]


def test_cgg_walk_on_a_tree_revisits():
    inst = graph([(0, 1, 1), (0, 2, 1), (0, 3, 1)])   # a star has no Hamiltonian cycle
    w = closed_walk(inst, range(4))
    assert _is_closed_walk(inst, w) and set(w) == {0, 1, 2, 3} and len(w) == 6


def test_balanced_partition_path_and_grid():
    assert balanced_partition(path(6), [0, 5]) == [[0, 1, 2], [3, 4, 5]]
    # smallest part first (ties: lower index): 0 takes 1, 6 takes 5, 3 takes 2 (tie with 4: lower
    # position); then part 0 has no free neighbour, so part 1 takes 4
    assert balanced_partition(path(7), [0, 6, 3]) == [[0, 1], [4, 5, 6], [2, 3]]
    # 4 x 4 grid, seeds at the corners: four 2 x 2 blocks
    idx = {(i, j): 4 * i + j for i in range(4) for j in range(4)}
    edges = [(idx[i, j], idx[i + di, j + dj], 1) for (i, j) in idx for di, dj in ((0, 1), (1, 0))
             if (i + di, j + dj) in idx]
    g = graph(edges)
    parts = balanced_partition(g, [idx[0, 0], idx[0, 3], idx[3, 0], idx[3, 3]])
    assert sorted(map(len, parts)) == [4, 4, 4, 4]
    assert parts[0] == sorted([idx[0, 0], idx[0, 1], idx[1, 0], idx[1, 1]])


def test_msp_own_part_and_repartition_on_attrition():
    inst = path(6)
    s = make_strategy("msp", inst, 1, [0, 1], {"start": [0, 5]}, np.random.default_rng(0))
    assert s.part == [3, 4, 5]
    assert s.walk == [3, 4, 5, 4]
    # starting outside its part the robot walks to it first
    s.start(1, 0.0)
    assert s.on_arrival(1, 0.0) == 2
    assert s.on_arrival(2, 1.0) == 3
    assert s.on_arrival(3, 2.0) == 4
    s.on_team_change([1], 3.0)
    assert s.part == list(range(6))
    with pytest.raises(ValueError, match=r"params\.start"):
        make_strategy("msp", inst, 0, [0, 1], {"start": [0]}, np.random.default_rng(0))


def test_voronoi_cells_brute_force_and_ahpa_recomputes():
    inst = path(7)
    origins = {0: 0, 1: 6, 2: 3}
    cells = voronoi_cells(inst, origins)
    D = inst.distance
    for v in range(7):   # independent: the nearest origin, ties to the lower robot id
        want = min(origins, key=lambda r: (D[origins[r], v], r))
        assert v in cells[want]
    assert cells == {0: [0, 1], 1: [5, 6], 2: [2, 3, 4]}
    s = make_strategy("ahpa", inst, 1, [0, 1, 2], {"start": [0, 6, 3]}, np.random.default_rng(0))
    assert s.cell == [5, 6]
    s.start(6, 0.0)
    assert s.on_arrival(6, 0.0) == 5
    s.on_team_change([0, 1], 1.0)     # robot 2 lost: 3 is equidistant from 0 and 6 -> robot 0
    assert s.cell == [4, 5, 6]
    assert s.on_arrival(5, 1.0) in (4, 6)
    seen = set()
    v = 5
    for t in range(2, 12):
        v = s.on_arrival(v, float(t))
        seen.add(v)
    assert seen == {4, 5, 6}
