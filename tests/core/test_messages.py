"""persmon_msgs_json: round trips and errors that name the field."""

from __future__ import annotations

import json

import pytest

from persmon_msgs_json import (
    Detection,
    Instance,
    LatencyReport,
    Limits,
    MessageError,
    Plan,
    RobotChain,
    RobotWalk,
    Token,
    VertexLatency,
    Visit,
    Visits,
    parse_any,
    visit_list,
)


def test_round_trips():
    msgs = [
        Visit(robot=1, vertex="a", arrive=1.5, depart=2.0, plan_id=3),
        Plan(kind="walks", robots=[RobotWalk(0, ["a", "b"], [0.0, 1.0], 0.5)], plan_id=2, start_time=10.0),
        Plan(kind="markov", robots=[RobotChain(0, [1, 2], [[0.5, 0.5], [1.0, 0.0]])]),
        LatencyReport(time=3.0, vertices=[VertexLatency("a", None, 1.0, 2.0, 4)], max_latency=2.0),
        Detection(kind="summary", time=1.0, data={"events": 3}),
        Token(op="propose", sender=1, receiver=2, seq=4, round=1, payload={"move": "exchange"}),
        Instance(document={"vertices": [{"id": 0}], "edges": []}),
        Visits(robot=2, visits=[Visit(robot=2, vertex="a", arrive=1.0, depart=1.5, plan_id=1),
                                Visit(robot=2, vertex=7, arrive=4.0, depart=4.0, plan_id=1)]),
    ]
    for m in msgs:
        back = type(m).from_json(m.to_json())
        assert back == m
        assert parse_any(m.to_json()) == m
        assert json.loads(m.to_json())["schema_version"] == 1


@pytest.mark.parametrize("doc, field", [
    ('{"type":"visit","schema_version":1,"vertex":"a","arrive":1,"depart":2}', "robot: missing"),
    ('{"type":"visit","schema_version":1,"robot":0,"vertex":"a","arrive":3,"depart":2}', "depart: must be >= arrive"),
    ('{"type":"visit","schema_version":1,"robot":-1,"vertex":"a","arrive":1,"depart":2}', "robot: must be >= 0"),
    ('{"type":"visit","schema_version":1,"robot":0,"vertex":[1],"arrive":1,"depart":2}',
     "vertex: expected a vertex id"),
    ('{"type":"visit","schema_version":2,"robot":0,"vertex":1,"arrive":1,"depart":2}', "schema_version: expected 1"),
    ('{"type":"plan","schema_version":1,"kind":"tours","robots":[]}', "kind: expected 'walks', 'markov' or 'reactive'"),
    ('{"type":"plan","schema_version":1,"kind":"walks","robots":[{"robot":0,"walk":["a"],"holds":[1,2]}]}',
     "robots[0].holds: expected 1 values"),
    ('{"type":"plan","schema_version":1,"kind":"markov","robots":[{"robot":0,"vertices":[1,2],'
     '"matrix":[[0.5,0.4],[1,0]]}]}', "robots[0].matrix[0]: row must sum to 1"),
    ('{"type":"plan","schema_version":1,"kind":"walks","robots":[{"robot":0,"walk":["a"],"holds":[-1]}]}',
     "robots[0].holds[0]: must be >= 0"),
    ("not json", "<document>: not valid JSON"),
    ("[1, 2]", "<document>: expected an object"),
    ('{"type":"plan","schema_version":1,"kind":"walks","robots":[]}', "type: expected 'visit'"),
])
def test_errors_name_the_field(doc, field):
    cls = Plan if '"plan"' in doc and "expected 'visit'" not in field else Visit
    with pytest.raises(MessageError) as exc:
        cls.from_json(doc)
    assert str(exc.value).startswith(field.split(":")[0]), str(exc.value)
    assert field in str(exc.value)


def test_infinite_values_travel_as_null():
    rep = LatencyReport(time=1.0, vertices=[VertexLatency("a", float("inf"), 0.0, None, 0)])
    d = json.loads(rep.to_json())
    assert d["vertices"][0]["constraint"] is None


def test_visits_batch_fields_limits_and_expansion():
    one = Visit(robot=3, vertex="b", arrive=2.0, depart=2.5, plan_id=4)
    batch = Visits(robot=3, visits=[one, Visit(robot=3, vertex="c", arrive=5.0, depart=6.0, plan_id=4)])
    doc = json.loads(batch.to_json())
    # each entry is a visit without ``robot``: the batch names the robot once
    assert doc["type"] == "visits" and doc["robot"] == 3 and [set(e) for e in doc["visits"]] == [
        {"vertex", "arrive", "depart", "plan_id"}] * 2
    assert visit_list(Visits.from_json(batch.to_json())) == batch.visits and visit_list(one) == [one]
    head = '{"type":"visits","schema_version":1,"robot":0,"visits":'
    for body, field in [('[{"vertex":1,"arrive":3,"depart":2}]', "visits[0].depart: must be >= arrive"),
                        ('[{"vertex":1,"arrive":1,"depart":2},{"arrive":1,"depart":2}]', "visits[1].vertex: missing"),
                        ('[{"vertex":1,"arrive":-1,"depart":2}]', "visits[0].arrive: must be >= 0"),
                        ('{"vertex":1}', "visits: expected a list")]:
        with pytest.raises(MessageError, match=field.replace("[", r"\[").replace("]", r"\]")):
            Visits.from_json(head + body + "}")
    with pytest.raises(MessageError, match="visits: 3 visits, more than max_walk_length=2"):
        Visits.from_json(head + "[" + ",".join(
            ['{"vertex":1,"arrive":1,"depart":1}'] * 3) + "]}", Limits(max_walk_length=2))
