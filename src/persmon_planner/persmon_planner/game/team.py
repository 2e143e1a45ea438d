"""The attacker's side when it watches one robot of a team (beyond thesis ch. 5, which has one robot).

A team patrolling with persmon's chapter-4 Markov plans gives each robot a region (the vertices
of its chain) and a chain over it whose diagonal is "stay one time unit".  An attacker that
watches one robot plays the single-robot game of chapter 5 on that robot's region:

* the game graph is the subgraph of the instance induced by the region (no self loops, 5.7);
* the watched chain is seen as its jump chain: consecutive visits to the same vertex (stays)
  are one visit, so P_jump = P with the diagonal removed, rows renormalised (:func:`jump_chain`);
  a stay makes the robot slower than the game's edge lengths say, so the attacker's S(i, j) is
  an approximation (pessimistic for the attacker: it over-rates the watched robot's speed);
* transitions are counted between consecutive visits of that robot that are both in the region
  and joined by an edge of the region graph (:func:`region_counts`);
* an attack on j is captured by *any* robot that visits j within L (the monitor judges from all
  visits), so where regions overlap the attacker's payoff estimate is optimistic.

Pure functions; the ROS attacker node calls them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from ..instance import Instance, InstanceError
from .spec import GameSpec


def region_spec(inst: Instance, region: Sequence[int], *, L: int, psi: float, rho: float) -> GameSpec:
    """The game on the subgraph induced by ``region`` (positions into the instance), in region order."""
    pos = [int(v) for v in region]
    if len(set(pos)) != len(pos) or not pos or min(pos) < 0 or max(pos) >= inst.n:
        raise InstanceError(f"region: expected distinct vertex positions in [0, {inst.n}), got {pos}")
    lg = inst.length_matrix[np.ix_(pos, pos)].copy()
    np.fill_diagonal(lg, np.inf)
    return GameSpec(lengths=lg, phi=np.asarray(inst.phi, dtype=float)[pos], L=int(L), psi=float(psi), rho=float(rho))


def jump_chain(P: np.ndarray) -> np.ndarray:
    """The chain of moves between distinct vertices: diagonal (stays) removed, rows renormalised."""
    Q = np.array(P, dtype=float)
    np.fill_diagonal(Q, 0.0)
    s = Q.sum(axis=1, keepdims=True)
    if (s <= 0).any():
        raise ValueError("matrix: a vertex that only stays has no jump chain")
    return Q / s


def region_counts(
    visits: Iterable[tuple[int, float]], region: Sequence[int], adjacency: np.ndarray, *,
    t_start: float | None = None, t_end: float | None = None,
) -> np.ndarray:
    """Transition counts (k, k) in region order from one robot's visits ``(position, arrive)``.

    Repeated visits to one vertex (stays) are merged into the first; a transition a -> b counts if
    both are in the region, a -> b is a region edge, and its arrival at b is in (t_start, t_end].
    """
    local = {int(v): k for k, v in enumerate(region)}
    seq: list[tuple[int, float]] = []
    for v, t in sorted(((int(v), float(t)) for v, t in visits), key=lambda x: x[1]):
        if not seq or seq[-1][0] != v:
            seq.append((v, t))
    counts = np.zeros((len(local), len(local)))
    for (a, ta), (b, tb) in zip(seq[:-1], seq[1:]):
        if t_start is not None and ta < t_start:
            continue
        if t_end is not None and tb > t_end:
            break
        if a in local and b in local and adjacency[local[a], local[b]]:
            counts[local[a], local[b]] += 1
    return counts
