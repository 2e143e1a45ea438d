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
"""

from __future__ import annotations

from collections import deque

from persmon_msgs_json import Status, Visit, Visits


class VisitHistory:
    def __init__(self, robot: int, keep: float = 10_000.0, limit: int = 100_000, batch: int = 500) -> None:
        self.robot, self.keep, self.batch = int(robot), float(keep), max(1, int(batch))
        self.visits: deque[Visit] = deque(maxlen=max(1, int(limit)))
        self.answered = 0

    def add(self, visits: list[Visit]) -> None:
        """Visits as they are queued for ``/persmon/visits`` (in order); the ones older than ``keep`` go."""
        if self.keep <= 0:
            return
        self.visits.extend(visits)
        if self.visits:
            horizon = self.visits[-1].arrive - self.keep
            while self.visits and self.visits[0].arrive < horizon:
                self.visits.popleft()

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
        return [Visits(robot=self.robot, visits=vs[i:i + self.batch]) for i in range(0, len(vs), self.batch)]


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
