"""Secure by default (issue 23): ``persmon demo`` creates a team key for the run, so a flood of forged visits
and commands in the name of real robot ids changes nothing; with ``--no-auth`` (the control) the same flood
does change the run.

Load-independent: the clock is lockstep (it never runs ahead of the robots and the monitor), and the spray
goes on from the moment every node holds the plan until the demo ends (the control: until the sprayer
hears the planner publish a second plan, which only the forged commands can cause).
"""

from __future__ import annotations

import csv
import json
import os
import signal
import stat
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

from persmon_msgs_json import Plan, RobotWalk, Status, Visit, Visits, loads, topics
from persmon_msgs_json.auth import TeamAuth
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.instance import load_instance
from persmon_planner.plans import evaluate_walk_plan
from persmon_planner.scenario import default_instance_path

FORGED_ARRIVE = 50.123456  # no genuine visit arrives at this time


def forged_documents(ids: list) -> dict[str, list[str]]:
    """Valid-looking messages for robot 0 (unsigned, and signed with a key that is not the team's)."""
    mallory = TeamAuth(b"not the team key, but long enough", sender="/persmon_robot_0")
    msgs = {topics.VISITS: [Visit(robot=0, vertex=ids[3], arrive=FORGED_ARRIVE, depart=FORGED_ARRIVE)],
            topics.PLAN: [Plan(kind="walks", plan_id=7, robots=[RobotWalk(k, [ids[0]], [0.0]) for k in range(2)])],
            topics.STATUS: [Status(event="robot_lost", time=5.0, data={"robot": 0}),
                            Status(event="replan", time=5.0, data={"robots": [0], "start_time": 10.0})]}
    return {t: [d for m in ms for d in (m.to_json(), mallory.sign_json(m.to_json(), t))] for t, ms in msgs.items()}


def genuine_rows(texts: list[str]) -> list[tuple]:
    out = []
    for text in texts:
        doc = loads(text, tree=False)
        msg = (Visits if doc.get("type") == "visits" else Visit).from_doc(doc)
        for v in (msg.visits if isinstance(msg, Visits) else [msg]):
            out.append((v.robot, str(v.vertex), v.arrive, v.depart))
    return out


@pytest.mark.heavy(43)
@pytest.mark.timeout(300)
@pytest.mark.parametrize("auth", [True, False], ids=["default-key", "control-no-auth"])
def test_forged_visits_and_commands_change_nothing_in_a_default_demo(tmp_path, auth):
    inst = load_instance(default_instance_path())
    docs = forged_documents(list(inst.ids))
    sprayed = {d for ds in docs.values() for d in ds}
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("sprayer", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    pubs = {t: node.create_publisher(String, t, latched_qos() if t == topics.PLAN else stream_qos()) for t in docs}
    seen: list[str] = []  # the team's visits as published (this node's subscription also hears its own spray)
    visits_sub = node.create_subscription(String, topics.VISITS,
                                          lambda m: None if m.data in sprayed else seen.append(m.data), stream_qos())
    plans: list[int] = []
    node.create_subscription(String, topics.PLAN, lambda m: None if m.data in sprayed else plans.append(
        json.loads(m.data).get("plan_id")), latched_qos())
    out = tmp_path / "demo"
    exe = Path(sys.executable).parent / "persmon"
    # This node hears every visit only if both ends have matched before the first: --visit-readers 1 (each
    # robot's writer waits for this reader) and --start-after (time starts once this reader has matched both
    # robots' writers). Without either, time starting as soon as the team held the plan, robot 1's first 7
    # visits were missed; with the writer's wait alone the test still failed once in 9 runs (before the
    # message below named the visits; a VOLATILE reader that matches a writer late misses its earlier samples)
    go = tmp_path / "listening"
    cmd = [str(exe), "demo", "--duration", "1500", "--speed", "100", "--pace", "lockstep", "--out", str(out),
           "--no-plot", "--timeout", "250", "--visit-readers", "1", "--start-after", str(go)]
    cmd += [] if auth else ["--no-auth"]
    demo = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    sent = 0
    try:
        def team_up() -> bool:
            logs = out / "logs"
            need = {"persmon_robot_0.log": "plan 0 from", "persmon_robot_1.log": "plan 0 from",
                    "persmon_monitor.log": "monitor: plan 0",
                    # the world too: in the control, a world slow to start took a forged plan first, never logged
                    # plan 0, and the demo (whose start waits for that) held its clock until its timeout
                    "persmon_world.log": "world: plan 0"}
            return all((logs / f).exists() and k in (logs / f).read_text() for f, k in need.items())

        def spin(wall: float) -> None:  # one callback per spin_once: handle every message queued
            end = time.monotonic() + wall
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.005)

        t_end = time.monotonic() + 250
        # the two robots' visit writers and this node's own (the spray); and the plan in force already taken
        # (a depth-1 reader that matched the planner late, under load, had the genuine plan pushed out of its
        # queue by the forged ones and ended with plans == [] once in CI)
        while demo.poll() is None and time.monotonic() < t_end and not (
                team_up() and visits_sub.get_publisher_count() >= 3 and plans):
            spin(0.1)
        go.touch()
        k = 0
        while demo.poll() is None and time.monotonic() < t_end and (auth or max(plans, default=0) < 1):
            for t, ds in docs.items():
                try:
                    pubs[t].publish(String(data=ds[k % len(ds)]))
                    sent += 1
                except RCLError:
                    pass
            k += 1
            spin(0.05)
        while demo.poll() is None and time.monotonic() < t_end:
            spin(0.05)
        quiet = time.monotonic()
        while time.monotonic() - quiet < 1.0:  # the visits still queued in this reader
            n = len(seen)
            executor.spin_once(timeout_sec=0.1)
            quiet = time.monotonic() if len(seen) > n else quiet
    finally:
        if demo.poll() is None:
            demo.send_signal(signal.SIGINT)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    stdout = demo.communicate(timeout=60)[0]
    assert sent > (20 if auth else 0), (sent, stdout)
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "visits.csv") as fh:
        rows = [(int(r["robot"]), r["vertex"], float(r["arrive"]), float(r["depart"])) for r in csv.DictReader(fh)]
    forged_in = [r for r in rows if r[2] == FORGED_ARRIVE]
    events = [e["event"] for e in summary["status"] if e["event"] in ("robot_lost", "replan")]
    if not auth:  # the control: the same flood gets in
        assert not (out / "team.key").exists()
        assert len(summary["plans"]) > 1 or max(plans) >= 1, (summary["plans"], plans)
        assert forged_in, "the control monitor took no forged visit"
        assert summary["input"]["auth"] is None
        return
    assert demo.returncode == 0, stdout
    key = out / "team.key"
    assert key.is_file() and stat.S_IMODE(key.stat().st_mode) == 0o600
    assert "team key" in (out / "logs" / "persmon_monitor.log").read_text()
    assert not forged_in and not events and len(summary["plans"]) == 1 and plans == [0], (events, summary["plans"])
    heard = genuine_rows(seen)
    only_csv, only_heard = sorted(set(rows) - set(heard)), sorted(set(heard) - set(rows))
    end = max(r[2] for r in rows)
    assert sorted(rows) == sorted(heard), (
        f"visits.csv differs from what the robots published: {len(only_csv)} visits only in visits.csv "
        f"{only_csv[:6]}, {len(only_heard)} only heard {only_heard[:6]} (last arrival {end:g}; "
        f"{len(rows)} rows, {len(heard)} heard)")
    pred = evaluate_walk_plan(inst, Plan.from_json(summary["plan"]))
    obs = {str(v["vertex"]): v["maximum"] for v in summary["latency"]["vertices"]}
    for vid, lat in pred["latency"].items():
        assert obs[vid] == pytest.approx(lat, abs=1e-6), vid
    a = summary["input"]["auth"]
    assert a["unsigned"] > 0 and a["forged"] > 0, a


def load_launch_file(monkeypatch):
    """patrol.launch.py as a module (launch and launch_ros are not in the venv: stand-ins, the file's own code
    runs)."""
    import importlib.util
    import types

    for name in ("launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions"):
        mod = types.ModuleType(name)
        for attr in ("LaunchDescription", "DeclareLaunchArgument", "OpaqueFunction", "LaunchConfiguration", "Node"):
            setattr(mod, attr, object)
        monkeypatch.setitem(sys.modules, name, mod)
    root = Path(__file__).resolve().parents[2]
    spec = importlib.util.spec_from_file_location("patrol_launch", root / "src/persmon_planner/launch/patrol.launch.py")
    lf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(lf)
    return lf


def test_launch_file_makes_a_team_key_unless_auth_false(tmp_path, monkeypatch):
    """patrol.launch.py's key."""
    lf = load_launch_file(monkeypatch)
    args = dict(lf.ARGS, output_dir=str(tmp_path / "run"))
    key = Path(lf._team_key(args))
    assert key == (tmp_path / "run" / "team.key").resolve() and stat.S_IMODE(key.stat().st_mode) == 0o600
    assert len(key.read_text().strip()) == 64
    assert lf._team_key(dict(args, auth="false")) == ""
    assert lf._team_key(dict(args, team_key_file=str(key))) == str(key)


def test_launch_file_gives_reactive_plans_on_bases_the_demos_parameters(monkeypatch, bench_maps):
    """``algorithm:=hcr motion:=base``: the launch file sets what ``persmon demo`` sets (arrival at rest; on
    ir-sim the speed that makes the lengths the nominal times, ``beside``, ``await_goal``); nothing for walks
    or ideal motion."""
    from persmon_planner.demo_reactive import drawing_speed
    from persmon_planner.instance import load_instance

    lf = load_launch_file(monkeypatch)
    grid = str(bench_maps / "grid.graph")
    a = dict(lf.ARGS, instance=grid, motion="base", engine="irsim")
    base, robot = lf._reactive_motion(a, "reactive")
    assert base["max_speed"] == drawing_speed(load_instance(grid)) == pytest.approx(0.075)
    assert base["await_goal"] > 0 and base["irsim_beside"] == robot["arrival_radius"] == base["report_radius"]
    assert robot["arrive_at_rest"] is True
    base, robot = lf._reactive_motion(dict(a, engine="kinematic"), "reactive")
    assert base == {} and robot["arrive_at_rest"] is True and 0 < robot["arrival_radius"] < 0.1
    assert lf._reactive_motion(a, "walks") == ({}, {})
    assert lf._reactive_motion(dict(a, motion="ideal"), "reactive") == ({}, {})
