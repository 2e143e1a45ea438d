"""Benchmark of the chapter-5 defender optimisation (thesis table 5.2 setting).

For n = 10, 30, 50: random PRM-like graphs without obstacles (kNN, k ~ U{2..4}, square of side
8 sqrt(n) so that edges are a few units long; our choice, the thesis gives no scale),
L = 3/4 of the MST length (rounded down), phi ~ U[20, 50], psi = rho = 20.  Reported per n:

* the time of one evaluation of the defender objective f (5.6) (delta-method variance, T ~ U[200, 1000],
  Lambda ~ U[0, 10]) and of the hard-to-attack objective -x at argmax u;
* the direct search (chapter-4 Algorithm 5) minimising -x at argmax u, as in table 5.2, with a time
  limit (600 s as in the thesis; ``--quick``: 20 s and n = 10, 30): final -x, evaluations, seconds;
* the direct search minimising f (5.6) under the same limit.

Usage: ``python bench/game.py [--quick] [--limit S] [--sizes 10,30,50] [--out PATH]`` (finds ``src/`` itself);
results go to ``bench/out/game.json`` (``game_quick.json`` with ``--quick``).

``python bench/game.py --robust [--quick]``: the robust defender of ``game.robust`` (issue 12) on
instance 1 (graph seeds 0, 1, 2) and instance 2 (seed 0): P_lim, P_inf and P_robust, then the same
attackers of every model (oracle, mle, bayes) against every strategy; prints the strategy-by-model
table and the checks (worst case of P_robust within 2 SE of the others' or below; mle payoff below
P_lim's), writes ``bench/out/game_robust.json`` (``game_robust_quick.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import minimum_spanning_tree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "persmon_planner"))

from persmon_planner.game.defender import (  # noqa: E402
    DefenderModel,
    objective_inf,
    objective_lim,
    optimise,
    random_chain,
)
from persmon_planner.game.spec import GameSpec, Uniform, UniformInt  # noqa: E402
from persmon_planner.instance import instance_from_dict, instance_to_dict  # noqa: E402
from persmon_planner.instance.generate import random_knn_instance  # noqa: E402


def bench_instance(n: int, seed: int) -> tuple[GameSpec, int]:
    rng = np.random.default_rng([seed, n])
    base = random_knn_instance(n, k=(2, 4), size=8.0 * np.sqrt(n), seed=int(rng.integers(2**31)))
    doc = instance_to_dict(base)
    for v in doc["vertices"]:
        v["weight"] = float(rng.uniform(20, 50))
    inst = instance_from_dict(doc)
    lg = inst.length_matrix.copy()
    np.fill_diagonal(lg, np.inf)
    mst = float(minimum_spanning_tree(np.where(np.isfinite(lg), lg, 0)).sum())
    L = max(1, int(0.75 * mst))
    return GameSpec.from_instance(inst, L=L, psi=20.0, rho=20.0), L


def time_call(f, P, reps: int) -> float:
    f(P)  # warm caches
    t = time.perf_counter()
    for _ in range(reps):
        f(P)
    return (time.perf_counter() - t) / reps


def run_size(n: int, seed: int, limit: float, dm: DefenderModel) -> dict:
    spec, L = bench_instance(n, seed)
    P0 = random_chain(spec.adjacency, np.random.default_rng(seed))
    edges = int(spec.adjacency.sum())

    def f_lim(P: np.ndarray) -> float:
        return objective_lim(spec, P, dm)

    def f_inf(P: np.ndarray) -> float:
        return objective_inf(spec, P)

    t_lim = time_call(f_lim, P0, 1 if n > 20 else 3)
    t_inf = time_call(f_inf, P0, 5)
    print(f"n={n} L={L} directed edges={edges}: f(5.6) {t_lim:.3f} s, -x {t_inf:.4f} s", file=sys.stderr)
    r_inf = optimise(spec, f_inf, P0, max_evals=10**9, time_limit=limit, seed=seed, label=f"n={n} -x")
    r_lim = optimise(spec, f_lim, P0, max_evals=10**9, time_limit=limit, seed=seed, label=f"n={n} f")
    row = {
        "n": n, "L": L, "edges": edges, "eval_f_lim_s": t_lim, "eval_f_inf_s": t_inf,
        "start_minus_x": f_inf(P0), "start_f_lim": f_lim(P0),
        "inf_minus_x": r_inf.value, "inf_evals": r_inf.evaluations, "inf_seconds": r_inf.seconds,
        "lim_f": r_lim.value, "lim_minus_x": f_inf(r_lim.P), "lim_evals": r_lim.evaluations,
        "lim_seconds": r_lim.seconds,
    }
    print(json.dumps(row), file=sys.stderr)
    return row


ROBUST_RUNS = [  # (label, instance, seed, L, psi, T, thesis numbers v_lim / v_inf)
    ("instance 1, seed 0", "ch5:1", 0, 8, 5.0, (90, 110), "1.96 / 3.88"),
    ("instance 1, seed 1", "ch5:1", 1, 8, 5.0, (90, 110), "1.96 / 3.88"),
    ("instance 1, seed 2", "ch5:1", 2, 8, 5.0, (90, 110), "1.96 / 3.88"),
    ("instance 2, seed 0", "ch5:2", 0, 10, 20.0, (200, 1000), "25 / 29"),
]


# budgets (held-out attackers, P_lim/P_inf evaluations, CRN attackers of the search (3x for the choice),
# evaluations per robust search; best responses get half)
ROBUST_BUDGET = {"ch5:1": (400, 2000, 120, 200), "ch5:2": (300, 1500, 80, 120)}


def run_robust(quick: bool, out: Path | None, only: list[int] | None = None) -> int:
    """The runs of ROBUST_RUNS (``only``: their indices; each run also saved alone, so runs can go in
    parallel processes and ``--only`` with no index re-prints the table from the saved runs)."""
    from persmon_planner.game.experiment import GameConfig, run_game
    from persmon_planner.game.instances import resolve_instance

    odir = ROOT / "bench" / "out"
    odir.mkdir(parents=True, exist_ok=True)
    todo = range(2) if quick else (range(len(ROBUST_RUNS)) if only is None else only)
    for idx in todo:
        label, name, seed, L, psi, T, thesis = ROBUST_RUNS[idx]
        attackers, evals, ratt, revals = (100, 300, 40, 40) if quick else ROBUST_BUDGET[name]
        inst = resolve_instance(name, seed=seed)
        cfg = GameConfig(L=L, psi=psi, rho=psi, T=T, Lambda=(0.0, 10.0), attackers=attackers, seed=seed,
                         samples=50, max_evals=evals, renege_mc=0, include_start=False, defender="robust",
                         robust_attackers=ratt, robust_evals=revals)
        t = time.perf_counter()
        res = run_game(inst, cfg)
        for k in ("P_lim", "P_inf", "P_robust"):
            res[k].pop("attacker_records", None)
        res.update(label=label, thesis=thesis, wall_s=round(time.perf_counter() - t, 1),
                   budget={"attackers": attackers, "max_evals": evals, "robust_attackers": ratt,
                           "robust_evals": revals, "samples": 50})
        (odir / f"game_robust{'_quick' if quick else ''}-{idx}.json").write_text(json.dumps(res, indent=1) + "\n")
        print(f"{label}: {res['wall_s']} s", file=sys.stderr)
    runs = [json.loads(p.read_text()) for p in
            (odir / f"game_robust{'_quick' if quick else ''}-{i}.json" for i in range(len(ROBUST_RUNS))) if p.exists()]
    out = out or odir / ("game_robust_quick.json" if quick else "game_robust.json")
    out.write_text(json.dumps({"runs": runs}, indent=1) + "\n")
    models = runs[0]["models"]
    print("| run | strategy | " + " | ".join(f"{m}: renege, payoff" for m in models)
          + " | worst payoff | thesis v_lim / v_inf | wall s |")
    print("|---" * (len(models) + 5) + "|")
    ok_all = True
    for res in runs:
        cross = res["cross"]
        worst = {s: max(cross[s][m]["mean_attacker_payoff"] for m in models) for s in cross}
        for s in cross:
            c = cross[s]
            cells = " | ".join(f"{100 * c[m]['renege_fraction']:.0f} %, {c[m]['mean_attacker_payoff']:.2f} "
                               f"± {c[m]['attacker_payoff_se']:.2f}" for m in models)
            first = s == "P_lim"
            print(f"| {res['label']} | {s} | {cells} | {worst[s]:.2f} | {res['thesis'] if first else ''} | "
                  f"{res['wall_s'] if first else ''} |")
        se = {s: next(cross[s][m]["attacker_payoff_se"] for m in models
                      if cross[s][m]["mean_attacker_payoff"] == worst[s]) for s in cross}
        ok1 = all(worst["P_robust"] <= worst[s] + 2 * np.hypot(se["P_robust"], se[s]) for s in ("P_lim", "P_inf"))
        ok2 = "mle" not in models or cross["P_robust"]["mle"]["mean_attacker_payoff"] < cross["P_lim"]["mle"][
            "mean_attacker_payoff"]
        ok_all &= ok1 and ok2
        print(f"check {res['label']}: worst case within 2 SE: {ok1}; mle below P_lim: {ok2}", file=sys.stderr)
    return 0 if ok_all else 1


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robust", action="store_true", help="the robust defender's strategy-by-model table (issue 12)")
    ap.add_argument("--only", default=None,
                    help="with --robust: comma-separated run indices (0-2 instance 1 seeds 0-2, 3 instance 2); "
                         "empty: only re-print the table from the saved runs")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--limit", type=float, default=None, help="seconds per optimisation (default 600, quick 20)")
    ap.add_argument("--sizes", default=None, help="comma separated n (default 10,30,50; quick 10,30)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.robust:
        only = None if args.only is None else [int(x) for x in args.only.split(",") if x]
        return run_robust(args.quick, Path(args.out) if args.out else None, only)
    limit = args.limit if args.limit is not None else (20.0 if args.quick else 600.0)
    sizes = [int(s) for s in (args.sizes or ("10,30" if args.quick else "10,30,50")).split(",")]
    dm = DefenderModel(T=UniformInt(200, 1000), Lambda=Uniform(0.0, 10.0))
    rows = [run_size(n, args.seed, limit, dm) for n in sizes]
    out = Path(args.out) if args.out else ROOT / "bench" / "out" / ("game_quick.json" if args.quick else "game.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"limit_s": limit, "seed": args.seed, "rows": rows}, indent=1) + "\n")
    print("| n | L | edges | f (5.6) eval s | -x eval s | -x start | -x Alg.5 (evals, s) | f start | f Alg.5 "
          "(evals, s) |\n|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['n']} | {r['L']} | {r['edges']} | {r['eval_f_lim_s']:.3f} | {r['eval_f_inf_s']:.4f} | "
              f"{r['start_minus_x']:.1f} | {r['inf_minus_x']:.1f} ({r['inf_evals']}, {r['inf_seconds']:.0f}) | "
              f"{r['start_f_lim']:.1f} | {r['lim_f']:.1f} ({r['lim_evals']}, {r['lim_seconds']:.0f}) |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
