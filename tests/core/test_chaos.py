"""Chaos (issue 23): over 12,000 sim s with 4 robots a random node (planner, monitor, world, a robot) is SIGKILLed
every 1,000-3,000 sim s and respawned (tools/chaos.py, the supervisor of ``persmon demo --respawn``).  Every visit
a robot published, recorded by an independent subscriber, is in visits.csv exactly once, and the monitor's
latency table equals a recomputation from those visits.  Lockstep clock: the result does not depend on load."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def load_tool():
    spec = importlib.util.spec_from_file_location("chaos_tool", ROOT / "tools" / "chaos.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_max_gaps_by_hand():
    tool = load_tool()
    visits = [(0, "a", 0.0, 1.0), (1, "a", 0.5, 4.0), (0, "a", 6.0, 6.0), (1, "b", 2.0, 2.0), (0, "a", 7.0, 7.0)]
    assert tool.max_gaps(["a", "b", "c"], visits) == {"a": 2.0, "b": None, "c": None}


def test_extra_visits_explained_by_a_kill_just_after_them():
    tool = load_tool()
    kills = [{"node": "persmon_robot_1", "time": 2159.88}, {"node": "persmon_monitor", "time": 4000.0}]
    ok = tool.extra_explained
    assert ok([(1, "5", 2160.0, 2160.0)], kills, lag=4.0, within=2000.0)  # a /clock message behind the robot
    assert ok([(1, "5", 1000.0, 1001.0)], kills, lag=4.0, within=2000.0)
    assert not ok([(1, "5", 2165.0, 2165.0)], kills, lag=4.0, within=2000.0)  # after the kill: not explained
    assert not ok([(1, "5", 100.0, 100.0)], kills, lag=4.0, within=2000.0)  # long before it
    assert not ok([(0, "5", 2150.0, 2150.0)], kills, lag=4.0, within=2000.0)  # robot 0 was never killed
    assert ok([], kills, lag=4.0, within=2000.0)


@pytest.mark.heavy(80)
@pytest.mark.timeout(500)
def test_chaos_every_published_visit_recorded_once_and_latencies_recomputed(tmp_path):
    """Simulated time goes on while a victim respawns (that outage is the point: visits made while the monitor is
    down must reach it), and a respawn costs wall seconds, so how many kills fit depends on the machine: 4 in
    20,000 sim s in a CI run at load 20 (the old test asked for 5).  The victims come in the order of the seed
    whatever the timing (seed 10: robot, monitor, world, robot, planner), so three kills already cover a robot,
    the monitor and the world, and three is what the test asks for.  Seed 10 draws the kills at 2143, 4108 and
    5520 sim s when every victim is back in time; kills stop 1000 sim s before the end, so 12,000 sim s (it
    was 20,000: 164 CPU s here, most of the suite's longest test) still fits the third kill when each of the
    first two respawns takes up to 4400 sim s (22 wall s at 200x).  ``settle`` 10: the end waits for a
    "caught up" that a resumed monitor's visit count does not reach (run_chaos's docstring; it cost 90 wall s
    a run); the visits themselves are compared once every node has stopped.  Its own timeout is 400 wall s
    (it takes 70-120): once in CI it hung at 2.5 sim s a wall s (a stale progress report, the likely cause,
    fixed in 85eae73), and its former 800 s took most of CI's 20 minutes."""
    tool = load_tool()
    res = tool.run_chaos(tmp_path / "chaos", duration=12_000.0, robots=4, speed=200.0, seed=10, timeout=400.0,
                         quiet=True, settle=10.0)
    kinds = [k["node"].split("_")[1] for k in res["kills"]]
    assert len(res["kills"]) >= 3 and len(res["restarts"]) >= len(res["kills"]), res["kills"]
    assert kinds[:3] == ["robot", "monitor", "world"], res["kills"]
    gaps = [b["time"] - a["time"] for a, b in zip(res["kills"], res["kills"][1:])]
    assert all(g >= 1000.0 for g in gaps), gaps
    assert res["distinct"] > 1000 and res["missing"] == 0 and res["twice"] == 0, res
    assert res["extra"] <= 50 and res["extra_explained"], (res["extra"], res["extra_sample"], res["kills"])
    assert not res["latency_mismatch"], res["latency_mismatch"]
    assert res["ok"], res
