"""publish_json after the context was shut down (SIGINT during a callback): dropped, not raised."""

from __future__ import annotations

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import String

from persmon_msgs_json import Status
from persmon_planner.nodes.common import publish_json


def test_publish_on_a_shut_down_context_is_dropped():
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node("pub_shutdown", context=ctx)
    pub = node.create_publisher(String, "/persmon/status", 10)
    publish_json(node, pub, Status(event="alive", time=1.0, data={}))  # fine while the context is up
    rclpy.shutdown(context=ctx)
    try:
        pub.publish(String(data="x"))
        raw_raises = False
    except Exception:  # noqa: BLE001 - what rclpy raises here (RCLError) is what publish_json must absorb
        raw_raises = True
    assert raw_raises  # the situation is real: a plain publish fails
    publish_json(node, pub, Status(event="robot_lost", time=2.0, data={"robot": 0}))  # no exception


def test_spin_node_takes_a_context_shut_down_mid_spin_as_the_shutdown(monkeypatch):
    """SIGINT can shut the context down between rclpy.spin's ``ok()`` and its next wait set, which then
    raises RCLError "context is not valid" (a monitor's log under load); ``spin_node`` exits 0 on it, and
    still raises an RCLError while the context is fine."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError

    from persmon_planner.nodes import common

    def shut_then_fail(node):
        rclpy.shutdown()
        raise RCLError("failed to initialize wait set: the given context is not valid")

    monkeypatch.setattr(common.rclpy, "spin", shut_then_fail)
    assert common.spin_node(lambda: rclpy.create_node("spin_node_probe"), []) == 0

    def fail(node):
        raise RCLError("something else")

    monkeypatch.setattr(common.rclpy, "spin", fail)
    with pytest.raises(RCLError):
        common.spin_node(lambda: rclpy.create_node("spin_node_probe2"), [])
