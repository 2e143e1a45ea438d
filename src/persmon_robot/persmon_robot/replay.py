"""A robot's recent visits, replayed on request to a monitor that was not running when they were made.

Why a replay on request and not DDS ``TRANSIENT_LOCAL`` on ``/persmon/visits`` (docs/reliability.md):
the visits stream is RELIABLE/KEEP_ALL so that a slow reader slows the writer down instead of losing
visits; ``TRANSIENT_LOCAL`` with KEEP_ALL would keep every visit of the run in every robot's writer (memory
growing without bound), and with KEEP_LAST a reader that falls behind loses the overwritten samples.  A
replay also goes to the monitor alone (``/persmon/visits_replay``), so the world does not sense old visits
twice, and its horizon is stated in simulated seconds: the robot keeps the visits of the last ``keep`` sim s
(at most ``limit`` of them), which is the monitor outage covered.

The monitor asks with a ``status`` ``replay`` on ``/persmon/replay_request`` (signed like everything else);
the robot answers with ``visits`` batches of at most ``batch`` entries, always at least one (an empty batch
says "nothing kept"), so the monitor knows every robot has answered.  Duplicates of visits the monitor
already holds are dropped there (monitor ``VisitDedup``).

A robot that is itself killed loses what it had not yet sent, or had sent to some readers and not others (a
reliable DDS writer repeats a lost sample only while it lives: the chaos test once had 3 visits a robot made
just before its SIGKILL reach an independent subscriber and not the monitor).  With a ``path`` the history is
also a file, one JSON visit per line, written (flushed, not fsynced: a killed process loses nothing the kernel
holds) as each visit is queued, before it is published; the robot started again loads it and sends what its
previous run kept to the monitor unasked (``RobotNode``), which drops the repeats.  The file is compacted to
the kept visits when it is loaded and whenever it holds twice as many lines as are kept (and at least 1,000).
"""

from __future__ import annotations

import json
import os
from collections import deque
from pathlib import Path

from persmon_msgs_json import MessageError, Status, Visit, Visits


class VisitHistory:
    """The visits of the last ``keep`` sim s (at most ``limit``), in memory and, with ``path``, in a file.

    ``loaded``: the visits read back from ``path`` at construction (a previous run of this robot), oldest
    first; lines of another robot, and a line torn by a kill mid-write, are skipped."""

    def __init__(self, robot: int, keep: float = 10_000.0, limit: int = 100_000, batch: int = 500,
                 path: str | Path | None = None) -> None:
        self.robot, self.keep, self.batch = int(robot), float(keep), max(1, int(batch))
        self.visits: deque[Visit] = deque(maxlen=max(1, int(limit)))
        self.answered = 0
        self.path = Path(path) if path else None
        self.loaded: list[Visit] = []
        self._file = None
        self._lines = 0
        if self.path is not None and self.keep > 0:
            self.add(self._read(), write=False)  # the horizon and the limit apply to what is read back
            self.loaded = list(self.visits)
            self._compact()

    def _read(self) -> list[Visit]:
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            return []
        out = []
        for line in text.splitlines():
            try:
                v = Visit.from_doc(json.loads(line))
            except (ValueError, MessageError):
                continue  # torn last line (killed mid-write) or not a visit
            if v.robot == self.robot:
                out.append(v)
        out.sort(key=lambda v: (v.arrive, v.depart))
        return out

    def _compact(self) -> None:
        """Rewrite the file as the kept visits (temporary file, then rename) and append from there."""
        if self._file is not None:
            self._file.close()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text("".join(v.to_json() + "\n" for v in self.visits))
        os.replace(tmp, self.path)
        self._file = open(self.path, "a")  # noqa: SIM115 - held for the node's life, closed in close()
        self._lines = len(self.visits)

    def add(self, visits: list[Visit], write: bool = True) -> None:
        """Visits as they are queued for ``/persmon/visits`` (in order); the ones older than ``keep`` go."""
        if self.keep <= 0:
            return
        self.visits.extend(visits)
        if self.visits:
            horizon = self.visits[-1].arrive - self.keep
            while self.visits and self.visits[0].arrive < horizon:
                self.visits.popleft()
        if write and self._file is not None and visits:
            self._file.write("".join(v.to_json() + "\n" for v in visits))
            self._file.flush()
            self._lines += len(visits)
            if self._lines >= max(1000, 2 * len(self.visits)):
                self._compact()

    def _batches(self, vs: list[Visit]) -> list[Visits]:
        return [Visits(robot=self.robot, visits=vs[i:i + self.batch]) for i in range(0, len(vs), self.batch)]

    def resend(self) -> list[Visits]:
        """What the previous run kept (``loaded``), as replay batches (empty list if nothing)."""
        return self._batches(self.loaded)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def answer(self, request: Status, unpublished: int = 0) -> list[Visits]:
        """The batches answering ``request`` (``data.since``: per robot id, only visits arriving later; absent:
        every visit kept), without the last ``unpublished`` visits (still in the robot's outbox: they go out on
        ``/persmon/visits`` first, so a replay never holds a visit the live stream did not).  Raises nothing on a
        request of another shape: it only narrows what is sent."""
        asked = request.data.get("robots") if isinstance(request.data, dict) else None
        if isinstance(asked, list) and self.robot not in asked:
            return []  # asked of other robots
        since = request.data.get("since") if isinstance(request.data, dict) else None
        t0 = since.get(str(self.robot)) if isinstance(since, dict) else None
        t0 = float(t0) if isinstance(t0, (int, float)) and not isinstance(t0, bool) else -float("inf")
        kept = list(self.visits)
        if unpublished > 0:
            kept = kept[:max(0, len(kept) - unpublished)]
        vs = [v for v in kept if v.arrive > t0]
        self.answered += 1
        if not vs:
            return [Visits(robot=self.robot, visits=[])]
        return self._batches(vs)


class FirstClock:
    """The first simulated time a node heard on /clock (None before any)."""

    value: float | None = None


def watch_first_clock(node) -> FirstClock:
    """Wrap the callback of the node's own /clock subscription (rclpy's time source, created by
    ``use_sim_time``) to note the first time it carries; before any /clock message ``now`` reads 0, which
    cannot tell "not heard yet" from "time held at 0"."""
    first = FirstClock()
    for sub in node.subscriptions:
        if sub.topic_name == "/clock":
            inner = sub.callback

            def cb(msg, inner=inner) -> None:
                if first.value is None:
                    first.value = msg.clock.sec + msg.clock.nanosec * 1e-9
                inner(msg)
            sub.callback = cb
            return first
    raise RuntimeError("rejoin: the node has no /clock subscription (use_sim_time is off)")
