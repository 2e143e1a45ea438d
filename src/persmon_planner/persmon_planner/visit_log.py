"""visits.csv for a monitor with bounded history: folded visits are appended once, live ones rewritten."""

from __future__ import annotations

import csv
from pathlib import Path

HEADER = ["robot", "vertex", "arrive", "depart", "plan_id"]


class VisitCsv:
    """``archive`` appends forgotten visits (written once, so a long run costs O(new visits) per write);
    ``write`` replaces what follows the archive by the visits still held, in arrival order."""

    def __init__(self, path: Path, ids) -> None:
        self.path, self.ids = Path(path), ids
        self.offset: int | None = None

    def _open(self):
        if self.offset is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "w", newline="") as fh:
                csv.writer(fh).writerow(HEADER)
                self.offset = fh.tell()
        fh = open(self.path, "r+", newline="")
        fh.seek(self.offset)
        fh.truncate()
        return fh

    def archive(self, rows) -> None:
        with self._open() as fh:
            w = csv.writer(fh)
            for v, a, d, r, p in rows:
                w.writerow([r, self.ids[v], a, d, p])
            self.offset = fh.tell()

    def write(self, tracker) -> None:
        import numpy as np

        with self._open() as fh:
            w = csv.writer(fh)
            for k in np.argsort(np.asarray(tracker.arrive), kind="stable"):
                w.writerow([tracker.robot[k], self.ids[tracker.vertex[k]], tracker.arrive[k], tracker.depart[k],
                            tracker.plan[k]])
