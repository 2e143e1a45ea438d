"""Chapter 4 benchmark: cost of one f evaluation, Algorithm 5 against a scipy optimiser, figure 4.5.

    python bench/stochastic.py            # full run (see bench/README.md for the time it takes)
    python bench/stochastic.py --quick    # small sizes, short budgets; outputs get a _quick suffix
    python bench/stochastic.py --patrol   # only: centralised (plan markov --chains patrol|free) vs distributed

Prints markdown tables, writes bench/out/stochastic[_quick].json and
bench/out/stochastic_ascent[_quick].png (objective vs direct-search iterations per robot, like
thesis figure 4.5).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "persmon_planner"))

import numpy as np  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

from persmon_planner.instance.generate import random_stochastic_instance  # noqa: E402
from persmon_planner.stochastic import objective as ob  # noqa: E402
from persmon_planner.stochastic._blas import single_threaded_blas  # noqa: E402
from persmon_planner.stochastic.model import MarkovPolicy, StochasticModel  # noqa: E402
from persmon_planner.stochastic.multi import RobotObjective, centralized_ascent, random_start, voronoi_partition  # noqa: E402
from persmon_planner.stochastic.tours import orienteering_policies  # noqa: E402

OUT = ROOT / "bench" / "out"


def _timeit(fn, min_time: float = 0.5, min_reps: int = 5) -> float:
    fn()
    reps, t0 = 0, time.perf_counter()
    while reps < min_reps or time.perf_counter() - t0 < min_time:
        fn()
        reps += 1
    return (time.perf_counter() - t0) / reps


def naive_detection(model: StochasticModel, P: np.ndarray) -> np.ndarray:
    """Reference "before" implementation: eq. 4.4 with Python loops over (t, i, j, h), corrected Lemma 4.3.2."""
    n, T = model.n, model.T
    Lg = model.lengths
    F = np.zeros((T, n, n))
    for t in range(1, T):
        for i in range(n):
            for j in range(n):
                if i == j:
                    continue
                s = P[i, j] if Lg[i, j] == t else 0.0
                for h in range(n):
                    if h != j and P[i, h] > 0 and 0 < t - Lg[i, h]:
                        s += P[i, h] * F[t - Lg[i, h], h, j]
                F[t, i, j] = s
    F[0] = np.eye(n)
    space = model.space(list(range(n)))
    pi = ob.time_stationary(space, P)
    det = np.zeros(n)
    for h in range(n):
        for i in range(n):
            if P[h, i] <= 0:
                continue
            lc = min(int(Lg[h, i]), T)
            for j in range(n):
                det[j] += pi[h] * P[h, i] * sum(F[t, i, j] * model.Hl[lc, t, j] for t in range(T))
    return det


def bench_eval(sizes: list[int], quick: bool) -> list[dict]:
    rows = []
    for n in sizes:
        inst = random_stochastic_instance(n, seed=1000 + n)
        model = StochasticModel(inst)
        rng = np.random.default_rng(n)
        P = random_start(model, list(range(n)), rng)
        pol = MarkovPolicy(list(range(n)), P)
        pols3 = [MarkovPolicy(list(range(n)), random_start(model, list(range(n)), rng)) for _ in range(3)]
        edges = int((model.lengths > 0).sum() - n)
        row = {"n": n, "edges": edges, "T": model.T}
        row["blas_default_ms"] = 1e3 * _timeit(lambda m=model, p=pol: ob.expected_reward(m, [p]))
        with single_threaded_blas():
            row["f_ms"] = 1e3 * _timeit(lambda m=model, p=pol: ob.expected_reward(m, [p]))
            row["f_m3_ms"] = 1e3 * _timeit(lambda m=model, p=pols3: ob.expected_reward(m, p))
            row["f2_ms"] = 1e3 * _timeit(lambda m=model, p=pol: ob.f2(m, [p]))
            row["precompute_ms"] = 1e3 * _timeit(lambda i=inst: _precompute(i), min_time=0.2, min_reps=2)
            if n <= (20 if quick else 50):
                t0 = time.perf_counter()
                ref = naive_detection(model, P)
                row["naive_ms"] = 1e3 * (time.perf_counter() - t0)
                fast = ob.detection_single(model.space(list(range(n))), P)
                row["naive_max_diff"] = float(np.abs(ref - fast).max())
        rows.append(row)
        print(f"  eval n={n}: {row['f_ms']:.2f} ms", file=sys.stderr)
    return rows


def _precompute(inst) -> None:
    m = StochasticModel(inst)
    _ = m.Hl, m.K, m.surv, m.moments(1), m.space(list(range(inst.n)))


def softmax_optimiser(obj: RobotObjective, P0: np.ndarray, budget: float, method: str = "Powell") -> dict:
    """scipy's ``method`` on a softmax parametrisation of the allowed entries, stopped after ``budget`` s."""
    sp = obj.space
    src, dst = sp.src, sp.dst
    x0 = np.log(np.maximum(P0[src, dst], 1e-6))
    best = {"value": -np.inf, "evals": 0}
    t0 = time.perf_counter()

    class _Stop(Exception):
        pass

    def to_P(x):
        z = np.exp(x - np.max(x))
        P = np.zeros((sp.k, sp.k))
        P[src, dst] = z
        return P / P.sum(axis=1, keepdims=True)

    def neg(x):
        if time.perf_counter() - t0 > budget:
            raise _Stop
        v = obj(to_P(x))
        best["evals"] += 1
        if v > best["value"]:
            best["value"] = v
        return -v if np.isfinite(v) else 1e9

    converged = False
    try:
        res = minimize(neg, x0, method=method, options={"maxiter": 10**6, "maxfev": 10**8})
        converged = bool(res.success)
    except _Stop:
        pass
    best.update(seconds=time.perf_counter() - t0, converged=converged)
    return best


def bench_search(sizes: list[int], quick: bool, size: float) -> list[dict]:
    rows = []
    for n in sizes:
        inst = random_stochastic_instance(n, seed=2000 + n, size=size)
        model = StochasticModel(inst)
        total = model.total_reward
        rng = np.random.default_rng(7)
        P0 = random_start(model, list(range(n)), rng)
        obj = RobotObjective(model, list(range(n)), [], "random")
        with single_threaded_blas():
            start_val = obj(P0)
            cap = 60.0 if quick else 600.0
            res = centralized_ascent(model, 1, "random", seed=3, start=[P0], max_rounds=1, time_limit=cap)
            s = res.searches[0]
            ds_time = s.seconds
            powell = softmax_optimiser(obj, P0, ds_time, "Powell")
            nm = softmax_optimiser(obj, P0, ds_time, "Nelder-Mead")
            tour = orienteering_policies(model, 1)[0]
            from persmon_planner.stochastic.api import _embed

            t1 = time.perf_counter()
            from_tour = centralized_ascent(model, 1, "random", seed=3, start=[_embed(model, tour)], max_rounds=1,
                                           time_limit=cap)
            tour_secs = time.perf_counter() - t1
            tour_f = ob.expected_reward(model, [tour])
        camp = int((np.diag(res.policies[0].matrix) > 0.99).sum())
        rows.append({"n": n, "size": size, "total": total, "start": start_val, "direct_search": res.value,
                     "ds_seconds": ds_time, "ds_evals": s.evaluations, "ds_iterations": s.iterations,
                     "ds_converged": s.converged, "powell": powell["value"], "powell_evals": powell["evals"],
                     "nelder_mead": nm["value"], "nm_evals": nm["evals"], "camping_vertices": camp,
                     "tour": tour_f, "from_tour": from_tour.value, "from_tour_seconds": tour_secs})
        print(f"  search n={n} size={size}: DS {res.value:.3f} in {ds_time:.1f}s, Powell {powell['value']:.3f}",
              file=sys.stderr)
    return rows


def bench_ascent(n: int, robots: int, quick: bool, size: float, suffix: str) -> dict:
    inst = random_stochastic_instance(n, seed=42, size=size)
    model = StochasticModel(inst)
    with single_threaded_blas():
        t0 = time.perf_counter()
        res = centralized_ascent(model, robots, "random", seed=1, max_rounds=2 if quick else 4)
        secs = time.perf_counter() - t0
        tours = orienteering_policies(model, robots)
        tour_val = ob.expected_reward(model, tours)
        ev = ob.evaluate(model, res.policies)
        from persmon_planner.stochastic.api import _embed

        t1 = time.perf_counter()
        res_t = centralized_ascent(model, robots, "random", seed=1, max_rounds=2 if quick else 4,
                                   start=[_embed(model, t) for t in tours])
        secs_t = time.perf_counter() - t1
        adv = {}
        for objective in ("adversarial-time", "adversarial-vertex"):
            t1 = time.perf_counter()
            cells = voronoi_partition(model, robots, 1) if objective == "adversarial-vertex" else None
            ra = centralized_ascent(model, robots, objective, seed=1, max_rounds=2, vertex_sets=cells)
            adv[objective] = {"value": ra.value, "seconds": time.perf_counter() - t1,
                              "f": ob.expected_reward(model, ra.policies)}
    total = model.total_reward
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4))
        colours = ["tab:green", "tab:blue", "tab:red", "tab:orange", "tab:purple"]
        x0 = 0
        for rnd in sorted({h[0] for h in res.history if h[0] > 0}):
            for r in range(robots):
                seg = [(it, v) for (rr, ro, it, v) in res.history if rr == rnd and ro == r]
                if not seg:
                    continue
                xs = [x0 + it for it, _ in seg]
                ax.plot(xs, [100 * v / total for _, v in seg], color=colours[r % len(colours)],
                        label=f"robot {r + 1}" if rnd == 1 else None)
                x0 = xs[-1]
        ax.axhline(100 * tour_val / total, color="grey", ls="--", label="Algorithm 4 tours")
        ax.set_xlabel("direct-search iterations (robots in turn)")
        ax.set_ylabel("f as % of total reward")
        ax.set_title(f"4.6.2 ascent, n = {n}, m = {robots} (4.9.1 construction, square {size:g})")
        ax.legend()
        fig.tight_layout()
        fig.savefig(OUT / f"stochastic_ascent{suffix}.png", dpi=120)
        plt.close(fig)
    except ImportError:
        pass
    return {"n": n, "robots": robots, "size": size, "total": total, "f": res.value,
            "f_percent": 100 * res.value / total,
            "f2": ev["f2"], "f3": ev["f3"], "tours_f": tour_val, "seconds": secs, "rounds": res.rounds,
            "iterations": [s.iterations for s in res.searches], "from_tours_f": res_t.value,
            "from_tours_seconds": secs_t, "adversarial": adv}


def _chain_stats(model: StochasticModel, pols: list[MarkovPolicy]) -> dict:
    from persmon_planner.stochastic.mixing import mean_hitting_times, patrol_violation

    moving = [p for p in pols if len(p.vertices) > 1]
    return {"f": ob.evaluate(model, pols)["expected_reward"], "sizes": [len(p.vertices) for p in pols],
            "parked": sum(len(p.vertices) == 1 for p in pols),
            "max_diagonal": max((float(p.matrix.diagonal().max()) for p in moving), default=1.0),
            "worst_hitting": max(float(mean_hitting_times(model.space(p.vertices), p.matrix).max()) for p in pols),
            "admissible": all(patrol_violation(model.space(p.vertices), p.matrix) is None for p in pols)}


def bench_patrol(cases: list[tuple[int, int]], robots: int, time_limit: float) -> list[dict]:
    """Centralised (4.6.2, ``plan_markov``) under ``chains="free"`` and ``"patrol"`` (on the Voronoi cells, the
    CLI's default, on all vertices per robot, and on the distributed start regions) against the distributed
    token ring (4.7, ``persmon_robot.token_ring``, chain_search on, in-memory network of the tests) from those
    regions, which admits patrol chains only: the same constraint.  ``time_limit`` caps each centralised ascent."""
    for p in ("src/persmon_robot", "src/persmon_msgs_json", "tests/distributed"):
        if str(ROOT / p) not in sys.path:
            sys.path.insert(0, str(ROOT / p))
    from netsim import Network

    from persmon_planner.replan import random_walk, regions
    from persmon_planner.stochastic.api import plan_markov
    from persmon_robot.token_ring import LocalMoveAgent

    rows = []
    for n, seed in cases:
        inst = random_stochastic_instance(n, seed=seed)
        model = ob.as_model(inst)
        team = {r: random_walk(inst, vs) for r, vs in enumerate(regions(inst, robots))}
        runs = {}
        for label, kw in (("centralised, free", {"chains": "free"}),
                          ("centralised, patrol, Voronoi cells (CLI default)", {"chains": "patrol"}),
                          ("centralised, patrol, all vertices", {"chains": "patrol", "start": "random"}),
                          ("centralised, patrol, distributed start regions",
                           {"chains": "patrol", "start": "random",
                            "vertex_sets": [p.vertices for p in team.values()]})):
            t0 = time.perf_counter()
            pols = plan_markov(inst, robots, seed=5, time_limit=time_limit, **kw)
            runs[label] = (pols, time.perf_counter() - t0)
        net = Network({r: LocalMoveAgent(r, inst, team, chain_search=True) for r in team})
        t0 = time.perf_counter()
        net.start()
        net.run(20000.0, stop=lambda nw: nw.all_converged())
        runs["distributed (token ring), patrol"] = ([net.agents[r].policy for r in sorted(net.agents)],
                                                    time.perf_counter() - t0)
        for label, (pols, sec) in runs.items():
            rows.append({"n": n, "seed": seed, "method": label, "seconds": sec, **_chain_stats(model, pols)})
            print(rows[-1], flush=True)
    return rows


def print_patrol(rows: list[dict], time_limit: float) -> None:
    print(f"\n### Centralised vs distributed under the same patrol rule (3 robots, objective f; each centralised "
          f"ascent capped at {time_limit:g} s)\n")
    print("| instance | method | f | robots parked | vertices per robot | max diagonal | worst hitting time | "
          "patrol chains | wall s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| n = {r['n']}, seed {r['seed']} | {r['method']} | {r['f']:.3f} | {r['parked']} | "
              f"{'/'.join(map(str, r['sizes']))} | {r['max_diagonal']:.4f} | {r['worst_hitting']:.4g} | "
              f"{r['admissible']} | {r['seconds']:.0f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--patrol", action="store_true", help="only the centralised vs distributed patrol comparison")
    ap.add_argument("--patrol-time-limit", type=float, default=600.0, help="seconds per centralised ascent")
    args = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    if args.patrol:
        rows = bench_patrol([(16, 4243), (20, 1)], 3, args.patrol_time_limit)
        (OUT / "stochastic_patrol.json").write_text(json.dumps(rows, indent=1))
        print_patrol(rows, args.patrol_time_limit)
        return
    suffix = "_quick" if args.quick else ""
    t_all = time.perf_counter()
    ev = bench_eval([20, 50] if args.quick else [20, 50, 100], args.quick)
    sizes = [10, 30] if args.quick else [10, 30, 50]
    search = bench_search(sizes, args.quick, 100.0) + bench_search(sizes, args.quick, 30.0)
    asc = bench_ascent(20, 3, args.quick, 30.0, suffix)
    out = {"eval": ev, "search": search, "ascent": asc, "seconds": time.perf_counter() - t_all}
    (OUT / f"stochastic{suffix}.json").write_text(json.dumps(out, indent=1))

    print("### One evaluation of f (ms; one robot unless stated)\n")
    print("| n | directed edges | T | f | f (3 robots) | f2 | f, multi-threaded BLAS | precompute | naive loops |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in ev:
        naive = f"{r['naive_ms']:.0f} (diff {r['naive_max_diff']:.1e})" if "naive_ms" in r else "-"
        print(f"| {r['n']} | {r['edges']} | {r['T']} | {r['f_ms']:.2f} | {r['f_m3_ms']:.2f} | {r['f2_ms']:.2f} | "
              f"{r['blas_default_ms']:.2f} | {r['precompute_ms']:.1f} | {naive} |")
    print("\n### Algorithm 5 to convergence vs scipy on a softmax parametrisation (same time, same start)\n")
    print("| n | square | total reward | start f | Alg. 5 f | Alg. 5 s | evals | iters | converged | Powell f "
          "(evals) | Nelder-Mead f (evals) | camping | Alg. 4 tour f | Alg. 5 from tour f (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in search:
        print(f"| {r['n']} | {r['size']:g} | {r['total']:.1f} | {r['start']:.3f} | {r['direct_search']:.3f} | "
              f"{r['ds_seconds']:.1f} | {r['ds_evals']} | {r['ds_iterations']} | {r['ds_converged']} | "
              f"{r['powell']:.3f} ({r['powell_evals']}) | {r['nelder_mead']:.3f} ({r['nm_evals']}) | "
              f"{r['camping_vertices']} | {r['tour']:.3f} | {r['from_tour']:.3f} ({r['from_tour_seconds']:.1f}) |")
    a = asc
    print(f"\n### 4.6.2 ascent, n = {a['n']}, m = {a['robots']}: f = {a['f']:.3f} ({a['f_percent']:.1f} % of "
          f"{a['total']:.1f}), f2 = {a['f2']:.3f}, f3 = {a['f3']:.3f}, Algorithm 4 tours f = {a['tours_f']:.3f}; "
          f"{a['seconds']:.1f} s, {a['rounds']} rounds, iterations per search {a['iterations']}; started from the "
          f"tours: f = {a['from_tours_f']:.3f} ({a['from_tours_seconds']:.1f} s)")
    for k, v in a["adversarial"].items():
        print(f"- ascent on {k}{' (Voronoi cells)' if k == 'adversarial-vertex' else ''}: objective {v['value']:.3f} "
              f"(f of that plan {v['f']:.3f}), {v['seconds']:.1f} s")
    print(f"\ntotal benchmark time {out['seconds']:.0f} s")


if __name__ == "__main__":
    main()
