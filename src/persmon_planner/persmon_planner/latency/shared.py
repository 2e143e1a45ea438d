"""The shared-vertex step of the heuristics: replace g partitioned walks by g - 1 shared ones.

A partitioned plan (thesis 3.4.1) can need one robot more than a plan whose walks share vertices
(Example 3.4.1: 4 against 3).  For a group of g walks (g = 2, 3, or all walks) whose vertices U
number at most ``max_vertices``, the model checker of :mod:`.modelcheck` asks whether g - 1
robots can meet r on U, travelling on the closure (they may pass through any vertex; the plan
is periodic and synchronised by the walks' phases).  A "yes" replaces the group; the other walks
still cover the rest, and visits they add to U only lower latencies.  Groups are tried closest
first (sum of pairwise walk distances) within ``time_budget`` seconds; the result is checked by
the exact evaluator before it is kept.
"""

from __future__ import annotations

import itertools
import time
from typing import Any

import numpy as np

from .cheap_bounds import conflict_clique, pair_bound
from .grids import exact_unit_values, model_check_grids
from .modelcheck import check
from .walks import TimedWalk, latency

MAX_VERTICES = 8


def _sub_walks(walks: list[TimedWalk], U: list[int]) -> list[TimedWalk]:
    return [TimedWalk([U[v] for v in w.vertices], list(w.holds), w.phase) for w in walks]


def share_vertices(D: np.ndarray, r: np.ndarray, walks: list[TimedWalk], *, time_budget: float = 1.0,
                   max_vertices: int = MAX_VERTICES, lower: int = 1,
                   evaluate=None) -> tuple[list[TimedWalk], dict[str, Any]]:
    """Fewer walks by sharing vertices where the model checker finds them (see the module)."""
    t0 = time.perf_counter()
    walks = list(walks)
    saved = 0
    tries = 0
    improved = True
    while improved and len(walks) > lower and time.perf_counter() - t0 < time_budget:
        improved = False
        sets = [sorted({v for v in w.vertices if np.isfinite(r[v])}) for w in walks]
        groups = []
        for g in sorted({2, 3, len(walks)}):
            if g < 2 or g > len(walks):
                continue
            for idx in itertools.combinations(range(len(walks)), g):
                U = sorted(set().union(*(sets[k] for k in idx)))
                if not U or len(U) > max_vertices:
                    continue
                spread = sum(D[np.ix_(sets[a], sets[b])].min() for a, b in itertools.combinations(idx, 2))
                groups.append((g, spread, idx, U))
        groups = sorted(set((g, s, i, tuple(U)) for g, s, i, U in groups), key=lambda x: (x[0], x[1]))
        for g, _, idx, U in groups:
            left = time_budget - (time.perf_counter() - t0)
            if left <= 0:
                break
            U = list(U)
            Ds, rs = D[np.ix_(U, U)], r[U]
            if g - 1 < max(pair_bound(Ds, rs), len(conflict_clique(Ds, rs))):
                continue
            up, _ = model_check_grids(Ds, rs, exact_unit_values(Ds, rs))
            tries += 1
            res = check(up, g - 1, time_limit=left, max_states=300_000)
            if res.status != "feasible" or res.walks is None:
                continue
            new = [w for k, w in enumerate(walks) if k not in idx] + _sub_walks(res.walks, U)
            if evaluate is not None:
                L = evaluate(new)
                fin = np.isfinite(r)
                if not np.all(L[fin] <= r[fin] + 1e-9 * np.maximum(1.0, r[fin])):
                    continue
            walks = new
            saved += 1
            improved = True
            break
    return walks, {"shared_saved": saved, "shared_checks": tries}


def shared_step(inst, walks: list[TimedWalk], **kw: Any) -> tuple[list[TimedWalk], dict[str, Any]]:
    """:func:`share_vertices` on an instance, every candidate checked by the exact evaluator."""
    return share_vertices(inst.distance, inst.r, walks, evaluate=lambda ws: latency(inst, ws), **kw)
