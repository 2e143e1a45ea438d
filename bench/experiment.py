"""Time per run of each ``persmon experiment`` engine for walk, Markov and reactive cells (issue 21).

    python bench/experiment.py          # sim engine: every kind; ros engine: one cell of each kind
    python bench/experiment.py --no-ros # sim only

Cells: cumberland (patrolling_sim, r(v) = 3600 for the walk planner) with ``tsp-spacing`` walks
(ideal and base motion with speed_cv 0.2) and ``hcr`` (the issue's target: 12 robots, 1800 sim s,
under 1 s); Markov ``regions`` on the shipped instance (cumberland has no event data).  The ros
engine runs the same cells with 4 robots and 600 sim s (each is a ``persmon demo``: start-up and
shut-down of its processes dominate).  Wall times here, on the shared 2-core machine, are printed
with the machine's load average.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
MAPS = HERE.parent.parent / "shared" / "benchmarks" / "patrolling_sim_maps"
sys.path[:0] = [str(HERE.parent / "src" / p) for p in ("persmon_planner", "persmon_robot", "persmon_msgs_json")]


def cells(robots: int, duration: float) -> list[tuple[str, dict]]:
    from persmon_planner.scenario import default_instance_path

    cum = str(MAPS / "cumberland.graph")
    return [
        ("walks tsp-spacing (ideal)", {"maps": cum, "graph_latency": 3600, "algorithms": "tsp-spacing"}),
        ("walks tsp-spacing (base, cv 0.2)", {"maps": cum, "graph_latency": 3600, "algorithms": "tsp-spacing",
                                              "motion": "base", "speed_cv": 0.2}),
        ("markov regions (shipped instance)", {"maps": str(default_instance_path()), "algorithms": "regions"}),
        ("reactive hcr", {"maps": cum, "algorithms": "hcr"}),
        ("reactive dtap (auctions)", {"maps": cum, "algorithms": "dtap"}),
    ]


def run(engine: str, robots: int, duration: float, reps: int, out: Path) -> list[tuple[str, float, str]]:
    from persmon_planner.experiment.config import parse_config
    from persmon_planner.experiment.runner import run_one

    res = []
    for name, doc in cells(robots, duration):
        (cell,) = parse_config({**doc, "robots": robots, "duration": duration}).cells()
        walls, status = [], ""
        for _ in range(reps):
            t0 = time.perf_counter()
            r = run_one(cell.params, engine, workdir=str(out / "work"))
            walls.append(time.perf_counter() - t0)
            status = r["row"]["status"] + (f" ({r['row']['reason'][:60]})" if r["row"]["reason"] else "")
        res.append((name, min(walls), status))
    return res


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-ros", action="store_true")
    ap.add_argument("--reps", type=int, default=3, help="sim runs per cell (the fastest counts)")
    args = ap.parse_args(argv)
    out = HERE / "out" / "experiment_bench"
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores\n")
    print("| engine | cell | robots | sim s | wall s per run | status |\n|---|---|---|---|---|---|")
    for name, w, st in run("sim", 12, 1800.0, args.reps, out):
        print(f"| sim | {name} | 12 | 1800 | {w:.3f} | {st} |", flush=True)
    if not args.no_ros:
        os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
        for name, w, st in run("ros", 4, 600.0, 1, out):
            print(f"| ros | {name} | 4 | 600 | {w:.1f} | {st} |", flush=True)
        for name, w, st in run("sim", 4, 600.0, args.reps, out):
            print(f"| sim | {name} | 4 | 600 | {w:.3f} | {st} |", flush=True)
    print(f"\nload average {os.getloadavg()[0]:.1f} after")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
