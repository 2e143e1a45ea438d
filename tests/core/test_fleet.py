"""Fleet processes (``persmon-fleet``, ``persmon demo --robots-per-process K``): several robot nodes in
one process and executor, each still its own node; the same patrol as one process per robot, and a
start-up on a loaded machine that does not look like loss (issue 22)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from persmon_planner.scenario import NodeSpec, fleets, patrol_nodes, robots_per_process
from persmon_robot.fleet_node import parse_members

EXE = Path(sys.executable).parent / "persmon"
UNLOADED_AFTER = 5.0  # wall s after the clock's start that the loaded start-up test keeps the busy loops


def _demo(out: Path, *extra: str, timeout: float = 300) -> tuple[str, dict, list[tuple]]:
    p = subprocess.run([str(EXE), "demo", "--algorithm", "tsp-spacing", "--speed", "max", "--out", str(out),
                        "--no-plot", "--timeout", str(timeout - 60), *extra], capture_output=True, text=True,
                       timeout=timeout)
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads((out / "summary.json").read_text())
    with open(out / "visits.csv") as fh:
        rows = sorted((int(r["robot"]), r["vertex"], float(r["arrive"]), float(r["depart"]), int(r["plan_id"]))
                      for r in csv.DictReader(fh))
    return p.stdout, s, rows


def test_fleets_group_the_robots_and_keep_every_other_node():
    specs = patrol_nodes(robots=5, instance="x.json", stop_at=100.0)
    got = fleets(specs, 2, keep=(3,))
    kinds = [s.executable for s in got]
    assert kinds.count("fleet") == 2 and kinds.count("robot") == 1  # {0,1}, {2,4}; robot 3 on its own
    members = [[m.parameters["robot_id"] for m in s.members] for s in got if s.members]
    assert members == [[0, 1], [2, 4]]
    assert [s.name for s in got if not s.members and s.executable != "robot"] == \
        [s.name for s in specs if s.executable != "robot"]
    assert fleets(specs, 1) == specs
    # a fleet shares one /clock subscription: the clock waits for 1 (time source) + 1 (step) per fleet instead
    # of 2 per member (ideal walk robots on a lockstep clock step on it)
    lock = patrol_nodes(robots=5, instance="x.json", stop_at=100.0, pace="lockstep", viz=False)
    def wait(specs):
        return next(s for s in specs if s.executable == "clock").parameters["wait_for"]

    assert wait(lock) == 3 + 5 * 2  # planner, monitor, world; each robot twice
    assert wait(fleets(lock, 2, keep=(3,))) == 3 + 2 * 2 + 2  # two fleets twice, robot 3 twice
    assert wait(lock) == 3 + 5 * 2  # the specs given are not changed
    big = {s.executable: s.parameters for s in fleets(patrol_nodes(robots=60, instance="x.json", pace="lockstep"), 30)}
    assert big["clock"]["stall_timeout"] == 30.0 and big["monitor"]["stuck_timeout"] == 30.0  # K wall s, K = 30
    small = {s.executable: s.parameters for s in fleets(lock, 2)}
    assert small["clock"]["stall_timeout"] == 10.0 and small["monitor"]["stuck_timeout"] == 10.0  # the defaults
    f = next(s for s in got if s.members)
    with pytest.raises(ValueError, match="params_file"):
        f.ros_args()
    f.params_file = "/tmp/f.yaml"
    assert f.ros_args() == ["--nodes", "persmon_robot_0,persmon_robot_1", "--ros-args", "--params-file", "/tmp/f.yaml"]
    doc = json.loads(f.fleet_params())  # JSON is YAML: each member's parameters under its own name
    assert doc["/persmon_robot_1"]["ros__parameters"]["robot_id"] == 1
    ns = NodeSpec("persmon_robot", "fleet", "persmon-fleet", "f", members=[
        NodeSpec("persmon_robot", "robot", "persmon-robot", "persmon_robot_7", {"robot_id": 7}, "robot_7")])
    assert list(json.loads(ns.fleet_params())) == ["/robot_7/persmon_robot_7"]


def test_robots_per_process_default_and_bad_values():
    assert robots_per_process(2, None, cores=2) == 1
    assert robots_per_process(12, None, cores=2) == 6
    assert robots_per_process(50, None, cores=8) == 7
    assert robots_per_process(12, 3, cores=2) == 3
    assert robots_per_process(12, None, cores=2, kind="markov") == 1  # token passing: a process per robot
    specs = patrol_nodes(robots=3, instance="x.json")
    assert [len(s.members) for s in fleets(specs, 2)].count(2) == 1  # {0, 1} and robot 2 alone, not a fleet of 1
    assert sum(s.executable == "robot" for s in fleets(specs, 2)) == 1
    with pytest.raises(ValueError, match="--robots-per-process"):
        robots_per_process(12, 0)
    assert parse_members("persmon_robot_0, robot_1/persmon_robot_1") == [("", "persmon_robot_0"),
                                                                       ("robot_1", "persmon_robot_1")]
    for bad in ("", "a b", "x,x"):
        with pytest.raises(ValueError, match="--nodes"):
            parse_members(bad)


def test_fleet_process_gives_the_same_visits_as_one_process_per_robot(tmp_path):
    """The same plan (4 robots, tsp-spacing) as 4 robot processes and as one fleet of 4: the monitor's
    visits are identical, row for row (robot, vertex, arrive, depart, plan); each robot published its
    own visits under its own id (its own parameter) and its own progress writer was followed."""
    args = ("--robots", "4", "--duration", "400")
    out_a, s_a, rows_a = _demo(tmp_path / "processes", *args, "--robots-per-process", "1")
    out_b, s_b, rows_b = _demo(tmp_path / "fleet", *args, "--robots-per-process", "4")
    assert "(4 robots in 1 fleets)" in out_b and "fleets)" not in out_a
    plan_a, plan_b = ({k: v for k, v in s["plans"][0].items() if k != "info"} for s in (s_a, s_b))
    assert plan_a == plan_b and len(s_a["plans"]) == len(s_b["plans"]) == 1  # the same plan (info: its runtime)
    assert len(rows_a) > 50 and rows_a == rows_b
    assert {r[0] for r in rows_b} == {0, 1, 2, 3}
    live = s_b["liveness"]["robots"]
    assert all(live[str(k)]["alive"] and live[str(k)]["received"] > 0 for k in range(4)), live
    log = next((tmp_path / "fleet" / "logs").glob("persmon_fleet_*.log")).read_text()
    assert "fleet: 4 robot nodes in one process: /persmon_robot_0, /persmon_robot_1" in log


@pytest.mark.xdist_group("machine")  # it loads every core on purpose: not beside the other whole-machine tests
@pytest.mark.timeout(500)
def test_twelve_robots_start_on_a_loaded_machine_without_a_loss(tmp_path):
    """Issue 22: 12 robots (by default in fleets: 12 robots exceed the cores) started beside a busy loop
    per core: no robot lost (and so no re-plan) during start-up or after, every robot heard, and the
    patrol exact.  Before, a starved start-up let leases expire at t = 0 and robots were declared lost."""
    busy = [subprocess.Popen(["sh", "-c", "while :; do :; done"], start_new_session=True)
            for _ in range(os.cpu_count() or 1)]

    lock = threading.Lock()

    def unload() -> None:
        with lock:
            for b in busy:
                if b.poll() is None:
                    try:
                        os.killpg(b.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                    b.wait()

    # the load lasts through the start-up (processes, discovery, the plan, the clock's start) and
    # UNLOADED_AFTER wall s after the clock starts, not through the drain, the stop and the plot too (the
    # loops cost the suite both cores for the whole ~30 s test)
    clock_log = tmp_path / "loaded" / "logs" / "persmon_clock.log"
    started: list[float] = []

    def watch() -> None:
        end = time.monotonic() + 400
        while time.monotonic() < end and any(b.poll() is None for b in busy):
            try:
                if not started and "subscribers, starting" in clock_log.read_text():
                    started.append(time.monotonic())
            except OSError:
                pass
            if started and time.monotonic() - started[0] >= UNLOADED_AFTER:
                unload()
                return
            time.sleep(0.2)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        stdout, s, rows = _demo(tmp_path / "loaded", "--robots", "12", "--duration", "300", timeout=420)
    finally:
        unload()
        watcher.join(timeout=5)
    assert started, "the clock never logged its start"
    cores = os.cpu_count() or 1
    if cores < 12:
        assert "fleets)" in stdout
    events = [e for e in s["status"] if e["event"] in ("robot_lost", "robot_back", "replan")]
    assert events == [], events
    assert len(s["plans"]) == 1
    live = s["liveness"]["robots"]
    assert sorted(int(r) for r in live) == list(range(12))
    assert all(v["alive"] and v["received"] > 0 and v["lost"] is None for v in live.values()), live
    assert {r[0] for r in rows} == set(range(12))
    assert "max |observed - predicted| = " in stdout
    worst = float(stdout.split("max |observed - predicted| = ")[1].split(";")[0])
    assert worst < 1e-6, stdout[-2000:]


def test_visit_readers_outside_the_team_are_waited_for():
    """``persmon demo --visit-readers N``: every robot's first visits wait for N more readers of /persmon/visits
    than the team's own (monitor and world here), so a reader outside the team hears every visit."""
    import argparse

    from persmon_planner.demo import add_demo_args, pace_args

    def readers(specs):
        return {s.parameters["visit_readers"] for s in specs if s.executable == "robot"}

    assert readers(patrol_nodes(robots=3, instance="x.json", viz=False)) == {2}
    assert readers(patrol_nodes(robots=3, instance="x.json", viz=False, extra_visit_readers=2)) == {4}
    ap = argparse.ArgumentParser()
    add_demo_args(ap)
    parse = ap.parse_args
    assert pace_args(parse(["--visit-readers", "1"]))["extra_visit_readers"] == 1
    assert pace_args(parse([]))["extra_visit_readers"] == 0
    with pytest.raises(SystemExit, match="--visit-readers"):
        pace_args(parse(["--visit-readers", "-1"]))


def test_start_after_waits_for_its_file(tmp_path):
    """``persmon demo --start-after FILE``: simulated time starts once FILE exists (demo_processes.wait_file)."""
    from persmon_planner.demo_processes import wait_file

    f = tmp_path / "ready"
    assert wait_file("", timeout=0.0)  # no such option: at once
    t0 = time.monotonic()
    assert not wait_file(str(f), timeout=0.3) and time.monotonic() - t0 >= 0.3
    threading.Timer(0.3, f.touch).start()
    assert wait_file(str(f), timeout=10.0) and f.exists()
