from glob import glob

from setuptools import find_packages, setup

package_name = "persmon_planner"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["data/*.json", "data/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        # RViz config and Foxglove layout showing /persmon/markers and /robot_<k>/pose
        ("share/" + package_name + "/config", glob("config/*.rviz") + glob("config/*.json")),
        # `ros2 run` only looks in lib/<pkg>/; pip puts console scripts in bin/, so the
        # executables are also shipped as data files (colcon puts console scripts there too).
        ("lib/" + package_name, ["scripts/planner", "scripts/monitor", "scripts/clock", "scripts/viz",
                                   "scripts/recorder", "scripts/world", "scripts/estimator"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="persmon developers",
    maintainer_email="persmon@example.org",
    description="persmon planning library, planner/monitor/clock nodes and the persmon CLI",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "persmon = persmon_planner.cli:main",
            "persmon-planner = persmon_planner.nodes.planner_node:main",
            "persmon-monitor = persmon_planner.nodes.monitor_node:main",
            "persmon-clock = persmon_planner.nodes.clock_node:main",
            "persmon-viz = persmon_planner.nodes.viz_node:main",
            "persmon-recorder = persmon_planner.nodes.recorder_node:main",
            "persmon-world = persmon_planner.nodes.world_node:main",
            "persmon-estimator = persmon_planner.nodes.estimator_node:main",
        ],
    },
)
