"""The results row's metrics from a run's visits, by the monitor's own measurement code (no ROS).

* ``idleness.*``: ``persmon_planner.idleness.idleness_stats`` (the peer's ``monitor.cpp``
  definitions: a visit's idleness is the time since the previous visit of its vertex by any robot,
  first visits not counted) over ``[0, duration]``;
* ``latency.max``: the largest observed gap of Definition 3.2.1 (``monitoring.LatencyTracker``,
  the monitor's tracker), ``latency.max_weighted`` the largest observed gap / r(v) over the vertices
  with a finite r(v), ``violations`` the vertices over r(v) (``measurement.latency_report``: a gap or
  the time since the last visit at the end);
* ``visits``: visits arriving in ``[0, duration)``.

Both engines feed their visits through :func:`metrics`, so a difference between them is one of the
visits, never of the measurement.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..instance.model import Instance

METRICS = ("idleness.avg", "idleness.worst_avg", "idleness.max", "idleness.stddev", "latency.max",
           "latency.max_weighted", "violations", "visits", "robots_lost", "replans", "reward", "f")


def _f(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def metrics(inst: Instance, vertex: np.ndarray, arrive: np.ndarray, depart: np.ndarray, robot: np.ndarray,
            duration: float) -> dict[str, Any]:
    from ..idleness import idleness_stats
    from ..measurement import latency_report
    from ..monitoring import LatencyTracker

    m = arrive < duration
    vertex, arrive, depart, robot = vertex[m], arrive[m], depart[m], robot[m]
    idl = idleness_stats(zip(vertex.tolist(), arrive.tolist(), robot.tolist()), inst.n, start=0.0, end=duration)
    tr = LatencyTracker(inst.n)
    for v, a, d, r in zip(vertex.tolist(), arrive.tolist(), depart.tolist(), robot.tolist()):
        tr.add(v, a, d, r)
    rep = latency_report(inst, tr, duration)
    mx = tr.stats(duration)["max"]
    r = np.asarray(inst.r, dtype=float)
    fin = np.isfinite(r) & (r > 0) & ~np.isnan(mx)
    return {
        "idleness.avg": _f(idl.get("avg")),
        "idleness.worst_avg": _f(idl.get("worst_avg")),
        "idleness.max": _f(idl.get("max")),
        "idleness.stddev": _f(idl.get("stddev")),
        "latency.max": _f(rep.max_latency),
        "latency.max_weighted": _f(np.max(mx[fin] / r[fin])) if fin.any() else None,
        "violations": len(rep.violations),
        "visits": int(len(vertex)),
        "idleness": idl,
    }
