"""ros2 launch persmon_planner patrol.launch.py robots:=3 speed:=20 [record:=true] — the demo's nodes.

On a full ROS 2 install.

``motion:=base speed_cv:=0.2 [stop_rate:=R stop_mean:=M]``: each robot drives a ``base_sim``; robot k
and its base run in namespace ``robot_<k>`` (``/robot_<k>/goal_pose``, ``/robot_<k>/odom``).
``engine:=irsim`` (needs ir-sim): one ``base_sim`` drives every robot's base in one ir-sim world; with a
reactive ``algorithm`` its speed and arrival rules are the demo's (``demo_reactive.reactive_motion_params``;
``max_speed`` is then the one that makes the instance's lengths the nominal times).

``algorithm:=hcr`` (or any of the field's reactive strategies; ``kind`` is then ``reactive``): each robot
decides on arrival; ``comm_loss:=0.5 comm_delay:=D comm_range:=R`` set the robots' comm model (what they tell
each other, not the visits), ``interference_distance:=2`` the monitor's, ``params:='{...}'`` the strategy's.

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
        "viz": "true", "record": "false", "bag": "", "comm_loss": "0.0", "comm_delay": "0.0", "comm_range": "0.0",
        "interference_distance": "2.0", "params": "{}", "auth": "true", "team_key_file": "", "respawn": "false"}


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


def _reactive_motion(a: dict, kind: str) -> tuple[dict, dict]:
    """(base_sim, robot) parameters of a reactive plan on bases, as ``persmon demo`` sets them
    (``demo_reactive.reactive_motion_params``: arrival at rest; on ir-sim its speed, ``beside`` and
    ``await_goal``); nothing for other plans or ideal motion."""
    if kind != "reactive" or a["motion"] != "base":
        return {}, {}
    from persmon_planner.demo_reactive import reactive_motion_params
    from persmon_planner.instance import load_instance
    from persmon_planner.scenario import default_instance_path

    inst = load_instance(a["instance"] or default_instance_path())
    return reactive_motion_params(inst, a["engine"])


def _nodes(context, *args, **kwargs):
    a = {k: LaunchConfiguration(k).perform(context) for k in ARGS}
    record = ""
    if a["record"].lower() in ("true", "1", "yes"):
        record = a["bag"] or time.strftime("persmon_bag_%Y%m%d_%H%M%S")
    from persmon_planner.strategies import REACTIVE_ALGORITHMS

    kind = "reactive" if a["algorithm"] in REACTIVE_ALGORITHMS and a["kind"] == "walks" else a["kind"]
    comm = {k: float(a[k]) for k in ("comm_loss", "comm_delay", "comm_range")}
    base_extra, robot_extra = _reactive_motion(a, kind)
    specs = patrol_nodes(robots=int(a["robots"]), instance=a["instance"], kind=kind, algorithm=a["algorithm"],
                         objective=a["objective"], seed=int(a["seed"]), speed=float(a["speed"]),
                         stop_at=float(a["stop_at"]), output_dir=a["output_dir"], motion=a["motion"],
                         base_params={**{k: float(a[k]) for k in ("speed_cv", "stop_rate", "stop_mean", "max_speed")},
                                      "engine": a["engine"], **base_extra},
                         viz=a["viz"].lower() in ("true", "1", "yes"), record=record, team_key_file=_team_key(a),
                         robot_params={k: {**comm, **robot_extra} for k in range(int(a["robots"]))},
                         planner_params={"params": a["params"]},
                         monitor_params={"interference_distance": float(a["interference_distance"])})
    # respawn:=true: launch starts a node that dies again (not the clock: time would restart from `start`)
    respawn = a["respawn"].lower() in ("true", "1", "yes")
    return [Node(package=s.package, executable=s.executable, name=s.name, namespace=s.namespace or None,
                 parameters=[s.parameters], output="screen", respawn=respawn and s.executable != "clock",
                 respawn_delay=1.0) for s in specs]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([DeclareLaunchArgument(k, default_value=v) for k, v in ARGS.items()]
                             + [OpaqueFunction(function=_nodes)])
