"""Execution under noisy travel: violation probability and robots against speed_cv, with and without --risk.

    python bench/execution.py            # 1000 Monte Carlo runs per evaluation
    python bench/execution.py --quick    # 200 runs, speed_cv 0 and 0.2 only

Instances: the shipped one (12 vertices), 3.6.1 instances n = 30 and 60 (``persmon generate latency
--n N --seed 1``), and the patrolling_sim maps ``1r5`` and ``grid`` with constraints drawn by the
3.6.1 rule (seed 7 + map index, as bench/latency.py).  Planner: orienteering-greedy (fewest robots).
For each speed_cv: the plan for exact travel, and the plan of ``persmon plan latency --risk 0.05``
(inflation chosen on a 300-run Monte Carlo with seed 0), both evaluated on a fresh Monte Carlo
(seed 12345) of the noise model of ``persmon_planner.latency.robustness`` with schedule keeping,
horizon 20 longest periods.  Then the run time of that Monte Carlo: 1000 runs of the n = 60 plan.
Raw numbers: ``bench/out/execution.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "persmon_planner"))

from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance  # noqa: E402
from persmon_planner.instance.io import load_instance  # noqa: E402
from persmon_planner.latency.planners import plan_latency  # noqa: E402
from persmon_planner.latency.robustness import NoiseModel, evaluate_robustness, plan_latency_robust  # noqa: E402

MAPS = ROOT.parent / "shared" / "benchmarks" / "patrolling_sim_maps"
OUT = ROOT / "bench" / "out"
ALG = "orienteering-greedy"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def instances() -> list[tuple[str, object]]:
    out = [("shipped (n=12)", load_instance(ROOT / "src/persmon_planner/persmon_planner/data/default_instance.json"))]
    for n in (30, 60):
        out.append((f"3.6.1 n={n}", draw_latency_constraints(random_knn_instance(n, seed=1), seed=1)))
    maps = sorted(MAPS.glob("*.graph"))
    for k, f in enumerate(maps):
        if f.stem in ("1r5", "grid"):
            base = load_instance(f)
            out.append((f"map {f.stem} (n={base.n})", draw_latency_constraints(base, seed=7 + k, integer=False)))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    runs = 200 if args.quick else 1000
    cvs = [0.0, 0.2] if args.quick else [0.0, 0.1, 0.2, 0.3]
    risk = 0.05
    raw: dict = {}
    print("| instance | speed_cv | robots (exact-travel plan) | max violation prob. | "
          f"robots (--risk {risk}) | inflation | max violation prob. (--risk) |")
    print("|---|---|---|---|---|---|---|")
    n60 = None
    for name, inst in instances():
        log(name)
        nominal = plan_latency(inst, ALG)
        if inst.n == 60:
            n60 = (inst, nominal.walks)
        raw[name] = {}
        for cv in cvs:
            noise = NoiseModel(cv)
            ev = evaluate_robustness(inst, nominal.walks, noise, runs=runs, seed=12345)
            try:
                rp = plan_latency_robust(inst, ALG, noise, risk, runs=300, mc_seed=0)
                evr = evaluate_robustness(inst, rp.walks, noise, runs=runs, seed=12345)
                rob, infl, pr = rp.robots, rp.inflation, evr["max_violation_probability"]
            except ValueError as exc:
                log(f"  --risk at cv {cv}: {exc}")
                rob, infl, pr = None, None, None
            raw[name][cv] = {"robots": nominal.robots, "max_violation_probability": ev["max_violation_probability"],
                             "risk_robots": rob, "inflation": infl, "risk_max_violation_probability": pr}
            fmt = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
            print(f"| {name} | {cv:g} | {nominal.robots} | {fmt(ev['max_violation_probability'])} | "
                  f"{'-' if rob is None else rob} | {'-' if infl is None else f'{infl:g}'} | {fmt(pr)} |", flush=True)
    inst, walks = n60
    times, cpu = [], []
    for rep in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        evaluate_robustness(inst, walks, NoiseModel(0.2, 0.01, 5.0), runs=1000, seed=rep)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    print(f"\nMonte Carlo run time, n = 60 plan ({len(walks)} robots), 1000 runs, speed_cv 0.2 with halts: "
          f"wall best {min(times):.2f} s, median {sorted(times)[1]:.2f} s; CPU best {min(cpu):.2f} s "
          f"(target < 5 s; wall time depends on the machine's load)")
    raw["mc_runtime_s"] = times
    raw["mc_cpu_s"] = cpu
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"execution{'_quick' if args.quick else ''}.json").write_text(json.dumps(raw, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
