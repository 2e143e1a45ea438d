"""``persmon demo --plan FILE`` (issue 24): a plan made with ``persmon plan`` runs on its instance (walks and
Markov chains); one whose vertices or robots do not fit the instance is refused, naming the field."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from persmon_msgs_json import Plan
from persmon_planner.instance import load_instance
from persmon_planner.plan_file import load_plan_file
from persmon_planner.plans import evaluate_walk_plan
from persmon_planner.scenario import default_instance_path

EXE = Path(sys.executable).parent / "persmon"


def make_plan(tmp_path: Path, kind: str, *extra: str) -> Path:
    out = tmp_path / f"{kind}.json"
    p = subprocess.run([str(EXE), "plan", kind, str(default_instance_path()), *extra, "-o", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    return out


def test_plans_that_do_not_fit_are_refused_naming_the_field(tmp_path):
    inst = load_instance(default_instance_path())
    good = json.loads(make_plan(tmp_path, "latency", "--algorithm", "tsp-spacing").read_text())
    cases = {
        "robots[0].walk[1]: unknown vertex": lambda d: d["robots"][0]["walk"].__setitem__(1, "nowhere"),
        "robots[1].robot: duplicate robot id 0": lambda d: d["robots"][1].__setitem__("robot", 0),
        "robots[0].robot: the demo starts robots 0..": lambda d: d["robots"][0].__setitem__("robot", 7),
        "instance_name: the plan is for 'elsewhere'": lambda d: d.__setitem__("instance_name", "elsewhere"),
        "kind: ": lambda d: d.__setitem__("kind", "teleport"),
        "robots: empty": lambda d: d.__setitem__("robots", []),
    }
    for msg, edit in cases.items():
        doc = json.loads(json.dumps(good))
        edit(doc)
        path = tmp_path / "bad.json"
        path.write_text(json.dumps(doc))
        with pytest.raises(ValueError, match=msg.replace("[", r"\[").replace("]", r"\]").replace(".", r"\.")):
            load_plan_file(path, inst)
    path = tmp_path / "ok.json"
    path.write_text(json.dumps(good))
    with pytest.raises(ValueError, match=r"robots: the plan has \d+ robots, --robots asks for 9"):
        load_plan_file(path, inst, robots=9)
    assert load_plan_file(path, inst).robots  # the unedited plan fits
    p = subprocess.run([str(EXE), "demo", "--plan", str(tmp_path / "bad.json"), "--out", str(tmp_path / "d")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode != 0 and "robots: empty" in p.stdout + p.stderr


@pytest.mark.heavy(57)
@pytest.mark.timeout(400)
def test_demo_runs_a_walk_plan_file_and_a_markov_plan_file(tmp_path):
    inst = load_instance(default_instance_path())
    walks = make_plan(tmp_path, "latency", "--algorithm", "tsp-spacing", "--robots", "3")
    out = tmp_path / "w"
    p = subprocess.run([str(EXE), "demo", "--plan", str(walks), "--duration", "600", "--speed", "100", "--pace",
                        "lockstep", "--no-plot", "--out", str(out), "--timeout", "200"], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads((out / "summary.json").read_text())
    given = Plan.from_json(walks.read_text())
    ran = Plan.from_json(s["plans"][0])
    assert [(r.robot, r.walk, r.holds, r.phase) for r in ran.robots] == [(r.robot, r.walk, r.holds, r.phase)
                                                                          for r in given.robots]
    pred = evaluate_walk_plan(inst, given)
    obs = {str(v["vertex"]): v["maximum"] for v in s["latency"]["vertices"]}
    for vid, lat in pred["latency"].items():  # 600 sim s covers the plan's pattern on this instance
        if obs[vid] is not None:
            assert obs[vid] <= lat + 1e-6, vid
    markov = make_plan(tmp_path, "markov", "--robots", "2", "--seed", "1")
    out = tmp_path / "m"
    p = subprocess.run([str(EXE), "demo", "--plan", str(markov), "--duration", "400", "--speed", "100", "--out",
                        str(out), "--no-plot", "--timeout", "200"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads((out / "summary.json").read_text())
    given = Plan.from_json(markov.read_text())
    ran = Plan.from_json(s["plans"][0])
    assert ran.kind == "markov" and [(r.robot, r.vertices, r.matrix) for r in ran.robots] == [
        (r.robot, r.vertices, r.matrix) for r in given.robots]
    assert s["visits"] > 0


@pytest.mark.heavy(44)
@pytest.mark.timeout(300)
def test_demo_runs_a_reactive_plan_file_and_refuses_an_unknown_strategy(tmp_path):
    """A reactive plan (strategy, parameters, start vertices) runs as written: the plan the team ran is the
    file's, and the robots start where it says; an unknown strategy is refused naming ``algorithm``."""
    from persmon_planner.plans import reactive_to_plan

    inst = load_instance(default_instance_path())
    plan = reactive_to_plan(inst, "cr", {0: 3, 1: 8})
    path = tmp_path / "reactive.json"
    path.write_text(plan.to_json())
    bad = json.loads(plan.to_json())
    bad["algorithm"] = "teleport"
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="algorithm"):
        load_plan_file(tmp_path / "bad.json", inst)
    out = tmp_path / "r"
    p = subprocess.run([str(EXE), "demo", "--plan", str(path), "--duration", "400", "--speed", "max", "--no-plot",
                        "--out", str(out), "--timeout", "200"], capture_output=True, text=True, timeout=280)
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads((out / "summary.json").read_text())
    ran = Plan.from_json(s["plans"][0])
    assert ran.kind == "reactive" and ran.algorithm == "cr"
    assert [(r.robot, str(r.start)) for r in ran.robots] == [(0, str(inst.ids[3])), (1, str(inst.ids[8]))]
    rows = (out / "visits.csv").read_text().splitlines()[1:]
    assert len(rows) > 10
