"""Losing a robot (multi-process): the robot's process is killed mid-run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from reference import timed_walks as ref

from persmon_msgs_json import Plan
from persmon_planner.instance import load_instance
from persmon_planner.monitoring import expected_gaps
from persmon_planner.scenario import default_instance_path

WINDOW = 10.0  # lockstep window of the killed-robot run (sim s)


@pytest.mark.heavy(52)
def test_killed_robot_is_detected_and_the_patrol_recovers(tmp_path):
    """A lockstep clock (window W) makes the detection bound independent of the machine's load: until the
    monitor declares robot 2 lost it counts the robot's visits as not yet held, so the progress it reports
    (and with it the clock) stays within W of robot 2's last processed time P; the robot's last visit
    arrived after P - g (g: its longest gap between arrivals), so lost.time - last_visit < g + W however
    long the 2 wall s lease takes to expire on a stalled machine (a free clock at 50x turned each wall
    second of stall into 50 sim s)."""
    out = tmp_path / "lose"
    exe = Path(sys.executable).parent / "persmon"
    p = subprocess.run([str(exe), "demo", "--algorithm", "tsp-spacing", "--duration", "1500", "--speed", "50",
                        "--pace", "lockstep", "--window", str(WINDOW), "--lose-robot", "2",
                        "--lose-at", "150", "--no-plot", "--out", str(out), "--timeout", "240"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "killed robot 2" in p.stdout
    s = json.loads((out / "summary.json").read_text())
    inst = load_instance(default_instance_path())
    first = Plan.from_json(s["plans"][0])
    lost = [e for e in s["status"] if e["event"] == "robot_lost"]
    assert [e["robot"] for e in lost] == [2], s["status"]
    g = expected_gaps(inst, first)[2]
    assert lost[0]["reason"].startswith("liveliness lease expired"), lost  # the kill, not a visit timeout
    assert lost[0]["time"] - lost[0]["last_visit"] < g + WINDOW, (lost, g)
    assert g + WINDOW < 2 * g + float(inst.distance.max()) + 5.0  # well within the visit-timeout limit
    replans = [e for e in s["status"] if e["event"] == "replan"]
    assert replans and replans[0]["robots"] == [0, 1]
    new = Plan.from_json(s["plans"][-1])
    assert new.plan_id >= 1 and sorted(r.robot for r in new.robots) == [0, 1]
    rec = s["recovery"]
    assert rec["every_vertex_visited_after"]
    # the new plan as the robots received it, simulated by the reference: its steady-state latency
    doc = json.loads(default_instance_path().read_text())
    truth = ref.latency(doc, ref.robots_from_plan(new.to_dict()), ref.library_tie(inst))
    assert rec["observed_max_latency"] == pytest.approx(max(ref.as_float(x) for x in truth.values()), abs=1e-6)
    assert rec["predicted_max_latency"] == pytest.approx(rec["observed_max_latency"], abs=1e-6)
    assert "after re-plan" in p.stdout


@pytest.mark.heavy(60)
def test_killed_robot_in_a_distributed_markov_team(tmp_path):
    """4.9.1 instance, 3 robots improving their chains by token passing; robot 2's process is killed after
    they converged.  The planner re-assigns its vertices (4.7.2 additions) starting from the chains the
    robots agreed on, not from plan 0, and the new plan partitions V."""
    from persmon_planner.instance import save_instance
    from persmon_planner.instance.generate import random_stochastic_instance

    inst = random_stochastic_instance(20, seed=1)
    path = tmp_path / "s20.json"
    save_instance(inst, path)
    out = tmp_path / "lose"
    exe = Path(sys.executable).parent / "persmon"
    p = subprocess.run([str(exe), "demo", "--kind", "markov", "--distributed", "--chain-search", "--instance",
                        str(path), "--robots", "3", "--duration", "1200", "--speed", "30", "--lose-robot", "2",
                        "--lose-at", "400", "--no-plot", "--out", str(out), "--timeout", "250"],
                       capture_output=True, text=True, timeout=400)
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads((out / "summary.json").read_text())
    lost = [e for e in s["status"] if e["event"] == "robot_lost"]
    assert [e["robot"] for e in lost] == [2], s["status"]
    new = Plan.from_json(s["plans"][-1])
    assert new.plan_id == 1 and sorted(r.robot for r in new.robots) == [0, 1]
    assert new.info["algorithm"] == "reassign-4.7.2"
    sets = {r.robot: {inst.idx(v) for v in r.vertices} for r in new.robots}
    assert sorted(v for vs in sets.values() for v in vs) == list(range(inst.n))
    # the team view the monitor last reported before the loss: the robots' agreed partition
    agreed = [o for o in s["distributed"]["objective"] if o["time"] < lost[0]["time"]][-1]["partition"]
    first = {r.robot: {inst.idx(v) for v in r.vertices} for r in Plan.from_json(s["plans"][0]).robots}
    for r in (0, 1):
        assert {inst.idx(v) for v in agreed[str(r)]} <= sets[r]
    assert any({inst.idx(v) for v in agreed[str(r)]} != first[r] for r in (0, 1))  # the moves mattered
    assert "re-planning from the agreed chains" in (out / "logs" / "persmon_planner.log").read_text()
