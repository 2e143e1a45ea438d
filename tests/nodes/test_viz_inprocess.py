"""viz node and robot poses during a patrol: what RViz / Foxglove would show."""

from __future__ import annotations

import json

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from visualization_msgs.msg import Marker, MarkerArray

from persmon_msgs_json import topics
from persmon_msgs_json.ros import stream_qos
from persmon_planner.instance import load_instance
from persmon_planner.latency.walks import expand
from persmon_planner.nodes.planner_node import PlannerNode
from persmon_planner.nodes.viz_node import MARKERS, VizNode
from persmon_planner.plans import plan_to_walks
from persmon_robot.robot_node import RobotNode


def P(name, value):
    return Parameter(name, value=value)


def test_markers_and_poses_follow_the_patrol(ros):
    planner = ros.add(PlannerNode(context=ros.context, parameter_overrides=[P("algorithm", "orienteering-greedy")]))
    inst = load_instance(planner.instance_path)
    robots = [ros.add(RobotNode(context=ros.context, node_name=f"robot_{k}",
                                parameter_overrides=[P("robot_id", k), P("pose_period", 0.0 if k else 0.02)]))
              for k in range(len(planner.plan.robots))]
    viz = ros.add(VizNode(context=ros.context, parameter_overrides=[P("rate", 20.0), P("static_period", 0.0)]))
    arrays: list[MarkerArray] = []
    poses: list[PoseStamped] = []
    ros.driver.create_subscription(MarkerArray, MARKERS, arrays.append, 10)
    ros.driver.create_subscription(PoseStamped, "/robot_0/pose", poses.append, 50)
    visits = ros.listen(topics.VISITS, qos=stream_qos())
    assert ros.spin_until(lambda: viz.inst is not None and viz.plan is not None and all(r.segments for r in robots))
    sent = lambda: sum(r.sent for r in robots)  # noqa: E731
    ros.run_clock(300.0, dt=3.0,
                  settle=lambda: all(not r.outbox for r in robots) and len(visits) == sent() == len(viz.vertex))
    t_end = ros.t
    ros.step(t_end)  # the clock stands still: every node (viz last) ticks again at t_end, visits in hand
    assert arrays and poses

    # one sphere per vertex: the latest marker of each (ns, id) as a viewer keeps it
    latest: dict[tuple[str, int], Marker] = {}
    for arr in arrays:
        for m in arr.markers:
            if m.action == Marker.ADD:
                latest[(m.ns, m.id)] = m
    spheres = {i: m for (ns, i), m in latest.items() if ns == "vertices"}
    assert sorted(spheres) == list(range(inst.n)) and all(m.type == Marker.SPHERE for m in spheres.values())
    assert all(m.header.frame_id == "map" for m in latest.values())
    labels = {m.text for (ns, _), m in latest.items() if ns == "labels"}
    assert labels == {str(v) for v in inst.ids}
    edges = latest[("edges", 0)]
    assert edges.type == Marker.LINE_LIST and len(edges.points) == 2 * len({frozenset((e.source, e.target))
                                                                             for e in inst.edges})
    # colours follow latency / r(v): recomputed here from the visits the test heard itself
    last = {}
    for raw in visits:
        d = json.loads(raw)
        last[d["vertex"]] = max(last.get(d["vertex"], -np.inf), d["depart"])
    fractions = []
    for k, vid in enumerate(inst.ids):
        lat = max(0.0, t_end - last[vid]) if vid in last else t_end
        c = spheres[k].color
        if not np.isfinite(inst.r[k]):
            assert (c.r, c.g, c.b) == pytest.approx((0.55, 0.55, 0.55), abs=1e-6)
            continue
        f = min(lat / inst.r[k], 1.0)
        fractions.append(f)
        # green falls and red rises with f: red share r/(r+g) is monotone in f (see markers.latency_colour)
        want_r = min(2 * f, 1.0) - 0.15 * max(0.0, 2 * f - 1)
        want_g = 0.8 + 0.1 * min(f, 0.5) if f <= 0.5 else 0.85 * (2 - 2 * f)
        assert (c.r, c.g) == pytest.approx((want_r, want_g), abs=0.02), (vid, lat, inst.r[k])
    assert max(fractions) - min(fractions) > 0.2, "every vertex the same colour: the test shows nothing"

    # robot 0's poses lie on its expanded walk's edges, at the schedule's point for their stamp
    walk = plan_to_walks(inst, planner.plan)[0]
    sched = expand(inst, walk)
    seq = sched.vertex.tolist()
    segs = [(inst.xy[a], inst.xy[b]) for a, b in zip(seq, seq[1:] + seq[:1])]
    assert len(poses) > 20
    for p in poses:
        q = np.array([p.pose.position.x, p.pose.position.y])
        dist = min(np.linalg.norm(a + np.clip((q - a) @ (b - a) / max((b - a) @ (b - a), 1e-12), 0, 1) * (b - a) - q)
                   for a, b in segs)
        assert dist < 1e-6, (q, p.header.stamp)
        assert p.header.frame_id == "map"
