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


def test_cut_link_robot_is_lost_replanned_back_and_no_visit_is_lost(tmp_path):
    why = unavailable()
    if why:
        pytest.skip(f"network namespaces unavailable: {why}")
    p = subprocess.run([sys.executable, str(SCRIPT), "--out", str(tmp_path / "netns"), "--timeout", "300"],
                       capture_output=True, text=True, timeout=420, env=dict(os.environ))
    if p.returncode == SKIP:
        pytest.skip(p.stdout.strip())
    # the script checks each claim against the monitor's summary and its own recomputation from visits.csv
    for claim in ("robot lost after the cut", "re-planned for the rest",
                  "latencies meet the new plan until the restore",
                  "robot back after the restore", "re-planned in", "every visit published reached the monitor"):
        assert f"ok   {claim}" in p.stdout, p.stdout + p.stderr
    assert p.returncode == 0, p.stdout + p.stderr
