"""s-t orienteering: a path from s to t of length at most B maximising the prize collected.

Used by OrienteeringGreedy (thesis Algorithm 2, line 17), which calls it once per walk step.

* :func:`orienteering_exact` - dynamic programming over subsets (Held-Karp): ``best[S, j]`` is
  the shortest path from s through exactly the candidate set S ending at j.  O(2^k k^2) time and
  O(2^k k) memory for k candidates, vectorised by subset size.  Exact (ties: fewer length).
* :func:`orienteering_heuristic` - greedy insertion by prize per added length (three
  exponents on the length, the best result kept), then 2-opt, vertex swap (drop one, refill) and
  re-insertion until no move improves.  Returns a feasible path; no guarantee.
* :func:`orienteering` - the exact method for at most ``exact_max`` candidates, else the
  heuristic.  The default switch point comes from ``bench/latency.py --orienteering`` on this
  machine (see bench/README.md).

``D`` is a metric (triangle inequality) matrix over all vertices; candidates are positions in it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EXACT_MAX = 14  # measured switch point: exact DP <= ~50 ms per call up to here, see bench/README.md
_EPS = 1e-9


def is_symmetric(D: np.ndarray) -> bool:
    """Whether D equals its transpose (to ``np.allclose``'s tolerance)."""
    return bool(np.allclose(D, D.T))


def path_length(D: np.ndarray, path: list[int]) -> float:
    if len(path) < 2:
        return 0.0
    p = np.asarray(path)
    return float(D[p[:-1], p[1:]].sum())


def _prize(prize: np.ndarray, path: list[int]) -> float:
    return float(prize[path[1:-1]].sum()) if len(path) > 2 else 0.0


def orienteering_exact(D: np.ndarray, s: int, t: int, budget: float, cand: list[int],
                       prize: np.ndarray) -> list[int]:
    """Optimal s-t path of length <= budget over candidate vertices ``cand`` (s, t excluded)."""
    cand = [int(c) for c in cand if c != s and c != t]
    k = len(cand)
    if D[s, t] > budget + _EPS:
        raise ValueError("orienteering: budget below the direct s-t distance")
    if k == 0:
        return [s, t]
    if k > 20:
        raise ValueError(f"orienteering_exact: {k} candidates, at most 20 supported (O(2^k k^2))")
    c = np.asarray(cand)
    Dc = D[np.ix_(c, c)]
    from_s, to_t = D[s, c], D[c, t]
    limit = budget + _EPS - to_t  # a path ending at j must have length <= limit[j]
    N = 1 << k
    best = np.full((N, k), np.inf)
    pred = np.full((N, k), -1, dtype=np.int64)
    single = 1 << np.arange(k)
    ok = from_s <= limit
    best[single[ok], np.arange(k)[ok]] = from_s[ok]
    popcount = np.zeros(N, dtype=np.int64)
    for b in range(k):
        popcount += (np.arange(N) >> b) & 1
    for size in range(1, k):
        S = np.nonzero(popcount == size)[0]
        B = best[S]  # (|S|, k)
        live = np.isfinite(B).any(axis=1)
        S, B = S[live], B[live]
        if len(S) == 0:
            break
        # extend by j not in S: cost[s_idx, i, j] = B[s_idx, i] + Dc[i, j]
        cost = B[:, :, None] + Dc[None, :, :]
        arg = np.argmin(cost, axis=1)  # (|S|, k) best predecessor i for each j
        val = np.take_along_axis(cost, arg[:, None, :], axis=1)[:, 0, :]
        member = (S[:, None] >> np.arange(k)[None, :]) & 1
        val = np.where((member == 0) & (val <= limit[None, :]), val, np.inf)
        rows, js = np.nonzero(np.isfinite(val))
        if len(rows) == 0:
            break
        tgt = S[rows] | (1 << js)
        v = val[rows, js]
        # several (S, j) never map to the same (S | j, j) pair twice since S = target - j
        better = v < best[tgt, js]
        best[tgt[better], js[better]] = v[better]
        pred[tgt[better], js[better]] = arg[rows, js][better]
    total = best + to_t[None, :]
    feas = total <= budget + _EPS
    if not feas.any():
        return [s, t]
    pz = prize[c]
    subset_prize = (((np.arange(N)[:, None] >> np.arange(k)[None, :]) & 1) * pz[None, :]).sum(axis=1)
    score = np.where(feas, subset_prize[:, None], -np.inf)
    top = score.max()
    if top <= 0:
        return [s, t]
    # among optimal prize, shortest
    cand_mask = score >= top - 1e-12
    lengths = np.where(cand_mask, total, np.inf)
    m, j = np.unravel_index(int(np.argmin(lengths)), lengths.shape)
    seq = []
    while m:
        seq.append(int(c[j]))
        pj = int(pred[m, j])
        m &= ~(1 << int(j))
        j = pj
    return [s] + seq[::-1] + [t]


def insertion_costs(D: np.ndarray, Dt: np.ndarray, path: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``E[i, j] = D[p_i, q_j] + D[q_j, p_{i+1}] - D[p_i, p_{i+1}]``: extra length of q_j on edge i.

    ``Dt`` is D transposed (D itself when D is exactly symmetric: row gathers are the fast ones).
    """
    a, b = path[:-1], path[1:]
    rows = D[np.ix_(path, q)]
    back = rows if Dt is D else Dt[np.ix_(path, q)]
    return rows[:-1] + back[1:] - D[a, b][:, None]


def _edge_costs(D: np.ndarray, Dt: np.ndarray, a: int, b: int, q: np.ndarray) -> np.ndarray:
    return D[a, q] + Dt[b, q] - D[a, b]


def transpose_for(D: np.ndarray) -> np.ndarray:
    """D itself if exactly symmetric, else its transpose (the ``Dt`` of :func:`insertion_costs`)."""
    return D if np.array_equal(D, D.T) else D.T


@dataclass
class _Inserted:
    path: list[int]
    length: float
    q: np.ndarray  # pool vertices not inserted, in pool order
    pos: np.ndarray  # their cheapest edge on ``path`` (lowest index on ties)
    ex: np.ndarray  # and its extra length


def _insert(D: np.ndarray, Dt: np.ndarray, path: list[int], q: np.ndarray, prize: np.ndarray, budget: float,
            power: float = 1.0, best: tuple[np.ndarray, np.ndarray] | None = None) -> _Inserted:
    """:func:`_insert_greedy` on a pool array, also returning the pool's final insertion state."""
    path = list(path)
    q = np.asarray(q, dtype=np.int64)
    length = path_length(D, path)
    if len(q) == 0 or len(path) < 2:
        return _Inserted(path, length, q, np.zeros(len(q), dtype=np.int64), np.full(len(q), np.inf))
    if best is None:
        E = insertion_costs(D, Dt, np.asarray(path), q)
        pos = np.argmin(E, axis=0)
        ex = E[pos, np.arange(len(q))]
    else:
        pos, ex = best[0].copy(), best[1].copy()
    alive = np.ones(len(q), dtype=bool)
    pz = prize[q]
    limit = budget + _EPS
    while True:
        fits = alive & (length + ex <= limit)
        if not fits.any():
            break
        ratio = np.where(fits, pz / np.maximum(ex, 1e-12) ** power, -np.inf)
        b = int(np.argmax(ratio))
        e, v = int(pos[b]), int(q[b])
        left, right = path[e], path[e + 1]
        path.insert(e + 1, v)
        length += float(ex[b])
        alive[b] = False
        stale = alive & (pos == e)
        pos[pos > e] += 1
        keep = alive & ~stale
        for k, (u, w) in ((e, (left, v)), (e + 1, (v, right))):
            c = _edge_costs(D, Dt, u, w, q)
            better = keep & ((c < ex) | ((c == ex) & (k < pos)))
            ex = np.where(better, c, ex)
            pos = np.where(better, k, pos)
        if stale.any():
            idx = np.nonzero(stale)[0]
            E = insertion_costs(D, Dt, np.asarray(path), q[idx])
            p = np.argmin(E, axis=0)
            pos[idx], ex[idx] = p, E[p, np.arange(len(idx))]
    return _Inserted(path, length, q[alive], pos[alive], ex[alive])


def _insert_greedy(D: np.ndarray, path: list[int], pool: list[int] | np.ndarray, prize: np.ndarray, budget: float,
                   power: float = 1.0, best: tuple[np.ndarray, np.ndarray] | None = None,
                   Dt: np.ndarray | None = None) -> list[int]:
    """Insert pool vertices one at a time, best prize / extra length^power first, while within budget.

    Each pool vertex keeps its cheapest insertion edge (lowest edge index on ties) and its extra
    length; an insertion replaces one edge by two, so only the vertices whose cheapest edge was the
    replaced one are re-scanned over the whole path, the others compare against the two new edges.
    O(|pool|) per insertion plus the re-scans, against O(|path| |pool|) for a full re-scan; the
    result is the full re-scan's (same ties; ``tests/latency/test_orienteering_insertion.py`` checks
    it against that straightforward reference).  ``best``: the initial (edge index, extra length)
    per pool vertex if the caller has it (:func:`_local_search`).
    """
    return _insert(D, D.T if Dt is None else Dt, path, np.asarray(pool, dtype=np.int64), prize, budget, power,
                   best).path


def _top3(E: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column the three smallest (value, row) in (value, row) order, padded with (inf, -1)."""
    m = E.shape[1]
    vals = np.full((3, m), np.inf)
    rows = np.full((3, m), -1, dtype=np.int64)
    work = E.copy()
    cols = np.arange(m)
    for k in range(min(3, E.shape[0])):
        r = np.argmin(work, axis=0)
        vals[k], rows[k] = work[r, cols], r
        work[r, cols] = np.inf
    return vals, rows


def _drop_start(top: tuple[np.ndarray, np.ndarray], k: int, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cheapest insertion (edge, extra) of each pool vertex on a path P without P[k + 1].

    ``top``: :func:`_top3` of the pool's insertion costs on P; ``c``: their costs on the new edge
    (P[k], P[k + 2]), which replaces edges k and k + 1 (edges after them move down by one).
    """
    vals, rows = top
    ok = (rows != k) & (rows != k + 1) & (rows >= 0)
    first = np.argmax(ok, axis=0)
    cols = np.arange(len(c))
    has = ok[first, cols]
    val = np.where(has, vals[first, cols], np.inf)
    row = rows[first, cols]
    row = np.where(row > k + 1, row - 1, row)
    new = ~has | (c < val) | ((c == val) & (k < row))
    return np.where(new, k, row), np.where(new, c, val)


def _two_opt_path(D: np.ndarray, path: list[int]) -> list[int]:
    """2-opt with both ends fixed (reverses interior segments; for symmetric D), best move first.

    Works on the path's own distance matrix in path order (gains are two shifted slices of it), in
    buffers reused across moves: a reversal of positions i+1..j reverses those rows and columns of the
    matrix in place (2 (j - i) n copies, not an n^2 gather), and on an exactly symmetric matrix the gain
    matrix is symmetric, so the lower triangle needs no mask (its first maximum in row order is the
    upper triangle's).  The same moves, in the same order, as recomputing everything each time
    (tests/latency/test_orienteering_insertion.py); at n = 5000 it was 22 of the planner's 53 s.
    """
    n = len(path)
    if n < 4:
        return list(path)
    p = np.array(path)
    M = D[np.ix_(p, p)]  # M[x, y] = D[p_x, p_y] in path order, kept in that order below
    exact = bool(np.array_equal(M, M.T))
    upper = None if exact else np.triu(np.ones((n - 1, n - 1)), 1)
    gain = np.empty((n - 1, n - 1))
    while True:
        # gain of reversing positions i+1..j: D[a_i,b_i] + D[a_j,b_j] - D[a_i,a_j] - D[b_i,b_j]
        d_ab = np.diagonal(M, 1)
        np.add(d_ab[:, None], d_ab[None, :], out=gain)
        np.subtract(gain, M[:-1, :-1], out=gain)
        np.subtract(gain, M[1:, 1:], out=gain)
        if exact:
            np.fill_diagonal(gain, 0.0)
        else:
            gain *= upper
        i, j = np.unravel_index(int(np.argmax(gain)), gain.shape)
        i, j = min(i, j), max(i, j)
        if not gain[i, j] > 1e-9:
            break
        p[i + 1:j + 1] = p[i + 1:j + 1][::-1].copy()
        M[i + 1:j + 1] = M[i + 1:j + 1][::-1].copy()
        M[:, i + 1:j + 1] = M[:, i + 1:j + 1][:, ::-1].copy()
    return [int(v) for v in p]


def _local_search(D: np.ndarray, path: list[int], cand: list[int] | np.ndarray, prize: np.ndarray, budget: float,
                  symmetric: bool, max_rounds: int, Dt: np.ndarray | None = None) -> list[int]:
    """2-opt to free length, re-insert, then drop-one-and-refill swaps, until nothing improves.

    Every drop-one trial refills from the same pool (the candidates off the path).  Its start
    (cheapest edge per pool vertex) comes from the top three edges of the full path per vertex and
    the one new edge.  A pool vertex whose cheapest insertion into the trial already exceeds the
    trial's slack is left out of it: with D metric no later insertion can make it fit (any path
    through the trial's vertices in order and that vertex is at least as long), so the trial is the
    same as with the whole pool.  Those vertices are the many; their top three are not computed.
    """
    Dt = D.T if Dt is None else Dt
    cand_arr = np.asarray(cand, dtype=np.int64)
    margin = 1e-7 * max(1.0, abs(budget))  # float slack of the triangle-inequality argument
    for _ in range(max_rounds):
        if symmetric:
            path = _two_opt_path(D, path)
        st = _insert(D, Dt, path, cand_arr[~np.isin(cand_arr, path)], prize, budget)
        path = st.path
        improved = False
        if len(path) > 2:
            P = np.asarray(path)
            save = D[P[:-2], P[1:-1]] + D[P[1:-1], P[2:]] - D[P[:-2], P[2:]]
            base = _prize(prize, path)
            slack = budget - st.length
            q, ex = st.q, st.ex
            near = ex <= slack + float(save.max()) + margin  # may fit after some drop
            qn = q[near]
            top = _top3(insertion_costs(D, Dt, P, qn)) if len(qn) else None
            for k in np.argsort(-(save / np.maximum(prize[P[1:-1]], 1e-12))):
                k = int(k)
                trial = path[:k + 1] + path[k + 2:]
                if len(q):
                    c = _edge_costs(D, Dt, int(P[k]), int(P[k + 2]), q)
                    rel = np.minimum(ex, c) <= slack + float(save[k]) + margin
                    if rel.any():
                        pos, val = np.full(len(q), k, dtype=np.int64), c.copy()
                        if top is not None:
                            pn, vn = _drop_start(top, k, c[near])
                            pos[near], val[near] = pn, vn
                        trial = _insert(D, Dt, trial, q[rel], prize, budget, best=(pos[rel], val[rel])).path
                if _prize(prize, trial) > base + 1e-12:
                    path, improved = trial, True
                    break
        if not improved:
            break
    return path


def orienteering_heuristic(D: np.ndarray, s: int, t: int, budget: float, cand: list[int],
                           prize: np.ndarray, *, max_rounds: int = 30,
                           powers: tuple[float, ...] = (0.5, 1.0, 2.0), symmetric: bool | None = None,
                           Dt: np.ndarray | None = None) -> list[int]:
    """Insertion (prize / extra length^p for each p in ``powers``) + 2-opt + swap local search; best kept.

    Feasible, not optimal.  O(rounds * k |path|) per start.  ``symmetric``: whether D is symmetric
    (2-opt runs only then); None tests it, an O(n^2) pass a caller with many calls on one D saves,
    as it saves ``Dt`` (:func:`transpose_for`).
    """
    cand = [int(c) for c in cand if c != s and c != t]
    if D[s, t] > budget + _EPS:
        raise ValueError("orienteering: budget below the direct s-t distance")
    if symmetric is None:
        symmetric = is_symmetric(D)
    if Dt is None:
        Dt = transpose_for(D)
    best: list[int] = [s, t]
    for pw in powers:
        path = _insert_greedy(D, [s, t], cand, prize, budget, power=pw, Dt=Dt)
        path = _local_search(D, path, cand, prize, budget, symmetric, max_rounds, Dt=Dt)
        v, bv = _prize(prize, path), _prize(prize, best)
        if v > bv + 1e-12 or (abs(v - bv) <= 1e-12 and path_length(D, path) < path_length(D, best)):
            best = path
    return best


def orienteering(D: np.ndarray, s: int, t: int, budget: float, cand: list[int], prize: np.ndarray, *,
                 exact_max: int = EXACT_MAX, symmetric: bool | None = None,
                 Dt: np.ndarray | None = None) -> list[int]:
    """s-t orienteering path: exact up to ``exact_max`` candidates, heuristic beyond."""
    k = len([c for c in cand if c != s and c != t])
    if k <= exact_max:
        return orienteering_exact(D, s, t, budget, cand, prize)
    return orienteering_heuristic(D, s, t, budget, cand, prize, symmetric=symmetric, Dt=Dt)
