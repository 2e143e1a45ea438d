"""Another team on the same ROS domain: more than one node publishing the team's plan.

Two ``persmon demo`` runs (or a demo and a test) on one ``ROS_DOMAIN_ID`` hear each other's plans,
visits and progress: the monitor counts visits no robot of its team sent, and loss detection and
the lockstep clock judge robots that are not theirs.  DDS gives no error for it, so the monitor
looks: a team has one planner, so a second publisher of ``/persmon/plan`` means a second team (or a
rogue node; with a team key its plans are dropped, see README "Authentication").  The check is
cheap (a graph query) and runs every ``period`` wall s; the warning names the publishers and the
domain, once per change of the set.

A restart is not a second team: a SIGKILLed planner's endpoint stays in the graph until its DDS lease runs out
(Fast DDS: 20 s), so a planner started again shows up beside its dead self under the same node name.  Two
publishers that share one name are taken for a restart (logged once at info level) for ``restart_lease`` wall
s; still both there after that, they are two live nodes (two teams with the same node names) and warned about.
"""

from __future__ import annotations

import os
import time
from typing import Any

from rclpy.node import Node

from persmon_msgs_json import topics


class DomainWatch:
    def __init__(self, node: Node, period: float = 2.0, restart_lease: float = 30.0) -> None:
        self.node, self.period, self.restart_lease = node, float(period), float(restart_lease)
        self.same_name_since: float | None = None
        self.restarts = 0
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
        if len(key) > 1 and len(set(key)) == 1:  # one name: a restart while the old endpoint has not expired yet
            if self.same_name_since is None:
                self.same_name_since = wall
                self.restarts += 1
                self.node.get_logger().info(f"{key[0]} restarted: its old {topics.PLAN} endpoint is still in the graph "
                                            f"until its DDS lease expires (not a second team)")
            if wall - self.same_name_since <= self.restart_lease:
                return
        else:
            self.same_name_since = None
        if len(key) > 1 and key != self.warned:
            self.warned = key
            self.episodes += 1
            domain = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
            self.node.get_logger().warning(
                f"{len(key)} nodes publish {topics.PLAN} ({', '.join(key)}): a second team (or a rogue node) "
                f"on ROS_DOMAIN_ID={domain}; its plans, visits and progress mix with this team's. "
                "Give each team its own ROS_DOMAIN_ID.")

    def summary(self) -> dict[str, Any]:
        return {"plan_publishers": list(self.publishers), "second_team_episodes": self.episodes,
                "planner_restarts": self.restarts}
