"""Adapter to the chapter-4 first-passage pmf F_t of eq. (4.4) (``persmon_planner.stochastic``).

The chapter-4 module works on a :class:`~persmon_planner.stochastic.model.RobotSpace` built from an
``Instance`` with event durations; here we build, once per edge-length matrix, a directed
instance with the game's lengths and a fixed duration L + 1 (its horizon must exceed L so
that edges of length exactly L take part), and call its ``first_passage_pmf`` up to t = L.
Its chain space always has self loops (stays of length 1); game chains put zero mass there
unless the graph lists a self loop, so they are chains on the graph's edges as (5.7) requires.

Batches of chains (the delta method's sensitivities, posterior draws, the CRN attackers of
``game.robust``) go through :func:`batched_passage_cdf` instead, the same first-passage recursion
(Lemma 4.3.1 / eq. 4.4 with taboo j) written as batched matrix products over the distinct edge
lengths; it is 3-5 times faster than the block-diagonal call on instances 1 and 2 and is tested
against the chapter-4 function (``tests/game/test_robust.py``).
"""

from __future__ import annotations

import numpy as np

_CACHE: dict[tuple[bytes, int, int], object] = {}
_BLOCK_VERTICES = 64  # B n per batched call: measured fastest at 50-100 (the dense k x k step grows as B^2)
_BLOCK_BUDGET = 4_000_000  # and at most this many floats in the history array, 2 (L + 1) (B n)^2


def _space(lengths: np.ndarray, L: int, copies: int = 1):
    """RobotSpace of ``copies`` disjoint copies of the graph (a block-diagonal chain batches F_t)."""
    from ..instance import FixedDuration, instance_from_dict
    from ..stochastic.model import StochasticModel

    key = (np.ascontiguousarray(lengths).tobytes() + bytes(str(lengths.shape), "ascii"), int(L), int(copies))
    sp = _CACHE.get(key)
    if sp is None:
        n = lengths.shape[0]
        a, b = np.nonzero(np.isfinite(lengths))
        keep = a != b
        a, b = a[keep], b[keep]
        w = np.round(lengths[a, b]).astype(int)
        doc = {
            "name": "game",
            "directed": True,
            "vertices": [{"id": k, "duration": FixedDuration(float(L + 1)).to_dict()} for k in range(n * copies)],
            "edges": [{"source": int(c * n + i), "target": int(c * n + j), "length": int(x)}
                      for c in range(copies) for i, j, x in zip(a, b, w)],
        }
        sp = StochasticModel(instance_from_dict(doc)).space(list(range(n * copies)))
        if len(_CACHE) > 64:
            _CACHE.clear()
        _CACHE[key] = sp
    return sp


def batched_passage_cdf(P: np.ndarray, lengths: np.ndarray, L: int) -> np.ndarray:
    """sum_{t=1..L} F_t(i, j) for chains P (..., n, n) by the first-passage recursion.

    F_t = A_t + sum_{l < t} A_l @ offdiag(F_{t-l}) with A_l = P o [lengths == l]: the first step
    takes l, and a path that reaches j before t is not a first passage (taboo j, so the diagonal
    of F_{t-l} is dropped).  The diagonal of F_t is the return time to i.  Cost: L x (distinct
    lengths <= L) batched n x n products.
    """
    P = np.asarray(P, dtype=float)
    n = P.shape[-1]
    lg = np.where(np.isfinite(lengths), lengths, 0).round().astype(int)
    ls = [int(x) for x in np.unique(lg) if 1 <= x <= L]
    A = {l: P * (lg == l) for l in ls}
    off = 1.0 - np.eye(n)
    F: list[np.ndarray | None] = [None] * (L + 1)
    C = np.zeros(P.shape)
    for t in range(1, L + 1):
        Ft = A[t].copy() if t in A else np.zeros(P.shape)
        for l in ls:
            if l < t:
                Ft += A[l] @ (F[t - l] * off)
        F[t] = Ft
        C += Ft
    return C


def first_passage_cdf(P: np.ndarray, lengths: np.ndarray, L: int, *, batched: bool = True) -> np.ndarray:
    """sum_{t=1..L} F_t(i, j) for a chain (n, n) or a batch (k, n, n); diagonal: return within L.

    A batch goes through :func:`batched_passage_cdf` (``batched=False``: the chapter-4 function, in
    chunks of B chains placed as diagonal blocks of one chain on B disjoint
    copies of the graph (first passages never cross blocks), B limited by a memory budget).
    """
    from ..stochastic.objective import first_passage_pmf

    if P.ndim == 2:
        return first_passage_pmf(_space(lengths, L), P, L + 1)[1:].sum(axis=0)
    if batched:
        return batched_passage_cdf(P, lengths, L)
    k, n = P.shape[0], P.shape[1]
    B = int(max(1, min(k, _BLOCK_VERTICES // n, np.sqrt(_BLOCK_BUDGET / (2 * (L + 1))) // n)))
    out = np.empty((k, n, n))
    for s in range(0, k, B):
        chunk = P[s:s + B]
        b = chunk.shape[0]
        if b == 1:
            out[s] = first_passage_pmf(_space(lengths, L), chunk[0], L + 1)[1:].sum(axis=0)
            continue
        big = np.zeros((b * n, b * n))
        for c in range(b):
            big[c * n:(c + 1) * n, c * n:(c + 1) * n] = chunk[c]
        C = first_passage_pmf(_space(lengths, L, b), big, L + 1)[1:].sum(axis=0)
        blocks = C.reshape(b, n, b, n)
        out[s:s + b] = blocks[np.arange(b), :, np.arange(b), :]
    return out
