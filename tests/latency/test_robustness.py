"""latency.robustness: the vectorised Monte Carlo against an event-by-event simulation written here,
zero noise against the exact latency, and the risk planner's slack walks against their claims."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance
from persmon_planner.latency.planners import plan_latency
from persmon_planner.latency.robustness import (
    NoiseModel,
    evaluate_robustness,
    gaps_per_vertex,
    inflate_instance,
    plan_latency_robust,
    planned_stream,
    simulate_streams,
    slack_walks,
)
from persmon_planner.latency.walks import TimedWalk, expand, latency


def _instance(n=8, seed=3):
    return draw_latency_constraints(random_knn_instance(n, seed=seed, size=30), seed=seed)


def event_simulation(inst, walks, cv, stop_rate, stop_mean, runs, horizon, seed):
    """One robot event after another, from the walk's definition (no Lindley, no vectorising):
    per vertex and run, (gaps exceeding r, gaps)."""
    rng = np.random.default_rng(seed)
    s2 = np.log(1 + cv * cv)
    D = inst.distance
    exceed = np.zeros((runs, inst.n))
    count = np.zeros((runs, inst.n))
    gaps_all: list[list[float]] = [[] for _ in range(inst.n)]
    held: set[int] = set()
    per_run: list[list[list[float]]] = []
    for run in range(runs):
        visits: list[list[tuple[float, float]]] = [[] for _ in range(inst.n)]
        for w in walks:
            s = expand(inst, w)  # the expanded path; the timing below is our own
            m, T = len(s.vertex), s.period
            if T <= 0:  # a stationary robot: its vertex has no gap
                held.add(int(s.vertex[0]))
                continue
            # planned visit k of cycle c: arrive s.arrive[k] + c T - phase
            tau0 = w.phase % T
            k = int(np.searchsorted(s.arrive, tau0, side="right")) - 1
            c = 0
            pa = s.arrive[k] - tau0
            pd = s.depart[k] - tau0
            if pd >= 0:  # holding at time 0: on schedule
                t_arr, here = pa, k
            else:  # crossing edge k -> k+1: travel the remaining part
                nxt = k + 1
                if nxt == m:
                    nxt, c = 0, 1
                pa_next = s.arrive[nxt] + c * T - tau0
                rem = pa_next
                t_arr = travel(rng, rem, s2, cv, stop_rate, stop_mean)
                here, pa, pd = nxt, pa_next, s.depart[nxt] + c * T - tau0
            while t_arr <= horizon:
                t_dep = max(t_arr, pd)
                visits[int(s.vertex[here])].append((t_arr, t_dep))
                nxt = here + 1
                if nxt == m:
                    nxt, c = 0, c + 1
                length = D[s.vertex[here], s.vertex[nxt]]
                t_arr = t_dep + travel(rng, length, s2, cv, stop_rate, stop_mean)
                here = nxt
                pa = s.arrive[nxt] + c * T - tau0
                pd = s.depart[nxt] + c * T - tau0
        per_run.append([[] for _ in range(inst.n)])
        for v in range(inst.n):
            if v in held:
                continue
            vs = sorted(x for x in visits[v] if 0 <= x[0] <= horizon)
            latest = -np.inf
            for i, (a, d) in enumerate(vs):
                if i > 0:
                    g = a - latest
                    gaps_all[v].append(g)
                    per_run[-1][v].append(g)
                    count[run, v] += 1
                    exceed[run, v] += g > inst.r[v] + 1e-9
                latest = max(latest, d)
    return exceed, count, gaps_all, held, per_run


def travel(rng, length, s2, cv, stop_rate, stop_mean):
    move = length * (rng.lognormal(-s2 / 2, np.sqrt(s2)) if cv > 0 else 1.0)
    total, t = move, rng.exponential(1 / stop_rate) if stop_rate > 0 else np.inf
    while t < move:  # halts at the events of a Poisson process along the moving time
        total += rng.exponential(stop_mean)
        t += rng.exponential(1 / stop_rate)
    return total


@pytest.mark.parametrize("algorithm,robots", [("tsp-spacing", 2), ("orienteering-greedy", None)])
def test_monte_carlo_matches_event_simulation(algorithm, robots):
    inst = _instance()
    walks = plan_latency(inst, algorithm, robots=robots).walks
    walks = [TimedWalk(w.vertices, w.holds, w.phase + 0.37 * expand(inst, w).period) for w in walks]  # mid-edge
    cv, rate, mean = 0.3, 0.01, 4.0
    H = 12 * max(expand(inst, w).period for w in walks)
    fast = evaluate_robustness(inst, walks, NoiseModel(cv, rate, mean), runs=4000, seed=1, horizon=H)
    streams = [planned_stream(inst, w, H) for w in walks]
    sims = simulate_streams(streams, NoiseModel(cv, rate, mean), 4000, np.random.default_rng(3))
    fast_gaps = gaps_per_vertex(inst, streams, sims, H)
    ex, cnt, gaps, held, run_gaps = event_simulation(inst, walks, cv, rate, mean, runs=300, horizon=H, seed=2)
    seen = 0
    for v in range(inst.n):
        vid = str(inst.ids[v])
        if v in held:
            assert fast["violation_probability"][vid] == 0.0
            continue
        if cnt[:, v].sum() == 0:
            assert fast["violation_probability"][vid] is None
            continue
        p = ex[:, v].sum() / cnt[:, v].sum()
        se = np.sqrt(((ex[:, v] - p * cnt[:, v]) ** 2).sum()) / cnt[:, v].sum()  # runs are the independent units
        q = fast["violation_probability"][vid]
        assert abs(q - p) <= 4.5 * np.sqrt(1 + 300 / 4000) * se + 2e-3, (vid, q, p, se)
        seen += p > 0.02
        # the whole gap distribution: P(gap > x) at the event simulation's deciles (per run: ratio estimator)
        fg = fast_gaps[v][np.isfinite(fast_gaps[v])]
        for x in np.quantile(gaps[v], [0.1, 0.3, 0.5, 0.7, 0.9]):
            e = np.array([sum(g > x for g in run_gaps[run][v]) for run in range(len(run_gaps))])
            ps = e.sum() / cnt[:, v].sum()
            se = np.sqrt(((e - ps * cnt[:, v]) ** 2).sum()) / cnt[:, v].sum()
            assert abs(np.mean(fg > x) - ps) <= 4.5 * np.sqrt(1 + 300 / 4000) * se + 1e-3, (vid, x)
    assert seen >= 1, "the case has no vertex with a visible violation probability: it tests nothing"


def test_zero_noise_is_the_exact_latency():
    inst = _instance(10, seed=5)
    walks = plan_latency(inst, "orienteering-greedy").walks
    rb = evaluate_robustness(inst, walks, NoiseModel(0.0), runs=3, horizon=None)
    L = latency(inst, walks)
    for v, vid in enumerate(inst.ids):
        assert rb["latency_quantiles"][str(vid)]["max"] == pytest.approx(L[v], abs=1e-9)
        assert rb["violation_probability"][str(vid)] == 0.0
    # too few robots: a deterministic violation at some vertex shows with probability in (0, 1]
    short = plan_latency(inst, "latency-walks", robots=1).walks
    Ls = latency(inst, short)
    rb = evaluate_robustness(inst, short, NoiseModel(0.0), runs=2)
    bad = [str(inst.ids[v]) for v in np.nonzero(Ls > inst.r + 1e-9)[0]]
    assert bad and all(rb["violation_probability"][b] > 0 for b in bad)
    ok = [str(inst.ids[v]) for v in np.nonzero(Ls <= inst.r)[0]]
    assert all(rb["violation_probability"][o] == 0 for o in ok)


def test_noise_model_moments():
    rng = np.random.default_rng(0)
    t = NoiseModel(0.25, 0.05, 3.0).traversal(rng, np.full(200_000, 10.0))
    # E = l (1 + rate mean), Var = l^2 cv^2 + E[N] 2 mean^2 + Var of the rate's dependence on X
    assert t.mean() == pytest.approx(10 * (1 + 0.05 * 3), rel=0.01)
    x = NoiseModel(0.25).traversal(rng, np.full(200_000, 1.0))
    assert x.mean() == pytest.approx(1.0, rel=0.005) and x.std() / x.mean() == pytest.approx(0.25, rel=0.02)
    with pytest.raises(ValueError, match="speed_cv"):
        NoiseModel(-1.0)


def test_slack_walks_keep_departures_and_shrink_gaps():
    inst = _instance(10, seed=7)
    delta = 0.3
    big = inflate_instance(inst, delta)
    walks = plan_latency(big, "orienteering-greedy").walks
    slack = slack_walks(inst, big, walks, delta)
    for w, s in zip(walks, slack):
        a, b = expand(big, w), expand(inst, s)
        assert b.period == pytest.approx(a.period)
        # departures at the same sim times, arrivals delta * (incoming length) earlier
        ta, tb = (a.depart - a.phase) % a.period, (b.depart - b.phase) % b.period
        assert np.allclose(np.sort(ta), np.sort(tb))
    assert np.all(latency(inst, slack) <= latency(big, walks) + 1e-9)
    assert np.all(latency(inst, slack) <= inst.r + 1e-9)


def test_risk_plan_holds_under_a_fresh_monte_carlo():
    inst = _instance(10, seed=7)
    noise = NoiseModel(0.2)
    rp = plan_latency_robust(inst, "orienteering-greedy", noise, 0.05, runs=500, mc_seed=0)
    assert rp.robustness["max_violation_probability"] <= 0.05
    again = evaluate_robustness(inst, rp.walks, noise, runs=2000, seed=99)
    assert again["max_violation_probability"] <= 0.08  # a fresh seed: the selection's optimism is small
    nominal = evaluate_robustness(inst, plan_latency(inst, "orienteering-greedy").walks, noise, runs=500, seed=99)
    assert rp.inflation == 0 or nominal["max_violation_probability"] > 0.05


def test_robust_replan_for_a_smaller_team_keeps_the_noise_model():
    """replan_latency_robust: with a team big enough it meets the risk (checked by a fresh Monte Carlo)
    and does at least as well as the plain re-plan; with a team too small it returns the least
    violating of the inflations it tried (and says the risk is not met)."""
    from persmon_planner.latency.robustness import replan_latency_robust

    inst = _instance(10, seed=7)
    noise = NoiseModel(0.2)
    k = plan_latency_robust(inst, "orienteering-greedy", noise, 0.05, runs=300, mc_seed=0).robots + 1
    rp = replan_latency_robust(inst, ("orienteering-greedy", "latency-walks"), noise, 0.05, robots=k, runs=300,
                               mc_seed=0)
    assert len(rp.walks) <= k and rp.robustness["max_violation_probability"] <= 0.05
    fresh = evaluate_robustness(inst, rp.walks, noise, runs=1500, seed=99)["max_violation_probability"]
    plain = plan_latency(inst, "latency-walks", robots=k, check=False).walks
    plain_p = evaluate_robustness(inst, plain, noise, runs=1500, seed=99)["max_violation_probability"]
    assert fresh <= 0.08 and plain_p > 0.05, (fresh, plain_p, rp.inflation)  # Algorithm 3 alone: not robust
    small = replan_latency_robust(inst, "latency-walks", noise, 0.05, robots=1, runs=100, mc_seed=0,
                                  inflations=(0.0, 0.1, 0.3))
    mvs = [t["max_violation_probability"] for t in small.tried if "max_violation_probability" in t]
    assert small.robustness["max_violation_probability"] == min(mvs) > 0.05
    assert small.inflation == (0.0, 0.1, 0.3)[mvs.index(min(mvs))]
