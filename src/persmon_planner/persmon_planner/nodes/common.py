"""Helpers shared by persmon nodes: safe JSON subscriptions, sim time, clean spinning."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from persmon_msgs_json import Message, MessageError

M = TypeVar("M", bound=Message)


def use_sim_time(node: Node) -> None:
    """Every persmon node but the clock runs on /clock (thesis time is simulated time)."""
    node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])


def now_s(node: Node) -> float:
    """The node's current (simulated) time in seconds."""
    return node.get_clock().now().nanoseconds * 1e-9


def subscribe_json(node: Node, cls: type[M], topic: str, callback: Callable[[M], None], qos, drain: int = 0,
                   **kwargs) -> object:
    """Subscribe to JSON messages of type ``cls``; malformed ones are logged and dropped.
    ``kwargs`` go to ``create_subscription`` (e.g. ``event_callbacks``).  ``drain``: after each
    message, also handle up to this many more that are already queued (one executor round costs
    O(entities of the node); a busy stream such as the visits would otherwise be read one
    message per round).

    The callback's own exceptions are logged too, so one bad message never stops the node.
    """
    counter = {"dropped": 0}

    def _cb(msg: String) -> None:
        try:
            parsed = cls.from_json(msg.data)
        except MessageError as exc:
            counter["dropped"] += 1
            node.get_logger().warning(f"dropped malformed {cls.TYPE} message on {topic}: {exc}")
            return
        try:
            callback(parsed)
        except Exception as exc:  # noqa: BLE001 - a node must survive any bad input
            counter["dropped"] += 1
            node.get_logger().error(f"dropped {cls.TYPE} message on {topic}: {type(exc).__name__}: {exc}")

    def _drain(msg: String) -> None:
        _cb(msg)
        for _ in range(drain):
            try:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
            except Exception:  # noqa: BLE001 - shutting down (invalid context): the executor stops anyway
                return
            if got is None:
                return
            _cb(got[0])

    sub = node.create_subscription(String, topic, _drain if drain else _cb, qos, **kwargs)
    sub.persmon_dropped = counter  # type: ignore[attr-defined]
    return sub


def spin_node(node_factory: Callable[[], Node], args: list[str] | None = None,
              on_shutdown: Callable[[Node], None] | None = None) -> int:
    """Standard ``main``: init, spin, clean up on Ctrl-C / external shutdown (ros2/demos style)."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = node_factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:  # a node may finish on its own (e.g. the clock's stop_at)
        code = int(exc.code or 0)
    finally:
        if node is not None:
            if on_shutdown is not None:
                on_shutdown(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return code
