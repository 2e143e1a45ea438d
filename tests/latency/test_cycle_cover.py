"""Minimum cycle cover by tour splitting, and the relaxed partition of Algorithm 1."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from persmon_planner.latency.approx import relaxed_partition
from persmon_planner.routing.cycle_cover import cycle_cover, mst_tour, split_tour
from persmon_planner.routing.tsp import tour_length


def brute_split(D, tour, lam) -> int:
    """Fewest cyclic consecutive segments with closed length <= lam, over every cut set."""
    m = len(tour)
    for k in range(1, m + 1):
        for cuts in itertools.combinations(range(m), k):
            segs = [tour[cuts[i]:cuts[i + 1]] if i + 1 < k else tour[cuts[i]:] + tour[:cuts[0]] for i in range(k)]
            if all(tour_length(D, s) <= lam + 1e-9 for s in segs):
                return k
    raise AssertionError


@pytest.mark.parametrize("seed", range(10))
def test_split_is_optimal_for_the_tour(seed):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 10, (8, 2))
    D = cdist(xy, xy)
    tour = list(rng.permutation(8))
    lam = rng.uniform(5, 25)
    segs = split_tour(D, tour, lam)
    assert sorted(v for s in segs for v in s) == list(range(8))
    assert all(tour_length(D, s) <= lam + 1e-9 for s in segs)
    assert len(segs) == brute_split(D, tour, lam)


@pytest.mark.parametrize("seed", range(5))
def test_cycle_cover_covers_with_short_cycles(seed):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 100, (40, 2))
    D = cdist(xy, xy)
    verts = list(range(0, 40, 2))
    lam = 60.0
    cyc = cycle_cover(D, verts, lam)
    assert sorted(v for c in cyc for v in c) == verts
    assert all(tour_length(D, c) <= lam + 1e-9 for c in cyc)
    # the docstring's counting bound, per threshold component c (u, v share a cycle only if
    # D[u,v] + D[v,u] <= lam): at most 4 l(T_c)/lam + 1 cycles with l(T_c) <= 2 MST(c) (the tour is
    # no longer than the shortcut doubled MST); and at least one cycle per component
    from scipy.sparse.csgraph import connected_components, minimum_spanning_tree

    sub = D[np.ix_(verts, verts)]
    ncomp, lab = connected_components((sub + sub.T <= lam).astype(int), directed=False)
    bound = 0.0
    for c in range(ncomp):
        idx = np.nonzero(lab == c)[0]
        mst = minimum_spanning_tree(np.where(sub[np.ix_(idx, idx)] > 0, sub[np.ix_(idx, idx)], 0)).sum()
        bound += np.floor(4 * 2 * mst / lam) + 1
    assert ncomp <= len(cyc) <= bound, (ncomp, len(cyc), bound)
    assert all(len({int(lab[verts.index(v)]) for v in c}) == 1 for c in cyc)  # no cycle spans two components


def test_far_clusters_get_separate_cycles():
    xy = np.array([[0, 0], [1, 0], [0, 1], [100, 0], [101, 0], [100, 1]], float)
    D = cdist(xy, xy)
    cyc = cycle_cover(D, list(range(6)), 10.0)
    assert sorted(sorted(c) for c in cyc) == [[0, 1, 2], [3, 4, 5]]


def test_mst_tour_within_twice_mst():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 10, (30, 2))
    D = cdist(xy, xy)
    from scipy.sparse.csgraph import minimum_spanning_tree
    t = mst_tour(D)
    assert sorted(t) == list(range(30))
    assert tour_length(D, t) <= 2 * minimum_spanning_tree(D).sum() + 1e-9


def test_relaxed_partition_bounds_and_power_of_two_rule():
    r = np.array([1.0, 1.5, 2.0, 3.9, 4.0, np.inf])
    parts = relaxed_partition(r)
    # rho = 4 is a power of two -> rho = 5 -> ceil(log2 5) = 3 parts
    assert [p.tolist() for p in parts] == [[0, 1], [2, 3], [4]]
    rmin = 1.0
    for i, p in enumerate(parts, start=1):
        assert np.all((rmin * 2 ** (i - 1) <= r[p]) & (r[p] < rmin * 2 ** i))
    assert [p.tolist() for p in relaxed_partition(np.array([3.0, 3.0]))] == [[0, 1]]
    assert [p.tolist() for p in relaxed_partition(np.array([2.0, 5.0]))] == [[0], [1]]  # rho 2.5: 2 parts
    assert relaxed_partition(np.array([np.inf])) == []
