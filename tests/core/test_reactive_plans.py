"""The reactive plan kind and the team message (persmon_msgs_json), their conversion (plans.py), the
planner's kind inference, and the walk plan's exact idleness block (field_metrics) against hand-worked
cases and a long simulation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from persmon_msgs_json import MessageError, Plan, RobotReactive, TeamMsg, parse_any
from persmon_planner.field_metrics import interference_summary, legs_from_visits, walk_plan_idleness
from persmon_planner.instance import instance_from_dict
from persmon_planner.latency.walks import TimedWalk, expand, visits_in
from persmon_planner.plans import plan_to_reactive, reactive_to_plan


def test_reactive_plan_round_trip():
    p = Plan(kind="reactive", robots=[RobotReactive(0, "a"), RobotReactive(3, 7)], plan_id=2, start_time=5.0,
             algorithm="hcr", params={"start": [0, 7]})
    d = json.loads(p.to_json())
    assert d["kind"] == "reactive" and d["algorithm"] == "hcr" and d["robots"] == [{"robot": 0, "start": "a"},
                                                                                  {"robot": 3, "start": 7}]
    assert Plan.from_json(p.to_json()) == p
    assert "algorithm" not in json.loads(Plan(kind="walks").to_json())  # walk and Markov documents unchanged


@pytest.mark.parametrize("body, field", [
    ('"kind":"reactive","robots":[]', "algorithm: missing"),
    ('"kind":"reactive","algorithm":"","robots":[]', "algorithm: must not be empty"),
    ('"kind":"reactive","algorithm":3,"robots":[]', "algorithm: expected a string"),
    ('"kind":"reactive","algorithm":"cr","params":[1],"robots":[]', "params: expected an object"),
    ('"kind":"reactive","algorithm":"cr","robots":[{"robot":0}]', "robots[0].start: missing"),
    ('"kind":"reactive","algorithm":"cr","robots":[{"robot":0,"start":1.5}]', "robots[0].start: expected a vertex"),
    ('"kind":"reactive","algorithm":"cr","robots":[{"robot":0,"start":1},{"robot":0,"start":2}]',
     "robots[1].robot: duplicate"),
])
def test_reactive_plan_validation_names_the_field(body, field):
    with pytest.raises(MessageError) as e:
        Plan.from_json('{"type":"plan","schema_version":1,' + body + "}")
    assert str(e.value).startswith(field), str(e.value)


def test_team_message_round_trip_and_validation():
    m = TeamMsg(sender=2, time=12.5, kind="bid", data={"vertex": 3, "bid": 1.5}, xy=[1.0, 2.0], plan_id=1)
    assert parse_any(m.to_json()) == m
    for body, field in [('"sender":-1,"time":0,"kind":"visit"', "sender: must be >= 0"),
                        ('"sender":0,"time":0,"kind":""', "kind: expected a non-empty string"),
                        ('"sender":0,"kind":"visit"', "time: missing"),
                        ('"sender":0,"time":0,"kind":"visit","xy":[1]', "xy: expected [x, y]"),
                        ('"sender":0,"time":0,"kind":"visit","data":[]', "data: expected an object")]:
        with pytest.raises(MessageError) as e:
            TeamMsg.from_json('{"type":"team","schema_version":1,' + body + "}")
        assert str(e.value).startswith(field), (body, str(e.value))


def test_plan_to_reactive_checks_ids_and_algorithm(fig31):
    plan = reactive_to_plan(fig31, "cr", {0: 1, 1: 2})
    assert plan_to_reactive(fig31, plan) == {0: 1, 1: 2} and plan.robots[0].start == "b"
    bad = Plan.from_json(plan.to_json().replace('"start":"b"', '"start":"zz"'))
    with pytest.raises(MessageError, match=r"^robots\[0\]\.start: unknown vertex 'zz'"):
        plan_to_reactive(fig31, bad)
    with pytest.raises(MessageError, match="^algorithm: unknown reactive strategy 'tsp'"):
        plan_to_reactive(fig31, Plan.from_json(plan.to_json().replace('"algorithm":"cr"', '"algorithm":"tsp"')))


def test_planner_infers_the_reactive_kind():
    from persmon_planner.nodes.planner_node import PlannerNode

    assert PlannerNode.reactive_kind("walks", "hcr") == "reactive"
    assert PlannerNode.reactive_kind("reactive", "dtap") == "reactive"
    assert PlannerNode.reactive_kind("walks", "tsp-spacing") == "walks"
    with pytest.raises(ValueError, match="^algorithm: 'hcr' is a reactive strategy, not a 'markov'"):
        PlannerNode.reactive_kind("markov", "hcr")
    with pytest.raises(ValueError, match="^algorithm: kind 'reactive' needs one of"):
        PlannerNode.reactive_kind("reactive", "tsp-spacing")


def line(n: int, length: float = 1.0, xy: bool = True):
    return instance_from_dict({"name": "line", "vertices": [{"id": i, "x": float(i) if xy else 0.0, "y": 0.0}
                                                          for i in range(n)],
                               "edges": [{"source": i, "target": i + 1, "length": length} for i in range(n - 1)]})


def test_walk_plan_idleness_hand_worked():
    """One robot going 0 -> 1 -> 2 -> 1 -> 0 on a unit line (period 4): vertex 1 is visited at 1 and 3
    (intervals 2, 2), vertices 0 and 2 every 4.  Vertex means 4, 2, 4: avg 10/3, median 4, worst 4."""
    inst = line(3)
    out = walk_plan_idleness(inst, [TimedWalk([0, 1, 2, 1], [0.0] * 4, 0.0)])
    idl = out["idleness"]
    assert idl["hyperperiod"] == 4.0 and idl["exact"]
    assert {k: (e["mean"], e["stddev"], e["visits"]) for k, e in idl["vertices"].items()} == {
        "0": (4.0, 0.0, 1), "1": (2.0, 0.0, 2), "2": (4.0, 0.0, 1)}
    assert idl["avg"] == pytest.approx(10 / 3) and idl["median"] == 4.0 and idl["worst_avg"] == 4.0
    assert (idl["min"], idl["max"], idl["global_avg"], idl["cycles"]) == (2.0, 4.0, 3.0, 1)
    assert out["interferences"]["count"] == 0  # one robot


def test_walk_plan_idleness_equals_a_long_run():
    """Two robots on walks of periods 6 and 4 (hyperperiod 12): the exact block equals plain statistics over
    many hyperperiods of simulated visits (the same interval pattern repeated)."""
    inst = instance_from_dict({"name": "sq", "vertices": [{"id": i, "x": float(x), "y": float(y)} for i, (x, y)
                                                          in enumerate([(0, 0), (1, 0), (1, 1), (0, 1)])],
                               "edges": [{"source": a, "target": b, "length": w}
                                         for a, b, w in [(0, 1, 1), (1, 2, 2), (2, 3, 1), (3, 0, 2)]]})
    walks = [TimedWalk([0, 1, 2, 3], [0.0] * 4, 0.0), TimedWalk([1, 2], [0.0, 0.0], 1.0)]
    ex = walk_plan_idleness(inst, walks)["idleness"]
    assert ex["hyperperiod"] == 12.0
    per: dict[int, list[float]] = {v: [] for v in range(4)}
    rows = []
    for w in walks:
        v, a, _ = visits_in(expand(inst, w), 0.0, 1200.0)
        rows += list(zip(v.tolist(), a.tolist()))
    last: dict[int, float] = {}
    for v, a in sorted(rows, key=lambda x: x[1]):
        if v in last and a >= 120.0:  # steady state, whole hyperperiods
            per[v].append(a - last[v])
        last[v] = a
    for v in range(4):
        e = ex["vertices"][str(v)]
        assert e["mean"] == pytest.approx(np.mean(per[v])) and e["stddev"] == pytest.approx(np.std(per[v]), abs=1e-9)
        assert e["visits"] * 90 == len(per[v])  # one hyperperiod's worth of the 90 counted
    allx = [x for v in range(4) for x in per[v]]
    assert ex["global_avg"] == pytest.approx(np.mean(allx)) and ex["max"] == max(allx) and ex["min"] == min(allx)


def test_interferences_hand_worked():
    """Robots 0 and 1 on a 10-vertex unit line: 0 from vertex 0 rightwards, 1 from vertex 9 leftwards, at
    unit speed; they meet at 4.5 at t = 4.5 and are within 1 from t = 4 to 5: one encounter, found at the
    first sample in it."""
    xy = line(10).xy
    rows = [(0, v, float(v), float(v)) for v in range(10)] + [(1, 9 - k, float(k), float(k)) for k in range(10)]
    r, v, a, d = zip(*rows)
    legs = legs_from_visits(xy, r, v, a, d)
    assert len(legs) == 2 * (10 + 9)
    out = interference_summary(xy, r, v, a, d, distance=1.0, dt=0.1)
    assert out["count"] == 1 and out["per_robot"] == {"0": 1, "1": 1}
    assert out["events"][0][0] == pytest.approx(4.0, abs=0.1)
    assert interference_summary(xy, r, v, a, d, distance=0.5, dt=0.1)["count"] == 1
    far = [(rr, vv, aa, dd) for rr, vv, aa, dd in rows if rr == 0] + [(1, 9, float(k), float(k)) for k in range(3)]
    r2, v2, a2, d2 = zip(*far)  # robot 1 sits at 9 until t = 2 (its track ends there): no encounter
    assert interference_summary(xy, r2, v2, a2, d2, distance=1.0, dt=0.1)["count"] == 0


def test_interferences_need_positions():
    inst = line(3, xy=False)
    out = interference_summary(inst.xy, [0, 1], [0, 0], [0.0, 0.0], [0.0, 0.0])
    assert out["count"] is None and "no distinct" in out["reason"]


def test_persmon_evaluate_adds_the_idleness_block_for_walks(tmp_path, capsys):
    """``persmon evaluate`` of a walk plan: the latency table as before, beside the idleness block."""
    from persmon_planner.cli import main
    from persmon_planner.instance import save_instance
    from persmon_planner.plans import walks_to_plan

    inst = line(3)
    save_instance(inst, tmp_path / "line.json")
    (tmp_path / "plan.json").write_text(walks_to_plan(inst, [TimedWalk([0, 1, 2, 1], [0.0] * 4, 0.0)]).to_json())
    assert main(["evaluate", str(tmp_path / "line.json"), str(tmp_path / "plan.json")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["latency"] == {"0": 4.0, "1": 2.0, "2": 4.0} and out["max_latency"] == 4.0
    assert out["idleness"]["avg"] == pytest.approx(10 / 3) and out["interferences"]["count"] == 0
    reactive = reactive_to_plan(inst, "hcr", {0: 0})
    (tmp_path / "r.json").write_text(reactive.to_json())
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "line.json"), str(tmp_path / "r.json")]) != 0
    assert "plan: a reactive plan decides as it goes" in capsys.readouterr().err


def test_strategy_params_json_names_the_field():
    """One parser for a strategy's JSON parameters (demo ``--strategy-params``, planner ``params``)."""
    from persmon_planner.plans import strategy_params_json

    assert strategy_params_json("") == {} and strategy_params_json('{"a": 1}') == {"a": 1}
    with pytest.raises(ValueError, match=r"^--strategy-params: not JSON"):
        strategy_params_json("{", "--strategy-params")
    with pytest.raises(ValueError, match=r"^params: expected a JSON object"):
        strategy_params_json("[1]")
