"""The defender: objective (5.6) and optimisation (5.7) giving P_lim and P_inf (thesis 5.3.2, 5.4).

* :func:`attack_probability` - the factor in parentheses of (5.6): sum_t q(t) P(Lambda < max_ij u_ij / var_ij(t)).
  Given the true u and var the threshold is exact for rule (5.3): max_ij (u - Lambda var) > 0 iff
  Lambda < max over u_ij > 0 of u_ij / var_ij (var = 0 with u > 0 gives an infinite threshold).
* :func:`objective_lim` - f(P) of (5.6), minimised for P_lim ("hard to learn and attack").
* :func:`objective_inf` - -x at argmax u, minimised for P_inf ("hard to attack").

var_ij(t) is the delta method of ``estimation.defender_variance`` by default: Proposition 5.4.2
(local Lipschitz continuity, hence convergence of the direct search) is stated for it, it is
deterministic in P and it gives every T of q at the cost of one sensitivity evaluation.  The
Monte Carlo variance (``variance="mc"``) uses ``t_nodes`` quantile nodes of q and common random
numbers (a fixed seed per evaluation) so that f stays a deterministic function of P.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ._ds import OptimResult, direct_search, irreducible  # noqa: F401 (irreducible re-exported)
from .estimation import defender_variance, payoff_variance_mc, progress
from .payoffs import payoffs
from .spec import GameSpec, Uniform, UniformInt


@dataclass(frozen=True)
class DefenderModel:
    """What the defender knows about the attacker: q(t), g(lambda) and how it computes var(u_ij)."""

    T: UniformInt
    Lambda: Uniform
    variance: Literal["delta", "mc"] = "delta"
    mc_samples: int = 100
    t_nodes: int = 3
    seed: int = 0


def threshold(u: np.ndarray, var: np.ndarray) -> np.ndarray:
    """max_ij u_ij / var_ij over pairs with u_ij > 0 (-inf if none, +inf if such a var is 0); var may be (k, n, n)."""
    pos = u > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(pos, np.where(var > 0, u / np.where(var > 0, var, 1.0), np.inf), -np.inf)
    return r.reshape(r.shape[:-2] + (-1,)).max(axis=-1)


def attack_probability(spec: GameSpec, P: np.ndarray, model: DefenderModel, u: np.ndarray | None = None) -> float:
    """sum_t q(t) G(max_ij u_ij / var_ij(t)) with G the cdf of g: the probability the attacker attacks."""
    if u is None:
        u, _ = payoffs(spec, P)
    if model.variance == "delta":
        t, w = model.T.nodes()
        var = defender_variance(spec, P, t)
    else:
        t, w = model.T.nodes(model.t_nodes)
        rng = np.random.default_rng(model.seed)
        var = np.stack([payoff_variance_mc(spec, P, tk, samples=model.mc_samples, rng=rng)[1] for tk in t])
    return float(w @ model.Lambda.cdf(threshold(u, var)))


def objective_lim(spec: GameSpec, P: np.ndarray, model: DefenderModel) -> float:
    """f(P) of eq. (5.6): -(probability of attack) * min_ij x_ij (to be minimised)."""
    u, x = payoffs(spec, P)
    return -attack_probability(spec, P, model, u) * float(x.min())


def objective_inf(spec: GameSpec, P: np.ndarray) -> float:
    """-x at (i~, j~) = argmax u: the hard-to-attack objective (to be minimised)."""
    u, x = payoffs(spec, P)
    i, j = np.unravel_index(int(np.argmax(u)), u.shape)
    return -float(x[i, j])


def random_chain(adjacency: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A random chain on the graph: each row Dirichlet(1) on the out-neighbours (the thesis' random start)."""
    g = rng.gamma(1.0, size=adjacency.shape) * adjacency
    return g / g.sum(axis=1, keepdims=True)


def optimise(
    spec: GameSpec, objective: Callable[[np.ndarray], float], P0: np.ndarray, *, max_evals: int = 3000,
    time_limit: float | None = None, seed: int = 0, label: str = "",
) -> OptimResult:
    """Minimise ``objective`` over chains on the graph (5.7) with the chapter-4 direct search (Algorithm 5).

    Trial chains with more than one communicating class are rejected (see ``_ds``); ``P0`` must be
    irreducible (a random chain on a strongly connected graph is).
    """
    progress(f"{label}: direct search from f = {objective(P0):.4f}")
    return direct_search(objective, P0, spec.adjacency, max_evals=max_evals, time_limit=time_limit, seed=seed,
                         label=label)
