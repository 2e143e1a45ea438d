"""f2 and f3 (thesis 4.8) with several robots against a simulated adversary (issue 15).

The simulation here is written from the problem statement, not from the library's formula.

**State.**  Time is discrete in the model of 4.3: edge lengths are integers, so every arrival
happens at an integer time.  At an integer time ``t``, just after the robots that arrive at ``t``
have committed to their next edge, robot r is on an edge ``(h, i)`` that it will finish at
``t + rho`` (``1 <= rho <= l_hi``).  Its chain is first order, so its future from then on depends
on ``(i, rho)`` only; the team's (joint) state is ``((i_1, rho_1), ..., (i_m, rho_m))``.  The
adversary watches every robot (their positions and committed edges).  It strikes at vertex ``j``
at such an instant (``t+``: striking at ``t + s``, ``0 < s < 1``, only brings every arrival closer)
and the event lasts ``L ~ g_j``, drawn once; it is detected iff some robot *arrives* at ``j`` within
``[t, t + L]``: robot r first arrives at ``j`` at ``t + rho_r + tau`` where ``tau`` is its walk's
first hitting time of ``j`` after arriving at ``i_r`` (0 if ``i_r = j``).

**Adversary.**  :func:`watch_team` walks the team from given start vertices (every robot arriving
there at time 0) in many independent replications and records which joint states occur: the
adversary can only wait for those.  :func:`escape_estimates` estimates, by walking the robots on
from each observed joint state, ``P[escape at j | joint state]`` for every observed state.  The
adversary strikes in the state with the highest estimate (for f3 it also picks ``j``, minimising
``phi_j P[detected]``), and a fresh simulation from that state gives an unbiased estimate of its
escape probability.  Two one-sided checks bracket the library's maximum: the simulated adversary
does no better than the library says (fresh estimate at its chosen state), and the best observed
estimate (biased upwards by the choice) is not below it.
"""

from __future__ import annotations

import numpy as np
import pytest
from stoch_cases import cycle_policy, random_instance, random_policy

from persmon_planner.instance import instance_from_dict
from persmon_planner.stochastic import objective as ob
from persmon_planner.stochastic.model import MarkovPolicy

_POP = np.unpackbits(np.arange(256, dtype=np.uint8)[:, None], axis=1).sum(axis=1)
Z = 4.0  # one-sided bound on every z-score (several hundred comparisons in this file)


# --------------------------------------------------------------------------- the simulation
def _step(P_cum: np.ndarray, cur: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return (rng.random(len(cur))[:, None] >= P_cum[cur]).sum(axis=1)


def _chain(model, pol: MarkovPolicy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vs = np.asarray(pol.vertices)
    cum = np.cumsum(pol.matrix, axis=1)
    cum[:, -1] = 1.0 + 1e-12
    return vs, cum, model.lengths[np.ix_(vs, vs)]


def watch_team(model, pols, starts, rng, replicas: int = 32, horizon: int = 400, burn: int = 40) -> np.ndarray:
    """The joint states ``(i_r, rho_r)`` the team is seen in at integer times ``burn..horizon-1``, walking from
    ``starts``; rows ``[i_1, rho_1, ..., i_m, rho_m]``.

    Each robot walks in ``replicas`` independent replications.  The robots are independent, so at time ``t``
    the team can be in any combination of states the robots are seen in at that same ``t`` (in any
    replications): the union of these products over ``t`` is what an adversary watching one team for long
    enough sees (the same ``t`` for every robot keeps the phases of periodic chains; see the ring tests).
    """
    times = np.arange(burn, horizon)
    codes, present = [], []
    for pol, s in zip(pols, starts):
        vs, cum, lens = _chain(model, pol)
        cur = np.full(replicas, list(vs).index(s))
        t = np.zeros(replicas, dtype=np.int64)
        arr_t, arr_v = [t.copy()], [cur.copy()]
        while t.min() < horizon:
            nxt = _step(cum, cur, rng)
            t = t + lens[cur, nxt]
            cur = nxt
            arr_t.append(t.copy())
            arr_v.append(cur.copy())
        A_t, A_v = np.stack(arr_t, axis=1), np.stack(arr_v, axis=1)  # (replicas, arrivals)
        # the edge under way at t ends at the first arrival after t
        idx = (A_t[:, None, :] <= times[None, :, None]).sum(axis=2)  # (replicas, times)
        i = vs[np.take_along_axis(A_v, idx, axis=1)]
        rho = np.take_along_axis(A_t, idx, axis=1) - times[None, :]
        uniq, inv = np.unique(np.stack([i.ravel(), rho.ravel()], axis=1), axis=0, return_inverse=True)
        pr = np.zeros((len(times), len(uniq)), dtype=bool)
        pr[np.tile(np.arange(len(times)), replicas), inv.ravel()] = True
        codes.append(uniq)
        present.append(pr)
    seen = present[0]
    for pr in present[1:]:
        seen = (seen[:, :, None] & pr[:, None, :]).reshape(len(times), -1)
    joint = np.array(np.unravel_index(np.nonzero(seen.any(axis=0))[0], [len(c) for c in codes])).T
    return np.concatenate([c[joint[:, r]] for r, c in enumerate(codes)], axis=1)


def hitting_times(model, pol: MarkovPolicy, N: int, rng: np.random.Generator, origins: list[int]) -> np.ndarray:
    """``tau[a, q, j]``: first arrival time at vertex ``j`` of walk ``q`` of ``N`` that arrive at ``origins[a]``
    at time 0 (``inf`` beyond the horizon ``T + 1``, where an arrival can never detect)."""
    vs, cum, lens = _chain(model, pol)
    k, cap = len(origins), model.T + 1
    W = k * N
    first = np.full((W, model.n), np.inf)
    cur = np.repeat([list(vs).index(v) for v in origins], N)
    first[np.arange(W), vs[cur]] = 0.0
    t = np.zeros(W, dtype=np.int64)
    alive = np.arange(W)
    while len(alive):
        nxt = _step(cum, cur[alive], rng)
        t[alive] += lens[cur[alive], nxt]
        cur[alive] = nxt
        v = vs[nxt]
        first[alive, v] = np.minimum(first[alive, v], t[alive])
        alive = alive[t[alive] <= cap]
    return first.reshape(k, N, model.n)


class Team:
    """Walks of every robot from every vertex of its chain and event durations, for the escape estimates."""

    def __init__(self, model, pols, N: int, rng: np.random.Generator, states: np.ndarray) -> None:
        self.model, self.N = model, N
        origins = [sorted({int(v) for v in states[:, 2 * r]}) for r in range(len(pols))]  # the i_r needed
        self.tau = [hitting_times(model, p, N, rng, o) for p, o in zip(pols, origins)]
        self.pos = [{v: a for a, v in enumerate(o)} for o in origins]
        self.L = np.stack([model.durations[j].sample(rng, N) for j in range(model.n)], axis=1)  # (N, n)


def escape_estimates(team: Team, states: np.ndarray) -> np.ndarray:
    """``est[s, j]``: fraction of the N samples in which an event at ``j`` started in joint state ``s`` escapes,
    i.e. every robot first arrives at ``j`` after ``L`` (the same walks and durations for every state)."""
    m = len(team.tau)
    est = np.zeros((len(states), team.model.n))
    per_robot = [np.unique(states[:, 2 * r: 2 * r + 2], axis=0, return_inverse=True) for r in range(m)]
    for j in range(team.model.n):
        bits = np.full((len(states), (team.N + 7) // 8), 255, dtype=np.uint8)
        for r, (codes, inv) in enumerate(per_robot):
            esc = np.stack([np.packbits(rho + team.tau[r][team.pos[r][int(i)], :, j] > team.L[:, j])
                            for i, rho in codes])
            bits &= esc[inv.ravel()]
        est[:, j] = _POP[bits].sum(axis=1) / team.N
    return est


def _se(p: np.ndarray, N: int) -> np.ndarray:
    return np.sqrt(np.maximum(p * (1 - p), 1.0 / N) / N)


def simulated_adversary(model, pols, starts, seed: int, N1: int = 4096, N1b: int = 16384, N2: int = 4096,
                        shortlist: int = 24, **watch) -> dict:
    """The adversary of 4.8 simulated: the joint states it sees, escape estimates in each (``N1`` samples),
    a closer look (``N1b`` fresh samples) at the ``shortlist`` best per vertex, its choice (per vertex for f2;
    vertex and state together for f3) and an independent estimate in the chosen state (``N2`` samples)."""
    rng = np.random.default_rng(seed)
    states = watch_team(model, pols, starts, rng, **watch)
    est1 = escape_estimates(Team(model, pols, N1, rng, states), states)
    short = np.unique(np.argsort(-est1, axis=0)[:shortlist].ravel())
    reward1 = model.phi[None, :] * (1 - est1)
    short = np.union1d(short, np.argsort(reward1.min(axis=1))[:shortlist])
    est1b = escape_estimates(Team(model, pols, N1b, rng, states[short]), states[short])
    choice = short[est1b.argmax(axis=0)]  # f2: per vertex, the state with the best estimate
    fresh = np.array([escape_estimates(Team(model, pols, N2, rng, states[[choice[j]]]), states[[choice[j]]])[0, j]
                      for j in range(model.n)])  # a fresh, independent simulation per vertex
    reward1b = model.phi[None, :] * (1 - est1b)
    s3, j3 = np.unravel_index(np.argmin(reward1b), reward1b.shape)  # f3: the vertex and the state together
    s3 = short[s3]
    fresh3 = escape_estimates(Team(model, pols, N2, rng, states[[s3]]), states[[s3]])[0, j3]
    return {"states": states, "est1": est1, "choice": choice, "fresh": fresh, "N1": N1, "N2": N2,
            "j3": int(j3), "s3": states[s3], "fresh3": float(fresh3)}


def compare(model, pols, sim: dict, miss: np.ndarray) -> dict:
    """z-scores of the library's adversarial miss ``miss`` (n,) against the simulated adversary."""
    N1, N2 = sim["N1"], sim["N2"]
    best1 = sim["est1"].max(axis=0)
    fresh = sim["fresh"]
    lo = (miss - fresh) / _se(fresh, N2)  # >= -Z: the simulated adversary does not beat the library
    hi = (best1 - miss) / _se(best1, N1)  # >= -Z: the library's max is not above the best observed state
    state_val = np.array([ob.joint_escape(model, pols, [tuple(r) for r in
                                                        sim["states"][sim["choice"][j]].reshape(-1, 2)])[j]
                          for j in range(model.n)])
    state_z = (state_val - fresh) / _se(fresh, N2)  # two-sided: the per-state formula
    w = model.weight
    f2_sim = float(w @ (1 - fresh))
    f2_se = float(np.sqrt(np.sum((w * _se(fresh, N2)) ** 2)))
    f2_lib = float(w @ (1 - miss))
    j3 = sim["j3"]
    f3_sim = float(model.phi[j3] * (1 - sim["fresh3"]))
    f3_se = float(model.phi[j3] * _se(np.array(sim["fresh3"]), N2))
    f3_lib = float(np.min(model.phi * (1 - miss)))
    f3_best1 = float(np.min(model.phi * (1 - best1)))
    return {"lo": lo, "hi": hi, "state_z": state_z, "f2": (f2_lib, f2_sim, f2_se), "f3": (f3_lib, f3_sim, f3_se),
            "z_f2": (f2_lib - f2_sim) / f2_se, "z_f3_lo": (f3_sim - f3_lib) / max(f3_se, 1e-12),
            "z_f3_hi": (f3_lib - f3_best1) / max(float(model.phi[j3] * _se(np.array(best1[j3]), N1)), 1e-12)}


# --------------------------------------------------------------------------- 27 random instances
CASES = [(m, kind, s) for m in (1, 2, 3) for kind in ("fixed", "uniform", "pmf") for s in range(3)]


def _case(m: int, kind: str, s: int):
    n = 4 + s
    inst = random_instance(n, kind, 100 * m + 10 * s + len(kind), size=4.0 + s)
    rng = np.random.default_rng(7 * m + s)
    pols = [random_policy(inst, rng, sparsity=0.4) for _ in range(m)]
    return inst, ob.as_model(inst), pols


@pytest.mark.parametrize(("m", "kind"), [(m, k) for m in (1, 2, 3) for k in ("fixed", "uniform", "pmf")])
def test_f2_f3_match_simulated_adversary(m, kind, record_property):
    """On 3 instances per cell (n = 4, 5, 6): the library's f2 and f3 (and per vertex the adversary's
    escape probability) against the simulated adversary; the printed eq. 4.17 fails for m >= 2 with
    random durations."""
    rows = []
    for s in range(3):
        inst, model, pols = _case(m, kind, s)
        miss = ob.team_miss(model, pols, "adversarial")
        sim = simulated_adversary(model, pols, [p.vertices[0] for p in pols], seed=1000 + s)
        c = compare(model, pols, sim, miss)
        old = ob.team_miss_thesis_product(model, pols)
        z_old = (float(model.weight @ (1 - old)) - c["f2"][1]) / c["f2"][2]
        rows.append((s, c, z_old))
        assert c["lo"].min() >= -Z and c["hi"].min() >= -Z, (s, c)
        assert np.abs(c["state_z"]).max() <= Z, (s, c["state_z"])
        assert abs(c["z_f2"]) <= Z, (s, c["f2"])
        assert c["z_f3_lo"] >= -Z and c["z_f3_hi"] >= -Z, (s, c["f3"])
        if m == 1 or kind == "fixed":  # the product form is exact there (module docstring of objective)
            np.testing.assert_allclose(old, miss, atol=1e-12)
    # plain floats: pytest-xdist sends the properties to the controller and cannot serialise numpy's
    record_property("max_abs_z", float(max(max(abs(c["z_f2"]), -c["lo"].min(), -c["hi"].min(),
                                               np.abs(c["state_z"]).max()) for _, c, _ in rows)))
    record_property("z_old_f2", [round(float(z), 1) for _, _, z in rows])
    if m >= 2 and kind != "fixed":
        assert max(z for _, _, z in rows) > 2 * Z, [z for _, _, z in rows]  # eq. 4.17 as printed is caught


# --------------------------------------------------------------------------- f3 where it is not 0
def _k4_case(m: int, kind: str, s: int):
    """K4 with unit edges (aperiodic chains: one phase class), random weights, and durations that leave
    every vertex detectable in every joint state, so f3 > 0 (on ``CASES`` f3 is 0 on 25 of the 27: some
    vertex always escapes, and the printed product and the correction agree at 0)."""
    rng = np.random.default_rng(10 * m + s)
    n = 4
    if kind == "pmf":  # a short event (< 1 edge: always escapes) or a long one: the shared-duration case
        durs = [{"type": "pmf", "values": [0.5, float(rng.integers(3, 6))], "probs": [0.4, 0.6]} for _ in range(n)]
    else:
        durs = [{"type": "uniform", "low": 0.0, "high": float(rng.uniform(4, 7))} for _ in range(n)]
    inst = instance_from_dict({
        "name": f"k4-{m}-{kind}-{s}",
        "vertices": [{"id": i, "weight": float(w), "duration": d} for i, (w, d) in
                     enumerate(zip(rng.uniform(1, 10, n), durs))],
        "edges": [{"source": i, "target": j, "length": 1} for i in range(n) for j in range(i + 1, n)],
    })
    pols = [random_policy(inst, rng, sparsity=0.2) for _ in range(m)]
    return ob.as_model(inst), pols


def test_printed_f3_fails_against_simulated_adversary_and_the_corrected_f3_passes(record_property):
    """Eq. 4.18 with eq. 4.17's product as printed (``min_j phi_j (1 - prod_r max_e S_r(e, j))``, the first
    correction, the edge into j, applied so that only the shared duration differs) against the adversary of
    4.8 simulated from the problem statement (module docstring): it watches the team, picks the vertex and
    the joint state with the lowest estimated reward, and a fresh simulation in that state estimates the
    reward it gets (unbiased; the best choice can only be lower).

    * The corrected f3 (``ob.f3``) is bracketed on every instance: the adversary's fresh reward is not
      below it (``z_f3_lo``) and the best observed estimate is not above it (``z_f3_hi``), within Z.
    * The printed f3 claims a reward no adversary can push below; the simulated adversary gets more than
      2 Z standard errors below it on some instance with 2 or 3 robots.
    * With one robot the two formulas are the same (control)."""
    rows = {}
    for m in (1, 2, 3):
        for kind in ("pmf", "uniform"):
            for s in range(2):
                model, pols = _k4_case(m, kind, s)
                miss = ob.team_miss(model, pols, "adversarial")
                sim = simulated_adversary(model, pols, [p.vertices[0] for p in pols], seed=7 + s)
                c = compare(model, pols, sim, miss)
                f3_lib, f3_sim, f3_se = c["f3"]
                assert f3_lib == pytest.approx(ob.f3(model, pols), abs=1e-12)
                assert f3_lib > 0.02, (m, kind, s, f3_lib)  # a case where f3 says something
                assert c["z_f3_lo"] >= -Z and c["z_f3_hi"] >= -Z, (m, kind, s, c["f3"])
                old = ob.team_miss_thesis_product(model, pols)
                f3_old = float(np.min(model.phi * (1 - old)))
                if m == 1:
                    assert f3_old == pytest.approx(f3_lib, abs=1e-12)
                rows[m, kind, s] = (f3_old, f3_lib, f3_sim, f3_se, (f3_old - f3_sim) / f3_se)
    record_property("f3_printed_corrected_simulated_se_z", {f"{k}": [round(v, 4) for v in r] for k, r in rows.items()})
    z_old = [r[4] for (m, _, _), r in rows.items() if m >= 2]
    assert max(z_old) > 2 * Z, z_old  # the printed eq. 4.18 is caught


# --------------------------------------------------------------------------- what is reachable
def _ring(n: int, values: list[float], probs: list[float]):
    return instance_from_dict({
        "name": f"ring{n}", "directed": True,
        "vertices": [{"id": i, "duration": {"type": "pmf", "values": values, "probs": probs}} for i in range(n)],
        "edges": [{"source": i, "target": (i + 1) % n, "length": 1} for i in range(n)],
    })


def test_periodic_chains_reach_only_their_phase_class():
    """Two robots on one deterministic 6-ring tour (period 6 each): the joint states split into 6 classes by
    the robots' offset.  Half a ring apart, the adversary at j can at best strike as one robot leaves j with the
    other 3 away (escape iff L < 3, probability 1/2); robots together never come back for 6 (escape 1).  The
    default f2 is the worst phasing (robots together); ``starts`` gives the reachable class, and the simulated
    adversary watching the team from those starts agrees."""
    n = 6
    inst = _ring(n, [2.0, 5.0], [0.5, 0.5])
    model = ob.as_model(inst)
    tour = cycle_policy(list(range(n)))
    pols = [tour, tour]
    assert ob.chain_phases(model.space(tour.vertices), tour.matrix)[0] == n
    apart = ob.adversarial_team_miss(model, pols, starts=[0, 3])
    together = ob.adversarial_team_miss(model, pols, starts=[0, 0])
    np.testing.assert_allclose(apart, 0.5)
    np.testing.assert_allclose(together, 1.0)
    np.testing.assert_allclose(ob.team_miss(model, pols, "adversarial"), together)  # worst phasing
    for offset in range(n):  # the default is the max over the phasings
        assert np.all(ob.adversarial_team_miss(model, pols, starts=[0, offset]) <= together + 1e-12)
    for starts, lib in (([0, 3], apart), ([0, 0], together), ([0, 1], None)):
        sim = simulated_adversary(model, pols, starts, seed=5, replicas=8, horizon=200, N1=4096, N2=4096)
        lib = ob.adversarial_team_miss(model, pols, starts=starts) if lib is None else lib
        offsets = {(int(r[2]) - int(r[0])) % n for r in sim["states"]}
        assert offsets == {(starts[1] - starts[0]) % n}  # one class: the offset never changes
        c = compare(model, pols, sim, lib)
        assert c["lo"].min() >= -Z and c["hi"].min() >= -Z, c
    # the thesis' product (each robot's own worst edge, independently) is the "together" value here too
    np.testing.assert_allclose(ob.team_miss_thesis_product(model, pols), together)


def test_periodic_with_noise_matches_simulation():
    """A periodic and a lazy robot (period 1): one class, so ``starts`` does not matter, and the simulation
    from any start agrees with the default."""
    n = 5
    inst = _ring(n, [1.5, 4.0, 7.0], [0.3, 0.4, 0.3])
    model = ob.as_model(inst)
    tour = cycle_policy(list(range(n)))
    lazy = MarkovPolicy(list(range(n)), 0.6 * tour.matrix + 0.4 * np.eye(n))
    pols = [tour, lazy]
    assert ob.chain_phases(model.space(lazy.vertices), lazy.matrix)[0] == 1
    default = ob.team_miss(model, pols, "adversarial")
    for starts in ([0, 0], [0, 2], [3, 1]):
        np.testing.assert_allclose(ob.adversarial_team_miss(model, pols, starts=starts), default, atol=1e-12)
    sim = simulated_adversary(model, pols, [0, 2], seed=9, replicas=64, horizon=400, N1=8192, N2=8192)
    c = compare(model, pols, sim, default)
    assert c["lo"].min() >= -Z and c["hi"].min() >= -Z and abs(c["z_f2"]) <= Z, c


def test_coprime_periods_one_class():
    """Periods 2 and 3 (a 2-cycle and a 3-cycle through vertex 0): one class, whatever the starts."""
    doc = {"vertices": [{"id": i, "duration": {"type": "uniform", "low": 0.0, "high": 6.0}} for i in range(3)],
           "edges": [{"source": a, "target": b, "length": 1} for a, b in ((0, 1), (1, 2), (2, 0))]}
    model = ob.as_model(instance_from_dict(doc))
    two, three = cycle_policy([0, 1]), cycle_policy([0, 1, 2])
    assert ob.chain_phases(model.space(two.vertices), two.matrix)[0] == 2
    assert ob.chain_phases(model.space(three.vertices), three.matrix)[0] == 3
    default = ob.team_miss(model, [two, three], "adversarial")
    for s1 in (0, 1):
        for s2 in (0, 1, 2):
            np.testing.assert_allclose(ob.adversarial_team_miss(model, [two, three], starts=[s1, s2]), default,
                                       atol=1e-12)


def test_phased_search_equals_default_on_aperiodic_chains():
    """With every (edge, elapsed) state and every phase enumerated, the max equals the default's (every robot
    at the start of an edge): the monotonicity in rho and one class when a chain has a stay."""
    for m, kind, s in [(2, "uniform", 0), (3, "pmf", 1), (2, "pmf", 2)]:
        inst, model, pols = _case(m, kind, s)
        np.testing.assert_allclose(ob.adversarial_team_miss(model, pols, starts=[p.vertices[0] for p in pols]),
                                   ob.team_miss(model, pols, "adversarial"), atol=1e-12)


# --------------------------------------------------------------------------- the planners' objective
def test_planners_optimise_the_corrected_f2_f3():
    """Observation 4.6.1's one-robot objective (the 4.6.2 ascent and the token ring's re-optimisation) and
    the local objective (Algorithm 6's local moves, the re-assignment after a robot loss) give the corrected
    f2 / f3, on an instance where the printed product differs."""
    from persmon_planner.stochastic.multi import RobotObjective

    inst, model, pols = _case(3, "uniform", 1)
    ev = ob.evaluate(model, pols)
    old = ob.team_miss_thesis_product(model, pols)
    assert float(model.weight @ (1 - old)) > ev["f2"] + 1e-3  # the correction matters here
    assert ob.local_objective(model, pols, range(model.n), "adversarial-time") == pytest.approx(ev["f2"], abs=1e-12)
    assert ob.local_objective(model, pols, range(model.n), "adversarial-vertex") == pytest.approx(ev["f3"], abs=1e-12)
    sub = [0, 2]
    miss = ob.team_miss(model, pols, "adversarial")
    assert ob.local_objective(model, pols, sub, "adversarial-time") == pytest.approx(
        float(model.weight[sub] @ (1 - miss[sub])), abs=1e-12)
    for r in range(3):
        others = pols[:r] + pols[r + 1:]
        for objective, key in (("adversarial-time", "f2"), ("adversarial-vertex", "f3")):
            val = RobotObjective(model, pols[r].vertices, others, objective)(pols[r].matrix)
            assert val == pytest.approx(ev[key], abs=1e-12), (r, objective)
