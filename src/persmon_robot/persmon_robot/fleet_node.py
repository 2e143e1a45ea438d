"""persmon-fleet: K robot nodes in one process and one executor (ROS 2 composition by hand).

A robot process costs about 100 MB and a DDS participant; 50 of them on a 2-core machine spend
their time waking each other up.  ``persmon-fleet`` hosts several ``RobotNode`` instances in one
process, one single-threaded executor (``nodes.common.TolerantExecutor``) and one context (one DDS
participant), each still its own node: its own name and namespace, its own parameters
(``ros2 param get /persmon_robot_3 robot_id``), its own topics and its own progress writer with its
own liveliness (``liveness_ros``), so the planner, the monitor and the clock see exactly the robots
they would see as separate processes.

Usage (``ros2 run persmon_robot fleet`` takes the same arguments)::

    persmon-fleet --nodes persmon_robot_0,robot_1/persmon_robot_1 --ros-args --params-file fleet.yaml

``--nodes``: comma-separated ``[namespace/]name`` of the robot nodes to create.  Their parameters
come the standard ROS 2 way, from a parameters file keyed by each node's fully qualified name
(``/persmon_robot_0:`` or ``/robot_1/persmon_robot_1:`` with ``ros__parameters``; ``/**:`` for
every node); ``persmon_planner.scenario.NodeSpec.fleet_params`` writes one.  Global ``-p`` options
would reach every node alike, and a ``-r __node:=`` remap would rename all of them, so neither is used for members.

A Ctrl-C (SIGINT) stops every member; a member's failure at start-up stops the fleet (exit 1).

The members share one /clock subscription (:func:`share_clock`): each /clock message would
otherwise wake the executor twice per member (rclpy's time source and the ``step_on_clock`` step),
and each wake-up costs a pass over every member's entities (py-spy, 25 robots in one executor at
``--speed max``: 86 % of the fleet's time in ``wait_for_ready_callbacks``).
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


def share_clock(nodes: list) -> int:
    """One /clock subscription for the whole fleet: every member's ROS clock is attached to the first
    member's time source (rclpy sets the time of every attached clock from each message) and the
    members that step on the clock are stepped from one subscription, in member order.  Returns the
    number of /clock subscriptions removed.  Uses rclpy's ``Node._time_source``; where a future rclpy
    lacks it, nothing is shared (each member keeps its own subscriptions, as before)."""
    from rosgraph_msgs.msg import Clock as ClockMsg

    from persmon_msgs_json import topics

    first = nodes[0]
    ts = getattr(first, "_time_source", None)
    if ts is None or not hasattr(ts, "attach_clock") or len(nodes) < 2:
        return 0
    from .replay import watch_first_clock

    # a member's first /clock time (``rejoin``) was noted by its own subscription, removed here: the fleet's
    # members started together and hear the same first time, from the first member's
    fc = getattr(first, "first_clock", None)
    if fc is None and any(getattr(n, "first_clock", None) is not None for n in nodes[1:]):
        fc = first.first_clock = watch_first_clock(first)
    removed = 0
    for n in nodes[1:]:
        if getattr(n, "first_clock", None) is not None:
            n.first_clock = fc
        own = getattr(n, "_time_source", None)
        sub = getattr(own, "_clock_sub", None)
        if own is None or sub is None:
            continue
        n.destroy_subscription(sub)
        own._clock_sub = None
        ts.attach_clock(n.get_clock())
        removed += 1
    stepping = [n for n in nodes if getattr(n, "clock_step_sub", None) is not None]
    if len(stepping) > 1:
        for n in stepping:
            n.destroy_subscription(n.clock_step_sub)
            n.clock_step_sub = None
        removed += len(stepping) - 1

        def step_all(msg: ClockMsg) -> None:
            for n in stepping:
                n.on_clock(msg)

        first.clock_step_sub = first.create_subscription(ClockMsg, topics.CLOCK, step_all, 10)
    return removed


def main(args: list[str] | None = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from persmon_planner.nodes.common import (
        TolerantExecutor,
        freeze_startup,
        light_type_support,
        spin_until_shutdown,
        watch_shutdown,
        watch_supervisor,
    )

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
    light_type_support()
    rclpy.init(args=["persmon-fleet", *ros])
    watch_supervisor()
    finished = watch_shutdown()
    nodes: list[RobotNode] = []
    code = 0
    executor = TolerantExecutor()
    try:
        for ns, name in members:
            node = RobotNode(node_name=name, namespace=("/" + ns) if ns else "")
            nodes.append(node)
            executor.add_node(node)
        shared = share_clock(nodes)
        freeze_startup()
        nodes[0].get_logger().info(f"fleet: {len(nodes)} robot nodes in one process: "
                                   + ", ".join(n.get_fully_qualified_name() for n in nodes)
                                   + f"; one /clock subscription for all ({shared} fewer)")
        executor.log = nodes[0].get_logger().error
        spin_until_shutdown(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:
        code = int(exc.code or 0)
    except Exception as exc:  # a member that cannot start (a bad parameter): say which, stop them all
        print(f"persmon-fleet: {exc.__class__.__name__}: {exc}", file=sys.stderr)
        code = 1
    finally:
        executor.shutdown(timeout_sec=1.0)
        try:
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            finished.set()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
