"""The robot's kept visits as a file (persmon_robot.replay.VisitHistory ``path``): what a killed robot had
queued survives it, read back by its next run; the horizon, other robots' lines, a torn line and compaction."""

from __future__ import annotations

from persmon_msgs_json import Visit
from persmon_robot.replay import VisitHistory


def visits(robot: int, times) -> list[Visit]:
    return [Visit(robot=robot, vertex=str(int(t) % 5), arrive=float(t), depart=float(t) + 1.0, plan_id=0)
            for t in times]


def key(vs):
    return [(v.robot, v.vertex, v.arrive, v.depart, v.plan_id) for v in vs]


def test_a_new_history_on_the_same_file_holds_the_kept_visits_of_the_last_run(tmp_path):
    path = tmp_path / "robot_3_history.jsonl"
    h = VisitHistory(3, keep=100.0, path=path)
    assert h.loaded == []
    for t in range(0, 300, 10):
        h.add(visits(3, [t]))  # one at a time, as a robot queues them
    # killed: no close (the lines were flushed as they were queued)
    again = VisitHistory(3, keep=100.0, path=path)
    assert key(again.loaded) == key(visits(3, range(0, 300, 10))[-11:])  # arrive >= 290 - 100
    assert key(again.visits) == key(again.loaded)
    assert [len(b.visits) for b in again.resend()] == [11]
    assert len(path.read_text().splitlines()) == 11  # compacted when loaded


def test_other_robots_lines_and_a_torn_last_line_are_skipped(tmp_path):
    path = tmp_path / "h.jsonl"
    good = visits(1, [5.0, 6.0])
    path.write_text(good[0].to_json() + "\n" + visits(2, [5.5])[0].to_json() + "\n" + good[1].to_json() + "\n"
                    + good[1].to_json()[:17])  # the kill came mid-write
    h = VisitHistory(1, keep=1e9, path=path)
    assert key(h.loaded) == key(good)


def test_the_file_is_compacted_as_it_grows_and_always_holds_what_is_kept(tmp_path):
    path = tmp_path / "h.jsonl"
    h = VisitHistory(0, keep=50.0, path=path)
    for t in range(5000):
        h.add(visits(0, [float(t)]))
        if t % 997 == 0:
            assert len(path.read_text().splitlines()) <= 1000
    lines = path.read_text().splitlines()
    assert len(lines) <= 1000
    h.close()
    again = VisitHistory(0, keep=50.0, path=path)
    assert key(again.loaded) == key(visits(0, range(4949, 5000)))  # arrive >= 4999 - 50


def test_without_a_path_nothing_is_written_and_nothing_loaded(tmp_path):
    h = VisitHistory(0, keep=50.0)
    h.add(visits(0, [1.0, 2.0]))
    assert h.loaded == [] and h.resend() == [] and list(tmp_path.iterdir()) == []


def test_a_fresh_run_in_the_same_directory_resumes_nothing(tmp_path):
    """demo_processes.fresh_run: what a restart would resume goes (a netns_patrol attempt again in its directory
    once re-sent the robots' visits of the attempt before); the run's other files stay."""
    from persmon_planner.demo_processes import fresh_run

    for f in ("summary.json", "visits.csv", "planner_state.json", "robot_0_history.jsonl", "robot_12_history.jsonl",
              "agent_r0.jsonl", "patrol.png", "instance.json"):
        (tmp_path / f).write_text("x")
    fresh_run(tmp_path, ("agent_r*.jsonl",))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["instance.json", "patrol.png"]
