"""Schedule keeping for a robot that drives a real (or simulated) base (no ROS).

A timed walk is a schedule: planned visits ``(vertex, planned arrival, planned departure)``.  The
robot drives to each vertex in turn.  Arriving early it waits until the planned departure (the hold
absorbs the earliness); arriving late it leaves at once and catches up where later holds allow:
it leaves every visit at ``max(actual arrival, planned departure)``, the rule
``persmon_planner.latency.robustness`` simulates.  A base that makes no progress towards its goal
for longer than ``stall_timeout`` is *stalled*; a late base that keeps closing in is not.

What the robot may report as known (:meth:`ScheduleKeeper.known_until`) comes from the base's
reports, not from its own clock: it learns of an arrival only from a report stamped at it, so
with the reports late (the base's process starved on a loaded machine, its link slow) the robot
is late with them, which the monitor reads as "behind", not as "no visit" (a loss).  While the
base travels, an arrival can also come stamped before the latest report: a simulator that was
itself late starts a goal at the departure it was sent for (``base_sim``), so until a report shows
the base closing in, the visits are known only up to the departure.

:func:`vertex_positions` gives the points a base drives to: the instance's ``x``, ``y`` when they
are pairwise distinct; otherwise (absent from the file, which leaves every vertex at (0, 0), or
repeated) a deterministic layout by classical multidimensional scaling of the metric closure,
whose distances approximate the edge lengths.  The base simulator uses the same function, so both
ends agree on where each vertex is.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from persmon_planner.instance.model import Instance
from persmon_planner.latency.walks import Schedule


def vertex_positions(inst: Instance) -> tuple[np.ndarray, bool]:
    """(n x 2 positions, True if they are the instance's own x, y)."""
    xy = inst.xy
    if inst.n == 1:
        return xy.copy(), True
    d = np.sqrt(((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    if d.min() > 1e-9:
        return xy.copy(), True
    D = inst.distance.copy()
    D[~np.isfinite(D)] = np.nanmax(np.where(np.isfinite(D), D, np.nan)) * 2 if np.isfinite(D).any() else 1.0
    D = (D + D.T) / 2
    n = inst.n
    J = np.eye(n) - 1.0 / n
    B = -0.5 * J @ (D ** 2) @ J
    w, V = np.linalg.eigh(B)
    top = np.argsort(w)[::-1][:2]
    pos = V[:, top] * np.sqrt(np.maximum(w[top], 0.0))
    dd = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(dd, np.inf)
    if not np.isfinite(pos).all() or dd.min() <= 1e-6:  # degenerate: a circle with the mean edge as chord
        scale = float(np.mean(D[D > 0])) if (D > 0).any() else 1.0
        ang = 2 * np.pi * np.arange(n) / n
        pos = np.c_[np.cos(ang), np.sin(ang)] * scale * n / (2 * np.pi)
    return pos, False


def scheduled_position(sched: Schedule, tau: float) -> tuple[int, int, float, float]:
    """Where a walk is at base-walk time ``tau``: ``(u, w, f, hold_left)``.

    Holding at visit ``u`` (``w == u``, ``f == 0``) with ``hold_left`` sim s to go, or on the way
    from ``u`` to ``w`` with a fraction ``f`` of the edge behind it (``hold_left == 0``).  Indices
    are positions in ``sched.vertex``'s vertices (instance positions)."""
    if sched.period <= 0:
        v = int(sched.vertex[0])
        return v, v, 0.0, math.inf
    tau = tau % sched.period
    k = int(np.searchsorted(sched.arrive, tau, side="right")) - 1
    if tau <= sched.depart[k]:
        v = int(sched.vertex[k])
        return v, v, 0.0, float(sched.depart[k] - tau)
    nxt = (k + 1) % len(sched.vertex)
    a_next = sched.arrive[nxt] if nxt else sched.period
    f = (tau - sched.depart[k]) / max(a_next - sched.depart[k], 1e-12)
    return int(sched.vertex[k]), int(sched.vertex[nxt]), float(f), 0.0


@dataclass
class Target:
    """One planned visit: instance position ``vertex``, planned times, the plan it belongs to."""

    vertex: int
    p_arr: float
    p_dep: float
    plan_id: int = 0


@dataclass
class ActualVisit:
    vertex: int
    arrive: float
    depart: float
    plan_id: int
    lateness: float  # arrive - planned arrival (negative: early)


class ScheduleKeeper:
    """Decides when to leave and records actual visits; the caller moves the base.

    ``planned(t0, t1)`` lists the planned visits whose planned arrival lies in ``[t0, t1)`` in
    order; the keeper pulls from it in chunks of ``chunk`` sim s.  Call :meth:`due` every tick to
    learn whether to send the next goal, :meth:`observe` with every position report.
    """

    def __init__(self, planned: Callable[[float, float], list[Target]], start: float, *, arrival_radius: float,
                 stall_timeout: float, chunk: float = 50.0, progress_eps: float = 0.01,
                 hold_until: float | None = None, report_slack: float = 1.0) -> None:
        if arrival_radius <= 0 or not math.isfinite(arrival_radius):
            raise ValueError(f"arrival_radius: must be a finite number > 0, got {arrival_radius!r}")
        if stall_timeout <= 0:
            raise ValueError(f"stall_timeout: must be > 0, got {stall_timeout!r}")
        self.planned = planned
        self.horizon = float(start)
        self.chunk = max(float(chunk), 1e-3)
        self.radius = float(arrival_radius)
        self.stall_timeout = float(stall_timeout)
        self.eps = float(progress_eps)
        self.queue: deque[Target] = deque()
        self.current: Target | None = None
        self.travelling = False
        self.leave_at = float(start) if hold_until is None else float(hold_until)  # hold before the first goal
        self.sent_at = start
        self.best = math.inf
        self.last_progress = start
        self.stalled = False
        self.late = 0.0  # lateness at the last departure (>= 0)
        self.visits: list[ActualVisit] = []
        self.start = float(start)
        self.heard = -math.inf  # stamp of the latest position report
        self.first_heard: float | None = None  # travelling: the first report stamped at or after the departure
        self.underway = False  # travelling: a report has shown the base nearer the goal than one before
        self.report_slack = float(report_slack)
        if not (self.report_slack >= 0 and math.isfinite(self.report_slack)):
            raise ValueError(f"report_slack: must be a finite number >= 0, got {report_slack!r}")

    # ------------------------------------------------------------------ the planned stream
    def _fill(self, tries: int = 64) -> None:
        while not self.queue and tries > 0:
            t1 = self.horizon + self.chunk
            self.queue.extend(self.planned(self.horizon, t1))
            self.horizon = t1
            tries -= 1

    def replan(self, t_from: float) -> None:
        """A new plan holds from planned time ``t_from``: forget what was pulled beyond it."""
        self.queue = deque(x for x in self.queue if x.p_arr < t_from)
        self.horizon = min(self.horizon, t_from)

    def peek(self) -> Target | None:
        self._fill()
        return self.queue[0] if self.queue else None

    # ------------------------------------------------------------------ decisions
    def due(self, t: float) -> tuple[Target, float] | None:
        """The next goal and its departure time, if the robot should leave now (at ``t``)."""
        if self.travelling or t < self.leave_at:
            return None
        nxt = self.peek()
        if nxt is None:
            return None
        self.queue.popleft()
        dep = self.leave_at
        if self.current is not None:
            self.late = max(0.0, dep - self.current.p_dep)
        self.current, self.travelling = nxt, True
        # progress is judged from now on (a late departure is back-dated, the base's motion is not)
        self.sent_at, self.best, self.last_progress, self.stalled = dep, math.inf, max(dep, t), False
        self.first_heard, self.underway = None, False
        return nxt, dep

    def sent_from(self, distance: float) -> None:
        """The base stood ``distance`` from the goal just sent: a report nearer than that shows it under way."""
        if math.isfinite(distance) and self.travelling:
            self.best = min(self.best, float(distance))

    def hear(self, t: float) -> None:
        """A position report stamped ``t`` (every one, travelling or not; :meth:`observe` calls it too)."""
        self.heard = max(self.heard, t)
        if self.travelling and self.first_heard is None and t >= self.sent_at:
            self.first_heard = t

    def known_until(self, t: float) -> tuple[float, float]:
        """At robot time ``t``: (processed, complete), the times up to which the base has reported and
        up to which every visit is known, each at most ``t`` and at least the start.

        *processed* is the latest report plus ``report_slack`` (a base stamps its reports in steps: an
        ir-sim world step, a real base's odometry period; the slack keeps a merely discretised base
        from looking late, and lets a run end at the clock's last time).  *complete* is capped where
        a later arrival could still lie: holding, at the departure decided (a late robot's departure
        can precede the latest report); travelling, at the departure until a report shows the base
        nearer the goal than where it stood (:meth:`sent_from`) or than a report before (it has taken
        the goal: what it reports from then on is of this move), or until reports stamped after the
        departure have shown no progress for ``stall_timeout`` (a blocked base: the visits it is not
        making are known not to happen).
        Otherwise, and with nothing left to visit, the latest report."""
        heard = self.heard
        if self.travelling:
            since = self.first_heard if self.first_heard is not None else math.inf
            cap = heard if self.underway or heard - since > self.stall_timeout else self.sent_at
        elif self.peek() is not None:
            cap = min(heard, self.leave_at)
        else:
            cap = heard
        lo = self.start
        proc = min(t, max(lo, heard + self.report_slack))
        return proc, min(proc, max(lo, cap + self.report_slack))

    def observe(self, t: float, distance: float) -> ActualVisit | None:
        """A position report at ``t``, ``distance`` from the current goal; returns the visit on arrival."""
        self.hear(t)
        if not self.travelling or self.current is None:
            return None
        if distance < self.best - self.eps:
            if math.isfinite(self.best):  # nearer than an earlier report: the base has taken this goal
                self.underway = True
            self.best, self.last_progress = distance, max(t, self.last_progress)
            self.stalled = False
        if distance > self.radius:
            return None
        tgt = self.current
        arrive = max(t, self.sent_at)
        self.travelling = False
        self.leave_at = max(arrive, tgt.p_dep)  # early: wait for the planned departure; late: leave at once
        v = ActualVisit(tgt.vertex, arrive, self.leave_at, tgt.plan_id, arrive - tgt.p_arr)
        self.visits.append(v)
        return v

    def check_stall(self, t: float) -> bool:
        """True once when the base has made no progress for longer than ``stall_timeout`` by ``t``, the
        time of its latest position report (so a slow message path does not look like a stall)."""
        if self.travelling and not self.stalled and t - self.last_progress > self.stall_timeout:
            self.stalled = True
            return True
        return False

    def lateness(self, t: float) -> float:
        """Sim s behind schedule (>= 0): at the last departure, or past the current goal's planned arrival."""
        if self.travelling and self.current is not None:
            return max(self.late, t - self.current.p_arr)
        if self.current is not None:
            return max(0.0, self.leave_at - self.current.p_dep)
        return 0.0
