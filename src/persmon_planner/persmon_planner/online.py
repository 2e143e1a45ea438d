"""Online estimation of the arrival probabilities psi from what the robots detect (thesis 4.7).

The robots cannot see an event they miss, so the detections at vertex j are a thinned Poisson
process.  Events at j arrive at rate ``rate psi_j``, independently of the robots, and one arriving
at t is detected iff a robot arrives at j within [t, t + L_j].  Given the visits actually made,
it is detected with probability ``S_j(a_j(t) - t)``, where a_j(t) is the first arrival at j at or
after t and ``S_j(s) = P(L_j >= s)``.  So, conditionally on the visit record,

    n_j ~ Poisson(psi_j e_j),   e_j = rate * integral S_j(a_j(t) - t) dt      (exposure)

The integral is a sum over the gaps between successive arrivals at j:
``W_j(g) = integral_0^g S_j(s) ds`` per gap of length g (:func:`visit_exposure`).  This is exact for
whatever the robots did, including while they switch chains.  The first version used
``rate P_j tau``, P_j the steady-state detection probability (eq. 4.1) of the newest chains.  It
was biased while the robots were still switching: it fired about 6 times in 300 s with unchanged
rates (session 1).  ``tests/core/test_online.py`` checks the exposure against a Monte Carlo count of
detections on a fixed visit record.

With a Gamma prior of mean ``psi0_j`` (the instance's value) and strength ``w`` (in units of
rate x time), the posterior mean after ``n_j`` detections and exposure ``e_j`` is

    psi_hat_j = (psi0_j w + n_j) / (w + e_j)            (Gamma-Poisson conjugacy)

The estimate is published when, at some vertex, it has moved away from the values the robots use
by more than ``threshold`` (relative) *and* by more than ``z`` posterior standard deviations
(``sqrt(a) / b`` for the Gamma(a, b) posterior).  The change must be relevant and significant, so
the noise of the first detections does not set the robots re-planning.  Vertex weights phi are
known (the reward of a detected event is observed).  Duration distributions stay at the
instance's, because a detection shows that an event was still present, not how long it lasts.
Both are documented limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .instance.durations import CallableDuration, Duration, FixedDuration, PmfDuration, UniformDuration
from .instance.io import instance_from_dict, instance_to_dict
from .instance.model import Instance

_GRID = 4096  # points of the survival integral W on [0, support_max]


def _copy_with(inst: Instance, field: str, values: list) -> Instance:
    """A copy of ``inst`` with vertex field ``field`` set to ``values`` (None: left as it is)."""
    doc = instance_to_dict(inst)
    for v, x in zip(doc["vertices"], values):
        if x is not None:
            v[field] = x
    out = instance_from_dict(doc)
    out.meta.update(inst.meta)
    return out


def with_arrivals(inst: Instance, psi: np.ndarray) -> Instance:
    """A copy of ``inst`` whose arrival probabilities are ``psi``."""
    return _copy_with(inst, "arrival", [float(p) for p in psi])


def scaled_duration(dur: Duration, c: float) -> Duration:
    """The distribution of ``c L`` for ``L ~ dur`` (same family)."""
    c = float(c)
    if c <= 0:
        raise ValueError(f"duration scale: expected > 0, got {c!r}")
    if isinstance(dur, FixedDuration):
        return FixedDuration(dur.value * c)
    if isinstance(dur, UniformDuration):
        return UniformDuration(dur.low * c, dur.high * c)
    if isinstance(dur, PmfDuration):
        return PmfDuration(tuple(v * c for v in dur.values), tuple(dur.probs))
    return CallableDuration(lambda x, d=dur, k=c: d.cdf(np.asarray(x, dtype=float) / k), dur.support_max * c)


def with_duration_scales(inst: Instance, scales: np.ndarray) -> Instance:
    """A copy of ``inst`` whose vertex ``j`` has durations ``scales[j] L_j`` (vertices without a
    duration keep none)."""
    docs = [None if d is None or float(c) == 1.0 else scaled_duration(d, float(c)).to_dict()
            for d, c in zip(inst.durations, scales)]
    return _copy_with(inst, "duration", docs)


def survival_integral(dur: Duration, x: np.ndarray | float) -> np.ndarray:
    """``W(x) = integral_0^x P(L >= s) ds`` (so ``W(x) = E[min(L, x)]``), by the trapezoid rule on a
    grid of ``_GRID`` points over ``[0, support_max]``; constant (= E[L]) beyond the support."""
    x = np.asarray(x, dtype=float)
    top = float(dur.support_max)
    if top <= 0:
        return np.zeros_like(x)
    s = np.linspace(0.0, top, _GRID)
    # P(L >= s) = 1 - P(L < s): the left limit of the CDF, taken just below each grid point
    surv = 1.0 - np.asarray(dur.cdf(s - 1e-9 * max(top, 1.0)), dtype=float)
    surv[0] = 1.0
    w = np.r_[0.0, np.cumsum(0.5 * (surv[1:] + surv[:-1]) * np.diff(s))]
    return np.interp(np.clip(x, 0.0, top), s, w)


def visit_exposure(arrivals: np.ndarray, dur: Duration, t0: float, t1: float, rate: float = 1.0) -> float:
    """``rate * integral_{t0}^{t1} S(a(t) - t) dt`` for one vertex: the expected number of detections
    per unit psi of events appearing in ``(t0, t1]``, given the robots' arrival times at the vertex
    (any order; those after ``t1`` matter up to ``t1 + support_max``).  An event with no later
    arrival in the record counts as missed, so ``t1`` must be at least ``support_max`` before the end
    of the record."""
    a = np.unique(np.asarray(arrivals, dtype=float))
    a = a[a > t0]
    if not a.size or t1 <= t0:
        return 0.0
    prev = np.r_[t0, a[:-1]]
    lo = np.maximum(prev, t0)
    hi = np.minimum(a, t1)
    ok = hi > lo
    if not ok.any():
        return 0.0
    # events in (lo, hi] have first arrival a: times to it run over [a - hi, a - lo)
    w = survival_integral(dur, a[ok] - lo[ok]) - survival_integral(dur, a[ok] - hi[ok])
    return float(rate * w.sum())


def visit_exposures(durations: list[Duration], vertex: np.ndarray, arrive: np.ndarray, t0: float, t1: float,
                    rate: float = 1.0) -> np.ndarray:
    """:func:`visit_exposure` at every vertex (``durations[j]`` = g_j, e.g. ``StochasticModel.durations``),
    from the monitor's visit arrays (positions, arrival times)."""
    vertex = np.asarray(vertex, dtype=int)
    arrive = np.asarray(arrive, dtype=float)
    horizon = t1 + max((float(d.support_max) for d in durations), default=0.0)
    keep = (arrive > t0) & (arrive <= horizon)  # the only arrivals that can catch an event of (t0, t1]
    vertex, arrive = vertex[keep], arrive[keep]
    return np.array([visit_exposure(arrive[vertex == j], d, t0, t1, rate) for j, d in enumerate(durations)])


@dataclass
class ArrivalEstimator:
    psi0: np.ndarray
    strength: float = 50.0
    threshold: float = 0.25
    z: float = 3.0
    detections: np.ndarray = field(init=False)
    exposure: np.ndarray = field(init=False)
    published: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.psi0 = np.asarray(self.psi0, dtype=float)
        self.detections = np.zeros_like(self.psi0)
        self.exposure = np.zeros_like(self.psi0)
        self.published = self.psi0.copy()

    def observe(self, detected: np.ndarray, exposure: np.ndarray) -> None:
        """Add ``detected[j]`` detections seen under ``exposure[j]`` (:func:`visit_exposures`)."""
        self.detections += np.asarray(detected, dtype=float)
        self.exposure += np.asarray(exposure, dtype=float)

    @property
    def estimate(self) -> np.ndarray:
        w = self.strength
        return (self.psi0 * w + self.detections) / (w + self.exposure)

    @property
    def sd(self) -> np.ndarray:
        """Posterior standard deviation sqrt(a) / b of each psi_j."""
        w = self.strength
        return np.sqrt(self.psi0 * w + self.detections) / (w + self.exposure)

    def changed(self) -> bool:
        """True (and the estimate becomes the published one) when some vertex moved by more than
        ``threshold`` relative to the last published values and by more than ``z`` posterior sd."""
        est = self.estimate
        if np.any(_psi_moved(est, self.published, self.sd, self.threshold, self.z)):
            self.published = est.copy()
            return True
        return False


def _psi_moved(est: np.ndarray, published: np.ndarray, sd: np.ndarray, threshold: float, z: float) -> np.ndarray:
    """Per vertex: the estimate moved by more than ``threshold`` relative and ``z`` posterior sd."""
    diff = np.abs(est - published)
    return (diff / np.maximum(published, 1e-12) > threshold) & (diff > z * sd)


def closed_gaps(arrivals: np.ndarray, detected_times: np.ndarray, last: float, cut: float
                ) -> tuple[np.ndarray, np.ndarray, float]:
    """The gaps at one vertex that closed in ``(last, cut]``: ``(lengths, detections per gap, new last)``.

    ``arrivals`` are the robots' arrival times at the vertex (any order, duplicates merged),
    ``detected_times`` the appearance times of its detected events; ``last`` is the end of the previous
    closed gap (at first, the start of the estimation).  An event detected in a gap ``(s, e]`` was
    caught by the arrival at ``e``, the first one after it appeared."""
    a = np.unique(np.asarray(arrivals, dtype=float))
    ends = a[(a > last) & (a <= cut)]
    if not ends.size:
        return np.zeros(0), np.zeros(0), float(last)
    starts = np.r_[last, ends[:-1]]
    t = np.sort(np.asarray(detected_times, dtype=float))
    counts = np.searchsorted(t, ends, side="right") - np.searchsorted(t, starts, side="right")
    return ends - starts, counts.astype(float), float(ends[-1])


SCALES = np.exp(np.linspace(np.log(0.25), np.log(4.0), 193))  # the duration-scale grid of GapEstimator


@dataclass
class GapEstimator:
    """Joint online estimate of psi_j and of a duration scale c_j (``L_j ~ c_j L0_j``, L0_j the
    instance's duration) from the gaps between successive arrivals at each vertex.

    Model.  Given the visits, the detections in a gap of length g at j are Poisson with mean
    ``rate psi_j W_c(g)``, ``W_c(g) = E[min(c L0, g)] = c W_0(g / c)``, independently across gaps (the
    events are a Poisson process independent of the robots).  Short gaps catch a fraction of the
    events that depends on how long they last; long gaps catch ``rate psi E[L]`` whatever the shape.
    So gaps of varied lengths identify c as well as psi.  Where all gaps are long only ``psi E[L]``
    is identified, and a rise of psi alone at a rarely visited vertex is partly read as longer
    events (psi x30 was published as x1.3 to x2.8, with a larger scale).  The psi-only
    :class:`ArrivalEstimator` is the monitor's choice with ``estimate_durations`` false.

    Posterior.  psi has the Gamma(psi0 w, w) prior of :class:`ArrivalEstimator` and integrates out
    in closed form; c lives on the log-spaced grid :data:`SCALES` (1/4 to 4) with a log-normal prior
    around 1 (sd ``scale_prior_sd`` = log 2 in log c):

        log p(c | data) = sum_k n_k log W_c(g_k) - (psi0 w + N) log(w + rate sum_k W_c(g_k))
                          - (log c)^2 / (2 sd^2) + const

    Publishing.  ``changed`` publishes a new psi (the test of :class:`ArrivalEstimator`, on the
    posterior mean of psi) or a new scale.  A new scale needs three things: the ``level`` (99.9 %)
    credible interval of c excludes the scale in use, c moved by more than ``threshold``, and the
    vertex has at least ``min_detections`` (30) detections.  The test is repeated at every report
    for every vertex, hence the strict level: at 95 % the in-process test saw a false alarm within
    200 s.  With a flat prior on c and no minimum, 3 of 300 simulated runs still raised a false alarm
    in their first 1000 s.  A few gaps without a detection had sent c to the grid's edge at 1/4, and
    one CI run failed on it.  With the prior and the minimum, 0 of 300 did.

    Choices of ours, since the thesis gives no estimator: the family is the instance's, only its
    scale is learnt, and the grid, prior and minimum are as above.
    """

    psi0: np.ndarray
    durations: list[Duration]
    rate: float = 1.0
    strength: float = 50.0
    threshold: float = 0.25
    z: float = 3.0
    level: float = 0.999
    scale_prior_sd: float = 0.6931471805599453  # log 2
    min_detections: float = 30.0
    scales: np.ndarray = field(default_factory=lambda: SCALES.copy())

    def __post_init__(self) -> None:
        self.psi0 = np.asarray(self.psi0, dtype=float)
        n = self.psi0.size
        if len(self.durations) != n:
            raise ValueError(f"durations: expected {n}, got {len(self.durations)}")
        k = self.scales.size
        self.n_gaps = np.zeros(n, dtype=int)
        self.total = np.zeros(n)  # N_j, detections
        self.expo = np.zeros((n, k))  # rate sum_k W_c(g_k), per scale
        self.loglik = np.zeros((n, k))  # sum_k n_k log W_c(g_k), per scale
        self.published = self.psi0.copy()
        self.published_scale = np.ones(n)

    def add_gaps(self, j: int, gaps: np.ndarray, counts: np.ndarray) -> None:
        """Closed gaps (lengths) at vertex ``j`` and the detections of events that appeared in each."""
        gaps, counts = np.asarray(gaps, dtype=float).ravel(), np.asarray(counts, dtype=float).ravel()
        if gaps.shape != counts.shape or (gaps < 0).any() or (counts < 0).any():
            raise ValueError("add_gaps: gaps and counts must be equally long and non-negative")
        if not gaps.size:
            return
        c = self.scales[:, None]
        W = self.rate * c * survival_integral(self.durations[j], gaps[None, :] / c)
        self.n_gaps[j] += gaps.size
        self.total[j] += counts.sum()
        self.expo[j] += W.sum(axis=1)
        hit = counts > 0
        with np.errstate(divide="ignore"):
            self.loglik[j] += (counts[hit][None, :] * np.log(W[:, hit])).sum(axis=1)

    def posterior(self) -> np.ndarray:
        """The normalised posterior over the scale grid, one row per vertex."""
        a = self.psi0[:, None] * self.strength + self.total[:, None]
        lp = self.loglik - a * np.log(self.strength + self.expo)
        if self.scale_prior_sd > 0:  # log-normal prior on c around the instance's durations
            lp = lp - 0.5 * (np.log(self.scales)[None, :] / self.scale_prior_sd) ** 2
        lp = np.where(np.isfinite(lp), lp, -np.inf)
        post = np.exp(lp - lp.max(axis=1, keepdims=True))
        return post / post.sum(axis=1, keepdims=True)

    @property
    def scale(self) -> np.ndarray:
        """Posterior mode of c_j (1 where nothing was seen)."""
        post = self.posterior()
        return np.where(self.n_gaps > 0, self.scales[np.argmax(post, axis=1)], 1.0)

    def scale_interval(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Equal-tailed credible interval of c_j on the grid."""
        cdf = np.cumsum(self.posterior(), axis=1)
        lo = self.scales[np.argmax(cdf >= (1 - level) / 2, axis=1)]
        hi = self.scales[np.argmax(cdf >= 1 - (1 - level) / 2, axis=1)]
        return lo, hi

    def _moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance of psi_j, c integrated out (Gamma given c, mixed over the grid)."""
        post = self.posterior()
        a = self.psi0[:, None] * self.strength + self.total[:, None]
        b = self.strength + self.expo
        mean_c, var_c = a / b, a / b**2
        mean = (post * mean_c).sum(axis=1)
        var = (post * (var_c + mean_c**2)).sum(axis=1) - mean**2
        return mean, np.maximum(var, 0.0)

    @property
    def estimate(self) -> np.ndarray:
        """Posterior mean of psi_j."""
        return self._moments()[0]

    @property
    def sd(self) -> np.ndarray:
        return np.sqrt(self._moments()[1])

    def changed(self) -> bool:
        """True (and the estimates become the published ones) when psi or a duration scale moved."""
        est, c = self.estimate, self.scale
        moved_psi = _psi_moved(est, self.published, self.sd, self.threshold, self.z)
        lo, hi = self.scale_interval(self.level)
        pub = self.published_scale
        moved_c = (((pub < lo) | (pub > hi)) & (np.abs(np.log(c / pub)) > np.log1p(self.threshold))
                   & (self.total >= self.min_detections))
        if np.any(moved_psi | moved_c):
            self.published = est.copy()
            self.published_scale = np.where(moved_c, c, pub)
            return True
        return False


class OnlineTracker:
    """Online estimation fed by what the team reports: the visits (positions, arrival times) and the
    detections (position and first report time of each detected event; persmon_planner.detections).

    With ``durations`` (default) a :class:`GapEstimator`: the gaps between arrivals at j that closed by
    ``now - lag`` (reports take up to ``lag`` to arrive) with the detections made at the arrival that
    closed each gap (an event is caught by the first arrival after it appeared, if at all).  Else an
    :class:`ArrivalEstimator` with the exposure of :func:`visit_exposures` for events appearing in
    ``(t0, t1]``, ``t1 = now - lag - T`` (T the longest believed duration) and the detections counted by
    report time (boundary events shift by one window; the totals are the same).  :meth:`update`
    returns the ``params`` status data (``psi``, and ``duration_scale`` with durations) when the
    published estimates moved, else None."""

    def __init__(self, inst: Instance, *, rate: float = 1.0, start: float = 0.0, lag: float = 5.0,
                 strength: float = 50.0, threshold: float = 0.25, durations: bool = True) -> None:
        from .stochastic.model import StochasticModel

        self.inst, self.rate, self.lag = inst, float(rate), float(lag)
        self.believed = list(StochasticModel(inst).durations)  # what the robots plan with
        self.max_duration = max((float(d.support_max) for d in self.believed), default=0.0)
        self.cut = float(start)
        self.gap_last = np.full(inst.n, float(start))
        self.estimator: GapEstimator | ArrivalEstimator = (
            GapEstimator(inst.psi, self.believed, rate=self.rate, strength=strength, threshold=threshold)
            if durations else ArrivalEstimator(inst.psi, strength, threshold))

    def update(self, now: float, vert: np.ndarray, arr: np.ndarray, det_vert: np.ndarray,
               det_time: np.ndarray) -> dict | None:
        vert, arr = np.asarray(vert, dtype=int), np.asarray(arr, dtype=float)
        det_vert, det_time = np.asarray(det_vert, dtype=int), np.asarray(det_time, dtype=float)
        est = self.estimator
        if isinstance(est, GapEstimator):
            cut = now - self.lag
            if cut <= self.cut:
                return None
            lo = float(self.gap_last.min())  # nothing older matters
            recent, drecent = arr > lo, det_time > lo
            va, aa, dv, dt = vert[recent], arr[recent], det_vert[drecent], det_time[drecent]
            for j in range(self.inst.n):
                g, n, self.gap_last[j] = closed_gaps(aa[va == j], dt[dv == j], self.gap_last[j], cut)
                est.add_gaps(j, g, n)
        else:
            cut = now - self.lag - self.max_duration
            if cut <= self.cut:
                return None
            exposure = visit_exposures(self.believed, vert, arr, self.cut, cut, self.rate)
            m = (det_time > self.cut) & (det_time <= cut)
            est.observe(np.bincount(det_vert[m], minlength=self.inst.n).astype(float), exposure)
        self.cut = cut
        if not est.changed():
            return None
        ids = self.inst.ids
        data: dict = {"psi": {str(ids[k]): float(est.published[k]) for k in range(self.inst.n)}}
        if isinstance(est, GapEstimator):
            data["duration_scale"] = {str(ids[k]): float(est.published_scale[k]) for k in range(self.inst.n)}
        return data
