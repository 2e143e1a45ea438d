"""Can ONE robot meet every r(v)?  An exact decision on the instance's real lengths (no grid).

The integer grids of :mod:`.modelcheck` decide the question exactly only when max r / unit is
small; on the 3.6.1 instances (r up to 2000, arcs of 5-80) the rounded-up grid loses plans and
the rounded-down one cannot refute them.  For a single robot the timing has no freedom worth a
grid, and this search works on the lengths themselves.

**Facts** (m >= 2 constrained vertices; with m <= 1 a robot standing still is a plan).

1. *Waiting never helps one robot.*  Take any plan (one periodic timed walk, Definition 3.2.1)
   and drop every hold: the robot follows the same vertex sequence back to back.  The gap between
   two consecutive visits of v becomes the travel time between them, which is at most the
   original departure-to-arrival time (that included the same arcs plus the holds in between),
   so no latency grows.  The same holds for turning back inside an edge (it only adds time).
2. *Only shortest edges are needed.*  An edge u -> v longer than d(u, v) is replaced by a
   shortest path: every later visit comes earlier by the same amount, and the path adds visits.
   So the moves are the instance's edges with L(u, v) = d(u, v), i.e. plans are vertex sequences
   along them (TimedWalk then expands each move to a shortest path of the same length; a tie may
   pass extra vertices, which only shortens gaps).
3. *Ages.*  State = (vertex u, ages a(w) = time since the last visit of each constrained w).  A
   move along (u, x) of length l is allowed iff a(w) + l <= r(w) for every w (for w = x that is
   the gap ending at the arrival; for the others the gap still open), then a(x) = 0.  A plan
   exists iff some infinite run exists: an infinite run keeps every age <= r, so it visits every
   w infinitely often with gaps <= r(w); conversely a periodic plan is an infinite run.
4. *One start suffices.*  Every plan visits the most constrained vertex c; shift time so the
   robot arrives at c at time 0.  Its true ages there are >= 0, and ages are monotone (from
   componentwise smaller ages the same moves are allowed and keep them smaller), so the run from
   (c, all ages 0) along the same moves is infinite too.  No infinite run from it refutes every
   one-robot plan.
5. *Lassos are plans.*  If the search reaches (u, a') with a' <= a for a state (u, a) on its
   current path, the stretch between them can be repeated forever (monotonicity).  Every
   constrained w is visited in that stretch (else a'(w) = a(w) + its length > a(w)), so after one
   repetition the ages depend only on the stretch: the stretch as a closed walk, no holds, is a
   feasible periodic plan.  Its latency is still checked by the exact evaluator.
6. *Dead states.*  A state whose successors are all dead (popped, or dominated by a popped state
   at the same vertex: componentwise no smaller ages) has no infinite run, by induction on the pop
   order; the same holds for every state at its vertex with ages at least as large.  Lookahead
   prunes are necessary conditions (and the pair bound of :mod:`.cheap_bounds`, checked first): every
   w needs a(w) + d(u, w) <= r(w), and for every pair the next visits of w1, w2 in one of the two
   orders fit their slacks.
7. *Finite.*  Every age is a sum of arc lengths of a walk of at most r / (shortest arc) arcs, so
   there are finitely many states, and any infinite path repeats a state: the search ends.

8. *Fewer constraints are a relaxation.*  A plan for r is a plan for r with some vertices made
   unconstrained, so "infeasible" on any subset of the constrained vertices refutes the whole;
   the search first tries the few tightest ones, whose state space is far smaller.

Arithmetic: with an exact unit (:func:`~.grids.exact_unit`, e.g. integer data, and max r below
1e12 units) ages are integers in that unit, so the answer is exact.  Otherwise floats, with the
constraints relaxed by the evaluator's tolerance (1e-9 relative, as ``exact.feasible``): an
"infeasible" then also excludes plans within that tolerance, and a "feasible" plan passes the
same check.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..instance.model import Instance
from .cheap_bounds import pair_bound
from .grids import exact_unit
from .walks import TimedWalk, latency

TOL = 1e-9


@dataclass
class SingleResult:
    status: str  # feasible, infeasible, unknown (time or state limit)
    walk: TimedWalk | None
    states: int
    runtime_s: float


class _Buffer:
    """A growing stack of age vectors with a vectorised 'some row <= x' test."""

    def __init__(self, m: int, dtype) -> None:
        self.a = np.empty((8, m), dtype=dtype)
        self.k = 0

    def add(self, x: np.ndarray) -> None:
        if self.k == len(self.a):
            self.a = np.concatenate([self.a, np.empty_like(self.a)])
        self.a[self.k] = x
        self.k += 1

    def any_below(self, x: np.ndarray, eps) -> bool:
        return self.k > 0 and bool(np.any(np.all(self.a[:self.k] <= x + eps, axis=1)))


def single_robot(inst: Instance, *, time_limit: float | None = 10.0, max_states: int = 2_000_000,
                 unit: float | None = None, r: np.ndarray | None = None) -> SingleResult:
    """Decide whether one robot can keep L(W, v) <= r(v) for all v (module docstring: the proof).

    ``r``: constraints to use instead of ``inst.r`` (inf: unconstrained), e.g. one part of a
    partition; ``unit`` must then divide them too (the instance's exact unit does).  The search
    runs on the k tightest constraints for k = 3, 4, ..., m (fact 8), a quarter of the remaining
    time each until the last; the first "infeasible" is the answer, a plan for k that meets all m
    constraints (exact evaluator) ends it too, and after an "unknown" it goes straight to all m.
    """
    t0 = time.perf_counter()
    D = inst.distance
    r = inst.r if r is None else np.asarray(r, dtype=float)
    cons = [v for v in range(inst.n) if np.isfinite(r[v])]
    m = len(cons)
    if m <= 1:
        return SingleResult("feasible", TimedWalk([cons[0] if cons else 0]), 0, time.perf_counter() - t0)
    if not np.isfinite(D[np.ix_(cons, cons)]).all() or pair_bound(D, r) > 1:  # the pair bound's proof
        return SingleResult("infeasible", None, 0, time.perf_counter() - t0)
    if unit is None:
        unit = exact_unit(inst) if r is inst.r else None
    if unit is not None and float(r[cons].max()) / unit > 1e12:  # int64 ages would overflow: floats
        unit = None
    tight = sorted(cons, key=lambda v: r[v])
    states = 0
    k = min(3, m)
    while True:
        left = None if time_limit is None else time_limit - (time.perf_counter() - t0)
        if left is not None and left <= 0:
            return SingleResult("unknown", None, states, time.perf_counter() - t0)
        rk = np.where(np.isin(np.arange(inst.n), tight[:k]), r, np.inf)
        res = _search(inst, rk, unit, None if left is None else (left if k == m else 0.25 * left),
                      max_states - states)
        states += res.states
        if res.status == "infeasible" or k == m:
            return SingleResult(res.status, res.walk, states, time.perf_counter() - t0)
        if res.walk is not None:  # the plan for the k tightest may already serve them all
            lat = latency(inst, [res.walk])
            if bool(np.all(lat[cons] <= r[cons] + TOL * np.maximum(1.0, r[cons]))):
                return SingleResult("feasible", res.walk, states, time.perf_counter() - t0)
        k = m if res.status == "unknown" else k + 1


def _search(inst: Instance, r: np.ndarray, unit: float | None, time_limit: float | None,
            max_states: int) -> SingleResult:
    """The search of facts 3-7 for the constraints ``r`` (at least 2 of them, pair bound 1)."""
    t0 = time.perf_counter()
    L, D = inst.length_matrix, inst.distance
    n = inst.n
    cons = [v for v in range(n) if np.isfinite(r[v])]
    m = len(cons)
    where = {v: k for k, v in enumerate(cons)}
    if unit is not None:  # exact integer arithmetic in the unit
        def conv(x):
            return np.where(np.isfinite(x), np.round(np.where(np.isfinite(x), x, 0) / unit), -1).astype(np.int64)

        Lq, Dq, rr = conv(L), conv(D), conv(r[cons])
        eps = 0
        slack_r = rr
    else:
        Lq, Dq, rr = np.where(np.isfinite(L), L, -1.0), D, r[cons].astype(float)
        eps = TOL * max(1.0, float(rr.max()))
        slack_r = rr + TOL * np.maximum(1.0, rr)
    Dc = Dq[:, cons]  # Dc[u, k] = d(u, cons[k])
    DD = Dq[np.ix_(cons, cons)]
    arcs = [[(x, Lq[u, x]) for x in range(n)
             if x != u and np.isfinite(L[u, x]) and L[u, x] <= D[u, x] * (1 + TOL) + TOL] for u in range(n)]

    def successors(u: int, a: np.ndarray) -> list[tuple[int, np.ndarray]]:
        out = []
        for x, length in arcs[u]:
            b = a + length
            if np.any(b > slack_r):
                continue
            k = where.get(x)
            if k is not None:
                b[k] = 0
            s = slack_r - b
            d = Dc[x]
            if np.any(d > s):
                continue
            first = (d[:, None] <= s[:, None]) & (d[:, None] + DD <= s[None, :])  # w1 then w2
            if not (first | first.T).all():
                continue
            out.append((x, b, float(np.min(s - d))))
        out.sort(key=lambda t: -t[2])  # most slack left first: a lasso is found sooner
        return [(x, b) for x, b, _ in out]

    dtype = Lq.dtype
    dead = [_Buffer(m, dtype) for _ in range(n)]
    on_path: list[list[tuple[np.ndarray, int]]] = [[] for _ in range(n)]
    c0 = cons[int(np.argmin(rr))]
    a0 = np.zeros(m, dtype=dtype)
    path: list[int] = [c0]
    ages: list[np.ndarray] = [a0]
    on_path[c0].append((a0, 0))
    stack = [iter(successors(c0, a0))]
    states = 1
    while stack:
        if states % 512 == 0 and time_limit is not None and time.perf_counter() - t0 > time_limit:
            return SingleResult("unknown", None, states, time.perf_counter() - t0)
        if states > max_states:
            return SingleResult("unknown", None, states, time.perf_counter() - t0)
        item = next(stack[-1], None)
        if item is None:
            u = path.pop()
            a = ages.pop()
            stack.pop()
            on_path[u].pop()
            dead[u].add(a)
            continue
        x, b = item
        for c, depth in on_path[x]:
            if np.all(b <= c + eps):
                return SingleResult("feasible", TimedWalk(path[depth:]), states, time.perf_counter() - t0)
        if dead[x].any_below(b, eps):
            continue
        states += 1
        path.append(x)
        ages.append(b)
        on_path[x].append((b, len(path) - 1))
        stack.append(iter(successors(x, b)))
    return SingleResult("infeasible", None, states, time.perf_counter() - t0)


def two_robot_partition(inst: Instance, *, time_limit: float | None = 5.0,
                        unit: float | None = None) -> list[TimedWalk] | None:
    """Two robots, each alone on one part of a 2-partition of the constrained vertices, or None.

    Every partition is tried (skipping parts that contain a pair of the pair bound or a part
    proven infeasible), each part by :func:`single_robot` with the other part unconstrained (the
    robot may still pass there).  The plan side only: waiting and sharing matter with two robots,
    so failing here proves nothing.  The caller checks the plan with the exact evaluator.
    """
    t0 = time.perf_counter()
    r = inst.r
    cons = [v for v in range(inst.n) if np.isfinite(r[v])]
    if len(cons) < 2:
        return None
    if unit is None:
        unit = exact_unit(inst)
    known: dict[frozenset, TimedWalk | None] = {}
    D = inst.distance
    # parts no robot can serve alone: the pairs of the pair bound, then parts the search refuted
    bad: list[frozenset] = [frozenset((u, v)) for u in cons for v in cons
                            if u < v and D[u, v] + D[v, u] > min(r[u], r[v]) + 1e-9]

    def restricted(part: frozenset) -> np.ndarray:
        return np.where(np.isin(np.arange(inst.n), list(part)), r, np.inf)

    def solve(part: frozenset) -> TimedWalk | None:
        if part in known:
            return known[part]
        rp = restricted(part)
        left = None if time_limit is None else time_limit - (time.perf_counter() - t0)
        if left is not None and left <= 0:
            return None
        res = single_robot(inst, r=rp, unit=unit, time_limit=None if left is None else min(left, 1.0))
        if res.status == "infeasible":
            bad.append(part)
        known[part] = res.walk if res.status == "feasible" else None
        return known[part]

    head, rest = cons[0], cons[1:]
    for mask in range(2 ** len(rest) - 1):  # the last mask would leave the second part empty
        if time_limit is not None and time.perf_counter() - t0 > time_limit:
            return None
        a = frozenset([head] + [v for k, v in enumerate(rest) if mask >> k & 1])
        b = frozenset(cons) - a
        if any(x <= a or x <= b for x in bad):
            continue
        wa = solve(a)
        if wa is None:
            continue
        wb = solve(b)
        if wb is not None:
            return [wa, wb]
    return None
