"""Execution under noisy travel: violation probability and robots against speed_cv, with and without --risk.

    python bench/execution.py            # 1000 Monte Carlo runs per evaluation
    python bench/execution.py --quick    # 200 runs, speed_cv 0 and 0.2 only
    python bench/execution.py --timing   # only the Monte Carlo run-time table
    python bench/execution.py --irsim    # only the ir-sim table (needs pip install ir-sim)

Instances: the shipped one (12 vertices), 3.6.1 instances n = 30 and 60 (``persmon generate latency
--n N --seed 1``), and the patrolling_sim maps ``1r5`` and ``grid`` with constraints drawn by the
3.6.1 rule (seed 7 + map index, as bench/latency.py).  Planner: orienteering-greedy (fewest robots).
For each speed_cv: the plan for exact travel, and the plan of ``persmon plan latency --risk 0.05``
(inflation chosen on a 300-run Monte Carlo with seed 0), both evaluated on a fresh Monte Carlo
(seed 12345) of the noise model of ``persmon_planner.latency.robustness`` with schedule keeping,
horizon 20 longest periods.  Then the run time of that Monte Carlo: 1000 runs of the n = 60 plan,
wall and CPU time of five repetitions, with the machine's load average beside them.
Then, if ir-sim is installed, what ``base_sim engine:=irsim`` (turning, acceleration, robots
steering around each other) does to the violations on the shipped instance: the exact-travel plan
and the ``--risk 0.05`` plan (made for speed_cv 0.2) driven in ir-sim with schedule keeping
(``persmon_robot.irsim_world.run_walks``, 3 runs of 3 longest periods each), the fraction of gaps
over r(v) beside the kinematic Monte Carlo's over the same horizon (1000 runs).
Raw numbers: ``bench/out/execution.json``.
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
    ap.add_argument("--timing", action="store_true", help="only the Monte Carlo run-time table")
    ap.add_argument("--irsim", action="store_true", help="only the ir-sim table")
    args = ap.parse_args()
    runs = 200 if args.quick else 1000
    cvs = [0.0, 0.2] if args.quick else [0.0, 0.1, 0.2, 0.3]
    risk = 0.05
    raw: dict = {}
    if args.timing:
        return timing(raw, args)
    if args.irsim:
        return irsim_table(raw, args)
    print("| instance | speed_cv | robots (exact-travel plan) | max violation prob. | "
          f"robots (--risk {risk}) | inflation | max violation prob. (--risk) |")
    print("|---|---|---|---|---|---|---|")
    for name, inst in instances():
        log(name)
        nominal = plan_latency(inst, ALG)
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
    timing(raw, args)
    irsim_table(raw, args)
    return 0


def pooled_fraction(inst, walks, noise: NoiseModel, horizon: float, runs: int = 1000) -> float:
    """All gaps over r(v) / all gaps, pooled over vertices and runs, in the kinematic Monte Carlo."""
    import numpy as np

    from persmon_planner.latency.robustness import gaps_per_vertex, planned_stream, simulate_streams

    streams = [planned_stream(inst, w, horizon) for w in walks]
    sims = simulate_streams(streams, noise, runs, np.random.default_rng(12345))
    over = total = 0
    for v, g in gaps_per_vertex(inst, streams, sims, horizon).items():
        if g is not None and g.size:
            f = g[np.isfinite(g)]
            over += int(np.sum(f > inst.r[v] + 1e-9))
            total += f.size
    return over / max(total, 1)


def irsim_table(raw: dict, args: argparse.Namespace) -> int:
    """Exact-travel and --risk plans driven in ir-sim against the kinematic Monte Carlo (shipped instance)."""
    import importlib.util

    if importlib.util.find_spec("irsim") is None:
        print("\nir-sim table skipped: ir-sim is not installed (pip install ir-sim)")
        return 0
    from persmon_planner.latency.robustness import observed_violations
    from persmon_planner.latency.walks import expand
    from persmon_robot.irsim_world import IrsimConfig, run_walks

    name, inst = instances()[0]
    exact = plan_latency(inst, ALG).walks
    robust = plan_latency_robust(inst, ALG, NoiseModel(0.2), 0.05, runs=300, mc_seed=0)
    runs = 3
    print(f"\nir-sim engine ({IrsimConfig().kinematics} drive, {IrsimConfig().behavior}, radius "
          f"{IrsimConfig().radius}, accel {IrsimConfig().accel}, max turn {IrsimConfig().max_turn} rad/s), {name}, "
          f"{runs} runs of 3 longest periods each\n")
    print("| plan | robots | speed_cv | gaps over r(v), ir-sim | fraction, ir-sim | fraction, kinematic Monte Carlo |"
          " mean lateness at departure, ir-sim (s) | wall s per run |")
    print("|---|---|---|---|---|---|---|---|")
    raw["irsim"] = []
    for label, walks in (("exact travel", exact), (f"--risk 0.05 (inflation {robust.inflation:g})", robust.walks)):
        H = 3 * max(expand(inst, w).period for w in walks)
        for cv in (0.0, 0.2):
            over = total = 0
            late, wall = [], []
            for seed in range(runs):
                t0 = time.perf_counter()
                r, v, a, d, pd = run_walks(inst, walks, H, noise=NoiseModel(cv), seed=seed)
                wall.append(time.perf_counter() - t0)
                ex, cnt = observed_violations(inst, v, a, d, H)
                over, total = over + int(ex.sum()), total + int(cnt.sum())
                late.extend((d - pd).tolist())  # lateness at departure against the plan's
            mc = pooled_fraction(inst, walks, NoiseModel(cv), H)
            row = {"plan": label, "robots": len(walks), "speed_cv": cv, "over": over, "gaps": total,
                   "fraction": over / max(total, 1), "mc_fraction": mc, "mean_lateness": sum(late) / max(len(late), 1),
                   "wall_per_run": sum(wall) / runs}
            raw["irsim"].append(row)
            print(f"| {label} | {len(walks)} | {cv:g} | {over} / {total} | {row['fraction']:.3f} | {mc:.3f} | "
                  f"{row['mean_lateness']:.1f} | {row['wall_per_run']:.0f} |", flush=True)
    if args.irsim:
        OUT.mkdir(parents=True, exist_ok=True)
        (OUT / "execution_irsim.json").write_text(json.dumps(raw, indent=1, default=str))
    return 0


def timing(raw: dict, args: argparse.Namespace) -> int:
    """The Monte Carlo's run time: 1000 runs of the n = 60 plan, wall and CPU, five repetitions."""
    inst = next(i for name, i in instances() if name == "3.6.1 n=60")
    walks = plan_latency(inst, ALG).walks
    noise = NoiseModel(0.2, 0.01, 5.0)
    evaluate_robustness(inst, walks, noise, runs=50, seed=0)  # warm-up (imports, caches)
    times, cpu = [], []
    load0 = os.getloadavg()[0]
    for rep in range(5):
        t0, c0 = time.perf_counter(), time.process_time()
        evaluate_robustness(inst, walks, noise, runs=1000, seed=rep)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    load1 = os.getloadavg()[0]
    med = lambda x: sorted(x)[len(x) // 2]  # noqa: E731
    print(f"\nMonte Carlo run time: n = 60 plan ({len(walks)} robots), 1000 runs, speed_cv 0.2 with halts "
          "(rate 0.01, mean 5), five repetitions (target: wall < 5 s)\n")
    print("| measure | best (s) | median (s) | worst (s) | load average (1 min) | target met (wall, worst) |")
    print("|---|---|---|---|---|---|")
    print(f"| wall | {min(times):.2f} | {med(times):.2f} | {max(times):.2f} | {load0:.1f} -> {load1:.1f} | "
          f"{'yes' if max(times) < 5 else 'NO'} |")
    print(f"| CPU | {min(cpu):.2f} | {med(cpu):.2f} | {max(cpu):.2f} | | |")
    raw["mc_runtime_s"] = times
    raw["mc_cpu_s"] = cpu
    raw["mc_loadavg"] = [load0, load1]
    OUT.mkdir(parents=True, exist_ok=True)
    suffix = "_timing" if args.timing else ("_quick" if args.quick else "")
    (OUT / f"execution{suffix}.json").write_text(json.dumps(raw, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
