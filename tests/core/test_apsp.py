"""The metric closure of small instances without scipy (instance.model.dijkstra_all) against scipy's Dijkstra."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from persmon_planner.instance.model import SMALL_APSP, dijkstra_all


def scipy_apsp(L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    finite = np.isfinite(L)
    g = csr_matrix((L[finite], np.nonzero(finite)), shape=L.shape)
    return shortest_path(g, method="D", directed=True, return_predecessors=True)


def random_lengths(n: int, p: float, rng: np.random.Generator, integer: bool) -> np.ndarray:
    L = np.where(rng.random((n, n)) < p, rng.integers(1, 9, (n, n)) if integer else rng.random((n, n)) * 10 + 0.01,
                 np.inf).astype(float)
    np.fill_diagonal(L, np.inf)
    return L


@pytest.mark.parametrize("seed", range(40))
def test_distances_equal_scipy_exactly_and_predecessors_give_shortest_paths(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    # sparse and dense graphs, some not strongly connected; integer lengths make many exact ties
    L = random_lengths(n, float(rng.choice([0.03, 0.1, 0.4])), rng, integer=bool(seed % 2))
    d, pred = dijkstra_all(L)
    d_ref, pred_ref = scipy_apsp(L)
    assert np.array_equal(d, d_ref)  # the same floats, inf where unreachable
    assert np.array_equal(pred < 0, pred_ref < 0)
    for i in range(n):  # every predecessor chain is a path of exactly the distance
        for j in range(n):
            if i == j or not np.isfinite(d[i, j]):
                continue
            length, v = 0.0, j
            steps = []
            while v != i:
                steps.append((int(pred[i, v]), v))
                v = int(pred[i, v])
            for a, b in reversed(steps):
                length += L[a, b]
            assert length == d[i, j]


def test_large_instance_takes_scipy_and_both_agree():
    from persmon_planner.instance.generate import random_knn_instance

    rng = np.random.default_rng(3)
    L = random_lengths(SMALL_APSP + 50, 0.05, rng, integer=False)
    assert np.array_equal(dijkstra_all(L)[0], scipy_apsp(L)[0])
    inst = random_knn_instance(SMALL_APSP + 10, seed=1)
    M = inst.length_matrix.copy()
    np.fill_diagonal(M, np.inf)
    assert np.array_equal(inst.distance, scipy_apsp(M)[0])
    small = random_knn_instance(30, seed=1)
    M = small.length_matrix.copy()
    np.fill_diagonal(M, np.inf)
    assert np.array_equal(small.distance, scipy_apsp(M)[0])
