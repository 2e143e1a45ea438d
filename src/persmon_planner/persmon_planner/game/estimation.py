"""The attacker's view of the patrol: observed walks, the MLE chain, N (eq. 5.5) and var(u_ij).

Conventions (our choices where thesis 5.3.2 is silent, each tested in ``tests/game``):

* A walk is a list of visits ``(vertex, time)``; the robot leaves a vertex the moment it
  arrives (stays are folded into edge lengths, see ``Instance``).
* Observing for T from time ``t0`` counts the transitions ``a -> b`` whose arrival at ``b`` is
  in ``(t0, t0 + T]``; a transition still in progress at ``t0 + T`` is not counted.
* The observation window of a simulated attacker starts at a departure from a vertex drawn
  from the stationary distribution of the (jump) chain: the attacker arrives at a random
  moment of a patrol that has been running for a long time.
* Rows never observed are estimated as uniform over the graph's out-neighbours (the attacker
  sees the graph); in the delta method they count as one observation (``max(n_a, 1)``).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence

import numpy as np

from .payoffs import attacker_payoffs, passage_cdf, sensitivity
from .spec import GameSpec

Visit = tuple[int, float]


# --------------------------------------------------------------------------- chain basics
def stationary(P: np.ndarray) -> np.ndarray:
    """Stationary distribution pi of the jump chain (pi P = pi, sum 1); least squares if reducible."""
    n = P.shape[0]
    A = np.vstack([P.T - np.eye(n), np.ones((1, n))])
    b = np.zeros(n + 1)
    b[-1] = 1.0
    pi, *_ = np.linalg.lstsq(A, b, rcond=None)
    pi = np.clip(pi, 0.0, None)
    return pi / pi.sum()


def mean_transition_time(P: np.ndarray, lengths: np.ndarray) -> float:
    """Mean duration of one transition, pi (P o L) e (thesis 5.3.2)."""
    PL = np.where(P > 0, P * np.where(np.isfinite(lengths), lengths, 0.0), 0.0)
    return float(stationary(P) @ PL.sum(axis=1))


def expected_transitions(P: np.ndarray, lengths: np.ndarray, T: float | np.ndarray) -> np.ndarray:
    """N ~ T / (pi (P o L) e), eq. (5.5): transitions observed in time T."""
    return np.asarray(T, dtype=float) / mean_transition_time(P, lengths)


# --------------------------------------------------------------------------- walks
def simulate_walk(
    P: np.ndarray, lengths: np.ndarray, start: int, t_end: float, rng: np.random.Generator, t0: float = 0.0,
) -> list[Visit]:
    """Visits of a robot following P that leaves ``start`` at ``t0``, up to the first visit after ``t_end``."""
    cum = np.cumsum(P, axis=1)
    v, t = int(start), float(t0)
    out: list[Visit] = [(v, t)]
    while t <= t_end:
        nxt = int(np.searchsorted(cum[v], rng.random() * cum[v, -1], side="right"))
        nxt = min(nxt, P.shape[0] - 1)
        t += lengths[v, nxt]
        v = nxt
        out.append((v, t))
    return out


def simulate_counts(
    P: np.ndarray, lengths: np.ndarray, T: float, samples: int, rng: np.random.Generator,
    start: Sequence[int] | np.ndarray | None = None,
) -> np.ndarray:
    """Transition counts (samples, n, n) of ``samples`` independent walks observed for time T.

    Each walk starts with a departure at time 0 from ``start[k]`` (default: drawn from pi).
    """
    n = P.shape[0]
    cum = np.cumsum(P, axis=1)
    cum[:, -1] = np.inf  # guards against rounding in the last column
    v = rng.choice(n, size=samples, p=stationary(P)) if start is None else np.asarray(start, dtype=int).copy()
    t = np.zeros(samples)
    counts = np.zeros((samples, n, n))
    alive = np.arange(samples)
    while alive.size:
        va = v[alive]
        u = rng.random(alive.size)
        nxt = (cum[va] <= u[:, None]).sum(axis=1)
        t_new = t[alive] + lengths[va, nxt]
        ok = t_new <= T
        np.add.at(counts, (alive[ok], va[ok], nxt[ok]), 1.0)
        v[alive] = nxt
        t[alive] = t_new
        alive = alive[ok]
    return counts


def counts_from_visits(
    visits: Iterable[Visit] | Iterable[int], n: int, *, t_start: float | None = None, t_end: float | None = None,
) -> np.ndarray:
    """Transition counts (n, n) from consecutive visits; with times, only arrivals in (t_start, t_end]."""
    seq = list(visits)
    counts = np.zeros((n, n))
    if not seq:
        return counts
    timed = not isinstance(seq[0], (int, np.integer))
    for a, b in zip(seq[:-1], seq[1:]):
        if timed:
            (va, ta), (vb, tb) = a, b
            if t_start is not None and ta < t_start:
                continue
            if t_end is not None and tb > t_end:
                break
        else:
            va, vb = a, b
        counts[int(va), int(vb)] += 1
    return counts


def mle_chain(counts: np.ndarray, adjacency: np.ndarray) -> np.ndarray:
    """Maximum-likelihood transition matrix(es) from counts (..., n, n); unobserved rows uniform on the graph."""
    counts = np.asarray(counts, dtype=float)
    rows = counts.sum(axis=-1, keepdims=True)
    uniform = adjacency / adjacency.sum(axis=1, keepdims=True)
    return np.where(rows > 0, counts / np.where(rows > 0, rows, 1.0), uniform)


# --------------------------------------------------------------------------- var(u_ij)
def payoff_variance_mc(
    spec: GameSpec, P: np.ndarray, T: float, *, samples: int = 200, rng: np.random.Generator | None = None,
    batch: int = 100,
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance (n, n) of the attacker's plug-in estimate u_ij(P_hat) after observing for T.

    The defender's Monte Carlo of thesis 5.3.2: ``samples`` independent observed walks, each
    turned into an MLE chain and its payoffs (5.1); var is the sample variance (ddof = 1).
    """
    rng = np.random.default_rng() if rng is None else rng
    us = []
    for k in range(0, samples, batch):
        m = min(batch, samples - k)
        Ph = mle_chain(simulate_counts(P, spec.lengths, T, m, rng), spec.adjacency)
        us.append(attacker_payoffs(spec, passage_cdf(Ph, spec.lengths, spec.L)))
    u = np.concatenate(us)
    return u.mean(axis=0), u.var(axis=0, ddof=1)


def _per_row_delta(spec: GameSpec, P: np.ndarray) -> np.ndarray:
    """(a, i, j): sum_b p_ab g_ab^2 - (sum_b p_ab g_ab)^2 with g_ab = d S_ij / d p_ab (one observation of row a)."""
    G = sensitivity(spec, P)  # [a, b, i, j]
    Pw = P[:, :, None, None]
    m1 = (Pw * G).sum(axis=1)
    m2 = (Pw * G * G).sum(axis=1)
    return np.clip(m2 - m1 * m1, 0.0, None)


def _per_row_delta_batch(spec: GameSpec, Ps: np.ndarray, chunk: int = 16) -> np.ndarray:
    """:func:`_per_row_delta` for a batch of chains (B, n, n) -> (B, a, i, j), sensitivities batched."""
    n = spec.n
    a, b = np.nonzero(spec.adjacency)
    m = len(a)
    h = 1e-5
    out = np.empty((Ps.shape[0], n, n, n))
    k = np.arange(m)
    for s in range(0, Ps.shape[0], chunk):
        Pc = Ps[s:s + chunk]
        B = Pc.shape[0]
        batch = np.repeat(Pc[:, None], 2 * m, axis=1)
        batch[:, k, a, b] += h
        batch[:, m + k, a, b] -= h
        C = passage_cdf(batch.reshape(B * 2 * m, n, n), spec.lengths, spec.L).reshape(B, 2 * m, n, n)
        G = np.zeros((B, n, n, n, n))
        G[:, a, b] = -(C[:, :m] - C[:, m:]) / (2 * h)
        Pw = Pc[:, :, :, None, None]
        m1 = (Pw * G).sum(axis=2)
        m2 = (Pw * G * G).sum(axis=2)
        out[s:s + B] = np.clip(m2 - m1 * m1, 0.0, None)
    return out


def payoff_variance_delta(spec: GameSpec, P: np.ndarray, row_counts: np.ndarray) -> np.ndarray:
    """var(u_ij) (n, n) by the delta method with the Fisher information of a Markov chain.

    With n_a observed departures from a, Cov(p_hat_a) = (diag p_a - p_a p_a^T) / n_a (the inverse
    Fisher information of a multinomial row; rows are independent), so with
    g_ab = d S_ij / d p_ab:  var(u_ij) = (phi_j + psi)^2 sum_a [sum_b p_ab g_ab^2 - (sum_b p_ab g_ab)^2] / n_a.
    This is the attacker's version: ``row_counts`` are its observed departures, floored at 1.
    """
    na = np.maximum(np.asarray(row_counts, dtype=float), 1.0)
    v = (_per_row_delta(spec, P) / na[:, None, None]).sum(axis=0)
    return v * (spec.phi[None, :] + spec.psi) ** 2


def defender_variance(spec: GameSpec, P: np.ndarray, T: float | np.ndarray) -> np.ndarray:
    """var(u_ij) as the defender computes it for observation time(s) T, by the delta method.

    Row counts are the expected N(T) pi_a with N from eq. (5.5), so var scales as 1/T (no floor:
    a vertex of tiny pi_a is rarely seen).  Returns (k, n, n) for k values of T, (n, n) for a scalar.
    """
    T = np.asarray(T, dtype=float)
    rows = _per_row_delta(spec, P)
    na = np.maximum(np.outer(expected_transitions(P, spec.lengths, np.atleast_1d(T)), stationary(P)), 1e-12)
    out = np.einsum("aij,ka->kij", rows, 1.0 / na) * (spec.phi[None, None, :] + spec.psi) ** 2
    return out[0] if T.ndim == 0 else out


def progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
