"""Another team on the same ROS domain: more than one node publishing the team's plan.

Two ``persmon demo`` runs (or a demo and a test) on one ``ROS_DOMAIN_ID`` hear each other's plans,
visits and progress: the monitor counts visits no robot of its team sent, and loss detection and
the lockstep clock judge robots that are not theirs.  DDS gives no error for it, so the monitor
looks: a team has one planner, so a second publisher of ``/persmon/plan`` means a second team (or a
rogue node; with a team key its plans are dropped, see README "Authentication").  The check is
cheap (a graph query) and runs every ``period`` wall s; the warning names the publishers and the
domain, once per change of the set.
"""

from __future__ import annotations

import os
import time
from typing import Any

from rclpy.node import Node

from persmon_msgs_json import topics


class DomainWatch:
    def __init__(self, node: Node, period: float = 2.0) -> None:
        self.node, self.period = node, float(period)
        self.last_check = -float("inf")
        self.publishers: list[str] = []
        self.warned: tuple[str, ...] = ()
        self.episodes = 0

    def check(self) -> None:
        """Call on each tick; queries the graph at most every ``period`` wall s."""
        wall = time.monotonic()
        if wall - self.last_check < self.period:
            return
        self.last_check = wall
        infos = self.node.get_publishers_info_by_topic(topics.PLAN)
        self.publishers = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
        key = tuple(self.publishers)
        if len(key) > 1 and key != self.warned:
            self.warned = key
            self.episodes += 1
            domain = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
            self.node.get_logger().warning(
                f"{len(key)} nodes publish {topics.PLAN} ({', '.join(key)}): a second team (or a rogue node) "
                f"on ROS_DOMAIN_ID={domain}; its plans, visits and progress mix with this team's. "
                "Give each team its own ROS_DOMAIN_ID.")

    def summary(self) -> dict[str, Any]:
        return {"plan_publishers": list(self.publishers), "second_team_episodes": self.episodes}
