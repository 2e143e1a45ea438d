"""Admissible patrol chains: irreducible on the robot's vertex set, with a bound on how slowly they mix.

Why (thesis 4.2, 4.4 and 4.7).  Problem 4.10 asks for one communicating class, and in the distributed
algorithm of 4.7 robot ``r`` *patrols* ``V_r``; f (eq. 4.3) is a long-run, stationary quantity.  The
constraint of 4.10 is an open set: a chain may be irreducible yet stay at one vertex with probability
0.9998 per time unit.  On instances whose edges are long against the event durations (4.9.1's
construction: durations below 20, edges up to 116) "sit at the best vertex" scores well under f, and the
search (Algorithm 5 and the local moves) drifts to such chains: the in-memory token ring on
``random_stochastic_instance(20, seed=1)`` ended with diagonals 0.9992, 1.0 (rounded) and 0.9998 and a worst
mean first-passage time of 1.7e9 time units.  Such a robot does not patrol its set, and any mission shorter
than its mixing time gets a different reward from the f that was optimised.  (f itself is right for those
chains: it is their long-run average; ``tests/stochastic/test_mixing.py`` checks it against a simulation.)

The rule.  A chain ``P`` on ``V_r`` is **admissible** iff it has one closed class equal to all of ``V_r``
and its worst mean first-passage time (in time units, stays of one unit included)

    H(P) = max_{i != j in V_r} E[time to reach j from i],   m_ij = mu_i + sum_{h != j} P_ih m_hj,
    mu_i = sum_h P_ih l_ih,

is at most ``MIXING_FACTOR = 2`` times that of the simple random walk on ``V_r`` (a one-unit stay included,
:func:`persmon_planner.replan.random_walk`, the distributed algorithm's starting chain): every vertex of the
set is reached, on average, within twice the time the plain random walk needs.  The bound scales with
the set and its edge lengths, the random walk itself is admissible, and deterministic tours are (their
hitting times are below the tour length).  On the instance above the bound is 907, 377 and 212 time units on
the three start regions (10, 5 and 5 vertices); the distributed process run
(``tests/core/test_distributed_processes.py``) ends with regions grown to 9-10 vertices and a worst mean
first-passage time of about 2700 instead of 1.7e9, and a team f of 12.2 instead of 23.0 (the price of
patrolling: the unconstrained optimum sits still).
"""

from __future__ import annotations

import numpy as np

from .model import RobotSpace
from .objective import ChainError

MIXING_FACTOR = 2.0


def mean_hitting_times(space: RobotSpace, P: np.ndarray) -> np.ndarray:
    """``m[i, j]``: expected time (in the instance's time units) to first reach local ``j`` from local ``i``
    (``m[j, j] = 0``); ``inf`` where ``j`` cannot be reached.  One batched solve of ``k`` systems."""
    P = np.asarray(P, dtype=float)
    k = space.k
    L = np.where(space.mask, space.model.lengths[np.ix_(space.vs, space.vs)], 0.0)
    mu = (P * L).sum(axis=1)
    A = np.broadcast_to(np.eye(k) - P, (k, k, k)).copy()  # A[j] = I - P with column j removed, row j pinned
    idx = np.arange(k)
    A[idx, :, idx] = 0.0
    A[idx, idx, :] = 0.0
    A[idx, idx, idx] = 1.0
    b = np.broadcast_to(mu, (k, k)).copy()
    b[idx, idx] = 0.0
    with np.errstate(all="ignore"):
        try:
            m = np.linalg.solve(A, b[..., None])[..., 0].T  # column j solves for target j
        except np.linalg.LinAlgError:
            m = np.full((k, k), np.inf)
    m = np.where(np.isfinite(m) & (m >= -1e-9), np.maximum(m, 0.0), np.inf)
    m[idx, idx] = 0.0
    return m


def hitting_times_irreducible(space: RobotSpace, P: np.ndarray) -> np.ndarray:
    """:func:`mean_hitting_times` of an *irreducible* ``P`` from one inverse instead of ``k`` solves (the
    admissibility check of every candidate chain; 10 vertices: about 4 x faster).

    ``G = (I - P + J)^-1`` (``J`` all ones) is a generalised inverse of ``I - P``: ``pi = 1' G`` is the
    stationary law and ``x = G b`` solves ``(I - P) x = b`` whenever ``pi b = 0``.  With ``m_j`` the vector of
    times to reach ``j`` (its ``j``-th entry the return time), ``(I - P) m_j = mu - P[:, j] R_j`` and
    ``pi``-weighting gives ``R_j = pi mu / pi_j``; so ``m_j = G (mu - P[:, j] R_j) + c_j 1``, and ``c_j``
    follows from the ``j``-th entry being ``R_j``."""
    P = np.asarray(P, dtype=float)
    k = space.k
    L = np.where(space.mask, space.model.lengths[np.ix_(space.vs, space.vs)], 0.0)
    mu = (P * L).sum(axis=1)
    G = np.linalg.inv(np.eye(k) - P + 1.0)
    pi = G.sum(axis=0)
    R = float(pi @ mu) / pi
    GP, Gmu = G @ P, G @ mu
    c = R - Gmu + np.diagonal(GP) * R
    m = Gmu[:, None] - GP * R[None, :] + c[None, :]
    np.fill_diagonal(m, 0.0)
    return np.maximum(m, 0.0)


def random_walk_bound(space: RobotSpace, factor: float = MIXING_FACTOR) -> float:
    """``factor * H(simple random walk on the set)`` (cached on the space for the default factor)."""
    cache = space.__dict__.setdefault("_mixing_bound", {})
    if factor not in cache:
        M = space.mask.astype(float)
        cache[factor] = float(factor) * float(mean_hitting_times(space, M / M.sum(axis=1, keepdims=True)).max())
    return cache[factor]


def patrol_violation(space: RobotSpace, P: np.ndarray, factor: float = MIXING_FACTOR) -> str | None:
    """``None`` if ``P`` is an admissible patrol chain on the space's vertex set (module doc), else the reason."""
    classes = space.closed_classes(P)
    if len(classes) != 1 or len(classes[0]) != space.k:
        return (f"the chain is not irreducible on its {space.k} vertices "
                f"({len(classes)} closed class(es), sizes {[len(c) for c in classes]})")
    if space.k == 1:
        return None
    h = float(hitting_times_irreducible(space, P).max())
    bound = random_walk_bound(space, factor)
    if not h <= bound * (1.0 + 1e-9):
        return (f"worst mean first-passage time {h:.4g} exceeds the mixing bound {bound:.4g} "
                f"({factor:g} x the random walk's on the same vertices)")
    return None


def is_admissible(space: RobotSpace, P: np.ndarray, factor: float = MIXING_FACTOR) -> bool:
    return patrol_violation(space, P, factor) is None


def check_patrol(space: RobotSpace, P: np.ndarray, factor: float = MIXING_FACTOR, what: str = "matrix") -> None:
    """Raise :class:`~.objective.ChainError` (a ValueError) naming ``what`` unless ``P`` is admissible."""
    why = patrol_violation(space, P, factor)
    if why is not None:
        raise ChainError(f"{what}: {why}")
