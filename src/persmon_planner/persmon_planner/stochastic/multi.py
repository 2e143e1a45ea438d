"""Centralised multi-robot ascent (thesis 4.6.2) for f, f2 and f3.

One robot's chain is improved at a time with Algorithm 5 while the others are fixed.  Observation
4.6.1 reduces that step to a single-robot problem with modified data:

* ``random`` (f): with the shared-duration correction of :mod:`.objective`, the other robots
  enter through the modified duration measure ``prod_{k != r} (1 - D_k(j, L)) g_j(dL)``
  (:func:`~.objective.others_measure`); for fixed durations this is exactly the thesis'
  ``phi~_j = phi_j prod_{k != r} miss_k(j)``.
* ``adversarial-time`` (f2) and ``adversarial-vertex`` (f3): the thesis' ``phi~_j = phi_j prod_{k != r}
  max_e S_k(e, j)`` is the printed eq. 4.17, which over-estimates f2/f3 for random durations (third
  correction in :mod:`.objective`).  The others enter instead through the set, per vertex, of their
  joint escape curves weighted by the duration, ``p_j(u) prod_{k != r} P(T_k > u)`` over their joint
  states (Pareto-pruned, :func:`~.objective.others_escape_sets`); robot r's team value is then the
  corrected f2/f3 exactly (:func:`~.objective.miss_given_others`).

The team objective never decreases (each step is an ascent step on it).  The ascent stops when a
full round over the robots improves nothing (by more than ``tol``) or after ``max_rounds``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .direct_search import DirectSearchResult, direct_search
from .mixing import is_admissible
from .model import MarkovPolicy, StochasticModel
from .objective import (
    ChainError,
    detection_curve,
    hitting_pmf,
    miss_given_measure,
    miss_given_others,
    others_escape_sets,
    others_measure,
    robot_curves,
    time_stationary,
)

OBJECTIVES = ("random", "adversarial-time", "adversarial-vertex")


def check_objective(objective: str) -> str:
    if objective not in OBJECTIVES:
        raise ValueError(f"objective: expected one of {', '.join(OBJECTIVES)}, got {objective!r}")
    return objective


class RobotObjective:
    """The team objective as a function of one robot's matrix, the others fixed (Observation 4.6.1).

    Calling it with a matrix on ``vertices`` returns the team value (``-inf`` if the matrix has
    more than one closed class).  ``tie_break`` adds a small secondary term to the adversarial
    objectives so that the search can move on their plateaus (f2 and f3 are flat, often 0, while
    some robot uses an edge too long to detect anything after it): ``tie_break * f`` for f2 and
    ``tie_break * mean_j log(1e-6 + phi_j P[worst-case detection at j] / max phi)`` (a smooth proxy of the
    minimum that penalises giving up a vertex) for f3; it is 0 for ``random``.  ``patrol=True`` admits
    only patrol chains (irreducible on ``vertices``, the mixing bound of :mod:`.mixing`); others are ``-inf``.
    """

    def __init__(self, model: StochasticModel, vertices: Sequence[int], others: Sequence[MarkovPolicy],
                 objective: str = "random", tie_break: float = 0.0, patrol: bool = False) -> None:
        self.model = model
        self.patrol = bool(patrol)
        self.objective = check_objective(objective)
        self.space = model.space(list(vertices))
        self.tie_break = float(tie_break) if objective != "random" else 0.0
        vs = self.space.vs
        outside = np.setdiff1d(np.arange(model.n), vs)
        w = model.weight
        if objective == "random" or (self.tie_break and objective == "adversarial-time"):
            self.nu = others_measure(model, robot_curves(model, others))
            self.const_random = float(w[outside] @ (1.0 - self.nu[outside, :, 0].sum(axis=1)))
        if objective != "random":
            self.escape_sets = others_escape_sets(model, others)  # (n, K, T+1)
            self.outside = outside

    def parts(self, P: np.ndarray) -> tuple[float, float]:
        """``(objective value, f)`` (f only if needed, else nan)."""
        sp, model = self.space, self.model
        A = hitting_pmf(sp, P)
        pi_hat = time_stationary(sp, P)
        f_val = np.nan
        if self.objective == "random" or (self.tie_break and self.objective == "adversarial-time"):
            D = detection_curve(sp, P, A=A, pi_hat=pi_hat)
            miss = miss_given_measure(sp, D, self.nu)
            f_val = self.const_random + float(sp.weight @ (1.0 - miss))
        if self.objective == "random":
            return f_val, f_val
        team = miss_given_others(sp, P, self.escape_sets, A=A, pi_hat=pi_hat)
        if self.objective == "adversarial-time":
            val = float(model.weight @ (1.0 - team))
        else:
            covered = model.phi * (1.0 - team)
            val = float(np.min(covered))
            f_val = float(np.mean(np.log(1e-6 + covered / max(model.phi.max(), 1e-12))))  # soft proxy of the min
        return val, f_val

    def row_weights(self, P: np.ndarray) -> np.ndarray:
        """The stationary visit rates ``pi_hat`` (0 on transient vertices), for ordering the polls."""
        try:
            return time_stationary(self.space, P)
        except (ChainError, np.linalg.LinAlgError):
            return np.ones(self.space.k)

    def __call__(self, P: np.ndarray) -> float:
        if self.patrol and not is_admissible(self.space, P):
            return -np.inf
        try:
            val, f_val = self.parts(P)
        except (ChainError, np.linalg.LinAlgError):
            return -np.inf
        return val + self.tie_break * f_val if self.tie_break else val


def random_start(model: StochasticModel, vertices: Sequence[int], rng: np.random.Generator,
                 concentration: float = 2.0) -> np.ndarray:
    """A random chain on the allowed edges: each row ~ Dirichlet(concentration) on its support."""
    sp = model.space(list(vertices))
    P = np.zeros((sp.k, sp.k))
    for i in range(sp.k):
        nb = sp.neighbours(i)
        P[i, nb] = rng.dirichlet(np.full(len(nb), concentration))
    return P


def voronoi_partition(model: StochasticModel, robots: int, seed: int | None = 0) -> list[list[int]]:
    """Split the vertices into ``robots`` graph-Voronoi cells around farthest-point seeds.

    Seeds: the heaviest vertex, then repeatedly the vertex farthest (shortest-path, symmetrised)
    from the seeds chosen.  Each vertex joins its nearest seed; on an undirected graph each cell
    induces a connected subgraph (a vertex's shortest path from its seed stays in the cell).  A
    cell whose induced subgraph is not strongly connected (possible on directed graphs) is
    replaced by all vertices.  With more robots than vertices the extra robots get all vertices.
    """
    from scipy.sparse.csgraph import connected_components

    D = model.inst.distance
    D = np.minimum(D, D.T)
    rng = np.random.default_rng(seed)
    n = model.n
    first = int(np.argmax(model.weight + 1e-9 * rng.random(n)))
    seeds = [first]
    while len(seeds) < min(robots, n):
        d = D[:, seeds].min(axis=1)
        d[seeds] = -1
        seeds.append(int(np.argmax(d + 1e-9 * rng.random(n))))
    owner = np.argmin(D[:, seeds], axis=1)
    cells = [sorted(int(v) for v in np.nonzero(owner == c)[0]) for c in range(len(seeds))]
    out = []
    adj = model.lengths > 0
    for cell in cells:
        ok = len(cell) > 0 and connected_components(adj[np.ix_(cell, cell)], directed=True, connection="strong")[0] == 1
        out.append(cell if ok else list(range(n)))
    out += [list(range(n)) for _ in range(robots - len(out))]
    return out


@dataclass
class AscentResult:
    policies: list[MarkovPolicy]
    value: float
    rounds: int
    seconds: float
    history: list[tuple[int, int, int, float]] = field(default_factory=list)  # (round, robot, iteration, value)
    team_history: list[tuple[int, int, float]] = field(default_factory=list)  # (round, robot, team value after)
    searches: list[DirectSearchResult] = field(default_factory=list, repr=False)


def centralized_ascent(model: StochasticModel, robots: int, objective: str = "random", *,
                       seed: int | None = 0, vertex_sets: Sequence[Sequence[int]] | None = None,
                       start: Sequence[np.ndarray] | None = None, max_rounds: int = 5, tol: float = 1e-7,
                       tie_break: float = 1e-3, time_limit: float | None = None, patrol: bool = False,
                       progress: Callable[[float, str], None] | None = None, **search_options) -> AscentResult:
    """4.6.2: improve each robot's chain in turn with Algorithm 5 until no robot improves the team value.

    ``vertex_sets`` (default: every robot on all vertices) and ``start`` matrices may be given;
    otherwise the starting chains are random (seeded).  ``patrol=True``: every chain must stay an admissible
    patrol chain of its set (:mod:`.mixing`; the starts are then the simple random walks).  Extra keyword
    arguments go to
    :func:`~.direct_search.direct_search` (e.g. ``gamma_min``, ``M``, ``random_directions``).
    """
    check_objective(objective)
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    sets = [list(range(model.n)) for _ in range(robots)] if vertex_sets is None else [list(s) for s in vertex_sets]
    if len(sets) != robots:
        raise ValueError(f"vertex_sets: expected {robots} sets, got {len(sets)}")
    if start is not None:
        mats = [np.asarray(P, float) for P in start]
    elif patrol:
        mats = [model.space(s).mask / model.space(s).mask.sum(axis=1, keepdims=True) for s in sets]
    else:
        mats = [random_start(model, s, rng) for s in sets]
    policies = [MarkovPolicy(s, P) for s, P in zip(sets, mats)]
    history: list[tuple[int, int, int, float]] = []
    searches: list[DirectSearchResult] = []
    team_history: list[tuple[int, int, float]] = []

    def team_value(pols: list[MarkovPolicy], tb: float = 0.0) -> float:
        return RobotObjective(model, pols[0].vertices, pols[1:], objective, tb)(pols[0].matrix)

    current = team_value(policies)
    current_tb = team_value(policies, tie_break)  # acceptance uses the tie-broken value (plateaus)
    history.append((0, -1, 0, current))
    rounds = 0
    for rnd in range(1, max_rounds + 1):
        rounds = rnd
        improved = False
        for r in range(robots):
            if time_limit is not None and time.perf_counter() - t0 > time_limit:
                break
            others = policies[:r] + policies[r + 1:]
            obj = RobotObjective(model, policies[r].vertices, others, objective, tie_break, patrol=patrol)
            left = None if time_limit is None else max(0.0, time_limit - (time.perf_counter() - t0))
            res = direct_search(obj, obj.space.mask, policies[r].matrix, seed=int(rng.integers(2**31)),
                                time_limit=left, row_weights=obj.row_weights, **search_options)
            searches.append(res)
            new_pols = policies[:r] + [MarkovPolicy(policies[r].vertices, res.matrix)] + policies[r + 1:]
            new_val, new_tb = team_value(new_pols), team_value(new_pols, tie_break)
            # the search's own values: the team f for "random"; with the tie-break for f2/f3
            history.extend((rnd, r, it, v) for it, _ev, v in res.history[1:])
            if new_tb > current_tb + tol and new_val >= current - 1e-12:
                policies, current, current_tb, improved = new_pols, new_val, new_tb, True
            team_history.append((rnd, r, current))
            if progress is not None:
                frac = min(1.0, (rnd - 1 + (r + 1) / robots) / max_rounds)
                progress(frac, f"round {rnd} robot {r}: {current:.6g}")
        if not improved or (time_limit is not None and time.perf_counter() - t0 > time_limit):
            break
    return AscentResult(policies, float(current), rounds, time.perf_counter() - t0, history, team_history, searches)
