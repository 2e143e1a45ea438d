"""The persmon command line: plan, evaluate, generate, and one-line errors on bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from persmon_planner.cli import main
from persmon_planner.scenario import default_instance_path

DEFAULT = str(default_instance_path())


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "persmon_planner.cli", *args], capture_output=True, text=True)


def test_plan_then_evaluate(tmp_path, capsys):
    plan = tmp_path / "plan.json"
    assert main(["plan", "latency", DEFAULT, "--algorithm", "tsp-spacing", "-o", str(plan)]) == 0
    doc = json.loads(plan.read_text())
    assert doc["kind"] == "walks" and doc["schema_version"] == 1
    assert {"robot", "walk", "holds", "phase"} <= set(doc["robots"][0])
    capsys.readouterr()
    assert main(["evaluate", DEFAULT, str(plan)]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["feasible"] and ev["violations"] == []
    assert set(ev["latency"]) == {str(i) for i in range(12)}
    assert ev["max_latency"] == max(ev["latency"].values())
    # fewest robots: one fewer would violate min r (tour length / min r rounded up)
    assert len(doc["robots"]) == 3


def test_fixed_robot_count_and_violations(tmp_path, capsys):
    plan = tmp_path / "plan.json"
    assert main(["plan", "latency", DEFAULT, "--algorithm", "latency-walks", "--robots", "1", "-o", str(plan)]) == 0
    capsys.readouterr()
    main(["evaluate", DEFAULT, str(plan)])
    ev = json.loads(capsys.readouterr().out)
    assert not ev["feasible"] and ev["violations"]


def test_generate_round_trip(tmp_path):
    out = tmp_path / "g.yaml"
    assert main(["generate", "latency", "--n", "15", "--seed", "3", "-o", str(out)]) == 0
    from persmon_planner.instance import load_instance

    inst = load_instance(out)
    assert inst.n == 15 and all(v.latency for v in inst.vertices)


@pytest.mark.parametrize("args, needle", [
    (["plan", "latency", "/no/such/file.json"], "not found"),
    (["evaluate", DEFAULT, "/no/such/plan.json"], "not found"),
    (["plan", "latency", DEFAULT, "--robots", "0"], "robots: must be >= 1"),
])
def test_bad_input_one_line(args, needle):
    p = run(*args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("persmon: error:") and needle in lines[0], p.stderr


@pytest.mark.parametrize("doc, needle", [
    ({"vertices": [{"id": 0}, {"id": 1}], "edges": [{"source": 0, "target": 1, "length": -2}]},
     "edges[0].length: must be a finite number >= 0"),
    ({"vertices": [{"id": 0}, {"id": 1}], "edges": [{"source": 0, "target": 5, "length": 2}]},
     "edges[0].target: unknown vertex 5"),
    ({"vertices": [{"id": 0, "latency": 5}, {"id": 1}, {"id": 2}], "edges": [{"source": 0, "target": 1, "length": 2}]},
     "not strongly connected"),
    ({"vertices": [{"id": 0, "lat": 5}], "edges": []}, "vertices[0]: unknown field(s) ['lat']"),
])
def test_bad_instance_rejected_before_work(tmp_path, doc, needle):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(doc))
    p = run("plan", "latency", str(f))
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and needle in p.stderr, p.stderr


def test_bad_plan_vertex(tmp_path):
    f = tmp_path / "plan.json"
    f.write_text(json.dumps({"type": "plan", "schema_version": 1, "kind": "walks",
                             "robots": [{"robot": 0, "walk": [0, 99], "holds": [0, 0]}]}))
    p = run("evaluate", DEFAULT, str(f))
    assert p.returncode == 2 and "robots[0].walk[1]: unknown vertex 99" in p.stderr


TRIANGLE_GRAPH = """3
100
100
0.5
1
2

0
10
10
2
1
E
20
2
N
40

1
50
10
2
0
W
20
2
NW
30

2
10
90
2
0
S
40
1
SE
30
"""


def test_graph_map_with_weight_and_side_file(tmp_path, capsys):
    """A patrolling_sim .graph map (triangle, edge costs 20, 30, 40): ``--graph-latency`` and
    ``--graph-weight`` apply to every vertex, the side file overrides vertex 2.  r = 200 everywhere:
    one robot on the tour of length 90; the side file's r(2) = 80 needs two robots spaced 45 apart,
    and its weight 7 makes the max weighted latency 7 * 45 (2.5 * 90 without it)."""
    g = tmp_path / "tri.graph"
    g.write_text(TRIANGLE_GRAPH)
    side = tmp_path / "side.json"
    side.write_text(json.dumps({"vertices": {"2": {"latency": 80, "weight": 7}}}))
    cases = [((), 1, 90.0, 2.5 * 90, 200.0), (("--graph-side", str(side)), 2, 45.0, 7 * 45.0, 80.0)]
    for extra, robots, lat, weighted, r2 in cases:
        opts = ["--graph-latency", "200", "--graph-weight", "2.5", *extra]
        plan = tmp_path / "plan.json"
        assert main(["plan", "latency", str(g), "--algorithm", "tsp-spacing", *opts, "-o", str(plan)]) == 0
        capsys.readouterr()
        assert main(["evaluate", str(g), str(plan), *opts]) == 0
        ev = json.loads(capsys.readouterr().out)
        assert ev["robots"] == robots and ev["latency"] == {"0": lat, "1": lat, "2": lat}, ev
        assert ev["max_weighted_latency"] == pytest.approx(weighted)
        assert ev["constraint"] == {"0": 200.0, "1": 200.0, "2": r2} and ev["feasible"]


def test_generate_stochastic_plan_markov_best_and_evaluate_chains(tmp_path, capsys):
    """``generate stochastic`` draws the 4.9.1 fields; ``plan markov --start best`` keeps the better of
    the default start and Algorithm 4's tours, so its f is at least each of theirs (same seed);
    ``evaluate`` on the chains file reports that f, and the detection per vertex adds up to it."""
    ev_path = tmp_path / "ev.json"
    assert main(["generate", "stochastic", "--n", "6", "--seed", "2", "-o", str(ev_path)]) == 0
    doc = json.loads(ev_path.read_text())
    assert len(doc["vertices"]) == 6
    for v in doc["vertices"]:
        assert 1 <= v["weight"] <= 10 and v["arrival"] == 1.0
        assert v["duration"]["type"] == "uniform" and v["duration"]["low"] == 0 and 10 <= v["duration"]["high"] <= 20
    f = {}
    for start in ("random", "orienteering-tours", "best"):
        out = tmp_path / f"chains-{start}.json"
        assert main(["plan", "markov", str(ev_path), "--robots", "2", "--start", start, "--seed", "1",
                     "-o", str(out)]) == 0
        capsys.readouterr()
        assert main(["evaluate", str(ev_path), str(out)]) == 0
        ev = json.loads(capsys.readouterr().out)
        assert ev["kind"] == "markov" and ev["robots"] == 2
        assert ev["expected_reward"] == pytest.approx(json.loads(out.read_text())["info"]["expected_reward"])
        f[start] = ev["expected_reward"]
    assert f["best"] >= max(f["random"], f["orienteering-tours"]) - 1e-9, f
    assert f["best"] == pytest.approx(max(f["random"], f["orienteering-tours"])), f


def _moves(P: np.ndarray) -> bool:
    """No absorbing vertex (every P_ii < 1) and one communicating class: the boolean transitive closure of the
    support reaches every vertex from every vertex (computed here, not with the library's classes)."""
    R = (np.asarray(P) > 0) | np.eye(len(P), dtype=bool)
    for _ in range(len(P)):
        R = (R.astype(int) @ R.astype(int)) > 0
    return bool((np.diag(P) < 1.0).all() and R.all())


def test_plan_markov_default_chains_patrol_and_free_keeps_the_parked_thesis_ascent(tmp_path, capsys):
    """Issue 24: on ``generate stochastic --n 16 --seed 4243``, ``plan markov --robots 3 --seed 5`` parked every
    robot (three chains ``[[1.0]]`` on vertices 3, 15 and 14, f = 22.3145, main at 99e7b86).  The default
    (``--chains patrol``) gives chains that move, admissible patrol chains of the distributed agents' rule, each
    on two or more vertices; ``--chains free`` is that same result.  The patrol search is bounded by
    ``--max-evaluations`` (it runs to convergence otherwise: minutes here); every chain it visits is
    admissible, so the property does not depend on the budget."""
    from persmon_planner.instance import load_instance
    from persmon_planner.stochastic.mixing import patrol_violation
    from persmon_planner.stochastic.objective import as_model

    inst_path = tmp_path / "s16.json"
    assert main(["generate", "stochastic", "--n", "16", "--seed", "4243", "-o", str(inst_path)]) == 0
    model = as_model(load_instance(str(inst_path)))
    plans = {}
    for chains, extra in (("patrol", ["--max-evaluations", "300"]), ("free", ["--chains", "free"])):
        out = tmp_path / f"{chains}.json"
        assert main(["plan", "markov", str(inst_path), "--robots", "3", "--seed", "5", "-o", str(out), *extra]) == 0
        plans[chains] = json.loads(out.read_text())
        assert plans[chains]["info"]["chains"] == chains
    capsys.readouterr()
    patrol = plans["patrol"]["robots"]
    assert len(patrol) == 3
    for r in patrol:
        P = np.array(r["matrix"])
        vs = [int(v) for v in r["vertices"]]
        assert len(vs) >= 2 and _moves(P), r
        assert patrol_violation(model.space(vs), P) is None
    free = plans["free"]
    assert [(r["vertices"], r["matrix"]) for r in free["robots"]] == [([3], [[1.0]]), ([15], [[1.0]]), ([14], [[1.0]])]
    assert free["info"]["expected_reward"] == pytest.approx(22.3145, abs=1e-4)
    assert plans["patrol"]["info"]["expected_reward"] < free["info"]["expected_reward"]  # the price of patrolling
    with pytest.raises(SystemExit):
        main(["plan", "markov", str(inst_path), "--robots", "1", "--chains", "parked"])


def test_demo_refuses_a_domain_id_fast_dds_cannot_open(tmp_path):
    """ROS_DOMAIN_ID over 232 would make every node fail on its ports: refused before any node starts."""
    from persmon_planner.demo_processes import check_domain_id

    for ok in ("", "0", "42", "232"):
        check_domain_id({"ROS_DOMAIN_ID": ok})
    for bad in ("233", "237", "-1", "x1"):
        with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
            check_domain_id({"ROS_DOMAIN_ID": bad})
    exe = Path(sys.executable).parent / "persmon"
    p = subprocess.run([str(exe), "demo", "--out", str(tmp_path / "d")], capture_output=True, text=True,
                       timeout=60, env={**os.environ, "ROS_DOMAIN_ID": "237"})
    assert p.returncode != 0 and "ROS_DOMAIN_ID" in p.stderr and "0..232" in p.stderr, p.stderr[-400:]
    assert not (tmp_path / "d" / "logs").exists()  # nothing was started
