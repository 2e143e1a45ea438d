"""ros2 launch persmon_planner patrol.launch.py robots:=3 speed:=20 [record:=true] — the demo's nodes.

On a full ROS 2 install.

``motion:=base speed_cv:=0.2 [stop_rate:=R stop_mean:=M]``: each robot drives a ``base_sim``; robot k
and its base run in namespace ``robot_<k>`` (``/robot_<k>/goal_pose``, ``/robot_<k>/odom``).
``engine:=irsim`` (needs ir-sim): one ``base_sim`` drives every robot's base in one ir-sim world.

``algorithm:=hcr`` (or any of the field's reactive strategies; ``kind`` is then ``reactive``): each robot
decides on arrival; ``comm_loss:=0.5 comm_delay:=D comm_range:=R`` set the robots' comm model (what they tell
each other, not the visits), ``interference_distance:=2`` the monitor's, ``params:='{...}'`` the strategy's.

The node list comes from ``persmon_planner.scenario.patrol_nodes`` (shared with ``persmon demo``).
``viz:=true`` (default) starts the markers node; ``record:=true`` also records a rosbag2 bag (MCAP)
of every persmon topic, /clock, the markers and poses in ``bag`` (default ``persmon_bag_<time>``).
"""

import time

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from persmon_planner.scenario import patrol_nodes

ARGS = {"robots": "3", "instance": "", "kind": "walks", "algorithm": "", "objective": "random", "seed": "0",
        "speed": "20.0", "stop_at": "0.0", "output_dir": "", "motion": "ideal", "speed_cv": "0.0",
        "stop_rate": "0.0", "stop_mean": "0.0", "max_speed": "1.0", "engine": "kinematic",
        "viz": "true", "record": "false", "bag": "", "comm_loss": "0.0", "comm_delay": "0.0", "comm_range": "0.0",
        "interference_distance": "2.0", "params": "{}"}


def _nodes(context, *args, **kwargs):
    a = {k: LaunchConfiguration(k).perform(context) for k in ARGS}
    record = ""
    if a["record"].lower() in ("true", "1", "yes"):
        record = a["bag"] or time.strftime("persmon_bag_%Y%m%d_%H%M%S")
    from persmon_planner.strategies import REACTIVE_ALGORITHMS

    kind = "reactive" if a["algorithm"] in REACTIVE_ALGORITHMS and a["kind"] == "walks" else a["kind"]
    comm = {k: float(a[k]) for k in ("comm_loss", "comm_delay", "comm_range")}
    specs = patrol_nodes(robots=int(a["robots"]), instance=a["instance"], kind=kind, algorithm=a["algorithm"],
                         objective=a["objective"], seed=int(a["seed"]), speed=float(a["speed"]),
                         stop_at=float(a["stop_at"]), output_dir=a["output_dir"], motion=a["motion"],
                         base_params={**{k: float(a[k]) for k in ("speed_cv", "stop_rate", "stop_mean", "max_speed")},
                                      "engine": a["engine"]},
                         viz=a["viz"].lower() in ("true", "1", "yes"), record=record,
                         robot_params={k: dict(comm) for k in range(int(a["robots"]))},
                         planner_params={"params": a["params"]},
                         monitor_params={"interference_distance": float(a["interference_distance"])})
    return [Node(package=s.package, executable=s.executable, name=s.name, namespace=s.namespace or None,
                 parameters=[s.parameters], output="screen") for s in specs]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([DeclareLaunchArgument(k, default_value=v) for k, v in ARGS.items()]
                             + [OpaqueFunction(function=_nodes)])
