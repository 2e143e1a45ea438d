"""The node list of a patrol, in one place: read by ``persmon demo`` and ``launch/patrol.launch.py``."""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any


def default_instance_path() -> Path:
    """The instance shipped inside persmon_planner (12 vertices, constraints and event data)."""
    return Path(str(resources.files("persmon_planner") / "data" / "default_instance.json"))


@dataclass
class NodeSpec:
    """One process: ``ros2 run <package> <executable>`` or the console script ``script``."""

    package: str
    executable: str
    script: str
    name: str
    parameters: dict[str, Any] = field(default_factory=dict)

    def ros_args(self) -> list[str]:
        """``--ros-args -r __node:=name -p k:=v ...`` for a command line."""
        out = ["--ros-args", "-r", f"__node:={self.name}"]
        for k, v in self.parameters.items():
            val = ("true" if v else "false") if isinstance(v, bool) else str(v)
            if isinstance(v, str) and val == "":
                val = "''"
            out += ["-p", f"{k}:={val}"]
        return out


def patrol_nodes(
    *,
    robots: int,
    instance: str = "",
    kind: str = "walks",
    algorithm: str = "",
    objective: str = "random",
    seed: int = 0,
    speed: float = 20.0,
    rate: float = 50.0,
    stop_at: float = 0.0,
    output_dir: str = "",
    report_period: float = 10.0,
    planner_robots: int | None = None,
    robot_params: dict[int, dict[str, Any]] | None = None,
    distributed: bool = False,
    chain_search: bool = False,
    event_rate: float = 1.0,
    estimate: bool = False,
    monitor_params: dict[str, Any] | None = None,
    pace: str = "free",
    window: float = 100.0,
) -> list[NodeSpec]:
    """Clock, planner, ``robots`` robots (ids 0..robots-1) and the monitor, with their parameters.
    ``pace``/``window``: the clock's (``lockstep``: never more than ``window`` sim s ahead of the robots'
    and the monitor's progress; ``speed`` 0 = as fast as that allows)."""
    nodes = [
        NodeSpec("persmon_planner", "clock", "persmon-clock", "persmon_clock",
                 {"speed": float(speed), "rate": float(rate), "stop_at": float(stop_at),
                  "wait_for": robots + 2,  # planner, monitor and every robot listen to /clock
                  "pace": pace, "window": float(window), "participants": robots + 1}),  # they report progress
        NodeSpec("persmon_planner", "planner", "persmon-planner", "persmon_planner",
                 {"instance": instance, "kind": kind, "algorithm": algorithm, "objective": objective,
                  "robots": int(robots if planner_robots is None else planner_robots), "seed": int(seed)}),
        NodeSpec("persmon_planner", "monitor", "persmon-monitor", "persmon_monitor",
                 {"report_period": float(report_period), "output_dir": output_dir, "event_rate": float(event_rate),
                  "estimate": bool(estimate), "expected_lag": 2 * float(window) if pace == "lockstep" else 0.0,
                  **(monitor_params or {})}),
    ]
    for k in range(robots):
        params: dict[str, Any] = {"robot_id": k, "seed": int(seed) * 100 + k, "distributed": bool(distributed),
                                  "chain_search": bool(chain_search), "objective": objective}
        params.update((robot_params or {}).get(k, {}))
        nodes.append(NodeSpec("persmon_robot", "robot", "persmon-robot", f"persmon_robot_{k}", params))
    return nodes
