#!/usr/bin/env python3
"""The patrol across hosts: every robot in its own network namespace, cut one robot's link mid-run.

Needs root and ``ip`` (iproute2).  It creates, and removes at the end:

* a bridge ``<prefix>br`` in the root namespace with 10.231.X.1/24 (X the first 10.231.X.0/24 no interface
  holds yet, chosen under a file lock: two runs at once, e.g. two test sessions, must not share a subnet,
  or each one's root nodes talk to the other's bridge; X = 0 on a machine with no other run),
* per robot k a namespace ``<prefix>-r<k>`` and a veth pair ``<prefix>v<k>`` (root side, on the
  bridge) / ``<prefix>v<k>p`` (inside, 10.231.X.<10+k>/24).

DDS traffic stays on those addresses: each process gets a Fast DDS profile whose only transport
is UDPv4 whitelisted to its own 10.231.X.x address (no shared memory, which would bypass the
veth, and no loopback or host interface), and ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` lets
discovery multicast cross the bridge.  The nodes are the usual ones, unchanged: clock, planner and
monitor in the root namespace, ``persmon-robot`` started with ``ip netns exec``.

At ``--cut-at`` (sim s) the root side of robot ``--cut-robot``'s veth goes down; at
``--restore-at`` it comes back up.  The script then checks, from the monitor's summary: the robot
was declared lost (DDS liveliness lease) after the cut and the others were re-planned; their
latencies from the new plan's steady state to the restore meet that plan's prediction; after the
restore the robot is back and re-planned in; and every visit each robot published reached the
monitor (each once in visits.csv, as many as sent; the monitor's received count may be larger by
the repeats of a replay).  Exit code 0 when every check holds, 77 when namespaces are
unavailable (the message says why).

    sudo .venv/bin/python tools/netns_patrol.py --robots 3 --speed 100 --duration 2200 \\
        --cut-robot 2 --cut-at 200 --restore-at 1200 --replan-window 1 --out out/netns

(the defaults; about 30 wall s).  The loss comes a lease (2 wall s) after the cut, so at a higher
``--speed`` the windows in simulated time must grow with it.

``--scenario partition`` (or ``--kind markov``; issue 23): a distributed Markov team (``distributed:=true``,
token passing, thesis 4.7, Algorithm 6; local moves only unless ``--chain-search``) of ``--robots``
(default 4) on the shipped instance (or, with ``--n``, on ``random_stochastic_instance(--n,
--instance-seed)``, 4.9.1's construction).  While the token circulates (at sim t >= ``--cut-at``, with the
ring not converged; the robots start it when they get the plan, before the clock runs) the links of the
``--cut-robots`` (default the last two) go down *at once* for ``--cut-for`` *wall* s (default 30: DDS's
leases are wall time), then come back.  Each robot writes its agent's team view after every change (robot
parameter ``agent_log``).  Checks: every visit each robot published reached the monitor (sent == rows in
visits.csv <= received); both sides of every adopted move hold the same chains (per generation, robot and
version, every robot's log names one chain; a move k committed is applied by r in the same generation);
the ring converged after the restore (every robot, the last generation) on identical views that partition
V; and its team objective f is within ``--tolerance`` (5 %) of a clean run's with the same seeds
(``--clean``: run first without the cut, stopped at convergence; ``--cut-robots none``: the clean run only).

    sudo .venv/bin/python tools/netns_patrol.py --scenario partition --clean --out out/netns-partition
"""

from __future__ import annotations

import argparse
import functools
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

    def __init__(self, prefix: str, robots: int, subnet: int | None = None) -> None:
        self.prefix, self.robots, self.want = prefix, robots, subnet
        self.bridge = f"{prefix}br"

    def ns(self, k: int) -> str:
        return f"{self.prefix}-r{k}"

    def veth(self, k: int) -> str:
        return f"{self.prefix}v{k}"

    subnet = 0  # X of 10.231.X.0/24, chosen by setup

    def addr(self, k: int | None) -> str:
        return f"10.231.{self.subnet}.1" if k is None else f"10.231.{self.subnet}.{10 + k}"

    @staticmethod
    def _taken() -> set[int]:
        """The X of every 10.231.X.* address in the root namespace and in every namespace."""
        import re

        out = sh("ip", "-o", "addr", "show", check=False).stdout
        for ns in sh("ip", "netns", "list", check=False).stdout.split():
            if not ns.startswith("("):
                out += sh("ip", "-n", ns, "-o", "addr", "show", check=False).stdout
        return {int(m) for m in re.findall(r"inet 10\.231\.(\d+)\.", out)}

    def setup(self) -> None:
        import fcntl

        self.cleanup()
        with open("/tmp/persmon-netns.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # choose and take the subnet in one step
            free = sorted(set(range(256)) - self._taken())
            if self.want is not None and self.want not in free:
                raise SystemExit(f"netns_patrol: --subnet {self.want}: 10.231.{self.want}.0/24 is in use")
            if not free:
                raise SystemExit("netns_patrol: every 10.231.X.0/24 is in use")
            self.subnet = free[0] if self.want is None else self.want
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
                                               preexec_fn=functools.partial(_own_group, os.getpid()))))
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
    res.append(visits_reached(out))
    return res


def _robots(out: Path) -> list[int]:
    import csv

    with open(out / "visits.csv") as fh:
        return [int(r["robot"]) for r in csv.DictReader(fh)]


# ---------------------------------------------------------------------------------------------- partition
def read_agent_logs(out: Path) -> dict[int, list[dict]]:
    """Every robot's ``agent_log`` lines (robot parameter), by robot id."""
    logs: dict[int, list[dict]] = {}
    for f in sorted(out.glob("agent_r*.jsonl")):
        rows = []
        for line in f.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                pass  # a line cut short by the stop
        if rows:
            logs[int(rows[0]["robot"])] = rows
    return logs


def ring_state(out: Path) -> dict:
    """Progress of the ring from the robots' logs: moves adopted, newest generation, who converged in it."""
    logs = read_agent_logs(out)
    gen = max((r["gen"] for rows in logs.values() for r in rows), default=0)
    moves = sum(len(r["moves"]) for rows in logs.values() for r in rows)
    last = {k: rows[-1] for k, rows in logs.items()}
    return {"logs": logs, "gen": gen, "moves": moves, "t": max((r["t"] for r in last.values()), default=0.0),
            "converged": sorted(k for k, r in last.items() if r["converged"] and r["gen"] == gen)}


def check_ring(inst, logs: dict[int, list[dict]], robots: list[int], restore_t: float | None
               ) -> tuple[list[tuple[str, bool, str]], float | None]:
    """The chains both sides of every adopted move hold, and the converged end state (see the module doc)."""
    from persmon_planner.stochastic.api import MarkovPolicy, evaluate_markov

    res = []
    # one chain per (generation, robot, version) in every robot's log
    named: dict[tuple[int, int, int], tuple[list, np.ndarray, int]] = {}
    clash = []
    for me, rows in logs.items():
        for row in rows:
            for rid, e in row["team"].items():
                key = (row["gen"], int(rid), int(e["v"]))
                m = np.asarray(e["matrix"], dtype=float)
                if key not in named:
                    named[key] = (list(e["vertices"]), m, me)
                else:
                    vs, m0, who = named[key]
                    if vs != list(e["vertices"]) or m0.shape != m.shape or not np.allclose(m0, m, atol=1e-12):
                        clash.append(f"gen {key[0]} robot {key[1]} v{key[2]}: robot {who} and robot {me} differ")
    res.append(("every (generation, robot, version) names one chain in every robot's log", not clash,
                f"{len(named)} distinct entries compared" + (f"; {clash[:3]}" if clash else "")))
    # each move k committed, r applied (same pid, hence generation); r's record only after k's
    moves: dict[str, dict[str, dict]] = {}
    for me, rows in logs.items():
        for row in rows:
            for mv in row["moves"]:
                moves.setdefault(str(mv["pid"]), {})[mv["role"]] = {**mv, "holder": me, "gen": row["gen"]}
    one_sided = [pid for pid, sides in moves.items() if set(sides) != {"r", "k"}]
    res.append(("no move applied on one side only", bool(moves) and not one_sided,
                f"{len(moves)} adopted moves, both sides: {len(moves) - len(one_sided)}"
                + (f"; one side only: {[(p, sorted(moves[p])) for p in one_sided[:5]]}" if one_sided else "")))
    # the end: every robot in the last generation, converged after the restore, on one view partitioning V
    gen = max(row["gen"] for rows in logs.values() for row in rows)
    last = {k: rows[-1] for k, rows in logs.items()}
    views = {k: {rid: (e["v"], e["vertices"]) for rid, e in r["team"].items()} for k, r in last.items()}
    conv = [k for k, r in last.items() if r["gen"] == gen and r["converged"] and
            (restore_t is None or r["t"] >= restore_t)]
    same = len({json.dumps(v, sort_keys=True) for v in views.values()}) == 1
    team = last[robots[0]]["team"]
    covered = sorted(v for e in team.values() for v in e["vertices"])
    ok = sorted(conv) == sorted(robots) and sorted(logs) == sorted(robots) and same and covered == list(range(inst.n))
    res.append(("the ring converged " + ("after the restore" if restore_t is not None else "") +
                " on one view that partitions V", ok,
                f"generation {gen}; converged: {sorted(conv)} of {sorted(robots)} at t = "
                f"{[round(last[k]['t'], 1) for k in sorted(last)]}; views identical: {same}; "
                f"vertices covered {len(covered)} of {inst.n}"))
    f = None
    if ok:
        pols = [MarkovPolicy(list(team[str(r)]["vertices"]), np.asarray(team[str(r)]["matrix"])) for r in
                sorted(int(x) for x in team)]
        f = float(evaluate_markov(inst, pols)["expected_reward"])
    return res, f


def run_partition(a, inst, out: Path, cut: list[int], clean: bool) -> tuple[int, dict]:
    """One distributed Markov run; ``clean``: no cut, and it stops once the ring has converged."""
    from persmon_planner.demo_processes import _sim_time, fresh_run, stop, wait_caught_up, wait_ready
    from persmon_planner.scenario import patrol_nodes

    out.mkdir(parents=True, exist_ok=True)
    fresh_run(out, ("agent_r*.jsonl",))  # an attempt again in the same directory resumes nothing of the last
    rp = {k: {"agent_log": str(out / f"agent_r{k}.jsonl")} for k in range(a.robots)}
    specs = patrol_nodes(robots=a.robots, instance=a.instance, kind="markov", algorithm="regions", speed=a.speed,
                         stop_at=a.duration,
                         seed=a.seed, output_dir=str(out), report_period=10.0, distributed=True,
                         chain_search=a.chain_search, robot_params=rp, viz=False,
                         monitor_params={"replan": not a.no_replan})
    net = Net(a.prefix, a.robots, a.subnet)
    procs: list = []
    info: dict = {"cut_t": None, "restore_t": None, "converged_t": None}
    try:
        net.setup()
        # the clock with the others: it starts time once it hears every node, about when the robots get the
        # plan and start the ring, so the ring has little frozen time to converge in before the cut can come
        # (the robots hold their visits until their readers are matched)
        procs = start([s for s in specs if s.executable != "clock"], net, out)
        procs += start([s for s in specs if s.executable == "clock"], net, out)
        clock = procs[-1][1]
        if not wait_ready(out, specs, timeout=min(180.0, a.timeout)):
            print(f"netns_patrol: nodes did not come up across the namespaces (see {out / 'logs'})", flush=True)
            return 1, info
        t0, state, cut_wall = time.monotonic(), "connected", 0.0
        while clock.poll() is None and time.monotonic() - t0 < a.timeout:
            t = _sim_time(out)
            rs = ring_state(out) if state == "connected" else {}  # (the logs are read only until the cut)
            if clean and state == "connected" and len(rs["converged"]) == a.robots and rs["moves"] > 0:
                info["converged_t"] = rs["t"]
                print(f"netns_patrol: clean run: t~{t:g}: the ring converged ({rs['moves']} move records)",
                      flush=True)
                time.sleep(1.0)  # the last log lines
                return 0, info
            if not clean and state == "connected" and t >= a.cut_at:  # (t > 0: the clock runs, it heard all)
                if rs["converged"]:
                    print(f"netns_patrol: the ring converged before the cut (t~{t:g}): nothing circulates",
                          flush=True)
                    return 2, info
                for k in cut:
                    net.link(k, False)
                state, cut_wall, info["cut_t"] = "cut", time.monotonic(), t
                print(f"netns_patrol: t~{t:g}: links of robots {cut} down (token circulating: "
                      f"{rs['moves']} move records, generation {rs['gen']})", flush=True)
            elif state == "cut" and time.monotonic() - cut_wall >= a.cut_for:
                for k in cut:
                    net.link(k, True)
                state, info["restore_t"] = "restored", t
                print(f"netns_patrol: t~{t:g}: links of robots {cut} up after {a.cut_for:g} wall s", flush=True)
            time.sleep(0.05 if state == "connected" else 0.2)  # (the cut must come before the ring converges)
        if clock.poll() is None:
            print("netns_patrol: timed out", flush=True)
            return 1, info
        if state != "restored":
            print(f"netns_patrol: the run ended before the restore (state {state}); raise --duration", flush=True)
            return 1, info
        wait_caught_up(out, a.duration, timeout=30.0)
        time.sleep(0.5)
    finally:
        stop(procs)
        net.cleanup()
    return 0, info


def visits_reached(out: Path) -> tuple[str, bool, str]:
    s = json.loads((out / "summary.json").read_text())
    live = s["liveness"]["robots"]
    rows = np.array(_robots(out))
    counts = {int(r): int(np.sum(rows == int(r))) for r in live}
    # visits.csv holds each visit once (the record de-duplicates); the monitor's ``received`` also counts the
    # repeats a replay after a cut link brings (docs/reliability.md), so it may exceed ``sent`` (one cut-link CI
    # run: robot 2 sent 161, received 241, 161 in visits.csv)
    ok = bool(live) and all(x["sent"] == counts[int(r)] <= x["received"] for r, x in live.items())
    return ("every visit published reached the monitor", ok,
            "; ".join(f"robot {r}: sent {x['sent']}, received {x['received']}, in visits.csv {counts[int(r)]}"
                      for r, x in live.items()))


def partition_main(a) -> int:
    from persmon_planner.instance import load_instance
    from persmon_planner.scenario import default_instance_path

    out = Path(a.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if a.n:
        from persmon_planner.instance import save_instance
        from persmon_planner.instance.generate import random_stochastic_instance

        inst = random_stochastic_instance(a.n, seed=a.instance_seed)
        a.instance = str(out / "instance.json")
        save_instance(inst, a.instance)
    else:
        inst, a.instance = load_instance(default_instance_path()), ""
    if a.cut_robots == "none":
        a.clean, cut = True, []
    else:
        cut = [int(x) for x in a.cut_robots.split(",")] if a.cut_robots else [a.robots - 2, a.robots - 1]
        if len(cut) != 2 or not all(0 <= k < a.robots for k in cut) or len(set(cut)) != 2:
            raise SystemExit(f"--cut-robots: expected two distinct robot ids below --robots {a.robots}, got {cut}")
    robots = list(range(a.robots))
    results: list[tuple[str, bool, str]] = []
    f_clean = None
    if a.clean:
        code, info = run_partition(a, inst, out / "clean", cut, clean=True)
        if code:
            return code
        res, f_clean = check_ring(inst, read_agent_logs(out / "clean"), robots, None)
        results += [("clean run: " + n, ok, d) for n, ok, d in res if "converged" in n]
        print(f"netns_patrol: clean run: f = {f_clean} (converged at t~{info['converged_t']})", flush=True)
        if not cut:
            for name, ok, detail in results:
                print(f"{'ok  ' if ok else 'FAIL'} {name}: {detail}", flush=True)
            return 0 if all(ok for _, ok, _ in results) else 1
    attempts = 0
    for _attempt in range(a.attempts):
        attempts += 1
        # the robots start the ring when they get the plan, before the clock runs, and with every peer matched
        # in time it may converge then (in frozen time, token messages only): try again
        code, info = run_partition(a, inst, out / "partition", cut, clean=False)
        if code != 2:
            break
    if code:
        return code
    s = json.loads((out / "partition" / "summary.json").read_text())
    st = s["status"]
    ev = [(e["event"], e.get("robot"), round(e["time"], 1)) for e in st if e["event"] in ("robot_lost", "robot_back")]
    plans = [(p["plan_id"], [r["robot"] for r in p["robots"]], round(p["start_time"], 1)) for p in s["plans"]]
    print(f"netns_patrol: cut at t~{info['cut_t']:g}, restored at t~{info['restore_t']:g}; {ev}; plans {plans}",
          flush=True)
    results.append(visits_reached(out / "partition"))
    res, f = check_ring(inst, read_agent_logs(out / "partition"), robots, info["restore_t"])
    results += res
    if a.clean:
        ok = f is not None and f_clean is not None and abs(f - f_clean) <= a.tolerance * abs(f_clean)
        results.append((f"team objective within {a.tolerance:.0%} of the clean run's", ok,
                        f"after the partition f = {f}, clean run f = {f_clean}"
                        + (f" ({(f - f_clean) / f_clean:+.2%})" if f is not None and f_clean else "")))
    summary = {"speed": a.speed, "robots": a.robots, "replan": not a.no_replan, "cut_robots": cut,
               "cut_wall": a.cut_for, "duration": a.duration, "attempts": attempts, **info,
               "f": f, "f_clean": f_clean, "events": ev, "plans": plans,
               "checks": [{"name": n, "ok": ok, "detail": d} for n, ok, d in results]}
    (out / "partition_result.json").write_text(json.dumps(summary, indent=1))
    for name, ok, detail in results:
        print(f"{'ok  ' if ok else 'FAIL'} {name}: {detail}", flush=True)
    return 0 if all(ok for _, ok, _ in results) else 1


def _terminated(signum, frame) -> None:
    raise SystemExit(f"netns_patrol: {signal.Signals(signum).name}; stopping")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", choices=["cut", "partition"], default="cut",
                    help="cut: one robot of a walk plan; partition: two robots of a distributed Markov team")
    ap.add_argument("--robots", type=int, default=None, help="default 3 (cut), 4 (partition)")
    ap.add_argument("--algorithm", default="tsp-spacing")
    ap.add_argument("--speed", type=float, default=None, help="default 100 (cut), 20 (partition)")
    ap.add_argument("--duration", type=float, default=None, help="sim s; default 2200 (cut), 1400 (partition)")
    ap.add_argument("--cut-robot", type=int, default=None, help="default: the last robot")
    ap.add_argument("--cut-at", type=float, default=None,
                    help="sim s; default 200 (cut), 1 (partition: once the clock runs, the ring not converged)")
    ap.add_argument("--restore-at", type=float, default=1200.0)
    ap.add_argument("--prefix", default=f"pm{os.getpid() % 1000}", help="names of the links and namespaces")
    ap.add_argument("--out", default="out/netns")
    ap.add_argument("--replan-window", type=float, default=1.0, help="the monitor's replan_window (wall s)")
    ap.add_argument("--timeout", type=float, default=400.0, help="wall s")
    ap.add_argument("--kind", default="walks", choices=["walks", "markov"], help="markov: --scenario partition")
    ap.add_argument("--subnet", type=int, default=None, help="X of 10.231.X.0/24 (default: the first free one)")
    g = ap.add_argument_group("partition")
    g.add_argument("--cut-robots", default="", help="two robot ids, e.g. 2,3 (default: the last two; "
                                                    "'none': the clean run only)")
    g.add_argument("--cut-for", type=float, default=30.0, help="wall s the two links stay down")
    g.add_argument("--seed", type=int, default=0, help="the plan's and the robots' seeds")
    g.add_argument("--n", type=int, default=0, help="vertices of a 4.9.1 instance (0: the shipped instance)")
    g.add_argument("--instance-seed", type=int, default=1, help="with --n: the instance's seed")
    g.add_argument("--chain-search", action="store_true",
                   help="robots also run Algorithm 5 on their own chain (persmon demo --distributed's default; "
                        "its outcome depends on message timing, so two clean runs differ by more than 5 %%)")
    g.add_argument("--attempts", type=int, default=3,
                   help="partition runs to try when the ring converged before the clock ran (then nothing circulates)")
    g.add_argument("--clean", action="store_true", help="first a clean run (same seeds, no cut) to compare f")
    g.add_argument("--tolerance", type=float, default=0.05, help="relative, f against the clean run's")
    g.add_argument("--no-replan", action="store_true",
                   help="the monitor does not re-plan on a loss: the ring alone heals (heartbeats, set_alive)")
    a = ap.parse_args(argv)
    why = unavailable()
    if why:
        print(f"netns_patrol: network namespaces unavailable here ({why}); skipping", flush=True)
        return SKIP
    signal.signal(signal.SIGTERM, _terminated)  # a timeout's SIGTERM still stops the nodes and removes the links
    part = a.scenario == "partition" or a.kind == "markov"
    a.robots = a.robots or (4 if part else 3)
    a.speed = a.speed if a.speed is not None else (20.0 if part else 100.0)
    a.duration = a.duration if a.duration is not None else (1400.0 if part else 2200.0)
    a.cut_at = a.cut_at if a.cut_at is not None else (1.0 if part else 200.0)
    if part:
        return partition_main(a)
    from persmon_planner.demo_processes import _sim_time, fresh_run, stop, wait_caught_up, wait_ready
    from persmon_planner.instance import load_instance
    from persmon_planner.scenario import default_instance_path, patrol_nodes

    cut = a.robots - 1 if a.cut_robot is None else a.cut_robot
    out = Path(a.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    fresh_run(out)  # a new run: no record, plan or kept visits to resume
    inst = load_instance(default_instance_path())
    specs = patrol_nodes(robots=a.robots, algorithm=a.algorithm, speed=a.speed, stop_at=a.duration,
                         output_dir=str(out), report_period=10.0,
                         monitor_params={"replan_window": a.replan_window}, viz=False)
    net = Net(a.prefix, a.robots, a.subnet)
    procs = []
    signal.signal(signal.SIGTERM, _terminated)  # a timeout's SIGTERM still stops the nodes and removes the links
    try:
        net.setup()
        print(f"netns_patrol: bridge {net.bridge} {net.addr(None)}/24; robots in namespaces "
              f"{[net.ns(k) for k in range(a.robots)]} at {net.addr(0)}..{9 + a.robots}", flush=True)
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


if __name__ == "__main__":
    raise SystemExit(main())
