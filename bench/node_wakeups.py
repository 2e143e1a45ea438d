"""Node wake-ups: what one wake-up of an idle persmon node costs the machine.

Every process test and every demo runs a handful of node processes whose timers and /clock wake them tens of
times a wall second; each wake-up rebuilds rclpy's wait set from every entity of the node.  This bench starts
each node kind alone (its own process, no instance, no plan), lets it settle for 2 wall s, then counts its
executor's wake-ups and the process's CPU time (all threads, DDS's included) over ``--seconds``, once with
rclpy's default QoS-event handlers on every endpoint (how rclpy makes them) and once as persmon makes them
(``DescribedNode``: none unless asked for).  It prints per node: the event-handler waitables, wake-ups per
wall s, CPU ms per wake-up and the share of a core the idle node takes.

    .venv/bin/python bench/node_wakeups.py
    .venv/bin/python bench/node_wakeups.py --nodes robot monitor --seconds 20
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

NODES = {
    "robot": "persmon_robot.robot_node:RobotNode",
    "monitor": "persmon_planner.nodes.monitor_node:MonitorNode",
    "world": "persmon_planner.nodes.world_node:WorldNode",
    "clock": "persmon_planner.nodes.clock_node:ClockNode",
    "planner": "persmon_planner.nodes.planner_node:PlannerNode",
}

PROBE = r"""
import importlib, json, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from persmon_planner.nodes import params
if sys.argv[2] == "rclpy":  # the handlers rclpy makes by default
    from rclpy.node import Node
    params.DescribedNode.create_publisher = Node.create_publisher
    params.DescribedNode.create_subscription = Node.create_subscription
mod, cls = sys.argv[1].rsplit(":", 1)
rclpy.init()
node = getattr(importlib.import_module(mod), cls)()
ex = SingleThreadedExecutor()
ex.add_node(node)
end = time.monotonic() + 2.0
while time.monotonic() < end:
    ex.spin_once(timeout_sec=0.1)
n, c0 = 0, time.process_time()
end = time.monotonic() + float(sys.argv[3])
while time.monotonic() < end:
    ex.spin_once(timeout_sec=0.1)
    n += 1
cpu = time.process_time() - c0
print(json.dumps({"wakes": n, "cpu": cpu, "waitables": len(list(node.waitables))}))
"""


def probe(target: str, handlers: str, seconds: float) -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "97"))
    r = subprocess.run([sys.executable, "-c", PROBE, target, handlers, str(seconds)], capture_output=True,
                       text=True, env=env, timeout=seconds + 60)
    if r.returncode != 0:
        raise RuntimeError(f"{target} ({handlers}): {r.stderr[-800:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--nodes", nargs="+", choices=sorted(NODES), default=["robot", "monitor", "world", "clock"])
    p.add_argument("--seconds", type=float, default=10.0, help="wall s measured per node and setting")
    a = p.parse_args(argv)
    print(f"{'node':8} {'handlers':8} {'waitables':>9} {'wakes/s':>8} {'ms CPU/wake':>12} {'% of a core':>12}")
    for name in a.nodes:
        for handlers in ("rclpy", "persmon"):
            r = probe(NODES[name], handlers, a.seconds)
            per = 1e3 * r["cpu"] / max(r["wakes"], 1)
            print(f"{name:8} {handlers:8} {r['waitables']:9d} {r['wakes'] / a.seconds:8.1f} {per:12.3f} "
                  f"{100 * r['cpu'] / a.seconds:12.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
