"""``--engine ros``: one cell as ``persmon demo`` runs it (nodes as processes, lockstep clock at full
speed, its own ``ROS_DOMAIN_ID``), the fidelity reference of the sim engine.

The map is written as an instance file with the cell's ``graph_*`` options applied; a walk plan is
made as the sim engine makes it and given to the demo (``--plan``: the planners' TSP runs for a
wall-clock budget, so two processes may find different tours of the same length); the demo runs
with ``--seed`` (planner seed, robot and base seeds ``seed * 100 + k``, as the sim engine uses), and
the run's ``visits.csv`` is read back and measured by the same code as the sim engine's visits
(``experiment.metrics``); ``robots_lost`` / ``replans`` come from the monitor's status events,
``reward`` / ``f`` from its detections.  Base motion runs with ``--arrival-radius 1e-6``: a visit
is the base's exact arrival (its odometry at that moment), not the first odometry tick within the
default half a unit, which depends on the machine's timing.
"""

from __future__ import annotations

import csv
import fcntl
import json
import os
import random
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

from .config import Cell
from .sim import Run

_RUNNING: set[subprocess.Popen] = set()
_LOCK = threading.Lock()
_HELD: list[Any] = []


def domains(n: int) -> list[int]:
    """``n`` ROS domain ids for concurrent runs: ``ROS_DOMAIN_ID`` first (a random 1..100 when unset),
    the others free ones of the same range (1..100 by hand, 101..230 under the tests), each locked
    with flock on ``/tmp/persmon-ros-domain-<id>.lock`` (the tests' convention) for this process."""
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    first = int(raw) if raw.isdigit() else random.randint(1, 100)
    out = [first]
    rng = range(101, 231) if first > 100 else range(1, 101)
    for dom in rng:
        if len(out) >= n:
            break
        if dom == first:
            continue
        fh = open(f"/tmp/persmon-ros-domain-{dom}.lock", "a+")  # noqa: SIM115 - held until exit
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _HELD.append(fh)
        out.append(dom)
    return out


def stop_all(wait: float = 30.0) -> None:
    """SIGINT to every running demo (it stops its nodes), then wait for them."""
    with _LOCK:
        procs = list(_RUNNING)
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(wait)
        except subprocess.TimeoutExpired:
            p.kill()


def demo_args(cell: Cell, inst_file: str, out: str, plan_file: str = "") -> list[str]:
    kind = cell.kind
    a = ["demo", "--instance", inst_file] + (["--plan", plan_file] if plan_file else [])
    a += ["--algorithm", cell["algorithm"], "--robots", str(cell["robots"]),
         "--duration", f"{cell['duration']:g}", "--speed", "max", "--pace", "lockstep", "--out", out,
         "--seed", str(cell["seed"]), "--drain-timeout", "30",
         "--no-plot"]  # a sweep reads the cell's visits and summary; its report draws the figures
    if kind in ("markov", "reactive"):
        a += ["--kind", kind]
    if cell["motion"] == "base":
        a += ["--motion", "base", "--speed-cv", f"{cell['speed_cv']:g}", "--stop-rate", f"{cell['stop_rate']:g}",
              "--stop-mean", f"{cell['stop_mean']:g}", "--arrival-radius", "1e-6"]
        if cell["risk"]:
            a += ["--risk", f"{cell['risk']:g}"]
    if kind == "reactive" or cell["comm_loss"] or cell["comm_delay"] or cell["comm_range"]:
        a += ["--comm-loss", f"{cell['comm_loss']:g}", "--comm-delay", f"{cell['comm_delay']:g}",
              "--comm-range", f"{cell['comm_range']:g}"]
    if cell["attrition"]:
        a += ["--attrition", ",".join(f"{t:g}" for t in cell["attrition"])]
    return a


def run_cell_ros(inst, cell: Cell, *, workdir: str, timeout: float = 0.0, domain: int = 0,
                 plan: str | None = None) -> Run:
    from ..instance import instance_to_dict
    from .runner import full_id

    d = Path(workdir or "out/experiment-work") / full_id(cell, "ros")
    d.mkdir(parents=True, exist_ok=True)
    inst_file = d / "instance.json"
    inst_file.write_text(json.dumps(instance_to_dict(inst)))
    if cell.kind == "reactive" and cell["seed"] != 0:  # demo_reactive does not pass --seed on yet
        raise ValueError("seeds: the ros engine runs reactive cells at seed 0 only (persmon demo's reactive "
                         "plans take no --seed yet)")
    plan_file = ""
    if cell.kind == "walks":  # the sim engine's plan (a TSP with a time budget is not the same twice)
        from .sim import walk_plan

        plan_file = str(d / "plan.json")
        plan = walk_plan(inst, cell, plan).to_json()
        Path(plan_file).write_text(plan)
    env = dict(os.environ)
    if domain:
        env["ROS_DOMAIN_ID"] = str(domain)
    cmd = [sys.executable, "-m", "persmon_planner.cli"] + demo_args(cell, str(inst_file), str(d), plan_file)
    wall = timeout if timeout > 0 else 120.0 + 2.0 * cell["robots"] + cell["duration"] / 50.0
    with open(d / "demo.log", "w") as log:
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        with _LOCK:
            _RUNNING.add(p)
        try:
            code = p.wait(wall)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
            raise
        finally:
            with _LOCK:
                _RUNNING.discard(p)
    if code != 0:
        tail = (d / "demo.log").read_text().strip().splitlines()[-1:] or [""]
        raise RuntimeError(f"persmon demo exited with {code}: {tail[0][:200]}")
    run = read_run(inst, d)
    run.plan = plan if plan_file else None
    return run


def read_run(inst, d: Path) -> Run:
    """A demo's output directory as a :class:`Run` (visits.csv; loss, re-plans, detections of summary.json)."""
    run = Run()
    with open(d / "visits.csv") as fh:
        for row in csv.DictReader(fh):
            run.add(inst.idx(row["vertex"]), float(row["arrive"]), float(row["depart"]), int(row["robot"]))
    s = json.loads((d / "summary.json").read_text())
    st = s.get("status") or []
    run.robots_lost = len({e.get("robot") for e in st if e.get("event") == "robot_lost"})
    run.replans = sum(1 for e in st if e.get("event") == "replan")
    det = s.get("detections") or {}
    if det.get("events"):
        run.reward = det.get("f_estimate")
    plans = s.get("plans") or []
    if plans:
        try:
            from persmon_msgs_json import Plan

            from ..measurement import predicted_objective

            first = Plan.from_json(plans[0])
            if first.kind == "markov":
                run.f = float(predicted_objective(inst, first).get("f"))
        except Exception:  # noqa: BLE001 (f is informative; the visits are the measurement)
            pass
    return run
