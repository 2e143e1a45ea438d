"""An explicit-state model checker for "can R robots meet every r(v)?" on an integer grid.

State: the robots' positions (a vertex, or k steps before the head of an arc; sorted, robots are
interchangeable) and per constrained vertex a counter, the steps since some robot was last
there.  Per step every robot waits, starts an arc, or advances; a counter resets where a robot
arrives or stays and may never exceed r(v).  R robots can meet the constraints on the grid iff an
infinite run exists.  Counters are monotone (smaller counters stay smaller under the same moves),
so a run that reaches the positions of a state on the current search path with counters
componentwise no larger can repeat that stretch forever: a *lasso*, which is a periodic plan
(:func:`lasso_walks`).  States from which the search found no lasso are dead, and so is every
state with the same positions and counters at least as large (a dominance check on the dead set).

On the instance's own unit (every length and r(v) an integer multiple, see
:func:`~persmon_planner.latency.bounds.exact_unit`) this decides the problem exactly for *all*
plans (integer-time schedules suffice for integer data: digitization, as in the test oracle).
On an upper grid (:func:`~persmon_planner.latency.timegrid.make_grid`) a lasso is a plan of the
instance; on a lower grid a "no" is a proof for the instance.  Cost: up to (positions^R / R!)
times the counter combinations, so it is for small instances (or coarse grids).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

from .timegrid import Grid
from .walks import TimedWalk


@dataclass
class Result:
    status: str  # feasible, infeasible, unknown (time or state limit)
    walks: list[TimedWalk] | None
    states: int
    runtime_s: float


class _Space:
    def __init__(self, grid: Grid) -> None:
        n = grid.n
        self.n = n
        pos: list[tuple] = [("v", v) for v in range(n)]
        code: dict[tuple, int] = {p: k for k, p in enumerate(pos)}
        for u, v, s in grid.arcs():
            if u == v:
                continue
            for k in range(1, s):
                code[("e", u, v, k)] = len(pos)
                pos.append(("e", u, v, k))
        self.pos = pos
        self.succ: list[list[int]] = []
        for p in pos:
            if p[0] == "v":
                u = p[1]
                out = [u]
                for a, b, s in grid.arcs():
                    if a == u and b != u:
                        out.append(b if s == 1 else code[("e", u, b, s - 1)])
            else:
                _, u, v, k = p
                out = [v if k == 1 else code[("e", u, v, k - 1)]]
            self.succ.append(out)
        self.cons = [v for v in range(n) if grid.r[v] >= 0]
        self.where = {v: k for k, v in enumerate(self.cons)}
        self.r = tuple(int(grid.r[v]) for v in self.cons)


def check(grid: Grid, robots: int, *, time_limit: float | None = None, max_states: int = 3_000_000,
          extract: bool = True) -> Result:
    """Decide whether ``robots`` robots keep every counter <= r on ``grid`` (see the module)."""
    t0 = time.perf_counter()
    sp = _Space(grid)
    n, cons, where, rr = sp.n, sp.cons, sp.where, sp.r
    m = len(cons)
    if m == 0:
        return Result("feasible", [TimedWalk([0]) for _ in range(robots)] if extract else None, 0, 0.0)
    succ = sp.succ

    def step(state: tuple) -> list[tuple]:
        ps, cs = state
        out = {}
        for nxt in itertools.product(*(succ[p] for p in ps)):
            occ = [False] * m
            for q in nxt:
                if q < n:
                    k = where.get(q)
                    if k is not None:
                        occ[k] = True
            nc = []
            for k in range(m):  # the gap ending now is cs + 1 steps, whether or not v is occupied
                c1 = cs[k] + 1
                if c1 > rr[k]:
                    break
                nc.append(0 if occ[k] else c1)
            else:
                order = sorted(range(len(nxt)), key=nxt.__getitem__)
                key = (tuple(nxt[j] for j in order), tuple(nc))
                if key not in out:
                    out[key] = (tuple(order), nxt)
        # most slack first: a lasso is found sooner
        return sorted(out.items(), key=lambda kv: max((c / max(1, r) for c, r in zip(kv[0][1], rr)), default=0))

    dead: dict[tuple, list[tuple]] = {}

    def is_dead(state: tuple) -> bool:
        for c in dead.get(state[0], ()):
            if all(a <= b for a, b in zip(c, state[1])):
                return True
        return False

    states = 0
    on_stack: dict[tuple, list[tuple[tuple, int]]] = {}  # positions -> [(counters, depth)]
    starts = sorted(itertools.combinations_with_replacement(range(n), robots),
                    key=lambda s: -len(set(s) & set(cons)))
    for start in starts:
        s0 = (tuple(start), (0,) * m)
        if is_dead(s0):
            continue
        path: list[tuple] = [s0]
        moves: list[tuple] = []
        stack = [iter(step(s0))]
        on_stack.setdefault(s0[0], []).append((s0[1], 0))
        while stack:
            states += 1
            if states % 2048 == 0 and time_limit is not None and time.perf_counter() - t0 > time_limit:
                return Result("unknown", None, states, time.perf_counter() - t0)
            if states > max_states:
                return Result("unknown", None, states, time.perf_counter() - t0)
            item = next(stack[-1], None)
            if item is None:
                node = path.pop()
                stack.pop()
                if moves:
                    moves.pop()
                lst = on_stack[node[0]]
                lst.pop()
                if not lst:
                    del on_stack[node[0]]
                dead.setdefault(node[0], []).append(node[1])
                continue
            nxt, how = item
            for c, depth in on_stack.get(nxt[0], ()):
                if all(a <= b for a, b in zip(nxt[1], c)):
                    walks = _lasso(sp, grid, path[depth:], moves[depth:] + [how]) if extract else None
                    return Result("feasible", walks, states, time.perf_counter() - t0)
            if is_dead(nxt):
                continue
            path.append(nxt)
            moves.append(how)
            on_stack.setdefault(nxt[0], []).append((nxt[1], len(path) - 1))
            stack.append(iter(step(nxt)))
    return Result("infeasible", None, states, time.perf_counter() - t0)


def _lasso(sp: _Space, grid: Grid, states: list[tuple], moves: list[tuple]) -> list[TimedWalk]:
    """The periodic plan of a lasso: ``states[0]`` -> ... -> (positions of states[0]) by ``moves``.

    Robot identities are followed through the sorting at every step; the cycle permutes them, so
    a robot's own walk is the cycle repeated (its orbit length) times, and robots in one orbit
    share that walk, one cycle length apart.
    """
    R = len(states[0][0])
    L = len(moves)
    # ident[j] = which robot (by its slot at the start) sits in sorted slot j now
    ident = list(range(R))
    traj: list[list[int]] = [[states[0][0][j]] for j in range(R)]
    for order, nxt in moves:
        # slot j of the current sorted state moves to nxt[j]; new sorted slot i holds nxt[order[i]]
        new_ident = [ident[order[i]] for i in range(R)]
        for i in range(R):
            traj[new_ident[i]].append(nxt[order[i]])
        ident = new_ident
    # after the cycle, slot i holds robot ident[i]; robot ident[i] continues as slot i's start robot
    perm = {ident[i]: i for i in range(R)}  # robot -> the start slot whose trajectory it takes next
    walks: list[TimedWalk] = []
    seen: set[int] = set()
    q = grid.q
    for r0 in range(R):
        if r0 in seen:
            continue
        orbit = [r0]
        while perm[orbit[-1]] != r0:
            orbit.append(perm[orbit[-1]])
        seen.update(orbit)
        seq: list[int] = []
        for rb in orbit:
            seq += traj[rb][:-1]
        # seq: positions at steps 0 .. len(orbit) * L - 1 of robot r0 (then it repeats)
        w = _positions_to_walk(sp, grid, seq)
        T = len(seq) * q
        for k in range(len(orbit)):
            # robot orbit[k] is k cycles ahead of... it starts where r0 is after k cycles
            walks.append(_shift(w, k * L, q, T))
    return walks


def _positions_to_walk(sp: _Space, grid: Grid, seq: list[int]) -> tuple[list[int], list[float], float]:
    """(vertices, holds, real time of the first arrival) of a periodic sequence of grid positions.

    An arc of s steps takes real[u, v] <= s q: the robot arrives early and holds the rest.
    """
    n = sp.n
    N = len(seq)
    arrivals = [k for k in range(N) if seq[k] < n and seq[k - 1] != seq[k]]
    if not arrivals:
        return [seq[0] if seq[0] < n else 0], [0.0], 0.0
    k0 = arrivals[0]
    verts: list[int] = []
    holds: list[float] = []
    arrive0 = 0.0
    for j in range(N):
        k = (k0 + j) % N
        p, prev = seq[k], seq[k - 1]
        if p < n and prev != p:
            u = sp.pos[prev][1]  # the arc's tail: a vertex, or ("e", u, v, k)
            early = int(grid.steps[u, p]) * grid.q - float(grid.real[u, p])
            if j == 0:
                arrive0 = k0 * grid.q - early
            verts.append(p)
            holds.append(early)
        elif p < n:
            holds[-1] += grid.q
    return verts, holds, arrive0


def _shift(w: tuple[list[int], list[float], float], ahead: int, q: float, T: float) -> TimedWalk:
    verts, holds, arrive0 = w
    if len(verts) == 1:
        return TimedWalk([verts[0]])
    return TimedWalk(list(verts), [max(0.0, h) for h in holds], phase=float((ahead * q - arrive0) % T))


def min_robots(grid: Grid, lo: int, hi: int, *, time_limit: float | None = None,
               max_states: int = 3_000_000) -> tuple[int, int, list[TimedWalk] | None]:
    """(proven lower bound, robots of the best plan found or hi + 1, its walks) for R in [lo, hi]."""
    t0 = time.perf_counter()
    lb, best, walks = lo, hi + 1, None
    for R in range(lo, hi + 1):
        left = None if time_limit is None else time_limit - (time.perf_counter() - t0)
        if left is not None and left <= 0:
            break
        res = check(grid, R, time_limit=left, max_states=max_states)
        if res.status == "feasible":
            return lb, R, res.walks
        if res.status == "infeasible":
            lb = R + 1
        else:
            break
    return lb, best, walks
