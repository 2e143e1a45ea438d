"""A sweep killed with SIGINT midway and run again: every cell exactly once, the finished ones not
re-run (sim engine); the same sweep through a real local Dask cluster equals ``--jobs 2``."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import EXE, log_rows, rows, write_config

from persmon_planner.experiment.runner import results_equal


def small(maps, **kw) -> dict:
    """2 maps x 2 algorithms x 2 team sizes x 2 seeds (reactive: seeded, so reruns are identical)."""
    return {"maps": [str(maps / "grid.graph"), str(maps / "cumberland.graph")], "algorithms": ["hcr", "cr"],
            "robots": [2, 4], "seeds": [0, 1], "duration": 900, **kw}


def interrupt_when(out: Path, proc: subprocess.Popen, at_least: int, limit: float = 300.0) -> None:
    """SIGINT once ``at_least`` runs are in the log (a progress condition, not a wall-clock delay)."""
    t0 = time.monotonic()
    log = out / "results.jsonl"
    while proc.poll() is None and time.monotonic() - t0 < limit:
        if log.exists() and log.read_bytes().count(b"\n") >= at_least:
            proc.send_signal(signal.SIGINT)
            return
        time.sleep(0.02)


def test_sigint_midway_then_resume_runs_each_cell_once(maps, tmp_path):
    cfg = write_config(tmp_path / "c.yaml", small(maps, save_visits=True))
    out = tmp_path / "out"
    cmd = [EXE, "experiment", str(cfg), "--out", str(out), "--jobs", "1"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    interrupt_when(out, p, 3)
    _, err = p.communicate(timeout=120)
    first = log_rows(out)
    if p.returncode == 130:  # interrupted with cells left (the usual case)
        assert 3 <= len(first) < 16, err
        assert "interrupted" in err
    else:  # the machine ran all 16 before the signal landed: still a valid (trivial) resume
        assert p.returncode == 0 and len(first) == 16, err
    assert [r["cell"] for r in rows(out)] == [r["cell"] for r in first]  # the table: whole rows of the runs done
    stamp = {r["cell"]: (out / "runs" / r["cell"] / "summary.json").stat().st_mtime_ns for r in first}
    p2 = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p2.returncode == 0, p2.stderr
    assert f"{len(first)} already done" in p2.stderr
    final = log_rows(out)
    cells = [r["cell"] for r in final]
    assert len(cells) == 16 and len(set(cells)) == 16  # every cell exactly once in the log
    assert final[:len(first)] == first  # the finished runs were not re-run (their rows untouched) ...
    assert all((out / "runs" / c / "summary.json").stat().st_mtime_ns == t for c, t in stamp.items())  # ... nor files
    assert all(r["status"] == "ok" for r in final)
    assert {(r["map"], r["algorithm"], r["robots"], r["seed"]) for r in final} == {
        (m, a, n, s) for m in ("grid", "cumberland") for a in ("hcr", "cr") for n in (2, 4) for s in (0, 1)}
    assert len(rows(out)) == 16 and (out / "report.md").is_file()
    assert (out / "idleness.avg.png").is_file() and (out / "box_idleness.max.png").is_file()
    # a third run has nothing to do; a config with one more seed runs only the 8 new cells
    p3 = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p3.returncode == 0 and "16 already done" in p3.stderr
    write_config(cfg, small(maps, seeds=[0, 1, 2], save_visits=True))
    p4 = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p4.returncode == 0 and "8 ok, 0 failed, 16 already done" in p4.stderr, p4.stderr


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_dask_cluster_equals_local_pool(maps, tmp_path):
    pytest.importorskip("distributed")
    dask = shutil.which("dask", path=str(Path(sys.executable).parent))
    if dask is None:
        pytest.skip("the dask command is not installed")
    cfg = write_config(tmp_path / "c.yaml", small(maps, duration=300))
    local = tmp_path / "local"
    p = subprocess.run([EXE, "experiment", str(cfg), "--out", str(local), "--jobs", "2"], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", ":0", "--no-show"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True, env=env)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen([dask, "worker", addr, "--nthreads", "1", "--nworkers", "1",
                                           "--no-dashboard", "--memory-limit", "0"], stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL, env=env, cwd=tmp_path))
        from distributed import Client

        with Client(addr, timeout="60s") as c:  # wait until both workers have joined
            c.wait_for_workers(2, timeout=120)
            assert len(c.scheduler_info()["workers"]) == 2
        remote = tmp_path / "remote"
        p = subprocess.run([EXE, "experiment", str(cfg), "--out", str(remote), "--scheduler", addr],
                           capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        assert "scheduler tcp://" in p.stderr
    finally:
        for pr in reversed(procs):
            pr.terminate()
        for pr in procs:
            try:
                pr.wait(20)
            except subprocess.TimeoutExpired:
                pr.kill()
    a, b = log_rows(local), log_rows(remote)
    assert len(a) == 16 and all(r["status"] == "ok" for r in a)
    assert results_equal(a, b)
    assert sorted(r["cell"] for r in a) == sorted(r["cell"] for r in b)
