"""Lower bounds on the robots of ANY plan for Problem 3.2.2 (shared vertices and waiting allowed).

``persmon bound`` reports the largest of these (:func:`lower_bound_report`).  All are valid for
every set of walks meeting L(W, v) <= r(v), real-valued times included.  Throughout, d is the
metric closure and "after the transient" means after every constrained vertex has been visited
once (a plan meeting the constraints visits each of them infinitely often).

**Fact W (windows).** After the transient, every closed time interval of length r(v) contains a
time at which some robot is at v: if [t, t + r(v)] contained none, t would lie in a gap between
a departure d_i < t and the next arrival a_{i+1} > t + r(v), so a_{i+1} - d_i > r(v).

* ``share`` (:func:`~.cheap_bounds.share_bound`, also ``planners.lower_bound``): ceil(sum_v min(1, dmin(v)/r(v))).
* ``pair``: if some constrained u, v have d(u, v) + d(v, u) > min(r(u), r(v)), one robot is not
  enough.  *Proof.* With one robot, that robot makes every visit; say r(u) <= r(v).  Between its
  last departure from u before some visit to v and its next arrival at u, at least
  d(u, v) + d(v, u) > r(u) passes, a gap of u.  (The issue's conflict rule "2 d(u, v) >
  min(r(u), r(v)) for every pair of a clique needs a robot each" is *not* valid once robots share
  vertices: Example 3.4.1 has all four vertices pairwise in conflict and 3 robots suffice; the
  tests check this.  It holds only for R = 1, which is this bound.)
* ``clique``: call u, v *in conflict* if d(u, v) > (r(u) + r(v)) / 2 and d(v, u) > (r(u) + r(v)) / 2.
  Then R >= the largest set of pairwise conflicting vertices.  *Proof.* Fix an instant t after the
  transient.  By Fact W, each v has a robot at v at some time in I_v = [t - r(v)/2, t + r(v)/2].
  One robot at u at time x in I_u and at v at time y in I_v needs |y - x| >= d(u, v) (or d(v, u),
  by the order of the two visits), but |y - x| <= (r(u) + r(v)) / 2 < both distances.  So the
  vertices of a conflict clique are visited in their windows by pairwise different robots.  The
  centred windows are the choice that makes the pair condition symmetric; any fixed shifts would
  do.  Computed exactly with networkx's max_weight_clique.
* ``single-robot-search``: when the bounds above are 1, the exact one-robot decision of
  :mod:`.single` on the real lengths (no grid; proof there: holds never help one robot, so its
  plans are vertex sequences, and an exhausted search from all ages 0 refutes them all); its
  "infeasible" gives 2.  Its "feasible" means 1 is the optimum, so nothing else is run.
* ``model-check``: the model checker of :mod:`.modelcheck` answering "no" for R robots on the
  lower grid (below), a relaxation, so R + 1 robots are needed by any plan.
* ``horizon-lp`` / ``horizon-ilp``: the LP relaxation, or the integer program itself, of
  :func:`persmon_planner.latency.timegrid.horizon_model` (bounded model checking): the instance
  with lengths rounded down and r up to a step q <= the shortest edge is a relaxation (a plan of
  the instance, its robots waiting out each shortened arc, is a plan of it with no larger
  latency); its constants are integers in steps, so integer-time plans are enough for it
  (digitization of closed timing constraints, as the exhaustive test oracle uses); and any T
  consecutive steps of such a plan after the transient are a solution of the horizon program with
  as many starts as robots.  The ILP's proven dual bound (rounded up) is used when the time limit
  stops it.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ..instance.model import Instance
from .cheap_bounds import conflict_clique, pair_bound, share_bound
from .grids import exact_unit, exact_unit_values, model_check_grids
from .modelcheck import check
from .single import single_robot
from .timegrid import horizon_model, make_grid, solve

__all__ = ["VAR_BUDGET", "conflict_clique", "exact_unit", "exact_unit_values", "horizon_bound",
           "horizon_grid_params", "lower_bound_report", "model_check_bound", "pair_bound", "share_bound"]

VAR_BUDGET = 20_000  # arc-step variables of a horizon program


def horizon_grid_params(D: np.ndarray, r: np.ndarray, *, unit: float | None = None,
                        budget: int = VAR_BUDGET) -> tuple[float, int]:
    """Step q and horizon T (steps) of the horizon relaxation.

    q is the finest step, among the exact unit times 1, 2, 4, ... (or the shortest arc over 1, 2,
    4, ... without an exact unit), that never exceeds the shortest arc and lets T = 2 max r / q
    fit the variable budget; if none does, the coarsest one with T cut to the budget.
    """
    n = len(r)
    off = ~np.eye(n, dtype=bool) & np.isfinite(D)
    dmin = float(D[off].min()) if off.any() else 1.0
    rmax = float(r[np.isfinite(r)].max())
    if unit is not None and unit <= dmin + 1e-9:
        qs = [unit * 2 ** k for k in range(40) if unit * 2 ** k <= dmin + 1e-9]
        if unit * math.floor(dmin / unit + 1e-9) not in qs:
            qs.append(unit * math.floor(dmin / unit + 1e-9))
    else:
        qs = sorted(dmin / 2 ** k for k in range(6))
    arcs = int(np.count_nonzero(make_grid(D, r, qs[-1], side="lower").steps)) + n
    for q in qs:
        T = int(math.ceil(2 * rmax / q)) + 1
        if arcs * T <= budget:
            return q, T
    return qs[-1], max(2, budget // arcs)


def horizon_bound(D: np.ndarray, r: np.ndarray, *, integer: bool = True, time_limit: float | None = 10.0,
                  unit: float | None = None, backend: str = "highs",
                  q: float | None = None, T: int | None = None) -> dict[str, Any]:
    """Lower bound from the horizon program (``integer=False``: its LP relaxation)."""
    q0, T0 = horizon_grid_params(D, r, unit=unit)
    q = q0 if q is None else q
    T = T0 if T is None else T
    grid = make_grid(D, r, q, side="lower")
    prog, _ = horizon_model(grid, T)
    sol = solve(prog, time_limit=time_limit, backend=backend if integer else "highs", relax=not integer)
    if sol.status == "infeasible":  # cannot happen: n robots standing still are a solution
        raise AssertionError("horizon program infeasible")
    b = sol.objective if sol.status == "optimal" else sol.bound
    lb = int(math.ceil(b - 1e-6)) if np.isfinite(b) else 0
    return {"lower_bound": lb, "q": q, "T": T, "status": sol.status, "runtime_s": sol.runtime_s,
            "value": float(b) if np.isfinite(b) else None}


def model_check_bound(inst: Instance, start: int, *, time_limit: float | None = 5.0,
                      unit: float | None = None) -> dict[str, Any]:
    """Raise ``start`` while the model checker proves R robots infeasible on the lower grid.

    The lower grid of :func:`persmon_planner.latency.grids.model_check_grids` (lengths down, r up,
    constraints too loose for the grid dropped) is a relaxation, so each "no" holds for any plan.
    """
    t0 = time.perf_counter()
    D, r = inst.distance, inst.r
    _, lo = model_check_grids(D, r, unit)
    lb, status = start, "stopped"
    while lb < int(np.isfinite(r).sum()):
        left = None if time_limit is None else time_limit - (time.perf_counter() - t0)
        if left is not None and left <= 0:
            break
        res = check(lo, lb, time_limit=left, max_states=1_000_000, extract=False)
        if res.status != "infeasible":
            status = res.status
            break
        lb += 1
    return {"lower_bound": lb, "q": lo.q, "status": status, "runtime_s": time.perf_counter() - t0}


def lower_bound_report(inst: Instance, *, time_limit: float | None = 10.0, horizon: bool = False,
                       backend: str = "highs", unit: float | None = None) -> dict[str, Any]:
    """``{lower_bound, method, bounds}``: the best of the bounds of this module for ``inst``.

    ``model-check`` runs on the lower grid within ``time_limit`` (half of it with ``horizon``).
    ``horizon`` adds the horizon LP and ILP when their program fits :data:`VAR_BUDGET` with
    T >= 2 max r.  They are off by default: on the tiny test instances they never beat the
    model checker, and HiGHS needs seconds to minutes on them (see bench/README.md).
    """
    t0 = time.perf_counter()
    D, r = inst.distance, inst.r
    if not np.isfinite(r).any():
        return {"lower_bound": 0, "method": "no constraints", "bounds": {}, "runtime_s": 0.0}
    if unit is None:
        unit = exact_unit(inst)
    clique = conflict_clique(D, r)
    bounds: dict[str, Any] = {"share": share_bound(inst), "pair": pair_bound(D, r), "clique": len(clique)}
    detail: dict[str, Any] = {"clique": [inst.ids[v] for v in clique]}

    def left(frac: float = 1.0) -> float | None:
        return None if time_limit is None else max(0.05, frac * (time_limit - (time.perf_counter() - t0)))

    cheap = max(bounds.values())
    one_robot = False
    if cheap <= 1:
        one = single_robot(inst, time_limit=left(0.5), unit=unit)
        bounds["single-robot-search"] = 2 if one.status == "infeasible" else 1
        detail["single-robot-search"] = {"status": one.status, "states": one.states}
        one_robot = one.status == "feasible"
        cheap = max(bounds.values())
    if not one_robot:  # with a one-robot plan no bound can exceed 1
        mc = model_check_bound(inst, cheap, time_limit=left(0.5 if horizon else 1.0), unit=unit)
        bounds["model-check"] = mc["lower_bound"]
        detail["model-check"] = {"q": mc["q"], "status": mc["status"]}
    q, T = horizon_grid_params(D, r, unit=unit)
    if horizon and not one_robot and T >= 2 * float(r[np.isfinite(r)].max()) / q:
        hz = horizon_bound(D, r, integer=False, unit=unit, q=q, T=T, time_limit=left(0.5))
        bounds["horizon-lp"] = hz["lower_bound"]
        detail["horizon"] = {"q": q, "T": T, "lp_value": hz["value"]}
        if hz["value"] is not None:
            hi = horizon_bound(D, r, integer=True, time_limit=left(), unit=unit, backend=backend, q=q, T=T)
            bounds["horizon-ilp"] = hi["lower_bound"]
            detail["horizon"]["ilp_status"] = hi["status"]
    best = max(bounds, key=lambda k: (bounds[k], -list(bounds).index(k)))
    return {"lower_bound": int(bounds[best]), "method": best, "bounds": bounds, "detail": detail,
            "runtime_s": time.perf_counter() - t0}
