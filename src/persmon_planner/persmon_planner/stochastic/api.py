"""Public entry points for the CLI and the nodes: plan and evaluate Markov patrolling policies (thesis ch. 4)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..instance.model import Instance
from ._blas import single_threaded_blas
from .model import MarkovPolicy, StochasticModel
from .multi import OBJECTIVES, centralized_ascent, check_objective, voronoi_partition
from .objective import as_model, evaluate, time_stationary
from .tours import orienteering_policies

ALGORITHMS = ("direct-search", "orienteering-tours")
CHAINS = ("patrol", "free")

__all__ = ["ALGORITHMS", "CHAINS", "OBJECTIVES", "MarkovPolicy", "evaluate_markov", "plan_markov", "policies_from_plan",
           "policies_to_plan", "prune_transient"]


def prune_transient(model: StochasticModel, policy: MarkovPolicy) -> MarkovPolicy:
    """Drop the vertices a chain never visits in steady state, leaving one communicating class.

    Raises ValueError if the chain has more than one closed class (4.10's last constraint).
    """
    space = model.space(policy.vertices)
    classes = space.closed_classes(policy.matrix)
    if len(classes) != 1:
        raise ValueError(f"policy has {len(classes)} closed communicating classes; expected one")
    keep = classes[0]
    if len(keep) == space.k:
        return policy
    P = policy.matrix[np.ix_(keep, keep)]
    P = P / P.sum(axis=1, keepdims=True)
    return MarkovPolicy([policy.vertices[a] for a in keep], P)


def check_chains(chains: str) -> str:
    if chains not in CHAINS:
        raise ValueError(f"chains: expected one of {', '.join(CHAINS)}, got {chains!r}")
    return chains


def plan_markov(inst: Instance | StochasticModel, robots: int, *, objective: str = "random",
                algorithm: str = "direct-search", seed: int | None = None, chains: str = "free",
                progress: Callable[[float, str], None] | None = None, **options: Any) -> list[MarkovPolicy]:
    """Markov chains for ``robots`` robots maximising f / f2 / f3 (``objective``: random / adversarial-time /
    adversarial-vertex).

    ``chains`` says which chains are admitted (``persmon plan markov --chains``, default there ``patrol``;
    the library keeps the thesis' problem by default):

    * ``"patrol"``: only *patrol chains* (:mod:`.mixing`), the rule of the distributed agents (4.7, the
      token ring): irreducible on the robot's whole vertex set and reaching every vertex of it, on average,
      within twice the simple random walk's time.  The direct search starts from the random walks on the
      sets (the ``start`` choice then only picks the sets: all vertices, the Voronoi cells, or the tours'
      vertices; default: the cells, as the distributed agents patrol regions) and every step stays
      admissible, so no vertex is pruned and no robot parks.  On the instance of the next item the cells
      give f = 19.55 (110 s here) against 15.79 (365 s) with every robot on all 16 vertices: a patrol chain must
      reach every vertex of its set within the mixing bound, which is costly on the whole graph.
    * ``"free"``: the thesis' problem 4.10, any chain with one communicating class.  f is a long-run
      average, and where edges are long against the event durations (4.9.1's instances: durations below
      20, edges up to 116) staying at one heavy vertex scores well under f: the ascent drifts to stays of
      probability near 1, the other vertices become transient and are pruned, and the robot parks (on
      ``generate stochastic --n 16 --seed 4243``, 3 robots, seed 5: three chains ``[[1.0]]``).  Such a
      plan earns its f (the best the search found for the stated problem) but patrols nothing.

    ``algorithm="direct-search"``: the centralised ascent of 4.6.2 with Algorithm 5 (options go to
    :func:`~.multi.centralized_ascent` and :func:`~.direct_search.direct_search`, e.g.
    ``max_rounds``, ``time_limit``, ``gamma_min``; ``restarts=k`` keeps the best of k seeded runs).
    ``start``: ``"random"`` (the thesis: random chains on all vertices; default for f and f2),
    ``"partition"`` (random chains on graph-Voronoi cells, :func:`~.multi.voronoi_partition`;
    default for f3, which is 0 on every full-graph chain using a long edge — an adversary waits
    for it; 4.9.3 also used partitions there) or ``"orienteering-tours"`` (Algorithm 4's tours,
    so the result is at least as good as Algorithm 4) or ``"best"`` (both the objective's default
    start and the tours; the better result is kept.  Where the best policy is to stay at one heavy
    vertex, the random start stalls at a poor stay loop: in the 100 x 100 square at n = 10 it gets
    1.82 against 8.44 from the tours, bench/README.md).
    ``algorithm="orienteering-tours"``: Algorithm 4 (option ``tour_length``).
    Every returned chain has one communicating class over its ``vertices`` (never-visited
    vertices are pruned).  Deterministic for a given seed.
    """
    check_objective(objective)
    check_chains(chains)
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm: expected one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
    if robots < 1:
        raise ValueError(f"robots: must be >= 1, got {robots}")
    model = as_model(inst)
    with single_threaded_blas():
        if algorithm == "orienteering-tours":
            pols = orienteering_policies(model, robots, options.get("tour_length"))
            if progress is not None:
                progress(1.0, "orienteering tours")
        elif options.get("start") == "best":
            from .objective import local_objective

            cands = [plan_markov(model, robots, objective=objective, algorithm=algorithm, seed=seed, progress=progress,
                                 chains=chains, **{**options, "start": st}) for st in (None, "orienteering-tours")]
            vals = [local_objective(model, c, range(model.n), objective) for c in cands]
            return cands[int(np.argmax(vals))]
        else:
            opts = dict(options)
            start = opts.pop("start", None)
            tour_length = opts.pop("tour_length", None)
            if start is None:
                start = "partition" if objective == "adversarial-vertex" or chains == "patrol" else "random"
            if start == "partition":
                opts.setdefault("vertex_sets", voronoi_partition(model, robots, seed))
                start = None
            elif start == "random":
                start = None
            if start == "orienteering-tours":
                tours = orienteering_policies(model, robots, tour_length)
                if chains == "patrol":  # a tour is a patrol chain of its own vertices, not of all of them
                    opts["vertex_sets"] = [list(t.vertices) for t in tours]
                    opts["start"] = [t.matrix for t in tours]
                else:
                    opts["vertex_sets"] = [list(range(model.n))] * robots
                    opts["start"] = [_embed(model, t) for t in tours]
            elif start is not None:
                opts["start"] = start
            if chains == "patrol":
                opts["patrol"] = True
            restarts = int(opts.pop("restarts", 1))
            rng = np.random.default_rng(seed)
            best = None
            for _ in range(max(1, restarts)):
                res = centralized_ascent(model, robots, objective, seed=int(rng.integers(2**31)), progress=progress,
                                         **opts)
                if best is None or res.value > best.value:
                    best = res
            pols = best.policies
        pols = [prune_transient(model, p) for p in pols]
    if chains == "patrol":
        from .mixing import check_patrol

        for r, p in enumerate(pols):
            check_patrol(model.space(p.vertices), p.matrix, what=f"robots[{r}].matrix")
    return pols


def _embed(model: StochasticModel, tour: MarkovPolicy) -> np.ndarray:
    """A tour's chain written on all vertices (the others move uniformly, so a search can start from it)."""
    space = model.space(list(range(model.n)))
    P = space.mask / space.mask.sum(axis=1, keepdims=True)
    P = P.astype(float)
    for a, v in enumerate(tour.vertices):
        P[v] = 0.0
        for b, u in enumerate(tour.vertices):
            P[v, u] = tour.matrix[a, b]
    return P


def evaluate_markov(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy]) -> dict:
    """``expected_reward`` (f), ``f2``, ``f3``, ``total_reward`` (phi^T psi), per-vertex ``detection``
    (random events, by position) and ``detection_adversarial``; policies are validated first."""
    model = as_model(inst)
    for r, p in enumerate(policies):
        space = model.space(p.vertices)
        try:
            space.check(p.matrix)
            time_stationary(space, p.matrix)
        except ValueError as exc:
            raise ValueError(f"robots[{r}]: {exc}") from None
    with single_threaded_blas():
        return evaluate(model, policies)


def policies_to_plan(inst: Instance, policies: Sequence[MarkovPolicy]) -> dict:
    """The ``markov`` plan document: ``{"kind": "markov", "robots": [{"robot", "vertices": [ids], "matrix"}]}``."""
    return {"kind": "markov", "robots": [{"robot": r, **p.to_dict(inst)} for r, p in enumerate(policies)]}


def policies_from_plan(inst: Instance, plan: dict) -> list[MarkovPolicy]:
    """Parse a ``markov`` plan document (vertex ids) into policies (positions); errors name the field."""
    robots = plan.get("robots") if isinstance(plan, dict) else None
    if not isinstance(robots, list):
        raise ValueError("plan.robots: expected a list")
    out = []
    for r, entry in enumerate(robots):
        if not isinstance(entry, dict) or "vertices" not in entry or "matrix" not in entry:
            raise ValueError(f"plan.robots[{r}]: expected an object with vertices and matrix")
        vs = [inst.idx(v) for v in entry["vertices"]]
        M = np.asarray(entry["matrix"], dtype=float)
        if M.shape != (len(vs), len(vs)):
            raise ValueError(f"plan.robots[{r}].matrix: expected {len(vs)} x {len(vs)}, got {M.shape}")
        out.append(MarkovPolicy(vs, M))
    return out
