"""persmon_robot.irsim_world.run_walks (the bench's ir-sim patrol, no ROS) against the plan it drives."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.instance import instance_from_dict
from persmon_planner.latency.robustness import NoiseModel
from persmon_planner.latency.walks import TimedWalk
from persmon_robot.motion import WalkMotion

pytest.importorskip("irsim", reason="ir-sim is not installed (pip install ir-sim; requirements-dev.txt has it)")


def square():
    verts = [{"id": c, "x": x, "y": y, "latency": 200} for c, x, y in
             [("a", 0, 0), ("b", 20, 0), ("c", 20, 20), ("d", 0, 20)]]
    edges = [{"source": s, "target": t, "length": 20} for s, t in [("a", "b"), ("b", "c"), ("c", "d"), ("d", "a")]]
    return instance_from_dict({"name": "square", "vertices": verts, "edges": edges})


@pytest.mark.parametrize("cv", [0.0, 0.3])
def test_run_walks_visits_in_order_with_schedule_keeping(cv):
    from persmon_robot.irsim_world import run_walks

    inst = square()
    walks = [TimedWalk([0, 1, 2, 3], [4.0] * 4), TimedWalk([2, 3, 0, 1], [4.0] * 4, phase=30.0)]
    r, v, a, d, pd = run_walks(inst, walks, 200.0, noise=NoiseModel(cv), seed=1)
    for k, w in enumerate(walks):
        m = r == k
        plan = WalkMotion(inst, w).visits(-1e-9, 400.0)
        n = int(m.sum())
        assert n >= 7
        assert v[m].tolist() == plan.vertex[:n].tolist()  # the walk's vertices in its order
        assert np.all(np.diff(a[m]) > 0) and np.allclose(d[m], np.maximum(a[m], plan.depart[:n]))
        assert np.allclose(pd[m], plan.depart[:n])
        trav = a[m][1:] - d[m][:-1]
        assert trav.min() > 20 - 0.5 - 1e-9  # never faster than max_speed over the edge (less the radius)
        if cv == 0:  # no noise: only turning and accelerating, a few seconds per edge at most
            assert trav.max() < 20 + 5 and trav.mean() > 20
        else:
            assert trav.std() > 1.0  # the speed noise is there
