"""The incremental insertion and drop-one local search of the orienteering heuristic against the
straightforward versions they replace (full re-scan of every edge for every pool vertex after each
insertion; every drop-one trial refilled from scratch; 2-opt gains re-read from D after each move).
Same paths, ties included (integer distances make many), on small random instances."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse.csgraph import shortest_path
from scipy.spatial.distance import cdist

from persmon_planner.routing import orienteering as orm

EPS = 1e-9


def ref_insert(D, path, pool, prize, budget, power=1.0):
    """Reference: re-scan every (edge, pool vertex) pair after each insertion."""
    path, pool = list(path), list(pool)
    length = orm.path_length(D, path)
    while pool:
        best = None
        for j, v in enumerate(pool):
            exs = [D[path[i], v] + D[v, path[i + 1]] - D[path[i], path[i + 1]] for i in range(len(path) - 1)]
            i = int(np.argmin(exs))  # first cheapest edge
            ex = exs[i]
            if length + ex > budget + EPS:
                continue
            ratio = prize[v] / max(ex, 1e-12) ** power
            if best is None or ratio > best[0]:  # first best in pool order
                best = (ratio, j, i, ex)
        if best is None:
            break
        _, j, i, ex = best
        path.insert(i + 1, pool.pop(j))
        length += ex
    return path


def ref_two_opt(D, path):
    """Reference: best-improvement 2-opt with fixed ends, every gain re-read from D after each move."""
    p = list(path)
    while len(p) >= 4:
        best, move = 1e-9, None
        for i in range(len(p) - 1):
            for j in range(i + 1, len(p) - 1):
                g = D[p[i], p[i + 1]] + D[p[j], p[j + 1]] - D[p[i], p[j]] - D[p[i + 1], p[j + 1]]
                if g > best:  # first largest in (i, j) order
                    best, move = g, (i, j)
        if move is None:
            break
        i, j = move
        p[i + 1:j + 1] = p[i + 1:j + 1][::-1]
    return p


def ref_local_search(D, path, cand, prize, budget, symmetric, max_rounds):
    """Reference: every drop-one trial refilled by :func:`ref_insert` from the candidates off the trial."""
    for _ in range(max_rounds):
        if symmetric:
            path = ref_two_opt(D, path)
        path = ref_insert(D, path, [c for c in cand if c not in path], prize, budget)
        improved = False
        if len(path) > 2:
            P = np.asarray(path)
            save = D[P[:-2], P[1:-1]] + D[P[1:-1], P[2:]] - D[P[:-2], P[2:]]
            base = orm._prize(prize, path)
            for k in np.argsort(-(save / np.maximum(prize[P[1:-1]], 1e-12))):
                trial = path[:k + 1] + path[k + 2:]
                trial = ref_insert(D, trial, [c for c in cand if c not in trial and c != path[k + 1]], prize, budget)
                if orm._prize(prize, trial) > base + 1e-12:
                    path, improved = trial, True
                    break
        if not improved:
            break
    return path


def ref_heuristic(D, s, t, budget, cand, prize, powers=(0.5, 1.0, 2.0), max_rounds=30):
    cand = [c for c in cand if c not in (s, t)]
    symmetric = bool(np.allclose(D, D.T))
    best = [s, t]
    for pw in powers:
        path = ref_local_search(D, ref_insert(D, [s, t], cand, prize, budget, pw), cand, prize, budget, symmetric,
                                max_rounds)
        v, bv = orm._prize(prize, path), orm._prize(prize, best)
        if v > bv + 1e-12 or (abs(v - bv) <= 1e-12 and orm.path_length(D, path) < orm.path_length(D, best)):
            best = path
    return best


def case(seed: int, n: int, kind: str):
    rng = np.random.default_rng(seed)
    if kind == "euclid":
        xy = rng.uniform(0, 10, (n, 2))
        D = cdist(xy, xy)
    elif kind == "grid":  # integer lengths: many equal insertion costs
        xy = rng.integers(0, 6, (n, 2)).astype(float)
        D = np.abs(xy[:, None, :] - xy[None, :, :]).sum(axis=2)
    else:  # directed: a closure of random arc lengths (no 2-opt)
        W = rng.integers(1, 8, (n, n)).astype(float)
        D = shortest_path(W, directed=True)
    prize = rng.uniform(0.1, 1, n) if kind != "grid" else rng.integers(1, 4, n).astype(float)
    budget = D[0, 1] + rng.uniform(0.3, 1.5) * D.max() * 2
    return D, prize, float(budget)


@pytest.mark.parametrize("kind", ["euclid", "grid", "directed"])
@pytest.mark.parametrize("seed", range(8))
def test_insert_greedy_equals_reference(kind, seed):
    D, prize, budget = case(seed, 25, kind)
    pool = list(range(2, len(D)))
    for power in (0.5, 1.0, 2.0):
        assert orm._insert_greedy(D, [0, 1], pool, prize, budget, power) == ref_insert(D, [0, 1], pool, prize,
                                                                                       budget, power)
    # from a longer path
    start = [0, 5, 9, 1]
    pool = [v for v in range(2, len(D)) if v not in start]
    budget = orm.path_length(D, start) + budget / 2
    assert orm._insert_greedy(D, start, pool, prize, budget) == ref_insert(D, start, pool, prize, budget)


@pytest.mark.parametrize("kind", ["euclid", "grid", "directed"])
@pytest.mark.parametrize("seed", range(6))
def test_heuristic_equals_reference(kind, seed):
    D, prize, budget = case(100 + seed, 22, kind)
    for frac in (0.25, 0.6):
        b = D[0, 1] + frac * (budget - D[0, 1])
        cand = list(range(2, len(D)))
        got = orm.orienteering_heuristic(D, 0, 1, b, cand, prize)
        assert got == ref_heuristic(D, 0, 1, b, cand, prize)
        assert orm.path_length(D, got) <= b + EPS


def test_top3_and_drop_start_match_a_rescan():
    """The drop-one start (cheapest edge of each pool vertex on the path without one vertex)."""
    D, prize, budget = case(7, 30, "grid")
    P = np.array([0, 4, 8, 12, 3, 17, 1])
    q = np.array([v for v in range(len(D)) if v not in P])
    Dt = orm.transpose_for(D)
    top = orm._top3(orm.insertion_costs(D, Dt, P, q))
    for k in range(len(P) - 2):
        pos, ex = orm._drop_start(top, k, D[P[k], q] + D[q, P[k + 2]] - D[P[k], P[k + 2]])
        T = np.delete(P, k + 1)
        E = orm.insertion_costs(D, Dt, T, q)
        assert np.array_equal(pos, np.argmin(E, axis=0))
        assert np.array_equal(ex, E.min(axis=0))


@pytest.mark.parametrize("seed", range(6))
def test_two_opt_equals_reference(seed):
    rng = np.random.default_rng(seed)
    for kind in ("euclid", "grid"):
        D, _, _ = case(200 + seed, 30, kind)
        path = [0, *rng.permutation(np.arange(2, 30))[:20].tolist(), 1]
        got = orm._two_opt_path(D, path)
        assert got == ref_two_opt(D, path)
        assert orm.path_length(D, got) <= orm.path_length(D, path) + 1e-12
        # symmetric only to rounding (what is_symmetric accepts): the masked branch, not the mirrored one
        Dn = D + 1e-12 * np.triu(rng.random(D.shape), 1)
        assert not np.array_equal(Dn, Dn.T)
        assert orm._two_opt_path(Dn, path) == ref_two_opt(Dn, path)
