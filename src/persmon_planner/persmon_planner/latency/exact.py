"""``--algorithm exact``: fewest robots for Problem 3.2.2 with shared vertices, certified.

**Default engine: our model checker** (:mod:`.modelcheck`, ``backend="model-check"``).  For
R = lower bound, lower bound + 1, ... it asks whether R robots can keep every counter "steps
since the last visit" <= r(v) forever; a lasso in its state graph is a periodic plan, and an
exhausted search is a proof.

* When the instance has an exact unit q (every edge length and r(v) an integer multiple,
  :func:`~.grids.exact_unit`) with max r / q <= ``MC_CAP``, the grid is the instance itself.
  Integer-time schedules suffice for integer data (digitization of closed timing constraints,
  as the test oracle ``tests/latency/exhaustive_latency.py`` uses, checked there on a half-step
  grid), so the answer is **the optimum over all plans**: any walks, any period (no bound on it),
  robots sharing, passing through and waiting at any vertex.  ``proven_optimal`` is then True
  whenever the search finishes.
* Otherwise two grids (:func:`~.grids.model_check_grids`): plans come from the *upper* grid (lengths
  rounded up to steps of q, r down: optimal over the integer-time plans of that grid, which
  loses plans that need finer timing), proofs from the *lower* grid (lengths down, r up, loose
  constraints dropped: a relaxation, so its "no" holds for every plan).  The gap between the two
  is reported: ``lower_bound_proven`` < robots, ``proven_optimal`` False.

The start is orienteering-greedy with its shared-vertex step (``plan_latency`` passes it as
``incumbent``: this module does not import the planners), and the cheap bounds of
:mod:`.cheap_bounds` (share, pair, clique) start the lower side, so the result is never worse than the
heuristic.  When that leaves "one robot?" open (bound 1, heuristic > 1), the single-robot search
of :mod:`.single` decides it on the real lengths, no grid (half the remaining time): a lasso is a
one-robot plan, an exhausted search raises the bound to 2 (``single-robot-search``).  This is
what closes the grid gap on the 3.6.1 instances, whose large r / dmin make the grids disagree.
When the bound is <= 2 and the heuristic needs more, two robots on the parts of a 2-partition,
each part decided the same way, are tried next (a quarter of the remaining time; plans only).
When ``time_limit`` stops the search, the best plan and the best proven lower bound are returned
(``complete`` False).  Every plan goes through the exact evaluator of ``plan_latency`` like any
other.

**Integer-programming engines** (``backend="highs"``: HiGHS via ``scipy.optimize.milp``;
``"cp-sat"``: OR-Tools, only if installed) solve the same question on the time-expanded graph of
:mod:`.timegrid`: :func:`~.timegrid.periodic_model` for every common period H in (Hmax/2, Hmax]
steps (every period h <= Hmax has a multiple there, so this is optimal over integer-time plans
whose joint configuration repeats with a period <= Hmax, default 2 max r), certified by
:func:`~.timegrid.horizon_model`.  They are kept for comparison: on 4-vertex instances they need
tens of seconds per period where the model checker decides the whole question in milliseconds
(bench/README.md).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ..instance.model import Instance
from .bounds import horizon_bound
from .cheap_bounds import conflict_clique, pair_bound, share_bound
from .grids import MC_CAP, exact_unit, model_check_grids
from .modelcheck import check as mc_check
from .single import single_robot, two_robot_partition
from .timegrid import make_grid, periodic_model, periodic_walks, solve

__all__ = ["MC_CAP", "VAR_BUDGET", "exact_walks", "feasible", "model_check_grids", "upper_grid_step"]
from .walks import TimedWalk, latency

VAR_BUDGET = 60_000  # arc-step variables of one periodic program


def upper_grid_step(D: np.ndarray, r: np.ndarray, unit: float | None, max_period: float,
                    budget: int = VAR_BUDGET) -> float:
    """The finest step (unit times 1, 2, 4, ...) whose largest periodic program fits ``budget``."""
    n = len(r)
    off = ~np.eye(n, dtype=bool) & np.isfinite(D)
    base = unit if unit is not None else float(D[off].min()) / 4
    q = base
    for _ in range(40):
        arcs = int(np.count_nonzero(make_grid(D, r, q, side="upper").steps)) + n
        if arcs * math.ceil(max_period / q) <= budget:
            return q
        q *= 2
    return q


def feasible(inst: Instance, walks: list[TimedWalk]) -> bool:
    L = latency(inst, walks)
    return bool(np.all(L <= inst.r + 1e-9 * np.maximum(1.0, inst.r)))


def exact_walks(inst: Instance, *, time_limit: float | None = 60.0, backend: str = "model-check",
                max_period: float | None = None, incumbent: list[TimedWalk] | None = None,
                cap: int | None = None, progress=None) -> tuple[list[TimedWalk], dict[str, Any]]:
    """Fewest robots with a proven lower bound for any plan (see the module docstring).

    ``incumbent``: a plan to start the upper side from (``plan_latency(inst, "exact")`` passes
    orienteering-greedy's, already checked; None or False: none, the search starts from one robot
    per constrained vertex).
    """
    t0 = time.perf_counter()
    tl = math.inf if time_limit is None else float(time_limit)

    def left() -> float | None:
        return None if not np.isfinite(tl) else tl - (time.perf_counter() - t0)

    D, r = inst.distance, inst.r
    if not np.isfinite(r).any():
        raise ValueError("exact: no vertex has a latency constraint")
    if backend not in ("model-check", "highs", "cp-sat"):
        raise ValueError(f"backend: expected 'model-check', 'highs' or 'cp-sat', got {backend!r}")
    unit = exact_unit(inst)
    lb = max(share_bound(inst), pair_bound(D, r), len(conflict_clique(D, r)))
    lb_method = "cheap bounds"
    best: list[TimedWalk] | None = None
    if incumbent:
        best = list(incumbent)
    ub = len(best) if best is not None else int(np.isfinite(r).sum())
    info: dict[str, Any] = {"unit": unit, "backend": backend}
    if lb <= 1 < ub:  # one robot, decided on the real lengths (no grid)
        tl1 = left()
        one = single_robot(inst, time_limit=None if tl1 is None else max(0.05, 0.5 * tl1), unit=unit)
        info["single_robot"] = {"status": one.status, "states": one.states, "runtime_s": round(one.runtime_s, 4)}
        if one.status == "feasible" and one.walk is not None and feasible(inst, [one.walk]):
            best, ub = [one.walk], 1
        elif one.status == "infeasible":
            lb, lb_method = 2, "single-robot-search"
    if lb <= 2 < ub:  # two robots on the two parts of a partition, each decided as above
        tl2 = left()
        two = two_robot_partition(inst, time_limit=None if tl2 is None else max(0.05, 0.25 * tl2), unit=unit)
        info["two_robot_partition"] = two is not None
        if two is not None and feasible(inst, two):
            best, ub = two, 2
    if backend == "model-check":
        up, lo = model_check_grids(D, r, unit, cap=cap or MC_CAP)
        same = up is lo
        complete = True
        R = lb
        while R < ub:
            if left() is not None and left() <= 0:
                complete = False
                break
            res = mc_check(up, R, time_limit=left())
            if res.status == "feasible" and res.walks is not None and feasible(inst, res.walks):
                best, ub = res.walks, R
                break
            if res.status == "infeasible" and same:
                lb, lb_method = R + 1, "model-check"
                R += 1
                continue
            if not same:
                res_lo = mc_check(lo, R, time_limit=left(), extract=False)
                if res_lo.status == "infeasible":
                    lb, lb_method = R + 1, "model-check (lower grid)"
                    R += 1
                    continue
            complete = False
            break
        if progress:
            progress(1.0, f"{ub} robots, bound {lb}")
        info.update(grid_step=up.q, lower_grid_step=lo.q, grid_exact=same, complete=complete or ub <= lb)
    else:
        walks, extra = _milp_search(inst, unit, lb, ub, backend, max_period, left, progress)
        if walks is not None:
            best, ub = walks, len(walks)
        if extra.pop("lower_bound", lb) > lb:
            lb, lb_method = extra["horizon_lower_bound"], "horizon-ilp"
        info.update(extra)
    if best is None:
        raise ValueError("exact: no plan found within the time limit (give more --time-limit)")
    info.update(lower_bound_proven=lb, lower_bound_method=lb_method, proven_optimal=ub <= lb)
    return best, info


def _milp_search(inst: Instance, unit: float | None, lb: int, ub: int, backend: str, max_period: float | None,
                 left, progress) -> tuple[list[TimedWalk] | None, dict[str, Any]]:
    """The integer-programming alternative: horizon certificate, then periodic programs per H."""
    D, r = inst.distance, inst.r
    info: dict[str, Any] = {}
    best = None
    tl = left()
    if ub > lb:
        hz = horizon_bound(D, r, integer=True, time_limit=None if tl is None else max(0.05, 0.4 * tl),
                           unit=unit, backend=backend)
        info["horizon"] = {k: hz[k] for k in ("q", "T", "status", "runtime_s")}
        info["horizon_lower_bound"] = hz["lower_bound"]
        if hz["lower_bound"] > lb:
            info["lower_bound"] = lb = hz["lower_bound"]
    rmax = float(r[np.isfinite(r)].max())
    Hreal = 2 * rmax if max_period is None else float(max_period)
    q = upper_grid_step(D, r, unit, Hreal)
    grid = make_grid(D, r, q, side="upper")
    Hmax = max(1, int(math.floor(Hreal / q + 1e-9)))
    periods = list(range(Hmax // 2 + 1, Hmax + 1))
    done = 0
    for k, H in enumerate(periods):
        tl = left()
        if ub <= lb or (tl is not None and tl <= 0):
            break
        prog, lay = periodic_model(grid, H, max_robots=ub - 1)
        sol = solve(prog, time_limit=tl, backend=backend, stop_at=lb)
        if sol.x is not None:
            walks = periodic_walks(grid, lay, sol.x)
            if len(walks) < ub and feasible(inst, walks):
                best, ub = walks, len(walks)
        if sol.status in ("optimal", "infeasible"):
            done += 1
        else:
            break  # the time limit stopped this period
        if progress:
            progress((k + 1) / len(periods), f"period {H} of {Hmax}: {ub} robots, bound {lb}")
    info.update(complete=done == len(periods) or ub <= lb, grid_step=q,
                grid_exact=unit is not None and abs(q - unit) < 1e-12, max_period=Hmax * q,
                periods_solved=done, periods=len(periods))
    return best, info
