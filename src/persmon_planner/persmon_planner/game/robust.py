"""The defender's objective against each attacker model, and a defender robust to the model (beyond thesis 5.4).

Eq. (5.6) predicts the behaviour of one attacker, ``oracle`` (its own u(P_hat), the defender's
var(u_ij)(T)).  Here the defender predicts any model of ``game.attacker`` (``oracle``, ``mle``,
``bayes``) by averaging over what that attacker may see.

**Estimator** (:class:`ModelObjective`).  K simulated attackers with *common random numbers*
(:class:`CommonRandomNumbers`, drawn once): attacker k has a fixed T_k ~ q, a uniform u0_k that
picks its first vertex from pi(P) by inverse CDF, and per-vertex streams U[k, v, s], the s-th
departure from v going to the successor found by inverse CDF of row P_v at U[k, v, s].  The walk
(and so the observed counts c_k) is thus a deterministic, piecewise-constant function of P whose
law is the robot's (every departure uses a fresh uniform).  From c_k the model gives the
attacker's mean and variance of u (cached per counts; ``bayes`` draws its posterior samples from
a stream fixed per k).  Lambda ~ g is integrated exactly, not sampled: rule (5.3) picks
argmax_p (m_p - Lambda v_p), the upper envelope of n^2 lines in Lambda, so conditional on c_k the
Lambda-interval where the attacker attacks with pair p = (i, j) is known, and there its expected
payoff is the *true* u_ij(P) (the attack starts when the robot next leaves i; Markov property).
So, with G the law of Lambda,

    Y_k(P) = sum_p u_p(P) G(attack with p | c_k),   R_k(P) = 1 - sum_p G(attack with p | c_k),

payoff estimate mean_k Y_k, renege estimate mean_k R_k, each with standard error std_k / sqrt K.
Conditioning on Lambda (Rao-Blackwell) only lowers the variance against sampling it.  Given
the counts, Y_k is smooth in P (``mle``, ``bayes``: only u(P) moves; ``oracle``: its variance
moves the envelope's breakpoints continuously), so the objective is piecewise smooth with jumps
where a boundary of P crosses a fixed uniform, and it is deterministic: what Algorithm 5 needs.

**Cost** per evaluation: K walks (vectorised, about T_max / mean edge steps), one u(P) and, for
``oracle``, one delta-method variance for the distinct T_k; plus, for each attacker whose counts
changed since they were last seen (all at the first call, few once the search takes small steps),
its moments: ``mle`` 2m+1 passage evaluations (m directed edges), ``bayes`` ``samples``, ``oracle``
one, all batched.

**Robust defender** (:func:`robust_defender`): minimise over chains max_models mean_k Y_k^model by
the chapter-4 direct search (Algorithm 5, via ``_ds``), with a small mean-over-models tie-break
(:func:`robust_score`), from the best of the warm starts (P_lim, P_inf and each model's best
response), the candidate kept chosen on independent common random numbers (validation).  The
renege fractions are reported beside the payoffs.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from ._ds import OptimResult, direct_search
from .attacker import MODELS, Model, dirichlet_posterior, sample_posterior
from .estimation import _per_row_delta_batch, defender_variance, mle_chain, progress, stationary
from .payoffs import attacker_payoffs, passage_cdf
from .spec import GameSpec, Uniform, UniformInt


# --------------------------------------------------------------------------- common random numbers
@dataclass(frozen=True)
class CommonRandomNumbers:
    """Fixed randomness of K attackers: T (K,), start uniforms u0 (K,), departure uniforms U (K, n, S),
    and one seed per attacker for the Bayesian posterior draws."""

    T: np.ndarray
    u0: np.ndarray
    U: np.ndarray
    seeds: np.ndarray

    @property
    def K(self) -> int:
        return int(self.T.shape[0])


def draw_crn(spec: GameSpec, T_dist: UniformInt, K: int, seed: int | Iterable[int]) -> CommonRandomNumbers:
    """Draw the common random numbers of K attackers (S = enough departures per vertex for T_max)."""
    if K < 2:
        raise ValueError(f"attackers: the objective needs >= 2 CRN attackers, got {K}")
    rng = np.random.default_rng(seed)
    lmin = float(spec.lengths[np.isfinite(spec.lengths)].min())
    S = int(T_dist.hi // lmin) + 2
    T = np.asarray(T_dist.sample(rng, K), dtype=int)
    return CommonRandomNumbers(T=T, u0=rng.random(K), U=rng.random((K, spec.n, S)),
                               seeds=rng.integers(2**31, size=K))


def _inverse_cdf_table(P: np.ndarray) -> np.ndarray:
    """Row cumulative sums with the last positive entry of each row raised to inf (rounding-safe)."""
    cum = np.cumsum(P, axis=1)
    for v in range(P.shape[0]):
        last = np.nonzero(P[v] > 0)[0][-1]
        cum[v, last:] = np.inf
    return cum


def observe_counts(spec: GameSpec, P: np.ndarray, crn: CommonRandomNumbers) -> np.ndarray:
    """Transition counts (K, n, n) of the K CRN walks observed for their T (arrivals in (0, T_k]).

    Same conventions as ``estimation.simulate_counts``: a departure at time 0 from a vertex drawn
    from pi, transitions still in progress at T are not counted.
    """
    n, K = spec.n, crn.K
    cum = _inverse_cdf_table(P)
    cpi = np.cumsum(stationary(P))
    v = np.minimum(np.searchsorted(cpi, crn.u0 * cpi[-1], side="right"), n - 1)
    t = np.zeros(K)
    dep = np.zeros(K * n, dtype=int)  # departures so far, per (attacker, vertex)
    U = crn.U.reshape(K * n, -1)
    S = U.shape[1]
    lengths = np.where(np.isfinite(spec.lengths), spec.lengths, np.inf)
    seen: list[np.ndarray] = []
    alive = np.arange(K)
    Tk = crn.T.astype(float)
    while alive.size:
        va = v[alive]
        row = alive * n + va
        s = dep[row]
        if s.max() >= S:
            raise RuntimeError("observe_counts: CRN departure stream exhausted")
        u = U[row, s]
        nxt = (cum[va] <= u[:, None]).sum(axis=1)
        t_new = t[alive] + lengths[va, nxt]
        ok = t_new <= Tk[alive]
        seen.append(row[ok] * n + nxt[ok])
        dep[row] += 1
        v[alive] = nxt
        t[alive] = t_new
        alive = alive[ok]
    counts = np.bincount(np.concatenate(seen), minlength=K * n * n).reshape(K, n, n).astype(float)
    return counts


# --------------------------------------------------------------------------- Lambda integrated exactly
def attack_measure(m: np.ndarray, v: np.ndarray, G: Uniform) -> np.ndarray:
    """w[p] = P_Lambda(rule 5.3 attacks with pair p), p over the flattened (i, j), for one attacker.

    The best pair at Lambda is argmax_p m_p - Lambda v_p (v >= 0): the upper envelope of lines,
    walked from Lambda = lo (ties: the smaller slope, which stays best to the right).  Within the
    segment of pair p the attacker attacks while m_p - Lambda v_p > 0.  A point mass (lo = hi) is
    rule (5.3) at that Lambda.
    """
    m = np.asarray(m, dtype=float).ravel()
    v = np.asarray(v, dtype=float).ravel()
    w = np.zeros(m.size)
    lo, hi = float(G.lo), float(G.hi)
    if hi == lo:
        s = m - (0.0 if lo == 0 else lo) * v
        p = int(np.argmax(s))
        if s[p] > 0:
            w[p] = 1.0
        return w
    lam = lo
    for _ in range(m.size + 1):
        s = m - lam * v
        best = s.max()
        if best <= 0:
            break  # scores only fall as Lambda grows: it reneges from here on
        cand = np.nonzero(s >= best - 1e-12 * max(1.0, abs(best)))[0]
        p = int(cand[np.argmin(v[cand])])
        # next breakpoint: a line of smaller slope overtakes p
        smaller = v < v[p]
        end = hi
        if smaller.any():
            with np.errstate(divide="ignore", invalid="ignore"):
                x = (m[p] - m[smaller]) / (v[p] - v[smaller])
            x = x[x > lam + 1e-12]
            if x.size:
                end = min(hi, float(x.min()))
        stop = end if v[p] == 0 else min(end, m[p] / v[p])
        if m[p] > 0 and stop > lam:
            w[p] += (stop - lam) / (hi - lo)
        if end >= hi:
            break
        lam = end
    return w


# --------------------------------------------------------------------------- per-model objective
@dataclass(frozen=True)
class ModelValue:
    """The defender's prediction for one model at one chain: renege probability and attacker payoff."""

    model: str
    renege: float
    renege_se: float
    payoff: float
    payoff_se: float

    def as_dict(self) -> dict:
        return {"renege": self.renege, "renege_se": self.renege_se, "payoff": self.payoff,
                "payoff_se": self.payoff_se}


class ModelObjective:
    """Expected payoff and renege probability of a ``model`` attacker (module docstring), as a function of P.

    ``samples``: the Bayesian attacker's posterior draws (the simulated attacker's ``samples``);
    ``prior``: its Dirichlet prior.  The ``mle`` attacker uses the delta-method variance with its
    own row counts (``attacker.mle_payoff_moments`` with ``variance="delta"``).
    """

    def __init__(self, spec: GameSpec, T_dist: UniformInt, Lambda_dist: Uniform, model: Model, *,
                 attackers: int = 100, seed: int | Iterable[int] = 0, samples: int = 200, prior: float = 1.0,
                 crn: CommonRandomNumbers | None = None, cache_size: int = 50_000,
                 shared: dict | None = None) -> None:
        if model not in MODELS:
            raise ValueError(f"model: expected one of {', '.join(MODELS)}, got {model!r}")
        self.spec, self.T_dist, self.G, self.model = spec, T_dist, Lambda_dist, model
        self.samples, self.prior = int(samples), float(prior)
        self.crn = draw_crn(spec, T_dist, attackers, seed) if crn is None else crn
        if cache_size < 0:
            raise ValueError(f"cache_size: must be >= 0, got {cache_size}")
        self._cache: OrderedDict[bytes, tuple[np.ndarray, np.ndarray | None]] = OrderedDict()
        self.cache_size = int(cache_size)
        self._shared = {} if shared is None else shared  # objectives on one CRN share the last walks
        self.evaluations = 0
        self.misses = 0

    # moments of u as the attacker computes them, for the attackers in ``idx`` with counts ``C``
    def _moments(self, idx: np.ndarray, C: np.ndarray) -> tuple[list, list]:
        spec = self.spec
        Ph = mle_chain(C, spec.adjacency)
        if self.model == "bayes":
            draws = np.concatenate([sample_posterior(dirichlet_posterior(C[r], spec.adjacency, self.prior),
                                                     self.samples, np.random.default_rng(int(self.crn.seeds[k])))
                                    for r, k in enumerate(idx)])
            u = attacker_payoffs(spec, passage_cdf(draws, spec.lengths, spec.L)).reshape(
                len(idx), self.samples, spec.n, spec.n)
            return list(u.mean(axis=1)), list(u.var(axis=1, ddof=1))
        u_hat = attacker_payoffs(spec, passage_cdf(Ph, spec.lengths, spec.L))
        if self.model == "oracle":
            return list(u_hat), [None] * len(idx)
        rows = _per_row_delta_batch(spec, Ph)  # (B, a, i, j)
        na = np.maximum(C.sum(axis=2), 1.0)  # (B, a)
        var = np.einsum("baij,ba->bij", rows, 1.0 / na) * (spec.phi[None, None, :] + spec.psi) ** 2
        return list(u_hat), list(var)

    def _lookup(self, keys: list[bytes], counts: np.ndarray) -> list[tuple]:
        """Every attacker's moments for this evaluation: cached ones, the rest computed (one batch).

        The cache is a bounded LRU (``cache_size`` entries): hits move to its end, new entries are
        appended, and the least recently used are evicted only after this evaluation's moments are all
        in hand, so eviction never drops an entry still needed now (issue 26: clearing the whole cache
        between the miss computation and the lookup lost every earlier hit).  A cache smaller than one
        evaluation's attackers only costs recomputation.
        """
        cache = self._cache
        out: list = [None] * len(keys)
        miss: dict[bytes, list[int]] = {}  # key -> the attackers with it (equal keys: equal moments)
        for k, key in enumerate(keys):
            hit = cache.get(key)
            if hit is None:
                miss.setdefault(key, []).append(k)
            else:
                cache.move_to_end(key)
                out[k] = hit
        if miss:
            idx = np.array([ks[0] for ks in miss.values()], dtype=int)
            self.misses += int(idx.size)
            ms, vs = self._moments(idx, counts[idx])
            for (key, ks), mk, vk in zip(miss.items(), ms, vs):
                for k in ks:
                    out[k] = (mk, vk)
                cache[key] = (mk, vk)
            while len(cache) > self.cache_size:
                cache.popitem(last=False)
        return out

    def per_attacker(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Y, R): each CRN attacker's expected payoff and renege probability (Lambda integrated)."""
        spec, crn = self.spec, self.crn
        self.evaluations += 1
        key_P = P.tobytes()
        if self._shared.get("P") == key_P:
            counts, u_true = self._shared["counts"], self._shared["u"]
        else:
            counts = observe_counts(spec, P, crn)
            u_true = attacker_payoffs(spec, passage_cdf(P, spec.lengths, spec.L)).ravel()
            self._shared.update(P=key_P, counts=counts, u=u_true)
        keys = [(b"%d|" % crn.seeds[k] if self.model == "bayes" else b"") + counts[k].astype(np.int16).tobytes()
                for k in range(crn.K)]
        moments = self._lookup(keys, counts)
        if self.model == "oracle":
            Tu, inv = np.unique(crn.T, return_inverse=True)
            var_T = defender_variance(spec, P, Tu.astype(float))  # (len(Tu), n, n)
        Y = np.empty(crn.K)
        R = np.empty(crn.K)
        for k in range(crn.K):
            m, v = moments[k]
            if self.model == "oracle":
                v = var_T[inv[k]]
            w = attack_measure(m, v, self.G)
            Y[k] = float(w @ u_true)
            R[k] = 1.0 - float(w.sum())
        return Y, R

    def value(self, P: np.ndarray) -> ModelValue:
        Y, R = self.per_attacker(P)
        sq = np.sqrt(len(Y))
        return ModelValue(self.model, float(R.mean()), float(R.std(ddof=1) / sq), float(Y.mean()),
                          float(Y.std(ddof=1) / sq))

    def __call__(self, P: np.ndarray) -> float:
        """The expected attacker payoff (what the defender minimises for this model)."""
        return float(self.per_attacker(P)[0].mean())


def model_objectives(spec: GameSpec, T_dist: UniformInt, Lambda_dist: Uniform, models: Iterable[str], *,
                     attackers: int = 100, seed: int = 0, samples: int = 200,
                     stream: int = 7) -> dict[str, ModelObjective]:
    """One objective per model, all on the same common random numbers (same T, start and walk streams);
    another ``stream`` gives independent ones (the robust defender's validation set uses 8)."""
    crn = draw_crn(spec, T_dist, attackers, [seed, stream])
    shared: dict = {}
    return {m: ModelObjective(spec, T_dist, Lambda_dist, m, crn=crn, samples=samples, shared=shared) for m in models}


ROBUST_TIE_BREAK = 0.1


def worst_case(objectives: Mapping[str, ModelObjective], P: np.ndarray) -> float:
    """max over models of the expected attacker payoff: the robust defender's objective (minimised)."""
    return max(obj(P) for obj in objectives.values())


def robust_score(objectives: Mapping[str, ModelObjective], P: np.ndarray, tie_break: float = ROBUST_TIE_BREAK) -> float:
    """What the robust search minimises: ``max_m Y_m + tie_break * mean_m Y_m``.

    The max alone is flat in every direction that lowers only the models that do not bind (a chain whose
    worst case is the oracle's leaves the mle payoff free), and its kinks, where two models tie, stall a
    direct search; the small mean term breaks both ties towards chains lower for every model.
    """
    vals = [obj(P) for obj in objectives.values()]
    return max(vals) + tie_break * float(np.mean(vals))


@dataclass
class RobustResult:
    """P_robust with its search record, the candidate it came from, and each model's prediction there."""

    P: np.ndarray
    value: float  # worst case over the models (in-sample CRN) at P
    start: str
    optim: OptimResult
    per_model: dict[str, ModelValue]
    starts: dict[str, float]  # worst-case value at each warm start (in-sample)
    seconds: float
    candidates: dict[str, dict] = field(default_factory=dict)  # name -> {"worst": in-sample, "validation": ...}
    evaluations: int = 0  # objective evaluations of every search (best responses and robust searches)


def robust_defender(
    spec: GameSpec, objectives: Mapping[str, ModelObjective], starts: Mapping[str, np.ndarray], *,
    max_evals: int = 400, time_limit: float | None = None, seed: int = 0, gamma_min: float = 1e-3,
    tie_break: float = ROBUST_TIE_BREAK, best_response_evals: int | None = None, searches: int = 2,
    validation: Mapping[str, ModelObjective] | None = None,
) -> RobustResult:
    """min over chains of max over models of the expected attacker payoff (a max-min game solved by search).

    1. Warm starts: the given ``starts`` (P_lim, P_inf) and, unless ``best_response_evals == 0``, each
       model's best response: Algorithm 5 on that model's payoff alone (``best_response_evals``, default
       ``max_evals // 2``) from the start that is best for it.  A best response is where the worst case
       may be lowest when one model dominates (e.g. mle against P_lim).
    2. Algorithm 5 on :func:`robust_score` from the ``searches`` warm starts with the lowest score
       (``max_evals`` each; the search keeps its incumbent, so no result is worse in-sample than its start).
    3. The chain kept is the candidate (every start, best response and search result) with the lowest
       score on ``validation`` (objectives on common random numbers independent of the search's; the game
       experiment uses 3 times as many attackers as the search), or in-sample if none: the search fits its
       own 50-120 CRN attackers, and without a held-out choice a search result could beat P_lim in-sample
       yet not on fresh attackers.  With a validation set as small as the search's (80 attackers on
       instance 2, standard error about 0.6 against candidates 0.3 apart) the choice among near-equal
       candidates was noise: it kept a best response whose held-out mle payoff was 1.4 above P_lim's.
    """
    t0 = time.perf_counter()

    def f(P: np.ndarray) -> float:
        return robust_score(objectives, P, tie_break)

    cands: dict[str, tuple[np.ndarray, OptimResult | None]] = {
        k: (np.asarray(P, float), None) for k, P in starts.items()}
    start_vals = {name: worst_case(objectives, P) for name, (P, _) in cands.items()}
    br_evals = max_evals // 2 if best_response_evals is None else int(best_response_evals)
    if br_evals > 0 and len(objectives) > 1:
        for m, obj in objectives.items():
            first = min(starts, key=lambda k: obj(starts[k]))
            r = direct_search(obj, starts[first], spec.adjacency, max_evals=br_evals, time_limit=time_limit,
                              seed=seed, label=f"best response to {m} from {first}", gamma_min=gamma_min)
            cands[f"BR_{m}"] = (r.P, r)
    order = sorted(cands, key=lambda k: f(cands[k][0]))
    for name in order[:searches]:
        progress(f"P_robust from {name}: score {f(cands[name][0]):.4f}")
        r = direct_search(f, cands[name][0], spec.adjacency, max_evals=max_evals, time_limit=time_limit, seed=seed,
                          label=f"P_robust from {name}", gamma_min=gamma_min)
        cands[f"search from {name}"] = (r.P, r)
    judge = objectives if validation is None else validation
    record = {}
    for name, (P, _) in cands.items():
        record[name] = {"worst": worst_case(objectives, P), "score": f(P),
                        "payoffs": {m: obj(P) for m, obj in objectives.items()}}
        if validation is not None:
            record[name].update(validation_worst=worst_case(validation, P),
                                validation_score=robust_score(validation, P, tie_break))
    best = min(cands, key=lambda k: robust_score(judge, cands[k][0], tie_break))
    P, r = cands[best]
    if r is None:  # a warm start itself won
        r = OptimResult(P=P, value=f(P), evaluations=0, seconds=0.0, history=[f(P)])
    per = {m: obj.value(P) for m, obj in objectives.items()}
    evals = sum(o.evaluations for _, o in cands.values() if o is not None)
    return RobustResult(P=P, value=worst_case(objectives, P), start=best, optim=r, per_model=per, starts=start_vals,
                        seconds=time.perf_counter() - t0, candidates=record, evaluations=evals)
