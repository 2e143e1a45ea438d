"""OrienteeringGreedy, Algorithm 2 of the thesis (3.4.4).

Per walk step from the current vertex x: the greedy target y (least time to expiry among the
feasible, as in 3.4.2; failures before it expire), the largest time d to reach y keeping ``[W,
y]`` feasible (line 10: the thesis bisects between l(x, y) and s_y; we compute the same limit in
closed form, see :meth:`OpenWalk.latest_arrival`; ``budget="bisection"`` runs the thesis'
bisection instead, and the tests check that both agree and match the exact evaluator), expiry of
unvisited z with ``s_z < d + l(y, a)`` (lines 11-13), prizes ``psi_i = 1 / s_i`` discounted by
``m`` on the walk (lines 14-15), the pre-filter ``l(x, z) + l(z, y) <= d`` (3.4.4) and an s-t
orienteering path from x to y of length <= d over the surviving vertices (line 17), appended to
the walk. Feasibility of every step is Proposition 3.4.2; the planner checks the final walks
with the exact evaluator as well.

Choices where the thesis is silent or loose:

* after a successful append the scan over y restarts from the new x (the pseudo-code's for-loop
  would otherwise continue with stale s values);
* vertices already on the walk never expire (they are covered; expiring them would only forbid
  useful revisits);
* ``expire="thesis"`` applies lines 11-13 literally (z leaves the walk for good);
  ``expire="path"`` only keeps such z off this one orienteering path and expires z for good once
  ``s_z < l(x, z) + l(z, a)``, when no later step could take it either.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..routing.orienteering import EXACT_MAX, is_symmetric, orienteering, transpose_for
from .greedy import next_target, partitioned_walks
from .open_walk import EPS, OpenWalk, bisect_budget
from .walks import TimedWalk


def orienteering_walk(w: OpenWalk, alive: np.ndarray, *, m: float = 0.1, exact_max: int = EXACT_MAX,
                      expire: str = "thesis", budget: str = "closed-form", stats: dict[str, Any] | None = None,
                      symmetric: bool | None = None, Dt: np.ndarray | None = None) -> None:
    """Grow ``w`` by Algorithm 2's inner loop until every alive vertex is on it or expired.

    ``budget="bisection"`` finds d by the thesis' bisection (line 10) instead of the closed form.
    ``symmetric``, ``Dt``: whether ``w.D`` is symmetric, its transpose (None: found once here).
    """
    if expire not in ("thesis", "path"):
        raise ValueError(f"expire: expected 'thesis' or 'path', got {expire!r}")
    if budget not in ("closed-form", "bisection"):
        raise ValueError(f"budget: expected 'closed-form' or 'bisection', got {budget!r}")
    D, a = w.D, w.start
    if symmetric is None:
        symmetric = is_symmetric(D)
    if Dt is None:
        Dt = transpose_for(D)
    expired = np.zeros(len(alive), dtype=bool)
    while (alive & ~w.on & ~expired).any():
        x = w.x
        y = next_target(w, alive, expired)
        if y is None:
            break
        d = float(w.latest_arrival()[y] - w.t) if budget == "closed-form" else bisect_budget(w, y)
        s = w.expiry()
        unvisited = alive & ~w.on & ~expired
        late = unvisited & (s < d + D[y, a] - EPS)
        late[y] = False
        if expire == "thesis":
            expired |= late
        else:
            expired |= unvisited & (s < D[x] + D[:, a] - EPS)
        pool = alive & ~expired & ~late
        pool[[x, y]] = False
        pool &= D[x] + D[:, y] <= d + EPS  # pre-filter of 3.4.4
        psi = 1.0 / np.maximum(s, 1e-9)
        psi = np.where(w.on, m * psi, psi)
        cand = np.nonzero(pool)[0].tolist()
        path = orienteering(D, x, y, d, cand, psi, exact_max=exact_max, symmetric=symmetric, Dt=Dt)
        if stats is not None:
            stats["calls"] = stats.get("calls", 0) + 1
            stats["max_candidates"] = max(stats.get("max_candidates", 0), len(cand))
            stats["exact_calls"] = stats.get("exact_calls", 0) + (len(cand) <= exact_max)
        w.extend(path[1:])


def orienteering_greedy(D: np.ndarray, r: np.ndarray, *, m: float = 0.1, exact_max: int = EXACT_MAX,
                        expire: str = "thesis", budget: str = "closed-form",
                        **kw: Any) -> tuple[list[TimedWalk], dict[str, Any]]:
    """Algorithm 2 (OrienteeringGreedy) on closure ``D`` with constraints ``r``."""
    stats: dict[str, Any] = {}
    symmetric, Dt = is_symmetric(D), transpose_for(D)
    walks, info = partitioned_walks(
        D, r, lambda w, alive: orienteering_walk(w, alive, m=m, exact_max=exact_max, expire=expire, budget=budget,
                                                 stats=stats, symmetric=symmetric, Dt=Dt), **kw)
    info.update(stats, m=m, exact_max=exact_max, expire=expire)
    return walks, info
