"""The detection curves of one robot's chain (thesis 4.3-4.4, the random objective's building blocks):
time-stationary distribution, first-passage / hitting pmfs, detection curves, their products over a team.

Part of :mod:`persmon_planner.stochastic.objective` (see its docstring for the method), split out by size.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.sparse import csr_matrix

from ..instance.model import Instance
from .model import MarkovPolicy, RobotSpace, StochasticModel

try:  # the kernel behind scipy's csr @ dense; called directly it skips ~15 us of checks per step
    from scipy.sparse._sparsetools import csr_matvecs as _csr_matvecs
except ImportError:  # pragma: no cover - a scipy without it takes the public path
    _csr_matvecs = None


class ChainError(ValueError):
    """The transition matrix does not have exactly one closed communicating class."""


# --------------------------------------------------------------------------- chain basics
def time_stationary(space: RobotSpace, P: np.ndarray) -> np.ndarray:
    """``pi_hat`` of Lemma 4.3.4: ``pi_hat P = pi_hat`` normalised by eq. 4.9.

    ``pi_hat(i)`` is the long-run rate (per time unit) at which the robot leaves vertex ``i``;
    ``sum_i pi_hat(i) sum_j l_ij P_ij = 1``.  Raises :class:`ChainError` unless ``P`` has a single
    closed class (transient vertices get 0).
    """
    k = space.k
    if len(space.closed_classes(P)) != 1:
        raise ChainError("transition matrix has more than one closed communicating class")
    mean_step = (P * space.edge_lengths).sum(axis=1)
    M = P.T - np.eye(k)
    M[-1, :] = mean_step
    rhs = np.zeros(k)
    rhs[-1] = 1.0
    pi = np.linalg.solve(M, rhs)
    return np.clip(pi, 0.0, None)


def edge_occupancy(space: RobotSpace, P: np.ndarray, pi_hat: np.ndarray | None = None) -> np.ndarray:
    """``q(e) = pi_hat(i) P(i, j) l_e`` of Lemma 4.3.4 on the allowed edges (``space.src/dst`` order)."""
    pi_hat = time_stationary(space, P) if pi_hat is None else pi_hat
    return pi_hat[space.src] * space.values(P) * space.length


def _first_passage(space: RobotSpace, P: np.ndarray, T: int) -> tuple[np.ndarray, np.ndarray]:
    """Hitting pmf ``A`` (T, k, k) and the first-return pmf ``R`` (T, k) of vertex j to itself.

    Eq. 4.4 over all (i, j) at once: ``A_t = offdiag(sum_e P_e e_{src} A_{t - l_e}[dst, :])``.  Each
    step is one call of scipy's csr kernel (the one behind ``csr_matrix @ dense``) on the history
    itself, written into A_t in place: rows ``(s + 1) k + h`` hold ``A_s[h, :]``, rows ``0..k-1``
    are zeros, where a transition not yet possible (``l_e > t``) points.  The per-row sums are
    those of :func:`_first_passage_public` (same edges, same order), so the result is the same to
    the bit; that public path runs if the kernel is missing.
    """
    k = space.k
    s = space.short
    if _csr_matvecs is None or (T + 1) * k * k >= 2 ** 31:
        return _first_passage_public(space, P, T)
    hist = np.zeros(((T + 1) * k, k))
    hist[k:2 * k] = np.eye(k)
    R = np.zeros((T, k))
    if len(s) and T > 1:
        lt = np.arange(T)[:, None] - space.length[s][None, :]  # t - l_e per step t and edge e
        cols = np.where(lt >= 0, (lt + 1) * k, 0) + space.dst[s][None, :]
        cols = cols.astype(np.int32)
        indptr = space.short_indptr.astype(np.int32)
        vals = np.ascontiguousarray(space.values(P)[s], dtype=float)
        flat = hist.reshape(-1)
        rows = hist.shape[0]
        for t in range(1, T):
            out = flat[(t + 1) * k * k:(t + 2) * k * k]  # A_t, zero so far and never read at step t
            _csr_matvecs(k, rows, k, indptr, cols[t], vals, flat, out)
            d = out[::k + 1]  # the diagonal of A_t, a view
            R[t] = d
            d[:] = 0.0
    return hist[k:].reshape(T, k, k), R


def _first_passage_public(space: RobotSpace, P: np.ndarray, T: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_first_passage` through ``csr_matrix @`` (one gather of history rows per step)."""
    k = space.k
    hist = np.zeros((2 * T * k, k))  # rows (T + s) * k + h hold A_s[h, :]; s < 0 is zero padding
    R = np.zeros((T, k))
    hist[T * k:(T + 1) * k] = np.eye(k)
    s = space.short
    if len(s) and T > 1:
        base = (T - space.length[s]) * k + space.dst[s]
        S = csr_matrix((space.values(P)[s], np.arange(len(s)), space.short_indptr), shape=(k, len(s)))
        diag = np.arange(k)
        for t in range(1, T):
            out = S @ np.take(hist, base + t * k, axis=0)
            R[t] = out[diag, diag]
            out[diag, diag] = 0.0
            hist[(T + t) * k:(T + t + 1) * k] = out
    return hist[T * k:].reshape(T, k, k), R


def hitting_pmf(space: RobotSpace, P: np.ndarray, T: int | None = None) -> np.ndarray:
    """``A[t, i, j]``: probability that the first arrival at ``j`` after arriving at ``i`` is at time ``t``.

    ``A[0] = I``; ``A[t, j, j] = 0`` for ``t >= 1``; for ``i != j`` this is eq. 4.4's F_t(i, j).
    """
    return _first_passage(space, P, space.model.T if T is None else T)[0]


def first_passage_pmf(space: RobotSpace, P: np.ndarray, T: int | None = None) -> np.ndarray:
    """Eq. 4.4 exactly: ``F[t, i, j]`` for ``t = 0..T-1`` (``F[0] = 0``; the diagonal is the return time)."""
    A, R = _first_passage(space, P, space.model.T if T is None else T)
    F = A.copy()
    F[0] = 0.0
    k = space.k
    F[:, np.arange(k), np.arange(k)] = R
    return F


# --------------------------------------------------------------------------- detection
def _edge_weights_by_target(space: RobotSpace, w: np.ndarray, lcap: np.ndarray, ncap: int) -> np.ndarray:
    """``c[i, l] = sum of w_e over edges e into i with capped length l`` (shape (k, ncap))."""
    return np.bincount(space.dst * ncap + lcap, weights=w, minlength=space.k * ncap).reshape(space.k, ncap)


def detection_curve(space: RobotSpace, P: np.ndarray, A: np.ndarray | None = None,
                    pi_hat: np.ndarray | None = None) -> np.ndarray:
    """``D[j, x]`` (local j, ``x = 0..T+1``): probability this robot detects an event of duration exactly x at j.

    ``D(j, x) = sum_e pi_hat(h) P(h, i) sum_t A_t(i, j) min(max(x - t, 0), l_e)`` (the robot's
    position on ``e = (h, i)`` is uniform; it first reaches ``j`` at ``k + tau_ij``).  Linear in
    ``x`` between integers.
    """
    T = space.model.T
    pi_hat = time_stationary(space, P) if pi_hat is None else pi_hat
    A = hitting_pmf(space, P, T) if A is None else A
    w = pi_hat[space.src] * space.values(P)
    c = _edge_weights_by_target(space, w, space.lcap_k, T + 2)  # (k, T+2)
    Y = np.matmul(c, space.model.K_by_t)  # Y[t, i, x] = sum_l c[i, l] K[l, t, x]
    # D[j, x] = sum_{t, i} A[t, i, j] Y[t, i, x], as one matrix product
    D = A.reshape(T * space.k, space.k).T @ Y.reshape(T * space.k, T + 2)
    return np.clip(D, 0.0, 1.0)


def _interval_factors(D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """On ``[u, u+1)``: ``1 - D(u + s) = a_u + b_u s`` (shapes (., T+1))."""
    a = 1.0 - D[:, :-1]
    b = -(D[:, 1:] - D[:, :-1])
    return a, b


def _global_curve(model: StochasticModel, space: RobotSpace, D: np.ndarray) -> np.ndarray:
    out = np.zeros((model.n, model.T + 2))
    out[space.vs] = D
    return out


def _poly_product(factors: Sequence[tuple[np.ndarray, np.ndarray]], shape: tuple[int, int]) -> np.ndarray:
    """Coefficients (in s) of ``prod_r (a_r + b_r s)``: shape ``shape + (m+1,)``."""
    coef = np.zeros(shape + (len(factors) + 1,))
    coef[..., 0] = 1.0
    for deg, (a, b) in enumerate(factors, start=1):
        new = coef * a[..., None]
        new[..., 1:deg + 1] += coef[..., :deg] * b[..., None]
        coef = new
    return coef


def robot_curves(model: StochasticModel, policies: Sequence[MarkovPolicy]) -> list[np.ndarray]:
    """Global detection curves ``D_r`` (n, T+2) of each robot (zeros at vertices it does not patrol)."""
    out = []
    for p in policies:
        space = model.space(p.vertices)
        out.append(_global_curve(model, space, detection_curve(space, p.matrix)))
    return out


def miss_from_curves(model: StochasticModel, curves: Sequence[np.ndarray]) -> np.ndarray:
    """``E_L[prod_r (1 - D_r(j, L_j))]`` per vertex (length n), integrated exactly per unit interval."""
    shape = (model.n, model.T + 1)
    coef = _poly_product([_interval_factors(D) for D in curves], shape)
    mu = model.moments(len(curves))
    return np.clip((coef * mu).sum(axis=(1, 2)), 0.0, 1.0)


def others_measure(model: StochasticModel, curves: Sequence[np.ndarray]) -> np.ndarray:
    """Observation 4.6.1 generalised: ``nu[j, u, p] = E[s^p prod_k (1 - D_k(j, u + s)) ; L in [u, u+1)]``, p = 0, 1.

    With ``nu`` fixed, one robot's miss at j is ``sum_u (a_u nu[j,u,0] + b_u nu[j,u,1])``.
    """
    shape = (model.n, model.T + 1)
    coef = _poly_product([_interval_factors(D) for D in curves], shape)
    m = len(curves)
    mu = model.moments(m + 1)
    nu = np.empty(shape + (2,))
    nu[..., 0] = (coef * mu[..., : m + 1]).sum(axis=-1)
    nu[..., 1] = (coef * mu[..., 1 : m + 2]).sum(axis=-1)
    return nu


def miss_given_measure(space: RobotSpace, D: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Local-vertex miss ``sum_u (a_u nu0 + b_u nu1)`` of one robot's curve ``D`` under measure ``nu``."""
    a, b = _interval_factors(D)
    sub = nu[space.vs]
    return np.clip((a * sub[..., 0] + b * sub[..., 1]).sum(axis=1), 0.0, 1.0)


def detection_by_duration(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy]) -> np.ndarray:
    """``P[detected at j | u <= L_j < u + 1]`` for ``u = 0..T`` (shape (n, T+1); NaN where the bin has no mass)."""
    model = as_model(inst)
    curves = robot_curves(model, policies)
    coef = _poly_product([_interval_factors(D) for D in curves], (model.n, model.T + 1))
    mu = model.moments(len(curves))
    mass = mu[..., 0]
    miss = (coef * mu).sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(mass > 1e-15, 1.0 - miss / np.where(mass > 0, mass, 1.0), np.nan)


def detection_single(space: RobotSpace, P: np.ndarray) -> np.ndarray:
    """Per-vertex (local) probability this robot alone detects a random event: ``1 - E_L[1 - D(j, L)]``."""
    D = detection_curve(space, P)
    nu = others_measure(space.model, [])
    return 1.0 - miss_given_measure(space, D, nu)


def detection_lemma432(space: RobotSpace, P: np.ndarray, *, thesis: bool = False) -> np.ndarray:
    """Lemma 4.3.2's form ``sum_e q(e) S̄(e, j)`` with S̄ = ``(1/l_e) sum_t F_t H_t`` (local j).

    Default: corrected (hitting pmf, t from 0) — an independent computation of
    :func:`detection_single` through the H_t weights.  ``thesis=True``: the formula as printed
    (F_t of eq. 4.4 from t = 1), kept to demonstrate the correction in the tests.
    """
    T = space.model.T
    pi_hat = time_stationary(space, P)
    w = pi_hat[space.src] * space.values(P)
    A = first_passage_pmf(space, P, T) if thesis else hitting_pmf(space, P, T)
    c = _edge_weights_by_target(space, w, space.lcap, T + 1)  # (k, T+1)
    Y = (c @ space.Hl.reshape(T + 1, -1)).reshape(space.k, T, space.k)  # Y[i, t, j]
    return np.clip(np.einsum("tij,itj->j", A, Y), 0.0, 1.0)


def as_model(inst_or_model: Instance | StochasticModel) -> StochasticModel:
    """Accept an Instance (a model is built and cached on it) or a ready StochasticModel."""
    if isinstance(inst_or_model, StochasticModel):
        return inst_or_model
    cached = inst_or_model.__dict__.get("_stochastic_model")
    if cached is None:
        cached = StochasticModel(inst_or_model)
        inst_or_model.__dict__["_stochastic_model"] = cached
    return cached
