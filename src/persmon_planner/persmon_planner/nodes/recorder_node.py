"""recorder: writes a rosbag2 bag in MCAP format of every persmon topic, ``/clock``, the markers
and the robots' poses (and with ``motion:=base`` their ``odom`` and ``goal_pose``) (``ros2 bag
record`` without a ROS install of rosbag2).

It looks for new topics every half wall second and subscribes to each one that matches
``topics`` (a regular expression), taking the messages as serialized CDR (``raw``), so any
message type is stored as it travelled.  Messages are stamped with their reception time
(``use_sim_time`` false, as ``ros2 bag record`` does by default; the simulated time is in
``/clock`` and in every persmon message).  The bag is written with ``rosbags`` (pure Python),
in rosbag2 format version 9; ``metadata.yaml`` is written when the node stops, so
``ros2 bag info`` and Foxglove open the bag once the recorder has shut down cleanly.
"""

from __future__ import annotations

import re
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from persmon_msgs_json import topics
from persmon_planner.nodes.params import DescribedNode

from .common import VisitPublishers, log_at_shutdown, spin_node

DEFAULT_TOPICS = r"^(/persmon/.*|/clock|/robot_\d+/(pose|odom|goal_pose))$"
LATCHED = {topics.INSTANCE, topics.PLAN}
STRING = "std_msgs/msg/String"
#: topics subscribed at start (so the first messages are not lost to discovery), with their types
KNOWN = {**{t: STRING for t in (topics.INSTANCE, topics.PLAN, topics.VISITS, topics.LATENCY, topics.DETECTIONS,
                                topics.STATUS, topics.TOKEN)},
         topics.CLOCK: "rosgraph_msgs/msg/Clock", "/persmon/markers": "visualization_msgs/msg/MarkerArray"}
KEEP_ALL = {topics.VISITS, topics.STATUS, topics.TOKEN}


def bag_qos(topic: str):
    """What a persmon publisher offers on ``topic`` (see persmon_msgs_json.ros), as rclpy and rosbags QoS."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    if topic in LATCHED:
        depth, hist, dur = 1, HistoryPolicy.KEEP_LAST, DurabilityPolicy.TRANSIENT_LOCAL
    elif topic in KEEP_ALL:
        depth, hist, dur = 1000, HistoryPolicy.KEEP_ALL, DurabilityPolicy.VOLATILE
    else:
        depth, hist, dur = 100, HistoryPolicy.KEEP_LAST, DurabilityPolicy.VOLATILE
    if topic == topics.CLOCK:
        reliability = ReliabilityPolicy.BEST_EFFORT  # matches a reliable or best-effort /clock
    else:
        reliability = ReliabilityPolicy.RELIABLE
    sub = QoSProfile(depth=depth, history=hist, reliability=reliability, durability=dur)
    zero = QosTime(sec=0, nsec=0)
    offered = Qos(QosHistory.KEEP_LAST if hist == HistoryPolicy.KEEP_LAST else QosHistory.KEEP_ALL, depth,
                  QosReliability.BEST_EFFORT if reliability == ReliabilityPolicy.BEST_EFFORT
                  else QosReliability.RELIABLE,
                  QosDurability.TRANSIENT_LOCAL if dur == DurabilityPolicy.TRANSIENT_LOCAL else QosDurability.VOLATILE,
                  zero, zero, QosLiveliness.AUTOMATIC, zero, False)
    return sub, offered


def message_class(msgtype: str):
    """The rclpy class of ``pkg/msg/Name``."""
    import importlib

    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class RecorderNode(DescribedNode):
    """Parameters: ``output`` (the bag directory to create; required), ``topics`` (regex),
    ``robots`` (subscribe to ``/robot_<k>/pose`` for k < robots from the start)."""

    PARAM_DOCS = "recorder"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "persmon_recorder"), **kwargs)
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.output = str(self.declare_parameter("output", "").value)
        self.pattern = re.compile(str(self.declare_parameter("topics", DEFAULT_TOPICS).value))
        robots = int(self.declare_parameter("robots", 0).value)
        self.robots, self.visit_publishers = robots, VisitPublishers(self, "recorder")
        if not self.output:
            raise ValueError("output: the bag directory to write is required")
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(self.output, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        # rosbag2 reads custom_data as a map: never leave it empty (rosbags would write null)
        self.writer.set_custom_data("persmon.recorder", "persmon_planner recorder node")
        self.conns: dict[str, Any] = {}
        self.subs: list[Any] = []
        self.count = 0
        self.wall = Clock(clock_type=ClockType.SYSTEM_TIME)
        known = {**KNOWN, **{f"/robot_{k}/pose": "geometry_msgs/msg/PoseStamped" for k in range(robots)}}
        for name, msgtype in known.items():
            if self.pattern.match(name):
                self.subscribe(name, msgtype)
        self.discover()
        self.timer = self.create_timer(0.5, self.discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"recording {self.pattern.pattern} to {self.output}")

    def discover(self) -> None:
        """Subscribe to every matching topic not yet recorded; log once every robot's visit
        publisher is known (the demo starts simulated time after that: a visit sent before is lost)."""
        self.visit_publishers.check(self.robots)
        for name, types in self.get_topic_names_and_types():
            if name in self.conns or not self.pattern.match(name) or not types:
                continue
            self.subscribe(name, types[0])

    def subscribe(self, name: str, msgtype: str) -> None:
        """Add ``name`` to the bag and subscribe to it (serialized messages)."""
        if msgtype not in self.typestore.types:
            self.get_logger().warning(f"not recording {name}: unknown type {msgtype}", throttle_duration_sec=60.0)
            return
        sub_qos, offered = bag_qos(name)
        self.conns[name] = self.writer.add_connection(name, msgtype, typestore=self.typestore,
                                                      offered_qos_profiles=[offered])
        self.subs.append(self.create_subscription(message_class(msgtype), name,
                                                  lambda data, n=name: self.on_message(n, data), sub_qos, raw=True))

    def on_message(self, topic: str, data: bytes) -> None:
        if self.writer is None:
            return
        self.writer.write(self.conns[topic], self.wall.now().nanoseconds, data)
        self.count += 1

    def close(self) -> None:
        """Write the index and metadata.yaml (once)."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
            msg = f"recorder: {self.count} messages on {len(self.conns)} topics in {self.output}"
            log_at_shutdown(self, msg)


def main(args: list[str] | None = None) -> int:
    return spin_node(RecorderNode, args, on_shutdown=lambda n: n.close())


if __name__ == "__main__":
    raise SystemExit(main())
