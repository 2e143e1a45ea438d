"""Soak: the default patrol for 10^6 simulated seconds on the lockstep clock (not CI).

Starts the usual nodes as processes (``persmon_planner.scenario.patrol_nodes``, clock ``pace``
lockstep at ``speed`` 0 = as fast as the nodes keep up), samples the resident memory (VmRSS) of
every process when the monitor's time passes each checkpoint (10^4, 10^5, 10^6 s by default),
and at the end compares the monitor's observed maximum latency of every vertex with the exact
evaluation of the plan.  Prints one table; writes bench/out/soak/soak.json.

    .venv/bin/python bench/soak.py                        # 10^6 sim s
    .venv/bin/python bench/soak.py --duration 100000      # checkpoints 10^4, 10^5
    .venv/bin/python bench/soak.py --chaos                # 10^5 sim s, a node SIGKILLed every 1,000-3,000 sim s

``--chaos`` (tools/chaos.py, docs/reliability.md): 4 robots, a random planner, monitor, world or robot killed
and respawned every 1,000-3,000 sim s; the table counts the kills and checks every published visit is in
visits.csv once and the latency table equals a recomputation from them.  Writes bench/out/soak/chaos.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out" / "soak"


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1e6)
    ap.add_argument("--window", type=float, default=1000.0, help="lockstep window, sim s")
    ap.add_argument("--report-period", type=float, default=1000.0, help="monitor report period, sim s")
    ap.add_argument("--timeout", type=float, default=3600.0, help="wall s")
    ap.add_argument("--chaos", action="store_true", help="chaos mode (default duration 10^5 sim s)")
    ap.add_argument("--speed", type=float, default=300.0, help="chaos: the lockstep clock's top speed")
    ap.add_argument("--seed", type=int, default=1, help="chaos: seed of the kills")
    a = ap.parse_args()
    if a.chaos:
        return chaos(a)
    from persmon_msgs_json import Plan
    from persmon_planner.demo_processes import _sim_time, launch, stop, wait_caught_up, wait_ready
    from persmon_planner.instance import load_instance
    from persmon_planner.latency.planners import plan_latency
    from persmon_planner.plans import evaluate_walk_plan
    from persmon_planner.scenario import default_instance_path, patrol_nodes

    inst = load_instance(default_instance_path())
    robots = plan_latency(inst, "orienteering-greedy").robots
    checkpoints = [c for c in (1e4, 1e5, 1e6) if c <= a.duration] or [a.duration]
    OUT.mkdir(parents=True, exist_ok=True)
    for f in ("summary.json", "visits.csv", "planner_state.json"):  # a new run: no record or plan to resume
        (OUT / f).unlink(missing_ok=True)
    specs = patrol_nodes(robots=robots, algorithm="orienteering-greedy", speed=0.0, stop_at=a.duration,
                         output_dir=str(OUT), report_period=a.report_period, pace="lockstep", window=a.window,
                         viz=False)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    load = os.getloadavg()[0]
    print(f"# soak: default patrol, {robots} robots, {a.duration:g} sim s, lockstep (window {a.window:g}); "
          f"{os.cpu_count()} cores, load average {load:.1f}", flush=True)
    procs = launch([s for s in specs if s.executable != "clock"], OUT)
    mem: dict[str, dict[str, float | None]] = {}
    walls: dict[str, float] = {}
    code = 0
    try:
        if not wait_ready(OUT, specs, timeout=180.0):
            print("soak: nodes did not come up", file=sys.stderr)
            return 1
        procs += launch([s for s in specs if s.executable == "clock"], OUT)
        clock = procs[-1][1]
        t0 = time.monotonic()
        pending = list(checkpoints)
        while clock.poll() is None and time.monotonic() - t0 < a.timeout:
            t = _sim_time(OUT)
            while pending and t >= pending[0]:
                c = pending.pop(0)
                mem[f"{c:g}"] = {name: rss_mb(p.pid) for name, p in procs}
                walls[f"{c:g}"] = time.monotonic() - t0
                print(f"t={t:g} (checkpoint {c:g}) after {walls[f'{c:g}']:.0f} wall s: " + ", ".join(
                    f"{n.replace('persmon_', '')} {m:.0f} MB" for n, m in mem[f"{c:g}"].items() if m), flush=True)
            time.sleep(0.5)
        if clock.poll() is None:
            print("soak: timed out", file=sys.stderr)
            code = 1
        elif not wait_caught_up(OUT, a.duration, timeout=60.0):
            print("soak: the monitor did not catch up within 60 s", file=sys.stderr)
        for c in pending:  # the last checkpoint is reached when the clock stops
            mem[f"{c:g}"] = {name: rss_mb(p.pid) for name, p in procs}
            walls[f"{c:g}"] = time.monotonic() - t0
    finally:
        stop(procs)
    s = json.loads((OUT / "summary.json").read_text())
    pred = evaluate_walk_plan(inst, Plan.from_json(s["plans"][0]))["latency"]
    worst = max(abs(v["maximum"] - pred[str(v["vertex"])]) if v["maximum"] is not None else float("inf")
                for v in s["latency"]["vertices"])
    ev = [e["event"] for e in s["status"]]
    names = [n for n, _ in procs]
    print(f"\n{'process':>16} " + " ".join(f"{'RSS MB @' + c:>14}" for c in mem) + f" {'growth':>8}")
    for n in names:
        vals = [mem[c].get(n) for c in mem]
        grow = (f"{100 * (vals[-1] / vals[0] - 1):+.0f} %" if vals and vals[0] and vals[-1] else "-")
        print(f"{n:>16} " + " ".join(f"{(f'{v:.1f}' if v else '-'):>14}" for v in vals) + f" {grow:>8}")
    total = walls.get(f"{checkpoints[-1]:g}", 0.0)
    print(f"\nmonitor: {s['visits']} visits to t={s['time']:g}; max |observed - exact| = {worst:.3g}; "
          f"losses {ev.count('robot_lost')}, re-plans {ev.count('replan')}; {a.duration / max(total, 1e-9):.0f}x "
          f"over {total:.0f} wall s; load average at the end {os.getloadavg()[0]:.1f}")
    (OUT / "soak.json").write_text(json.dumps({"memory_mb": mem, "wall_s": walls, "max_error": worst,
                                               "losses": ev.count("robot_lost"), "replans": ev.count("replan"),
                                               "visits": s["visits"], "load": load,
                                               "load_end": os.getloadavg()[0]}, indent=1) + "\n")
    return code


def chaos(a) -> int:
    import importlib.util
    from collections import Counter

    path = Path(__file__).resolve().parents[1] / "tools" / "chaos.py"
    spec = importlib.util.spec_from_file_location("chaos_tool", path)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    duration = a.duration if a.duration != 1e6 else 1e5
    load = os.getloadavg()[0]
    print(f"# soak --chaos: 4 robots, {duration:g} sim s, lockstep up to {a.speed:g}x, a kill every 1000-3000 sim s "
          f"(seed {a.seed}); {os.cpu_count()} cores, load average {load:.1f}", flush=True)
    res = tool.run_chaos(OUT / "chaos", duration=duration, robots=4, speed=a.speed, seed=a.seed, timeout=a.timeout,
                         quiet=True)
    kinds = Counter(k["node"].replace("persmon_", "").split("_")[0] for k in res["kills"])
    gaps = [b["time"] - x["time"] for x, b in zip(res["kills"], res["kills"][1:])]
    print(f"\n{'kills':>6} {'planner':>8} {'monitor':>8} {'world':>6} {'robot':>6} {'restarts':>9} {'published':>10} "
          f"{'distinct':>9} {'in csv':>7} {'missing':>8} {'extra':>6} {'twice':>6} {'latency':>8} {'plans':>6} "
          f"{'wall s':>7} {'x':>5}")
    print(f"{len(res['kills']):>6} {kinds['planner']:>8} {kinds['monitor']:>8} {kinds['world']:>6} "
          f"{kinds['robot']:>6} {len(res['restarts']):>9} {res['published']:>10} {res['distinct']:>9} "
          f"{res['recorded']:>7} {res['missing']:>8} {res['extra']:>6} {res['twice']:>6} "
          f"{'equal' if not res['latency_mismatch'] else 'DIFFER':>8} {len(res['plans']):>6} {res['wall']:>7.0f} "
          f"{duration / max(res['wall'], 1e-9):>5.0f}")
    print(f"kill spacing {min(gaps, default=0):.0f}..{max(gaps, default=0):.0f} sim s; replay: "
          f"{(res['record'] or {}).get('replayed_visits')} visits replayed to the last monitor, "
          f"{(res['record'] or {}).get('duplicates_dropped')} repeats dropped; load average at the end "
          f"{os.getloadavg()[0]:.1f}")
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "chaos.json").write_text(json.dumps({**res, "load": load}, indent=1, default=str) + "\n")
    return 0 if res["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
