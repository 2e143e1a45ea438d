"""The monitor notices a second team on its ROS domain (two publishers of /persmon/plan)."""

from __future__ import annotations

from rclpy.parameter import Parameter

from persmon_planner.nodes.monitor_node import MonitorNode
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_planner.scenario import default_instance_path


def test_monitor_names_a_second_planner_on_the_domain_and_not_its_own(ros):
    inst = str(default_instance_path())
    ros.add(PlannerNode(context=ros.context, parameter_overrides=[Parameter("instance", value=inst)]))
    monitor = ros.add(MonitorNode(context=ros.context))
    monitor.domain.period = 0.05
    checks = []
    orig = monitor.domain.check

    def counted() -> None:
        before = monitor.domain.last_check
        orig()
        if monitor.domain.last_check != before:
            checks.append(list(monitor.domain.publishers))

    monitor.domain.check = counted
    assert ros.spin_until(lambda: len(checks) >= 5 and checks[-1] == ["/persmon_planner"], timeout=20), checks[-3:]
    assert monitor.domain.episodes == 0  # one team: its own planner only
    other = ros.add(PlannerNode(context=ros.context, namespace="other_team",
                                parameter_overrides=[Parameter("instance", value=inst)]))
    assert ros.spin_until(lambda: monitor.domain.episodes == 1, timeout=20), checks[-3:]
    assert monitor.summary(0.0)["domain"] == {"plan_publishers": ["/other_team/persmon_planner", "/persmon_planner"],
                                              "second_team_episodes": 1, "planner_restarts": 0}
    ros.spin(0.5)
    assert monitor.domain.episodes == 1  # warned once for the same set
    ros.pause(other)
    other.destroy_node()
    assert ros.spin_until(lambda: monitor.domain.publishers == ["/persmon_planner"], timeout=20)


def test_a_restarted_planner_is_not_a_second_team_unless_both_stay(ros):
    """Same node name twice (a restart whose old endpoint has not expired): info, no warning, for restart_lease
    wall s; both still there after it, they are two live nodes: the second-team warning."""
    inst = str(default_instance_path())
    ros.add(PlannerNode(context=ros.context, parameter_overrides=[Parameter("instance", value=inst)]))
    monitor = ros.add(MonitorNode(context=ros.context))
    monitor.domain.period, monitor.domain.restart_lease = 0.05, 3.0
    assert ros.spin_until(lambda: monitor.domain.publishers == ["/persmon_planner"], timeout=20)
    again = ros.add(PlannerNode(context=ros.context, parameter_overrides=[Parameter("instance", value=inst)]))
    assert ros.spin_until(lambda: monitor.domain.restarts == 1, timeout=20), monitor.domain.publishers
    t_seen = monitor.domain.same_name_since
    assert monitor.domain.episodes == 0
    assert ros.spin_until(lambda: monitor.domain.episodes == 1, timeout=20)
    import time

    assert time.monotonic() - t_seen >= 3.0  # not before the lease
    ros.pause(again)
    again.destroy_node()
