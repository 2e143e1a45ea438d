"""Defender objective (5.6), hard-to-attack objective, renege probability."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.game.attacker import rule_53
from persmon_planner.game.defender import (
    DefenderModel,
    attack_probability,
    objective_inf,
    objective_lim,
    random_chain,
    threshold,
)
from persmon_planner.game.estimation import defender_variance
from persmon_planner.game.payoffs import payoffs
from persmon_planner.game.spec import Uniform, UniformInt


def test_threshold_cases():
    u = np.array([[1.0, -2.0], [3.0, 0.0]])
    var = np.array([[0.5, 1.0], [3.0, 0.0]])
    assert threshold(u, var) == 2.0
    assert threshold(u, np.array([[0.5, 1.0], [0.0, 0.0]])) == np.inf  # u > 0 with zero variance
    assert threshold(-np.abs(u) - 1, var) == -np.inf


def test_attack_probability_matches_sampled_attackers_using_rule_53(small_spec, small_chain):
    """Independent check of the sum/integral in (5.6): draw (T, Lambda), apply (5.3) to the true u, var(T)."""
    model = DefenderModel(T=UniformInt(20, 60), Lambda=Uniform(0.0, 10.0))
    pa = attack_probability(small_spec, small_chain, model)
    rng = np.random.default_rng(3)
    u, _ = payoffs(small_spec, small_chain)
    k = 4000
    Ts = rng.integers(20, 61, k)
    lams = rng.uniform(0, 10, k)
    var = defender_variance(small_spec, small_chain, np.arange(20, 61))
    att = np.mean([not rule_53(u, var[t - 20], lam).renege for t, lam in zip(Ts, lams)])
    assert 0.02 < pa < 0.98  # the instance is in the interesting regime
    assert abs(att - pa) < 4 * np.sqrt(pa * (1 - pa) / k)


def triangle_spec(L: int = 1):
    """A unit triangle, phi = (1, 2, 3), psi = 10, rho = 4 (worked case below)."""
    from persmon_planner.game.spec import GameSpec

    lg = np.ones((3, 3))
    np.fill_diagonal(lg, np.inf)
    return GameSpec(lengths=lg, phi=np.array([1.0, 2.0, 3.0]), L=L, psi=10.0, rho=4.0)


def test_objectives_on_a_worked_case():
    """Unit triangle, L = 1: a robot that leaves i is back at i no sooner than 2 > L, so attacking the
    vertex it just left always succeeds, whatever the chain: u_ii = phi_i, with zero variance at every
    T.  Rule (5.3) attacks for every Lambda (threshold inf), at the best such pair (2, 2): P(attack)
    = 1, f_inf = -x_22 = phi_2 = 3; the worst x is x_22 = -3, so f_lim = -1 * (-3) = 3.  With
    L = 2 and the cycle 0 -> 1 -> 2 -> 0 the robot is back at 2 at time 3 > 2 but reaches 0 at 1, 1 at 2:
    u_22 = 3 still wins, and the pairs (2, 0), (2, 1) are certain captures: x_20 = x_21 = rho = 4."""
    spec = triangle_spec()
    model = DefenderModel(T=UniformInt(20, 60), Lambda=Uniform(0.0, 10.0))
    for P in (np.array([[0, .5, .5], [.5, 0, .5], [.5, .5, 0]]), np.array([[0, .9, .1], [.3, 0, .7], [.6, .4, 0]])):
        assert attack_probability(spec, P, model) == pytest.approx(1.0, abs=1e-12)
        assert objective_inf(spec, P) == 3.0
        assert objective_lim(spec, P, model) == pytest.approx(3.0, abs=1e-12)
    cyc = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=float)
    spec2 = triangle_spec(L=2)
    u, x = payoffs(spec2, cyc)
    assert np.allclose(np.diag(u), [1, 2, 3]) and x[2, 0] == x[2, 1] == 4.0
    assert objective_inf(spec2, cyc) == 3.0
    # a point mass at Lambda = 0 attacks whenever some u > 0: here always
    m0 = DefenderModel(T=UniformInt(20, 20), Lambda=Uniform(0.0, 0.0))
    assert attack_probability(spec2, cyc, m0) == pytest.approx(1.0, abs=1e-12)


def test_objective_lim_is_the_simulated_defender_loss(small_spec, small_chain):
    """f_lim of (5.6) against attackers drawn from the model: each draws (T, Lambda), applies rule (5.3)
    to the true u and var(T), and if it attacks the defender is charged its worst payoff -min x
    (the bound (5.6) takes); the mean charge is f_lim within 4 standard errors."""
    model = DefenderModel(T=UniformInt(20, 60), Lambda=Uniform(0.0, 10.0))
    u, x = payoffs(small_spec, small_chain)
    var = defender_variance(small_spec, small_chain, np.arange(20, 61))
    rng = np.random.default_rng(8)
    k = 3000
    loss = np.array([(-x.min() if not rule_53(u, var[t - 20], lam).renege else 0.0)
                     for t, lam in zip(rng.integers(20, 61, k), rng.uniform(0, 10, k))])
    f = objective_lim(small_spec, small_chain, model)
    assert abs(loss.mean() - f) < 4 * loss.std(ddof=1) / np.sqrt(k) + 1e-12, (loss.mean(), f)
    # f_inf: the defender's loss when the attacker (Lambda = 0, knowing P) plays its best pair
    i, j = np.unravel_index(np.argmax(u), u.shape)
    from persmon_planner.game.attacker import attack_outcome, outcome_payoffs
    from persmon_planner.game.estimation import simulate_walk

    pd = [outcome_payoffs(small_spec, attack_outcome(simulate_walk(small_chain, small_spec.lengths, int(i),
                                                                   small_spec.L, rng), int(j), int(i), 0.0,
                                                     small_spec.L), int(j))[1] for _ in range(3000)]
    assert abs(-np.mean(pd) - objective_inf(small_spec, small_chain)) < 4 * np.std(pd, ddof=1) / np.sqrt(3000)


def test_mc_variance_objective_is_deterministic_and_close_to_delta(small_spec, small_chain):
    d = DefenderModel(T=UniformInt(200, 400), Lambda=Uniform(0.0, 10.0))
    m = DefenderModel(T=UniformInt(200, 400), Lambda=Uniform(0.0, 10.0), variance="mc", mc_samples=300, t_nodes=3)
    a1, a2 = attack_probability(small_spec, small_chain, m), attack_probability(small_spec, small_chain, m)
    assert a1 == a2
    assert abs(a1 - attack_probability(small_spec, small_chain, d)) < 0.1


def test_random_chain_is_on_graph(small_spec):
    P = random_chain(small_spec.adjacency, np.random.default_rng(0))
    assert np.allclose(P.sum(axis=1), 1) and (P[~small_spec.adjacency] == 0).all()


def test_simulated_renege_fraction_agrees_with_eq_5_6_when_T_is_long_enough(small_spec, small_chain):
    """The thesis' claim for its instance 2, on a known chain: 200 independent MLE attackers.

    At short T the plug-in attacker is over-confident (rows seen once or twice have a degenerate
    p_hat and zero delta-method variance), so it reneges less than (5.6) predicts; with
    T ~ U{100..200} (about 8 departures per vertex at the least) the two agree.
    """
    from persmon_planner.game.simulate import simulate_attackers

    model = DefenderModel(T=UniformInt(100, 200), Lambda=Uniform(0.0, 10.0))
    pred = 1 - attack_probability(small_spec, small_chain, model)
    recs = simulate_attackers(small_spec, small_chain, model.T, model.Lambda, 200, np.random.default_rng(1))
    sim = np.mean([r.renege for r in recs])
    assert abs(sim - pred) < 4 * np.sqrt(pred * (1 - pred) / 200) + 0.03, (sim, pred)
    # attackers that attack earn, on average, about the model's payoff of the pairs they chose
    from persmon_planner.game.payoffs import payoffs

    u, _ = payoffs(small_spec, small_chain)
    att = [r for r in recs if not r.renege]
    mean_u = np.mean([u[r.when_i, r.vertex_j] for r in att])
    got = np.mean([r.attacker_payoff for r in att])
    sd = np.std([r.attacker_payoff for r in att], ddof=1)
    assert abs(got - mean_u) < 4 * sd / np.sqrt(len(att))


def test_short_T_simulated_renege_matches_attacker_model_mc_not_eq_5_6(small_spec, small_chain):
    """At T ~ U{20..60} (5.6) over-predicts reneging (plug-in attacker over-confident); the exact
    renege probability of the attacker model (independent MC) agrees with the simulated attackers."""
    from persmon_planner.game.simulate import renege_probability_mc, simulate_attackers

    model = DefenderModel(T=UniformInt(20, 60), Lambda=Uniform(0.0, 10.0))
    pred = 1 - attack_probability(small_spec, small_chain, model)
    p_mc, se = renege_probability_mc(small_spec, small_chain, model.T, model.Lambda, 300, np.random.default_rng(2))
    recs = simulate_attackers(small_spec, small_chain, model.T, model.Lambda, 300, np.random.default_rng(3))
    sim = np.mean([r.renege for r in recs])
    assert abs(sim - p_mc) < 4 * np.hypot(se, np.sqrt(p_mc * (1 - p_mc) / 300))
    assert pred - p_mc > 0.15  # the documented gap


def test_irreducible_and_search_keeps_one_class(small_spec, small_chain):
    from persmon_planner.game.defender import irreducible, optimise

    assert irreducible(small_chain)
    Q = small_chain.copy()
    Q[1] = [1.0, 0, 0, 0]
    Q[3] = [1.0, 0, 0, 0]
    Q[0] = [0, 0.5, 0, 0.5]  # {0, 1, 3} closed, 2 transient
    assert not irreducible(Q)
    r = optimise(small_spec, lambda P: objective_inf(small_spec, P), small_chain, max_evals=300)
    assert irreducible(r.P) and r.value <= objective_inf(small_spec, small_chain)
    assert np.allclose(r.P.sum(axis=1), 1) and (r.P[~small_spec.adjacency] == 0).all()
