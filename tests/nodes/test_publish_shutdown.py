"""publish_json after the context was shut down (SIGINT during a callback): dropped, not raised."""

from __future__ import annotations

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
