"""Per-instance precomputation for the stochastic patrolling objective (thesis chapter 4).

Conventions (chosen here, tested in ``tests/stochastic``):

* Time is continuous, edge lengths are integers >= 1 (stays folded in, as in
  :class:`~persmon_planner.instance.Instance`); a non-integer length is an :class:`InstanceError`.
* Every vertex has a self loop of length exactly 1 meaning "stay one time unit", whether or not
  the instance lists one (a listed self loop's own length is ignored); ``P[i, i]`` is the
  probability of staying.
* A robot *observes* vertex ``j`` only when it **arrives** there (the end of an edge or of a
  one-unit stay).  An event at ``j`` that appears at time ``t`` and lasts ``L`` is detected iff
  some robot arrives at ``j`` at a time in the closed interval ``[t, t + L]``.
* A vertex without an event-duration distribution (``duration=None``) is rejected with an
  :class:`InstanceError` naming it, unless a ``default_duration`` is passed explicitly.

The only duration-dependent quantities the objective needs are the partial expectations
``E[min(L_j, x)]`` at integers ``x`` (they give the weights H_t of Lemma 4.3.2) and
``P(L_j >= x)`` at integers (the adversarial objectives, section 4.8); both are computed here once
per instance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from ..instance.durations import Duration, FixedDuration, InstanceError, PmfDuration, UniformDuration
from ..instance.model import Instance

_INT_TOL = 1e-9


# --------------------------------------------------------------------------- durations
def expected_min(dur: Duration, x: np.ndarray) -> np.ndarray:
    """``E[min(L, x)] = int_0^x P(L > y) dy`` for a duration ``L ~ dur`` (vectorised in ``x >= 0``).

    Exact for fixed, uniform and pmf durations; for any other CDF (e.g. :class:`CallableDuration`)
    the survival function is integrated with the composite Simpson rule, 64 panels per unit.
    """
    x = np.asarray(x, dtype=float)
    if isinstance(dur, FixedDuration):
        return np.minimum(float(dur.value), x)
    if isinstance(dur, PmfDuration):
        v = np.asarray(dur.values, dtype=float)
        p = np.asarray(dur.probs, dtype=float)
        return (p[None, :] * np.minimum(v[None, :], x.reshape(-1, 1))).sum(axis=1).reshape(x.shape)
    if isinstance(dur, UniformDuration):
        a, b = float(dur.low), float(dur.high)
        if b <= a:
            return np.minimum(a, x)
        y = np.clip(x, a, b)
        return np.where(x <= a, x, a + (y - a) - (y - a) ** 2 / (2.0 * (b - a)))
    # generic CDF: cumulative Simpson integral of the survival function on a fine grid
    top = float(np.max(x)) if x.size else 0.0
    units = max(1, int(np.ceil(top)))
    panels = 64 * units
    grid = np.linspace(0.0, units, 2 * panels + 1)
    surv = 1.0 - np.asarray(dur.cdf(grid), dtype=float)
    h = grid[1] - grid[0]
    blocks = h / 3.0 * (surv[0:-1:2] + 4.0 * surv[1::2] + surv[2::2])
    cum = np.concatenate([[0.0], np.cumsum(blocks)])
    return np.interp(x, grid[::2], cum)


def prob_at_least(dur: Duration, x: np.ndarray) -> np.ndarray:
    """``P(L >= x)`` (closed: an arrival exactly at ``t + L`` detects).  Exact for atoms of fixed/pmf."""
    x = np.asarray(x, dtype=float)
    if isinstance(dur, FixedDuration):
        return (float(dur.value) >= x - _INT_TOL).astype(float)
    if isinstance(dur, PmfDuration):
        v = np.asarray(dur.values, dtype=float)
        p = np.asarray(dur.probs, dtype=float)
        return (p[None, :] * (v[None, :] >= x.reshape(-1, 1) - _INT_TOL)).sum(axis=1).reshape(x.shape)
    if isinstance(dur, UniformDuration) and dur.high <= dur.low:
        return (float(dur.high) >= x - _INT_TOL).astype(float)
    # continuous (or treated as such): P(L >= x) = 1 - F(x-)
    return 1.0 - np.asarray(dur.cdf(x - 1e-12), dtype=float)


def duration_horizon(dur: Duration) -> int:
    """Integer horizon ``T_j = ceil(L_max)``: no first arrival at time ``>= T_j`` can detect."""
    return max(1, int(np.ceil(float(dur.support_max) - _INT_TOL)))


# --------------------------------------------------------------------------- policies
@dataclass
class MarkovPolicy:
    """One robot's first-order Markov chain (thesis 4.2.1).

    ``vertices`` are positions into the instance; ``matrix`` is row-stochastic over them, its
    diagonal being the probability of staying one time unit.
    """

    vertices: list[int]
    matrix: np.ndarray

    def __post_init__(self) -> None:
        self.vertices = [int(v) for v in self.vertices]
        self.matrix = np.asarray(self.matrix, dtype=float)

    def to_dict(self, inst: Instance | None = None) -> dict[str, Any]:
        ids = [inst.ids[v] for v in self.vertices] if inst is not None else list(self.vertices)
        return {"vertices": ids, "matrix": self.matrix.tolist()}


def policy_from_entry(entry: Any, n: int | None = None, path: str = "agent entry") -> tuple[int, MarkovPolicy]:
    """A robot's agreed state ``{v, vertices, matrix[, switch]}`` (token views, heartbeats) as
    ``(version, policy)``.

    Raises MessageError (a ValueError) naming the field when it is malformed: ``v`` an integer >= 0,
    ``vertices`` distinct positions (< ``n`` if given), ``matrix`` square over them, entries finite
    and >= 0, rows summing to 1 (1e-6, as the plan schema), ``switch`` a finite number if present.
    A message is untrusted input: whatever passes here can be sampled from and evaluated."""
    from persmon_msgs_json import MessageError

    if not isinstance(entry, dict):
        raise MessageError(f"{path}: expected an object, got {type(entry).__name__}")
    v, vs, M = entry.get("v"), entry.get("vertices"), entry.get("matrix")
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise MessageError(f"{path}.v: expected an integer >= 0, got {str(v)[:40]}")
    if (not isinstance(vs, list) or not vs
            or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in vs)):
        raise MessageError(f"{path}.vertices: expected a non-empty list of vertex positions")
    if len(set(vs)) != len(vs) or (n is not None and max(vs) >= n):
        raise MessageError(f"{path}.vertices: positions must be distinct and lie in [0, {n}), got {vs[:20]}")
    k = len(vs)
    if not isinstance(M, list) or len(M) != k or not all(isinstance(row, list) and len(row) == k for row in M):
        raise MessageError(f"{path}.matrix: expected {k} x {k} for {k} vertices")
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for row in M for x in row):
        raise MessageError(f"{path}.matrix: entries must be numbers")
    P = np.asarray(M, dtype=float)
    if not np.isfinite(P).all() or (P < 0).any() or np.abs(P.sum(axis=1) - 1.0).max() > 1e-6:
        raise MessageError(f"{path}.matrix: expected a row-stochastic matrix (finite entries >= 0, rows sum to 1)")
    sw = entry.get("switch", 0.0)
    if isinstance(sw, bool) or not isinstance(sw, (int, float)) or not np.isfinite(sw):
        raise MessageError(f"{path}.switch: expected a finite number, got {str(sw)[:40]}")
    return v, MarkovPolicy(list(vs), P)


def check_team_view(team: Any, n: int, path: str = "payload.team") -> dict[int, dict[str, Any]]:
    """A team view ``{robot id (string): entry}`` checked entry by entry (MessageError naming the field)."""
    from persmon_msgs_json import MessageError

    if not isinstance(team, dict):
        raise MessageError(f"{path}: expected an object, got {type(team).__name__}")
    out = {}
    for rid, e in team.items():
        if isinstance(rid, int) and not isinstance(rid, bool) and 0 <= rid < 10**9:
            pass  # already checked (our own views)
        elif not (isinstance(rid, str) and rid.isascii() and rid.isdigit() and len(rid) < 10):
            raise MessageError(f"{path}: keys must be robot ids, got {str(rid)[:40]!r}")
        policy_from_entry(e, n, f"{path}.{rid}")
        out[int(rid)] = e
    return out


# --------------------------------------------------------------------------- instance data
@dataclass
class StochasticModel:
    """What the chapter-4 objective needs from an instance, computed once (thesis 4.3).

    Attributes: ``n``, integer ``lengths`` (n x n, 0 where no edge, diagonal 1), ``phi``, ``psi``,
    ``durations``, ``T`` (max horizon), ``Hl[l, t, j] = E[min(L_j, t+l)] - E[min(L_j, t)]`` for
    ``l = 0..T`` (lengths above T are capped: they give the same values) and ``t = 0..T-1``, and
    ``surv[t, j] = P(L_j >= t)`` for ``t = 0..2T``.
    """

    inst: Instance
    default_duration: Duration | None = None
    lengths: np.ndarray = field(init=False)
    adjacency: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        inst = self.inst
        n = inst.n
        L = inst.length_matrix.copy()
        np.fill_diagonal(L, np.inf)
        fin = np.isfinite(L)
        if fin.any():
            vals = L[fin]
            bad = np.abs(vals - np.round(vals)) > _INT_TOL
            if bad.any():
                i, j = np.argwhere(fin)[np.argmax(bad)]
                raise InstanceError(
                    f"edges: length of edge {inst.ids[i]!r} -> {inst.ids[j]!r} (stays folded in) is "
                    f"{L[i, j]!r}; chapter 4 needs integer travel times")
        lengths = np.zeros((n, n), dtype=np.int64)
        lengths[fin] = np.round(L[fin]).astype(np.int64)
        np.fill_diagonal(lengths, 1)
        self.lengths = lengths
        self.adjacency = lengths > 0
        durs: list[Duration] = []
        for k, d in enumerate(inst.durations):
            if d is None:
                if self.default_duration is None:
                    raise InstanceError(
                        f"vertices[{k}].duration: vertex {inst.ids[k]!r} has no event-duration distribution; "
                        "the stochastic objective (thesis 4.2) needs one at every vertex")
                d = self.default_duration
            durs.append(d)
        self.durations = durs

    # ----------------------------------------------------------------- basic arrays
    @property
    def n(self) -> int:
        return self.inst.n

    @cached_property
    def phi(self) -> np.ndarray:
        return np.asarray(self.inst.phi, dtype=float)

    @cached_property
    def psi(self) -> np.ndarray:
        return np.asarray(self.inst.psi, dtype=float)

    @cached_property
    def weight(self) -> np.ndarray:
        """``phi_j psi_j``, the reward weight of vertex j in f (eq. 4.2)."""
        return self.phi * self.psi

    @cached_property
    def total_reward(self) -> float:
        """``phi^T psi``: the reward of detecting every event."""
        return float(self.weight.sum())

    @cached_property
    def horizons(self) -> np.ndarray:
        return np.array([duration_horizon(d) for d in self.durations], dtype=np.int64)

    @cached_property
    def T(self) -> int:
        return int(self.horizons.max())

    @cached_property
    def Hl(self) -> np.ndarray:
        """Weights H_t of Lemma 4.3.2 per capped edge length: ``Hl[l, t, j]`` (shape (T+1, T, n))."""
        T = self.T
        x = np.arange(2 * T + 1, dtype=float)
        em = np.stack([expected_min(d, x) for d in self.durations], axis=1)  # (2T+1, n)
        ll = np.arange(T + 1)[:, None]
        tt = np.arange(T)[None, :]
        return em[ll + tt] - em[tt]

    @cached_property
    def surv(self) -> np.ndarray:
        """``surv[x, j] = P(L_j >= x)`` for integer ``x = 0..2T+1`` (shape (2T+2, n))."""
        x = np.arange(2 * self.T + 2, dtype=float)
        return np.stack([prob_at_least(d, x) for d in self.durations], axis=1)

    @cached_property
    def K(self) -> np.ndarray:
        """``K[l, t, x] = min(max(x - t, 0), l)`` for ``l = 0..T+1``, ``t = 0..T-1``, ``x = 0..T+1``.

        ``K / l`` is the probability that a robot ``t`` time units (after reaching the end of an edge
        of length ``l``) from a first arrival detects an event of duration exactly ``x``.
        """
        T = self.T
        ll = np.arange(T + 2)[:, None, None]
        tt = np.arange(T)[None, :, None]
        xx = np.arange(T + 2)[None, None, :]
        return np.minimum(np.maximum(xx - tt, 0), ll).astype(float)

    @cached_property
    def K_by_t(self) -> np.ndarray:
        """:attr:`K` with the ``t`` axis first (``K_by_t[t, l, x]``), contiguous, for batched products."""
        return np.ascontiguousarray(self.K.transpose(1, 0, 2))

    def moments(self, degree: int) -> np.ndarray:
        """``mu[j, u, p] = E[(L_j - u)^p ; u <= L_j < u + 1]`` for ``u = 0..T``, ``p = 0..degree``.

        Exact for fixed, pmf and uniform durations; other CDFs use 256 bins per unit (mass at the
        bin midpoint).  Used to integrate products of per-robot detection curves over the shared
        duration (see :mod:`.objective`).
        """
        cache = self.__dict__.setdefault("_moments", {})
        if degree in cache:
            return cache[degree]
        T = self.T
        mu = np.zeros((self.n, T + 1, degree + 1))
        pp = np.arange(degree + 1)
        for j, d in enumerate(self.durations):
            atoms: tuple[np.ndarray, np.ndarray] | None = None
            if isinstance(d, FixedDuration):
                atoms = (np.array([float(d.value)]), np.array([1.0]))
            elif isinstance(d, PmfDuration):
                atoms = (np.asarray(d.values, dtype=float), np.asarray(d.probs, dtype=float))
            elif isinstance(d, UniformDuration) and d.high <= d.low:
                atoms = (np.array([float(d.high)]), np.array([1.0]))
            if atoms is not None:
                x, w = atoms
                u = np.minimum(np.floor(x + _INT_TOL).astype(int), T)
                s = np.maximum(x - u, 0.0)
                np.add.at(mu[j], (u,), w[:, None] * s[:, None] ** pp[None, :])
            elif isinstance(d, UniformDuration):
                a, b = float(d.low), float(d.high)
                u = np.arange(T + 1, dtype=float)
                lo = np.clip(a, u, u + 1) - u
                hi = np.clip(b, u, u + 1) - u
                mu[j] = (hi[:, None] ** (pp + 1) - lo[:, None] ** (pp + 1)) / ((pp + 1) * (b - a))
            else:
                bins = 256
                edges = np.linspace(0.0, T + 1.0, bins * (T + 1) + 1)
                c = np.asarray(d.cdf(edges), dtype=float)
                mass = np.diff(c)
                mid = 0.5 * (edges[:-1] + edges[1:])
                u = np.minimum(np.floor(mid).astype(int), T)
                np.add.at(mu[j], (u,), mass[:, None] * (mid - u)[:, None] ** pp[None, :])
                mu[j, 0, 0] += float(c[0])  # an atom at L = 0
        cache[degree] = mu
        return mu

    def space(self, vertices: list[int] | tuple[int, ...]) -> RobotSpace:
        """The (cached) chain structure of a robot patrolling ``vertices``."""
        key = tuple(int(v) for v in vertices)
        cache = self.__dict__.setdefault("_spaces", {})
        if key not in cache:
            cache[key] = RobotSpace(self, key)
        return cache[key]


# Up to this many vertices the closed classes come from a dense transitive closure (numpy), above it from
# scipy's strongly connected components: on 10-vertex chains 0.6 -> 0.13 ms a call, profiled (a robot's chain search
# and the centralised ascent with ``patrol`` check thousands of candidate chains).
SMALL_CLOSURE = 64


def closed_classes_dense(support: np.ndarray) -> list[np.ndarray]:
    """Closed communicating classes of the directed graph ``support`` (k x k booleans), ordered by their
    smallest member: ``R`` = reflexive-transitive closure by repeated squaring; ``i`` and ``j`` communicate iff
    ``R[i, j] and R[j, i]``; the class of ``i`` is closed iff everything ``i`` reaches reaches ``i`` back."""
    k = support.shape[0]
    R = (np.asarray(support, dtype=bool) | np.eye(k, dtype=bool)).astype(float)
    for _ in range(max(1, int(np.ceil(np.log2(max(k, 2)))))):
        R2 = (R @ R > 0).astype(float)
        if np.array_equal(R2, R):
            break
        R = R2
    reach = R > 0
    mutual = reach & reach.T
    closed = ~(reach & ~mutual).any(axis=1)
    out: list[np.ndarray] = []
    seen = np.zeros(k, dtype=bool)
    for i in np.nonzero(closed)[0]:
        if not seen[i]:
            members = np.nonzero(mutual[i])[0]
            seen[members] = True
            out.append(members)
    return out


@dataclass
class RobotSpace:
    """The edges available to a robot on its vertex subset: the induced subgraph plus self loops.

    Local indices ``0..k-1`` refer to ``vertices``.  ``src, dst, length`` list the allowed
    transitions sorted by source (each source has at least its self loop).
    """

    model: StochasticModel
    vertices: tuple[int, ...]

    def __post_init__(self) -> None:
        vs = np.asarray(self.vertices, dtype=np.int64)
        if len(vs) == 0:
            raise ValueError("a robot must patrol at least one vertex")
        if len(set(self.vertices)) != len(vs) or vs.min() < 0 or vs.max() >= self.model.n:
            raise ValueError(f"vertices: invalid positions {self.vertices!r}")
        self.vs = vs
        k = len(vs)
        self.k = k
        sub = self.model.lengths[np.ix_(vs, vs)]
        self.mask = sub > 0
        self.edge_lengths = np.where(self.mask, sub, 0)  # l_ij on allowed edges, 0 elsewhere
        src, dst = np.nonzero(self.mask)  # row-major: sorted by source
        self.src, self.dst = src, dst
        self.length = sub[src, dst]
        self.row_start = np.searchsorted(src, np.arange(k))
        T = self.model.T
        self.lcap = np.minimum(self.length, T)  # for Hl: lengths >= T all give the same weights
        self.lcap_k = np.minimum(self.length, T + 1)  # for K: lengths > T+1 give the same values
        self.lcap_surv = np.minimum(self.length, T + 1)  # for surv: lengths > T never detect
        # transitions that can matter for first-passage times below T
        self.short = np.nonzero(self.length <= T - 1)[0]
        self.short_rows, self.short_starts = np.unique(self.src[self.short], return_index=True)
        self.short_indptr = np.searchsorted(self.src[self.short], np.arange(k + 1))
        self.Hl = np.ascontiguousarray(self.model.Hl[:, :, vs])  # (T+1, T, k)
        self.surv = self.model.surv[:, vs]
        self.weight = self.model.weight[vs]
        self.horizon = self.model.horizons[vs]

    def neighbours(self, i: int) -> np.ndarray:
        """Local indices reachable from local ``i`` in one transition (including ``i`` itself)."""
        return np.nonzero(self.mask[i])[0]

    def values(self, P: np.ndarray) -> np.ndarray:
        """The transition probabilities on the allowed edges, in ``src``/``dst`` order."""
        return P[self.src, self.dst]

    def check(self, P: np.ndarray, tol: float = 1e-8) -> None:
        """Raise ValueError unless ``P`` is row-stochastic and supported on allowed edges."""
        P = np.asarray(P, dtype=float)
        if P.shape != (self.k, self.k):
            raise ValueError(f"matrix: expected shape {(self.k, self.k)}, got {P.shape}")
        if not np.all(np.isfinite(P)) or (P < -tol).any():
            raise ValueError("matrix: entries must be finite and >= 0")
        if (np.abs(P.sum(axis=1) - 1.0) > 1e-6).any():
            raise ValueError("matrix: rows must sum to 1")
        off = (np.abs(P) > tol) & ~self.mask
        if off.any():
            a, b = np.argwhere(off)[0]
            ids = self.model.inst.ids
            raise ValueError(f"matrix: transition {ids[self.vs[a]]!r} -> {ids[self.vs[b]]!r} is not an edge")

    def closed_classes(self, P: np.ndarray, tol: float = 0.0) -> list[np.ndarray]:
        """Recurrent (closed communicating) classes of ``P``, as arrays of local indices (cached by support)."""
        support = np.asarray(P) > tol
        key = np.packbits(support).tobytes()
        cache = self.__dict__.setdefault("_classes", {})
        if key not in cache:
            if len(cache) > 4096:
                cache.clear()
            cache[key] = self._closed_classes(support)
        return cache[key]

    def _closed_classes(self, support: np.ndarray) -> list[np.ndarray]:
        if support.shape[0] <= SMALL_CLOSURE:
            return closed_classes_dense(support)
        from scipy.sparse import csr_matrix  # here: its import costs a node's start-up about 0.4 s
        from scipy.sparse.csgraph import connected_components

        A = csr_matrix(support)
        ncomp, lab = connected_components(A, directed=True, connection="strong")
        # a strong component is closed iff no edge leaves it
        r, c = A.nonzero()
        leaving = np.zeros(ncomp, dtype=bool)
        leaving[lab[r][lab[r] != lab[c]]] = True
        return [np.nonzero(lab == cc)[0] for cc in range(ncomp) if not leaving[cc]]
