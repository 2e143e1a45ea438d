"""The monitor's record on disk (no ROS): an append-only ``visits.csv``, ``summary.json`` replaced atomically,
and what a restarted monitor needs to resume it (docs/reliability.md).

``visits.csv`` is only ever appended to: each visit the monitor accepts is written once, in the order it was
accepted, and every write ends with ``flush`` and ``fsync``, so a SIGKILL loses at most the visits accepted
since the last write (which the robots replay, persmon_robot.replay).  A row torn by a kill in the middle of a
write (no final newline) is cut off when the file is resumed, before anything is appended.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any

HEADER = ["robot", "vertex", "arrive", "depart", "plan_id"]


class VisitLog:
    """Append-only ``visits.csv``: :meth:`add` rows, :meth:`flush` appends them (flush + fsync)."""

    def __init__(self, path: str | os.PathLike, resume: bool = False) -> None:
        self.path = Path(path)
        self.pending: list[list[Any]] = []
        self.written = 0
        self.torn = 0  # bytes of a torn last row cut off at resume
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume and self.path.is_file():
            self._cut_torn_tail()
        else:
            with open(self.path, "w", newline="") as fh:
                csv.writer(fh).writerow(HEADER)
                fh.flush()
                os.fsync(fh.fileno())

    def _cut_torn_tail(self) -> None:
        with open(self.path, "rb+") as fh:
            data = fh.read()
            end = data.rfind(b"\n") + 1
            if end < len(data):
                self.torn = len(data) - end
                fh.truncate(end)
                fh.flush()
                os.fsync(fh.fileno())

    def add(self, robot: int, vertex: Any, arrive: float, depart: float, plan_id: int) -> None:
        self.pending.append([int(robot), vertex, float(arrive), float(depart), int(plan_id)])

    def flush(self) -> None:
        if not self.pending:
            return
        with open(self.path, "a", newline="") as fh:
            csv.writer(fh).writerows(self.pending)
            fh.flush()
            os.fsync(fh.fileno())
        self.written += len(self.pending)
        self.pending = []


def read_rows(path: str | os.PathLike) -> list[tuple[int, str, float, float, int]]:
    """``visits.csv`` rows as (robot, vertex id text, arrive, depart, plan_id); a torn last row is skipped."""
    out = []
    with open(path, newline="") as fh:
        r = csv.reader(fh)
        head = next(r, None)
        if head != HEADER:
            raise ValueError(f"{path}: header {head}, expected {HEADER}")
        for row in r:
            try:
                out.append((int(row[0]), row[1], float(row[2]), float(row[3]), int(row[4])))
            except (ValueError, IndexError):
                continue
    return out


def write_json_atomic(path: str | os.PathLike, doc: Any) -> None:
    """Write ``doc`` to a temporary file beside ``path``, fsync it, then rename it over ``path``: a reader (or
    a monitor resuming after a kill) sees the old summary or the new one, never half of one."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        fh.write(json.dumps(doc, indent=1) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def same_plan(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Two plan documents are the same plan: every field but ``info`` (run times) and ``auth`` equal."""
    skip = ("info", "auth")
    return {k: v for k, v in a.items() if k not in skip} == {k: v for k, v in b.items() if k not in skip}


class VisitDedup:
    """Each visit once: per robot, the keys (vertex, arrive, depart) of its visits arriving within ``window`` sim s
    of its latest.  A robot's visits come in order on one stream; a replay (or a resumed record) repeats
    recent ones, which are then recognised.  ``duplicates`` counts the dropped repeats."""

    def __init__(self, window: float = 30_000.0) -> None:
        self.window = float(window)
        self.keys: dict[int, dict[tuple[int, float, float], float]] = {}
        self.latest: dict[int, float] = {}
        self.prune_at: dict[int, int] = {}
        self.duplicates = 0

    def seen(self, robot: int, vertex: int, arrive: float, depart: float) -> bool:
        """True (and counted) if this visit was seen before; else it is noted and False."""
        keys = self.keys.setdefault(robot, {})
        k = (int(vertex), float(arrive), float(depart))
        if k in keys:
            self.duplicates += 1
            return True
        keys[k] = float(arrive)
        self.latest[robot] = max(self.latest.get(robot, -float("inf")), float(arrive))
        if len(keys) > self.prune_at.get(robot, 4096):
            floor = self.latest[robot] - self.window
            self.keys[robot] = {kk: a for kk, a in keys.items() if a >= floor}
            self.prune_at[robot] = max(4096, 2 * len(self.keys[robot]))
        return False
