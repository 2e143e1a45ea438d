"""persmon-fleet: K robot nodes in one process and one executor (ROS 2 composition by hand).

A robot process costs about 100 MB and a DDS participant; 50 of them on a 2-core machine spend
their time waking each other up.  ``persmon-fleet`` hosts several ``RobotNode`` instances in one
process, one ``SingleThreadedExecutor`` and one context (one DDS participant), each still its own
node: its own name and namespace, its own parameters (``ros2 param get /persmon_robot_3 robot_id``),
its own topics and its own progress writer with its own liveliness (``liveness_ros``), so the
planner, the monitor and the clock see exactly the robots they would see as separate processes.

Usage (``ros2 run persmon_robot fleet`` takes the same arguments)::

    persmon-fleet --nodes persmon_robot_0,robot_1/persmon_robot_1 --ros-args --params-file fleet.yaml

``--nodes``: comma-separated ``[namespace/]name`` of the robot nodes to create.  Their parameters
come the standard ROS 2 way, from a parameters file keyed by each node's fully qualified name
(``/persmon_robot_0:`` or ``/robot_1/persmon_robot_1:`` with ``ros__parameters``; ``/**:`` for
every node); ``persmon_planner.scenario.NodeSpec.fleet_params`` writes one.  Global ``-p`` options
would reach every node alike, and a ``-r __node:=`` remap would rename all of them, so neither is used for members.

A Ctrl-C (SIGINT) stops every member; a member's failure at start-up stops the fleet (exit 1).
"""

from __future__ import annotations

import argparse
import sys


def parse_members(text: str) -> list[tuple[str, str]]:
    """``--nodes``: ``[(namespace, name)]`` from ``"a,ns/b"``; ValueError naming the field on a bad entry."""
    out = []
    for item in text.split(","):
        item = item.strip().strip("/")
        if not item:
            continue
        ns, _, name = item.rpartition("/")
        if not name.replace("_", "").isalnum() or (ns and not ns.replace("_", "").replace("/", "").isalnum()):
            raise ValueError(f"--nodes: {item!r} is not a [namespace/]node_name")
        out.append((ns, name))
    if not out:
        raise ValueError("--nodes: no robot node given")
    names = [f"{ns}/{n}" for ns, n in out]
    if len(set(names)) != len(names):
        raise ValueError(f"--nodes: a node appears twice in {text!r}")
    return out


def main(args: list[str] | None = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from .robot_node import RobotNode

    argv = list(sys.argv[1:] if args is None else args)
    ros = []
    if "--ros-args" in argv:
        k = argv.index("--ros-args")
        argv, ros = argv[:k], argv[k:]
    p = argparse.ArgumentParser(prog="persmon-fleet", description="several robot nodes in one process")
    p.add_argument("--nodes", required=True, help="comma-separated [namespace/]name of the robot nodes")
    opts = p.parse_args(argv)
    try:
        members = parse_members(opts.nodes)
    except ValueError as exc:
        p.error(str(exc))
    rclpy.init(args=["persmon-fleet", *ros])
    nodes: list[RobotNode] = []
    code = 0
    executor = SingleThreadedExecutor()
    try:
        for ns, name in members:
            node = RobotNode(node_name=name, namespace=("/" + ns) if ns else "")
            nodes.append(node)
            executor.add_node(node)
        nodes[0].get_logger().info(f"fleet: {len(nodes)} robot nodes in one process: "
                                   + ", ".join(n.get_fully_qualified_name() for n in nodes))
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:
        code = int(exc.code or 0)
    except Exception as exc:  # a member that cannot start (a bad parameter): say which, stop them all
        print(f"persmon-fleet: {exc.__class__.__name__}: {exc}", file=sys.stderr)
        code = 1
    finally:
        executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
