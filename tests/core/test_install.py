"""Set-up checks: ament markers and lib/<pkg>/<exe> executables, in the venv and after colcon build."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

PACKAGES = {"persmon_msgs_json": [],
            "persmon_planner": ["planner", "monitor", "clock", "viz", "recorder", "world", "estimator"],
            "persmon_robot": ["robot", "attacker", "base_sim", "fleet"]}
CONSOLE = ["persmon", "persmon-planner", "persmon-robot", "persmon-monitor", "persmon-clock", "persmon-viz",
           "persmon-recorder", "persmon-base-sim", "persmon-world", "persmon-estimator", "persmon-fleet"]


def _check_prefix(prefix: Path) -> None:
    for pkg, exes in PACKAGES.items():
        assert (prefix / "share/ament_index/resource_index/packages" / pkg).is_file(), pkg
        assert (prefix / "share" / pkg / "package.xml").is_file(), pkg
        for exe in exes:
            p = prefix / "lib" / pkg / exe
            assert p.is_file() and os.access(p, os.X_OK), p


def test_venv_install_layout():
    prefix = Path(sys.prefix)
    _check_prefix(prefix)
    for c in CONSOLE:
        assert (prefix / "bin" / c).is_file(), c
    assert (prefix / "share/persmon_planner/launch/patrol.launch.py").is_file()
    assert (prefix / "share/persmon_planner/config/persmon.rviz").is_file()
    assert (prefix / "share/persmon_planner/config/persmon.foxglove.json").is_file()


def test_ament_index_resolves_like_ros2_run():
    """`ros2 run persmon_planner planner` = <prefix of persmon_planner>/lib/persmon_planner/planner."""
    from ament_index_python.packages import get_package_prefix

    env_prefixes = os.environ.get("AMENT_PREFIX_PATH", "")
    assert env_prefixes, "AMENT_PREFIX_PATH must point at the venv (the Makefile sets it)"
    for pkg, exes in PACKAGES.items():
        prefix = Path(get_package_prefix(pkg))
        for exe in exes:
            assert (prefix / "lib" / pkg / exe).is_file()


def test_lib_executable_runs_the_node(tmp_path):
    """The lib/<pkg>/planner executable starts the node: on a missing instance it logs and keeps running."""
    exe = Path(sys.prefix) / "lib/persmon_planner/planner"
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}", ROS_LOG_DIR=str(tmp_path))
    log = tmp_path / "planner.out"
    with open(log, "w") as fh:
        p = subprocess.Popen([str(exe), "--ros-args", "-p", "instance:=/no/such.json"], stdout=fh,
                             stderr=subprocess.STDOUT, text=True, env=env)
    try:  # progress made explicit: the node has logged the bad instance (however slow the machine) ...
        end = time.monotonic() + 90.0
        while time.monotonic() < end and p.poll() is None and "invalid instance" not in log.read_text():
            time.sleep(0.2)
        out = log.read_text()
        assert "invalid instance '/no/such.json'" in out and "not found" in out, out
        time.sleep(1.0)  # ... and is still running after it
        assert p.poll() is None, "node exited on a bad instance: " + log.read_text()
    finally:
        p.send_signal(2)
        p.wait(timeout=30)


@pytest.mark.skipif(shutil.which("colcon") is None and not (Path(sys.prefix) / "bin/colcon").exists(),
                    reason="colcon not installed")
@pytest.mark.heavy(50)
@pytest.mark.xdist_group("machine")  # a full colcon build: beside the other whole-machine tests, not with them
def test_colcon_build(tmp_path, root):
    colcon = shutil.which("colcon") or str(Path(sys.prefix) / "bin/colcon")
    r = subprocess.run([colcon, "--log-base", str(tmp_path / "log"), "build", "--base-paths",
                        str(root / "ros2_ws/src"), "--build-base", str(tmp_path / "build"), "--install-base",
                        str(tmp_path / "install")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "3 packages finished" in r.stdout
    for pkg in PACKAGES:  # colcon's default is an isolated prefix per package
        prefix = tmp_path / "install" / pkg
        assert (prefix / "share/ament_index/resource_index/packages" / pkg).is_file()
        for exe in PACKAGES[pkg]:
            assert os.access(prefix / "lib" / pkg / exe, os.X_OK)
    assert (tmp_path / "install/persmon_planner/lib/persmon_planner/persmon-planner").is_file()
