"""persmon_msgs_json under hostile input: only MessageError, naming the field; size limits; authentication."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from persmon_msgs_json import MESSAGES, Limits, MessageError, Plan, RobotWalk, Status, Visit, loads, parse_any
from persmon_msgs_json.auth import AuthError, TeamAuth, canonical, load_key, write_key

VISIT = {"type": "visit", "schema_version": 1, "robot": 0, "vertex": 0, "arrive": 1.0, "depart": 2.0}


def _with(field: str, raw: str) -> str:
    """The visit document with ``field``'s value replaced by raw JSON text."""
    d = {k: v for k, v in VISIT.items() if k != field}
    return json.dumps(d)[:-1] + f', "{field}": {raw}}}'


@pytest.mark.parametrize("doc, start", [
    (_with("arrive", "1" + "0" * 5000), "<document>: not valid JSON"),  # ValueError in json before the fix
    (_with("arrive", "[" * 100_000 + "]" * 100_000), "<document>: nested deeper"),  # RecursionError before
    (_with("arrive", "[" * 40 + "]" * 40), "arrive" + "[0]" * 31 + ": nested deeper than max_depth=32"),
    (_with("arrive", "NaN"), "arrive: nan is not a JSON number"),
    (_with("depart", "-Infinity"), "depart: -inf is not a JSON number"),
    (_with("robot", str(2**64)), "robot: integer out of range"),
    (_with("arrive", "1" + "0" * 400), "arrive: integer out of range"),  # float() would overflow
    (_with("arrive", "1e400"), "arrive: inf is not a JSON number"),
    ('{"robot": 0, "robot": 1, "type": "visit", "schema_version": 1}', "robot: duplicated key"),
    ('{"type": "visit", "schema_version": 1, "x": {"a": 1, "a": 2}}', "x.a: duplicated key"),
    (b"\xff\xfe{}", "<document>: not valid JSON"),
    (_with("vertex", '{"a": 1}'), "vertex: expected a vertex id"),
])
def test_decoding_failures_are_message_errors_naming_the_field(doc, start):
    with pytest.raises(MessageError) as exc:
        Visit.from_json(doc)
    assert str(exc.value).startswith(start), str(exc.value)
    assert len(str(exc.value)) < 400  # a hostile value is never echoed whole


_json = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=10),
    lambda c: st.lists(c, max_size=5) | st.dictionaries(st.text(max_size=5), c, max_size=5), max_leaves=25)


@settings(max_examples=150, deadline=None)
@given(doc=st.one_of(st.text(max_size=300), st.binary(max_size=100), _json.map(json.dumps),
                     st.dictionaries(st.sampled_from(["type", "schema_version", "robot", "vertex", "arrive", "depart",
                                                      "kind", "robots", "document", "event", "time", "data", "op",
                                                      "sender", "payload"]), _json).map(json.dumps)))
def test_any_input_gives_a_message_or_a_message_error(doc):
    for cls in [*MESSAGES.values(), None]:
        try:
            m = parse_any(doc) if cls is None else cls.from_json(doc)
        except MessageError as exc:
            assert str(exc).split(":")[0], exc
        else:
            assert type(m).from_json(m.to_json()) == m


@settings(max_examples=100, deadline=None)
@given(robots=st.lists(st.fixed_dictionaries({"robot": st.integers(-3, 5), "walk": st.lists(_json, max_size=4),
                                              "holds": st.lists(_json, max_size=4), "phase": _json}), max_size=3),
       kind=st.sampled_from(["walks", "markov", 3, None]), start=_json)
def test_plan_documents_of_every_shape(robots, kind, start):
    doc = {"type": "plan", "schema_version": 1, "kind": kind, "robots": robots, "start_time": start}
    try:
        p = Plan.from_json(json.dumps(doc))
    except MessageError:
        return
    assert p.kind == "walks" and all(len(r.walk) == len(r.holds) >= 1 for r in p.robots)


def test_absurd_documents_are_refused_by_size_before_any_work():
    million = '{"type":"instance","schema_version":1,"document":{"edges":[],"vertices":[' + ",".join(
        f'{{"id":{i}}}' for i in range(10**6)) + "]}}"
    with pytest.raises(MessageError, match=r"^<document>: 13888965 bytes, more than max_message_bytes=8388608"):
        parse_any(million)  # refused before decoding
    many = json.dumps({"type": "instance", "schema_version": 1,
                       "document": {"vertices": [{"id": i} for i in range(10**5)], "edges": []}})
    with pytest.raises(MessageError, match=r"^document.vertices: 100000 vertices, more than max_vertices=2000"):
        parse_any(many)  # small enough to decode, refused before anything walks it
    # a walk of 10^7 entries is larger than max_message_bytes: refused before decoding
    walk = '{"type":"plan","schema_version":1,"kind":"walks","robots":[{"robot":0,"walk":[' + ",".join(
        ["1"] * 10**7) + "]}]}"
    with pytest.raises(MessageError, match=r"^<document>: \d+ bytes, more than max_message_bytes"):
        Plan.from_json(walk)
    small = Limits(max_walk_length=10, max_robots=2, max_message_bytes=10**6)
    p = Plan(robots=[RobotWalk(0, list(range(11)), [0.0] * 11)]).to_json()
    with pytest.raises(MessageError, match=r"^robots\[0\].walk: 11 entries, more than max_walk_length=10"):
        Plan.from_json(p, small)
    p = Plan(robots=[RobotWalk(k, [0], [0.0]) for k in range(3)]).to_json()
    with pytest.raises(MessageError, match=r"^robots: 3 robots, more than max_robots=2"):
        Plan.from_json(p, small)
    Plan.from_json(p)  # the defaults take it


# ----------------------------------------------------------------------------- authentication
KEY = b"k" * 32


def _signed(auth: TeamAuth, msg, topic: str = "/persmon/status") -> dict:
    return json.loads(auth.sign_json(msg.to_json(), topic))


def test_signed_messages_verify_and_tampering_is_caught():
    alice, bob = TeamAuth(KEY, "/alice"), TeamAuth(KEY, "/bob")
    doc = _signed(alice, Status(event="replan", time=3.0, data={"robots": [0, 1], "start_time": 9.5}))
    bob.verify(doc, "/persmon/status")
    assert Status.from_json(doc).data["robots"] == [0, 1]  # the auth field does not disturb the schema
    # the MAC is over the canonical form: key order and whitespace do not matter
    bob2 = TeamAuth(KEY, "/bob2")
    bob2.verify(json.loads(json.dumps(doc, indent=3, sort_keys=False)), "/persmon/status")
    assert canonical({"b": 1, "a": [1.5, "x"]}) == b'{"a":[1.5,"x"],"b":1}'
    for change in [lambda d: d["data"].update(robots=[0]), lambda d: d.update(time=3.0000001),
                   lambda d: d["auth"].update(counter=d["auth"]["counter"] + 1),
                   lambda d: d["auth"].update(sender="/carol"), lambda d: d.update(extra=1)]:
        bad = json.loads(json.dumps(doc))
        change(bad)
        with pytest.raises(AuthError) as exc:
            TeamAuth(KEY, "/x").verify(bad, "/persmon/status")
        assert exc.value.kind == "forged" and str(exc.value).startswith("auth:")
    mallory = TeamAuth(b"m" * 32, "/alice")  # the right shape, the wrong key
    with pytest.raises(AuthError, match="bad hmac"):
        TeamAuth(KEY, "/x").verify(_signed(mallory, Status(event="robot_lost", time=1.0)), "/persmon/status")
    with pytest.raises(AuthError) as exc:
        bob.verify(json.loads(Status(event="robot_lost", time=1.0).to_json()), "/persmon/status")
    assert exc.value.kind == "unsigned"
    assert bob.counts == {"accepted": 1, "unsigned": 1, "forged": 0, "replayed": 0}


def test_replays_are_dropped_and_a_restarted_sender_is_accepted():
    alice, bob = TeamAuth(KEY, "/alice", start=1000), TeamAuth(KEY, "/bob")
    m1 = _signed(alice, Visit(robot=0, vertex=1, arrive=1, depart=1), "/persmon/visits")
    m2 = _signed(alice, Visit(robot=0, vertex=2, arrive=2, depart=2), "/persmon/visits")
    s1 = _signed(alice, Status(event="alive", time=1.0), "/persmon/status")
    assert m2["auth"]["counter"] == m1["auth"]["counter"] + 1 == 1001
    bob.verify(m1, "/persmon/visits")
    bob.verify(s1, "/persmon/status")  # its own counter per topic: no false replay across topics
    bob.verify(m2, "/persmon/visits")
    for doc, topic in [(m1, "/persmon/visits"), (m2, "/persmon/visits"), (s1, "/persmon/token")]:
        with pytest.raises(AuthError) as exc:
            bob.verify(doc, topic)
        assert exc.value.kind == "replayed"
    again = TeamAuth(KEY, "/alice")  # a restart: counters start at the wall clock, above the old ones
    bob.verify(_signed(again, Visit(robot=0, vertex=3, arrive=3, depart=3), "/persmon/visits"), "/persmon/visits")
    assert bob.counts["replayed"] == 3 and bob.counts["accepted"] == 4


def test_key_files(tmp_path):
    p = write_key(tmp_path / "team.key")
    assert len(load_key(p)) == 64 and (p.stat().st_mode & 0o777) == 0o600
    (tmp_path / "short").write_text("abc\n")
    with pytest.raises(ValueError, match="team_key_file: .* holds 3 bytes, need at least 16"):
        load_key(tmp_path / "short")
    with pytest.raises(ValueError, match="team_key_file: cannot read"):
        load_key(tmp_path / "missing")


def test_loads_is_what_the_nodes_use():
    assert loads('{"a": [1, 2.5, "x"]}') == {"a": [1, 2.5, "x"]}
    with pytest.raises(MessageError, match="more than max_message_bytes=10"):
        loads("[" + "1," * 10 + "1]", Limits(max_message_bytes=10))
