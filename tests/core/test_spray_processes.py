"""A running team (``persmon demo --team-key``, every node its own process) sprayed on every topic.

The spray starts once every robot and the monitor hold the plan (a flood during start-up is a
denial of service at the DDS level, see the README), and is paced at 20 messages a wall second per
topic: a publisher that sends faster than a receiver decodes (about 280 a second per topic for the
monitor) fills the receiver's KEEP_ALL queue, the team's heartbeats wait behind the garbage and the
monitor declares false losses; that is flooding, which the README lists as not stopped.  (This
node's own subscription to the visits also hears its own spray: only the team's visits are replayed.)

While the demo runs, this test publishes on every persmon topic what broke the nodes before
(numbers too long to convert, nesting past the recursion limit), absurd documents (an instance of
20,000 vertices, a walk of 150,000 entries), NaN, duplicated keys, garbage text, and valid-looking
messages that are unsigned, signed with the wrong key, or replays of the team's own visits.  The
team must keep patrolling with exact latencies: every node alive to the end, the monitor's
observed maximum latency equal to the exact evaluation of the plan at every vertex, no error.
The clock is lockstep (window 10 sim s): a node the spray (or a loaded machine) slows down holds
time back instead of falling behind it, so "no loss" does not depend on how busy the machine is.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

from persmon_msgs_json import Plan, RobotWalk, Status, Visit, topics
from persmon_msgs_json.auth import TeamAuth, write_key
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.instance import load_instance
from persmon_planner.plans import evaluate_walk_plan
from persmon_planner.scenario import default_instance_path

PERIOD = 0.05  # s between spray rounds: every topic 20 hostile messages a (wall) second (see the README)


def hostile_documents(ids: list) -> dict[str, list[str]]:
    """Per topic, the documents sprayed (cycled through)."""
    mallory = TeamAuth(b"not the team key, but long enough", sender="/persmon_robot_0")
    visit = Visit(robot=0, vertex=ids[3], arrive=50.0, depart=50.0)
    plan = Plan(kind="walks", plan_id=7, robots=[RobotWalk(k, [ids[0]], [0.0]) for k in range(2)])
    status = [Status(event="robot_lost", time=5.0, data={"robot": 1}),
              Status(event="replan", time=5.0, data={"robots": [0], "start_time": 10.0}),
              Status(event="alive", time=5.0, data={"robot": 5, "plan_id": 0})]
    common = [
        '{"type":"visit","schema_version":1,"robot":0,"vertex":0,"arrive": 1' + "0" * 5000 + "}",
        '{"type":"plan","schema_version":1,"robots":' + "[" * 50000 + "]" * 50000 + "}",
        '{"type":"status","schema_version":1,"event":"alive","time":NaN,"data":{}}',
        '{"type":"visit","type":"plan","schema_version":1}',
        "not json at all \x00\x7f", "[]", "null", '"' + "x" * 100000 + '"',
    ]
    absurd_inst = json.dumps({"type": "instance", "schema_version": 1, "document": {
        "vertices": [{"id": i} for i in range(20000)], "edges": []}})
    absurd_walk = ('{"type":"plan","schema_version":1,"kind":"walks","robots":[{"robot":0,"walk":['
                   + ",".join([json.dumps(ids[0])] * 150000) + "]}]}")
    forged = {topics.VISITS: [visit], topics.PLAN: [plan], topics.STATUS: status, topics.INSTANCE: [], topics.TOKEN: []}
    out = {}
    for topic, msgs in forged.items():
        docs = list(common)
        for m in msgs:
            docs += [m.to_json(), mallory.sign_json(m.to_json(), topic)]
        out[topic] = docs
    out[topics.INSTANCE].append(absurd_inst)
    out[topics.PLAN].append(absurd_walk)
    return out


@pytest.mark.heavy(43)
@pytest.mark.timeout(400)
def test_sprayed_team_keeps_patrolling_with_exact_latencies(tmp_path):
    key = write_key(tmp_path / "team.key")
    out = tmp_path / "demo"
    exe = Path(sys.executable).parent / "persmon"
    demo = subprocess.Popen([str(exe), "demo", "--team-key", str(key), "--speed", "40", "--pace", "lockstep",
                             "--window", "10", "--no-plot", "--out", str(out),
                             "--timeout", "300"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ))
    inst = load_instance(default_instance_path())
    docs = hostile_documents(list(inst.ids))
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("sprayer", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        pubs = {t: node.create_publisher(String, t, latched_qos() if t in (topics.PLAN, topics.INSTANCE)
                                         else stream_qos()) for t in docs}
        seen: list[str] = []  # the team's genuine visits (this node's subscription also hears its own spray)
        sprayed = set(docs[topics.VISITS])
        def genuine(data: str) -> bool:  # a signed document not sprayed here (DDS cuts a string at NUL, so a
            if data in sprayed:          # sprayed "...\x00..." comes back as another string: not a team visit)
                return False
            try:
                doc = json.loads(data)
            except ValueError:
                return False
            return isinstance(doc, dict) and doc.get("type") in ("visit", "visits") and "auth" in doc

        node.create_subscription(String, topics.VISITS,
                                 lambda m: seen.append(m.data) if genuine(m.data) else None, stream_qos())
        # the replays have a writer of their own: behind the garbage's writer (whose queue a slow reader
        # fills, so its publish is refused) they would rarely get through on a loaded machine
        replay_pub = node.create_publisher(String, topics.VISITS, stream_qos())
        sent = blocked = replays = 0

        def spray(topic: str, doc: str, pub=None) -> bool:  # a full queue (slow readers) refuses the rest
            nonlocal sent, blocked
            try:
                (pub or pubs[topic]).publish(String(data=doc))
                sent += 1
                return True
            except RCLError:
                blocked += 1
                return False
        k = 0
        t_end = time.monotonic() + 350

        def team_up() -> bool:  # a running team: every robot and the monitor hold the plan
            logs = "".join(p.read_text() for p in (out / "logs").glob("*.log"))  # robots may share a fleet's log
            return all(key in logs for key in ("robot 0: plan 0 from", "robot 1: plan 0 from", "monitor: plan 0"))

        while demo.poll() is None and time.monotonic() < t_end and not team_up():
            time.sleep(0.2)
        t_round = time.monotonic()
        while demo.poll() is None and time.monotonic() < t_end:
            for t, ds in docs.items():
                d = ds[k % len(ds)]
                if len(d) > 10_000 and k % 20:  # the large ones about once a second (see the README on floods)
                    continue
                spray(t, d)
            if seen and k % 5 == 0:  # replay a genuine (signed) visit of the team
                replays += spray(topics.VISITS, seen[(k // 5) % len(seen)], replay_pub)
            k += 1
            executor.spin_once(timeout_sec=0.0)
            time.sleep(max(0.0, t_round + k * PERIOD - time.monotonic()))
    except BaseException:
        demo.send_signal(signal.SIGINT)  # the demo stops its nodes on SIGINT
        demo.wait(timeout=60)
        raise
    finally:
        if demo.poll() is None and time.monotonic() >= t_end:
            demo.send_signal(signal.SIGINT)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    stdout = demo.communicate(timeout=60)[0]
    assert demo.returncode == 0, stdout
    assert sent > 200 and seen and replays > 20, (sent, blocked, len(seen), replays)
    summary = json.loads((out / "summary.json").read_text())
    pred = evaluate_walk_plan(inst, Plan.from_json(summary["plan"]))
    obs = {str(v["vertex"]): v["maximum"] for v in summary["latency"]["vertices"]}
    for vid, lat in pred["latency"].items():
        assert obs[vid] == pytest.approx(lat, abs=1e-6), (vid, stdout)
    assert summary["latency"]["violations"] == [] and len(summary["plans"]) == 1, stdout
    assert not [e for e in summary["status"] if e["event"] in ("robot_lost", "replan")], summary["status"]
    inp = summary["input"]
    assert inp["errors"] == 0 and inp["refused"] > 100, inp
    # a replayed genuine visit is dropped by the auth layer (counter not above the last) or, when the replay
    # reaches the monitor before the original, the original is then a repeat of the record (reliability)
    dropped = inp["auth"]["replayed"] + summary.get("record", {}).get("duplicates_dropped", 0)
    assert inp["auth"]["unsigned"] > 10 and inp["auth"]["forged"] > 10 and dropped >= 10, (replays, inp)
    assert "monitor input:" in stdout
    logs = {p.name: p.read_text() for p in (out / "logs").glob("*.log")}
    # rclpy's own "Exception ignored in: <function Future.__del__ ...>" at interpreter exit is not a node's error
    logs = {n: re.sub(r"Exception ignored in: <function Future.__del__.*?AttributeError: [^\n]*\n", "", t, flags=re.S)
            for n, t in logs.items()}
    assert not [n for n, text in logs.items() if "Traceback" in text], [n for n, t in logs.items() if "Traceback" in t]
