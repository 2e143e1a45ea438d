"""Across hosts: each robot in its own network namespace, one robot's link cut mid-run (tools/netns_patrol.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "tools" / "netns_patrol.py"
sys.path.insert(0, str(SCRIPT.parent))
from netns_patrol import SKIP, unavailable  # noqa: E402


@pytest.mark.xdist_group("machine")  # host network namespaces and links: one such test at a time
def test_cut_link_robot_is_lost_replanned_back_and_no_visit_is_lost(tmp_path):
    why = unavailable()
    if why:
        pytest.skip(f"network namespaces unavailable: {why}")
    # the script's defaults: 3 robots at 100x for 2200 sim s, robot 2's link cut from t = 200 to 1200
    # (about 30 wall s); on a timeout SIGTERM lets it stop the nodes and remove the links
    p = subprocess.Popen([sys.executable, str(SCRIPT), "--out", str(tmp_path / "netns"), "--timeout", "150"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        stdout, stderr = p.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        p.terminate()
        stdout, stderr = p.communicate(timeout=60)
        pytest.fail("netns_patrol.py timed out:\n" + stdout + stderr)
    if p.returncode == SKIP:
        pytest.skip(stdout.strip())
    # the script checks each claim against the monitor's summary and its own recomputation from visits.csv
    for claim in ("robot lost after the cut", "re-planned for the rest",
                  "latencies meet the new plan until the restore",
                  "robot back after the restore", "re-planned in", "every visit published reached the monitor"):
        assert f"ok   {claim}" in stdout, stdout + stderr
    assert p.returncode == 0, stdout + stderr
