from setuptools import find_packages, setup

package_name = "persmon_robot"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # see persmon_planner/setup.py: executables for `ros2 run` in lib/<pkg>/
        ("lib/" + package_name, ["scripts/robot", "scripts/attacker", "scripts/base_sim", "scripts/fleet"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="persmon developers",
    maintainer_email="persmon@example.org",
    description="persmon robot and attacker nodes",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "persmon-robot = persmon_robot.robot_node:main",
            "persmon-attacker = persmon_robot.attacker_node:main",
            "persmon-base-sim = persmon_robot.base_sim_node:main",
            "persmon-fleet = persmon_robot.fleet_node:main",
        ],
    },
)
