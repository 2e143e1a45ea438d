"""Integer-time models of Problem 3.2.2 on a time-expanded graph, solved as integer programs.

Time is cut into steps of ``q``.  A :class:`Grid` is the instance in steps: an arc ``u -> v``
takes ``steps[u, v] >= 1`` steps (its real time is ``real[u, v] <= steps * q`` on the upper grid;
the robot arrives early and waits the rest), and ``r`` is in steps.  Robots are units of integer
flow in the time-expanded graph, node ``(v, t)`` = "a robot is at v at step t"; a robot occupies
``v`` at every step where flow enters ``(v, t)`` (by a wait arc ``(v, t-1) -> (v, t)`` or a
travel arc).  With integer-time schedules the latency of Definition 3.2.1 is the longest
``t' - t`` between consecutive occupied steps, so L(v) <= r(v) iff **every r(v) consecutive
steps contain an occupied one**: a linear covering row on the flow (one row per window, through
prefix sums of the inflow so each row has 2-3 non-zeros).

Two models share this structure:

* :func:`periodic_model`, the cyclic graph of period ``H`` (step ``H - 1`` wraps to 0): its
  integer circulations are exactly the plans whose joint configuration repeats every ``H`` steps.
  The robot count is the flow across the cut at step 0 (an arc spanning k cuts counts k times).
  A flow cycle winding ``m`` times around the period is ``m`` robots on one closed walk of period
  ``m H``, ``H`` apart (:func:`periodic_walks`).
* :func:`horizon_model`, the acyclic graph of ``T`` steps with free starts and ends: a window of
  ``T`` steps of *any* integer-time plan, so its optimum (fewest robots whose flow covers every
  window that fits) is a lower bound on every plan (bounded model checking; see
  :mod:`.exact` for why it holds for real-valued plans of the rounded instance).

Arcs are the closure pairs not dominated in steps (``u -> w -> v`` no longer): passing through
``w`` in no more steps and waiting at ``v`` gives the same timing with extra visits, so dropping
dominated arcs loses no plan.

Solvers: HiGHS through :func:`scipy.optimize.milp` (``backend="highs"``) or OR-Tools CP-SAT
(``backend="cp-sat"``), from the same sparse matrix.  ``bench/README.md`` compares them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .walks import TimedWalk

if TYPE_CHECKING:  # scipy.sparse costs every planner process 0.3 s of start-up; only the integer programs need it
    from scipy import sparse

TOL = 1e-9


@dataclass
class Grid:
    """An instance in integer steps of ``q``: arc steps (0 = no arc), real arc times, r in steps.

    ``r[v] < 0`` marks an unconstrained vertex.
    """

    q: float
    steps: np.ndarray
    real: np.ndarray
    r: np.ndarray

    @property
    def n(self) -> int:
        return len(self.r)

    def arcs(self) -> list[tuple[int, int, int]]:
        """(u, v, steps) of every travel arc, then one wait arc (v, v, 1) per vertex."""
        uu, vv = np.nonzero(self.steps)
        out = [(int(u), int(v), int(self.steps[u, v])) for u, v in zip(uu, vv) if u != v]
        return out + [(v, v, 1) for v in range(self.n)]


def _prune(steps: np.ndarray) -> np.ndarray:
    """Drop arcs u -> v with some w such that steps[u, w] + steps[w, v] <= steps[u, v]."""
    S = np.where(steps > 0, steps, np.iinfo(np.int64).max // 4).astype(np.int64)
    np.fill_diagonal(S, np.iinfo(np.int64).max // 4)
    via = np.min(S[:, :, None] + S[None, :, :], axis=1)  # via[u, v] = min_w S[u, w] + S[w, v]
    keep = (steps > 0) & (S < via)
    np.fill_diagonal(keep, False)
    return np.where(keep, steps, 0)


def make_grid(D: np.ndarray, r: np.ndarray, q: float, *, side: str) -> Grid:
    """The instance with closure ``D`` and constraints ``r`` in steps of ``q``.

    ``side="upper"``: lengths rounded up and r down, so every plan of the grid is a plan of the
    instance (robots wait out the rounding).  ``side="lower"``: lengths down and r up, a
    relaxation (every plan of the instance, with its robots waiting at the end of each shortened
    arc, is a plan of the rounded instance); needs q <= the shortest arc.  With lengths and r
    multiples of q both are the instance itself.
    """
    n = len(r)
    fin = np.isfinite(D) & ~np.eye(n, dtype=bool)
    x = np.where(fin, D / q, 0.0)
    if side == "upper":
        st = np.where(fin, np.ceil(x - TOL), 0)
        rs = np.where(np.isfinite(r), np.floor(r / q + TOL), -1)
    elif side == "lower":
        st = np.where(fin, np.floor(x + TOL), 0)
        if np.any(fin & (st < 1)):
            raise ValueError(f"lower grid: step q = {q:g} exceeds the shortest arc {D[fin].min():g}")
        rs = np.where(np.isfinite(r), np.ceil(r / q - TOL), -1)
    else:
        raise ValueError(f"side: expected 'upper' or 'lower', got {side!r}")
    st = np.maximum(st, np.where(fin, 1, 0)).astype(np.int64)
    return Grid(float(q), _prune(st), np.where(fin, D, np.inf), rs.astype(np.int64))


# --------------------------------------------------------------------------- integer programs
@dataclass
class Program:
    """min c x subject to rl <= A x <= ru, lb <= x <= ub, x integer where ``integer``."""

    c: np.ndarray
    A: sparse.csr_matrix
    rl: np.ndarray
    ru: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    integer: np.ndarray


@dataclass
class Solution:
    status: str  # optimal, feasible, infeasible, unknown
    x: np.ndarray | None
    objective: float
    bound: float  # proven lower bound on the optimum (-inf if none)
    runtime_s: float


class _Rows:
    def __init__(self) -> None:
        self.r: list[int] = []
        self.c: list[int] = []
        self.v: list[float] = []
        self.lo: list[float] = []
        self.hi: list[float] = []

    def add(self, cols: list[int], vals: list[float], lo: float, hi: float) -> None:
        k = len(self.lo)
        self.r += [k] * len(cols)
        self.c += cols
        self.v += vals
        self.lo.append(lo)
        self.hi.append(hi)

    def matrix(self, nvar: int) -> tuple[sparse.csr_matrix, np.ndarray, np.ndarray]:
        from scipy import sparse

        A = sparse.csr_matrix((self.v, (self.r, self.c)), shape=(len(self.lo), nvar))
        return A, np.array(self.lo, dtype=float), np.array(self.hi, dtype=float)


def solve(prog: Program, *, time_limit: float | None = None, backend: str = "highs",
          relax: bool = False, stop_at: float | None = None) -> Solution:
    """Solve ``prog`` (its LP relaxation with ``relax``); ``stop_at``: stop once the objective is
    at most this (a feasibility question)."""
    t0 = time.perf_counter()
    if backend == "cp-sat" and not relax:
        return _solve_cpsat(prog, time_limit, stop_at, t0)
    if backend not in ("highs", "cp-sat"):
        raise ValueError(f"backend: expected 'highs' or 'cp-sat', got {backend!r}")
    from scipy.optimize import Bounds, LinearConstraint, milp

    opts: dict = {"presolve": True}
    if time_limit is not None:
        opts["time_limit"] = max(0.01, float(time_limit))
    integ = np.zeros_like(prog.integer, dtype=int) if relax else prog.integer.astype(int)
    res = milp(prog.c, constraints=LinearConstraint(prog.A, prog.rl, prog.ru), integrality=integ,
               bounds=Bounds(prog.lb, prog.ub), options=opts)
    dt = time.perf_counter() - t0
    if res.status == 2:
        return Solution("infeasible", None, math.inf, math.inf, dt)
    x = None if res.x is None else np.round(res.x) if not relax else res.x
    obj = float(res.fun) if res.x is not None else math.inf
    bound = getattr(res, "mip_dual_bound", None)
    if res.status == 0:
        return Solution("optimal", x, obj, obj if relax or bound is None else float(bound), dt)
    return Solution("feasible" if x is not None else "unknown", x, obj,
                    float(bound) if bound is not None and np.isfinite(bound) else -math.inf, dt)


def _solve_cpsat(prog: Program, time_limit: float | None, stop_at: float | None, t0: float) -> Solution:
    try:
        from ortools.sat.python import cp_model
    except ImportError as exc:
        raise ValueError("backend: 'cp-sat' needs OR-Tools (pip install ortools)") from exc

    m = cp_model.CpModel()
    ub = np.where(np.isfinite(prog.ub), prog.ub, 10**6).astype(int)
    xs = [m.new_int_var(int(prog.lb[k]), int(ub[k]), "") for k in range(len(prog.c))]
    A = prog.A.tocsr()
    for i in range(A.shape[0]):
        lo, hi = A.indptr[i], A.indptr[i + 1]
        expr = sum(int(v) * xs[j] for j, v in zip(A.indices[lo:hi], A.data[lo:hi]))
        rl, ru = prog.rl[i], prog.ru[i]
        if rl == ru:
            m.add(expr == int(rl))
        else:
            if np.isfinite(rl):
                m.add(expr >= int(math.ceil(rl - TOL)))
            if np.isfinite(ru):
                m.add(expr <= int(math.floor(ru + TOL)))
    nz = np.nonzero(prog.c)[0]
    obj = sum(int(prog.c[k]) * xs[k] for k in nz)
    if stop_at is not None:
        m.add(obj <= int(math.floor(stop_at + TOL)))
    else:
        m.minimize(obj)
    s = cp_model.CpSolver()
    if time_limit is not None:
        s.parameters.max_time_in_seconds = max(0.01, float(time_limit))
    s.parameters.num_workers = 2
    st = s.solve(m)
    dt = time.perf_counter() - t0
    if st == cp_model.INFEASIBLE:
        return Solution("infeasible", None, math.inf, math.inf, dt)
    if st in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        x = np.array([s.value(v) for v in xs], dtype=float)
        o = float(prog.c @ x)
        opt = st == cp_model.OPTIMAL and stop_at is None
        return Solution("optimal" if opt else "feasible", x, o, o if opt else float(s.best_objective_bound)
                        if stop_at is None else -math.inf, dt)
    return Solution("unknown", None, math.inf, -math.inf, dt)


# --------------------------------------------------------------------------- the two models
@dataclass
class Layout:
    """Where the variables of a model are: x[a, t] at ``a * steps + t``; prefix sums after."""

    arcs: list[tuple[int, int, int]]
    steps: int
    nx: int


def _cover_rows(rows: _Rows, grid: Grid, inflow: dict[tuple[int, int], list[int]], steps: int,
                base: int, cyclic: bool) -> int:
    """Prefix sums P[v, k] = occupancy of steps < k, and one covering row per window of r steps."""
    col = base
    for v in range(grid.n):
        rv = int(grid.r[v])
        if rv < 0:
            continue
        P = list(range(col, col + steps + 1))
        col += steps + 1
        rows.add([P[0]], [1.0], 0.0, 0.0)
        for k in range(steps):
            cols = inflow.get((v, k), [])
            rows.add([P[k + 1], P[k]] + cols, [1.0, -1.0] + [-1.0] * len(cols), 0.0, 0.0)
        if cyclic:
            if rv >= steps:
                rows.add([P[steps]], [1.0], 1.0, np.inf)
                continue
            for j in range(steps):
                if j + rv <= steps:
                    rows.add([P[j + rv], P[j]], [1.0, -1.0], 1.0, np.inf)
                else:
                    rows.add([P[steps], P[j], P[j + rv - steps]], [1.0, -1.0, 1.0], 1.0, np.inf)
        else:
            for j in range(0, steps - rv + 1):
                rows.add([P[j + rv], P[j]], [1.0, -1.0], 1.0, np.inf)
    return col


def periodic_model(grid: Grid, H: int, *, max_robots: float = np.inf) -> tuple[Program, Layout]:
    """Fewest robots whose joint integer-time plan repeats every ``H`` steps and meets every r."""
    arcs = grid.arcs()
    nx = len(arcs) * H
    rows = _Rows()
    inflow: dict[tuple[int, int], list[int]] = {}
    outflow: dict[tuple[int, int], list[int]] = {}
    c = np.zeros(nx)
    for a, (u, v, s) in enumerate(arcs):
        for t in range(H):
            k = a * H + t
            outflow.setdefault((u, t), []).append(k)
            inflow.setdefault((v, (t + s) % H), []).append(k)
            c[k] = (t + s) // H  # cuts at step 0 crossed: robots
    for v in range(grid.n):
        for t in range(H):
            i, o = inflow.get((v, t), []), outflow.get((v, t), [])
            rows.add(i + o, [1.0] * len(i) + [-1.0] * len(o), 0.0, 0.0)
    nvar = _cover_rows(rows, grid, inflow, H, nx, cyclic=True)
    nzc = np.nonzero(c)[0].tolist()
    if np.isfinite(max_robots):
        rows.add(nzc, c[nzc].tolist(), 1.0, float(max_robots))
    A, rl, ru = rows.matrix(nvar)
    cc = np.zeros(nvar)
    cc[:nx] = c
    integer = np.zeros(nvar, dtype=bool)
    integer[:nx] = True
    ub = np.full(nvar, np.inf)
    ub[:nx] = grid.n if not np.isfinite(max_robots) else max_robots
    return Program(cc, A, rl, ru, np.zeros(nvar), ub, integer), Layout(arcs, H, nx)


def horizon_model(grid: Grid, T: int) -> tuple[Program, Layout]:
    """Fewest robots covering every window of r(v) steps inside a horizon of ``T`` steps.

    Free ends: arcs leaving past step T - 1 are not followed; free starts: a robot may appear at
    ``(v, t)`` for t = 0, or for t below the longest arc into v (it was on that arc at step 0).
    A relaxation of every plan (see :mod:`.exact`), so its optimum is a lower bound on the robots.
    """
    arcs = grid.arcs()
    nx = len(arcs) * T
    rows = _Rows()
    inflow: dict[tuple[int, int], list[int]] = {}
    outflow: dict[tuple[int, int], list[int]] = {}
    for a, (u, v, s) in enumerate(arcs):
        for t in range(T):
            k = a * T + t
            outflow.setdefault((u, t), []).append(k)
            if t + s < T:
                inflow.setdefault((v, t + s), []).append(k)
    col = nx
    start_cols = []
    longest_in = np.ones(grid.n, dtype=int)
    for _u, v, s in arcs:
        longest_in[v] = max(longest_in[v], s)
    for v in range(grid.n):
        for t in range(min(T, int(longest_in[v]))):
            inflow.setdefault((v, t), []).append(col)
            start_cols.append(col)
            col += 1
    for v in range(grid.n):
        for t in range(T):
            i, o = inflow.get((v, t), []), outflow.get((v, t), [])
            rows.add(i + o, [1.0] * len(i) + [-1.0] * len(o), 0.0, 0.0)
    nvar = _cover_rows(rows, grid, inflow, T, col, cyclic=False)
    A, rl, ru = rows.matrix(nvar)
    c = np.zeros(nvar)
    c[start_cols] = 1.0
    integer = np.zeros(nvar, dtype=bool)
    integer[:col] = True
    ub = np.full(nvar, np.inf)
    ub[:col] = grid.n
    return Program(c, A, rl, ru, np.zeros(nvar), ub, integer), Layout(arcs, T, nx)


def periodic_walks(grid: Grid, lay: Layout, x: np.ndarray) -> list[TimedWalk]:
    """Decompose an integer circulation of :func:`periodic_model` into timed walks (real time).

    Each flow cycle is followed from an arrival; waits become holds, and the rounding of an arc
    (``steps * q - real``) is held at its head.  A cycle of duration ``m H`` carries ``m`` robots,
    phases ``H q`` apart.
    """
    H = lay.steps
    flow: dict[tuple[int, int], list[list[int]]] = {}  # node -> [[arc index, remaining]]
    for a, (u, _v, _s) in enumerate(lay.arcs):
        for t in range(H):
            f = int(round(x[a * H + t]))
            if f > 0:
                flow.setdefault((u, t), []).append([a, f])
    walks: list[TimedWalk] = []

    def take(node: tuple[int, int]) -> int:
        lst = flow[node]
        a = lst[-1][0]
        lst[-1][1] -= 1
        if lst[-1][1] == 0:
            lst.pop()
        if not lst:
            del flow[node]
        return a

    while flow:
        node = next(iter(flow))
        path_nodes = [node]
        path_arcs: list[int] = []
        pos = {node: 0}
        while True:
            a = take(path_nodes[-1])
            u, v, s = lay.arcs[a]
            nxt = (v, (path_nodes[-1][1] + s) % H)
            path_arcs.append(a)
            if nxt in pos:  # a cycle: nodes pos[nxt]..end, arcs from pos[nxt]
                k0 = pos[nxt]
                cyc = path_arcs[k0:]
                start_node = path_nodes[k0]
                # put the unused prefix back
                for b, nd in zip(path_arcs[:k0], path_nodes[:k0]):
                    flow.setdefault(nd, []).append([b, 1])
                walks.extend(_cycle_walks(grid, lay, cyc, start_node))
                break
            pos[nxt] = len(path_nodes)
            path_nodes.append(nxt)
    return walks


def _cycle_walks(grid: Grid, lay: Layout, cyc: list[int], start: tuple[int, int]) -> list[TimedWalk]:
    H, q = lay.steps, grid.q
    arcs = [lay.arcs[a] for a in cyc]
    total = sum(s for _, _, s in arcs)
    m = total // H
    travel = [k for k, (u, v, _) in enumerate(arcs) if u != v]
    if not travel:  # a robot standing still
        return [TimedWalk([start[0]]) for _ in range(m)]
    # rotate so the cycle begins with the arrival of its first travel arc
    k0 = travel[0]
    t_abs = start[1] + sum(s for _, _, s in arcs[:k0 + 1])  # step of that arrival
    order = arcs[k0 + 1:] + arcs[:k0 + 1]
    u0, v0, s0 = arcs[k0]
    verts = [v0]
    early0 = s0 * q - float(grid.real[u0, v0])  # the robot reaches v0 this much before step t_abs
    holds = [early0]
    for u, v, s in order[:-1]:
        if u == v:
            holds[-1] += q
        else:
            verts.append(v)
            holds.append(s * q - float(grid.real[u, v]))
    # the last arc of ``order`` is the travel arc back to v0 (its rounding is already in holds[0])
    T = total * q
    arrive0 = t_abs * q - early0  # real time of the early arrival at v0 (holds[0] also has the waits after it)
    holds = [max(0.0, h) for h in holds]
    return [TimedWalk(list(verts), list(holds), phase=float((k * H * q - arrive0) % T)) for k in range(m)]
