"""Detection statistics from what the robots report (thesis 4.2), without ROS.

The monitor feeds a :class:`DetectionLedger` with ``detection_report`` messages (robot, vertex, time,
event id) and, when a simulated world runs, with its ground truth (``truth_events``: every event with
its start and duration).  An event counts once however many robots report it; its detection time is
the first report's.  The expected detected reward per unit time is ``rate * f`` (eq. 4.3), so
``reward / (rate * span)`` estimates f.  Events on one trajectory are correlated, so the standard
error comes from batch means over consecutive time batches, not from the event count.

With the truth, an event is decided once reported or once its window ``[t, t + L]`` ended more than
``lag`` ago (reports travel), exactly the rule of
:func:`~persmon_planner.stochastic.simulate.detect_events`, so the per-vertex detection frequencies
compare with the predicted probabilities (eq. 4.1).  Without it (a real deployment) the missed events
are unknown: the summary has the detections, the reward and f estimated from them up to ``now - lag``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .instance.model import Instance


class DetectionLedger:
    """Reports and (optionally) truth of one run; ``rate`` is the events' rate per unit psi, ``start``
    the time from which events count (the truth's first window replaces it)."""

    def __init__(self, inst: Instance, rate: float = 1.0, start: float = 0.0, lag: float = 5.0) -> None:
        self.inst, self.rate, self.start, self.lag = inst, float(rate), float(start), float(lag)
        self.first: dict[Any, tuple[int, float]] = {}  # event id -> (position, first report time)
        self.reports = 0
        self.truth: dict[int, int] = {}  # event id -> row of the truth arrays
        # the truth's rows in arrays grown by doubling (rebuilding them from a list at every summary made a long
        # run quadratic: 11 % of an in-process online test): position, start, duration, reported
        self._n = 0
        self._pos = np.zeros(0, dtype=np.int64)
        self._start = np.zeros(0)
        self._dur = np.zeros(0)
        self._hit = np.zeros(0, dtype=bool)
        self.truth_to: float | None = None

    @property
    def has_truth(self) -> bool:
        return self.truth_to is not None

    def add_report(self, pos: int, t: float, events: list[Any]) -> int:
        """One report (position, time, the ids of the events seen); returns how many were new."""
        self.reports += 1
        new = 0
        for event in events:
            old = self.first.get(event)
            if old is None or t < old[1]:
                self.first[event] = (int(pos), float(t))
                new += old is None
            row = self.truth.get(event) if old is None else None
            if row is not None:
                self._hit[row] = True
        return new

    def _grow(self, need: int) -> None:
        cap = max(16, 2 * len(self._pos))
        while cap < need:
            cap *= 2
        for name in ("_pos", "_start", "_dur", "_hit"):
            old = getattr(self, name)
            new = np.zeros(cap, dtype=old.dtype)
            new[:self._n] = old[:self._n]
            setattr(self, name, new)

    def add_truth(self, since: float, until: float, rate: float, events: list[tuple[int, int, float, float]]) -> None:
        """A window of the world's truth: ``events`` as ``(id, position, start, duration)``."""
        if self.truth_to is None:
            self.start = float(since)
        self.rate = float(rate)
        self.truth_to = max(self.truth_to or since, float(until))
        if self._n + len(events) > len(self._pos):
            self._grow(self._n + len(events))
        for eid, pos, st, du in events:
            if int(eid) in self.truth:
                continue
            k = self._n
            self.truth[int(eid)] = k
            self._pos[k], self._start[k], self._dur[k] = int(pos), float(st), float(du)
            self._hit[k] = int(eid) in self.first
            self._n += 1

    def truth_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The truth as arrays: positions, starts, durations, reported (views: valid until the next change)."""
        n = self._n
        return self._pos[:n], self._start[:n], self._dur[:n], self._hit[:n]

    def detections(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and first-report times of every reported event, in time order."""
        if not self.first:
            return np.zeros(0, dtype=int), np.zeros(0)
        pos, t = map(np.asarray, zip(*self.first.values()))
        order = np.argsort(t, kind="stable")
        return pos[order].astype(int), t[order].astype(float)

    def summary(self, now: float, batches: int = 20) -> dict[str, Any]:
        """Counts, reward and the f estimate with a batch-means 95 % interval (see the module doc)."""
        phi = self.inst.phi
        if self.has_truth:
            v, t, d, hit = self.truth_arrays()
            dec = hit | (t + d < now - self.lag)
            if not dec.any():
                return {"events": 0, "detected": 0, "reward": 0.0, "available": 0.0, "truth": True}
            t, v, hit = t[dec], v[dec], hit[dec]
            t_end = float(t.max())
        else:
            v, t = self.detections()
            keep = t <= now - self.lag
            v, t = v[keep], t[keep]
            hit = np.ones(v.size, dtype=bool)
            t_end = now - self.lag
            if t_end <= self.start:
                return {"events": None, "detected": int(v.size), "reward": 0.0, "truth": False}
        span = max(t_end - self.start, 1e-9)
        reward = float(phi[v[hit]].sum())
        out: dict[str, Any] = {"events": int(v.size) if self.has_truth else None, "detected": int(hit.sum()),
                               "reward": reward, "span": span, "f_estimate": reward / (self.rate * span),
                               "truth": self.has_truth, "reports": self.reports}
        if self.has_truth:
            out.update(available=float(phi[v].sum()), detection_rate=float(hit.mean()))
        edges = np.linspace(self.start, t_end, batches + 1)
        b = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, batches - 1)
        per = np.bincount(b, weights=np.where(hit, phi[v], 0.0), minlength=batches) / (self.rate * span / batches)
        se = float(per.std(ddof=1) / np.sqrt(batches)) if batches > 1 else float("nan")
        out.update(f_se=se, f_ci95=[out["f_estimate"] - 1.96 * se, out["f_estimate"] + 1.96 * se])
        n_j = np.bincount(v, minlength=self.inst.n)
        d_j = np.bincount(v[hit], minlength=self.inst.n)
        out["per_vertex"] = {str(self.inst.ids[j]): ({"events": int(n_j[j]), "detected": int(d_j[j])}
                                                     if self.has_truth else {"detected": int(d_j[j])})
                             for j in range(self.inst.n)}
        return out

