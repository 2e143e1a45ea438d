"""The main job as separate processes: clock, planner, robots and monitor (make demo)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from reference import timed_walks as ref

from persmon_planner.instance import load_instance
from persmon_planner.scenario import default_instance_path


def test_demo_runs_end_to_end(tmp_path):
    out = tmp_path / "demo"
    exe = Path(sys.executable).parent / "persmon"
    p = subprocess.run([str(exe), "demo", "--speed", "80", "--out", str(out)],
                       capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "observed max" in p.stdout and "predicted" in p.stdout
    assert (out / "patrol.png").stat().st_size > 10_000
    summary = json.loads((out / "summary.json").read_text())
    # the plan the robots received, simulated event by event by the reference (no library code but
    # the tie-breaks between equal shortest paths, checked to be shortest)
    doc = json.loads(default_instance_path().read_text())
    plan = json.loads(summary["plan"]) if isinstance(summary["plan"], str) else summary["plan"]
    truth = ref.latency(doc, ref.robots_from_plan(plan), ref.library_tie(load_instance(default_instance_path())))
    obs = {str(v["vertex"]): v["maximum"] for v in summary["latency"]["vertices"]}
    for vid, lat in truth.items():
        assert obs[str(vid)] == pytest.approx(ref.as_float(lat), abs=1e-6), vid
    assert summary["latency"]["violations"] == []
    rows = (out / "visits.csv").read_text().splitlines()
    assert rows[0] == "robot,vertex,arrive,depart,plan_id" and len(rows) > 50


def test_demo_as_fast_as_possible_is_exact(tmp_path):
    """``--speed max``: the lockstep clock (robots stepping on its jumps) on a 4-robot 40-vertex
    instance: every latency equals the reference's, no robot is lost, nothing is re-planned."""
    from persmon_planner.instance import save_instance
    from persmon_planner.instance.generate import draw_latency_constraints, random_knn_instance

    inst_path = tmp_path / "n40.json"
    save_instance(draw_latency_constraints(random_knn_instance(40, seed=1), seed=1), inst_path)
    out = tmp_path / "max"
    exe = Path(sys.executable).parent / "persmon"
    p = subprocess.run([str(exe), "demo", "--instance", str(inst_path), "--algorithm", "latency-walks",
                        "--robots", "4", "--duration", "20000", "--speed", "max", "--window", "1000",
                        "--no-plot", "--out", str(out)], capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stdout + p.stderr
    assert not (out / "patrol.png").exists() and f"wrote {out / 'visits.csv'}" in p.stdout  # --no-plot
    clock = (out / "logs" / "persmon_clock.log").read_text()
    assert "clock: lockstep, maxx" in clock and "reached stop_at=20000" in clock, clock[-500:]
    summary = json.loads((out / "summary.json").read_text())
    plan = summary["plans"][0]
    doc = json.loads(inst_path.read_text())
    truth = ref.latency(doc, ref.robots_from_plan(plan), ref.library_tie(load_instance(inst_path)))
    obs = {str(v["vertex"]): v["maximum"] for v in summary["latency"]["vertices"]}
    for vid, lat in truth.items():
        assert obs[str(vid)] == pytest.approx(ref.as_float(lat), abs=1e-6), vid
    events = [e["event"] for e in summary["status"]]
    assert "robot_lost" not in events and "replan" not in events, events
