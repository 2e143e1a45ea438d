"""The first-passage recursion (eq. 4.4) as the objective computes it (scipy's csr kernel on the
history, in place) against the public ``csr_matrix @`` path (bit for bit) and against eq. 4.4
written out as loops over (t, i, j, h) on small chains."""

from __future__ import annotations

import numpy as np
import pytest

from persmon_planner.instance.generate import random_stochastic_instance
from persmon_planner.stochastic import curves as cv
from persmon_planner.stochastic.model import StochasticModel
from persmon_planner.stochastic.multi import random_start


def loops(model: StochasticModel, vs: list[int], P: np.ndarray, T: int) -> tuple[np.ndarray, np.ndarray]:
    """A[t, i, j] (hitting, A_0 = I, zero diagonal after) and R[t, j] (first return) by eq. 4.4."""
    k = len(vs)
    L = model.lengths[np.ix_(vs, vs)]
    F = np.zeros((T, k, k))  # first passage i -> j at t, t >= 1 (diagonal: first return)
    for t in range(1, T):
        for i in range(k):
            for j in range(k):
                s = 0.0
                for h in range(k):
                    if L[i, h] <= 0 or P[i, h] == 0.0:
                        continue
                    lh = int(L[i, h])
                    if h == j:
                        s += P[i, h] * (lh == t)
                    elif t - lh >= 1:
                        s += P[i, h] * F[t - lh, h, j]
                F[t, i, j] = s
    A = F.copy()
    A[0] = np.eye(k)
    R = np.zeros((T, k))
    for t in range(1, T):
        R[t] = np.diagonal(F[t])
        np.fill_diagonal(A[t], 0.0)
    return A, R


@pytest.mark.parametrize("n,seed,every", [(6, 1, 1), (7, 2, 1), (8, 3, 2), (20, 4, 1), (50, 1050, 1), (50, 5, 3)])
def test_kernel_path_equals_public_path_and_loops(n, seed, every):
    model = StochasticModel(random_stochastic_instance(n, seed=seed))
    vs = list(range(0, n, every))
    P = random_start(model, vs, np.random.default_rng(seed))
    sp = model.space(vs)
    A, R = cv._first_passage(sp, P, model.T)
    A2, R2 = cv._first_passage_public(sp, P, model.T)
    assert np.array_equal(A, A2) and np.array_equal(R, R2)
    if n <= 8:
        A3, R3 = loops(model, vs, P, model.T)
        np.testing.assert_allclose(A, A3, atol=1e-13)
        np.testing.assert_allclose(R, R3, atol=1e-13)
        assert A[1:].sum() > 0.1  # the chain reaches something within T
