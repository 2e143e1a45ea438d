"""Running the cells of a sweep: one cell (:func:`run_one`, in any process or on a Dask worker), and
the sweep (:func:`run_sweep`: a local process pool, threads for the ros engine, or a Dask cluster).

Workers only compute: each returns its results row, its ``summary.json`` document and (when asked)
its visits, and the sweep's process alone writes ``DIR`` (so a cluster needs no shared disk and
the results have one writer).  Ctrl-C (SIGINT) stops the sweep: runs under way are abandoned (the
ros engine's demos are stopped with SIGINT in turn), the finished ones are in the table already.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from .config import Cell, Config
from .metrics import METRICS
from .store import ResultStore, atomic_write


class CellTimeout(Exception):
    pass


def load_map(cell: Cell):
    from ..instance import load_instance

    path = cell["map"]
    opts = {}
    if str(path).endswith(".graph"):
        opts = {"latency": cell["graph_latency"], "weight": cell["graph_weight"], "side": cell["graph_side"]}
    inst = load_instance(path, **opts)
    inst.require_connected()
    return inst


def full_id(cell: Cell, engine: str) -> str:
    """The cell's id for an engine: the hash of its parameters and the engine (one table can hold both)."""
    from .config import cell_id

    return cell_id({**cell.as_dict(), "engine": engine})


def _visits_csv(inst, v, a, d, r) -> str:
    lines = ["robot,vertex,arrive,depart"]
    lines += [f"{int(k)},{inst.ids[int(x)]},{float(s)!r},{float(e)!r}" for x, s, e, k in zip(v, a, d, r)]
    return "\n".join(lines) + "\n"


def run_one(params: tuple, engine: str, timeout: float = 0.0, save_visits: bool = False,
            workdir: str = "", domain: int = 0, plan: str | None = None) -> dict[str, Any]:
    """Run one cell (``plan``: its walk plan's JSON, if one was made for its plan key); returns
    ``{"row", "summary", "visits", "plan"}`` (never raises for a failed run: the row says
    ``failed`` or ``timeout`` with the reason)."""
    cell = Cell(tuple(params))
    cid = full_id(cell, engine)
    row: dict[str, Any] = {"cell": cid, **cell.row(), "engine": engine, "status": "ok", "reason": "",
                           **{k: None for k in METRICS}}
    summary: dict[str, Any] = {"cell": cid, "engine": engine, "parameters": cell.row()}
    visits = new_plan = None
    t0 = time.perf_counter()
    old = None
    try:
        inst = load_map(cell)
        if engine == "sim":
            from .sim import run_cell

            if timeout > 0 and threading.current_thread() is threading.main_thread():
                def _alarm(*_a):
                    raise CellTimeout(f"over {timeout:g} wall s")
                old = signal.signal(signal.SIGALRM, _alarm)
                signal.setitimer(signal.ITIMER_REAL, timeout)
            run = run_cell(inst, cell, plan)
        else:
            from .ros import run_cell_ros

            run = run_cell_ros(inst, cell, workdir=workdir, timeout=timeout, domain=domain, plan=plan)
        new_plan = run.plan
        from .metrics import metrics

        v, a, d, r = run.arrays()
        m = metrics(inst, v, a, d, r, float(cell["duration"]))
        summary["idleness"] = m.pop("idleness")
        row.update(m)
        row.update(robots_lost=run.robots_lost, replans=run.replans, reward=run.reward, f=run.f)
        summary.update({k: row[k] for k in METRICS}, info=run.info)
        if save_visits:
            visits = _visits_csv(inst, v, a, d, r)
    except CellTimeout as exc:
        row.update(status="timeout", reason=str(exc))
    except Exception as exc:  # noqa: BLE001 (a failed run is a row, not the end of the sweep)
        status = "timeout" if type(exc).__name__ in ("TimeoutExpired", "CellTimeout") else "failed"
        row.update(status=status, reason=f"{type(exc).__name__}: {exc}".splitlines()[0][:300])
        summary["traceback"] = traceback.format_exc()[-4000:]
    finally:
        if old is not None:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
    row["wall_s"] = round(time.perf_counter() - t0, 4)
    summary.update(status=row["status"], reason=row["reason"], wall_s=row["wall_s"])
    return {"row": row, "summary": summary, "visits": visits, "plan": new_plan, "params": params}


def _fmt_s(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class SweepBar:
    """``[#####.....] 12/40 done, 1 failed, 27 left, ETA 1m20s`` on stderr (redrawn in place on a tty)."""

    def __init__(self, total: int, skipped: int, stream=None, every: float = 0.5) -> None:
        self.total, self.done, self.failed, self.skipped = total, skipped, 0, skipped
        self.stream = stream or sys.stderr
        self.t0 = time.monotonic()
        self.every, self.last = every, -math.inf
        self.tty = getattr(self.stream, "isatty", lambda: False)()

    def step(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        self.draw()

    def draw(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last < self.every and self.done < self.total:
            return
        self.last = now
        ran = self.done - self.skipped
        left = self.total - self.done
        eta = (now - self.t0) / ran * left if ran else math.inf
        w = 30
        fill = int(round(w * self.done / max(self.total, 1)))
        line = (f"[{'#' * fill}{'.' * (w - fill)}] {self.done}/{self.total} done, {self.failed} failed, "
                f"{left} left, ETA {_fmt_s(eta) if left else '0m00s'}")
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _worker_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the sweep's process handles Ctrl-C for everyone


def _plan_path(out: Path, params: tuple) -> Path | None:
    from .config import plan_key

    cell = Cell(tuple(params))
    return out / "plans" / f"{plan_key(cell.as_dict())}.json" if cell.kind == "walks" else None


def _given_plan(out: Path, params: tuple) -> str | None:
    p = _plan_path(out, params)
    return p.read_text() if p is not None and p.is_file() else None


def _record(store: ResultStore, res: dict[str, Any]) -> None:
    row = res["row"]
    p = _plan_path(store.out, res["params"])
    if res.get("plan") and p is not None and not p.exists():
        atomic_write(p, res["plan"])
    d = store.out / "runs" / row["cell"]
    atomic_write(d / "summary.json", json.dumps(res["summary"], indent=1, default=float) + "\n")
    if res.get("visits"):
        atomic_write(d / "visits.csv", res["visits"])
    store.append(row)


def run_sweep(cfg: Config, out: str | Path, *, engine: str = "sim", jobs: int | None = None,
              scheduler: str | None = None, progress: bool = True) -> dict[str, Any]:
    """Run every cell of ``cfg`` that has no ``ok`` row in ``out`` yet; returns counts."""
    store = ResultStore(out)
    cells = cfg.cells()
    todo = [c for c in cells if full_id(c, engine) not in store.done()]
    bar = SweepBar(len(cells), len(cells) - len(todo)) if progress else None
    counts = {"cells": len(cells), "skipped": len(cells) - len(todo), "ok": 0, "failed": 0, "interrupted": False}
    jobs = max(1, int(jobs or os.cpu_count() or 1))
    # walk cells sharing a plan key run one plan: the first of each key runs first, the rest after it
    from .config import plan_key

    seen: set[str] = set()
    first, rest = [], []
    for c in todo:
        key = plan_key(c.as_dict()) if c.kind == "walks" else None
        if key is None or (key not in seen and _given_plan(store.out, c.params) is None):
            first.append(c)
            if key is not None:
                seen.add(key)
        else:
            rest.append(c)
    kw = {"timeout": cfg.timeout, "save_visits": cfg.save_visits}

    def done(res: dict[str, Any]) -> None:
        _record(store, res)
        ok = res["row"]["status"] == "ok"
        counts["ok" if ok else "failed"] += 1
        if bar:
            bar.step(ok)

    if bar:
        bar.draw(force=True)
    try:
        for phase in (first, rest):
            if not phase:
                continue
            args = [(c.params, engine) for c in phase]
            plans = {c.params: _given_plan(store.out, c.params) for c in phase}
            if scheduler:
                _run_dask(scheduler, args, kw, plans, done)
            elif engine == "ros":
                _run_ros_threads(args, kw, jobs, store.out, plans, done)
            elif jobs == 1:
                for p, e in args:
                    done(run_one(p, e, plan=plans[p], **kw))
            else:
                _run_pool(args, kw, jobs, plans, done)
    except KeyboardInterrupt:
        counts["interrupted"] = True
    finally:
        if bar:
            bar.close()
        store.finish()
    return counts


def _run_pool(args, kw, jobs: int, plans, done) -> None:
    import multiprocessing as mp

    ex = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("fork"), initializer=_worker_init)
    try:
        futs = [ex.submit(run_one, p, e, plan=plans[p], **kw) for p, e in args]
        for f in cf.as_completed(futs):
            done(f.result())
    except KeyboardInterrupt:
        procs = list(getattr(ex, "_processes", {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for pr in procs:
            pr.terminate()
        for pr in procs:
            pr.join(5)
        raise
    ex.shutdown()


def _run_ros_threads(args, kw, jobs: int, out: Path, plans, done) -> None:
    """The ros engine: each run is a ``persmon demo`` subprocess (its own ROS domain per slot)."""
    from .ros import domains, stop_all

    slots = domains(jobs)
    free = list(slots)
    lock = threading.Lock()

    def one(p, e):
        with lock:
            dom = free.pop()
        try:
            return run_one(p, e, workdir=str(out / "work"), domain=dom, plan=plans[p], **kw)
        finally:
            with lock:
                free.append(dom)

    ex = cf.ThreadPoolExecutor(max_workers=len(slots))
    try:
        futs = [ex.submit(one, p, e) for p, e in args]
        for f in cf.as_completed(futs):
            done(f.result())
    except KeyboardInterrupt:
        ex.shutdown(wait=False, cancel_futures=True)
        stop_all()
        raise
    ex.shutdown()


def _run_dask(address: str, args, kw, plans, done) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ValueError("--scheduler: needs Dask's distributed scheduler, which is not installed "
                         "(pip install 'dask[distributed]')") from None
    if not address.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise ValueError(f"--scheduler: expected an address such as tcp://host:8786, got {address!r}")
    client = Client(address, timeout="20s")
    try:
        futs = [client.submit(run_one, p, e, pure=False, plan=plans[p], **kw) for p, e in args]
        try:
            for f in as_completed(futs):
                done(f.result())
        except KeyboardInterrupt:
            client.cancel(futs)
            raise
    finally:
        client.close()


def results_equal(a: list[dict], b: list[dict], tol: float = 1e-9) -> bool:
    """Same cells with the same metrics (``wall_s`` aside)."""
    ka = {r["cell"]: r for r in a}
    kb = {r["cell"]: r for r in b}
    if ka.keys() != kb.keys():
        return False
    for c, r in ka.items():
        for k in METRICS + ("status",):
            x, y = r.get(k), kb[c].get(k)
            if isinstance(x, float) and isinstance(y, float):
                if not np.isclose(x, y, rtol=tol, atol=tol):
                    return False
            elif x != y:
                return False
    return True
