"""ros2 launch persmon_planner patrol.launch.py robots:=3 speed:=20 [record:=true] — the demo's nodes.

On a full ROS 2 install.

``motion:=base speed_cv:=0.2 [stop_rate:=R stop_mean:=M]``: each robot drives a ``base_sim``; robot k
and its base run in namespace ``robot_<k>`` (``/robot_<k>/goal_pose``, ``/robot_<k>/odom``).
``engine:=irsim`` (needs ir-sim): one ``base_sim`` drives every robot's base in one ir-sim world.

The node list comes from ``persmon_planner.scenario.patrol_nodes`` (shared with ``persmon demo``).
``viz:=true`` (default) starts the markers node; ``record:=true`` also records a rosbag2 bag (MCAP)
of every persmon topic, /clock, the markers and poses in ``bag`` (default ``persmon_bag_<time>``).

Authenticated by default: a fresh random team key for the run (``team.key``, mode 0600, in ``output_dir``
or else a new ``persmon_run_*`` folder under the system's temporary directory) is handed to every node;
``team_key_file:=FILE`` uses a key of yours, ``auth:=false`` runs without one (docs/reliability.md).
``respawn:=true`` starts a node that dies again (launch's ``respawn``; the clock excepted); with ``output_dir``
the monitor resumes its record and the planner its plan in force.
"""

import tempfile
import time
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from persmon_planner.scenario import patrol_nodes

ARGS = {"robots": "3", "instance": "", "kind": "walks", "algorithm": "", "objective": "random", "seed": "0",
        "speed": "20.0", "stop_at": "0.0", "output_dir": "", "motion": "ideal", "speed_cv": "0.0",
        "stop_rate": "0.0", "stop_mean": "0.0", "max_speed": "1.0", "engine": "kinematic",
        "viz": "true", "record": "false", "bag": "", "auth": "true", "team_key_file": "", "respawn": "false"}


def _team_key(a: dict) -> str:
    """The run's team key file ('' with ``auth:=false``): ``team_key_file``, else a fresh one in the run's folder."""
    from persmon_msgs_json.auth import load_key, write_key

    if a["auth"].lower() not in ("true", "1", "yes"):
        return ""
    if a["team_key_file"]:
        load_key(a["team_key_file"])  # ValueError naming the file
        return str(Path(a["team_key_file"]).resolve())
    folder = Path(a["output_dir"]) if a["output_dir"] else Path(tempfile.mkdtemp(prefix="persmon_run_"))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder.resolve() / "team.key"
    path.unlink(missing_ok=True)
    write_key(path)
    print(f"[persmon launch] team key for this run: {path}")
    return str(path)


def _nodes(context, *args, **kwargs):
    a = {k: LaunchConfiguration(k).perform(context) for k in ARGS}
    record = ""
    if a["record"].lower() in ("true", "1", "yes"):
        record = a["bag"] or time.strftime("persmon_bag_%Y%m%d_%H%M%S")
    specs = patrol_nodes(robots=int(a["robots"]), instance=a["instance"], kind=a["kind"], algorithm=a["algorithm"],
                         objective=a["objective"], seed=int(a["seed"]), speed=float(a["speed"]),
                         stop_at=float(a["stop_at"]), output_dir=a["output_dir"], motion=a["motion"],
                         base_params={**{k: float(a[k]) for k in ("speed_cv", "stop_rate", "stop_mean", "max_speed")},
                                      "engine": a["engine"]},
                         viz=a["viz"].lower() in ("true", "1", "yes"), record=record, team_key_file=_team_key(a))
    # respawn:=true: launch starts a node that dies again (not the clock: time would restart from `start`)
    respawn = a["respawn"].lower() in ("true", "1", "yes")
    return [Node(package=s.package, executable=s.executable, name=s.name, namespace=s.namespace or None,
                 parameters=[s.parameters], output="screen", respawn=respawn and s.executable != "clock",
                 respawn_delay=1.0) for s in specs]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([DeclareLaunchArgument(k, default_value=v) for k, v in ARGS.items()]
                             + [OpaqueFunction(function=_nodes)])
