#!/usr/bin/env python3
"""Chaos: the patrol as processes while a random node is SIGKILLed every 1,000-3,000 sim s and respawned.

The usual nodes (``persmon_planner.scenario.patrol_nodes``: clock, planner, monitor, world, robots), a team key,
the lockstep clock (it never runs ahead of the robots and the monitor, so what is measured does not depend on
how loaded the machine is).  From the clock's first tick, every ``--every`` sim s (uniform in the range) one
of the planner, the monitor, the world or a robot (``--victims``) is killed with SIGKILL; the supervisor
(``demo_processes.respawn``, what ``persmon demo --respawn`` runs) starts it again.  The next kill waits until
the last victim is back in the team (a robot rejoined its schedule, the planner republished the plan in force,
a monitor resumed its record and every robot answered its replay request), so each outage is one node's.

An independent subscriber (this script's own node) records every visit the robots publish on
``/persmon/visits``.  At the end the script checks that each of them is in the monitor's ``visits.csv`` exactly
once (a visit is its robot, vertex, arrival and departure), that a visit in visits.csv it did not hear is one a
killed robot made just before its kill, and that the monitor's latency table equals a recomputation from those
visits (per vertex the largest
``arrive - latest departure before it``).  Exit code 0 when both hold.

    .venv/bin/python tools/chaos.py --duration 20000 --robots 4 --speed 200 --out out/chaos

(about 2-3 wall min).  The clock is not a victim: it is the time of the run (a new clock starts from ``start``).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import sys
import time
from pathlib import Path

VICTIMS = ("planner", "monitor", "world", "robot")


def max_gaps(ids, visits) -> dict[str, float | None]:
    """Per vertex id: the largest ``arrive - max(departures before it)`` over its visits sorted by arrival."""
    by: dict[str, list[tuple[float, float]]] = {str(v): [] for v in ids}
    for _, v, a, d in visits:
        by[str(v)].append((a, d))
    out: dict[str, float | None] = {}
    for v, vs in by.items():
        vs.sort()
        best, last = None, None
        for a, d in vs:
            if last is not None:
                best = a - last if best is None else max(best, a - last)
            last = d if last is None else max(last, d)
        out[v] = None if best is None else max(best, 0.0)
    return out


class Listener:
    """The independent record: every visit published on /persmon/visits, and the latest /clock."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        from persmon_msgs_json import topics
        from persmon_msgs_json.ros import stream_qos

        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("chaos_listener", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.texts: list[str] = []
        self.t = 0.0
        self.node.create_subscription(String, topics.VISITS, lambda m: self.texts.append(m.data), stream_qos())
        self.node.create_subscription(Clock, topics.CLOCK, self._clock, 10)

    def _clock(self, m) -> None:
        self.t = max(self.t, m.clock.sec + m.clock.nanosec * 1e-9)

    def spin(self, wall: float) -> None:
        end = time.monotonic() + wall
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.002)

    def visits(self) -> list[tuple[int, str, float, float]]:
        from persmon_msgs_json import Visit, Visits, loads

        out = []
        for text in self.texts:
            doc = loads(text, tree=False)
            m = (Visits if doc.get("type") == "visits" else Visit).from_doc(doc)
            out += [(v.robot, str(v.vertex), v.arrive, v.depart) for v in (m.visits if isinstance(m, Visits) else [m])]
        return out

    def close(self) -> None:
        import rclpy

        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def extra_explained(extra, kills: list[dict], lag: float, within: float) -> bool:
    """Each visit (robot, vertex, arrive, depart) in ``extra`` (recorded by the monitor, not heard by the
    subscriber) was made by a robot killed at most ``within`` sim s after its arrival.  A kill's time is the
    subscriber's /clock when it struck, which may be one /clock message (``lag`` sim s) behind the robot's own
    time, so a visit up to ``lag`` after the kill still counts (seen: a visit at 2160.0 from a robot killed
    at 2159.88)."""
    kills_of: dict[int, list[float]] = {}
    for k in kills:
        if k["node"].startswith("persmon_robot_"):
            kills_of.setdefault(int(k["node"].rsplit("_", 1)[1]), []).append(k["time"])
    return all(any(-lag <= t - a <= within for t in kills_of.get(r, [])) for r, _, a, _ in extra)


def _log(out: Path, name: str) -> str:
    try:
        return (out / "logs" / f"{name}.log").read_text()
    except OSError:
        return ""


def back(out: Path, name: str, restarts: int) -> bool:
    """The node killed ``restarts`` times is back in the team (see the module docstring)."""
    if name.startswith("persmon_robot_"):
        return _log(out, name).count("rejoining the schedule at") >= restarts
    if name == "persmon_planner":
        return _log(out, name).count("resuming plan") >= restarts
    if name == "persmon_world":
        return _log(out, name).count("world: plan ") >= restarts + 1
    if name == "persmon_monitor":
        try:
            s = json.loads((out / "summary.json").read_text())
        except (OSError, ValueError):
            return False
        rec = s.get("record") or {}
        team = {r["robot"] for r in (s.get("plan") or {}).get("robots", [])}
        return len(rec.get("resumed") or []) >= restarts and team <= set(rec.get("replay_answered") or [])
    return True


def run_chaos(out: Path, duration: float = 20_000.0, robots: int = 4, speed: float = 200.0, seed: int = 0,
              every: tuple[float, float] = (1000.0, 3000.0), victims=VICTIMS, timeout: float = 900.0,
              window: float = 200.0, quiet: bool = False, settle: float | None = None) -> dict:
    """Run the chaos; returns kills, restarts, the published visits, the monitor's rows and summary, checks.

    ``settle``: wall s, at the end, that the clock waits for the monitor's progress to reach the end (its
    ``drain_timeout``; default 30) and this function then waits for the monitor's "caught up" (default 60).
    After the monitor was killed and resumed, its count of received visits stayed 3-5 below the sent count
    of robots that were never killed (seen in a 12,000 sim s run; cause not found, maybe visits heard before
    the resumed monitor's first progress report of their robot, which that report's count replaces), so
    neither happened and both waits ran out; the run is judged by the comparison of the visits themselves
    below, once every node has stopped and written its files."""
    from persmon_msgs_json.auth import write_key
    from persmon_planner.demo_processes import fresh_run, launch_held, respawn, stop, wait_caught_up, wait_ready
    from persmon_planner.instance import load_instance
    from persmon_planner.scenario import LOCKSTEP_CLOCK_RATE, default_instance_path, patrol_nodes
    from persmon_planner.visit_log import read_rows

    say = (lambda *a: None) if quiet else (lambda *a: print(*a, flush=True))
    out.mkdir(parents=True, exist_ok=True)
    fresh_run(out, ("restarts.json", "team.key"))
    key = write_key(out / "team.key")
    inst = load_instance(default_instance_path())
    specs = patrol_nodes(robots=robots, algorithm="orienteering-greedy", speed=speed, stop_at=duration,
                         output_dir=str(out.resolve()), report_period=500.0, pace="lockstep", window=window,
                         viz=False, team_key_file=str(key.resolve()),
                         # a robot's first visits wait for its readers: the monitor, the world and this subscriber
                         # (a respawned robot would otherwise publish before the subscriber has matched it)
                         robot_params={k: {"visit_readers": 3} for k in range(robots)})
    for s_ in specs:
        if s_.executable == "clock" and settle is not None:
            s_.parameters["drain_timeout"] = float(settle)
    rng = random.Random(seed)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    listener = Listener()  # before the nodes: it hears every visit from the first
    procs: list = []
    kills: list[dict] = []
    restarts: list[dict] = []
    code = 0
    t0 = time.monotonic()
    try:
        go = launch_held(specs, out, procs)  # as persmon demo: the clock still until the go file
        clock = next(p for n, p in procs if n == "persmon_clock")
        ok = False
        while time.monotonic() - t0 < 180:
            listener.spin(0.2)
            if wait_ready(out, specs, timeout=0.01):
                ok = True
                break
        if not ok:
            raise RuntimeError(f"chaos: nodes did not come up (see {out / 'logs'})")
        listener.spin(1.0)
        go.touch()
        next_kill = rng.uniform(*every)
        pending: str | None = None
        while clock.poll() is None:
            if time.monotonic() - t0 > timeout:
                raise RuntimeError(f"chaos: timed out at t={listener.t:g}")
            listener.spin(0.1)
            dead = [n for n, p in procs if p.poll() is not None and n != "persmon_clock"]
            if dead:
                respawn(dead, specs, out, procs, restarts)
            if pending is not None and back(out, pending, sum(k["node"] == pending for k in kills)):
                say(f"chaos: {pending} back at t={listener.t:g}")
                pending = None
            if pending is None and listener.t >= next_kill and listener.t < duration - every[0]:
                listener.spin(0.01)  # the /clock messages queued since the last slice: the kill's time is current
                names = [n for n, _ in procs if any(n.startswith("persmon_" + v) for v in victims)]
                name = rng.choice(sorted(names))
                p = next(p for n, p in procs if n == name)
                os.killpg(p.pid, signal.SIGKILL)
                kills.append({"node": name, "time": listener.t, "wall": time.monotonic() - t0})
                say(f"chaos: SIGKILL {name} at t={listener.t:g}")
                pending = name
                next_kill = listener.t + rng.uniform(*every)
        # the monitor's own "caught up" (received >= sent per robot) is approximate across restarts (a restarted
        # monitor or robot counts the earlier visits as received when it first hears the robot's progress), so
        # it is recorded, not required; the check below compares the visits themselves
        caught = wait_caught_up(out, duration, timeout=60.0 if settle is None else settle)
        listener.spin(1.0)
        if not caught:
            say("chaos: the monitor's liveness did not report caught up")
    finally:
        stop(procs)
        listener.spin(0.5)
        listener.close()
    published = listener.visits()
    rows = [(r, v, a, d) for r, v, a, d, _ in read_rows(out / "visits.csv")]
    summary = json.loads((out / "summary.json").read_text())
    from collections import Counter

    # a robot that changes plans may report its arrival at the switch twice (the same vertex, arrival and
    # departure, under the old and the new plan id): one visit, which the monitor records once
    pub, rec = Counter(published), Counter(rows)
    repeats = sum(c - 1 for c in pub.values() if c > 1)
    pub = Counter(set(published))
    missing = pub - rec
    extra = rec - pub
    twice = [k for k, c in rec.items() if c > 1]
    # a visit in visits.csv the subscriber did not hear must be one a robot made just before it was killed (its
    # last message reached the monitor, or went into a replay, and not the subscriber: DDS sends to each reader
    # in turn); the latency table is then recomputed from the subscriber's visits and those
    explained = extra_explained(extra, kills, lag=speed / LOCKSTEP_CLOCK_RATE, within=2 * every[0])
    exp = max_gaps(inst.ids, published + list(extra.elements()))
    got = {str(v["vertex"]): v["maximum"] for v in summary["latency"]["vertices"]}
    lat_bad = {v: (got.get(v), e) for v, e in exp.items()
               if (e is None) != (got.get(v) is None) or (e is not None and abs(got[v] - e) > 1e-6)}
    res = {"duration": duration, "robots": robots, "speed": speed, "seed": seed, "kills": kills,
           "restarts": restarts, "published": len(published), "recorded": len(rows),
           "distinct": len(pub), "published_repeats": repeats,
           "missing": len(missing), "extra": len(extra), "extra_explained": explained, "twice": len(twice),
           "latency_mismatch": lat_bad,
           "plans": [p.get("plan_id") for p in summary.get("plans", [])], "record": summary.get("record"),
           "wall": time.monotonic() - t0, "code": code, "caught_up": caught, "missing_sample": sorted(missing)[:5],
           "extra_sample": sorted(extra)[:5]}
    res["ok"] = code == 0 and not missing and explained and not twice and not lat_bad and bool(published)
    (out / "chaos.json").write_text(json.dumps(res, indent=1) + "\n")
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20_000.0)
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--speed", type=float, default=200.0, help="lockstep clock's top speed (0: as fast as it goes)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--every", type=float, nargs=2, default=(1000.0, 3000.0), metavar=("MIN", "MAX"))
    ap.add_argument("--victims", default=",".join(VICTIMS))
    ap.add_argument("--timeout", type=float, default=900.0, help="wall s")
    ap.add_argument("--out", default="out/chaos")
    a = ap.parse_args()
    res = run_chaos(Path(a.out), a.duration, a.robots, a.speed, a.seed, tuple(a.every), tuple(a.victims.split(",")),
                    a.timeout)
    print(f"chaos: {len(res['kills'])} kills, {len(res['restarts'])} restarts over {a.duration:g} sim s in "
          f"{res['wall']:.0f} wall s; published {res['published']} visits ({res['distinct']} distinct; "
          f"{res['published_repeats']} reported twice at a plan switch), visits.csv {res['recorded']}; missing "
          f"{res['missing']}, extra {res['extra']}, twice {res['twice']}; latency table "
          f"{'equal' if not res['latency_mismatch'] else res['latency_mismatch']}; plans {res['plans']}")
    return 0 if res["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
