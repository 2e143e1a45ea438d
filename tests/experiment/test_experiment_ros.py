"""The ros engine (each cell a ``persmon demo``): SIGINT midway and resume, and its agreement with the
sim engine (identical visits for walk plans, ideal and noisy base motion with the same seed; the same
idleness for reactive strategies at comm_loss 0, within the tolerance stated below).  Kept short:
each run is a demo of a few processes (start-up dominates), 300-1800 sim s at full lockstep speed."""

from __future__ import annotations

import signal
import subprocess

import pytest
from conftest import EXE, by_params, log_rows, visits_of, write_config

# Reactive strategies at comm_loss 0: the sim engine hears every message sent by the time a robot
# decides; a robot node hears those sent more than the lockstep window (half the shortest edge)
# before, the rest possibly later, so a decision can differ and the runs part.  Stated tolerance:
# idleness avg and worst_avg within 5 %, visits within 5 %.  Observed (grid hcr/cr 3 robots 1500 s,
# cumberland hcr/dtag/ahpa 3 robots 1800 s): identical visits.
REACTIVE_TOL = 0.05


def sweep(cfg, out, engine: str, jobs: int = 2, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([EXE, "experiment", str(cfg), "--out", str(out), "--engine", engine, "--jobs", str(jobs)],
                          capture_output=True, text=True, timeout=timeout)


def same_visits(out, a: str, b: str) -> None:
    va = sorted(visits_of(out, a), key=lambda x: (x[0], x[2]))
    vb = sorted(visits_of(out, b), key=lambda x: (x[0], x[2]))
    assert len(va) == len(vb) and len(va) > 5
    for x, y in zip(va, vb):
        assert x[:2] == y[:2] and x[2] == pytest.approx(y[2], abs=1e-6) and x[3] == pytest.approx(y[3], abs=1e-6)


@pytest.mark.heavy(66)
def test_ros_sigint_resume_and_walks_identical_to_sim(maps, tmp_path):
    """2 maps x 2 algorithms x 1 team size x 1 seed (4 demos: the 16-cell version is the sim engine's)."""
    cfg = write_config(tmp_path / "c.yaml", {
        "maps": [str(maps / "grid.graph"), str(maps / "example.graph")], "algorithms": ["tsp-spacing", "hcr"],
        "robots": 2, "seeds": 0, "duration": 300, "graph_latency": 2000, "save_visits": True})
    out = tmp_path / "out"
    assert sweep(cfg, out, "sim").returncode == 0  # first: the plans the ros runs take too (DIR/plans)
    p = subprocess.Popen([EXE, "experiment", str(cfg), "--out", str(out), "--engine", "ros", "--jobs", "2"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    import time

    t0 = time.monotonic()
    while p.poll() is None and time.monotonic() - t0 < 400:
        if sum(r["engine"] == "ros" for r in log_rows(out)) >= 1:
            p.send_signal(signal.SIGINT)
            break
        time.sleep(0.1)
    _, err = p.communicate(timeout=120)
    first = [r for r in log_rows(out) if r["engine"] == "ros"]
    assert 1 <= len(first) <= 4 and (p.returncode == 130 or len(first) == 4), err
    again = sweep(cfg, out, "ros")
    assert again.returncode == 0, again.stderr
    assert f"{len(first)} already done" in again.stderr  # the finished ros cells (the sim ones are other cells)
    ros = [r for r in log_rows(out) if r["engine"] == "ros"]
    assert len(ros) == 4 and len({r["cell"] for r in ros}) == 4  # each cell exactly once
    assert ros[:len(first)] == first and all(r["status"] == "ok" for r in ros)
    sim, rs = by_params(out, "sim"), by_params(out, "ros")
    assert sim.keys() == rs.keys()
    for k in sim:
        row_s = next(r for r in log_rows(out) if r["cell"] == sim[k])
        row_r = next(r for r in log_rows(out) if r["cell"] == rs[k])
        if row_s["algorithm"] == "tsp-spacing":
            same_visits(out, sim[k], rs[k])
            for m in ("idleness.avg", "idleness.max", "latency.max", "visits"):
                assert row_s[m] == pytest.approx(row_r[m]), m
        else:
            for m in ("idleness.avg", "idleness.worst_avg"):
                assert row_r[m] == pytest.approx(row_s[m], rel=REACTIVE_TOL), (k, m)


def test_ros_base_noise_identical_to_sim(maps, tmp_path):
    cfg = write_config(tmp_path / "c.yaml", {
        "maps": str(maps / "example.graph"), "algorithms": "tsp-spacing", "robots": 2, "seeds": 3,
        "duration": 400, "motion": "base", "speed_cv": 0.2, "stop_rate": 0.01, "stop_mean": 5,
        "graph_latency": 2000, "save_visits": True})
    out = tmp_path / "out"
    assert sweep(cfg, out, "sim").returncode == 0
    p = sweep(cfg, out, "ros", jobs=1)
    assert p.returncode == 0, p.stderr
    assert list(out.rglob("summary.json")) and not list(out.rglob("patrol.png"))  # a cell's demo: --no-plot
    (k,) = by_params(out, "sim")
    same_visits(out, by_params(out, "sim")[k], by_params(out, "ros")[k])


@pytest.mark.heavy(49)
def test_ros_reactive_agrees_with_sim(maps, tmp_path):
    cfg = write_config(tmp_path / "c.yaml", {
        "maps": str(maps / "cumberland.graph"), "algorithms": ["hcr", "dtag"], "robots": 3, "seeds": 0,
        "duration": 1800, "comm_loss": 0})
    out = tmp_path / "out"
    assert sweep(cfg, out, "sim").returncode == 0
    p = sweep(cfg, out, "ros")
    assert p.returncode == 0, p.stderr
    rows = {r["cell"]: r for r in log_rows(out)}
    sim, ros = by_params(out, "sim"), by_params(out, "ros")
    for k in sim:
        a, b = rows[sim[k]], rows[ros[k]]
        for m in ("idleness.avg", "idleness.worst_avg"):
            assert b[m] == pytest.approx(a[m], rel=REACTIVE_TOL), (a["algorithm"], m, a[m], b[m])
        assert b["visits"] == pytest.approx(a["visits"], rel=0.05)
