"""Hostile input: every subscription of every node survives any string, and a refused message changes nothing.

Each node's subscription callbacks are called directly (the callback rclpy would run) with
documents hypothesis derives from the real messages of a running patrol: mutated fields (huge and
deep values, NaN and Infinity, wrong types, unknown vertices and robots), deleted and duplicated
keys, arbitrary text, numbers too long to convert, nesting past the recursion limit, enormous
arrays.  Checked after every document: no exception escapes; the node's guard counts no *error*
(an exception other than the MessageError / InstanceError that name a field: a bug); when the
message was refused, a fingerprint of the node's whole state is unchanged.  After each run of
documents the node still does its job on a valid message.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
from typing import Any

import numpy as np
import pytest
import rclpy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from persmon_msgs_json import DetectionReport, Status, Token, TruthEvent, TruthEvents, Visit, Visits, topics
from persmon_msgs_json import Instance as InstanceMsg
from persmon_planner.instance import instance_to_dict
from persmon_planner.message_checks import LEAD, horizon
from persmon_planner.nodes.common import guard, now_s
from persmon_planner.nodes.estimator_node import EstimatorNode
from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_planner.nodes.world_node import WorldNode
from persmon_planner.plans import plan_to_chains
from persmon_robot.attacker_node import AttackerNode
from persmon_robot.robot_node import RobotNode

# one worker runs this module: its module-scoped fixture (a demo run or a team of nodes) is built once, not
# once per pytest-xdist worker
pytestmark = pytest.mark.xdist_group("test_hostile_input")


SETTINGS = settings(max_examples=30, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture])


# ----------------------------------------------------------------------------- node state
def fingerprint(obj: Any, path: frozenset[int] = frozenset()) -> Any:
    """A comparable image of an object's data (ROS handles reduced to their type), to any depth; an
    object met again inside itself (a cycle) is marked, not followed."""
    if obj is None or isinstance(obj, (bool, int, float, str, bytes)):
        return ("nan",) if isinstance(obj, float) and obj != obj else obj
    if id(obj) in path:
        return ("cycle", type(obj).__name__)
    depth = path | {id(obj)}
    if isinstance(obj, np.ndarray):
        return ("nd", obj.shape, obj.dtype.str, hashlib.sha1(np.ascontiguousarray(obj).tobytes()).hexdigest())
    if isinstance(obj, np.generic):
        return fingerprint(obj.item(), depth)
    if isinstance(obj, dict):
        return ("dict", tuple((repr(k), fingerprint(v, depth)) for k, v in obj.items()))
    if isinstance(obj, (list, tuple)) or type(obj).__name__ == "deque":
        return (type(obj).__name__, tuple(fingerprint(v, depth) for v in obj))
    if isinstance(obj, (set, frozenset)):
        return ("set", tuple(sorted(repr(v) for v in obj)))
    if isinstance(obj, Node):  # a node another object refers to (e.g. the monitor's MonitorLiveness): a handle
        return type(obj).__name__
    mod = type(obj).__module__ or ""
    if type(obj).__name__ == "StochasticModel":  # derived from the instance (fingerprinted itself), and large
        return "StochasticModel"
    if mod.startswith("persmon") and hasattr(obj, "__dict__"):
        cached = _cached(type(obj))  # lazily computed, derived values: filling them in is no change
        return (type(obj).__name__, fingerprint({k: v for k, v in vars(obj).items()
                                                 if not k.startswith("__") and k not in cached}, depth))
    if hasattr(obj, "bit_generator"):  # numpy Generator: its state
        return ("rng", repr(obj.bit_generator.state))
    return type(obj).__name__


@functools.cache
def _cached(cls: type) -> frozenset[str]:
    return frozenset(k for c in cls.__mro__ for k, v in vars(c).items() if isinstance(v, functools.cached_property))


def node_state(node) -> Any:
    return fingerprint({k: v for k, v in vars(node).items() if not k.startswith("_")})


def deliver(node, topic: str, text: str) -> None:
    subs = [s for s in node.subscriptions if s.topic_name == topic]
    assert subs, f"{node.get_name()} does not subscribe to {topic}"
    for s in subs:
        s.callback(String(data=text))


def feed_and_check(node, topic: str, text: str) -> str:
    """Deliver one document; assert no bug surfaced and that a refusal changed nothing."""
    g = guard(node)
    before = dict(g.counts.get(topic, {"accepted": 0, "refused": 0, "errors": 0}))
    fp = node_state(node)
    deliver(node, topic, text)
    after = g.counts[topic]
    assert after["errors"] == before["errors"], f"{node.get_name()} on {topic}: {g.last_error}\n{text[:300]}"
    if after["refused"] > before["refused"]:
        assert node_state(node) == fp, f"{node.get_name()} changed state on a refused message: {text[:300]}"
        return "refused"
    return "accepted"


def assert_sane(who: str, node, doc: str) -> None:
    """What an accepted document may leave in a node (persmon_planner.message_checks): every time it
    keeps within the run's horizon, every vertex one of the instance's, every robot one of the plan's."""
    limit = horizon(now_s(node), 0.0) + 1e-9
    why = f"{who} kept an absurd value from an accepted document: {doc[:300]}"
    if who == "monitor":
        tr = node.tracker
        limit = horizon(now_s(node), node.plan.start_time if node.plan is not None else 0.0)
        assert all(0 <= t <= limit for t in tr.arrive + tr.depart), why
        assert all(0 <= v < node.inst.n for v in tr.vertex), why
        robots = {r["robot"] for p in node.plans for r in p["robots"]}
        assert set(tr.robot) <= robots, why
        assert all(e["time"] <= limit for e in node.status_log), why
        assert node.plan is None or node.plan.start_time <= limit, why
    elif who == "robot":
        limit = horizon(now_s(node), max([sg[0] for sg in node.segments], default=0.0))
        assert all(sg[0] <= limit for sg in node.segments), why
        assert all(t <= limit for t in node.beats.values()), why
        assert set(node.beats) <= node.run_robots | {node.robot_id}, why
    elif who == "planner":
        assert node.plan.start_time <= limit, why
    elif who in ("world", "attacker"):
        seen = node.visits if who == "world" else node.seen
        assert all(0 <= v < node.inst.n and t <= limit for v, t in seen), why
    elif who == "estimator":
        assert all(t <= limit for t in node.arr), why


# ----------------------------------------------------------------------------- a patrol's messages
class Team:
    """Planner, monitor, robot 0 (and an attacker) holding the first plan; the messages they exchange."""

    def __init__(self, kind: str) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        c = self.context
        if kind == "walks":
            self.planner = PlannerNode(context=c, parameter_overrides=[Parameter("robots", value=3)])
            robot_params = [Parameter("robot_id", value=0)]
        else:
            self.planner = PlannerNode(context=c, parameter_overrides=[Parameter("robots", value=2), Parameter(
                "kind", value="markov"), Parameter("algorithm", value="regions")])
            robot_params = [Parameter("robot_id", value=0), Parameter("distributed", value=True)]
        self.monitor = MonitorNode(context=c, parameter_overrides=[Parameter("event_rate", value=0.0)])
        self.robot = RobotNode(context=c, parameter_overrides=robot_params)
        self.attacker = AttackerNode(context=c, parameter_overrides=[Parameter("robot", value=0)])
        self.world = WorldNode(context=c)
        self.estimator = EstimatorNode(context=c)
        self.nodes = [self.planner, self.monitor, self.robot, self.attacker, self.world, self.estimator]
        inst, plan = self.planner.inst, self.planner.plan
        self.inst = inst
        self.instance_doc = InstanceMsg(document=instance_to_dict(inst)).to_dict()
        self.plan_doc = plan.to_dict()
        for n in (self.monitor, self.robot, self.attacker, self.world, self.estimator):
            for s in n.subscriptions:
                if s.topic_name == topics.INSTANCE:
                    s.callback(String(data=json.dumps(self.instance_doc)))
        for n in (self.monitor, self.robot, self.world, self.estimator):
            deliver(n, topics.PLAN, json.dumps(self.plan_doc))
        assert self.monitor.plan is not None and self.robot.segments
        ids = inst.ids
        self.visit_doc = Visit(robot=0, vertex=ids[1], arrive=3.0, depart=4.0).to_dict()
        self.report_doc = DetectionReport(robot=0, vertex=ids[1], time=3.0, events=[7, 8]).to_dict()
        self.truth_doc = TruthEvents(since=0.0, time=10.0, rate=1.0, events=[
            TruthEvent(id=7, vertex=ids[1], start=2.0, duration=4.0),
            TruthEvent(id=8, vertex=ids[0], start=5.0, duration=1.0)]).to_dict()
        if kind == "markov":
            chains = plan_to_chains(inst, plan)
            entries = {str(r): {"v": 1, "vertices": list(map(int, vs)), "matrix": P.tolist(), "switch": 20.0}
                       for r, (vs, P) in chains.items()}
        else:
            entries = {"0": {"v": 1, "vertices": [0, 1], "matrix": [[0.0, 1.0], [1.0, 0.0]], "switch": 20.0}}
        e0 = entries["0"]
        e1 = entries.get("1", e0)
        self.status_docs = [
            Status(event="alive", time=5.0, data={"robot": 1, "plan_id": 0, "agent": e1}).to_dict(),
            Status(event="replan", time=5.0, data={"robots": [0, 1], "start_time": 50.0, "reason": "test"}).to_dict(),
            Status(event="params", time=5.0, data={"psi": {str(v): 0.2 for v in ids},
                                                   "duration_scale": {str(v): 1.5 for v in ids}}).to_dict(),
            Status(event="attack", time=5.0, data={"vertex": ids[2], "when": ids[0], "start": 6.0, "L": 8,
                                                   "phi": 1.0, "psi": 5.0, "rho": 5.0}).to_dict(),
            Status(event="robot_lost", time=5.0, data={"robot": 1, "last_visit": 3.0}).to_dict(),
        ]
        gen = getattr(self.robot.agent, "gen", 0)
        pl = {"gen": gen, "tok": [1, 0, 1]}
        self.token_docs = [
            Token(op="token", sender=1, receiver=0, seq=0, round=1, payload={**pl, "team": entries, "clean": [1]}),
            Token(op="state", sender=1, receiver=-1, payload={**pl, "team": entries}),
            Token(op="propose", sender=1, receiver=0, payload={**pl, "pid": "x", "vr": 0, "vk": 0, "r": e1, "k": e0,
                                                             "switch": 20.0, "move": {}}),
            Token(op="accept", sender=1, receiver=0, payload={**pl, "pid": "x", "r": e1, "k": e0}),
            Token(op="reject", sender=1, receiver=0, payload={**pl, "pid": "x", "k": e0, "reason": "busy"}),
            Token(op="abort", sender=1, receiver=0, payload={**pl, "pid": "x"}),
        ]
        self.token_docs = [t.to_dict() for t in self.token_docs]

    def templates(self, topic: str) -> list[dict[str, Any]]:
        return {topics.INSTANCE: [self.instance_doc], topics.PLAN: [self.plan_doc], topics.VISITS: [self.visit_doc],
                topics.STATUS: self.status_docs, topics.TOKEN: self.token_docs,
                topics.DETECTION_REPORTS: [self.report_doc], topics.sensed(0): [self.report_doc],
                topics.TRUTH_EVENTS: [self.truth_doc]}[topic]

    def close(self) -> None:
        for n in self.nodes:
            n.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope="module", params=["walks", "markov"])
def team(request):
    t = Team(request.param)
    yield t
    t.close()


# ----------------------------------------------------------------------------- hostile documents
_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(-2**70, 2**70), st.sampled_from([0, 1, -1, 2**63, 10**300, 10**400]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e308, -0.0, 5e-324]),
    st.text(st.characters(blacklist_categories=("Cs",)), max_size=12),
    st.sampled_from(["ghost", "0", "1", 99, 12, "NaN", ""]),
)
_values = st.recursive(_leaf, lambda c: st.lists(c, max_size=6) | st.dictionaries(st.text(max_size=6), c, max_size=6),
                       max_leaves=16)


def _paths(doc: Any, path: tuple = ()) -> list[tuple]:
    out = [path]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, path + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:8]):
            out += _paths(v, path + (i,))
    return out


def _set(doc: Any, path: tuple, value: Any, delete: bool = False) -> Any:
    if not path:
        return value
    parent = doc
    for p in path[:-1]:
        parent = parent[p]
    if delete:
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return doc


def _special(doc: dict[str, Any], draw) -> str:
    """Documents no random mutation reaches: what broke the nodes before, and worse."""
    text = json.dumps(doc)
    key = draw(st.sampled_from(sorted(doc)))
    what = draw(st.sampled_from(["long", "deep", "array", "dup", "nan", "truncated"]))
    head = json.dumps({k: v for k, v in doc.items() if k != key})[:-1]
    if what == "long":  # more digits than int() converts: ValueError in json.loads before the fix
        return head + f', "{key}": 1' + "0" * draw(st.integers(4300, 6000)) + "}"
    if what == "deep":  # RecursionError in json.loads before the fix
        d = draw(st.integers(2000, 20000))
        return head + f', "{key}": ' + "[" * d + "]" * d + "}"
    if what == "array":
        return head + f', "{key}": [' + ",".join(["0"] * draw(st.integers(10**4, 5 * 10**4))) + "]}"
    if what == "dup":
        return "{" + f'"{key}": {json.dumps(draw(_values))}, ' + text[1:]
    if what == "nan":
        return head + f', "{key}": {draw(st.sampled_from(["NaN", "Infinity", "-Infinity"]))}' + "}"
    return text[:draw(st.integers(0, len(text) - 1))]


@st.composite
def hostile(draw, templates: list[dict[str, Any]]) -> str:
    tpl = draw(st.sampled_from(templates))
    how = draw(st.sampled_from(["mutate", "mutate", "mutate", "mutate", "special", "special", "text", "valid"]))
    if how == "text":
        return draw(st.text(max_size=200))
    if how == "special":
        return _special(tpl, draw)
    doc = copy.deepcopy(tpl)
    if how == "mutate":
        for _ in range(draw(st.integers(1, 3))):
            path = draw(st.sampled_from(_paths(doc)))
            if path and draw(st.booleans()) and isinstance(doc, dict):
                doc = _set(doc, path, None, delete=True)
            else:
                doc = _set(doc, path, draw(_values))
    return json.dumps(doc)


# ----------------------------------------------------------------------------- the properties
CASES = [("planner", topics.STATUS), ("monitor", topics.INSTANCE), ("monitor", topics.PLAN),
         ("monitor", topics.VISITS), ("monitor", topics.STATUS), ("monitor", topics.TOKEN),
         ("robot", topics.INSTANCE), ("robot", topics.PLAN), ("robot", topics.STATUS), ("robot", topics.TOKEN),
         ("attacker", topics.INSTANCE), ("attacker", topics.VISITS),
         ("monitor", topics.DETECTION_REPORTS), ("monitor", topics.TRUTH_EVENTS), ("robot", topics.sensed(0)),
         ("world", topics.INSTANCE), ("world", topics.PLAN), ("world", topics.VISITS), ("world", topics.STATUS),
         ("estimator", topics.INSTANCE), ("estimator", topics.PLAN), ("estimator", topics.VISITS),
         ("estimator", topics.DETECTION_REPORTS)]


@pytest.mark.parametrize("who, topic", CASES, ids=[f"{w}-{t.rsplit('/', 1)[1]}" for w, t in CASES])
def test_every_subscription_survives_any_document(team, who, topic):
    node = getattr(team, who)
    if not any(s.topic_name == topic for s in node.subscriptions):
        pytest.skip(f"{who} does not subscribe to {topic} in this team")
    outcomes: list[str] = []

    @SETTINGS
    @given(doc=hostile(team.templates(topic)))
    def run(doc):
        outcomes.append(feed_and_check(node, topic, doc))
        if outcomes[-1] == "accepted":
            assert_sane(who, node, doc)

    run()
    assert "refused" in outcomes  # the generator does reach the refusals
    # the node still does its job with valid input afterwards
    feed_and_check(node, topics.INSTANCE, json.dumps(team.instance_doc)) if who != "planner" else None
    if who == "monitor":
        # a visit it has not seen (a repeat is recognised and not counted twice); visits held until the record
        # opens (instance and plan in hand, docs/reliability.md) are recorded first when it does
        n = len(node.tracker) + len(node.early)
        fresh = dict(team.visit_doc, arrive=1000.0 + n, depart=1001.0 + n)
        assert feed_and_check(node, topics.VISITS, json.dumps(fresh)) == "accepted"
        assert len(node.tracker) == n + 1 and node.tracker.vertex[-1] == 1 and not node.early
    elif who == "robot":
        doc = dict(team.plan_doc, plan_id=10_000 + len(outcomes))
        assert feed_and_check(node, topics.PLAN, json.dumps(doc)) == "accepted"
        assert node.segments[-1][2] == doc["plan_id"]
    elif who in ("world", "estimator"):
        seen = node.visits if who == "world" else node.arr
        n = len(seen)
        assert feed_and_check(node, topics.VISITS, json.dumps(team.visit_doc)) == "accepted"
        assert len(seen) == n + 1
    elif who == "attacker":
        n = len(node.seen)
        assert feed_and_check(node, topics.VISITS, json.dumps(team.visit_doc)) == "accepted"
        assert node.seen[-1][0] == 1 and len(node.seen) == n + 1
    else:
        robots = sorted({r.robot for r in node.plan.robots} ^ {7})  # a set the plan does not have yet
        st_doc = Status(event="replan", time=1.0, data={"robots": robots, "start_time": 100.0}).to_dict()
        assert feed_and_check(node, topics.STATUS, json.dumps(st_doc)) == "accepted"
        assert sorted(r.robot for r in node.plan.robots) == robots


def test_bad_numbers_inside_status_data_are_refused_by_the_handlers(team):
    """``data`` of a status is free-form, so the world's ``attack`` announcement and the robot's
    ``params`` estimates check their numbers themselves (persmon_msgs_json.number): values the
    guard lets through (a string, a bool, a negative number, a zero scale) are refused naming the
    field and change nothing; an integer too large for a float is refused by the guard already."""
    from persmon_msgs_json import MessageError, number

    ids = team.inst.ids
    attack = {"vertex": ids[2], "when": ids[0], "start": 6.0, "L": 8, "phi": 1.0, "psi": 5.0, "rho": 5.0}
    docs = [(team.world, Status(event="attack", time=5.0, data={**attack, key: bad}))
            for key, bad in (("L", "8"), ("phi", True), ("rho", -1.0), ("start", 10**400))]
    if team.robot.agent is not None:  # the robot reads estimates only when it runs chains (distributed)
        docs += [(team.robot, Status(event="params", time=5.0, data={"psi": {str(ids[0]): -0.5}})),
                 (team.robot, Status(event="params", time=5.0, data={"psi": {str(ids[0]): 0.2},
                                                                     "duration_scale": {str(ids[1]): 0}}))]
    for node, doc in docs:
        assert feed_and_check(node, topics.STATUS, json.dumps(doc.to_dict())) == "refused", (node.get_name(), doc.data)
    for bad, why in ((True, "expected a number"), ("1", "expected a number"), (float("nan"), "finite"),
                     (10**400, "integer of"), (-1, ">= 0")):
        with pytest.raises(MessageError, match=f"data.x: .*{why}"):
            number(bad, "data.x", minimum=0.0)
    with pytest.raises(MessageError, match="must be > 0"):
        number(0, "data.s", minimum=0.0, positive=True)
    assert number(3, "data.x", minimum=0.0) == 3.0


def test_absurd_documents_are_refused_naming_the_field(team):
    """Documents the schema lets through but no run can produce: refused (logged and dropped), the
    reason naming the field, the node's state unchanged; their sane twins are accepted."""
    ids = team.inst.ids
    far = 1e308
    v = team.visit_doc
    cases = [
        (team.monitor, topics.VISITS, {**v, "arrive": far, "depart": far}, "arrive"),
        (team.monitor, topics.VISITS, {**v, "depart": 3 * LEAD}, "depart"),
        (team.monitor, topics.VISITS, {**v, "robot": 99}, "robot"),
        (team.monitor, topics.VISITS, {**v, "vertex": "ghost"}, "ghost"),
        (team.monitor, topics.VISITS, Visits(robot=0, visits=[
            Visit(vertex=ids[1], arrive=3.0, depart=4.0), Visit(vertex=ids[2], arrive=5.0, depart=far)]).to_dict(),
         "visits[1].depart"),
        (team.monitor, topics.PLAN, {**team.plan_doc, "start_time": far}, "start_time"),
        (team.monitor, topics.STATUS, Status(event="alive", time=far, data={"robot": 0}).to_dict(), "time"),
        (team.monitor, topics.STATUS, Status(event="alive", time=5.0, data={"robot": 99}).to_dict(), "data.robot"),
        (team.monitor, topics.DETECTION_REPORTS, {**team.report_doc, "time": far}, "time"),
        (team.monitor, topics.DETECTION_REPORTS, {**team.report_doc, "robot": 99}, "robot"),
        (team.monitor, topics.TRUTH_EVENTS, {**team.truth_doc, "time": far}, "time"),
        (team.planner, topics.STATUS, Status(event="replan", time=5.0, data={"robots": [0], "start_time": 1e14})
         .to_dict(), "data.start_time"),
        (team.planner, topics.STATUS, Status(event="alive", time=5.0, data={"robot": 99}).to_dict(), "data.robot"),
        (team.robot, topics.PLAN, {**team.plan_doc, "plan_id": 777, "start_time": far}, "start_time"),
        (team.robot, topics.sensed(0), {**team.report_doc, "time": far}, "time"),
        (team.world, topics.VISITS, {**v, "arrive": far, "depart": far}, "arrive"),
        (team.estimator, topics.VISITS, {**v, "robot": 99}, "robot"),
        (team.attacker, topics.VISITS, {**v, "depart": far}, "depart"),
    ]
    if any(s.topic_name == topics.STATUS for s in team.robot.subscriptions):
        cases += [(team.robot, topics.STATUS, Status(event="alive", time=far, data={"robot": 1}).to_dict(), "time"),
                  (team.robot, topics.STATUS, Status(event="alive", time=5.0, data={"robot": 99}).to_dict(),
                   "data.robot")]
    for node, topic, doc, field in cases:
        assert feed_and_check(node, topic, json.dumps(doc)) == "refused", (node.get_name(), topic, doc)
        assert field in guard(node).last_refusal, (field, guard(node).last_refusal)
    # the same documents with sane values go through
    sane = [(team.monitor, topics.VISITS, {**v, "arrive": 10.0, "depart": 12.0}),
            (team.monitor, topics.DETECTION_REPORTS, team.report_doc),
            (team.planner, topics.STATUS, Status(event="alive", time=5.0, data={"robot": 0}).to_dict()),
            (team.world, topics.VISITS, v), (team.estimator, topics.VISITS, v), (team.attacker, topics.VISITS, v)]
    for node, topic, doc in sane:
        assert feed_and_check(node, topic, json.dumps(doc)) == "accepted", (node.get_name(), topic, doc,
                                                                         guard(node).last_refusal)
