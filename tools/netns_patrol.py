#!/usr/bin/env python3
"""The patrol across hosts: every robot in its own network namespace, cut one robot's link mid-run.

Needs root and ``ip`` (iproute2).  It creates, and removes at the end:

* a bridge ``<prefix>br`` in the root namespace with 10.231.0.1/24,
* per robot k a namespace ``<prefix>-r<k>`` and a veth pair ``<prefix>v<k>`` (root side, on the
  bridge) / ``<prefix>v<k>p`` (inside, 10.231.0.<10+k>/24).

DDS traffic stays on those addresses: each process gets a Fast DDS profile whose only transport
is UDPv4 whitelisted to its own 10.231.0.x address (no shared memory, which would bypass the
veth, and no loopback or host interface), and ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` lets
discovery multicast cross the bridge.  The nodes are the usual ones, unchanged: clock, planner and
monitor in the root namespace, ``persmon-robot`` started with ``ip netns exec``.

At ``--cut-at`` (sim s) the root side of robot ``--cut-robot``'s veth goes down; at
``--restore-at`` it comes back up.  The script then checks, from the monitor's summary: the robot
was declared lost (DDS liveliness lease) after the cut and the others were re-planned; their
latencies from the new plan's steady state to the restore meet that plan's prediction; after the
restore the robot is back and re-planned in; and every visit each robot published reached the
monitor (received == sent).  Exit code 0 when every check holds, 77 when namespaces are
unavailable (the message says why).

    sudo .venv/bin/python tools/netns_patrol.py --robots 3 --speed 100 --duration 2200 \\
        --cut-robot 2 --cut-at 200 --restore-at 1200 --replan-window 1 --out out/netns

(the defaults; about 30 wall s).  The loss comes a lease (2 wall s) after the cut, so at a higher
``--speed`` the windows in simulated time must grow with it.

``--kind markov`` (issue 23): a distributed Markov team (regions, token-passing local moves with chain search,
thesis 4.7) on a 4.9.1 instance (``random_stochastic_instance(--n, --seed)``); the links of ``--cut-robots``
(default: the last two) go down together at ``--cut-at`` for ``--cut-for`` wall s, then up.  Checks: every
visit each robot published reached the monitor (received == sent == rows in visits.csv), no move was applied
on one side only (the team's last agreed chains partition V, and every adopted move's partition does), and
the team objective the ring reached (the f of the chains agreed last).  ``--cut-robots none`` is the clean
run the test compares it with (within 5 %).

    sudo .venv/bin/python tools/netns_patrol.py --kind markov --robots 3 --speed 30 --duration 3600 \
        --cut-at 600 --cut-for 30 --out out/netns_markov
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SKIP = 77
PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>persmon_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>{addr}</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="persmon_netns" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>persmon_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


def sh(*cmd: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(list(cmd), capture_output=True, text=True, check=check)


def unavailable() -> str | None:
    """Why namespaces cannot be used here (None: they can)."""
    if os.geteuid() != 0:
        return "not root"
    if shutil.which("ip") is None:
        return "no 'ip' command (iproute2)"
    probe = f"pmprobe{os.getpid() % 10000}"
    r = sh("ip", "netns", "add", probe, check=False)
    if r.returncode != 0:
        return f"'ip netns add' failed: {r.stderr.strip()}"
    sh("ip", "netns", "del", probe, check=False)
    r = sh("ip", "link", "add", probe, "type", "bridge", check=False)
    if r.returncode != 0:
        return f"cannot create a bridge: {r.stderr.strip()}"
    sh("ip", "link", "del", probe, check=False)
    return None


class Net:
    """The bridge, namespaces and veth pairs (``setup``/``cleanup``)."""

    def __init__(self, prefix: str, robots: int, subnet: int = 231) -> None:
        self.prefix, self.robots, self.subnet = prefix, robots, int(subnet)
        self.bridge = f"{prefix}br"

    def ns(self, k: int) -> str:
        return f"{self.prefix}-r{k}"

    def veth(self, k: int) -> str:
        return f"{self.prefix}v{k}"

    def addr(self, k: int | None) -> str:
        return f"10.{self.subnet}.0.1" if k is None else f"10.{self.subnet}.0.{10 + k}"

    def setup(self) -> None:
        self.cleanup()
        sh("ip", "link", "add", self.bridge, "type", "bridge")
        sh("ip", "addr", "add", f"{self.addr(None)}/24", "dev", self.bridge)
        sh("ip", "link", "set", self.bridge, "up")
        for k in range(self.robots):
            ns, v = self.ns(k), self.veth(k)
            sh("ip", "netns", "add", ns)
            sh("ip", "link", "add", v, "type", "veth", "peer", "name", v + "p")
            sh("ip", "link", "set", v, "master", self.bridge)
            sh("ip", "link", "set", v, "up")
            sh("ip", "link", "set", v + "p", "netns", ns)
            sh("ip", "-n", ns, "addr", "add", f"{self.addr(k)}/24", "dev", v + "p")
            sh("ip", "-n", ns, "link", "set", v + "p", "up")
            sh("ip", "-n", ns, "link", "set", "lo", "up")

    def link(self, k: int, up: bool) -> None:
        sh("ip", "link", "set", self.veth(k), "up" if up else "down")

    def cleanup(self) -> None:
        for k in range(self.robots):
            sh("ip", "link", "del", self.veth(k), check=False)
            sh("ip", "netns", "del", self.ns(k), check=False)
        sh("ip", "link", "del", self.bridge, check=False)


def start(specs, net: Net, out: Path) -> list:
    """Every node as a process; robots inside their namespaces, each with its own DDS profile."""
    from persmon_planner.demo_processes import _own_group

    bindir = Path(sys.executable).parent
    (out / "logs").mkdir(parents=True, exist_ok=True)
    procs = []
    for s in specs:
        k = int(s.parameters["robot_id"]) if s.executable == "robot" else None
        prof = out / f"fastdds_{'root' if k is None else f'r{k}'}.xml"
        prof.write_text(PROFILE.format(addr=net.addr(k)))
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", FASTDDS_BUILTIN_TRANSPORTS="UDPv4",
                   FASTRTPS_DEFAULT_PROFILES_FILE=str(prof), FASTDDS_DEFAULT_PROFILES_FILE=str(prof))
        env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
        env.pop("ROS_STATIC_PEERS", None)
        cmd = [str(bindir / s.script)] + s.ros_args()
        if k is not None:  # `ip netns exec` keeps the environment
            cmd = ["ip", "netns", "exec", net.ns(k)] + cmd
        log = open(out / "logs" / f"{s.name}.log", "w")
        # a process group of its own (``ip netns exec`` execs the node), so demo.stop reaches it
        procs.append((s.name, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                               preexec_fn=_own_group)))
    return procs


def max_gaps(inst, rows, lo: float, hi: float) -> np.ndarray:
    """Per vertex, the largest gap between visits (any robot) that starts at or after ``lo`` and ends
    by ``hi`` (Definition 3.2.1 over a window); nan where there is none."""
    from persmon_planner.monitoring import LatencyTracker

    tr = LatencyTracker(inst.n)
    for v, a, d in rows:
        if a <= hi:
            tr.add(v, a, d)
    return tr.stats(hi, since=lo)["max"]


def check(out: Path, inst, cut_robot: int, cut_at: float, restore_at: float) -> list[tuple[str, bool, str]]:
    from persmon_msgs_json import Plan
    from persmon_planner.demo import read_visits
    from persmon_planner.latency.walks import expand
    from persmon_planner.plans import evaluate_walk_plan, plan_to_walks

    s = json.loads((out / "summary.json").read_text())
    st = s["status"]
    plans = [Plan.from_json(p) for p in s["plans"]]
    lost = [e for e in st if e["event"] == "robot_lost"]
    back = [e for e in st if e["event"] == "robot_back"]
    res = []
    res.append(("robot lost after the cut", [e["robot"] for e in lost] == [cut_robot] and
                cut_at <= lost[0]["time"] <= restore_at, f"lost: {[(e['robot'], e['time']) for e in lost]}"))
    others = sorted(set(r.robot for r in plans[0].robots) - {cut_robot})
    without = [p for p in plans if sorted(r.robot for r in p.robots) == others and p.plan_id > 0]
    summary = [(p.plan_id, [r.robot for r in p.robots], round(p.start_time, 1)) for p in plans]
    res.append(("re-planned for the rest", bool(without), f"plans: {summary}"))
    v, a, d = read_visits(out / "visits.csv", inst)
    rows = list(zip(v, a, d))
    if without:
        p1 = without[0]
        pred = evaluate_walk_plan(inst, p1)
        periods = [expand(inst, w).period for w in plan_to_walks(inst, p1).values()]
        steady = p1.start_time + float(inst.distance.max()) + max(periods)
        mx = max_gaps(inst, rows, steady, restore_at)
        predicted = np.array([pred["latency"][str(i)] for i in inst.ids], dtype=float)
        ok = bool(np.all(np.nan_to_num(mx, nan=np.inf) <= predicted + 1e-6)) if steady < restore_at else False
        top = np.nanmax(mx) if np.isfinite(mx).any() else None
        res.append(("latencies meet the new plan until the restore", ok,
                    f"window [{steady:g}, {restore_at:g}]: max observed {top}, plan {pred['max_latency']:g}"))
    res.append(("robot back after the restore", any(e["robot"] == cut_robot and e["time"] >= restore_at
                                                    for e in back), f"back: {[(e['robot'], e['time']) for e in back]}"))
    again = [p for p in plans if cut_robot in {r.robot for r in p.robots} and p.plan_id > 0]
    res.append(("re-planned in", bool(again) and again[-1].plan_id == plans[-1].plan_id,
                f"last plan {plans[-1].plan_id}: robots {[r.robot for r in plans[-1].robots]}"))
    rec = s.get("recovery") or {}
    if again and rec.get("steady_from") is not None and rec["steady_from"] < s["time"]:
        res.append(("latencies meet the last plan", rec.get("observed_max_latency") is not None and
                    abs(rec["observed_max_latency"] - rec["predicted_max_latency"]) < 1e-6,
                    f"observed {rec.get('observed_max_latency')}, predicted {rec.get('predicted_max_latency')}"))
    live = s["liveness"]["robots"]
    counts = {int(r): int(np.sum(np.array([row for row in _robots(out)]) == int(r))) for r in live}
    ok = all(x["received"] == x["sent"] == counts[int(r)] for r, x in live.items())
    res.append(("every visit published reached the monitor", ok,
                "; ".join(f"robot {r}: sent {x['sent']}, received {x['received']}, in visits.csv {counts[int(r)]}"
                          for r, x in live.items())))
    return res


def final_objective(s: dict, inst) -> tuple[float, dict]:
    """The f of the chains the team agreed last (of the last plan: its own f when no move was adopted after it)."""
    from persmon_msgs_json import Plan
    from persmon_planner.plans import plan_to_chains
    from persmon_planner.stochastic.api import MarkovPolicy, evaluate_markov

    last = Plan.from_json(s["plans"][-1])
    recs = [r for r in (s.get("distributed") or {}).get("objective", []) if r["time"] >= last.start_time]
    if recs:
        return float(recs[-1]["f"]), recs[-1]["partition"]
    f = evaluate_markov(inst, [MarkovPolicy(v, P) for v, P in plan_to_chains(inst, last).values()])
    return float(f["expected_reward"]), {str(r.robot): list(r.vertices) for r in last.robots}


def check_markov(out: Path, inst, cut: list[int], cut_at: float) -> tuple[list[tuple[str, bool, str]], float]:
    s = json.loads((out / "summary.json").read_text())
    res = []
    st = s["status"]
    lost = sorted({e["robot"] for e in st if e["event"] == "robot_lost"})
    if cut:
        res.append(("the cut robots lost, and only they", lost == sorted(cut), f"lost {lost}"))
        back = sorted({e["robot"] for e in st if e["event"] == "robot_back"})
        res.append(("the cut robots back after the restore", back == sorted(cut), f"back {back}"))
    else:
        res.append(("no robot lost (clean run)", not lost, f"lost {lost}"))
    live = s["liveness"]["robots"]
    rows = _robots(out)
    counts = {int(r): rows.count(int(r)) for r in live}
    ok = all(x["received"] == x["sent"] == counts[int(r)] for r, x in live.items())
    res.append(("every visit published reached the monitor", ok,
                "; ".join(f"robot {r}: sent {x['sent']}, received {x['received']}, in visits.csv {counts[int(r)]}"
                          for r, x in live.items())))
    everyone = sorted(str(v) for v in inst.ids)
    recs = (s.get("distributed") or {}).get("objective", [])
    bad = [r["time"] for r in recs if sorted(str(v) for vs in r["partition"].values() for v in vs) != everyone]
    f, part = final_objective(s, inst)
    whole = sorted(str(v) for vs in part.values() for v in vs) == everyone
    res.append(("no move applied on one side only", whole and not bad,
                f"{len(recs)} adopted moves, every partition of V: {not bad} (not at t={bad[:3]}); last: {whole}"))
    res.append(("the ring converged", bool((s.get("distributed") or {}).get("converged")),
                f"f = {f:.4f}, plans {[p['plan_id'] for p in s['plans']]}"))
    return res, f


def _robots(out: Path) -> list[int]:
    import csv

    with open(out / "visits.csv") as fh:
        return [int(r["robot"]) for r in csv.DictReader(fh)]


def _terminated(signum, frame) -> None:
    raise SystemExit(f"netns_patrol: {signal.Signals(signum).name}; stopping")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--algorithm", default="tsp-spacing")
    ap.add_argument("--speed", type=float, default=100.0)
    ap.add_argument("--duration", type=float, default=2200.0)
    ap.add_argument("--cut-robot", type=int, default=None, help="default: the last robot")
    ap.add_argument("--cut-at", type=float, default=200.0)
    ap.add_argument("--restore-at", type=float, default=1200.0)
    ap.add_argument("--prefix", default=f"pm{os.getpid() % 1000}", help="names of the links and namespaces")
    ap.add_argument("--out", default="out/netns")
    ap.add_argument("--replan-window", type=float, default=1.0, help="the monitor's replan_window (wall s)")
    ap.add_argument("--timeout", type=float, default=400.0, help="wall s")
    ap.add_argument("--kind", default="walks", choices=["walks", "markov"])
    ap.add_argument("--subnet", type=int, default=231, help="addresses 10.<subnet>.0.x (another run on the host "
                                                            "needs another subnet)")
    ap.add_argument("--cut-robots", default="", help="markov: robots whose links go down together (default: the "
                                                     "last two; 'none': a clean run)")
    ap.add_argument("--cut-for", type=float, default=30.0, help="markov: wall s the links stay down")
    ap.add_argument("--n", type=int, default=20, help="markov: vertices of the 4.9.1 instance")
    ap.add_argument("--seed", type=int, default=1, help="markov: seed of the instance")
    a = ap.parse_args(argv)
    why = unavailable()
    if why:
        print(f"netns_patrol: network namespaces unavailable here ({why}); skipping", flush=True)
        return SKIP
    from persmon_planner.demo_processes import _sim_time, stop, wait_caught_up, wait_ready
    from persmon_planner.instance import load_instance
    from persmon_planner.scenario import default_instance_path, patrol_nodes

    cut = a.robots - 1 if a.cut_robot is None else a.cut_robot
    out = Path(a.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if a.kind == "markov":
        return main_markov(a, out)
    for f in ("summary.json", "visits.csv", "planner_state.json"):  # a new run: no record or plan to resume
        (out / f).unlink(missing_ok=True)
    inst = load_instance(default_instance_path())
    specs = patrol_nodes(robots=a.robots, algorithm=a.algorithm, speed=a.speed, stop_at=a.duration,
                         output_dir=str(out), report_period=10.0,
                         monitor_params={"replan_window": a.replan_window}, viz=False)
    net = Net(a.prefix, a.robots, a.subnet)
    procs = []
    signal.signal(signal.SIGTERM, _terminated)  # a timeout's SIGTERM still stops the nodes and removes the links
    try:
        net.setup()
        print(f"netns_patrol: bridge {net.bridge} 10.231.0.1/24; robots in namespaces "
              f"{[net.ns(k) for k in range(a.robots)]} at 10.231.0.10..{9 + a.robots}", flush=True)
        procs = start([s for s in specs if s.executable != "clock"], net, out)
        if not wait_ready(out, specs, timeout=min(180.0, a.timeout)):
            print(f"netns_patrol: nodes did not come up across the namespaces (see {out / 'logs'})", flush=True)
            return 1
        procs += start([s for s in specs if s.executable == "clock"], net, out)
        clock = procs[-1][1]
        t0, state = time.monotonic(), "connected"
        while clock.poll() is None and time.monotonic() - t0 < a.timeout:
            t = _sim_time(out)
            if state == "connected" and t >= a.cut_at:
                net.link(cut, False)
                state = "cut"
                print(f"netns_patrol: t~{t:g}: link of robot {cut} down", flush=True)
            elif state == "cut" and t >= a.restore_at:
                net.link(cut, True)
                state = "restored"
                print(f"netns_patrol: t~{t:g}: link of robot {cut} up", flush=True)
            time.sleep(0.2)
        if clock.poll() is None:
            print("netns_patrol: timed out", flush=True)
            return 1
        wait_caught_up(out, a.duration, timeout=30.0)
    finally:
        stop(procs)
        net.cleanup()
    results = check(out, inst, cut, a.cut_at, a.restore_at)
    for name, ok, detail in results:
        print(f"{'ok  ' if ok else 'FAIL'} {name}: {detail}", flush=True)
    return 0 if all(ok for _, ok, _ in results) else 1


def main_markov(a, out: Path) -> int:
    from persmon_planner.demo_processes import _sim_time, stop, wait_caught_up, wait_ready
    from persmon_planner.instance import save_instance
    from persmon_planner.instance.generate import random_stochastic_instance
    from persmon_planner.scenario import patrol_nodes

    cut = ([] if a.cut_robots == "none" else [int(x) for x in a.cut_robots.split(",")] if a.cut_robots
           else [a.robots - 2, a.robots - 1])
    for f in ("summary.json", "visits.csv", "planner_state.json"):
        (out / f).unlink(missing_ok=True)
    inst = random_stochastic_instance(a.n, seed=a.seed)
    path = out / "instance.json"
    save_instance(inst, path)
    specs = patrol_nodes(robots=a.robots, instance=str(path), kind="markov", algorithm="regions", speed=a.speed,
                         stop_at=a.duration, output_dir=str(out), report_period=a.duration / 20, distributed=True,
                         chain_search=True, monitor_params={"replan_window": a.replan_window}, viz=False)
    net = Net(a.prefix, a.robots, a.subnet)
    procs = []
    signal.signal(signal.SIGTERM, _terminated)
    try:
        net.setup()
        procs = start([s for s in specs if s.executable != "clock"], net, out)
        if not wait_ready(out, specs, timeout=min(180.0, a.timeout)):
            print(f"netns_patrol: nodes did not come up across the namespaces (see {out / 'logs'})", flush=True)
            return 1
        procs += start([s for s in specs if s.executable == "clock"], net, out)
        clock = procs[-1][1]
        t0, state, down_wall = time.monotonic(), "connected", 0.0
        while clock.poll() is None and time.monotonic() - t0 < a.timeout:
            t = _sim_time(out)
            if cut and state == "connected" and t >= a.cut_at:
                for k in cut:
                    net.link(k, False)
                state, down_wall = "cut", time.monotonic()
                print(f"netns_patrol: t~{t:g}: links of robots {cut} down", flush=True)
            elif state == "cut" and time.monotonic() - down_wall >= a.cut_for:
                for k in cut:
                    net.link(k, True)
                state = "restored"
                print(f"netns_patrol: t~{t:g}: links of robots {cut} up after {a.cut_for:g} wall s", flush=True)
            time.sleep(0.2)
        if clock.poll() is None:
            print("netns_patrol: timed out", flush=True)
            return 1
        wait_caught_up(out, a.duration, timeout=30.0)
    finally:
        stop(procs)
        net.cleanup()
    results, f = check_markov(out, inst, cut, a.cut_at)
    for name, ok, detail in results:
        print(f"{'ok  ' if ok else 'FAIL'} {name}: {detail}", flush=True)
    print(f"netns_patrol: team objective f = {f:.6f}", flush=True)
    (out / "netns_markov.json").write_text(json.dumps({"cut": cut, "f": f, "checks": results}, indent=1) + "\n")
    return 0 if all(ok for _, ok, _ in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
