"""The simulated world (persmon_planner.world) and the measurement side (detections, online) without ROS,
each against an independent computation."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.detections import DetectionLedger
from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.online import GapEstimator, OnlineTracker, closed_gaps
from persmon_planner.stochastic.simulate import detect_events
from persmon_planner.world import AttackJudge, EventWorld, parse_attack


def random_visits(inst, horizon, rng, robots=2):
    """Arrival records of ``robots`` robots hopping uniformly between vertices, 1-6 s apart."""
    out = []
    for _ in range(robots):
        t = 0.0
        while t < horizon:
            t += float(rng.uniform(1.0, 6.0))
            out.append((int(rng.integers(inst.n)), t))
    out.sort(key=lambda x: x[1])
    return np.array([v for v, _ in out]), np.array([t for _, t in out])


def sense(world, vert, arr):
    """What the robots report: at each arrival, the events active there (as the world node answers)."""
    out = [(int(v), float(a), world.active(int(v), float(a))) for v, a in zip(vert, arr)]
    return [r for r in out if r[2]]


def test_active_events_match_a_brute_force_scan():
    inst = random_stochastic_instance(8, seed=3)
    w = EventWorld(inst, rate=0.5, seed=1, start=10.0)
    rng = np.random.default_rng(0)
    queries = [(int(rng.integers(inst.n)), float(rng.uniform(10, 400))) for _ in range(300)]
    got = [w.active(v, t) for v, t in sorted(queries, key=lambda q: q[1])]
    w.generate_to(500.0)
    want = [[k for k in range(len(w)) if w.verts[k] == v and w.times[k] <= t <= w.times[k] + w.durs[k]]
            for v, t in sorted(queries, key=lambda q: q[1])]
    assert got == want
    assert sum(map(len, got)) > 20  # the queries did see events
    assert np.all(np.diff(w.times) >= 0) and w.times.min() >= 10.0


def test_event_counts_are_poisson_at_rate_times_psi():
    inst = random_stochastic_instance(6, seed=2)
    w = EventWorld(inst, rate=2.0, seed=5)
    w.generate_to(2000.0)
    counts = np.bincount(w.verts, minlength=inst.n)
    mean = 2.0 * inst.psi * 2000.0
    assert np.all(np.abs(counts - mean) < 4 * np.sqrt(mean)), (counts, mean)


def test_sensed_reports_decide_events_as_detect_events_does():
    """Reports from world.active, counted by the ledger against the truth, give the detections that
    stochastic.simulate.detect_events computes from the same visits and events."""
    inst = random_stochastic_instance(10, seed=1)
    rng = np.random.default_rng(2)
    vert, arr = random_visits(inst, 3000.0, rng)
    w = EventWorld(inst, rate=0.3, seed=7)
    reports = sense(w, vert, arr)
    w.generate_to(3000.0)
    ledger = DetectionLedger(inst, rate=0.3, lag=5.0)
    since, until, evs = w.new_events()
    ledger.add_truth(since, until, w.rate, [(e["id"], inst.idx(e["vertex"]), e["start"], e["duration"]) for e in evs])
    for v, a, e in reports:
        ledger.add_report(v, a, e)
    now = 2990.0
    det, decided = detect_events(w.times, w.verts, w.durs, [(vert, arr)], now=now - 5.0)
    s = ledger.summary(now)
    assert s["events"] == int(decided.sum()) and s["detected"] == int((det & decided).sum())
    assert s["reward"] == pytest.approx(float(inst.phi[w.verts[det & decided]].sum()))
    assert s["truth"] and s["reports"] == len(reports) and sum(len(r[2]) for r in reports) >= s["detected"]
    pv = s["per_vertex"]
    for j in range(inst.n):
        m = decided & (w.verts == j)
        assert pv[str(inst.ids[j])] == {"events": int(m.sum()), "detected": int((det & m).sum())}


def test_ledger_without_truth_counts_distinct_reported_events():
    inst = random_stochastic_instance(4, seed=0)
    led = DetectionLedger(inst, rate=2.0, start=0.0, lag=5.0)
    for pos, t, eid in [(0, 12.0, ["a"]), (0, 10.0, ["a"]), (1, 11.0, ["b", "b"]), (2, 40.0, ["c"]), (3, 99.0, ["d"])]:
        led.add_report(pos, t, eid)
    s = led.summary(50.0)  # "d" is not yet counted (later than now - lag)
    assert s["truth"] is False and s["events"] is None
    assert s["detected"] == 3 and s["reports"] == 5
    assert s["reward"] == pytest.approx(float(inst.phi[[0, 1, 2]].sum()))
    assert s["f_estimate"] == pytest.approx(s["reward"] / (2.0 * 45.0))
    assert [s["per_vertex"][str(inst.ids[j])]["detected"] for j in range(4)] == [1, 1, 1, 0]
    pos, t = led.detections()
    assert pos.tolist() == [0, 1, 2, 3] and t.tolist() == [10.0, 11.0, 40.0, 99.0]


def test_gap_tracker_from_reports_equals_gaps_from_appearance_times():
    """The estimator fed with report times sees the same gaps and counts as one fed with the events'
    appearance times (an event is caught by the first arrival after it appeared, or never)."""
    inst = random_stochastic_instance(6, seed=4)
    rng = np.random.default_rng(3)
    vert, arr = random_visits(inst, 2000.0, rng)
    w = EventWorld(inst, rate=0.5, seed=2)
    led = DetectionLedger(inst, rate=0.5)
    for v, a, e in sense(w, vert, arr):
        led.add_report(v, a, e)
    tr = OnlineTracker(inst, rate=0.5, start=0.0, lag=5.0)
    dv, dt = led.detections()
    tr.update(1000.0, vert, arr, dv, dt)
    tr.update(2000.0, vert, arr, dv, dt)
    ref = GapEstimator(inst.psi, tr.believed, rate=0.5)
    det, _ = detect_events(w.times, w.verts, w.durs, [(vert, arr)])
    for j in range(inst.n):
        last = 0.0
        for cut in (995.0, 1995.0):
            g, n, last = closed_gaps(arr[vert == j], w.times[det & (w.verts == j)], last, cut)
            ref.add_gaps(j, g, n)
    assert ref.total.sum() > 50
    assert np.array_equal(tr.estimator.total, ref.total) and np.allclose(tr.estimator.expo, ref.expo)


def test_online_tracker_publishes_a_raised_psi():
    inst = random_stochastic_instance(5, seed=6)
    rng = np.random.default_rng(1)
    vert, arr = random_visits(inst, 6000.0, rng, robots=3)
    w = EventWorld(inst, rate=1.0, seed=3)
    w.set_true_arrivals(inst.psi * np.r_[5.0, np.ones(inst.n - 1)])
    led = DetectionLedger(inst)
    for v, a, e in sense(w, vert, arr):
        led.add_report(v, a, e)
    tr = OnlineTracker(inst, rate=1.0, durations=False)
    dv, dt = led.detections()
    data = None
    for now in np.arange(500.0, 6001.0, 500.0):
        data = tr.update(now, vert, arr, dv, dt) or data
    assert data is not None
    est = np.array([data["psi"][str(inst.ids[j])] for j in range(inst.n)])
    assert est[0] > 3 * inst.psi[0], est


def test_truth_changes_are_checked_and_apply_from_now_on():
    inst = random_stochastic_instance(4, seed=1)
    w = EventWorld(inst, rate=1.0, seed=0)
    with pytest.raises(ValueError, match="true_psi: expected 4"):
        w.set_true_arrivals([1.0, 2.0])
    with pytest.raises(ValueError, match="true_duration_scale"):
        w.set_true_durations([1.0, 0.0, 1.0, 1.0])
    w.generate_to(1000.0)
    w.set_true_arrivals(np.zeros(inst.n))
    w.generate_to(2000.0)
    assert len(w) > 0 and w.times.max() < 1000.0  # no events after psi became 0
    with pytest.raises(ValueError, match="event_rate"):
        EventWorld(inst, rate=-1.0)


def test_attack_judge_against_the_visits():
    inst = random_stochastic_instance(4, seed=1)
    ids = inst.ids
    ann = {"vertex": ids[2], "when": ids[0], "start": 10.0, "L": 5.0, "phi": 3.0, "psi": 1.0, "rho": 2.0}
    from persmon_msgs_json import MessageError

    with pytest.raises(MessageError, match="data.rho: missing"):
        parse_attack({k: v for k, v in ann.items() if k != "rho"}, inst)
    with pytest.raises(MessageError, match="data.L: must be >= 0"):
        parse_attack({**ann, "L": -1}, inst)
    with pytest.raises(MessageError, match="data.psi: expected a finite number"):
        parse_attack({**ann, "psi": float("nan")}, inst)
    judge = AttackJudge()
    judge.add(parse_attack(ann, inst))
    judge.add(parse_attack({**ann, "vertex": ids[3]}, inst))
    visits = [(1, 5.0), (0, 11.0), (2, 14.0), (1, 30.0)]  # leaves 0 at 11; reaches 2 at 14 <= 16, never 3
    assert judge.judge(visits[:2], complete_to=12.0) == []  # both still in progress
    res = judge.judge(visits, complete_to=20.0)
    assert [(r["vertex"], r["outcome"], r["attacker_payoff"], r["defender_payoff"]) for r in res] == [
        (ids[2], "captured", -1.0, 2.0), (ids[3], "success", 3.0, -3.0)]
    assert not judge.open and len(judge.results) == 2
