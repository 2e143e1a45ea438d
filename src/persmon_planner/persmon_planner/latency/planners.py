"""The latency planners behind ``persmon plan latency`` and the planner node (thesis chapter 3).

``plan_latency(inst, algorithm, robots=..., seed=...)`` dispatches to ``ALGORITHMS`` and checks
every result with the exact evaluator (:func:`persmon_planner.latency.walks.latency`) before
returning it.  Planners register themselves in ``ALGORITHMS`` as
``fn(inst, *, robots, seed, progress, **options) -> (walks, info)``.

=====================  ============================================  ===========================
name                   thesis                                        module
=====================  ============================================  ===========================
tsp-spacing            3.2.1 / 3.3.1: one TSP tour, equal spacing     here
approx                 Algorithm 1, Remark 3.3.4                      :mod:`.approx`
greedy                 3.4.2                                          :mod:`.greedy`
recursive-greedy       3.4.3                                          :mod:`.greedy`
orienteering-greedy    Algorithm 2                                    :mod:`.orienteering_greedy`
latency-walks          Algorithm 3 (needs ``robots``)                 :mod:`.minmax`
bicriteria             Proposition 3.5.3                              :mod:`.minmax`
exact                  fewest robots, shared vertices, certified      :mod:`.exact`
=====================  ============================================  ===========================

The constraint planners (all but ``latency-walks``) return the fewest robots they find meeting
every r(v) when ``robots`` is None; with ``robots`` given they raise ValueError if they need
more, and place any spare robots as extra phase-shifted copies of existing walks (extra visits
never raise a latency).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..instance.durations import InstanceError
from ..instance.model import Instance
from ..routing.cycle_cover import best_tour
from ..routing.tsp import tour_length
from .approx import approx_walks, robots_for_cycle, spaced
from .cheap_bounds import share_bound as lower_bound
from .exact import exact_walks
from .greedy import greedy as _greedy
from .greedy import recursive_greedy as _recursive_greedy
from .minmax import bicriteria, latency_walks
from .orienteering_greedy import orienteering_greedy as _orienteering_greedy
from .shared import shared_step
from .walks import TimedWalk, latency, minimal_walk, walk_length

Progress = Callable[[float, str], None]
PlannerFn = Callable[..., tuple[list[TimedWalk], dict[str, Any]]]
ALGORITHMS: dict[str, PlannerFn] = {}
CONSTRAINT_PLANNERS = {"tsp-spacing", "approx", "greedy", "recursive-greedy", "orienteering-greedy", "bicriteria",
                       "exact"}
TOL = 1e-9


@dataclass
class LatencyPlan:
    """A planner's result: walks, robot count, exact latencies, runtime and planner details."""

    walks: list[TimedWalk]
    algorithm: str
    robots: int
    latency: np.ndarray
    runtime_s: float
    info: dict[str, Any] = field(default_factory=dict)


def register(name: str) -> Callable[[PlannerFn], PlannerFn]:
    def deco(fn: PlannerFn) -> PlannerFn:
        ALGORITHMS[name] = fn
        return fn
    return deco


def equally_spaced(cycle: list[int], length: float, robots: int) -> list[TimedWalk]:
    """``robots`` robots on one closed cycle, robot k a phase k * length / robots ahead (3.2.1)."""
    return spaced(cycle, length, robots)


def _constrained_closure(inst: Instance) -> tuple[np.ndarray, np.ndarray]:
    r = inst.r
    if not np.isfinite(r).any():
        raise InstanceError("latency: no vertex has a latency constraint; give r(v) or use latency-walks "
                            "with a robot count")
    return inst.distance, r


@register("tsp-spacing")
def tsp_spacing(inst: Instance, *, robots: int | None = None, seed: int | None = None,
                progress: Progress | None = None, **_: Any) -> tuple[list[TimedWalk], dict[str, Any]]:
    """One TSP tour of the constrained vertices with robots equally spaced on it (3.2.1, 3.3.1).

    On a cycle of length l with k equally spaced robots every vertex has latency l / k, so the
    fewest robots meeting every constraint is ceil(l / min r).  Without constraints the tour
    visits every vertex.  ``seed`` is unused (the TSP solver is deterministic for n <= 20 and
    time-bounded beyond).
    """
    D, r = inst.distance, inst.r
    V = np.nonzero(np.isfinite(r))[0]
    if len(V) == 0:
        V = np.arange(inst.n)
    tour = [int(V[k]) for k in best_tour(D[np.ix_(V, V)])]
    length = tour_length(D, tour)
    need = robots_for_cycle(length, float(r[V].min())) if np.isfinite(r).any() else 1
    if robots is not None and robots < need:
        raise ValueError(f"tsp-spacing: the tour of length {length:g} needs {need} robots for "
                         f"min r = {float(r[V].min()):g}, only {robots} given")
    if progress:
        progress(1.0, "tsp tour")
    return equally_spaced(tour, length, robots or need), {"tour_length": length}


@register("approx")
def _approx(inst: Instance, *, robots: int | None = None, seed: int | None = None,
            progress: Progress | None = None, remark_334: bool = True, **_: Any) -> tuple[list[TimedWalk], dict]:
    """Algorithm 1 (O(log rho) approximation) with the TSP option of Remark 3.3.4."""
    D, r = _constrained_closure(inst)
    return approx_walks(D, r, remark_334=remark_334, progress=progress)


def _heuristic(fn: Callable[..., tuple[list[TimedWalk], dict]]) -> PlannerFn:
    def run(inst: Instance, *, robots: int | None = None, seed: int | None = None,
            progress: Progress | None = None, start: str = "min-r", **options: Any) -> tuple[list[TimedWalk], dict]:
        D, r = _constrained_closure(inst)
        return fn(D, r, start=start, seed=seed, progress=progress, **options)
    run.__doc__ = fn.__doc__
    return run


register("greedy")(_heuristic(_greedy))
register("recursive-greedy")(_heuristic(_recursive_greedy))
_og = _heuristic(_orienteering_greedy)


@register("orienteering-greedy")
def _orienteering_greedy_shared(inst: Instance, *, robots: int | None = None, seed: int | None = None,
                                progress: Progress | None = None, shared: bool = True, shared_time: float = 1.0,
                                **options: Any) -> tuple[list[TimedWalk], dict]:
    """Algorithm 2, then (``shared``, default) the shared-vertex step of :mod:`.shared`: g walks
    replaced by g - 1 sharing vertices wherever the model checker finds them within
    ``shared_time`` seconds (``shared=False``: the partitioned walks of Algorithm 2 alone)."""
    walks, info = _og(inst, robots=robots, seed=seed, progress=progress, **options)
    if shared and len(walks) > 1:
        walks, extra = shared_step(inst, walks, time_budget=shared_time, lower=lower_bound(inst))
        info = dict(info, **extra)
    return walks, info


def add_spare_robots(inst: Instance, walks: list[TimedWalk], robots: int) -> list[TimedWalk]:
    """Pad ``walks`` to ``robots`` walks: copies of the walk with the largest max L/r, phase-shifted.

    The copy starts half-way into the largest phase gap of that walk's robots; it only adds
    visits, so no latency grows.
    """
    walks = list(walks)
    r = np.where(np.isfinite(inst.r), inst.r, np.inf)
    while len(walks) < robots:
        groups: dict[tuple[int, ...], list[TimedWalk]] = {}
        for w in walks:
            groups.setdefault(tuple(w.vertices), []).append(w)
        L = latency(inst, walks)
        best, key = -1.0, None
        for k in groups:
            if len(k) < 2:
                continue
            ratio = float(np.max(np.where(np.isfinite(r[list(k)]), L[list(k)] / r[list(k)], L[list(k)])))
            if ratio > best:
                best, key = ratio, k
        if key is None:  # every walk stands still: a copy adds nothing, duplicate the first
            walks.append(TimedWalk(list(walks[0].vertices), phase=walks[0].phase))
            continue
        ws = groups[key]
        T = walk_length(inst, ws[0])
        ph = np.sort(np.mod([w.phase for w in ws], T)) if T > 0 else np.zeros(1)
        gaps = np.diff(np.r_[ph, ph[0] + T])
        k = int(np.argmax(gaps))
        walks.append(TimedWalk(list(key), phase=float((ph[k] + gaps[k] / 2) % T) if T > 0 else 0.0))
    return walks


def plan_latency(inst: Instance, algorithm: str = "tsp-spacing", *, robots: int | None = None,
                 seed: int | None = None, progress: Progress | None = None, check: bool | None = None,
                 **options: Any) -> LatencyPlan:
    """Run a chapter 3 planner and verify its walks with the exact latency evaluator.

    ``robots=None`` asks the constraint planners for the fewest robots that meet every r(v).
    ``check`` (default: on for the constraint planners) raises InstanceError if the plan violates
    a constraint (for ``bicriteria`` with ``alpha > 1``: the relaxed constraint alpha r(v)).
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm: unknown {algorithm!r}; choose from {sorted(ALGORITHMS)}")
    if robots is not None and robots < 1:
        raise ValueError(f"robots: must be >= 1, got {robots}")
    inst.require_connected()
    t0 = time.perf_counter()
    walks, info = ALGORITHMS[algorithm](inst, robots=robots, seed=seed, progress=progress, **options)
    walks = [minimal_walk(w) for w in walks]  # e.g. (a, b, a, b) -> (a, b): same motion, shorter period
    constraint = algorithm in CONSTRAINT_PLANNERS
    if constraint and robots is not None and algorithm != "tsp-spacing":
        if len(walks) > robots:
            raise ValueError(f"{algorithm}: needs {len(walks)} robots to meet every latency constraint, "
                             f"only {robots} given")
        info = dict(info, robots_needed=len(walks))
        walks = add_spare_robots(inst, walks, robots)
    runtime = time.perf_counter() - t0
    L = latency(inst, walks)
    if check is None:
        check = constraint and bool(np.isfinite(inst.r).any())
    if check:
        bound = inst.r * float(info.get("relaxation", 1.0))
        bad = np.nonzero(L > bound + TOL * np.maximum(1.0, bound))[0]
        if len(bad):
            v = bad[0]
            raise InstanceError(f"{algorithm}: plan violates r({inst.ids[v]!r}) = {bound[v]:g} "
                                f"(latency {L[v]:g}) at {len(bad)} vertices")
    if progress:
        progress(1.0, "plan verified")
    fin = np.isfinite(inst.r)
    info = dict(info, max_latency=float(L.max()) if len(L) else 0.0,
                max_weighted_latency=float(np.max(inst.phi * np.where(inst.phi > 0, L, 0.0))),
                max_latency_ratio=float(np.max(L[fin] / inst.r[fin])) if fin.any() else None,
                lower_bound=lower_bound(inst) if fin.any() else None)
    return LatencyPlan(walks, algorithm, len(walks), L, runtime, info)


@register("latency-walks")
def _latency_walks(inst: Instance, *, robots: int | None = None, seed: int | None = None,
                   progress: Progress | None = None, safeguard: bool = True, **_: Any) -> tuple[list[TimedWalk], dict]:
    """Algorithm 3 (LatencyWalks) for Problem 3.5.1 with the instance weights phi; needs ``robots``."""
    if robots is None:
        raise ValueError("latency-walks: needs a robot count (--robots R); it minimises the maximum weighted "
                         "latency of R robots (Problem 3.5.1)")
    walks, cost, info = latency_walks(inst.distance, inst.phi, robots, safeguard=safeguard)
    if progress:
        progress(1.0, "latency walks")
    return walks, dict(info, cost_bound=cost)


@register("bicriteria")
def _bicriteria(inst: Instance, *, robots: int | None = None, seed: int | None = None,
                progress: Progress | None = None, alpha: float = 1.0, safeguard: bool = True,
                **_: Any) -> tuple[list[TimedWalk], dict]:
    """Proposition 3.5.3: fewest robots for which LatencyWalks meets alpha r(v) (reported as relaxation)."""
    D, r = _constrained_closure(inst)
    return bicriteria(D, r, alpha=alpha, r_low=max(1, lower_bound(inst)), safeguard=safeguard, progress=progress)


@register("exact")
def _exact(inst: Instance, *, robots: int | None = None, seed: int | None = None,
           progress: Progress | None = None, time_limit: float | None = 60.0, backend: str = "model-check",
           max_period: float | None = None, **_: Any) -> tuple[list[TimedWalk], dict]:
    """Fewest robots with shared vertices from an integer program, with a proven lower bound (:mod:`.exact`)."""
    _constrained_closure(inst)
    start = plan_latency(inst, "orienteering-greedy").walks
    return exact_walks(inst, time_limit=time_limit, backend=backend, max_period=max_period, progress=progress,
                       incumbent=start)
