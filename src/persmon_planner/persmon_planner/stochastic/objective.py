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

import numpy as np

from ..instance.model import Instance
from .adversarial import (  # noqa: F401 (re-exported)
    _adv_robot,
    _AdvRobot,
    _joint_max,
    _pareto,
    adversarial_edge_detection,
    adversarial_miss,
    adversarial_team_miss,
    chain_phases,
    duration_bins,
    escape_curves,
    joint_escape,
    miss_given_others,
    others_escape_sets,
    used_edges,
)
from .curves import (  # noqa: F401 (re-exported)
    ChainError,
    _edge_weights_by_target,
    _first_passage,
    _global_curve,
    _interval_factors,
    _poly_product,
    as_model,
    detection_by_duration,
    detection_curve,
    detection_lemma432,
    detection_single,
    edge_occupancy,
    first_passage_pmf,
    hitting_pmf,
    miss_from_curves,
    miss_given_measure,
    others_measure,
    robot_curves,
    time_stationary,
)
from .model import MarkovPolicy, StochasticModel

KINDS = ("random", "adversarial")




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
