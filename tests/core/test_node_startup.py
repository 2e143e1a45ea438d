"""What a node process does before it spins (nodes/common.spin_node): the light type-support import."""

from __future__ import annotations

import os
import subprocess
import sys

CHILD = r"""
import sys
from persmon_planner.nodes.common import light_type_support
light_type_support()
light_type_support()  # a second call changes nothing
import rclpy
from rclpy.executors import SingleThreadedExecutor
from nav_msgs.msg import Odometry
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("persmon_type_support_probe")
got = []
node.create_subscription(String, "/persmon_probe", lambda m: got.append(m.data), 10)
node.create_subscription(Odometry, "/persmon_probe_odom", lambda m: got.append(m.pose.pose.position.x), 10)
pub = node.create_publisher(String, "/persmon_probe", 10)
odom = node.create_publisher(Odometry, "/persmon_probe_odom", 10)
ex = SingleThreadedExecutor()
ex.add_node(node)
msg = Odometry()
msg.pose.pose.position.x = 2.5
for _ in range(200):
    if len(got) >= 2:
        break
    pub.publish(String(data="hello"))
    odom.publish(msg)
    ex.spin_once(timeout_sec=0.05)
print("got", sorted(map(str, set(got))))
print("generator", "rosidl_generator_py.generate_py_impl" in sys.modules, "rosidl_parser.parser" in sys.modules)
import rosidl_generator_py
print("generate_py", callable(rosidl_generator_py.generate_py), "rosidl_generator_py.generate_py_impl" in sys.modules)
rclpy.shutdown()
"""


def test_messages_flow_without_the_code_generator_which_still_loads_on_access():
    """``light_type_support``: publishers and subscriptions of std_msgs and nav_msgs types work (their type
    support comes from ``rosidl_generator_py.import_type_support_impl``), the package's code generator and IDL
    parser are not imported for it (about 80 CPU ms of a node's start), and ``generate_py`` still loads when
    asked for."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    r = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = dict(ln.split(" ", 1) for ln in r.stdout.splitlines() if " " in ln)
    assert lines["got"] == "['2.5', 'hello']", r.stdout
    assert lines["generator"] == "False False", r.stdout
    assert lines["generate_py"] == "True True", r.stdout


SHUTDOWN = r"""
import threading, time
import rclpy
from rclpy.executors import ExternalShutdownException
from persmon_planner.nodes.common import TolerantExecutor, spin_until_shutdown
rclpy.init()
ctx = rclpy.get_default_context()
node = rclpy.create_node("persmon_shutdown_probe")
ex = TolerantExecutor()
ex.add_node(node)
def cut():
    time.sleep(0.5)
    with ctx.handle:  # rcl's shutdown alone: no Python on_shutdown callback, so nothing wakes the executor
        ctx.handle.shutdown()
    print("cut", flush=True)
threading.Thread(target=cut).start()
t0 = time.monotonic()
try:
    spin_until_shutdown(ex, poll=0.5)
except ExternalShutdownException:  # (spin_node takes it for the shutdown it is)
    pass
print("returned after %.2f" % (time.monotonic() - t0), flush=True)
"""


def test_spin_ends_when_the_context_is_shut_down_without_waking_the_executor():
    """``spin_until_shutdown``: a context shut down at rcl level while the executor waits (rclpy's SIGINT handler
    can leave it that way, see its docstring) ends the spin within its ``poll``, not at the shutdown watch's
    grace."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    r = subprocess.run([sys.executable, "-c", SHUTDOWN], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0 and "cut" in r.stdout, r.stdout + r.stderr
    took = float(r.stdout.split("returned after ")[1].split()[0])
    assert 0.5 <= took < 5.0, r.stdout
