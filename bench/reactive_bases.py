"""Every reactive strategy on persmon's robot nodes and each base (issue 20): ideal motion, the kinematic
``base_sim`` with noise, and ir-sim, as ``persmon demo`` processes.

    python bench/reactive_bases.py                    # 12 strategies x 3 bases, grid.graph, 4 robots, 1600 sim s
    python bench/reactive_bases.py --algorithms hcr,cr --bases ideal,irsim --duration 800
    python bench/reactive_bases.py --bases ideal --extra "--comm-loss 0.5 --attrition 800"   # lossy, one robot lost

Per run it prints the field's ``idleness.avg`` and ``idleness.max`` (summary.json), the visits, how long
each leg took against its edge's length (mean, min and max of the ratio, from visits.csv), whether a robot
was declared lost or stalled (and which), how many vertices were visited, and the run's wall time; a table
at the end, and
``bench/out/reactive_bases.csv``.  Ideal motion is exact (every ratio 1); the kinematic base draws each
traversal's time (``--speed-cv``, default 0.2); ir-sim adds turning, accelerating and the other robots.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import random
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
MAPS_DIR = ROOT.parent / "shared" / "benchmarks" / "patrolling_sim_maps"
sys.path[:0] = [str(ROOT / "src" / p) for p in ("persmon_planner", "persmon_msgs_json", "persmon_robot")]

from persmon_planner.instance import load_instance  # noqa: E402
from persmon_planner.strategies import REACTIVE_ALGORITHMS  # noqa: E402

BASES = {"ideal": [], "kinematic": ["--motion", "base", "--speed-cv", "{cv}"],
         "irsim": ["--motion", "base", "--engine", "irsim"]}


def leg_ratios(path: Path, inst) -> np.ndarray:
    """(time between a robot's consecutive arrivals) / (length of the edge between them), every robot."""
    L = inst.length_matrix
    by: dict[str, list[tuple[float, int]]] = {}
    with open(path) as fh:
        for r in csv.DictReader(fh):
            by.setdefault(r["robot"], []).append((float(r["arrive"]), inst.idx(r["vertex"])))
    out = []
    for seq in by.values():
        seq.sort()
        out += [(a1 - a0) / L[u, w] for (a0, u), (a1, w) in zip(seq, seq[1:]) if u != w and np.isfinite(L[u, w])]
    return np.array(out)


def _vertices(path: Path) -> list[str]:
    with open(path) as fh:
        return [r["vertex"] for r in csv.DictReader(fh)]


def run(alg: str, base: str, args, inst) -> dict:
    out = Path(tempfile.mkdtemp(prefix=f"persmon_rb_{alg}_{base}_"))
    cmd = [str(Path(sys.executable).parent / "persmon"), "demo", "--instance", str(args.map), "--algorithm", alg,
           "--robots", str(args.robots), "--duration", str(args.duration), "--speed", "max", "--no-viz",
           "--out", str(out), *[a.format(cv=args.speed_cv) for a in BASES[base]], *shlex.split(args.extra)]
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", str(random.randint(120, 200))))
    t0 = time.monotonic()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout, env=env)
    wall = time.monotonic() - t0
    row = {"algorithm": alg, "base": base, "exit": p.returncode, "wall_s": round(wall, 1)}
    if p.returncode != 0 or not (out / "summary.json").is_file():
        row["error"] = (p.stdout + p.stderr)[-300:].replace("\n", " ")
        return row
    s = json.loads((out / "summary.json").read_text())
    idl = s.get("idleness") or {}
    r = leg_ratios(out / "visits.csv", inst)
    bad = sorted({e["event"] for e in s.get("status", []) if e["event"] in ("robot_lost", "stalled")})
    lost = sorted({e.get("robot") for e in s.get("status", []) if e["event"] == "robot_lost"})
    row.update(visits=s["visits"], avg=idl.get("avg"), max=idl.get("max"),
               leg_mean=float(r.mean()) if r.size else None, leg_min=float(r.min()) if r.size else None,
               leg_max=float(r.max()) if r.size else None, events=",".join(bad) or "-", lost=lost, out=str(out),
               seen=len({v for v in _vertices(out / "visits.csv")}), n=inst.n)
    return row


def fmt(x, spec=".1f") -> str:
    return "-" if x is None else format(x, spec)


def legs(row: dict) -> str:
    return f"{fmt(row.get('leg_mean'), '.2f')} ({fmt(row.get('leg_min'), '.2f')}-{fmt(row.get('leg_max'), '.2f')})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", type=Path, default=MAPS_DIR / "grid.graph")
    ap.add_argument("--algorithms", default=",".join(REACTIVE_ALGORITHMS))
    ap.add_argument("--bases", default=",".join(BASES))
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--duration", type=float, default=1600.0)
    ap.add_argument("--speed-cv", type=float, default=0.2)
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--extra", default="", help="more persmon demo flags for every run, e.g. "
                    "\"--comm-loss 0.5 --attrition 800\"")
    ap.add_argument("--csv", type=Path, default=HERE / "out" / "reactive_bases.csv")
    args = ap.parse_args(argv)
    algs = [a for a in args.algorithms.split(",") if a]
    bases = [b for b in args.bases.split(",") if b]
    for b in bases:
        if b not in BASES:
            ap.error(f"--bases: {b!r} is not one of {', '.join(BASES)}")
    inst = load_instance(args.map)
    rows = []
    t0 = time.monotonic()
    for alg in algs:
        for base in bases:
            row = run(alg, base, args, inst)
            rows.append(row)
            print(f"[{len(rows)}/{len(algs) * len(bases)}] {alg:>6} {base:>9}: exit {row['exit']}, "
                  f"idleness avg {fmt(row.get('avg'))} max {fmt(row.get('max'))}, legs {legs(row)}, "
                  f"{row.get('events', '')} {row.get('lost', '')}, vertices seen {row.get('seen')}/{row.get('n')}, "
                  f"{row['wall_s']} wall s" + (f"  {row['error']}" if "error" in row else ""),
                  flush=True)
    print(f"\n{inst.name}, {args.robots} robots, {args.duration:g} sim s at --speed max; kinematic speed_cv "
          f"{args.speed_cv:g}; extra flags {args.extra or '-'}; {time.monotonic() - t0:.0f} wall s in all\n")
    print("| strategy | base | idleness avg | idleness max | legs / length: mean (min-max) | lost or stalled "
          "(robots lost) | vertices visited | wall s |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['algorithm']} | {r['base']} | {fmt(r.get('avg'))} | {fmt(r.get('max'))} | {legs(r)} | "
              f"{r.get('events', 'failed')} {r.get('lost') or ''} | {r.get('seen', '-')}/{r.get('n', '-')} | "
              f"{r['wall_s']} |")
    args.csv.parent.mkdir(parents=True, exist_ok=True)
    keys = sorted({k for r in rows for k in r})
    with open(args.csv, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    print(f"\nwrote {args.csv}")
    return 0 if all(r["exit"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
