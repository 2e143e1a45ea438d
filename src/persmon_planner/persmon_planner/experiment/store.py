"""The results of a sweep: nothing lost, resumable (no ROS).

``DIR/results.jsonl`` is the log: one JSON object per finished run, appended with a single
``write`` of the whole line and an ``fsync``.  A crash or a kill can leave only a torn *last*
line, which :meth:`ResultStore.load` drops (and the next append truncates away).
``DIR/results.csv`` is the table made from the log, rewritten (at most once a wall second, and at the
end of a sweep or on Ctrl-C, from the log on disk) to a temporary file
and renamed over the old one (``os.replace`` is atomic on POSIX), so whoever reads it, whenever,
sees whole rows of the runs done, never a torn one.  ``DIR/results.parquet`` is written the same
way at the end of a sweep (and on Ctrl-C) when pyarrow is installed.  A cell appearing more than
once (a failed run re-run) keeps its latest row.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from pathlib import Path
from typing import Any

from .config import PARAM_COLUMNS
from .metrics import METRICS

COLUMNS = ("cell",) + PARAM_COLUMNS + ("engine", "status", "reason", "wall_s") + METRICS


def atomic_write(path: Path, data: bytes | str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data.encode() if isinstance(data, str) else data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class ResultStore:
    def __init__(self, out: Path | str) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.log = self.out / "results.jsonl"
        self.rows: dict[str, dict[str, Any]] = {}
        self.csv_wall, self.csv_period = -math.inf, 1.0
        self.load()

    def load(self) -> dict[str, dict[str, Any]]:
        """Rows by cell id (the latest of each); a torn last line is dropped and cut from the file."""
        self.rows = {}
        if not self.log.exists():
            return self.rows
        raw = self.log.read_bytes()
        good = 0
        for line in raw.splitlines(keepends=True):
            if not line.endswith(b"\n"):
                break
            try:
                row = json.loads(line)
            except ValueError:
                break
            self.rows[row["cell"]] = row
            good += len(line)
        if good < len(raw):  # a torn tail: cut it, so the next append starts a line of its own
            with open(self.log, "r+b") as fh:
                fh.truncate(good)
        return self.rows

    def done(self) -> set[str]:
        """Cells with an ``ok`` row (the ones a re-run skips)."""
        return {c for c, r in self.rows.items() if r.get("status") == "ok"}

    def append(self, row: dict[str, Any]) -> None:
        line = (json.dumps(row, separators=(",", ":"), default=float) + "\n").encode()
        fd = os.open(self.log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)
        self.rows[row["cell"]] = row
        if time.monotonic() - self.csv_wall >= self.csv_period:  # the table, rebuilt at most once a second
            self.write_csv()                                     # (and at the end: ``finish``)

    def finish(self) -> None:
        """The table from the log as it is on disk (also after an interrupt between a log line and the table)."""
        self.load()
        self.write_csv()
        self.write_parquet()

    def table(self) -> list[dict[str, Any]]:
        return list(self.rows.values())

    def write_csv(self) -> Path:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(COLUMNS), extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in self.rows.values():
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in COLUMNS})
        path = self.out / "results.csv"
        atomic_write(path, buf.getvalue())
        self.csv_wall = time.monotonic()
        return path

    def write_parquet(self) -> Path | None:
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return None
        cols = {k: [r.get(k) for r in self.rows.values()] for k in COLUMNS}
        tmp = self.out / f".results.parquet.{os.getpid()}.tmp"
        pq.write_table(pa.table(cols), tmp)
        path = self.out / "results.parquet"
        os.replace(tmp, path)
        return path
