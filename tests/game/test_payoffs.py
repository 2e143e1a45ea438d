"""S(i, j), u_ij, x_ij (eqs. 5.1, 5.2) against brute force and against simulated attacks."""

from __future__ import annotations

import numpy as np

from persmon_planner.game.attacker import attack_outcome, outcome_payoffs
from persmon_planner.game.estimation import simulate_walk
from persmon_planner.game.payoffs import payoffs, sensitivity, success_probability


def test_success_probability_matches_path_enumeration(small_spec, small_chain, brute_force):
    for L in (1, 3, 4, 6):
        S = success_probability(small_chain, small_spec.lengths, L)
        B = np.array([[1 - brute_force(small_chain, small_spec.lengths, i, j, L) for j in range(4)] for i in range(4)])
        assert np.allclose(S, B, atol=1e-12), L


def test_payoffs_on_a_worked_case():
    """Path 0 - 1 - 2 with unit edges, L = 2, the walk that goes 1 -> 0 or 2 with 1/2 and back.
    Leaving 0: at 1 at time 1 (capture of 1), at 0 or 2 at time 2 with 1/2 each: C[0] = (1/2, 1, 1/2).
    Leaving 1: at 0 or 2 at time 1, back at 1 at 2: C[1] = (1/2, 1, 1/2).  Same for 2 by symmetry.
    u = phi_j (1 - C) - psi C and x = -phi_j (1 - C) + rho C with phi = (4, 2, 6), psi = 3, rho = 5."""
    from persmon_planner.game.spec import GameSpec

    lg = np.full((3, 3), np.inf)
    lg[0, 1] = lg[1, 0] = lg[1, 2] = lg[2, 1] = 1.0
    spec = GameSpec(lengths=lg, phi=np.array([4.0, 2.0, 6.0]), L=2, psi=3.0, rho=5.0)
    P = np.array([[0, 1, 0], [0.5, 0, 0.5], [0, 1, 0]])
    u, x = payoffs(spec, P)
    C = np.array([[.5, 1, .5]] * 3)
    assert np.allclose(success_probability(P, lg, 2), 1 - C)
    assert np.allclose(u, [[0.5, -3, 1.5]] * 3)  # 4/2 - 3/2, -3, 6/2 - 3/2
    assert np.allclose(x, [[0.5, 5, -0.5]] * 3)  # -4/2 + 5/2, 5, -6/2 + 5/2


def test_simulated_attack_payoffs_agree_with_u_and_x(small_spec, small_chain):
    """Independent attacks per pair: mean attacker/defender payoff within 4 standard errors of u_ij, x_ij."""
    u, x = payoffs(small_spec, small_chain)
    rng = np.random.default_rng(11)
    reps = 1200
    for i in range(4):
        for j in range(4):
            pa = np.empty(reps)
            pd = np.empty(reps)
            for r in range(reps):
                w = simulate_walk(small_chain, small_spec.lengths, i, small_spec.L, rng)
                pa[r], pd[r] = outcome_payoffs(small_spec, attack_outcome(w, j, i, 0.0, small_spec.L), j)
            se_a = pa.std(ddof=1) / np.sqrt(reps) + 1e-9
            se_d = pd.std(ddof=1) / np.sqrt(reps) + 1e-9
            assert abs(pa.mean() - u[i, j]) < 4 * se_a + 1e-9, (i, j)
            assert abs(pd.mean() - x[i, j]) < 4 * se_d + 1e-9, (i, j)


def test_sensitivity_against_one_sided_differences(small_spec, small_chain):
    G = sensitivity(small_spec, small_chain)
    h = 1e-6
    for a, b in [(0, 1), (1, 2), (3, 0)]:
        Q = small_chain.copy()
        Q[a, b] += h
        num = (success_probability(Q, small_spec.lengths, small_spec.L)
               - success_probability(small_chain, small_spec.lengths, small_spec.L)) / h
        assert np.allclose(G[a, b], num, atol=1e-4)
    assert (G[~small_spec.adjacency] == 0).all()


def test_batched_passage_cdf_equals_one_by_one(small_spec):
    from persmon_planner.game.defender import random_chain
    from persmon_planner.game.payoffs import passage_cdf

    rng = np.random.default_rng(0)
    Ps = np.stack([random_chain(small_spec.adjacency, rng) for _ in range(7)])
    batch = passage_cdf(Ps, small_spec.lengths, small_spec.L)
    one = np.stack([passage_cdf(P, small_spec.lengths, small_spec.L) for P in Ps])
    assert np.allclose(batch, one, atol=1e-14)
