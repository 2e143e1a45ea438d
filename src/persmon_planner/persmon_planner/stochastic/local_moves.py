"""Local moves of the online distributed algorithm (thesis 4.7): pure functions on policies.

Every function takes the instance and the policies involved and returns *new* policies (or
``None`` when the move is not possible or the result would not be one communicating class over
its vertex set); inputs are never modified.  They are meant to be called by robot nodes in a
token-passing scheme (Algorithm 6): :func:`try_pair` is one call of Algorithm 6 for a pair; it only
proposes moves whose new chains are admissible patrol chains (the mixing bound of :mod:`.mixing`).

Conventions (the thesis leaves them open):

* ``N(i)`` is the set of successors of ``i`` allowed in the robot's induced subgraph, *including
  the stay loop* ``(i, i)`` (every vertex has one).
* The weights used to spread probability are the vertex weights ``phi`` (as printed).

Correction to the vertex-addition formula of 4.7.2: the printed renormalisation
``P(i, j) / (1 + P̄(i, y))`` does not make the rows sum to one (``1 / (1 + p) + p > 1``); we use
``P̄(i, j) = (1 - P̄(i, y)) P(i, j)``, which does (``tests/stochastic/test_local_moves.py`` shows both).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..instance.model import Instance
from .mixing import is_admissible
from .model import MarkovPolicy, StochasticModel
from .objective import as_model, local_objective


def _irreducible(model: StochasticModel, pol: MarkovPolicy) -> bool:
    classes = model.space(pol.vertices).closed_classes(pol.matrix)
    return len(classes) == 1 and len(classes[0]) == len(pol.vertices)


def remove_vertex(inst: Instance | StochasticModel, policy: MarkovPolicy, x: int) -> MarkovPolicy | None:
    """Eq. 4.13: the chain on ``V_r - {x}``: mass sent to x is forwarded to x's successors, and what x sent
    outside ``N(i)`` is spread over ``N(i)`` in proportion to ``phi``."""
    model = as_model(inst)
    vs = list(policy.vertices)
    if x not in vs or len(vs) == 1:
        return None
    a = vs.index(x)
    keep = [b for b in range(len(vs)) if b != a]
    new_vs = [vs[b] for b in keep]
    space = model.space(new_vs)
    P = policy.matrix
    phi = model.phi[space.vs]
    Q = np.zeros((space.k, space.k))
    for ii, i in enumerate(keep):
        nb = space.neighbours(ii)
        row = P[i, keep].copy()
        p_ix = P[i, a]
        if p_ix > 0:
            fwd = P[a, keep] * space.mask[ii]  # P(x, j) for j in N(i)
            rest = 1.0 - fwd.sum()  # sum of P(x, w) over w not in N(i) (includes the stay at x)
            wts = phi[nb] / phi[nb].sum() if phi[nb].sum() > 0 else np.full(len(nb), 1.0 / len(nb))
            spread = np.zeros(space.k)
            spread[nb] = wts * rest
            row = row + p_ix * (fwd + spread)
        Q[ii] = row
    Q /= Q.sum(axis=1, keepdims=True)
    out = MarkovPolicy(new_vs, Q)
    return out if _irreducible(model, out) else None


def add_vertex(inst: Instance | StochasticModel, policy: MarkovPolicy, y: int, *,
               thesis_renormalisation: bool = False) -> MarkovPolicy | None:
    """4.7.2 "Adding a vertex": ``P̄(i, y) = phi(y) / (sum_{N(i)} phi + phi(y))`` for each ``i`` with an edge
    to ``y``, ``P̄(y, j) = phi(j) / sum_{N(y)} phi`` over y's successors in ``V_r`` (the stay at y only if it
    has none), and the other entries of row ``i`` scaled by ``1 - P̄(i, y)`` (corrected; see module doc).
    ``thesis_renormalisation=True`` uses the printed ``P(i, j) / (1 + P̄(i, y))`` instead (not stochastic)."""
    model = as_model(inst)
    vs = list(policy.vertices)
    if y in vs:
        return None
    new_vs = vs + [int(y)]
    space = model.space(new_vs)
    k = space.k
    yy = k - 1
    phi = model.phi[space.vs]
    Q = np.zeros((k, k))
    Q[:yy, :yy] = policy.matrix
    for i in range(yy):
        if not space.mask[i, yy]:
            continue
        nb = np.nonzero(space.mask[i, :yy])[0]
        p = phi[yy] / (phi[nb].sum() + phi[yy]) if phi[nb].sum() + phi[yy] > 0 else 1.0 / (len(nb) + 1)
        Q[i, :yy] = Q[i, :yy] / (1.0 + p) if thesis_renormalisation else Q[i, :yy] * (1.0 - p)
        Q[i, yy] = p
    succ = np.nonzero(space.mask[yy, :yy])[0]
    if len(succ) == 0 or not space.mask[:yy, yy].any():
        return None
    wts = phi[succ] / phi[succ].sum() if phi[succ].sum() > 0 else np.full(len(succ), 1.0 / len(succ))
    Q[yy, succ] = wts
    out = MarkovPolicy(new_vs, Q)
    if thesis_renormalisation:
        return out
    return out if _irreducible(model, out) else None


# --------------------------------------------------------------------------- 4.7.1 local moves
def move_vertex(inst: Instance | StochasticModel, policy_r: MarkovPolicy, policy_k: MarkovPolicy,
                i: int) -> tuple[MarkovPolicy, MarkovPolicy] | None:
    """Local Move 1 (vertex removal): ``i`` leaves ``V_r`` and joins ``V_k``."""
    if i not in policy_r.vertices or i in policy_k.vertices:
        return None
    r2 = remove_vertex(inst, policy_r, i)
    k2 = add_vertex(inst, policy_k, i)
    return None if r2 is None or k2 is None else (r2, k2)


def exchange_vertices(inst: Instance | StochasticModel, policy_r: MarkovPolicy, policy_k: MarkovPolicy,
                      i: int, j: int) -> tuple[MarkovPolicy, MarkovPolicy] | None:
    """Local Move 2 (vertex exchange): ``i in V_r`` and ``j in V_k`` swap robots."""
    if i not in policy_r.vertices or j not in policy_k.vertices or i in policy_k.vertices or j in policy_r.vertices:
        return None
    r1, k1 = add_vertex(inst, policy_r, j), add_vertex(inst, policy_k, i)
    if r1 is None or k1 is None:
        return None
    r2, k2 = remove_vertex(inst, r1, i), remove_vertex(inst, k1, j)
    return None if r2 is None or k2 is None else (r2, k2)


def share_vertex(inst: Instance | StochasticModel, policy_r: MarkovPolicy, policy_k: MarkovPolicy,
                 i: int) -> tuple[MarkovPolicy, MarkovPolicy] | None:
    """Local Move 3 (vertex sharing): ``V_k`` also covers ``i in V_r``; ``V_r`` unchanged."""
    if i not in policy_r.vertices or i in policy_k.vertices:
        return None
    k2 = add_vertex(inst, policy_k, i)
    return None if k2 is None else (MarkovPolicy(list(policy_r.vertices), policy_r.matrix.copy()), k2)


def neighbouring_robots(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy], r: int) -> list[int]:
    """Robots patrolling a vertex of ``V_r`` or a graph neighbour of one ([99]'s definition)."""
    model = as_model(inst)
    near = np.zeros(model.n, dtype=bool)
    vs = np.asarray(policies[r].vertices)
    near[vs] = True
    near |= (model.lengths[vs] > 0).any(axis=0) | (model.lengths[:, vs] > 0).any(axis=1)
    return [k for k, p in enumerate(policies) if k != r and near[np.asarray(p.vertices)].any()]


def try_pair(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy], r: int, k: int, *,
             objective: str = "random", moves: Sequence[int] = (1, 2, 3), tol: float = 1e-12,
             rel_tol: float = 0.0) -> list[MarkovPolicy] | None:
    """Algorithm 6 for robots ``r`` and ``k``: the first local move whose two new chains are admissible
    patrol chains (:mod:`.mixing`) and that improves the objective on ``V_r ∪ V_k`` (all robots' chains
    counted) by more than ``tol + rel_tol * |objective|``, as a new list of policies; ``None`` if none does."""
    model = as_model(inst)
    pr, pk = policies[r], policies[k]
    subset = sorted(set(pr.vertices) | set(pk.vertices))
    base = local_objective(model, policies, subset, objective)
    for i in list(pr.vertices):
        cands: list[tuple[MarkovPolicy, MarkovPolicy] | None] = []
        if 1 in moves:
            cands.append(move_vertex(model, pr, pk, i))
        if 3 in moves:
            cands.append(share_vertex(model, pr, pk, i))
        if 2 in moves:
            cands.extend(exchange_vertices(model, pr, pk, i, j) for j in pk.vertices)
        for c in cands:
            if c is None or not all(is_admissible(model.space(p.vertices), p.matrix) for p in c):
                continue
            new = list(policies)
            new[r], new[k] = c
            try:
                val = local_objective(model, new, subset, objective)
            except ValueError:
                continue
            if val > base + tol + rel_tol * abs(base):
                return new
    return None


def distributed_improve(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy], *,
                        objective: str = "random", moves: Sequence[int] = (1, 2), max_passes: int = 10,
                        seed: int | None = 0) -> list[MarkovPolicy]:
    """Sequential stand-in for the token passing of 4.7: pairs of neighbouring robots take turns
    (random order per pass) applying Algorithm 6 until no pair improves or ``max_passes``."""
    rng = np.random.default_rng(seed)
    pols = list(policies)
    for _ in range(max_passes):
        changed = False
        for r in rng.permutation(len(pols)):
            for k in neighbouring_robots(inst, pols, int(r)):
                new = try_pair(inst, pols, int(r), k, objective=objective, moves=moves)
                if new is not None:
                    pols, changed = new, True
        if not changed:
            break
    return pols
