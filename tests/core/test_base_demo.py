"""persmon demo --motion base: robots drive base_sim processes in their namespaces, end to end."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from persmon_msgs_json import Plan
from persmon_planner.instance import load_instance
from persmon_planner.plans import plan_to_walks
from persmon_planner.scenario import default_instance_path
from persmon_robot.motion import WalkMotion


@pytest.mark.heavy(54)
def test_base_demo_runs_end_to_end(tmp_path):
    out = tmp_path / "demo"
    exe = Path(sys.executable).parent / "persmon"
    p = subprocess.run([str(exe), "demo", "--motion", "base", "--speed-cv", "0.2", "--duration", "500",
                        "--speed", "50", "--out", str(out), "--timeout", "200"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    m = re.search(r"base motion: (\d+) of (\d+) gaps", p.stdout)
    assert m and int(m.group(2)) > 20, p.stdout
    inst = load_instance(default_instance_path())
    plan = Plan.from_json(json.loads((out / "summary.json").read_text())["plan"])
    rows = list(csv.DictReader(open(out / "visits.csv")))
    for k, w in plan_to_walks(inst, plan).items():  # every robot went round its walk in order, on noisy times
        got = [r for r in rows if int(r["robot"]) == k]
        want = WalkMotion(inst, w).visits(0.0, 1000.0)
        assert len(got) >= 5
        assert [inst.idx(r["vertex"]) for r in got] == want.vertex[:len(got)].tolist(), k
        arr = np.array([float(r["arrive"]) for r in got])
        dep = np.array([float(r["depart"]) for r in got])
        assert np.allclose(dep, np.maximum(arr, want.depart[:len(got)]))  # schedule keeping
        assert not np.allclose(arr, want.arrive[:len(got)])  # the noise is there
    logs = out / "logs"
    assert "base motion on /robot_0/goal_pose, /robot_0/odom" in "".join(f.read_text() for f in logs.glob("*.log"))


def _violations(out: Path, *extra: str) -> tuple[int, int]:
    exe = Path(sys.executable).parent / "persmon"
    p = subprocess.run([str(exe), "demo", "--motion", "base", "--speed-cv", "0.2", "--duration", "1200",
                        "--speed", "max", "--pace", "lockstep", "--window", "5", "--no-plot", "--out", str(out),
                        "--timeout", "240", *extra],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    m = re.search(r"base motion: (\d+) of (\d+) gaps", p.stdout)
    assert m, p.stdout
    print(p.stdout[-2500:])  # shown when the test fails: plans, stalls, the run's own report
    return int(m.group(1)), int(m.group(2))


@pytest.mark.heavy(109)
def test_risk_plan_has_fewer_violations_on_the_same_noisy_bases(tmp_path):
    """Issue 9: the same noisy run (speed_cv 0.2, the same base seeds) with a plan made by
    ``--risk 0.05`` has fewer gaps over r(v) than the plan for exact travel.  Over 1200 sim s the
    Monte Carlo predicts about 7.6 for the exact-travel plan (15.2 per 2400 s, README) and 0.2 for
    the risk plan, so ``plain > risk`` fails by chance with probability below 1e-3.  (Once in CI the
    risk run had 17 of 70: a base's odometry came a few wall s late on the loaded machine and the
    monitor dropped its robot from the plan; robots now report progress from their base's
    odometry, tests/core/test_schedule_keeper_liveness.py.)  The clock is lockstep (window 5 sim s):
    a robot waiting for its base's late odometry holds time back instead of falling behind, so neither
    run depends on how loaded the machine is (the base reports each arrival at its exact time), nor much on the
    speed: 60x and 120x both gave 7 of 213 and 0 of 137 (71 and 53 wall s); since the bases and robots step on
    the lockstep clock, 120x and full speed both gave 8 of 213 (the plain run: 15.9 and 10.4 wall s, 11.5 and
    11.3 CPU s, against 27.5 and 19.0 at 120x before)."""
    plain, n_plain = _violations(tmp_path / "plain")
    risk, n_risk = _violations(tmp_path / "risk", "--risk", "0.05")
    print(f"exact-travel plan: {plain} of {n_plain} gaps over r(v); --risk 0.05: {risk} of {n_risk}")
    assert n_plain > 100 and n_risk > 100
    assert risk < plain and risk / n_risk <= 0.05
