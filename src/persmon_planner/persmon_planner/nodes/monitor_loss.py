"""The monitor's loss detection: a robot silent for longer than its plan allows is lost, one heard again
is back, and either asks the planner for a new plan (monitoring.RobotWatch holds the rule).

Monitor parameters: ``loss_timeout`` (sim s without a visit before a robot is lost; 0 = from its plan,
see RobotWatch), ``replan`` (ask for a new plan on a loss or return) and ``replan_delay`` (sim s between
the request and the new plan's start time)."""

from __future__ import annotations

from typing import Any

from persmon_msgs_json import Plan, Status

from ..measurement import recovery_record
from ..monitoring import expected_gaps
from .common import now_s, publish_json


class LossHandling:
    """Mixin of MonitorNode (``watch``, ``inst``, ``replan``, ``replan_delay``, ``status_pub`` live there)."""

    watch: Any
    inst: Any
    replan: bool
    replan_delay: float
    status_pub: Any
    status_log: list
    recovery: dict[str, Any] | None
    get_logger: Any

    def watch_plan(self, plan: Plan) -> None:
        self.watch.set_plan(expected_gaps(self.inst, plan), max(now_s(self), plan.start_time))
        if plan.plan_id > 0:
            self.recovery = recovery_record(self.inst, plan)

    def emit(self, event: str, now: float, **data: Any) -> None:
        self.status_log.append({"event": event, "time": now, **data})
        publish_json(self, self.status_pub, Status(event=event, time=now, data=data))

    def request_replan(self, now: float, reason: str) -> None:
        robots = sorted((set(self.watch.limits) | self.watch.alive) - set(self.watch.lost))
        if self.replan and robots:
            self.emit("replan", now, robots=robots, start_time=now + self.replan_delay, reason=reason)

    def robot_back(self, robot: int, now: float) -> None:
        self.get_logger().warning(f"robot {robot} is back at t={now:g}")
        self.emit("robot_back", now, robot=robot)
        self.request_replan(now, f"robot {robot} back")

    def check_robots(self, now: float) -> None:
        lost = self.watch.check(now)
        for r in lost:
            self.get_logger().warning(f"robot {r} lost at t={now:g}: no visit since t={self.watch.last_seen.get(r)}")
            self.emit("robot_lost", now, robot=r, last_visit=self.watch.last_seen.get(r))
        if lost:
            self.request_replan(now, f"robots {lost} lost")
