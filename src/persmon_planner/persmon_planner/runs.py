"""Recorded runs, offline (no ROS): ``persmon evaluate-bag`` and ``persmon export``.

A run is read from a rosbag2 bag written by the recorder node (``persmon demo --record``; read
with ``rosbags``) or from a demo output folder (``summary.json`` and ``visits.csv``).  From its
visits we recompute what the monitor computed live: the latency table (``monitoring.LatencyTracker``,
Definition 3.2.1 over the observed window) and, for Markov plans, the detections.  The random
events are the world node's (its ``/persmon/truth/events`` is recorded but not read here), so we give
the monitor's own last summary as recorded and beside it the *expected* detections given the
visits actually made (``online.visit_exposures``: psi_j E[min(L_j, g)] summed over the gaps g at j).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .instance.model import Instance


@dataclass
class Run:
    """What a run left behind: instance document (if recorded), plans, visits, end time."""

    instance_doc: dict[str, Any] | None
    instance_name: str | None
    plans: list[dict[str, Any]]
    robot: list[int] = field(default_factory=list)
    vertex: list[Any] = field(default_factory=list)  # vertex ids as published
    arrive: list[float] = field(default_factory=list)
    depart: list[float] = field(default_factory=list)
    t_end: float = 0.0
    detections: dict[str, Any] | None = None  # the monitor's last detection summary
    source: str = ""


def _sim_s(stamp) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def read_bag(path: str | Path) -> Run:
    """A bag of the recorder node: instance, plans, visits, the last /clock and detection summary."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if not (p / "metadata.yaml").is_file():
        raise OSError(f"{p}: not a rosbag2 bag (no metadata.yaml; did the recorder stop cleanly?)")
    ts = get_typestore(Stores.ROS2_JAZZY)
    run = Run(None, None, [], source=str(p))
    wanted = {"/persmon/instance", "/persmon/plan", "/persmon/visits", "/persmon/detections", "/clock"}
    with Reader(p) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, _, raw in reader.messages(connections=conns):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/clock":
                run.t_end = max(run.t_end, _sim_s(msg.clock))
                continue
            try:
                doc = json.loads(msg.data)
            except ValueError:
                continue  # a malformed message was dropped live too
            if conn.topic == "/persmon/instance":
                run.instance_doc = doc.get("document")
                run.instance_name = (run.instance_doc or {}).get("name")
            elif conn.topic == "/persmon/plan":
                run.plans.append(doc)
            elif conn.topic == "/persmon/visits":  # a `visit`, or a robot's `visits` batch
                for e in (doc["visits"] if doc.get("type") == "visits" else [doc]):
                    run.robot.append(int(doc["robot"]))
                    run.vertex.append(e["vertex"])
                    run.arrive.append(float(e["arrive"]))
                    run.depart.append(float(e["depart"]))
            elif conn.topic == "/persmon/detections" and doc.get("kind") == "summary":
                run.detections = doc.get("data")
                run.t_end = max(run.t_end, float(doc.get("time", 0.0)))
    return run


def read_folder(path: str | Path) -> Run:
    """A ``persmon demo`` output folder: ``summary.json`` and ``visits.csv``."""
    p = Path(path)
    s = json.loads((p / "summary.json").read_text())
    run = Run(None, s.get("instance"), s.get("plans") or ([s["plan"]] if s.get("plan") else []),
              t_end=float(s.get("time", 0.0)), detections=s.get("detections"), source=str(p))
    with open(p / "visits.csv") as fh:
        for row in csv.DictReader(fh):
            v: Any = row["vertex"]
            run.robot.append(int(row["robot"]))
            run.vertex.append(v)
            run.arrive.append(float(row["arrive"]))
            run.depart.append(float(row["depart"]))
    return run


def read_run(path: str | Path) -> Run:
    """A bag (a folder with ``metadata.yaml``) or a demo output folder (with ``summary.json``)."""
    p = Path(path)
    if (p / "metadata.yaml").is_file():
        return read_bag(p)
    if (p / "summary.json").is_file():
        if (p / "bag" / "metadata.yaml").is_file():
            return read_bag(p / "bag")
        return read_folder(p)
    raise OSError(f"{p}: neither a rosbag2 bag (metadata.yaml) nor a persmon demo folder (summary.json)")


def run_instance(run: Run, instance: str | None = None) -> Instance:
    """The run's instance: ``instance`` (a file) if given, else the recorded one, else the shipped
    default when the run names it."""
    from .instance import instance_from_dict, load_instance
    from .scenario import default_instance_path

    if instance:
        return load_instance(instance)
    if run.instance_doc is not None:
        return instance_from_dict(run.instance_doc)
    default = load_instance(default_instance_path())
    if run.instance_name in (None, default.name):
        return default
    raise ValueError(f"--instance: the run {run.source!r} used instance {run.instance_name!r}, which it does not "
                     f"contain; give its file")


def _positions(inst: Instance, run: Run) -> np.ndarray:
    """Vertex positions of the run's visits (ids from CSV are strings: matched as str)."""
    by_str = {str(v): k for k, v in enumerate(inst.ids)}
    out = []
    for i, v in enumerate(run.vertex):
        if str(v) not in by_str:
            raise ValueError(f"visits[{i}].vertex: unknown vertex {v!r} (instance {inst.name!r})")
        out.append(by_str[str(v)])
    return np.asarray(out, dtype=int)


def _num(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def evaluate_run(inst: Instance, run: Run, warmup: float = 0.0) -> dict[str, Any]:
    """The latency table as the monitor computes it (``latency`` keyed by vertex id, as ``persmon
    evaluate``), and for Markov plans the detections (see the module docstring)."""
    from .monitoring import LatencyTracker

    tr = LatencyTracker(inst.n)
    pos = _positions(inst, run)
    for r, v, a, d in zip(run.robot, pos, run.arrive, run.depart):
        tr.add(int(v), a, d, robot=r)
    now = max([run.t_end] + list(run.arrive))
    st = tr.stats(now, since=warmup)
    ids = [str(v) for v in inst.ids]
    mx, cur = st["max"], st["current"]
    over = lambda x, k: not np.isnan(x) and x > inst.r[k] + 1e-9  # noqa: E731
    viol = [inst.ids[k] for k in range(inst.n) if over(mx[k], k) or over(cur[k], k)]
    finite = mx[~np.isnan(mx)]
    out: dict[str, Any] = {
        "source": run.source, "instance": inst.name, "time": now, "visits": len(tr),
        "latency": {ids[k]: _num(mx[k]) for k in range(inst.n)},
        "current": {ids[k]: 0.0 if np.isnan(cur[k]) else float(cur[k]) for k in range(inst.n)},
        "constraint": {ids[k]: _num(inst.r[k]) for k in range(inst.n)},
        "visit_count": {ids[k]: int(st["visits"][k]) for k in range(inst.n)},
        "max_latency": float(finite.max()) if finite.size else None,
        "violations": viol,
    }
    kind = run.plans[-1].get("kind") if run.plans else None
    out["kind"] = kind
    if kind == "markov":
        out["detections"] = expected_detections(inst, run, pos)
    return out


def expected_detections(inst: Instance, run: Run, pos: np.ndarray) -> dict[str, Any]:
    """Expected detections given the visits (eq. 4.3 conditioned on the trajectory), beside the
    monitor's recorded summary: per vertex psi_j * sum over gaps E[min(L_j, g)] events per unit
    rate, and ``f_given_visits`` = sum_j phi_j psi_j exposure_j / span."""
    from .online import visit_exposures
    from .stochastic.model import StochasticModel

    model = StochasticModel(inst)
    start = float(run.plans[0].get("start_time", 0.0)) if run.plans else 0.0
    end = max([run.t_end] + list(run.arrive))
    arr = np.asarray(run.arrive, dtype=float)
    # the events that appeared by end - T can all be decided from the visits (T the longest duration)
    t1 = max(start, end - float(model.T))
    expo = visit_exposures(list(model.durations), pos, arr, start, t1)
    span = max(t1 - start, 1e-9)
    expected = inst.psi * expo
    ids = [str(v) for v in inst.ids]
    return {
        "window": [start, t1],
        "f_given_visits": float(np.sum(inst.phi * expected) / span),
        "expected_per_unit_rate": {ids[j]: float(expected[j]) for j in range(inst.n)},
        "visit_frequency": {ids[j]: float(np.sum(pos == j) / max(end - start, 1e-9)) for j in range(inst.n)},
        "monitor": run.detections,
    }


# ---------------------------------------------------------------------------------- patrolling_sim
IDLENESS_HEADER = "Time;Robot;Node;Idleness;Interferences"
TIMERESULTS_HEADER = "Time;Idleness min;Idleness avg;Idleness stddev;Idleness max;Interferences"


def patrolling_sim_rows(node: np.ndarray, robot: list[int], arrive: list[float], start: float, end: float,
                        period: float = 180.0, interferences: list[float] | None = None
                        ) -> tuple[list[tuple], list[tuple]]:
    """The rows of patrolling_sim's ``monitor.cpp``: per visit (in arrival order) the node's idleness
    = time since its previous visit's *arrival* (since ``start`` for its first visit; patrolling_sim
    counts goals reached, not departures), and every ``period`` s the running min, mean, population
    stddev and max of all idleness values so far (its min skips values below 0.1, as theirs does).
    The Interferences column is the number of encounters so far, as the peer's ``interference_cnt``
    (``interferences``: their times, persmon_planner.field_metrics; None: 0 throughout, as the peer's
    always-false check gives)."""
    times_i = np.sort(np.asarray(interferences if interferences is not None else [], dtype=float))

    def cnt(t: float) -> int:
        return int(np.searchsorted(times_i, t, side="right"))

    order = np.argsort(np.asarray(arrive), kind="stable")
    last: dict[int, float] = {}
    idl_rows, samples, times = [], [], []
    for k in order:
        t, v = float(arrive[k]), int(node[k])
        idl = t - last.get(v, start)
        last[v] = t
        idl_rows.append((t, int(robot[k]), v, idl, cnt(t)))
        samples.append(idl)
        times.append(t)
    tr_rows = []
    s, mn, mxv = np.asarray(samples), 0.0, 0.0
    k = 0
    t = start + period
    n = 0
    while t <= end + 1e-9:
        while k < len(times) and times[k] <= t:
            x = samples[k]
            mxv = max(mxv, x)
            if x < mn or mn < 0.1:
                mn = x
            k += 1
        n = k
        if n:
            avg = float(s[:n].mean())
            sd = float(s[:n].std())
            tr_rows.append((t - start, mn, avg, sd, mxv, cnt(t)))
        t += period
    return idl_rows, tr_rows


def export_patrolling_sim(inst: Instance, run: Run, out: str | Path, exp: str = "persmon", period: float = 180.0,
                          distance: float | None = None) -> list[Path]:
    """Write ``<out>/<exp>_idleness.csv``, ``<out>/<exp>_timeresults.csv`` and append ``<out>/<exp>``
    to ``<out>/experiments.txt`` (patrolling_sim's monitor layout; nodes are instance positions).
    Interferences: the encounters within ``distance`` (default the peer's 2) of the tracks rebuilt from
    the visits (persmon_planner.field_metrics, as the monitor's summary counts them)."""
    from .field_metrics import INTERFERENCE_DISTANCE, interference_summary

    o = Path(out)
    o.mkdir(parents=True, exist_ok=True)
    pos = _positions(inst, run)
    start = float(run.plans[0].get("start_time", 0.0)) if run.plans else 0.0
    end = max([run.t_end] + list(run.arrive))
    inter = interference_summary(inst.xy, run.robot, pos, run.arrive, run.depart,
                                 INTERFERENCE_DISTANCE if distance is None else distance, end=end, max_events=None)
    times = None if inter["count"] is None else [e[0] for e in inter["events"]]
    idl, tr = patrolling_sim_rows(pos, run.robot, run.arrive, start, end, period, times)
    f1, f2 = o / f"{exp}_idleness.csv", o / f"{exp}_timeresults.csv"
    with open(f1, "w") as fh:
        fh.write(IDLENESS_HEADER + "\n")
        for t, r, v, x, i in idl:
            fh.write(f"{t:.1f};{r};{v};{x:.1f};{i}\n")
    with open(f2, "w") as fh:
        fh.write(TIMERESULTS_HEADER + "\n")
        for row in tr:
            fh.write("{:.1f};{:.1f};{:.1f};{:.1f};{:.1f};{}\n".format(*row))
    with open(o / "experiments.txt", "a") as fh:
        fh.write(f"{o / exp}\n")
    return [f1, f2, o / "experiments.txt"]


# ---------------------------------------------------------------------------------- CLI
def add_parsers(sub) -> None:
    """``persmon evaluate-bag`` and ``persmon export``."""
    eb = sub.add_parser("evaluate-bag", help="latency table (and Markov detections) recomputed from a recorded run")
    eb.add_argument("bag", help="rosbag2 bag of `persmon demo --record` (or a demo output folder)")
    eb.add_argument("--instance", default=None, help="instance file (default: the one recorded in the bag)")
    eb.add_argument("--warmup", type=float, default=0.0, help="ignore gaps that start before this sim time")
    eb.set_defaults(func=cmd_evaluate_bag)
    ex = sub.add_parser("export", help="write a recorded run in another tool's results layout")
    ex.add_argument("run", help="demo output folder or rosbag2 bag")
    ex.add_argument("--format", required=True, choices=["patrolling_sim"])
    ex.add_argument("--instance", default=None, help="instance file (default: recorded, or the shipped one)")
    ex.add_argument("-o", "--output", default=None, help="results folder (default: <run>/patrolling_sim)")
    ex.add_argument("--name", default="persmon", help="experiment name, the files' prefix")
    ex.add_argument("--period", type=float, default=180.0,
                    help="sim s between timeresults rows (patrolling_sim's TIMEOUT_WRITE_RESULTS)")
    ex.add_argument("--interference-distance", type=float, default=None, metavar="D",
                    help="robots within D map units interfere (default 2, the peer's INTERFERENCE_DISTANCE)")
    ex.set_defaults(func=cmd_export)


def cmd_evaluate_bag(args) -> int:
    run = read_run(args.bag)
    print(json.dumps(evaluate_run(run_instance(run, args.instance), run, args.warmup), indent=1, default=float))
    return 0


def cmd_export(args) -> int:
    run = read_run(args.run)
    out = args.output or str(Path(args.run) / "patrolling_sim")
    for p in export_patrolling_sim(run_instance(run, args.instance), run, out, args.name, args.period,
                                   args.interference_distance):
        print(f"wrote {p}")
    return 0
