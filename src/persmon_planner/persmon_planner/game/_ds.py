"""Adapter to the chapter-4 direct search (Algorithm 5, ``persmon_planner.stochastic.direct_search``).

That search maximises any callable over row-stochastic matrices on a support mask, so the
game's objectives (minimised) are passed negated; the mask is the graph's edges (no stays).

The one-communicating-class constraint of (5.7) is enforced, not relaxed as in the thesis: a
trial chain that is not irreducible is rejected (value -inf for the search).  Relaxing it and
checking afterwards, as the thesis does, returned reducible P_inf on our instance 2 (a low-value
vertex abandoned: its S = 1 costs the defender phi_j but frees the robot elsewhere).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .estimation import progress


@dataclass
class OptimResult:
    """A chain found by the search, its objective value (minimised), cost and value history."""

    P: np.ndarray
    value: float
    evaluations: int
    seconds: float
    history: list[float] = field(default_factory=list)


def irreducible(P: np.ndarray, tol: float = 0.0) -> bool:
    """True iff the chain has one communicating class (the transition graph is strongly connected)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    return connected_components(csr_matrix(P > tol), directed=True, connection="strong")[0] == 1


def direct_search(
    objective: Callable[[np.ndarray], float], P0: np.ndarray, mask: np.ndarray, *, max_evals: int | None = None,
    time_limit: float | None = None, seed: int = 0, label: str = "", gamma_min: float = 1e-3,
    require_irreducible: bool = True,
):
    """Minimise ``objective`` by Algorithm 5 from ``P0``; returns an :class:`OptimResult`."""
    from ..stochastic.direct_search import direct_search as alg5

    def cb(it: int, value: float, gamma: float) -> None:
        if it % 25 == 0:
            progress(f"{label}: iteration {it}, f = {-value:.4f}, gamma = {gamma:.4f}")

    def f(P: np.ndarray) -> float:
        if require_irreducible and not irreducible(P):
            return -np.inf
        return -objective(P)

    r = alg5(f, mask, P0, gamma_min=gamma_min, max_evaluations=max_evals,
             time_limit=time_limit, seed=seed, callback=cb)
    progress(f"{label}: f = {-r.value:.4f} after {r.evaluations} evaluations, {r.seconds:.1f} s"
             f"{'' if r.converged else ' (budget reached)'}")
    return OptimResult(P=r.matrix, value=-r.value, evaluations=r.evaluations, seconds=r.seconds,
                       history=[-h[2] for h in r.history])
