"""A robot's position in the plane from its schedule (ideal motion; no ROS).

Consecutive visits of every motion (a walk expanded along shortest paths, a Markov chain's
steps, a transition between plans) are joined by one edge of the instance, travelled at unit
speed.  Between departing ``u`` at ``d`` and arriving at ``v`` at ``a`` the robot is on the
straight segment from ``xy[u]`` to ``xy[v]``, at the fraction ``(t - d) / (a - d)`` of it (the
instance's x, y are a drawing, not the metric: edge lengths need not be Euclidean, so we
interpolate in time, not in distance).  Until ``d`` it is at ``u``.  The heading is the
segment's direction (the last one while it waits).
"""

from __future__ import annotations

import math

import numpy as np


def interpolate(xy: np.ndarray, prev: tuple[int, float], nxt: tuple[int, float] | None, t: float,
                heading: float = 0.0) -> tuple[float, float, float]:
    """``(x, y, yaw)`` at ``t`` for a robot that departs ``prev = (u, d)`` towards ``nxt = (v, a)``.

    ``nxt`` None (no next visit known) or ``t <= d``: at ``u``, yaw ``heading`` (or towards v).
    """
    u, d = int(prev[0]), float(prev[1])
    x0, y0 = float(xy[u, 0]), float(xy[u, 1])
    if nxt is None:
        return x0, y0, heading
    v, a = int(nxt[0]), float(nxt[1])
    x1, y1 = float(xy[v, 0]), float(xy[v, 1])
    yaw = math.atan2(y1 - y0, x1 - x0) if (x1, y1) != (x0, y0) else heading
    if t <= d or a <= d:
        return x0, y0, yaw
    f = min(1.0, (t - d) / (a - d))
    return x0 + f * (x1 - x0), y0 + f * (y1 - y0), yaw


def next_visit(motion, t: float, horizon: float) -> tuple[int, float] | None:
    """The first visit ``(vertex, arrive)`` of ``motion`` arriving in ``[t, t + horizon)``, if any."""
    b = motion.visits(t, t + horizon)
    if not len(b.vertex):
        return None
    return int(b.vertex[0]), float(b.arrive[0])


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)
