"""The field's baselines beside persmon's planners on patrolling_sim's maps (issue 20), built on
``persmon experiment`` (issue 21), sim engine.

Protocol (the peer's): the patrolling_sim maps in ``../shared/benchmarks/patrolling_sim_maps``
(grid, cumberland, DIAG_labs, example, 1r5, broughton, DIAG_floor1), 1, 2, 4, 6, 8 and 12 robots,
3 seeds, 3600 sim s, every reactive strategy beside ``latency-walks``, ``tsp-spacing`` and
``orienteering-greedy`` (r(v) = ``--graph-latency``, default 3600 s: a constraint planner that
needs more robots than the cell has fails, shown as ``-``); three settings: ideal communication,
``comm_loss`` 0.5, and one attrition at half time (1800 s, teams of 2 and more).

    python bench/baselines.py              # the full table (writes bench/out/baselines/)
    python bench/baselines.py --quick      # 3 maps, 2 team sizes, 1 seed

It prints, per setting, the mean over seeds of ``idleness.avg`` and ``idleness.max`` per map,
strategy and team size, then who wins where (the lowest mean, and its margin over the runner-up),
and the sweep's wall time.  Plots and the full tables: ``bench/out/baselines/report.md`` and its PNGs.
Re-running resumes (only missing cells run).
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
MAPS_DIR = ROOT.parent / "shared" / "benchmarks" / "patrolling_sim_maps"
MAPS = ["grid", "cumberland", "DIAG_labs", "example", "1r5", "broughton", "DIAG_floor1"]
REACTIVE = ["random", "cr", "hcr", "hpcc", "cgg", "msp", "gbs", "sebs", "cbls", "dtag", "dtap", "ahpa"]
WALKS = ["latency-walks", "tsp-spacing", "orienteering-greedy"]


def exe() -> list[str]:
    p = Path(sys.executable).parent / "persmon"
    return [str(p)] if p.exists() else [sys.executable, "-m", "persmon_planner.cli"]


def configs(args) -> list[dict]:
    maps = [m for m in (MAPS[:3] if args.quick else MAPS) if (MAPS_DIR / f"{m}.graph").is_file()]
    teams = [2, 6] if args.quick else [1, 2, 4, 6, 8, 12]
    seeds = [0] if args.quick else [0, 1, 2]
    common = {"maps": [str(MAPS_DIR / f"{m}.graph") for m in maps], "algorithms": REACTIVE + WALKS,
              "seeds": seeds, "duration": 3600, "graph_latency": args.graph_latency, "timeout": 300}
    return [{**common, "robots": teams, "comm_loss": [0.0, 0.5]},
            {**common, "robots": [t for t in teams if t >= 2], "attrition": [[1800]]}]


def setting(r: dict) -> str:
    if r["attrition"]:
        return f"attrition at {r['attrition']} s"
    return "comm_loss 0.5" if float(r["comm_loss"]) > 0 else "ideal communication"


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--graph-latency", type=float, default=3600.0)
    ap.add_argument("--out", default=str(HERE / "out" / ("baselines_quick" if "--quick" in argv else "baselines")))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    for k, cfg in enumerate(configs(args)):
        path = out / f"config{k}.yaml"
        path.write_text(json.dumps(cfg, indent=1))
        cmd = exe() + ["experiment", str(path), "--out", str(out)] + (["--jobs", str(args.jobs)] if args.jobs else [])
        code = subprocess.call(cmd)
        if code not in (0, 1):  # 1: some cells failed (a constraint planner short of robots): reported below
            return code
    wall = time.perf_counter() - t0
    with open(out / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    print_tables(rows, wall)
    return 0


def _f(x: str) -> float | None:
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def print_tables(rows: list[dict], wall: float) -> None:
    ok = [r for r in rows if r["status"] == "ok"]
    algs = REACTIVE + WALKS
    cell_s = sum(float(r["wall_s"]) for r in rows)
    print(f"\n{len(rows)} runs ({len(ok)} ok, {len(rows) - len(ok)} failed: constraint planners short of robots "
          f"or over the time limit); sweep wall time {wall:.0f} s here (this call; the runs' own time "
          f"{cell_s:.0f} s)\n")
    groups: dict[tuple, list[float]] = defaultdict(list)
    for r in ok:
        for m in ("idleness.avg", "idleness.max"):
            v = _f(r[m])
            if v is not None:
                groups[(setting(r), r["map"], int(r["robots"]), r["algorithm"], m)].append(v)
    mean = {k: sum(v) / len(v) for k, v in groups.items()}
    settings = sorted({k[0] for k in mean}, key=lambda s: (s != "ideal communication", s))
    maps = [m for m in MAPS if any(k[1] == m for k in mean)]
    for st in settings:
        for m in ("idleness.avg", "idleness.max"):
            print(f"### {m}, {st} (mean over seeds, sim s)\n")
            teams = sorted({k[2] for k in mean if k[0] == st})
            for mp in maps:
                print(f"**{mp}**\n\n| algorithm | " + " | ".join(f"{t}" for t in teams) + " |")
                print("|---|" + "---|" * len(teams))
                for a in algs:
                    vals = [mean.get((st, mp, t, a, m)) for t in teams]
                    if all(v is None for v in vals):
                        continue
                    print(f"| {a} | " + " | ".join("-" if v is None else f"{v:.0f}" for v in vals) + " |")
                print()
        print(f"### who wins, {st}: the lowest mean idleness.avg (and idleness.max), margin over the runner-up\n")
        teams = sorted({k[2] for k in mean if k[0] == st})
        print("| map | " + " | ".join(f"{t} robots" for t in teams) + " |")
        print("|---|" + "---|" * len(teams))
        for mp in maps:
            cells = []
            for t in teams:
                parts = []
                for m in ("idleness.avg", "idleness.max"):
                    cand = sorted((v, a) for (s_, mp_, t_, a, m_), v in mean.items()
                                  if s_ == st and mp_ == mp and t_ == t and m_ == m)
                    if not cand:
                        parts.append("-")
                    elif len(cand) == 1:
                        parts.append(cand[0][1])
                    else:
                        (v1, a1), (v2, _a2) = cand[0], cand[1]
                        parts.append(f"{a1} ({100 * (v2 - v1) / v2:.0f} %)")
                cells.append(" / ".join(parts))
            print(f"| {mp} | " + " | ".join(cells) + " |")
        print()


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
