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

from dataclasses import dataclass, field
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
        self.truth: dict[int, tuple[int, float, float]] = {}  # id -> (position, start, duration)
        self.truth_to: float | None = None

    @property
    def has_truth(self) -> bool:
        return self.truth_to is not None

    def add_report(self, pos: int, t: float, event: Any) -> bool:
        """One report (position, time, event id); True when it is the event's first."""
        self.reports += 1
        old = self.first.get(event)
        if old is not None and old[1] <= t:
            return False
        self.first[event] = (int(pos), float(t))
        return old is None

    def add_truth(self, since: float, until: float, rate: float, events: list[tuple[int, int, float, float]]) -> None:
        """A window of the world's truth: ``events`` as ``(id, position, start, duration)``."""
        if self.truth_to is None:
            self.start = float(since)
        self.rate = float(rate)
        self.truth_to = max(self.truth_to or since, float(until))
        for eid, pos, st, du in events:
            self.truth[int(eid)] = (int(pos), float(st), float(du))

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
            ids = np.fromiter(self.truth, dtype=np.int64, count=len(self.truth))
            rec = np.array([self.truth[i] for i in ids]).reshape(-1, 3)
            v, t, d = rec[:, 0].astype(int), rec[:, 1], rec[:, 2]
            hit = np.array([int(i) in self.first for i in ids], dtype=bool)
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


# The monitor's in-process event simulation, until the monitor reads reports (issue 14): to be removed.
@dataclass
class EventBook:
    inst: Instance
    rate: float = 1.0
    seed: int = 0
    start: float = 0.0
    lag: float = 5.0
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    verts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    durs: np.ndarray = field(default_factory=lambda: np.zeros(0))
    status: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # 0 open, 1 detected, 2 missed
    generated_to: float | None = None

    def __post_init__(self) -> None:
        from .stochastic.model import StochasticModel

        self.model = StochasticModel(self.inst)
        self.rng = np.random.default_rng(self.seed)
        if self.generated_to is None:
            self.generated_to = float(self.start)

    def set_true_arrivals(self, psi: np.ndarray) -> None:
        """Change the true arrival probabilities from the current generation time on."""
        self._truth(psi=np.asarray(psi, dtype=float))

    def set_true_durations(self, scale: np.ndarray) -> None:
        """Scale the true event durations (``c_j L_j``, relative to the instance) from now on."""
        self._truth(scale=np.asarray(scale, dtype=float))

    def _truth(self, psi: np.ndarray | None = None, scale: np.ndarray | None = None) -> None:
        from .online import with_arrivals, with_duration_scales
        from .stochastic.model import StochasticModel

        if psi is not None:
            self.true_psi = psi
        if scale is not None:
            self.true_scale = scale
        inst = self.inst
        if getattr(self, "true_psi", None) is not None:
            inst = with_arrivals(inst, self.true_psi)
        if getattr(self, "true_scale", None) is not None:
            inst = with_duration_scales(inst, self.true_scale)
        self.model = StochasticModel(inst)

    def detected_between(self, t0: float, t1: float) -> np.ndarray:
        """Per-vertex count of detected events that appeared in ``(t0, t1]``."""
        m = (self.times > t0) & (self.times <= t1) & (self.status == 1)
        return np.bincount(self.verts[m], minlength=self.inst.n).astype(float)

    @property
    def max_duration(self) -> float:
        return float(self.model.T)

    def advance(self, now: float, visit_vertex: np.ndarray, visit_time: np.ndarray) -> None:
        """Generate events up to ``now`` and decide the open ones from all visits so far."""
        from .stochastic.simulate import detect_events, generate_events

        if now > self.generated_to:
            t, v, d = generate_events(self.model, self.rng, self.generated_to, now, rate=self.rate)
            self.times = np.r_[self.times, t]
            self.verts = np.r_[self.verts, v].astype(int)
            self.durs = np.r_[self.durs, d]
            self.status = np.r_[self.status, np.zeros(len(t), dtype=int)]
            self.generated_to = now
        open_ = np.nonzero(self.status == 0)[0]
        if not len(open_):
            return
        det, decided = detect_events(self.times[open_], self.verts[open_], self.durs[open_],
                                     [(visit_vertex, visit_time)], now=now - self.lag)
        self.status[open_[det]] = 1
        self.status[open_[decided & ~det]] = 2

    def summary(self, batches: int = 20) -> dict[str, Any]:
        """Decided-event statistics: counts, reward, f estimate with a batch-means 95 % interval."""
        dec = self.status > 0
        if not dec.any():
            return {"events": 0, "detected": 0, "reward": 0.0, "available": 0.0}
        t, v, hit = self.times[dec], self.verts[dec], self.status[dec] == 1
        phi = self.model.phi
        t_end = float(t.max())
        span = max(t_end - self.start, 1e-9)
        reward = float(phi[v[hit]].sum())
        out: dict[str, Any] = {
            "events": int(dec.sum()), "detected": int(hit.sum()), "reward": reward,
            "available": float(phi[v].sum()), "detection_rate": float(hit.mean()),
            "span": span, "f_estimate": reward / (self.rate * span),
        }
        edges = np.linspace(self.start, t_end, batches + 1)
        b = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, batches - 1)
        width = span / batches
        per = np.bincount(b, weights=np.where(hit, phi[v], 0.0), minlength=batches) / (self.rate * width)
        se = float(per.std(ddof=1) / np.sqrt(batches)) if batches > 1 else float("nan")
        out.update(f_se=se, f_ci95=[out["f_estimate"] - 1.96 * se, out["f_estimate"] + 1.96 * se])
        n_j = np.bincount(v, minlength=self.inst.n)
        d_j = np.bincount(v[hit], minlength=self.inst.n)
        out["per_vertex"] = {str(self.inst.ids[j]): {"events": int(n_j[j]), "detected": int(d_j[j])}
                             for j in range(self.inst.n)}
        return out
