"""``persmon demo --algorithm <strategy>`` as processes on patrolling_sim's grid map (lockstep ``--speed max``).

The metrics in ``summary.json`` are checked against computations of this file from ``visits.csv``
(not the monitor's code): idleness as patrolling_sim's monitor.cpp defines it (time since the
previous visit of the vertex by any robot, a vertex's first visit not counted) and interferences
against an exact continuous-time count of encounters of the tracks the visits describe.

Every strategy runs end to end in-process (tests/nodes/test_reactive_inprocess.py: the same planner,
robot and monitor classes); as processes, three runs here cover the command, a base with noise, and
lossy communication with attrition.  ``PERSMON_ALL_STRATEGY_DEMOS=1`` runs the demo for every strategy.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest

from persmon_planner.instance import load_instance
from persmon_planner.strategies import REACTIVE_ALGORITHMS

# one worker runs this module: its module-scoped fixture (a demo run or a team of nodes) is built once, not
# once per pytest-xdist worker
pytestmark = pytest.mark.xdist_group("test_demo_reactive")



def demo(out: Path, graph: Path, *extra: str, timeout: float = 300) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).parent / "persmon"
    p = subprocess.run([str(exe), "demo", "--instance", str(graph), "--robots", "4", "--speed", "max", "--no-viz",
                        "--out", str(out), *extra], capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return p


def read_visits(path: Path, inst) -> list[tuple[int, int, float, float]]:
    """(robot, vertex position, arrive, depart) rows of visits.csv."""
    with open(path) as fh:
        return [(int(r["robot"]), inst.idx(int(r["vertex"]) if r["vertex"].lstrip("-").isdigit() else r["vertex"]),
                 float(r["arrive"]), float(r["depart"])) for r in csv.DictReader(fh)]


def idleness_by_hand(rows, n: int) -> dict:
    """patrolling_sim's definitions, written out plainly (population standard deviations)."""
    last: dict[int, float] = {}
    per: dict[int, list[float]] = {v: [] for v in range(n)}
    for _, v, a, _ in sorted(rows, key=lambda r: r[2]):
        if v in last:  # the first visit of each vertex opens its record and is not an interval
            per[v].append(a - last[v])
        last[v] = a

    def mean(xs):
        return sum(xs) / len(xs) if xs else 0.0

    def sd(xs):
        m = mean(xs)
        return math.sqrt(sum((x - m) ** 2 for x in xs) / len(xs)) if xs else 0.0

    means = [mean(per[v]) for v in range(n)]
    allx = [x for v in range(n) for x in per[v]]
    srt = sorted(means)
    med = (srt[(n - 1) // 2] + srt[n // 2]) / 2
    return {"per": {v: (mean(per[v]), sd(per[v]), len(per[v])) for v in range(n)}, "avg": mean(means),
            "median": med, "stddev": sd(means), "worst_avg": max(means), "min": min(allx), "max": max(allx),
            "global_avg": mean(allx), "global_stddev": sd(allx), "cycles": min(len(per[v]) for v in range(n))}


def check_idleness(summary: dict, rows, inst) -> None:
    got = summary["idleness"]
    exp = idleness_by_hand(rows, inst.n)
    assert sum(e["visits"] for e in got["vertices"].values()) == len(rows) - len({v for _, v, _, _ in rows})
    for v in range(inst.n):
        e = got["vertices"][str(inst.ids[v])]
        m, s, k = exp["per"][v]
        assert (e["mean"], e["stddev"], e["visits"]) == (pytest.approx(m), pytest.approx(s, abs=1e-9), k), v
    for key in ("avg", "median", "stddev", "worst_avg", "min", "max", "global_avg", "global_stddev"):
        assert got[key] == pytest.approx(exp[key], abs=1e-9), key
    assert got["cycles"] == exp["cycles"]


def exact_encounters(xy, rows, distance: float) -> list[tuple[float, float]]:
    """Every encounter (start, end) of two robots within ``distance``, in continuous time: the tracks are
    at each visit's vertex from arrival to departure and on the straight line between consecutive visits'
    vertices at constant speed (see field_metrics); the squared distance is quadratic on each piece."""
    tracks: dict[int, list[tuple[float, np.ndarray]]] = {}
    for r, v, a, d in sorted(rows, key=lambda x: (x[0], x[2])):
        tracks.setdefault(r, []).extend([(a, xy[v]), (d, xy[v])])

    def pos(tr, t):
        ts = [p[0] for p in tr]
        k = int(np.searchsorted(ts, t, side="right")) - 1
        if k < 0 or k >= len(tr) - 1:
            return None if k < 0 or t > ts[-1] else tr[-1][1]
        (t0, p0), (t1, p1) = tr[k], tr[k + 1]
        return p0 if t1 == t0 else p0 + (t - t0) / (t1 - t0) * (p1 - p0)

    out = []
    for a, b in combinations(sorted(tracks), 2):
        ta, tb = tracks[a], tracks[b]
        lo, hi = max(ta[0][0], tb[0][0]), min(ta[-1][0], tb[-1][0])
        cuts = sorted({t for t, _ in ta + tb if lo <= t <= hi} | {lo, hi})
        inside: list[tuple[float, float]] = []
        for t0, t1 in zip(cuts, cuts[1:]):
            if t1 <= t0:
                continue
            p0 = pos(ta, t0) - pos(tb, t0)
            vel = ((pos(ta, t1) - pos(tb, t1)) - p0) / (t1 - t0)  # linear on the piece
            A, B, C = vel @ vel, 2 * p0 @ vel, p0 @ p0 - distance ** 2
            if A == 0:
                if C <= 0:
                    inside.append((t0, t1))
                continue
            disc = B * B - 4 * A * C
            if disc < 0:
                continue
            s0, s1 = (-B - math.sqrt(disc)) / (2 * A), (-B + math.sqrt(disc)) / (2 * A)
            s0, s1 = max(s0, 0.0), min(s1, t1 - t0)
            if s0 <= s1:
                inside.append((t0 + s0, t0 + s1))
        for s, e in inside:  # contiguous pieces are one encounter
            if out and out[-1][2] == (a, b) and s <= out[-1][1] + 1e-9:
                out[-1] = (out[-1][0], max(out[-1][1], e), (a, b))
            else:
                out.append((s, e, (a, b)))
    return [(s, e) for s, e, _ in out]


def check_interferences(summary: dict, rows, inst) -> None:
    it = summary["interferences"]
    enc = exact_encounters(inst.xy, rows, it["distance"])
    long_ones = sum(1 for s, e in enc if e - s >= it["dt"])
    # sampling every dt finds every encounter lasting dt or more and cannot split or invent one
    assert long_ones <= it["count"] <= len(enc), (it["count"], long_ones, len(enc))
    assert sum(it["per_robot"].values()) == 2 * it["count"]


def check_ideal_moves(rows, inst, team=None) -> None:
    """Ideal motion: a robot's consecutive visits are neighbours, apart by the edge's length."""
    L = inst.length_matrix
    for r in team or sorted({x[0] for x in rows}):
        seq = sorted((a, v) for rr, v, a, _ in rows if rr == r)
        assert len(seq) > 3, r
        for (a0, u), (a1, w) in zip(seq, seq[1:]):
            assert a1 - a0 == pytest.approx(L[u, w]), (r, u, w)


def leg_ratios(rows, inst, min_visits: int, robots: int = 4) -> np.ndarray:
    """A base's legs: every robot has ``min_visits`` visits or more, consecutive ones at neighbours; the time
    between them over the edge's length."""
    L = inst.length_matrix
    ratios = []
    for r in range(robots):
        seq = sorted((a, v) for rr, v, a, _ in rows if rr == r)
        assert len(seq) >= min_visits, (r, len(seq))
        for (a0, u), (a1, w) in zip(seq, seq[1:]):
            assert np.isfinite(L[u, w]) and u != w, (r, u, w)  # a neighbour each time
            ratios.append((a1 - a0) / L[u, w])
    return np.array(ratios)


@pytest.fixture(scope="module")
def hcr_run(tmp_path_factory):
    BENCH_MAPS = Path(__file__).resolve().parents[2].parent / "shared" / "benchmarks" / "patrolling_sim_maps"

    if not BENCH_MAPS.is_dir():
        pytest.skip("shared/benchmarks not present beside the checkout")
    out = tmp_path_factory.mktemp("hcr") / "demo"
    p = demo(out, BENCH_MAPS / "grid.graph", "--algorithm", "hcr", "--duration", "2400")
    return out, p


def test_hcr_demo_metrics_from_visits_csv(hcr_run, bench_maps):
    out, p = hcr_run
    inst = load_instance(bench_maps / "grid.graph")
    s = json.loads((out / "summary.json").read_text())
    rows = read_visits(out / "visits.csv", inst)
    assert s["plan"]["kind"] == "reactive" and s["plan"]["algorithm"] == "hcr" and len(s["plan"]["robots"]) == 4
    assert s["visits"] == len(rows) and s["time"] == pytest.approx(2400.0)
    assert "idleness: avg" in p.stdout
    check_ideal_moves(rows, inst)
    assert {v for _, v, _, _ in rows} == set(range(inst.n))
    check_idleness(s, rows, inst)
    assert s["idleness"]["cycles"] >= 1
    check_interferences(s, rows, inst)
    events = [e["event"] for e in s["status"]]
    assert "robot_lost" not in events


def test_export_writes_the_interference_counts(hcr_run, tmp_path, bench_maps):
    out, _ = hcr_run
    s = json.loads((out / "summary.json").read_text())
    exe = Path(sys.executable).parent / "persmon"
    p = subprocess.run([str(exe), "export", str(out), "--format", "patrolling_sim", "-o", str(tmp_path / "ps"),
                        "--period", "100", "--instance", str(bench_maps / "grid.graph")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    rows = (tmp_path / "ps" / "persmon_idleness.csv").read_text().splitlines()
    counts = [int(r.split(";")[4]) for r in rows[1:]]
    assert counts == sorted(counts) and counts[-1] <= s["interferences"]["count"]
    times = [e[0] for e in s["interferences"]["events"]]
    last_t = float(rows[-1].split(";")[0])
    assert counts[-1] == sum(1 for t in times if t <= last_t + 0.05)  # the count so far, at each visit


@pytest.mark.skipif(not os.environ.get("PERSMON_ALL_STRATEGY_DEMOS"), reason="PERSMON_ALL_STRATEGY_DEMOS=1 runs "
                    "the demo as processes for every strategy (in-process for every one: tests/nodes)")
@pytest.mark.parametrize("algorithm", REACTIVE_ALGORITHMS)
def test_every_strategy_as_processes(tmp_path, bench_maps, algorithm):
    out = tmp_path / "demo"
    demo(out, bench_maps / "grid.graph", "--algorithm", algorithm, "--duration", "800")
    inst = load_instance(bench_maps / "grid.graph")
    s = json.loads((out / "summary.json").read_text())
    rows = read_visits(out / "visits.csv", inst)
    check_ideal_moves(rows, inst)
    check_idleness(s, rows, inst)


def test_hcr_on_noisy_bases(tmp_path, bench_maps):
    """``--motion base --speed-cv 0.2``: each robot drives a base_sim; the visits are where the bases got."""
    out = tmp_path / "base"
    demo(out, bench_maps / "grid.graph", "--algorithm", "hcr", "--duration", "1600", "--motion", "base",
         "--speed-cv", "0.2")
    inst = load_instance(bench_maps / "grid.graph")
    s = json.loads((out / "summary.json").read_text())
    rows = read_visits(out / "visits.csv", inst)
    ratios = leg_ratios(rows, inst, min_visits=6)
    assert 0.85 < float(np.mean(ratios)) < 1.15 and float(np.std(ratios)) > 0.05, ratios  # noisy, unbiased
    check_idleness(s, rows, inst)


def test_lossy_comm_and_attrition(tmp_path, bench_maps):
    """``--comm-loss 0.5 --attrition 700`` with ahpa: robot 0 is stopped, the monitor reports it lost, the
    others are told (ahpa recomputes its cells) and still patrol every vertex afterwards."""
    out = tmp_path / "att"
    p = demo(out, bench_maps / "grid.graph", "--algorithm", "ahpa", "--duration", "3000", "--comm-loss", "0.5",
             "--attrition", "700")
    assert "attrition at 700: stopped robot 0 (silent since t=700" in p.stdout, p.stdout
    inst = load_instance(bench_maps / "grid.graph")
    s = json.loads((out / "summary.json").read_text())
    rows = read_visits(out / "visits.csv", inst)
    lost = [e for e in s["status"] if e["event"] == "robot_lost"]
    assert [e["robot"] for e in lost] == [0], lost
    t_lost = lost[0]["time"]
    assert max(a for r, _, a, _ in rows if r == 0) <= 700 <= t_lost
    assert not any(e["event"] == "replan" for e in s["plans"][1:]) and len(s["plans"]) == 1  # no new plan
    for k in (1, 2, 3):
        log = (out / "logs" / f"persmon_robot_{k}.log").read_text()
        assert "team now [1, 2, 3]" in log, log[-2000:]
        beat = [ln for ln in log.splitlines() if "comm loss 0.5" in ln]
        assert beat, log[:1000]
    after = {v for r, v, a, _ in rows if a > t_lost + 300}
    assert after == set(range(inst.n)), sorted(set(range(inst.n)) - after)
    check_ideal_moves(rows, inst, team=[1, 2, 3])
    check_idleness(s, rows, inst)


def test_hcr_on_irsim_bases(tmp_path, bench_maps):
    """``--motion base --engine irsim``: the four robots drive in one ir-sim world (turning, accelerating,
    steering around each other) at the speed that covers an edge's drawing in its length
    (``demo_reactive.irsim_reactive_params``), the world waiting for each next goal: each robot's visits
    are neighbours, and an edge takes its length plus what turning and accelerating cost, less at most the
    ``beside`` radius at a crowded vertex (0.7 of grid.graph's 5.7-unit drawings: 12 %).  Measured: legs
    0.97-1.06 of their length, mean 1.03 and 1.00 in two runs.  (Before the world's unit scaling, 1.0-1.4 or
    about 5 times.)"""
    pytest.importorskip("irsim")
    out = tmp_path / "irsim"
    demo(out, bench_maps / "grid.graph", "--algorithm", "hcr", "--duration", "800", "--motion", "base",
         "--engine", "irsim", "--timeout", "400", timeout=500)
    inst = load_instance(bench_maps / "grid.graph")
    s = json.loads((out / "summary.json").read_text())
    rows = read_visits(out / "visits.csv", inst)
    ratios = leg_ratios(rows, inst, min_visits=7)  # 800 / 76: 10 legs at most
    assert min(ratios) > 0.85 and 0.95 < float(np.mean(ratios)) < 1.15 and max(ratios) < 2.0, ratios
    assert not [e for e in s["status"] if e["event"] in ("robot_lost", "stalled")], s["status"]
    check_idleness(s, rows, inst)


def test_irsim_patience_widens_the_stuck_and_stall_rules_only():
    """The ir-sim world may wait ``await_goal`` wall s for each robot's goal in turn: the clock's stall rule and
    the monitor's stuck rule wait ``robots * await_goal + 10`` (never less than they did); nothing else changes."""
    from persmon_planner.demo_reactive import irsim_patience
    from persmon_planner.scenario import patrol_nodes

    specs = patrol_nodes(robots=4, motion="base", kind="reactive", algorithm="hcr", base_params={"engine": "irsim"})
    out = irsim_patience(specs, 4, 5.0)
    by = {s.executable: s for s in out}
    assert by["clock"].parameters["stall_timeout"] == 30.0 and by["monitor"].parameters["stuck_timeout"] == 30.0
    rest = [(a, b) for a, b in zip(specs, out) if a.executable not in ("clock", "monitor")]
    assert rest and all(a == b for a, b in rest)
    big = irsim_patience([type(by["clock"])(**{**by["clock"].__dict__, "parameters": {"stall_timeout": 99.0}})], 4, 5.0)
    assert big[0].parameters["stall_timeout"] == 99.0
