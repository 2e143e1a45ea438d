"""ProgressPublisher: what a reader matched late gets is the newest report, data included."""

from __future__ import annotations

import json

from persmon_msgs_json import topics
from persmon_planner.liveness import LivenessWatch
from persmon_planner.nodes.liveness_ros import ProgressPublisher, progress_qos
from persmon_planner.nodes.params import DescribedNode


def test_a_change_of_sent_at_a_time_standing_still_is_published(ros):
    """The robot's ``sent`` moves from 0 to 15 while its time stands at 100: the second report goes out (before,
    only a time that advanced did), so a reader matched afterwards gets ``sent=15``, not the stale 0."""
    node = ros.add(DescribedNode("reporter", context=ros.context))
    pub = ProgressPublisher(node, "robot_0", period=0.0)
    pub.publish(100.0, sent=0, complete=100.0)
    pub.publish(100.0, sent=0, complete=100.0)  # nothing new: not sent again (before the keepalive)
    pub.publish(100.0, sent=15, complete=100.0)
    late = ros.listen(topics.progress_topic("robot_0"), qos=progress_qos())  # TRANSIENT_LOCAL, depth 1
    assert ros.spin_until(lambda: late, timeout=20)
    ros.spin(0.3)
    got = [json.loads(m) for m in late]
    assert [(g["time"], g["data"]["sent"]) for g in got] == [(100.0, 15)], got
    assert pub.pub.get_subscription_count() == 1


def test_a_restarted_robot_counted_from_the_newest_report_holds_every_visit():
    """The monitor's side of the same story (LivenessWatch, no ROS): robot 0 restarted and sent 15 visits at
    t = 100.  Read in the order a late-matched reader sees them (the 15 visits, then the newest report), the
    count is right only if that report says 15: with the stale ``sent=0`` the monitor waits for 15 visits that
    had come, and holds nothing of robot 0 after t = 100 however far it goes."""
    for newest_sent, held in ((15, 120.0), (0, 100.0)):
        w = LivenessWatch(stuck_timeout=10.0, join_timeout=30.0, timeout=0.0)
        w.on_progress(0, 50.0, sent=40, wall=0.0, complete=50.0)  # the old run: 40 visits up to t = 50
        for _ in range(15):
            w.on_visit(0, 100.0, 100.0, wall=1.0)  # the new run's 15 (the old 40 were received before)
        w.on_progress(0, 100.0, sent=newest_sent, wall=2.0, complete=100.0)  # a restart: sent < 40
        w.on_progress(0, 120.0, sent=15, wall=3.0, complete=120.0)
        assert w.held_until() == held, (newest_sent, w.robots[0])
