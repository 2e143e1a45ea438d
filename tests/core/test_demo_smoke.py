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
