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
    """SIGINT can shut the context down between the spin's ``ok()`` and its next wait set, which then
    raises RCLError "context is not valid" (a monitor's log under load); ``spin_node`` exits 0 on it, and
    still raises an RCLError while the context is fine."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError

    from persmon_planner.nodes import common

    def shut_then_fail(executor, poll=1.0):
        rclpy.shutdown()
        raise RCLError("failed to initialize wait set: the given context is not valid")

    monkeypatch.setattr(common, "spin_until_shutdown", shut_then_fail)
    assert common.spin_node(lambda: rclpy.create_node("spin_node_probe"), []) == 0

    def fail(executor, poll=1.0):
        raise RCLError("something else")

    monkeypatch.setattr(common, "spin_until_shutdown", fail)
    with pytest.raises(RCLError):
        common.spin_node(lambda: rclpy.create_node("spin_node_probe2"), [])


def test_a_message_rclpy_cannot_take_is_dropped_and_the_node_goes_on(monkeypatch):
    """``TolerantExecutor`` (every persmon node's, and each fleet's): a take that raises (the spray test's
    "Unable to convert call argument '0' to Python object") is logged and dropped, and the node goes on: the
    same subscription gets the next message and a timer in the same (default, mutually exclusive) callback
    group still fires.  Control: rclpy's own executor lets the error end the spin."""
    import time

    from rclpy.executors import Executor, SingleThreadedExecutor

    from persmon_planner.nodes.common import TolerantExecutor

    real = Executor._take_subscription
    fail = {"left": 1}

    def _take_subscription(self, sub):
        if fail["left"]:
            fail["left"] -= 1
            real(self, sub)  # the message is taken off the middleware, then its conversion fails
            raise RuntimeError("Unable to convert call argument '0' to Python object")
        return real(self, sub)

    monkeypatch.setattr(Executor, "_take_subscription", _take_subscription)
    for make, tolerant in ((SingleThreadedExecutor, False), (TolerantExecutor, True)):
        fail["left"] = 1
        ctx = Context()
        rclpy.init(context=ctx)
        try:
            node = Node("take_probe", context=ctx)
            got, ticks, logged = [], [], []
            node.create_subscription(String, "/take_probe", lambda m, got=got: got.append(m.data), 10)
            node.create_timer(0.01, lambda ticks=ticks: ticks.append(1))
            pub = node.create_publisher(String, "/take_probe", 10)
            ex = make(context=ctx) if not tolerant else make(context=ctx, log=logged.append)
            ex.add_node(node)
            pub.publish(String(data="first"))
            end = time.monotonic() + 10
            try:
                while time.monotonic() < end and "first" not in got and not logged:
                    ex.spin_once(timeout_sec=0.05)
            except RuntimeError as exc:
                assert not tolerant and "Unable to convert" in str(exc)
                continue
            assert tolerant, "rclpy's executor did not raise: the control shows nothing"
            assert got == [] and len(logged) == 1 and "/take_probe" in logged[0] and ex.dropped == 1, logged
            n_ticks = len(ticks)
            pub.publish(String(data="second"))
            end = time.monotonic() + 10
            while time.monotonic() < end and not ("second" in got and len(ticks) > n_ticks + 3):
                ex.spin_once(timeout_sec=0.05)
            assert got == ["second"] and len(ticks) > n_ticks + 3, (got, len(ticks) - n_ticks)
        finally:
            rclpy.shutdown(context=ctx)
