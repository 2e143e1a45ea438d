"""The exact solver and ``persmon bound`` against the exhaustive oracle where the grids must round.

``test_exact.py`` compares them with the oracle on integer data, where the upper and lower grids
of :mod:`persmon_planner.latency.exact` are the instance itself.  Here every length and r(v) is
multiplied by sqrt(2) (as ``test_single.py`` does), so no time unit exists, the upper grid rounds
lengths up and the lower grid rounds them down.  Scaling all times by one factor maps plans to
plans, so the optimum of the scaled instance is the oracle's optimum of the integer one
(``exhaustive_latency.min_robots``, an independent search on the direct edges).  Claims checked:

* every bound of :func:`lower_bound_report` (``horizon=True`` included) <= the oracle optimum
  <= the robots of the exact solver's plan, and that plan meets every r(v) (exact evaluator);
* ``proven_optimal`` only when the plan's robot count is the oracle's optimum, and the plan's
  ``lower_bound_proven`` never above it;
* ``persmon bound`` (the CLI) prints the same kind of bound on a scaled file.
"""

from __future__ import annotations

import json
import math

import numpy as np
from exhaustive_latency import min_robots
from tiny_instances import instance_from_matrix, random_tiny

from persmon_planner.latency.bounds import exact_unit, horizon_bound, lower_bound_report
from persmon_planner.latency.planners import plan_latency
from persmon_planner.latency.walks import latency

SCALE = math.sqrt(2)


def _scaled_cases(count: int, seed: int, n_range=(2, 6), max_len: int = 3, r_range=(2, 10)):
    rng = np.random.default_rng(seed)
    for k in range(count):
        n = int(rng.integers(*n_range))
        directed = k % 4 == 3 and n > 1
        L, r = random_tiny(rng, n, max_len=max_len, p_free=0.2 if k % 3 == 0 else 0.0, r_range=r_range,
                           directed=directed)
        inst = instance_from_matrix(L * SCALE, r * SCALE, directed=directed)
        assert exact_unit(inst) is None  # no unit: both grids round
        yield L, r, inst


def test_exact_and_bound_bracket_the_oracle_on_scaled_instances():
    proven = unproven = rounded_below = lower_rounds = 0
    for L, r, inst in _scaled_cases(50, 17):
        opt = min_robots(L, r)
        plan = plan_latency(inst, "exact", time_limit=10)
        rep = lower_bound_report(inst, time_limit=5)
        assert np.all(latency(inst, plan.walks) <= inst.r * (1 + 1e-9)), (L, r, plan.walks)
        assert all(b <= opt for b in rep["bounds"].values()), (L, r, rep, opt)
        assert rep["lower_bound"] <= opt <= plan.robots, (L, r, rep, opt, plan.robots)
        assert plan.info["lower_bound_proven"] <= opt, (L, r, plan.info)
        assert plan.info.get("grid_exact") is not True  # the grids did round
        if plan.info["proven_optimal"]:
            assert plan.robots == opt, (L, r, plan.info)
            proven += 1
        else:
            unproven += 1
        rounded_below += rep["lower_bound"] < opt
        q = plan.info.get("lower_grid_step")
        if q is not None:  # the lower grid's step does not divide some length or r(v): it rounded
            vals = np.concatenate([inst.length_matrix[np.isfinite(inst.length_matrix) & (inst.length_matrix > 0)],
                                   inst.r[np.isfinite(inst.r)]])
            lower_rounds += bool(np.any(np.abs(vals / q - np.round(vals / q)) > 1e-6))
    # both outcomes occur: most are proven, and on some the rounded lower grid is too weak to prove
    # the oracle's optimum (measured: 47 proven, 3 not; bound below the optimum on 2 of 50; the
    # lower grid rounds some length or r(v) on 14)
    assert proven >= 35 and unproven >= 1 and lower_rounds >= 5, (proven, unproven, rounded_below, lower_rounds)


def test_horizon_bounds_stay_below_the_oracle_on_scaled_instances():
    """``lower_bound_report(horizon=True)`` and, run to optimality, the horizon LP and ILP themselves.

    The report's programs run under its time limit (a time-out yields the solver's dual bound, still
    a valid bound), so every reported bound is checked; the programs are then solved without a time
    limit on the rounded-down grid of step dmin / 2, where the ILP must stay at or below the oracle.
    """
    built = solved = 0
    for L, r, inst in _scaled_cases(6, 5, n_range=(2, 4), max_len=2, r_range=(2, 6)):
        opt = min_robots(L, r)
        rep = lower_bound_report(inst, time_limit=4, horizon=True)
        assert all(b <= opt for b in rep["bounds"].values()), (L, r, rep, opt)
        assert rep["lower_bound"] <= opt
        built += "horizon-lp" in rep["bounds"]
        if opt < 2 or solved >= 3:
            continue
        D, rr = inst.distance, inst.r
        off = ~np.eye(inst.n, dtype=bool) & np.isfinite(D)
        q = float(D[off].min()) / 2
        T = math.ceil(2 * float(rr[np.isfinite(rr)].max()) / q) + 1
        lp = horizon_bound(D, rr, integer=False, time_limit=None, q=q, T=T)
        ilp = horizon_bound(D, rr, integer=True, time_limit=None, q=q, T=T)
        assert lp["status"] == ilp["status"] == "optimal", (lp, ilp)
        assert lp["lower_bound"] <= ilp["lower_bound"] <= opt, (L, r, lp, ilp, opt)
        solved += 1
    assert built >= 3 and solved == 3, (built, solved)


def test_cli_bound_on_a_scaled_instance(tmp_path, capsys):
    from persmon_planner.cli import main
    from persmon_planner.instance.io import instance_to_dict

    checked = 0
    for L, r, inst in _scaled_cases(6, 23, n_range=(3, 6)):
        f = tmp_path / "i.json"
        f.write_text(json.dumps(instance_to_dict(inst)))
        assert main(["bound", str(f), "--time-limit", "5"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert 1 <= out["lower_bound"] <= min_robots(L, r), (L, r, out)
        assert out["bounds"][out["method"]] == out["lower_bound"]
        checked += 1
    assert checked == 6
