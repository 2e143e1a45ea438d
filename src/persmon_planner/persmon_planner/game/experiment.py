"""The experiment of thesis 5.5: compute P_lim and P_inf, simulate attackers against both.

Both optimisations start from the same random chain (the thesis: "a randomly generated Markov
chain"; with ``starts`` > 1 from several, keeping the best value of each objective); then, with
``cross_start``, each search is restarted from the other's result and the better chain kept.  Every
strategy faces the same attackers: the (T, Lambda) pairs are drawn once from q and g and
replayed against each chain, each attacker with its own independent walk.  The walk streams
are seeded by ``[seed, 2, len(name)]``, so P_lim and P_inf share one (common random numbers,
which pairs the comparison) and the random start has its own.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ..instance import Instance
from .attacker import Model
from .defender import (
    DefenderModel,
    OptimResult,
    attack_probability,
    irreducible,
    objective_inf,
    objective_lim,
    optimise,
    random_chain,
)
from .estimation import progress
from .payoffs import payoffs
from .simulate import bands, play_attacker, records_as_dicts, renege_probability_mc, summarize
from .spec import GameSpec, Uniform, UniformInt


@dataclass
class GameConfig:
    L: int
    psi: float
    rho: float
    T: tuple[int, int]
    Lambda: tuple[float, float]
    attackers: int = 100
    seed: int = 0
    model: Model = "mle"
    variance: Literal["delta", "mc"] = "delta"
    samples: int = 200
    max_evals: int = 4000
    time_limit: float | None = None
    include_start: bool = True
    starts: int = 1
    cross_start: bool = True
    other_models: tuple[str, ...] = ()  # also replay the same attackers with these models (attacker.MODELS)
    renege_mc: int = 300  # replications of simulate.renege_probability_mc (0: skip)
    defender: Literal["thesis", "robust"] = "thesis"  # "robust": also P_robust (game.robust)
    models: tuple[str, ...] = ("oracle", "mle", "bayes")  # attacker models of the robust defender and the cross table
    robust_attackers: int = 100  # CRN attackers per model in the robust objective
    robust_evals: int = 400  # evaluations per robust search (game.robust.robust_defender; best responses: half)
    robust_validation_attackers: int | None = None  # per model, choosing P_robust (None: 3 x robust_attackers)
    extra: dict = field(default_factory=dict)


def strategy_report(spec: GameSpec, P: np.ndarray, dm: DefenderModel) -> dict:
    """Model quantities of one chain: f (5.6), -x at argmax u, max u, predicted attack probability."""
    u, x = payoffs(spec, P)
    i, j = np.unravel_index(int(np.argmax(u)), u.shape)
    pa = attack_probability(spec, P, dm, u)
    return {
        "f_lim": float(-pa * x.min()),
        "f_inf": float(-x[i, j]),
        "max_u": float(u[i, j]),
        "argmax_u": [int(i), int(j)],
        "min_x": float(x.min()),
        "predicted_renege": float(1.0 - pa),
        "irreducible": irreducible(P),
    }


def run_game(inst: Instance, cfg: GameConfig) -> dict:
    """Everything ``persmon game`` prints, as a JSON-able dict (chains included)."""
    spec = GameSpec.from_instance(inst, L=cfg.L, psi=cfg.psi, rho=cfg.rho)
    qT, gL = UniformInt(*cfg.T), Uniform(*cfg.Lambda)
    dm = DefenderModel(T=qT, Lambda=gL)
    rng = np.random.default_rng(cfg.seed)
    starts = [random_chain(spec.adjacency, rng) for _ in range(max(1, cfg.starts))]
    P0 = starts[0]
    results: dict = {}
    opt: dict[str, OptimResult] = {}
    t0 = time.perf_counter()
    objectives = {"P_inf": lambda P: objective_inf(spec, P), "P_lim": lambda P: objective_lim(spec, P, dm)}
    for name, fobj in objectives.items():
        for s, Ps in enumerate(starts):
            r = optimise(spec, fobj, Ps, max_evals=cfg.max_evals, time_limit=cfg.time_limit, seed=cfg.seed + s,
                         label=f"{name} start {s + 1}/{len(starts)}")
            if name not in opt or r.value < opt[name].value:
                opt[name] = r
    if cfg.cross_start:
        # each search again from the other's result: each chain is then at least as good as the
        # other one on its own objective (a non-smooth search can stall at a poor point)
        for name, other in (("P_inf", "P_lim"), ("P_lim", "P_inf")):
            r = optimise(spec, objectives[name], opt[other].P, max_evals=cfg.max_evals, time_limit=cfg.time_limit,
                         seed=cfg.seed, label=f"{name} from {other}")
            if r.value < opt[name].value:
                r.evaluations += opt[name].evaluations
                r.seconds += opt[name].seconds
                opt[name] = r
    chains = {"P_lim": opt["P_lim"].P, "P_inf": opt["P_inf"].P}
    robust = None
    if cfg.defender == "robust":
        robust, objs = _robust(spec, qT, gL, cfg, {"P_lim": chains["P_lim"], "P_inf": chains["P_inf"]})
        chains["P_robust"] = robust.P
    if cfg.include_start:
        chains["P_start"] = P0
    arng = np.random.default_rng([cfg.seed, 1])
    Ts = qT.sample(arng, cfg.attackers)
    lams = gL.sample(arng, cfg.attackers)
    T_edges, L_edges = bands(*cfg.T), bands(*cfg.Lambda)
    for name, P in chains.items():
        srng = np.random.default_rng([cfg.seed, 2, len(name)])
        recs = []
        for k, (T, lam) in enumerate(zip(Ts, lams)):
            recs.append(play_attacker(spec, P, int(T), float(lam), srng, model=cfg.model, variance=cfg.variance,
                                      samples=cfg.samples))
            if (k + 1) % max(1, cfg.attackers // 4) == 0:
                progress(f"{name}: attackers {k + 1}/{cfg.attackers}")
        rep = strategy_report(spec, P, dm)
        rep.update(summarize(recs, T_edges, L_edges))
        if cfg.renege_mc:
            pm, se = renege_probability_mc(spec, P, qT, gL, cfg.renege_mc, np.random.default_rng([cfg.seed, 3]),
                                           model=cfg.model, variance=cfg.variance, attacker_samples=cfg.samples)
            rep["model_renege_mc"], rep["model_renege_mc_se"] = pm, se
        if robust is not None and name != "P_start":
            rep["predicted"] = {m: o.value(P).as_dict() for m, o in objs.items()}
            rep["worst_case_predicted"] = max(v["payoff"] for v in rep["predicted"].values())
        if name == "P_robust":
            rep["optimisation"] = {"evaluations": robust.evaluations, "seconds": round(robust.seconds, 3),
                                   "value": robust.value, "start": robust.start, "start_values": robust.starts,
                                   "candidates": robust.candidates}
        if name in opt:
            rep["optimisation"] = {"evaluations": opt[name].evaluations, "seconds": round(opt[name].seconds, 3),
                                   "value": opt[name].value}
        for om in cfg.other_models:
            orng = np.random.default_rng([cfg.seed, 4, len(name)])
            orecs = [play_attacker(spec, P, int(T), float(lam), orng, model=om, variance=cfg.variance,
                                   samples=cfg.samples) for T, lam in zip(Ts, lams)]
            progress(f"{name}: {len(orecs)} attackers with model {om}")
            osum = summarize(orecs, T_edges, L_edges)
            rep.setdefault("other_models", {})[om] = {k: osum[k] for k in (
                "renege_fraction", "capture_fraction", "mean_attacker_payoff", "mean_attacker_payoff_se",
                "mean_defender_payoff", "table")}
        rep["chain"] = np.round(P, 6).tolist()
        rep["attacker_records"] = records_as_dicts(recs)
        results[name] = rep
    lim, inf = results["P_lim"]["mean_attacker_payoff"], results["P_inf"]["mean_attacker_payoff"]
    extra = {}
    if robust is not None:
        strategies = {k: chains[k] for k in ("P_lim", "P_inf", "P_robust")}
        extra["models"] = list(cfg.models)
        extra["cross"] = cross_simulation(spec, strategies, cfg.models, Ts, lams, cfg)
    return {
        "instance": inst.name,
        "n": inst.n,
        "ids": [str(v) for v in inst.ids],
        "L": cfg.L, "psi": cfg.psi, "rho": cfg.rho,
        "T": list(cfg.T), "Lambda": list(cfg.Lambda),
        "attackers": cfg.attackers, "seed": cfg.seed, "model": cfg.model, "variance": cfg.variance,
        "relative_decrease_attacker_payoff": float((inf - lim) / inf) if inf != 0 else None,
        "seconds": round(time.perf_counter() - t0, 3),
        **results,
        **extra,
    }


def _robust(spec: GameSpec, qT: UniformInt, gL: Uniform, cfg: GameConfig, starts: dict[str, np.ndarray]):
    """P_robust (game.robust) from the warm starts, and the per-model objectives it minimised."""
    from .robust import model_objectives, robust_defender

    objs = model_objectives(spec, qT, gL, cfg.models, attackers=cfg.robust_attackers, seed=cfg.seed,
                            samples=cfg.samples)
    nval = 3 * cfg.robust_attackers if cfg.robust_validation_attackers is None else cfg.robust_validation_attackers
    val = model_objectives(spec, qT, gL, cfg.models, attackers=nval, seed=cfg.seed, samples=cfg.samples, stream=8)
    r = robust_defender(spec, objs, starts, max_evals=cfg.robust_evals, time_limit=cfg.time_limit, seed=cfg.seed,
                        validation=val)
    return r, objs


def cross_simulation(
    spec: GameSpec, strategies: dict[str, np.ndarray], models: tuple[str, ...], Ts: np.ndarray, lams: np.ndarray,
    cfg: GameConfig,
) -> dict[str, dict[str, dict]]:
    """``cross[strategy][model]``: the same attackers (T_k, Lambda_k and walk seed [seed, 5, k]) of every
    model against every strategy; renege fraction, mean attacker payoff and its standard error.

    The simulation's random numbers are independent of the robust objective's, so the table is an
    unbiased check of the optimised chains.
    """
    out: dict[str, dict[str, dict]] = {}
    for name, P in strategies.items():
        for m in models:
            recs = [play_attacker(spec, P, int(T), float(lam), np.random.default_rng([cfg.seed, 5, k]), model=m,
                                  variance=cfg.variance, samples=cfg.samples)
                    for k, (T, lam) in enumerate(zip(Ts, lams))]
            ua = np.array([r.attacker_payoff for r in recs])
            out.setdefault(name, {})[m] = {
                "renege_fraction": float(np.mean([r.renege for r in recs])),
                "mean_attacker_payoff": float(ua.mean()),
                "attacker_payoff_se": float(ua.std(ddof=1) / np.sqrt(len(ua))) if len(ua) > 1 else None,
                "capture_fraction": float(np.mean([r.status == "captured" for r in recs])),
            }
            progress(f"cross {name} x {m}: renege {out[name][m]['renege_fraction']:.3f}, "
                     f"payoff {ua.mean():.3f}")
    return out
