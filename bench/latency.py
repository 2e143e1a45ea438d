"""Chapter 3 benchmark: robots and runtime of every latency planner (thesis 3.6.1, figures 3.6, 3.7).

    python bench/latency.py            # full protocol (n = 10..100, 10 instances each, maps, solvers)
    python bench/latency.py --quick    # n = 10, 30, 50, 3 instances each, small maps
    python bench/latency.py --large    # only orienteering-greedy at n = 500 .. 5000 beside the metric closure

Protocol (3.6.1): random kNN instances (our stand-in for the thesis' PRM campus graph, see
``random_knn_instance``), r(v) ~ U[TSP/k, k TSP] with k ~ U[4, 8]; per n, 10 instances
(seed 1000 n + s).  Printed (markdown): robots mean [min, max] and runtime per planner beside the
lower bound ceil(sum_v dmin(v) / r(v)); the target checks of issue 3; the patrolling_sim maps with
constraints drawn by the same rule; LatencyWalks against equally spaced robots on one TSP tour;
and the orienteering solver measurement behind the exact/heuristic switch point.  Plots go to
``bench/out/latency_robots.png`` and ``bench/out/latency_runtime.png``; raw numbers to
``bench/out/latency.json`` (``--quick``: the same names with ``_quick``).  Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "persmon_planner"))

from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance  # noqa: E402
from persmon_planner.instance.io import load_instance  # noqa: E402
from persmon_planner.latency import orienteering_greedy as og_module  # noqa: E402
from persmon_planner.latency.approx import spaced  # noqa: E402
from persmon_planner.latency.bounds import lower_bound_report  # noqa: E402
from persmon_planner.latency.minmax import latency_walks  # noqa: E402
from persmon_planner.latency.planners import lower_bound, plan_latency  # noqa: E402
from persmon_planner.latency.walks import latency  # noqa: E402
from persmon_planner.routing import orienteering as orm  # noqa: E402
from persmon_planner.routing.cycle_cover import best_tour  # noqa: E402
from persmon_planner.routing.tsp import tour_length  # noqa: E402

PLANNERS = ["tsp-spacing", "approx", "greedy", "recursive-greedy", "orienteering-greedy", "bicriteria"]
MAPS = ROOT.parent / "shared" / "benchmarks" / "patrolling_sim_maps"
OUT = ROOT / "bench" / "out"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def bar(done: int, total: int, label: str) -> None:
    w = 30
    k = int(w * done / max(1, total))
    print(f"\r[{'#' * k}{'.' * (w - k)}] {done}/{total} {label:<40}", end="", file=sys.stderr, flush=True)
    if done == total:
        print(file=sys.stderr)


def random_protocol(ns: list[int], per: int) -> dict:
    res: dict = {}
    total, done = len(ns) * per, 0
    for n in ns:
        rows = []
        for s in range(per):
            seed = 1000 * n + s
            inst = draw_latency_constraints(random_knn_instance(n, seed=seed), seed=seed)
            row = {"seed": seed, "lb": lower_bound(inst)}
            for name in PLANNERS:
                plan = plan_latency(inst, name, seed=seed)
                assert np.all(plan.latency <= inst.r * (1 + 1e-9)), name  # plan_latency checks too
                row[name] = {"robots": plan.robots, "runtime": plan.runtime_s}
            rows.append(row)
            done += 1
            bar(done, total, f"n={n} instance {s}")
        res[n] = rows
    return res


def fmt_robots(v: np.ndarray) -> str:
    return f"{v.mean():.1f} [{v.min()}, {v.max()}]"


def random_table(res: dict) -> str:
    head = "| n | lower bound | " + " | ".join(PLANNERS) + " |"
    lines = ["Robots, mean [min, max] over the instances:", "", head, "|" + "---|" * (len(PLANNERS) + 2)]
    for n, rows in res.items():
        lb = np.array([r["lb"] for r in rows])
        cells = [fmt_robots(np.array([r[p]["robots"] for r in rows])) for p in PLANNERS]
        lines.append(f"| {n} | {fmt_robots(lb)} | " + " | ".join(cells) + " |")
    lines += ["", "Runtime in seconds, median (max):", "", "| n | " + " | ".join(PLANNERS) + " |",
              "|" + "---|" * (len(PLANNERS) + 1)]
    for n, rows in res.items():
        cells = []
        for p in PLANNERS:
            t = np.array([r[p]["runtime"] for r in rows])
            cells.append(f"{np.median(t):.3f} ({t.max():.3f})")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def target_checks(res: dict) -> str:
    out = []
    worse = [(n, r["seed"]) for n, rows in res.items() for r in rows
             if r["orienteering-greedy"]["robots"] > r["approx"]["robots"]]
    out.append(f"- orienteering-greedy <= approx on every instance: {'yes' if not worse else 'NO ' + str(worse)}")
    lower = []
    for n, rows in res.items():
        if n >= 30:
            a = np.mean([r["approx"]["robots"] for r in rows])
            o = np.mean([r["orienteering-greedy"]["robots"] for r in rows])
            lower.append(o < a)
    out.append(f"- orienteering-greedy lower than approx on average for every n >= 30: "
               f"{'yes' if all(lower) else 'NO'} ({sum(lower)}/{len(lower)} sizes)")
    for n, name, limit, stat in [(90, "orienteering-greedy", 10.0, "median"), (100, "greedy", 1.0, "max"),
                                 (100, "recursive-greedy", 1.0, "max")]:
        if n in res:
            t = np.array([r[name]["runtime"] for r in res[n]])
            v = float(np.median(t) if stat == "median" else t.max())
            out.append(f"- {name} at n = {n}: {stat} {v:.3f} s (target <= {limit:g} s): "
                       f"{'yes' if v <= limit else 'NO'}")
    return "\n".join(out)


def plots(res: dict, suffix: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    OUT.mkdir(parents=True, exist_ok=True)
    ns = np.array(list(res))
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for k, p in enumerate(PLANNERS):
        v = np.array([[r[p]["robots"] for r in res[n]] for n in ns], dtype=float)
        off = (k - len(PLANNERS) / 2) * 0.8
        ax.errorbar(ns + off, v.mean(1), yerr=[v.mean(1) - v.min(1), v.max(1) - v.mean(1)], fmt="o-", ms=4,
                    capsize=2, label=p)
    lb = np.array([[r["lb"] for r in res[n]] for n in ns], dtype=float)
    ax.plot(ns, lb.mean(1), "k--", label="lower bound")
    ax.set_xlabel("vertices n")
    ax.set_ylabel("robots (mean, min-max bars)")
    ax.set_title("Robots per planner (cf. thesis fig. 3.7)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / f"latency_robots{suffix}.png", dpi=110)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for p in PLANNERS:
        t = np.array([[r[p]["runtime"] for r in res[n]] for n in ns])
        ax.semilogy(ns, t.mean(1), "o-", ms=4, label=p)
    ax.set_xlabel("vertices n")
    ax.set_ylabel("mean runtime [s]")
    ax.set_title("Runtime per planner (cf. thesis fig. 3.6)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / f"latency_runtime{suffix}.png", dpi=110)
    plt.close("all")


VARIANTS = [
    ("orienteering-greedy (defaults)", "orienteering-greedy", {}),
    ("start = random (Alg. 2 as written)", "orienteering-greedy", {"start": "random"}),
    ("expire = path", "orienteering-greedy", {"expire": "path"}),
    ("heuristic orienteering only (exact_max = 0)", "orienteering-greedy", {"exact_max": 0}),
    ("exact up to 16 candidates", "orienteering-greedy", {"exact_max": 16}),
    ("no discount on walk vertices (m = 1)", "orienteering-greedy", {"m": 1.0}),
    ("greedy (defaults)", "greedy", {}),
    ("greedy, start = random", "greedy", {"start": "random"}),
    ("recursive-greedy (defaults)", "recursive-greedy", {}),
    ("recursive-greedy, start = random", "recursive-greedy", {"start": "random"}),
]


def variants_table(ns: list[int], per: int) -> str:
    """Robots (mean) and median runtime of the heuristics under the choices their docstrings document."""
    insts = {n: [draw_latency_constraints(random_knn_instance(n, seed=1000 * n + s), seed=1000 * n + s)
                 for s in range(per)] for n in ns}
    lines = ["| variant | " + " | ".join(f"n = {n}" for n in ns) + " |", "|---|" + "---|" * len(ns)]
    for k, (label, name, opts) in enumerate(VARIANTS):
        cells = []
        for n in ns:
            plans = [plan_latency(i, name, seed=1000 * n + s, **opts) for s, i in enumerate(insts[n])]
            rob = np.array([p.robots for p in plans])
            cells.append(f"{rob.mean():.2f} ({np.median([p.runtime_s for p in plans]):.3f} s)")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
        bar(k + 1, len(VARIANTS), label[:40])
    return "\n".join(lines)


def map_instances(names: list[str] | None) -> list:
    out = []
    for k, f in enumerate(sorted(MAPS.glob("*.graph"))):
        if names and f.stem not in names:
            continue
        base = load_instance(f)
        out.append((f.stem, base, draw_latency_constraints(base, seed=7 + k, integer=False)))
    return out


def maps_table(insts: list) -> tuple[str, dict]:
    lines = ["| map | n | lower bound | " + " | ".join(PLANNERS) + " |", "|" + "---|" * (len(PLANNERS) + 3)]
    raw = {}
    for k, (name, _, inst) in enumerate(insts):
        cells, raw[name] = [], {}
        for p in PLANNERS:
            plan = plan_latency(inst, p, seed=7 + k)
            raw[name][p] = {"robots": plan.robots, "runtime": plan.runtime_s}
            cells.append(f"{plan.robots} ({plan.runtime_s:.2f} s)")
        lines.append(f"| {name} | {inst.n} | {lower_bound(inst)} | " + " | ".join(cells) + " |")
        bar(k + 1, len(insts), name)
    return "\n".join(lines), raw


def latency_walks_table(insts: list, robots: list[int]) -> str:
    """Max idleness (unit weights) and max weighted latency (phi = r_min / r) against the baseline."""
    lines = ["| map | R | max idleness, latency-walks | max idleness, TSP spacing | "
             "max r_min-weighted latency: Alg. 3 alone | Alg. 3 + safeguard | TSP spacing |",
             "|---|---|---|---|---|---|---|"]
    for name, base, inst in insts:
        D = base.distance
        tour = best_tour(D)
        length = tour_length(D, tour)
        phi = inst.r.min() / inst.r
        for R in robots:
            lw = plan_latency(base, "latency-walks", robots=R)
            b = latency(base, spaced(tour, length, R))
            w3, _, _ = latency_walks(D, phi, R, safeguard=False)
            ws, _, _ = latency_walks(D, phi, R)
            c3 = float(np.max(phi * latency(inst, w3)))
            cs = float(np.max(phi * latency(inst, ws)))
            cb = float(np.max(phi * b))
            lines.append(f"| {name} | {R} | {lw.info['max_latency']:.1f} | {b.max():.1f} | {c3:.1f} | {cs:.1f} | "
                         f"{cb:.1f} |")
    return "\n".join(lines)


def orienteering_study(n: int, per: int, sizes: list[int]) -> str:
    """Exact DP against the heuristic on the s-t orienteering calls Algorithm 2 makes, plus synthetic ones."""
    calls = []
    real = orm.orienteering

    def spy(D, s, t, budget, cand, prize, **kw):
        calls.append((s, t, budget, list(cand), prize.copy(), D))
        return real(D, s, t, budget, cand, prize, **kw)

    og_module.orienteering = spy
    try:
        for s in range(per):
            inst = draw_latency_constraints(random_knn_instance(n, seed=5000 + s), seed=5000 + s)
            plan_latency(inst, "orienteering-greedy", seed=s)
    finally:
        og_module.orienteering = real
    rng = np.random.default_rng(0)
    # synthetic: random points, the budget admitting about half of the candidates
    for k in sizes:
        for _ in range(6):
            xy = rng.uniform(0, 100, (k + 2, 2))
            D = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
            calls.append((0, 1, D[0, 1] + 120.0, list(range(2, k + 2)), rng.uniform(0.1, 1, k + 2), D))
    rows: dict[int, list] = {}
    for s, t, budget, cand, prize, D in calls:
        k = len(cand)
        if k < 4:
            continue
        t0 = time.perf_counter()
        h = orm.orienteering_heuristic(D, s, t, budget, cand, prize)
        th = time.perf_counter() - t0
        ph = float(prize[h[1:-1]].sum())
        if k <= max(sizes):
            t0 = time.perf_counter()
            e = orm.orienteering_exact(D, s, t, budget, cand, prize)
            te = time.perf_counter() - t0
            pe = float(prize[e[1:-1]].sum())
        else:
            te, pe = np.nan, np.nan
        bucket = min(k, max(sizes) + 1)
        rows.setdefault(bucket, []).append((te, th, ph / pe if pe and pe > 0 else np.nan))
    lines = [f"Calls recorded from orienteering-greedy at n = {n} ({per} instances) plus 6 synthetic per size.",
             "", "| candidates | calls | exact DP ms (median / max) | heuristic ms (median) | heuristic / optimum "
             "(mean, min) |", "|---|---|---|---|---|"]
    for k in sorted(rows):
        a = np.array(rows[k], dtype=float)
        label = f"{k}" if k <= max(sizes) else f"> {max(sizes)}"
        ex = f"{1e3 * np.nanmedian(a[:, 0]):.1f} / {1e3 * np.nanmax(a[:, 0]):.1f}" if np.isfinite(a[:, 0]).any() \
            else "-"
        q = f"{np.nanmean(a[:, 2]):.3f}, {np.nanmin(a[:, 2]):.3f}" if np.isfinite(a[:, 2]).any() else "-"
        lines.append(f"| {label} | {len(a)} | {ex} | {1e3 * np.median(a[:, 1]):.1f} | {q} |")
    return "\n".join(lines)


def gap_study(ns_exact: list[int], ns_bound: list[int], per: int, exact_limit: float, bound_limit: float) -> str:
    """Issue 13: exact (n <= its reach) and the bound of `persmon bound` beside every planner.

    Per instance: every planner's robots, ``exact`` with ``exact_limit`` seconds (only for n in
    ``ns_exact``) and the lower bound with ``bound_limit`` seconds.  Gaps: mean robots / optimum
    over the instances exact proved, and mean robots / bound.
    """
    rows = []
    ns = sorted(set(ns_exact) | set(ns_bound))
    total = sum(per for _ in ns)
    done = 0
    for n in ns:
        for s in range(per):
            seed = 1000 * n + s
            inst = draw_latency_constraints(random_knn_instance(n, seed=seed), seed=seed)
            rep = lower_bound_report(inst, time_limit=bound_limit)
            row = {"n": n, "bound": rep["lower_bound"], "bound_method": rep["method"], "bound_s": rep["runtime_s"]}
            for name in PLANNERS:
                row[name] = plan_latency(inst, name, seed=seed).robots
            if n in ns_exact:
                ex = plan_latency(inst, "exact", time_limit=exact_limit)
                row.update(exact=ex.robots, proven=bool(ex.info["proven_optimal"]), exact_s=ex.runtime_s,
                           exact_lb=ex.info["lower_bound_proven"])
                row["bound"] = max(row["bound"], row["exact_lb"])
            rows.append(row)
            done += 1
            bar(done, total, f"gap n={n} instance {s}")
    cols = PLANNERS
    out = ["| n | exact: mean robots (proven / instances, median / max s) | bound: mean (median s) | "
           + " | ".join(cols) + " |", "|---|---|---|" + "---|" * len(cols)]
    for n in ns:
        rs = [r for r in rows if r["n"] == n]
        b = np.array([r["bound"] for r in rs], dtype=float)
        ex = "-"
        if n in ns_exact:
            e = np.array([r["exact"] for r in rs], dtype=float)
            pv = [r for r in rs if r["proven"]]
            es = [r["exact_s"] for r in rs]
            ex = f"{e.mean():.1f} ({len(pv)}/{len(rs)}, {np.median(es):.2f} / {np.max(es):.2f} s)"
        cells = []
        for p in cols:
            v = np.array([r[p] for r in rs], dtype=float)
            c = f"{v.mean():.1f}; /bound {np.mean(v / np.maximum(b, 1)):.2f}"
            if n in ns_exact:
                pv = [r for r in rs if r["proven"]]
                if pv:
                    c += f"; /opt {np.mean([r[p] / r['exact'] for r in pv]):.2f}"
            cells.append(c)
        out.append(f"| {n} | {ex} | {b.mean():.1f} ({np.median([r['bound_s'] for r in rs]):.2f} s) | "
                   + " | ".join(cells) + " |")
    return "\n".join(out)


def exact_reach(ns: list[int], per: int, limit: float) -> str:
    """How far exact gets in ``limit`` seconds: proven-optimal count and runtime per n."""
    lines = ["| n | proven optimal | median s | max s | robots - proven bound (mean) |", "|---|---|---|---|---|"]
    for n in ns:
        res = []
        for s in range(per):
            seed = 1000 * n + s
            inst = draw_latency_constraints(random_knn_instance(n, seed=seed), seed=seed)
            ex = plan_latency(inst, "exact", time_limit=limit)
            res.append((ex.info["proven_optimal"], ex.runtime_s, ex.robots - ex.info["lower_bound_proven"]))
        a = np.array(res, dtype=float)
        lines.append(f"| {n} | {int(a[:, 0].sum())}/{per} | {np.median(a[:, 1]):.2f} | {a[:, 1].max():.2f} | "
                     f"{a[:, 2].mean():.2f} |")
        bar(ns.index(n) + 1, len(ns), f"reach n={n}")
    return "\n".join(lines)


def large_table(ns: list[int], seed: int = 1) -> str:
    """orienteering-greedy on ``persmon generate latency --n N --seed 1`` beside the metric closure.

    The closure (first ``inst.distance``: length matrix and scipy's all-pairs Dijkstra) is timed
    on its own, so the ratio planner / closure reads the same on a faster or a busier machine.
    Wall and CPU seconds both: on a shared machine the CPU time is the planner's own work.  The
    r(v) come from a time-bounded TSP tour (``draw_latency_constraints``), so a loaded machine
    may draw slightly different instances; compare before/after on saved instance files.
    """
    lines = ["| n | closure wall s (CPU s) | orienteering-greedy wall s (CPU s) | ratio (CPU) | robots | walks sizes |",
             "|---|---|---|---|---|---|"]
    for n in ns:
        inst = draw_latency_constraints(random_knn_instance(n, seed=seed), seed=seed)
        t0, c0 = time.perf_counter(), time.process_time()
        assert np.isfinite(inst.distance).all()
        tc, cc = time.perf_counter() - t0, time.process_time() - c0
        t0, c0 = time.perf_counter(), time.process_time()
        plan = plan_latency(inst, "orienteering-greedy", seed=seed)
        tp, cp = time.perf_counter() - t0, time.process_time() - c0
        lines.append(f"| {n} | {tc:.2f} ({cc:.2f}) | {tp:.2f} ({cp:.2f}) | {cp / max(cc, 1e-9):.0f} | {plan.robots} | "
                     f"{plan.info.get('walk_sizes')} |")
        log(f"large n={n}: plan {tp:.1f} s wall, {cp:.1f} s CPU, {plan.robots} robots")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="n = 10, 30, 50 with 3 instances; small maps")
    ap.add_argument("--no-maps", action="store_true")
    ap.add_argument("--no-orienteering", action="store_true")
    ap.add_argument("--gap", action="store_true", help="only the optimality-gap study of issue 13 (exact, bound)")
    ap.add_argument("--large", action="store_true",
                    help="only orienteering-greedy on generate latency --n 500..5000 --seed 1 beside the closure")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.large:
        ns = [500, 1000, 2000] if args.quick else [500, 1000, 2000, 5000]
        print("## orienteering-greedy on large instances (persmon generate latency --n N --seed 1)\n")
        print(large_table(ns))
        print(f"\nTotal {time.perf_counter() - t0:.0f} s")
        return 0
    if args.gap:
        per = 3 if args.quick else 10
        nb = [20, 50] if args.quick else [20, 40, 60, 80, 100]
        print(f"## Optimality gap: exact and bound beside every planner ({per} per n)\n")
        print(gap_study([6, 8, 10], nb, per, 10.0, 5.0))
        print("\n## Reach of exact in 60 s\n")
        print(exact_reach([10, 12, 14] if args.quick else [10, 12, 14, 16], 2 if args.quick else 3, 60.0))
        print(f"\nTotal {time.perf_counter() - t0:.0f} s")
        return 0
    ns, per = ([10, 30, 50], 3) if args.quick else (list(range(10, 101, 10)), 10)
    log("random instances (3.6.1 protocol)")
    res = random_protocol(ns, per)
    print(f"## Random instances, 3.6.1 protocol ({per} per n)\n")
    print(random_table(res))
    print("\nTargets:\n")
    print(target_checks(res))
    suffix = "_quick" if args.quick else ""  # a quick run never overwrites the committed full-run plots
    plots(res, suffix)
    raw: dict = {"random": {str(n): v for n, v in res.items()}}
    if not args.no_maps and MAPS.is_dir():
        log("patrolling_sim maps")
        insts = map_instances(["1r5", "grid", "DIAG_labs"] if args.quick else None)
        text, raw["maps"] = maps_table(insts)
        print("\n## patrolling_sim maps, constraints by the 3.6.1 rule (seed 7 + map index)\n")
        print(text)
        print("\n## LatencyWalks against equally spaced robots on one TSP tour (maps)\n")
        print(latency_walks_table(insts, [2, 4] if args.quick else [1, 2, 4, 8]))
    log("variants of the heuristics")
    vns = [30, 60] if args.quick else [30, 60, 90]
    print(f"\n## Heuristic variants: mean robots (median runtime), same instances, {per} per n\n")
    print(variants_table(vns, per))
    if not args.no_orienteering:
        log("orienteering solvers")
        print("\n## s-t orienteering: exact DP against the heuristic\n")
        print(orienteering_study(50 if args.quick else 90, 2 if args.quick else 5,
                                 [8, 10, 12] if args.quick else [8, 10, 12, 14, 16]))
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"latency{suffix}.json").write_text(json.dumps(raw, indent=1))
    print(f"\nTotal benchmark time {time.perf_counter() - t0:.0f} s; plots in bench/out/latency_*{suffix}.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
