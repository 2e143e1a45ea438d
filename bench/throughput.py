"""Throughput: how fast can the patrol run and stay exact, with no false loss?

For 10 robots / 100 vertices and 20 robots / 200 vertices (3.6.1 instances, ``latency-walks``),
runs ``persmon demo`` as processes with a free-running clock at increasing speed-ups, then with
the lockstep clock at ``--speed max``, and prints per run: the clock's achieved speed-up (sim s
per wall s between its start and stop), max |observed - predicted| latency, false losses,
re-plans, "behind" episodes (the monitor saying the machine cannot keep up) and the largest lag.
No robot is killed, so every loss is false.

    .venv/bin/python bench/throughput.py                 # both sizes, free 200/1000/2000x + lockstep
    .venv/bin/python bench/throughput.py --quick         # 10 robots only, 5000 sim s
    .venv/bin/python bench/throughput.py --sizes 10 --speeds 1000 --duration 20000
    .venv/bin/python bench/throughput.py --fleets            # 50 and 100 robots, lockstep, in fleets

Each run also reports the processes it started, the CPU seconds they used (user + system of every
node, from the kernel's accounting of waited-for children) and the peak of their summed resident
memory (sampled from /proc every 0.5 wall s).  ``--per-process K [K ...]`` runs each size with K
robots per ``persmon-fleet`` process (``auto``: the demo's default, one fleet per core once the
robots exceed the cores; 1: one process per robot).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out" / "throughput"
BIN = Path(sys.executable).parent


def clock_speedup(log: Path, duration: float) -> float | None:
    """Sim s per wall s between the clock's 'starting' and 'reached stop_at' log lines."""
    stamps = {}
    for line in log.read_text().splitlines():
        m = re.match(r"\[\w+\] \[(\d+\.\d+)\]", line)
        if m and "starting" in line:
            stamps["start"] = float(m.group(1))
        if m and "reached stop_at" in line:
            stamps["stop"] = float(m.group(1))
    if len(stamps) < 2 or stamps["stop"] <= stamps["start"]:
        return None
    return duration / (stamps["stop"] - stamps["start"])


def _tree_rss_mb(root: int) -> float:
    """Summed resident memory (MB) of ``root`` and every process descended from it (from /proc)."""
    parent, rss = {}, {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            parent[int(d.name)] = int(stat[stat.rindex(")") + 2:].split()[1])
            rss[int(d.name)] = int(stat[stat.rindex(")") + 2:].split()[21]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            continue
    keep, frontier = {root}, [root]
    while frontier:
        kids = [p for p, q in parent.items() if q in frontier and p not in keep]
        keep.update(kids)
        frontier = kids
    return sum(rss.get(p, 0) for p in keep) / 1e6


def run(inst: Path, robots: int, speed: str, duration: float, out: Path, window: float,
        per_process: str = "auto") -> dict:
    from persmon_msgs_json import Plan
    from persmon_planner.instance import load_instance
    from persmon_planner.plans import evaluate_walk_plan

    args = [str(BIN / "persmon"), "demo", "--instance", str(inst), "--algorithm", "latency-walks",
            "--robots", str(robots), "--duration", str(duration), "--speed", speed, "--out", str(out),
            "--timeout", str(600), "--drain-timeout", "300", "--window", str(window)]
    if per_process != "auto":
        args += ["--robots-per-process", str(per_process)]
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import resource

    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    peak = 0.0
    try:
        while proc.poll() is None and time.monotonic() - t0 < 900:
            peak = max(peak, _tree_rss_mb(proc.pid))
            time.sleep(0.5)
        stdout, stderr = proc.communicate(timeout=max(1.0, 900 - (time.monotonic() - t0)))
    except subprocess.TimeoutExpired:
        proc.terminate()
        stdout, stderr = proc.communicate(timeout=120)
    wall = time.monotonic() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.CompletedProcess(args, proc.returncode, stdout, stderr)
    m = re.search(r"; (\d+) processes", stdout)
    row = {"robots": robots, "speed": speed, "per_process": per_process, "code": p.returncode, "wall_s": wall,
           "processes": int(m.group(1)) if m else None, "mem_mb": peak,
           "cpu_s": (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)}
    try:
        s = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        row["error"] = (p.stderr or p.stdout)[-300:]
        return row
    g = load_instance(inst)
    pred = evaluate_walk_plan(g, Plan.from_json(s["plans"][0]))["latency"]
    worst = 0.0
    for v in s["latency"]["vertices"]:
        o, q = v["maximum"], pred[str(v["vertex"])]
        worst = max(worst, float("inf") if o is None else abs(o - q))
    ev = [e["event"] for e in s["status"]]
    live = s.get("liveness") or {}
    row.update(achieved=clock_speedup(out / "logs" / "persmon_clock.log", duration), max_err=worst,
               lost=ev.count("robot_lost"), replans=ev.count("replan"), behind=live.get("behind_episodes"),
               max_lag=live.get("max_lag"), violations=len(s["latency"]["violations"]), visits=s["visits"])
    row["exact"] = worst < 1e-6 and row["lost"] == 0 and row["replans"] == 0 and p.returncode == 0
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", type=int, nargs="*", default=None, help="robot counts (vertices = 10 x robots)")
    ap.add_argument("--speeds", nargs="*", default=None, help="free-running speed-ups to try")
    ap.add_argument("--duration", type=float, default=None, help="sim s per run (default 20000; quick 5000)")
    ap.add_argument("--no-lockstep", action="store_true")
    ap.add_argument("--window", type=float, default=1000.0, help="lockstep: sim s the clock may run ahead")
    ap.add_argument("--per-process", nargs="*", default=["auto"],
                    help="robots per fleet process: integers, or 'auto' (the demo's default)")
    ap.add_argument("--fleets", action="store_true", help="50 and 100 robots (500, 1000 vertices), lockstep only")
    a = ap.parse_args()
    if a.fleets:
        a.sizes, a.speeds = a.sizes or [50, 100], a.speeds if a.speeds is not None else []
    sizes = a.sizes or ([10] if a.quick else [10, 20])
    speeds = a.speeds if a.speeds is not None else (["1000"] if a.quick else ["200", "1000", "2000"])
    duration = a.duration or (5000.0 if a.quick else 20000.0)
    OUT.mkdir(parents=True, exist_ok=True)
    from persmon_planner.instance import save_instance
    from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance

    rows = []
    load = os.getloadavg()
    print(f"# {datetime.now():%Y-%m-%d %H:%M}, {os.cpu_count()} cores, load average {load[0]:.1f} "
          f"(other processes share the machine); {duration:g} sim s per run, lockstep window {a.window:g} sim s",
          flush=True)
    print(f"{'robots':>6} {'n':>4} {'per proc':>8} {'procs':>5} {'clock':>9} {'achieved':>9} {'wall s':>7} "
          f"{'CPU s':>7} {'mem MB':>7} {'max|obs-pred|':>14} {'lost':>5} "
          f"{'replans':>8} {'behind':>7} {'max lag':>8} {'ok':>4} {'load':>5}", flush=True)
    for R in sizes:
        n = 10 * R
        inst = OUT / f"n{n}.json"
        # as `persmon generate latency --n N --seed 1`
        save_instance(draw_latency_constraints(random_knn_instance(n, seed=1), seed=1), inst)
        for sp, k in [(sp, k) for sp in speeds + ([] if a.no_lockstep else ["max"]) for k in a.per_process]:
            row = run(inst, R, sp, duration, OUT / f"r{R}_{sp}_k{k}", a.window, k)
            row["n"] = n
            rows.append(row)
            if "error" in row:
                print(f"{R:>6} {n:>4} {k:>8} {sp:>9} error: {row['error']}", flush=True)
                continue
            ach = f"{row['achieved']:.0f}x" if row["achieved"] else "-"
            print(f"{R:>6} {n:>4} {k:>8} {row['processes'] or '-':>5} {(sp + 'x') if sp != 'max' else 'lockstep':>9} "
                  f"{ach:>9} {row['wall_s']:>7.0f} {row['cpu_s']:>7.0f} {row['mem_mb']:>7.0f} "
                  f"{row['max_err']:>14.3g} {row['lost']:>5} {row['replans']:>8} {row['behind']:>7} "
                  f"{row['max_lag']:>8.0f} {'yes' if row['exact'] else 'NO':>4} {os.getloadavg()[0]:>5.1f}", flush=True)
    (OUT / "throughput.json").write_text(json.dumps(rows, indent=1) + "\n")
    for R in sizes:
        free = [r for r in rows if r["robots"] == R and r["speed"] != "max" and r.get("exact")]
        lock = [r for r in rows if r["robots"] == R and r["speed"] == "max" and "error" not in r]
        best = max((float(r["speed"]) for r in free), default=None)
        print(f"{R} robots: highest free-running speed exact with no false loss: "
              f"{f'{best:g}x' if best else 'none tried'}"
              + (f"; lockstep reached {lock[0]['achieved'] or 0:.0f}x, exact: {lock[0]['exact']}" if lock else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
