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


def run_markov(tmp_path, name: str, *args: str) -> tuple[str, float]:
    p = subprocess.Popen([sys.executable, str(SCRIPT), "--kind", "markov", "--robots", "3", "--speed", "30",
                          "--duration", "5400", "--cut-at", "600", "--subnet", "233", "--out", str(tmp_path / name),
                          "--timeout", "700", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=dict(os.environ))
    try:
        stdout, stderr = p.communicate(timeout=800)
    except subprocess.TimeoutExpired:
        p.terminate()
        stdout, stderr = p.communicate(timeout=60)
        pytest.fail("netns_patrol.py --kind markov timed out:\n" + stdout + stderr)
    f = next(float(line.rsplit("=", 1)[1]) for line in stdout.splitlines() if "team objective f =" in line)
    return stdout + stderr, f


@pytest.mark.xfail(reason="found by this test (docs/reliability.md, Limits): after two robots come back a few wall s "
                          "apart the team is re-planned twice and ends with robots on different plans' chains "
                          "(overlapping vertex sets), and its f falls short of a clean run's", strict=False)
def test_markov_team_two_links_cut_for_30_s_loses_no_visit_and_converges(tmp_path):
    """Issue 23: a distributed Markov team, two robots' links cut together for 30 wall s while the token
    circulates: every visit each robot published reaches the monitor, no move is applied on one side only, and
    the ring converges to a team objective within 5 % of a clean run's."""
    why = unavailable()
    if why:
        pytest.skip(f"network namespaces unavailable: {why}")
    if not os.environ.get("PERSMON_SLOW"):
        pytest.skip("two 5,400-sim-s runs (about 6 wall min): set PERSMON_SLOW=1")
    clean, f_clean = run_markov(tmp_path, "clean", "--cut-robots", "none")
    cut, f_cut = run_markov(tmp_path, "cut", "--cut-for", "30")
    for claim in ("every visit published reached the monitor", "the cut robots lost, and only they",
                  "the cut robots back after the restore"):
        assert f"ok   {claim}" in cut, cut
    assert "ok   every visit published reached the monitor" in clean, clean
    assert "ok   no move applied on one side only" in cut, cut
    assert abs(f_cut - f_clean) <= 0.05 * f_clean, (f_cut, f_clean)
