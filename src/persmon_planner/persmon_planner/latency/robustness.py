"""Walk plans under noisy travel with schedule keeping (beyond the thesis, which assumes exact times).

The noise model (the one ``persmon_robot base_sim`` with ``engine:=kinematic`` implements):

* each traversal of an edge of nominal length ``l`` (the instance's folded length, stays included;
  the plan's timeline has robots at unit speed, so ``l`` is also the planned travel time) takes
  moving time ``l X`` with ``X`` log-normal, mean 1, coefficient of variation ``speed_cv``,
  independent per traversal (``sigma^2 = ln(1 + cv^2)``, ``mu = -sigma^2 / 2``);
* while moving, the base halts at the events of a Poisson process of rate ``stop_rate`` per sim s,
  each halt lasting Exp(mean ``stop_mean``): the traversal's total time is ``l X`` plus a sum of
  ``Poisson(stop_rate l X)`` such halts.

Schedule keeping: every robot is on schedule at time 0 (where its walk puts it; a robot that is
mid-edge then travels the rest of the edge, noise applied to that remaining length); it leaves each
visit at ``max(actual arrival, planned departure)``.  With ``E_i`` the lateness at departure ``i``
and ``Z_i`` = actual minus planned time between departures ``i`` and ``i+1``, ``E_{i+1} =
max(0, E_i + Z_i)`` (a Lindley recursion), solved for all runs at once by cumulative sums:
``E_i = S_i - min_{k<=i} S_k`` with ``S_i = sum_{m<i} Z_m`` and ``S_0 = 0``.

``violation_probability[v]``: over all runs, the fraction of the gaps between consecutive visits
to ``v`` that exceed r(v), counting the visits whose arrival lies in ``[0, H]`` (a gap is the next
arrival minus the latest departure so far, as in Definition 3.2.1).  Vertices with no such gap
(never, or only once, visited in ``[0, H]``) get ``None``; a vertex with a stationary robot has no gap.

:func:`plan_latency_robust` makes a plan meeting a risk bound: it plans on lengths inflated by
``1 + delta`` and turns the spare time into holds at the end of each edge (:func:`slack_walks`),
choosing the smallest ``delta`` of a grid whose Monte Carlo violation probability is at most the risk.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..instance.durations import InstanceError
from ..instance.model import Instance
from .walks import TimedWalk, expand, latency, visits_in

INFLATIONS = (0.0, 0.025, 0.05, 0.075, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0)


@dataclass(frozen=True)
class NoiseModel:
    """Travel-time noise: ``speed_cv`` (log-normal X, mean 1), ``stop_rate`` (per sim s moving), ``stop_mean``."""

    speed_cv: float = 0.0
    stop_rate: float = 0.0
    stop_mean: float = 0.0

    def __post_init__(self) -> None:
        for name in ("speed_cv", "stop_rate", "stop_mean"):
            val = getattr(self, name)
            if not np.isfinite(val) or val < 0:
                raise ValueError(f"{name}: must be a finite number >= 0, got {val!r}")

    @property
    def lognormal(self) -> tuple[float, float]:
        """(mu, sigma) of ln X, so that E[X] = 1 and sd(X) = speed_cv."""
        s2 = float(np.log1p(self.speed_cv ** 2))
        return -s2 / 2, float(np.sqrt(s2))

    def traversal(self, rng: np.random.Generator, length: np.ndarray | float) -> np.ndarray:
        """Total times (moving plus halts) of traversals of nominal ``length`` (any shape)."""
        length = np.asarray(length, dtype=float)
        if self.speed_cv > 0:
            mu, sigma = self.lognormal
            move = length * np.exp(mu + sigma * rng.standard_normal(length.shape))
        else:
            move = length.copy()
        if self.stop_rate > 0 and self.stop_mean > 0:
            k = rng.poisson(self.stop_rate * move)
            m = k > 0
            if m.any():  # a sum of k exponentials, drawn only where there are halts
                move[m] += rng.gamma(k[m], self.stop_mean)
        return move


def base_traversal(noise: NoiseModel, rng: np.random.Generator, length: float,
                   max_speed: float = 1.0) -> tuple[float, list[tuple[float, float]]]:
    """One goal of a simulated base (``persmon_robot base_sim``, ``engine:=kinematic``), drawn from
    ``rng`` in the base's order: ``(moving time, halts)`` for a nominal ``length``, the moving time
    ``length X / max_speed`` (X log-normal, one draw when ``speed_cv > 0``) and the halts
    ``[(moving time at which it halts, duration)]`` of the Poisson process (exponential gaps and
    durations, drawn in turn).  The experiment's sim engine draws the same stream, so a seeded base
    and the sim agree visit for visit; :meth:`NoiseModel.traversal` is the vectorised Monte Carlo
    of the same law (other draws, same distribution)."""
    move = length / max_speed
    if noise.speed_cv > 0 and move > 0:
        mu, sigma = noise.lognormal
        move *= float(rng.lognormal(mu, sigma))
    stops: list[tuple[float, float]] = []
    if noise.stop_rate > 0 and noise.stop_mean > 0:
        at = float(rng.exponential(1 / noise.stop_rate))
        while at < move:
            stops.append((at, float(rng.exponential(noise.stop_mean))))
            at += float(rng.exponential(1 / noise.stop_rate))
    return move, stops


@dataclass
class RobotStream:
    """A robot's planned items from time 0: item 0 is the hold it is in at time 0 (``visit0``) or a
    virtual departure at time 0 on the edge it is crossing; items 1.. are its planned visits."""

    vertex: np.ndarray  # item 0: the held vertex, or -1
    p_arr: np.ndarray
    p_dep: np.ndarray
    stationary: bool = False


def planned_stream(inst: Instance, walk: TimedWalk, horizon: float) -> RobotStream:
    """The planned items of ``walk`` needed to cover arrivals in ``[0, horizon]`` (see RobotStream)."""
    sched = expand(inst, walk)
    if sched.period <= 0:
        return RobotStream(sched.vertex[:1].copy(), np.zeros(1), np.full(1, np.inf), stationary=True)
    T = sched.period
    v, a, d = visits_in(sched, -T - 1e-9, horizon + T)
    k0 = int(np.searchsorted(a, 0.0, side="right")) - 1  # last planned arrival <= 0
    if d[k0] >= 0:  # holding at time 0
        ver, pa, pd = v[k0:], a[k0:], d[k0:]
    else:  # mid-edge: a virtual departure at time 0
        ver = np.r_[-1, v[k0 + 1:]]
        pa, pd = np.r_[0.0, a[k0 + 1:]], np.r_[0.0, d[k0 + 1:]]
    # actual arrival of item i+1 >= planned arrival of item i: one item past the horizon suffices
    last = int(np.searchsorted(pa, horizon, side="right"))
    return RobotStream(ver[:last + 1].astype(int), pa[:last + 1], pd[:last + 1])


def simulate_streams(streams: list[RobotStream], noise: NoiseModel, runs: int,
                     rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Actual (arrive, depart) of every item of every robot, shape ``(runs, items)`` each.

    Item 0's arrival is its planned one (on schedule at time 0); the virtual item has arrival 0.
    """
    out = []
    for s in streams:
        if s.stationary or len(s.p_arr) == 1:
            out.append((np.broadcast_to(s.p_arr, (runs, len(s.p_arr))).copy(),
                        np.broadcast_to(s.p_dep, (runs, len(s.p_dep))).copy()))
            continue
        length = s.p_arr[1:] - s.p_dep[:-1]  # planned travel = nominal length at unit speed
        tau = noise.traversal(rng, np.broadcast_to(length, (runs, len(length))))
        Z = tau - np.diff(s.p_dep)[None, :]
        S = np.concatenate([np.zeros((runs, 1)), np.cumsum(Z, axis=1)], axis=1)
        E = S - np.minimum.accumulate(S, axis=1)  # Lindley: lateness at each departure
        dep = s.p_dep[None, :] + E
        arr = np.empty_like(dep)
        arr[:, 0] = s.p_arr[0]
        arr[:, 1:] = dep[:, :-1] + tau
        out.append((arr, dep))
    return out


def _quantiles(g: np.ndarray) -> dict[str, float] | None:
    if g.size == 0:
        return None
    q = np.quantile(g, [0.5, 0.95, 0.99])
    return {"p50": float(q[0]), "p95": float(q[1]), "p99": float(q[2]), "max": float(g.max())}


def gaps_per_vertex(inst: Instance, streams: list[RobotStream], sims: list[tuple[np.ndarray, np.ndarray]],
                    horizon: float) -> dict[int, np.ndarray | None]:
    """Per vertex, all gaps (runs x gaps, NaN where absent) between consecutive visits with arrival in
    ``[0, horizon]``; None for a vertex a stationary robot holds."""
    out: dict[int, np.ndarray | None] = {}
    held = {int(s.vertex[0]) for s in streams if s.stationary}
    for v in range(inst.n):
        if v in held:
            out[v] = None
            continue
        A, D = [], []
        for s, (arr, dep) in zip(streams, sims):
            cols = np.nonzero(s.vertex == v)[0]
            if cols.size:
                A.append(arr[:, cols])
                D.append(dep[:, cols])
        if not A:
            out[v] = np.empty((0, 0))
            continue
        if len(A) == 1:  # one robot: its visits are in order already (arrive <= depart <= next arrive)
            a, d = A[0], D[0]
            ok = (a >= 0) & (a <= horizon)
            out[v] = np.where(ok[:, 1:] & ok[:, :-1], a[:, 1:] - d[:, :-1], np.nan)
            continue
        a, d = np.concatenate(A, axis=1), np.concatenate(D, axis=1)
        ok = (a >= 0) & (a <= horizon)
        a = np.where(ok, a, np.inf)
        order = np.argsort(a, axis=1, kind="stable")
        a = np.take_along_axis(a, order, axis=1)
        d = np.take_along_axis(np.where(ok, d, -np.inf), order, axis=1)
        cm = np.maximum.accumulate(d, axis=1)
        g = a[:, 1:] - cm[:, :-1]
        out[v] = np.where(np.isfinite(a[:, 1:]), g, np.nan)
    return out


def evaluate_robustness(inst: Instance, walks: list[TimedWalk], noise: NoiseModel, *, runs: int = 1000,
                        seed: int | None = 0, horizon: float | None = None) -> dict[str, Any]:
    """Monte Carlo of ``walks`` under ``noise`` with schedule keeping: the ``robustness`` report."""
    if runs < 1:
        raise ValueError(f"runs: must be >= 1, got {runs}")
    t0 = time.perf_counter()
    periods = [expand(inst, w).period for w in walks]
    if horizon is None:
        horizon = 20.0 * max(periods + [0.0])
    if not np.isfinite(horizon) or horizon < 0:
        raise ValueError(f"horizon: must be a finite number >= 0, got {horizon!r}")
    rng = np.random.default_rng(seed)
    streams = [planned_stream(inst, w, horizon) for w in walks]
    sims = simulate_streams(streams, noise, runs, rng)
    gaps = gaps_per_vertex(inst, streams, sims, horizon)
    prob: dict[str, float | None] = {}
    quant: dict[str, dict[str, float] | None] = {}
    for v in range(inst.n):
        vid = str(inst.ids[v])
        g = gaps[v]
        if g is None:
            prob[vid], quant[vid] = 0.0, {"p50": 0.0, "p95": 0.0, "p99": 0.0, "max": 0.0}
            continue
        flat = g[np.isfinite(g)]
        if flat.size == 0:
            prob[vid], quant[vid] = None, None
            continue
        prob[vid] = float(np.mean(flat > inst.r[v] + 1e-9))
        quant[vid] = _quantiles(flat)
    vals = [p for p in prob.values() if p is not None]
    return {"speed_cv": noise.speed_cv, "stop_rate": noise.stop_rate, "stop_mean": noise.stop_mean,
            "runs": int(runs), "seed": seed, "horizon": float(horizon),
            "violation_probability": prob, "max_violation_probability": max(vals) if vals else None,
            "latency_quantiles": quant, "runtime_s": round(time.perf_counter() - t0, 4)}


def observed_violations(inst: Instance, ver: np.ndarray, arr: np.ndarray, dep: np.ndarray,
                        horizon: float) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex, (gaps exceeding r(v), gaps) among recorded visits with arrival in [0, horizon],
    the quantity ``violation_probability`` estimates (for a run's visits.csv)."""
    exceed, count = np.zeros(inst.n, dtype=int), np.zeros(inst.n, dtype=int)
    keep = (arr >= 0) & (arr <= horizon)
    ver, arr, dep = ver[keep], arr[keep], dep[keep]
    for v in range(inst.n):
        m = ver == v
        if m.sum() < 2:
            continue
        o = np.argsort(arr[m], kind="stable")
        a, d = arr[m][o], np.maximum.accumulate(dep[m][o])
        g = a[1:] - d[:-1]
        exceed[v], count[v] = int(np.sum(g > inst.r[v] + 1e-9)), len(g)
    return exceed, count


# ---------------------------------------------------------------------------- planning under a risk bound
def inflate_instance(inst: Instance, delta: float) -> Instance:
    """Every edge length and stay times ``1 + delta``; r(v) (folded) unchanged."""
    if delta < 0:
        raise ValueError(f"inflation: must be >= 0, got {delta}")
    f = 1.0 + delta
    verts = []
    for k, v in enumerate(inst.vertices):
        lat = None if v.latency is None else v.latency - delta * v.stay
        if lat is not None and lat <= 0:
            raise InstanceError(f"vertices[{k}].latency: r(v) {v.latency} cannot absorb the stay inflated by {f:g}")
        verts.append(replace(v, stay=v.stay * f, latency=lat))
    edges = [replace(e, length=e.length * f) for e in inst.edges]
    return Instance(verts, edges, directed=inst.directed, name=inst.name, meta=dict(inst.meta))


def slack_walks(inst: Instance, inflated: Instance, walks: list[TimedWalk], delta: float) -> list[TimedWalk]:
    """Walks planned on ``inflated`` (lengths x (1+delta)) as walks on ``inst`` with the spare time as holds.

    Each walk is written out edge by edge (its expanded vertex sequence) and the edge's spare time
    ``delta l`` becomes a hold at its end, so the robot arrives ``delta l`` before the inflated
    schedule's arrival and departs exactly when it departs.  Departures are unchanged and
    arrivals earlier, so every gap shrinks: the latency on ``inst`` is at most the one on
    ``inflated`` (checked).  The period is unchanged; the phase moves by the last edge's slack.
    """
    if delta == 0:
        return list(walks)
    D = inst.distance
    out = []
    for w in walks:
        s = expand(inflated, w)
        m = len(s.vertex)
        if m == 1 or s.period <= 0:
            out.append(w)
            continue
        v = s.vertex.tolist()
        ln = np.array([D[v[k], v[(k + 1) % m]] for k in range(m)])
        holds = (s.depart - s.arrive) + delta * np.roll(ln, 1)
        out.append(TimedWalk(v, holds.tolist(), float((w.phase + delta * ln[-1]) % s.period)))
    return out


@dataclass
class RobustPlan:
    walks: list[TimedWalk]
    inflation: float
    robots: int
    robots_nominal: int
    robustness: dict[str, Any]
    tried: list[dict[str, Any]]


def _inflation_scan(inst: Instance, algorithm: str, noise: NoiseModel, inflations: tuple[float, ...],
                    tried: list[dict[str, Any]], *, robots: int | None, seed: int | None, check: bool | None, runs: int,
                    mc_seed: int | None, horizon: float | None, label: dict[str, Any]):
    """Per inflation in order: plan ``algorithm`` on the inflated lengths, turn the slack into holds
    (slack_walks) and run the Monte Carlo; yields ``(result, walks, robustness)`` and records each
    try in ``tried`` (with ``label``).  Stops at the first inflation the planner refuses.  ``check`` goes
    to plan_latency (None: its default); unless it is False the slack walks' r(v) is guarded too."""
    from .planners import plan_latency

    for delta in inflations:
        try:
            big = inflate_instance(inst, delta)
            res = plan_latency(big, algorithm, robots=robots, seed=seed, check=check)
        except (InstanceError, ValueError) as exc:
            tried.append({**label, "inflation": delta, "error": str(exc)})
            return
        walks = slack_walks(inst, big, res.walks, delta)
        if check is not False and np.any(latency(inst, walks) > inst.r + 1e-6):  # cannot happen (see slack_walks)
            raise AssertionError(f"slack walks at inflation {delta} violate r(v)")
        rb = evaluate_robustness(inst, walks, noise, runs=runs, seed=mc_seed, horizon=horizon)
        tried.append({**label, "inflation": delta, "robots": len(walks),
                      "max_violation_probability": rb["max_violation_probability"]})
        yield delta, res, walks, rb


def plan_latency_robust(inst: Instance, algorithm: str, noise: NoiseModel, risk: float, *,
                        robots: int | None = None, seed: int | None = None, runs: int = 1000,
                        mc_seed: int | None = 0, horizon: float | None = None,
                        inflations: tuple[float, ...] = INFLATIONS) -> RobustPlan:
    """The first inflation of ``inflations`` whose plan has violation probability <= ``risk`` at every vertex.

    Violation probability is not monotone in the inflation for every planner (a larger inflation
    can change the walks); the grid is scanned in order and the first plan that passes is taken.
    Raises ValueError if none does, or the planner fails first (too large an inflation for r(v)).
    """
    if not 0 <= risk < 1:
        raise ValueError(f"risk: must be in [0, 1), got {risk}")
    tried: list[dict[str, Any]] = []
    nominal = None
    for delta, res, walks, rb in _inflation_scan(inst, algorithm, noise, inflations, tried, robots=robots, seed=seed,
                                                 check=None, runs=runs, mc_seed=mc_seed, horizon=horizon, label={}):
        nominal = res.robots if nominal is None else nominal
        mv = rb["max_violation_probability"]
        if mv is not None and mv <= risk:
            return RobustPlan(walks, delta, len(walks), int(nominal), rb, tried)
    raise ValueError(f"risk: no plan with violation probability <= {risk} found (tried {tried})")


def replan_latency_robust(inst: Instance, algorithms: tuple[str, ...] | str, noise: NoiseModel, risk: float, *,
                          robots: int, seed: int | None = None, runs: int = 200, mc_seed: int | None = 0,
                          horizon: float | None = None,
                          inflations: tuple[float, ...] = INFLATIONS) -> RobustPlan:
    """A re-plan for a fixed team (the robots left after a loss) that keeps the risk model.

    For each of ``algorithms`` in turn, the inflations are scanned as in :func:`plan_latency_robust`:
    each plan made on the inflated lengths for exactly ``robots`` robots (``check=False``: a smaller
    team may not meet every r(v) even without noise), its slack turned into holds, and the first
    whose Monte Carlo violation probability is <= ``risk`` at every vertex is returned.  Several
    algorithms because none dominates: Algorithm 3 (``latency-walks``, the re-plan of the thesis)
    spaces the robots evenly on one walk, which leaves no slack when the gaps are near r(v), while
    a partitioning planner may meet the risk with the same team.  The team cannot grow, so when
    nothing meets ``risk`` the plan with the smallest maximum violation probability is returned
    (the first among equals), and its ``robustness`` says how far it is from ``risk``.  Raises
    ValueError only when no algorithm gives a plan at all."""
    if not 0 <= risk < 1:
        raise ValueError(f"risk: must be in [0, 1), got {risk}")
    algorithms = (algorithms,) if isinstance(algorithms, str) else tuple(dict.fromkeys(algorithms))
    tried: list[dict[str, Any]] = []
    best: RobustPlan | None = None
    best_p = 2.0
    for alg in algorithms:
        for delta, _res, walks, rb in _inflation_scan(inst, alg, noise, inflations, tried, robots=robots, seed=seed,
                                                      check=False, runs=runs, mc_seed=mc_seed, horizon=horizon,
                                                      label={"algorithm": alg}):
            mv = rb["max_violation_probability"]
            cand = RobustPlan(walks, delta, len(walks), robots, rb, tried)
            if mv is not None and mv <= risk:
                return cand
            if (2.0 if mv is None else mv) < best_p:
                best, best_p = cand, (2.0 if mv is None else mv)
    if best is None:
        raise ValueError(f"risk: no re-plan for {robots} robots (tried {tried})")
    return best
