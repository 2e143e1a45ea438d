"""The expected reward of Markov patrolling policies: F_t, H_t, q(e), f, f2, f3 (thesis 4.2-4.3, 4.8).

Correction to the thesis (Lemma 4.3.2, 4.3.3 and the adversarial S of 4.8.1)
---------------------------------------------------------------------------
The thesis conditions on the edge ``e = (h, i)`` the robot is on when the event appears at ``j``
and then uses ``F_t(i, j)``, the first-passage pmf of eq. 4.4, summed from ``t = 1``.  When
``i == j`` (the robot is on an edge *into* ``j``, including the stay loop ``(j, j)``) that is the
pmf of the first *return* to ``j`` and ignores that the robot reaches ``j`` at the end of the
very edge it is on.  Simulating the problem statement (``tests/stochastic/test_objective_mc.py``)
shows the thesis formula under-estimates detection there; e.g. on the ring of Remark 4.5.3 the
full-ring tour gets ``1/2 - 1/n`` instead of the stated ``1/2``.  We therefore use the
**hitting-time** pmf ``A_t(i, j) = P(first arrival at j, starting just after arriving at i, at time
t)`` with ``A_0(j, j) = 1``: for ``i != j`` it equals the thesis' ``F_t(i, j)``; for ``i == j`` it
is the point mass at 0.  The detection probability of an event at ``j`` seen from edge ``e`` is

    S̄(e, j) = (1 / l_e) * sum_{t=0}^{T-1} A_t(i, j) H_t(l_e, j),
    H_t(l, j) = int_t^{t+l} P(L_j > x) dx = E[min(L_j, t + l)] - E[min(L_j, t)],

which is Lemma 4.3.2's H_t rewritten (integration by parts) plus the missing ``t = 0`` term.  The
same correction applies to the adversarial detection ``P(l_e + tau_ij <= L_j)`` of 4.8.1.

Second correction (eq. 4.1 for m >= 2 robots)
---------------------------------------------
Eq. 4.1 multiplies the robots' *marginal* miss probabilities.  The robots' positions are
independent, but the event's duration ``L_j`` is shared by all of them, so misses are positively
correlated (a short event is likely missed by everyone) and the product over-estimates f.  The
Monte Carlo test shows it (3 robots, uniform durations: thesis product above the simulation by
many standard errors).  We condition on the duration: per robot the detection probability given
``L = x`` is the curve ``D_r(j, x) = sum_e pi_hat(h) P(h, i) sum_t A_t(i, j) min(max(x - t, 0), l_e)``,
piecewise linear in ``x`` with integer knots, so

    P[not observed at j] = E_L[ prod_r (1 - D_r(j, L_j)) ],

a piecewise polynomial of degree m integrated exactly with the moments
``E[(L - u)^p ; u <= L < u + 1]`` (:meth:`StochasticModel.moments`).  For m = 1 this is the
corrected Lemma 4.3.2; for fixed durations it is eq. 4.1.  Observation 4.6.1's modified weights
become a modified duration measure ``prod_{k != r} (1 - D_k(j, L)) g_j(dL)`` (:func:`others_measure`).

Third correction (eqs. 4.15-4.18, f2 and f3, for m >= 2 robots)
----------------------------------------------------------------
The adversary of 4.8 watches the team and strikes at the vertex ``j`` (drawn by psi for f2,
chosen for f3) at the instant that maximises its chance of escaping.  Eq. 4.17 multiplies each
robot's worst case, ``prod_r max_e S_r(e, j)``, with ``S_r`` already averaged over the duration.
For m >= 2 that product over-estimates f2 by 10-30 % and f3 by up to 25 % with uniform or pmf
durations, against a simulated adversary (``tests/stochastic/test_adversary_mc.py``).
The cause is the duration: ``L_j`` is drawn once and is common to every robot (the reason of the
second correction).  Given the joint state the robots' futures are independent, but their misses
are not: ``P[escape | joint state] = E_L[prod_r P(T_r > L)]``, which is ``>=`` the product of the
marginals ``prod_r E_L[P(T_r > L)]`` (Harris: every factor decreases in L), with equality for
fixed durations -- which is why only uniform and pmf durations showed it.  Because of the shared
L the maximum over joint states no longer splits into one maximum per robot either: the state
that is worst for robot 1 against long events need not be its worst together with robot 2's.
Taking the expectation inside the product and the maximum jointly fixes both.

The **state** (discrete time, the model of 4.3): the robots' arrival times are integers, so the
team's future is fixed by what it does at integer instants.  Robot r's state at integer time t,
just after the robots arriving at t have committed to their next edge, is ``(h, i, k)``: it is on
edge ``(h, i)``, which it entered at ``t - k`` (``0 <= k < l_hi``); its future depends only on
``(i, rho = l_hi - k)``: it first reaches ``j`` at ``t + T_r``, ``T_r = rho + tau_ij``
(``tau_jj = 0``).  An event started then (at ``t+``, the instant after the commitments, "as soon
as the robot commits", 4.8.1) is missed iff ``T_r > L`` for every r, i.e. ``T_r > floor(L)``.
Striking at ``t + s``, ``0 < s < 1``, only shortens every ``T_r`` by ``s``, so the instants just
after integer times are the adversary's best (its sup over ``t + s``, ``s -> 0+``; with the closed
detection window an atom of ``L`` at an integer makes this a limit, the value being the same), and
given the edge, ``k = 0`` (``rho = l_e``) is best (``P(T_r > u)`` grows with ``rho``).  Hence

    P[not observed at j] = max over joint states of sum_u p_j(u) prod_r G_r(i_r, rho_r; j, u),
    G_r(i, rho; j, u) = P(rho + tau_ij > u),   p_j(u) = P(u <= L_j < u + 1).

**What the adversary observes**: every robot's position and committed edge (the whole team; a
first-order chain's past adds nothing).  An adversary watching only one robot would face the others
at their time-stationary positions (``q(e)``, uniform on the edge), and its escape would lie between
f's and this one; 4.8 speaks of the patrolling team, and this worst case is the one computed.
The maximum is exact: per vertex the per-robot curves
``G_r`` (one per used edge, on the duration's support) are multiplied robot by robot, keeping only
the curves not dominated pointwise by another (``_pareto``; domination is preserved by the later
products, all factors being >= 0), so the maximum is found without enumerating every joint state.
For one robot this is ``max_e S(e, j)`` (4.15, corrected); for fixed durations it is eq. 4.17.

**Which joint states the adversary can wait for.**  Each robot's chain has one closed class,
and it uses the edges ``e`` with ``q(e) > 0``; the product of the robots' (expanded, Lemma 4.3.4)
chains has period classes: if robot r's chain has period ``d_r`` (:func:`chain_phases`; ``d_r = 1``
as soon as it uses a one-unit stay), the joint states split into ``prod d_r / lcm(d_r)`` closed
classes, and the team stays in the one fixed by its initial phases.  Within that class every joint
state recurs (a.s., infinitely often), so the adversary's sup is a max and it is attained by
waiting.  The default (``starts=None``) takes the max over *all* products of used edges: exact
whenever the periods are pairwise coprime (in particular when at most one chain is periodic), and
otherwise the value under the worst initial phasing -- a guarantee whatever the phases (which on
real robots drift anyway).  With ``starts`` (every robot at a given vertex at time 0)
:func:`adversarial_team_miss` restricts the max to the reachable class; e.g. two robots half a
cycle apart on one deterministic tour are never both at the start of the same edge.

Vectorisation: the recursion of eq. 4.4 runs once per time step over all (i, j) at once, as a
gather over the edge list and a segmented sum per source row.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix

from ..instance.model import Instance
from .model import MarkovPolicy, RobotSpace, StochasticModel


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
    mean_step = (P * np.where(space.mask, space.model.lengths[np.ix_(space.vs, space.vs)], 0)).sum(axis=1)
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

    Eq. 4.4 over all (i, j) at once: ``A_t = offdiag(sum_e P_e e_{src} A_{t - l_e}[dst, :])``; each
    step is one gather of the history rows and one sparse (k x E) product.
    """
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
    Y = (c @ space.model.K.reshape(T + 2, -1)).reshape(space.k, T, T + 2)  # Y[i, t, x]
    # D[j, x] = sum_{t, i} A[t, i, j] Y[i, t, x], as one matrix product
    D = A.reshape(T * space.k, space.k).T @ Y.transpose(1, 0, 2).reshape(T * space.k, T + 2)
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


def adversarial_edge_detection(space: RobotSpace, P: np.ndarray, A: np.ndarray | None = None) -> np.ndarray:
    """``Sbar_adv[e, j] = P(l_e + tau_ij <= L_j)``: the event appears as the robot commits to ``e`` (4.8.1).

    Corrected like :func:`detection_single`: ``tau_jj = 0`` (the robot reaching ``j`` at the end of
    ``e = (h, j)`` detects if ``l_e <= L_j``).  Returns shape (E, k) in ``space.src/dst`` order.
    """
    T = space.model.T
    A = hitting_pmf(space, P, T) if A is None else A
    tt = np.arange(T)[:, None]
    sv = space.surv[tt + space.lcap_surv[None, :]]  # (T, E, k)
    return np.clip(np.einsum("tek,tek->ek", A[:, space.dst, :], sv), 0.0, 1.0)


def adversarial_miss(space: RobotSpace, P: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """``max_e S_r(e, j)`` of eq. 4.15 over the edges the robot actually uses (``q(e) > 0``), local j."""
    pi_hat = time_stationary(space, P)
    used = pi_hat[space.src] * space.values(P) > tol
    det = adversarial_edge_detection(space, P)
    return 1.0 - det[used].min(axis=0)


# --------------------------------------------------------------------------- adversarial team (f2, f3)
def duration_bins(model: StochasticModel) -> np.ndarray:
    """``p[j, u] = P(u <= L_j < u + 1)`` for ``u = 0..T`` (an event lasting L is missed by a robot
    first arriving after an integer time ``T_r`` iff ``T_r > floor(L)``)."""
    return model.moments(0)[..., 0]


def used_edges(space: RobotSpace, P: np.ndarray, tol: float = 1e-12, pi_hat: np.ndarray | None = None) -> np.ndarray:
    """Indices (``space.src/dst`` order) of the edges the robot traverses in steady state (``q(e) > 0``)."""
    pi_hat = time_stationary(space, P) if pi_hat is None else pi_hat
    return np.nonzero(pi_hat[space.src] * space.values(P) > tol)[0]


def escape_curves(space: RobotSpace, P: np.ndarray, dst: np.ndarray, rho: np.ndarray,
                  A: np.ndarray | None = None) -> np.ndarray:
    """``G[s, j, u] = P(rho_s + tau_{dst_s, j} > u)``, ``u = 0..T``: a robot ``rho_s`` time units before
    arriving at local vertex ``dst_s`` has not reached ``j`` within ``u`` (``tau_jj = 0``)."""
    T = space.model.T
    A = hitting_pmf(space, P, T) if A is None else A
    CA = np.concatenate([np.zeros((1, space.k, space.k)), np.cumsum(A, axis=0)])  # CA[t + 1] = P(tau <= t)
    idx = np.arange(T + 1)[None, :] - np.asarray(rho)[:, None] + 1  # (S, T+1); 0 means "tau <= -1"
    idx = np.clip(idx, 0, T)
    G = 1.0 - CA[idx, np.asarray(dst)[:, None], :]  # (S, T+1, k)
    return np.clip(G.transpose(0, 2, 1), 0.0, 1.0)


def _pareto(X: np.ndarray, tol: float = 1e-13) -> np.ndarray:
    """The rows of ``X`` not dominated pointwise by another row (one copy of (near-)equal rows).

    Multiplying every row by the same nonnegative vector keeps a dominated row dominated, so the
    maximum of ``sum(w * later factors)`` is never lost by dropping it.  Skyline sweep: rows by
    decreasing sum, each kept row removes the rows it dominates (cost ~ rows x front size).
    """
    if len(X) <= 1:
        return X
    rest = X[np.argsort(-X.sum(axis=1), kind="stable")]
    keep = []
    while len(rest):
        top = rest[0]
        keep.append(top)
        rest = rest[1:]
        rest = rest[~(rest <= top + tol).all(axis=1)]
    return np.asarray(keep)


def _joint_max(p_u: np.ndarray, cands: Sequence[np.ndarray]) -> float:
    """``max over (c_1..c_m) of sum_u p_u prod_r cands[r][c_r, u]``, exactly (Pareto-pruned products)."""
    W = p_u[None, :]
    for C in sorted(cands, key=len):
        W = _pareto((W[:, None, :] * C[None, :, :]).reshape(-1, len(p_u)))
    return float(W.sum(axis=1).max())


@dataclass
class _AdvRobot:
    space: RobotSpace
    P: np.ndarray
    A: np.ndarray
    edges: np.ndarray  # used edges


def _adv_robot(model: StochasticModel, policy: MarkovPolicy) -> _AdvRobot:
    space = model.space(policy.vertices)
    P = np.asarray(policy.matrix, dtype=float)
    return _AdvRobot(space, P, hitting_pmf(space, P), used_edges(space, P))


def chain_phases(space: RobotSpace, P: np.ndarray, tol: float = 1e-12) -> tuple[int, np.ndarray]:
    """Period ``d`` of the robot's expanded chain (Lemma 4.3.4's unit-step graph) on its closed class, and
    a phase ``phi(v)`` per local vertex (-1 if transient) with ``phi(i) = phi(h) + l_hi (mod d)`` on used edges.

    The robot is at ``h`` only at times ``t`` with ``t = phi(h) + c (mod d)`` for a constant ``c`` fixed by
    where it starts; ``d = 1`` as soon as some used cycle lengths are coprime (e.g. a stay of length 1).
    """
    e = used_edges(space, P, tol)
    src, dst, ln = space.src[e], space.dst[e], space.length[e]
    phase = np.full(space.k, -1, dtype=np.int64)
    root = int(src[0]) if len(src) else 0
    phase[root] = 0
    stack = [root]
    while stack:  # potentials along a spanning tree of the used edges
        h = stack.pop()
        for a in np.nonzero(src == h)[0]:
            i = int(dst[a])
            if phase[i] < 0:
                phase[i] = phase[h] + int(ln[a])
                stack.append(i)
    rec = phase[src] >= 0
    d = 0
    for x in np.abs(phase[src[rec]] + ln[rec] - phase[dst[rec]]):
        d = int(np.gcd(d, int(x)))
    d = max(d, 1)  # a closed class has a cycle, so some non-tree edge gives d > 0
    out = np.where(phase >= 0, phase % d, -1)
    return d, out


def adversarial_team_miss(model: StochasticModel, policies: Sequence[MarkovPolicy],
                          starts: Sequence[int] | None = None, max_phases: int = 4096) -> np.ndarray:
    """Per vertex, the probability that the adversary of 4.8 escapes the team (module docstring, third
    correction): ``max over joint states of sum_u p_j(u) prod_r P(rho_r + tau_r > u)``.

    ``starts=None``: the max over every product of used edges (each robot just committed): exact when
    the chains' periods are pairwise coprime, else the worst initial phasing.  ``starts`` (instance
    positions, every robot arriving there at time 0): the max over the joint states of the closed
    class of the product chain the team is in (at most ``max_phases`` phase offsets, else ValueError).
    """
    if not policies:
        return np.ones(model.n)
    if starts is None:  # robot 0 against the others' Pareto sets: the same maximum, one product per vertex
        first = policies[0]
        return miss_given_others(model.space(first.vertices), np.asarray(first.matrix, dtype=float),
                                 others_escape_sets(model, policies[1:]))
    p = duration_bins(model)
    robots = [_adv_robot(model, pol) for pol in policies]
    miss = np.ones(model.n)
    if len(starts) != len(robots):
        raise ValueError(f"starts: expected {len(robots)} start vertices, got {len(starts)}")
    states = []  # per robot: (phase of each state, curves (S, k, T+1)), d, phase of the start
    for r, (rb, st) in enumerate(zip(robots, starts)):
        d, ph = chain_phases(rb.space, rb.P)
        a0 = {int(v): a for a, v in enumerate(rb.space.vs)}.get(int(st))
        if a0 is None or ph[a0] < 0:
            raise ValueError(f"starts[{r}]: vertex {st} is not in robot {r}'s closed class")
        e = rb.edges
        ln = rb.space.length[e]
        rep = np.repeat(np.arange(len(e)), ln)
        kk = np.arange(len(rep)) - np.repeat(np.cumsum(ln) - ln, ln)  # k = 0..l-1 within each edge
        src, dst = rb.space.src[e][rep], rb.space.dst[e][rep]
        rho = ln[rep] - kk
        sphase = (ph[src] + kk) % d
        states.append((sphase, escape_curves(rb.space, rb.P, dst, rho, rb.A), d, int(ph[a0])))
    lcm = 1
    for _, _, d, _ in states:
        lcm = int(np.lcm(lcm, d))
    if lcm > max_phases:
        raise ValueError(f"starts: {lcm} phase offsets to search (more than max_phases = {max_phases})")
    local = [{int(v): a for a, v in enumerate(r.space.vs)} for r in robots]
    for j in range(model.n):
        supp = p[j] > 0
        best = 0.0
        for t in range(lcm):
            cands = [_pareto(G[sph == (a0 + t) % d][:, loc[j]][:, supp])
                     for (sph, G, d, a0), loc in zip(states, local) if j in loc]
            best = max(best, _joint_max(p[j, supp], cands)) if cands else 1.0
        miss[j] = best
    return np.clip(miss, 0.0, 1.0)


def joint_escape(model: StochasticModel, policies: Sequence[MarkovPolicy],
                 state: Sequence[tuple[int, int]]) -> np.ndarray:
    """``P[escape at j | joint state]`` for every vertex j (length n), robot r being ``rho_r >= 1`` time units
    before arriving at instance position ``i_r`` (``state[r] = (i_r, rho_r)``):
    ``sum_u p_j(u) prod_r P(rho_r + tau_{i_r j} > u)`` (the robots independent given the state, L shared)."""
    if len(state) != len(policies):
        raise ValueError(f"state: expected one (vertex, rho) per robot ({len(policies)}), got {len(state)}")
    p = duration_bins(model)
    prod = np.ones((model.n, model.T + 1))
    for r, (pol, (i, rho)) in enumerate(zip(policies, state)):
        space = model.space(pol.vertices)
        if int(i) not in space.vertices or int(rho) < 1:
            raise ValueError(f"state[{r}]: ({i}, {rho}) is not a position of robot {r} (vertex of its chain, rho >= 1)")
        a = space.vertices.index(int(i))
        G = escape_curves(space, np.asarray(pol.matrix, dtype=float), np.array([a]), np.array([int(rho)]))
        prod[space.vs] *= G[0]
    return np.clip((p * prod).sum(axis=1), 0.0, 1.0)


def others_escape_sets(model: StochasticModel, others: Sequence[MarkovPolicy]) -> np.ndarray:
    """Observation 4.6.1 for f2/f3: ``W[j, c, u]``, the Pareto set (over the other robots' joint states) of
    ``p_j(u) prod_{k != r} P(T_k > u)``, zero-padded to a common size; one robot's team miss at ``j`` is
    then ``max_{e, c} sum_u G_r(e, j, u) W[j, c, u]``."""
    p = duration_bins(model)
    robots = [_adv_robot(model, pol) for pol in others]
    curves = [escape_curves(r.space, r.P, r.space.dst[r.edges], r.space.length[r.edges], r.A) for r in robots]
    local = [{int(v): a for a, v in enumerate(r.space.vs)} for r in robots]
    sets = []
    for j in range(model.n):
        W = p[j][None, :]
        for G, loc in sorted(((G, loc) for G, loc in zip(curves, local) if j in loc), key=lambda x: len(x[0])):
            C = _pareto(G[:, loc[j]])
            W = _pareto((W[:, None, :] * C[None, :, :]).reshape(-1, W.shape[1]))
        sets.append(W)
    K = max(len(W) for W in sets)
    out = np.zeros((model.n, K, model.T + 1))
    for j, W in enumerate(sets):
        out[j, : len(W)] = W
    return out


def miss_given_others(space: RobotSpace, P: np.ndarray, W: np.ndarray, A: np.ndarray | None = None,
                      pi_hat: np.ndarray | None = None) -> np.ndarray:
    """Team adversarial miss at every vertex (length n) with this robot's chain ``P`` and the others'
    :func:`others_escape_sets` ``W``."""
    e = used_edges(space, P, pi_hat=pi_hat)
    G = escape_curves(space, P, space.dst[e], space.length[e], A)  # (E, k, T+1)
    miss = W.sum(axis=2).max(axis=1)  # vertices this robot does not patrol
    inside = np.matmul(G.transpose(1, 0, 2), W[space.vs].transpose(0, 2, 1))  # (k, E, K)
    miss[space.vs] = inside.reshape(space.k, -1).max(axis=1)
    return np.clip(miss, 0.0, 1.0)


# --------------------------------------------------------------------------- team objectives
KINDS = ("random", "adversarial")


def as_model(inst_or_model: Instance | StochasticModel) -> StochasticModel:
    """Accept an Instance (a model is built and cached on it) or a ready StochasticModel."""
    if isinstance(inst_or_model, StochasticModel):
        return inst_or_model
    cached = inst_or_model.__dict__.get("_stochastic_model")
    if cached is None:
        cached = StochasticModel(inst_or_model)
        inst_or_model.__dict__["_stochastic_model"] = cached
    return cached


def robot_miss(model: StochasticModel, policy: MarkovPolicy, kind: str = "random") -> np.ndarray:
    """Length-n miss probabilities of one robot alone (1 at vertices it does not patrol).

    ``kind="random"``: ``sum_e q(e) S(e, j)`` (eq. 4.1 factor); ``"adversarial"``: ``max_e S(e, j)`` (4.15).
    """
    space = model.space(policy.vertices)
    miss = np.ones(model.n)
    if kind == "random":
        miss[space.vs] = 1.0 - detection_single(space, policy.matrix)
    elif kind == "adversarial":
        miss[space.vs] = adversarial_miss(space, policy.matrix)
    else:
        raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
    return miss


def team_miss(model: StochasticModel, policies: Sequence[MarkovPolicy], kind: str = "random") -> np.ndarray:
    """Team miss probability per vertex: random events conditioned on the shared duration (corrected
    eq. 4.1); adversarial: the worst joint state, the duration shared (corrected eq. 4.17,
    :func:`adversarial_team_miss`)."""
    if kind == "random":
        return miss_from_curves(model, robot_curves(model, policies))
    if kind == "adversarial":
        return adversarial_team_miss(model, policies)
    raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")


def team_miss_thesis_product(model: StochasticModel, policies: Sequence[MarkovPolicy]) -> np.ndarray:
    """Eq. 4.17 as printed (``prod_r max_e S_r(e, j)``, with the ``tau_jj`` correction); kept to show the
    third correction in the tests."""
    out = np.ones(model.n)
    for p in policies:
        out *= robot_miss(model, p, "adversarial")
    return out


def expected_reward(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy]) -> float:
    """f of eq. 4.3, corrected: ``sum_j phi_j psi_j (1 - E_L[prod_r (1 - D_r(j, L))])`` (module docstring)."""
    model = as_model(inst)
    return float(model.weight @ (1.0 - team_miss(model, policies, "random")))


def f2(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy]) -> float:
    """Eq. 4.16, corrected: arrival vertex by psi, the instant chosen by an adversary watching the team
    (``sum_j phi_j psi_j (1 - max_state P[escape at j])``, module docstring)."""
    model = as_model(inst)
    return float(model.weight @ (1.0 - team_miss(model, policies, "adversarial")))


def f3(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy]) -> float:
    """Eq. 4.18, corrected: ``min_j phi_j (1 - max_state P[escape at j])`` (vertex and instant adversarial)."""
    model = as_model(inst)
    return float(np.min(model.phi * (1.0 - team_miss(model, policies, "adversarial"))))


def detection_probabilities(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy]) -> np.ndarray:
    """Per-vertex probability (by position) that a random event at j is detected by the team."""
    return 1.0 - team_miss(as_model(inst), policies, "random")


def local_objective(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy],
                    subset: Sequence[int], objective: str = "random") -> float:
    """The objective restricted to vertex positions ``subset`` (Algorithm 6, line 4).

    ``"random"`` and ``"adversarial-time"`` sum ``phi psi P[detected]`` over the subset;
    ``"adversarial-vertex"`` takes the minimum of ``phi P[detected]`` over it.
    """
    model = as_model(inst)
    sub = np.asarray(list(subset), dtype=np.int64)
    if objective == "random":
        return float(model.weight[sub] @ (1.0 - team_miss(model, policies, "random")[sub]))
    miss = team_miss(model, policies, "adversarial")[sub]
    if objective == "adversarial-time":
        return float(model.weight[sub] @ (1.0 - miss))
    if objective == "adversarial-vertex":
        return float(np.min(model.phi[sub] * (1.0 - miss)))
    raise ValueError(f"objective: expected random, adversarial-time or adversarial-vertex, got {objective!r}")


def evaluate(inst: Instance | StochasticModel, policies: Sequence[MarkovPolicy]) -> dict:
    """f, f2, f3, the total reward phi^T psi and per-vertex detection probabilities."""
    model = as_model(inst)
    miss_r = team_miss(model, policies, "random")
    miss_a = team_miss(model, policies, "adversarial")
    return {
        "expected_reward": float(model.weight @ (1.0 - miss_r)),
        "f2": float(model.weight @ (1.0 - miss_a)),
        "f3": float(np.min(model.phi * (1.0 - miss_a))),
        "total_reward": model.total_reward,
        "detection": (1.0 - miss_r).tolist(),
        "detection_adversarial": (1.0 - miss_a).tolist(),
    }
