"""The demo's --online / --change-* path without processes: what it asks the world and the estimator for,
and what it prints and plots from the monitor's summary (the processes themselves: test_demo_smoke and friends)."""

from __future__ import annotations

import argparse

from persmon_planner import demo
from persmon_planner.instance import save_instance
from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.plans import markov_to_plan
from persmon_planner.replan import region_policies


def test_online_and_change_flags_reach_the_world_and_the_output(tmp_path, monkeypatch, capsys):
    inst = random_stochastic_instance(6, seed=3, size=40)
    path = tmp_path / "ev.json"
    save_instance(inst, path)
    plan = markov_to_plan(inst, region_policies(inst, 2))
    v3, v5 = str(inst.ids[3]), str(inst.ids[5])
    psi3 = float(inst.psi[3])
    params = {"event": "params", "time": 4321.0, "psi": {v3: 2.0 * psi3, v5: float(inst.psi[5])},
              "duration_scale": {v3: 1.0, v5: 2.5}}
    seen = {}

    def fake(args, specs, out, robots):
        seen.update({s.executable: s.parameters for s in specs})
        # what the monitor writes beside its summary: the visits it heard (here two, at vertex 0)
        out.mkdir(parents=True, exist_ok=True)
        (out / "visits.csv").write_text("robot,vertex,arrive,depart,plan_id\n"
                                        f"0,{inst.ids[0]},10.0,11.0,0\n0,{inst.ids[0]},20.0,21.0,0\n")
        return 0, {"plans": [plan.to_dict()], "status": [{"event": "alive", "time": 1.0}, params],
                   "detections": {}, "distributed": {}, "time": 6000.0}

    monkeypatch.setattr(demo, "run_processes", fake)
    ap = argparse.ArgumentParser()
    demo.add_demo_args(ap)
    args = ap.parse_args(["--kind", "markov", "--online", "--change-at", "1000", "--change-psi", "1.5",
                          "--change-duration", "2", "--instance", str(path), "--duration", "6000",
                          "--out", str(tmp_path / "o")])
    assert demo.run_demo(args) == 0
    world = seen["world"]
    assert world["change_at"] == 1000.0 and world["change_psi_factor"] == 1.5 and world["change_duration_factor"] == 2.0
    assert "estimator" in seen and "change_at" not in seen["monitor"] and "estimate" not in seen["monitor"]
    assert seen["estimator"]["event_rate"] == seen["world"]["event_rate"] == seen["monitor"]["event_rate"]
    out = capsys.readouterr().out
    # the last published estimates, only the changes above 10 %: psi at vertex 3 doubled, duration at 5
    assert (f"online: 1 parameter updates, the last at t=4321: psi({v3}) {psi3:.3g} -> {2 * psi3:.3g}, "
            f"duration({v5}) x2.50") in out, out
    assert (tmp_path / "o" / "online.png").stat().st_size > 5_000
