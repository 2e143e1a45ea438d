"""The adversarial objectives' building blocks (thesis 4.8: f2, f3): edge detection, escape curves, chain
phases, the team's adversarial miss and the joint escape sets.

Part of :mod:`persmon_planner.stochastic.objective` (see its docstring for the method), split out by size.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .curves import (  # noqa: F401
    ChainError,
    _edge_weights_by_target,
    _first_passage,
    _global_curve,
    _interval_factors,
    _poly_product,
    detection_by_duration,
    detection_curve,
    detection_lemma432,
    detection_single,
    edge_occupancy,
    first_passage_pmf,
    hitting_pmf,
    miss_from_curves,
    miss_given_measure,
    others_measure,
    robot_curves,
    time_stationary,
)
from .model import MarkovPolicy, RobotSpace, StochasticModel


def adversarial_edge_detection(space: RobotSpace, P: np.ndarray, A: np.ndarray | None = None) -> np.ndarray:
    """``Sbar_adv[e, j] = P(l_e + tau_ij <= L_j)``: the event appears as the robot commits to ``e`` (4.8.1).

    Corrected like :func:`detection_single`: ``tau_jj = 0`` (the robot reaching ``j`` at the end of
    ``e = (h, j)`` detects if ``l_e <= L_j``).  Returns shape (E, k) in ``space.src/dst`` order.
    """
    T = space.model.T
    A = hitting_pmf(space, P, T) if A is None else A
    tt = np.arange(T)[:, None]
    sv = space.surv[tt + space.lcap_surv[None, :]]  # (T, E, k)
    return np.clip(np.einsum("tek,tek->ek", A[:, space.dst, :], sv), 0.0, 1.0)


def adversarial_miss(space: RobotSpace, P: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """``max_e S_r(e, j)`` of eq. 4.15 over the edges the robot actually uses (``q(e) > 0``), local j."""
    pi_hat = time_stationary(space, P)
    used = pi_hat[space.src] * space.values(P) > tol
    det = adversarial_edge_detection(space, P)
    return 1.0 - det[used].min(axis=0)


# --------------------------------------------------------------------------- adversarial team (f2, f3)
def duration_bins(model: StochasticModel) -> np.ndarray:
    """``p[j, u] = P(u <= L_j < u + 1)`` for ``u = 0..T`` (an event lasting L is missed by a robot
    first arriving after an integer time ``T_r`` iff ``T_r > floor(L)``)."""
    return model.moments(0)[..., 0]


def used_edges(space: RobotSpace, P: np.ndarray, tol: float = 1e-12, pi_hat: np.ndarray | None = None) -> np.ndarray:
    """Indices (``space.src/dst`` order) of the edges the robot traverses in steady state (``q(e) > 0``)."""
    pi_hat = time_stationary(space, P) if pi_hat is None else pi_hat
    return np.nonzero(pi_hat[space.src] * space.values(P) > tol)[0]


def escape_curves(space: RobotSpace, P: np.ndarray, dst: np.ndarray, rho: np.ndarray,
                  A: np.ndarray | None = None) -> np.ndarray:
    """``G[s, j, u] = P(rho_s + tau_{dst_s, j} > u)``, ``u = 0..T``: a robot ``rho_s`` time units before
    arriving at local vertex ``dst_s`` has not reached ``j`` within ``u`` (``tau_jj = 0``)."""
    T = space.model.T
    A = hitting_pmf(space, P, T) if A is None else A
    CA = np.concatenate([np.zeros((1, space.k, space.k)), np.cumsum(A, axis=0)])  # CA[t + 1] = P(tau <= t)
    idx = np.arange(T + 1)[None, :] - np.asarray(rho)[:, None] + 1  # (S, T+1); 0 means "tau <= -1"
    idx = np.clip(idx, 0, T)
    G = 1.0 - CA[idx, np.asarray(dst)[:, None], :]  # (S, T+1, k)
    return np.clip(G.transpose(0, 2, 1), 0.0, 1.0)


def _pareto(X: np.ndarray, tol: float = 1e-13) -> np.ndarray:
    """The rows of ``X`` not dominated pointwise by another row (one copy of (near-)equal rows).

    Multiplying every row by the same nonnegative vector keeps a dominated row dominated, so the
    maximum of ``sum(w * later factors)`` is never lost by dropping it.  Skyline sweep: rows by
    decreasing sum, each kept row removes the rows it dominates (cost ~ rows x front size).
    """
    if len(X) <= 1:
        return X
    rest = X[np.argsort(-X.sum(axis=1), kind="stable")]
    keep = []
    while len(rest):
        top = rest[0]
        keep.append(top)
        rest = rest[1:]
        rest = rest[~(rest <= top + tol).all(axis=1)]
    return np.asarray(keep)


def _joint_max(p_u: np.ndarray, cands: Sequence[np.ndarray]) -> float:
    """``max over (c_1..c_m) of sum_u p_u prod_r cands[r][c_r, u]``, exactly (Pareto-pruned products)."""
    W = p_u[None, :]
    for C in sorted(cands, key=len):
        W = _pareto((W[:, None, :] * C[None, :, :]).reshape(-1, len(p_u)))
    return float(W.sum(axis=1).max())


@dataclass
class _AdvRobot:
    space: RobotSpace
    P: np.ndarray
    A: np.ndarray
    edges: np.ndarray  # used edges


def _adv_robot(model: StochasticModel, policy: MarkovPolicy) -> _AdvRobot:
    space = model.space(policy.vertices)
    P = np.asarray(policy.matrix, dtype=float)
    return _AdvRobot(space, P, hitting_pmf(space, P), used_edges(space, P))


def chain_phases(space: RobotSpace, P: np.ndarray, tol: float = 1e-12) -> tuple[int, np.ndarray]:
    """Period ``d`` of the robot's expanded chain (Lemma 4.3.4's unit-step graph) on its closed class, and
    a phase ``phi(v)`` per local vertex (-1 if transient) with ``phi(i) = phi(h) + l_hi (mod d)`` on used edges.

    The robot is at ``h`` only at times ``t`` with ``t = phi(h) + c (mod d)`` for a constant ``c`` fixed by
    where it starts; ``d = 1`` as soon as some used cycle lengths are coprime (e.g. a stay of length 1).
    """
    e = used_edges(space, P, tol)
    src, dst, ln = space.src[e], space.dst[e], space.length[e]
    phase = np.full(space.k, -1, dtype=np.int64)
    root = int(src[0]) if len(src) else 0
    phase[root] = 0
    stack = [root]
    while stack:  # potentials along a spanning tree of the used edges
        h = stack.pop()
        for a in np.nonzero(src == h)[0]:
            i = int(dst[a])
            if phase[i] < 0:
                phase[i] = phase[h] + int(ln[a])
                stack.append(i)
    rec = phase[src] >= 0
    d = 0
    for x in np.abs(phase[src[rec]] + ln[rec] - phase[dst[rec]]):
        d = int(np.gcd(d, int(x)))
    d = max(d, 1)  # a closed class has a cycle, so some non-tree edge gives d > 0
    out = np.where(phase >= 0, phase % d, -1)
    return d, out


def adversarial_team_miss(model: StochasticModel, policies: Sequence[MarkovPolicy],
                          starts: Sequence[int] | None = None, max_phases: int = 4096) -> np.ndarray:
    """Per vertex, the probability that the adversary of 4.8 escapes the team (module docstring, third
    correction): ``max over joint states of sum_u p_j(u) prod_r P(rho_r + tau_r > u)``.

    ``starts=None``: the max over every product of used edges (each robot just committed): exact when
    the chains' periods are pairwise coprime, else the worst initial phasing.  ``starts`` (instance
    positions, every robot arriving there at time 0): the max over the joint states of the closed
    class of the product chain the team is in (at most ``max_phases`` phase offsets, else ValueError).
    """
    if not policies:
        return np.ones(model.n)
    if starts is None:  # robot 0 against the others' Pareto sets: the same maximum, one product per vertex
        first = policies[0]
        return miss_given_others(model.space(first.vertices), np.asarray(first.matrix, dtype=float),
                                 others_escape_sets(model, policies[1:]))
    p = duration_bins(model)
    robots = [_adv_robot(model, pol) for pol in policies]
    miss = np.ones(model.n)
    if len(starts) != len(robots):
        raise ValueError(f"starts: expected {len(robots)} start vertices, got {len(starts)}")
    states = []  # per robot: (phase of each state, curves (S, k, T+1)), d, phase of the start
    for r, (rb, st) in enumerate(zip(robots, starts)):
        d, ph = chain_phases(rb.space, rb.P)
        a0 = {int(v): a for a, v in enumerate(rb.space.vs)}.get(int(st))
        if a0 is None or ph[a0] < 0:
            raise ValueError(f"starts[{r}]: vertex {st} is not in robot {r}'s closed class")
        e = rb.edges
        ln = rb.space.length[e]
        rep = np.repeat(np.arange(len(e)), ln)
        kk = np.arange(len(rep)) - np.repeat(np.cumsum(ln) - ln, ln)  # k = 0..l-1 within each edge
        src, dst = rb.space.src[e][rep], rb.space.dst[e][rep]
        rho = ln[rep] - kk
        sphase = (ph[src] + kk) % d
        states.append((sphase, escape_curves(rb.space, rb.P, dst, rho, rb.A), d, int(ph[a0])))
    lcm = 1
    for _, _, d, _ in states:
        lcm = int(np.lcm(lcm, d))
    if lcm > max_phases:
        raise ValueError(f"starts: {lcm} phase offsets to search (more than max_phases = {max_phases})")
    local = [{int(v): a for a, v in enumerate(r.space.vs)} for r in robots]
    for j in range(model.n):
        supp = p[j] > 0
        best = 0.0
        for t in range(lcm):
            cands = [_pareto(G[sph == (a0 + t) % d][:, loc[j]][:, supp])
                     for (sph, G, d, a0), loc in zip(states, local) if j in loc]
            best = max(best, _joint_max(p[j, supp], cands)) if cands else 1.0
        miss[j] = best
    return np.clip(miss, 0.0, 1.0)


def joint_escape(model: StochasticModel, policies: Sequence[MarkovPolicy],
                 state: Sequence[tuple[int, int]]) -> np.ndarray:
    """``P[escape at j | joint state]`` for every vertex j (length n), robot r being ``rho_r >= 1`` time units
    before arriving at instance position ``i_r`` (``state[r] = (i_r, rho_r)``):
    ``sum_u p_j(u) prod_r P(rho_r + tau_{i_r j} > u)`` (the robots independent given the state, L shared)."""
    if len(state) != len(policies):
        raise ValueError(f"state: expected one (vertex, rho) per robot ({len(policies)}), got {len(state)}")
    p = duration_bins(model)
    prod = np.ones((model.n, model.T + 1))
    for r, (pol, (i, rho)) in enumerate(zip(policies, state)):
        space = model.space(pol.vertices)
        if int(i) not in space.vertices or int(rho) < 1:
            raise ValueError(f"state[{r}]: ({i}, {rho}) is not a position of robot {r} (vertex of its chain, rho >= 1)")
        a = space.vertices.index(int(i))
        G = escape_curves(space, np.asarray(pol.matrix, dtype=float), np.array([a]), np.array([int(rho)]))
        prod[space.vs] *= G[0]
    return np.clip((p * prod).sum(axis=1), 0.0, 1.0)


def others_escape_sets(model: StochasticModel, others: Sequence[MarkovPolicy]) -> np.ndarray:
    """Observation 4.6.1 for f2/f3: ``W[j, c, u]``, the Pareto set (over the other robots' joint states) of
    ``p_j(u) prod_{k != r} P(T_k > u)``, zero-padded to a common size; one robot's team miss at ``j`` is
    then ``max_{e, c} sum_u G_r(e, j, u) W[j, c, u]``."""
    p = duration_bins(model)
    robots = [_adv_robot(model, pol) for pol in others]
    curves = [escape_curves(r.space, r.P, r.space.dst[r.edges], r.space.length[r.edges], r.A) for r in robots]
    local = [{int(v): a for a, v in enumerate(r.space.vs)} for r in robots]
    sets = []
    for j in range(model.n):
        W = p[j][None, :]
        for G, loc in sorted(((G, loc) for G, loc in zip(curves, local) if j in loc), key=lambda x: len(x[0])):
            C = _pareto(G[:, loc[j]])
            W = _pareto((W[:, None, :] * C[None, :, :]).reshape(-1, W.shape[1]))
        sets.append(W)
    K = max(len(W) for W in sets)
    out = np.zeros((model.n, K, model.T + 1))
    for j, W in enumerate(sets):
        out[j, : len(W)] = W
    return out


def miss_given_others(space: RobotSpace, P: np.ndarray, W: np.ndarray, A: np.ndarray | None = None,
                      pi_hat: np.ndarray | None = None) -> np.ndarray:
    """Team adversarial miss at every vertex (length n) with this robot's chain ``P`` and the others'
    :func:`others_escape_sets` ``W``."""
    e = used_edges(space, P, pi_hat=pi_hat)
    G = escape_curves(space, P, space.dst[e], space.length[e], A)  # (E, k, T+1)
    miss = W.sum(axis=2).max(axis=1)  # vertices this robot does not patrol
    inside = np.matmul(G.transpose(1, 0, 2), W[space.vs].transpose(0, 2, 1))  # (k, E, K)
    miss[space.vs] = inside.reshape(space.k, -1).max(axis=1)
    return np.clip(miss, 0.0, 1.0)


# --------------------------------------------------------------------------- team objectives
