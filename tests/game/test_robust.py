"""The defender's objective per attacker model (common random numbers) and the robust defender (game.robust).

Independent checks: the batched passage recursion against the chapter-4 F_t and brute force;
the Lambda integration against rule (5.3) on a fine grid; the CRN walks against the robot's law;
the cached batched moments against ``attacker.payoff_moments``; and each model's predicted renege
probability and payoff against independently simulated attackers of that model.
"""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.game._ft import batched_passage_cdf, first_passage_cdf
from persmon_planner.game.attacker import payoff_moments, rule_53
from persmon_planner.game.defender import (
    DefenderModel,
    irreducible,
    objective_inf,
    objective_lim,
    optimise,
    random_chain,
)
from persmon_planner.game.estimation import simulate_counts
from persmon_planner.game.robust import (
    ModelObjective,
    attack_measure,
    model_objectives,
    observe_counts,
    robust_defender,
    robust_score,
    worst_case,
)
from persmon_planner.game.simulate import play_attacker
from persmon_planner.game.spec import Uniform, UniformInt


def test_batched_passage_matches_chapter4_and_brute_force(small_spec, small_chain, brute_force):
    rng = np.random.default_rng(0)
    Ps = np.stack([small_chain] + [random_chain(small_spec.adjacency, rng) for _ in range(5)])
    fast = batched_passage_cdf(Ps, small_spec.lengths, small_spec.L)
    ref = first_passage_cdf(Ps, small_spec.lengths, small_spec.L, batched=False)
    assert np.allclose(fast, ref, atol=1e-12)
    for i in range(4):
        for j in range(4):
            if i != j:
                assert fast[0, i, j] == pytest.approx(brute_force(small_chain, small_spec.lengths, i, j, small_spec.L))


def test_attack_measure_is_rule_53_integrated_over_lambda():
    """w[p] = P(rule 5.3 attacks with pair p) for Lambda ~ U[0, 10]: a midpoint grid of 1000 Lambdas."""
    rng = np.random.default_rng(1)
    G = Uniform(0.0, 10.0)
    lams = (np.arange(1000) + 0.5) / 100
    for trial in range(15):
        m = rng.normal(0, 3, (3, 3))
        v = np.abs(rng.normal(0, 1, (3, 3))) * (rng.random((3, 3)) < 0.8)  # some zero variances
        if trial % 3 == 0:  # ties
            m, v = np.round(m), np.round(v, 1)
        w = attack_measure(m, v, G)
        grid = np.zeros(9)
        for lam in lams:
            d = rule_53(m, v, lam)
            if not d.renege:
                grid[3 * d.when_i + d.vertex_j] += 1 / len(lams)
        assert np.abs(w - grid).max() < 3e-3  # a few breakpoints, each off by at most 1e-3
    # a point mass is rule (5.3) at that Lambda
    m, v = np.array([[1.0, 2.0]]), np.array([[0.1, 1.0]])
    assert list(attack_measure(m, v, Uniform(3.0, 3.0))) == [1.0, 0.0]
    assert attack_measure(-m, v, Uniform(0.0, 0.0)).sum() == 0.0


def test_crn_walks_have_the_robots_law_and_are_deterministic(small_spec, small_chain):
    obj = ModelObjective(small_spec, UniformInt(30, 30), Uniform(0, 5), "mle", attackers=400, seed=2)
    c1 = observe_counts(small_spec, small_chain, obj.crn)
    assert np.array_equal(c1, observe_counts(small_spec, small_chain, obj.crn))  # a function of P
    ref = simulate_counts(small_chain, small_spec.lengths, 30, 4000, np.random.default_rng(3))
    se = np.sqrt(c1.var(axis=0) / 400 + ref.var(axis=0) / 4000) + 1e-9
    assert (np.abs(c1.mean(axis=0) - ref.mean(axis=0)) < 4 * se).all()  # per edge
    # piecewise constant in P: a tiny change of one row leaves most walks as they were
    Q = small_chain.copy()
    Q[1] = [0.601, 0.0, 0.399, 0.0]
    same = (observe_counts(small_spec, Q, obj.crn) == c1).all(axis=(1, 2)).mean()
    assert same > 0.8


@pytest.mark.parametrize("model", ["oracle", "mle", "bayes"])
def test_cached_moments_are_the_attackers(small_spec, small_chain, model):
    """The objective's batched moments equal what the simulated attacker computes from the same counts."""
    obj = ModelObjective(small_spec, UniformInt(20, 40), Uniform(0, 10), model, attackers=6, seed=4, samples=30)
    obj.per_attacker(small_chain)
    counts = observe_counts(small_spec, small_chain, obj.crn)
    for k in range(6):
        key = (b"%d|" % obj.crn.seeds[k] if model == "bayes" else b"") + counts[k].astype(np.int16).tobytes()
        m, v = obj._cache[key]
        m2, v2 = payoff_moments(small_spec, counts[k], obj.crn.T[k], model=model, P_true=small_chain, samples=30,
                                rng=np.random.default_rng(int(obj.crn.seeds[k])))
        assert np.allclose(m, m2)
        if model != "oracle":
            assert np.allclose(v, v2)


@pytest.mark.parametrize("model", ["oracle", "mle", "bayes"])
def test_bounded_moment_cache_gives_the_unbounded_values(small_spec, small_chain, model):
    """Issue 26: a cache that fills (and evicts) within one evaluation and across evaluations gives every
    attacker its moments, and the objective's values are those of an unbounded cache, bit for bit.

    The chains walk from ``small_chain`` to a random chain R in steps (each step keeps some walks' counts:
    hits, and changes others: misses), then return to the first chain (its entries evicted from the small
    caches)."""
    qT, gL = UniformInt(10, 20), Uniform(0.0, 3.0)
    K = 24
    R = random_chain(small_spec.adjacency, np.random.default_rng(11))
    chains = ([small_chain] + [(1 - a) * small_chain + a * R for a in (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.6, 0.8)]
              + [R, small_chain, 0.9 * small_chain + 0.1 * R])

    def run(cache_size):
        obj = ModelObjective(small_spec, qT, gL, model, attackers=K, seed=9, samples=15, cache_size=cache_size)
        vals, hits_when_full = [], 0
        for P in chains:
            before = obj.misses
            full = len(obj._cache) >= cache_size
            vals.append(obj.per_attacker(P))
            new = obj.misses - before
            distinct = len({c.tobytes() for c in observe_counts(small_spec, P, obj.crn)})
            assert len(obj._cache) <= cache_size
            hits_when_full += full and 0 < new < distinct  # the old clear lost these hits (KeyError)
        return vals, obj, hits_when_full

    ref, big, _ = run(10**9)
    assert big.misses < K * len(chains)  # the chains share counts: the cache is used
    for size in (0, 5, K // 2, K + 3, 2 * K):  # cleared within one evaluation (< K) and across evaluations
        vals, obj, hits_when_full = run(size)
        for (Y, R), (Y0, R0) in zip(vals, ref):
            assert np.array_equal(Y, Y0) and np.array_equal(R, R0)
        if size >= K:
            assert hits_when_full > 0  # the case of issue 26 happened: a full cache, hits and misses at once
    with pytest.raises(ValueError, match="cache_size"):
        ModelObjective(small_spec, qT, gL, model, attackers=4, cache_size=-1)


@pytest.mark.parametrize("model", ["oracle", "mle", "bayes"])
def test_prediction_matches_simulated_attackers(small_spec, small_chain, model):
    """Predicted renege probability and expected attacker payoff against 300 simulated attackers of the
    model (fresh random numbers: their own T, Lambda, walk), within 3 combined standard errors."""
    qT, gL = UniformInt(10, 20), Uniform(0.0, 3.0)
    pred = ModelObjective(small_spec, qT, gL, model, attackers=300, seed=5, samples=40).value(small_chain)
    rng = np.random.default_rng(6)
    A = 300
    recs = [play_attacker(small_spec, small_chain, int(qT.sample(rng)), float(gL.sample(rng)), rng, model=model,
                          samples=40) for _ in range(A)]
    ren = np.mean([r.renege for r in recs])
    pay = np.array([r.attacker_payoff for r in recs])
    assert 0.05 < pred.renege < 0.6  # a case where reneging matters
    assert abs(pred.renege - ren) < 3 * np.hypot(pred.renege_se, np.sqrt(ren * (1 - ren) / A))
    assert abs(pred.payoff - pay.mean()) < 3 * np.hypot(pred.payoff_se, pay.std(ddof=1) / np.sqrt(A))
    assert pred.payoff_se > 0 and pred.renege_se > 0


def _u_brute(spec, P: np.ndarray, brute_force) -> np.ndarray:
    """u_ij = phi_j S(i, j) - psi (1 - S(i, j)) (eq. 5.1) with S from path enumeration (conftest), not eq. 4.4."""
    u = np.zeros((spec.n, spec.n))
    for i in range(spec.n):
        for j in range(spec.n):
            S = 1.0 - brute_force(P, spec.lengths, i, j, spec.L)
            u[i, j] = spec.phi[j] * S - spec.psi * (1.0 - S)
    return u


def test_robust_defender_lowers_the_worst_case_against_fresh_simulated_attackers(small_spec, brute_force,
                                                                                 record_property):
    """P_robust's worst case over the models is below P_lim's, measured on fresh attackers of every model.

    P_lim minimises (5.6) (Algorithm 5, 300 evaluations); P_robust is ``robust_defender`` from P_lim and
    P_inf on 60 CRN attackers per model (validation: 180 more).  Then, per strategy and model, A = 600 new
    attackers with seeds used nowhere in the search, each played by ``simulate.play_attacker``: its own
    T ~ q, Lambda ~ g, walk, estimate (posterior draws for bayes) and decision by rule (5.3), then the
    attack on the continued walk.

    The measure is the attacker's expected payoff given its simulated decision, u_ij(P) for attack-when(j, i)
    (0 on renege), with S from path enumeration: the attack starts when the robot next leaves i, so by
    the Markov property the realised payoff's mean given the decision is exactly u_ij (Rao-Blackwell: standard
    errors 1.5-5 times smaller than the realised -psi / phi_j outcomes', which are checked to agree).

    The margin: m* is the model the *search's* objectives predict worst for P_lim (chosen before the fresh
    attackers are seen).  For every model m, mean_{m*}(P_lim) - mean_m(P_robust) > 3 standard errors of
    the difference (independent samples).  Then max_m mean_m(P_robust) < mean_{m*}(P_lim) <= max_m mean_m(P_lim):
    three one-sided 3-sigma tests, a false pass with probability below 0.5 %.
    """
    qT, gL = UniformInt(5, 10), Uniform(0.0, 3.0)  # short T: the plug-in mle attacker is over-confident
    models = ("oracle", "mle", "bayes")
    dm = DefenderModel(T=qT, Lambda=gL)
    P0 = random_chain(small_spec.adjacency, np.random.default_rng(1))
    P_lim = optimise(small_spec, lambda P: objective_lim(small_spec, P, dm), P0, max_evals=300, seed=0).P
    P_inf = optimise(small_spec, lambda P: objective_inf(small_spec, P), P0, max_evals=300, seed=0).P
    objs = model_objectives(small_spec, qT, gL, models, attackers=60, seed=3, samples=30)
    val = model_objectives(small_spec, qT, gL, models, attackers=180, seed=3, samples=30, stream=8)
    r = robust_defender(small_spec, objs, {"P_lim": P_lim, "P_inf": P_inf}, max_evals=60, seed=0, validation=val)
    assert irreducible(r.P) and np.allclose(r.P.sum(axis=1), 1)
    assert r.value == pytest.approx(worst_case(objs, r.P)) == pytest.approx(max(v.payoff for v in r.per_model.values()))
    m_star = max(models, key=lambda m: objs[m](P_lim))
    A = 600
    est: dict[tuple[str, str], tuple[float, float]] = {}
    for name, P in (("P_lim", P_lim), ("P_robust", r.P)):
        u = _u_brute(small_spec, P, brute_force)
        for m in models:
            rng = np.random.default_rng([2026, 12, 19, models.index(m), len(name)])  # fresh: no search stream
            recs = [play_attacker(small_spec, P, int(qT.sample(rng)), float(gL.sample(rng)), rng, model=m,
                                  samples=30) for _ in range(A)]
            cond = np.array([0.0 if x.renege else u[x.when_i, x.vertex_j] for x in recs])
            real = np.array([x.attacker_payoff for x in recs])
            se_c, se_r = cond.std(ddof=1) / np.sqrt(A), real.std(ddof=1) / np.sqrt(A)
            assert abs(real.mean() - cond.mean()) < 4 * se_r, (name, m, real.mean(), cond.mean(), se_r)
            est[name, m] = (float(cond.mean()), float(se_c))
            record_property(f"{name}_{m}",
                            f"{cond.mean():.3f} +- {se_c:.3f} (realised {real.mean():.3f} +- {se_r:.3f})")
    lim_mean, lim_se = est["P_lim", m_star]
    for m in models:
        rob_mean, rob_se = est["P_robust", m]
        z = (lim_mean - rob_mean) / np.hypot(lim_se, rob_se)
        record_property(f"z_{m}", round(float(z), 2))
        assert z > 3.0, (m_star, m, est)
    worst_lim = max(est["P_lim", m][0] for m in models)
    worst_rob = max(est["P_robust", m][0] for m in models)
    assert worst_rob < worst_lim


def test_robust_defender_keeps_the_candidate_best_on_fresh_attackers(small_spec, small_chain):
    """With a validation set (independent CRN attackers) the chain kept is the candidate whose score there is
    lowest, recomputed here from the candidates' validation payoffs; the in-sample score may prefer another."""
    qT, gL = UniformInt(10, 20), Uniform(0.0, 3.0)
    objs = model_objectives(small_spec, qT, gL, ["oracle", "mle"], attackers=20, seed=7, samples=20)
    val = model_objectives(small_spec, qT, gL, ["oracle", "mle"], attackers=20, seed=7, samples=20, stream=8)
    assert not np.array_equal(next(iter(val.values())).crn.U, next(iter(objs.values())).crn.U)
    P2 = random_chain(small_spec.adjacency, np.random.default_rng(8))
    r = robust_defender(small_spec, objs, {"a": small_chain, "b": P2}, max_evals=20, seed=0, validation=val)
    scores = {k: c["validation_score"] for k, c in r.candidates.items()}
    assert r.start == min(scores, key=scores.get)
    assert scores[r.start] == pytest.approx(robust_score(val, r.P))
    # the validation score is the max + 0.1 mean of the models' payoffs on the fresh attackers
    vals = [o(r.P) for o in val.values()]
    assert scores[r.start] == pytest.approx(max(vals) + 0.1 * np.mean(vals))
