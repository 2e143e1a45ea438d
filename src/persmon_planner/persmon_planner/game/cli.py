"""``persmon game``: the chapter-5 experiment (thesis 5.5) from the shell.

``add_parser(subparsers)`` registers the subcommand on the main CLI; ``run(args)`` executes it.
Bad input raises ValueError / InstanceError, which the main CLI reports as ``persmon: error: ...``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .attacker import MODELS
from .spec import parse_range


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "game", help="patrolling game with a learning attacker (thesis ch. 5): P_lim vs P_inf",
        description="Compute P_lim (hard to learn and attack, eq. 5.6) and P_inf (hard to attack), simulate "
                    "attackers with T ~ U[T] and Lambda ~ U[lambda] against both, print the comparison.")
    p.add_argument("instance", help="instance file (graph and phi = vertex weight), or ch5:1 / ch5:2[:n=N] "
                                    "for the generated instances of thesis 5.5 (graph seeded by --seed)")
    p.add_argument("--L", type=int, required=True, help="attack duration L (integer)")
    p.add_argument("--psi", type=float, required=True, help="attacker's penalty on capture")
    p.add_argument("--rho", type=float, required=True, help="defender's reward on capture")
    p.add_argument("--T", default="90:110", help="observation time T ~ U{LO..HI} (integers), default 90:110")
    p.add_argument("--lambda", dest="lam", default="0:10", help="risk aversion Lambda ~ U[LO, HI], default 0:10")
    p.add_argument("--attackers", type=int, default=100, help="simulated attackers per strategy (default 100)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", choices=list(MODELS), default="mle",
                   help="attacker model (default mle; oracle: the variance (5.6) assumes, see game.attacker)")
    p.add_argument("--variance", choices=["delta", "mc"], default="delta",
                   help="MLE attacker's var(u_hat): Fisher delta method or parametric bootstrap")
    p.add_argument("--compare-model", action="append", choices=list(MODELS), default=[],
                   help="also replay the same attackers with this model against the same chains (repeatable)")
    p.add_argument("--samples", type=int, default=200, help="posterior/bootstrap samples per attacker")
    p.add_argument("--max-evals", type=int, default=4000, help="objective evaluations per optimisation")
    p.add_argument("--renege-mc", type=int, default=300,
                   help="replications for the attacker model's exact renege probability (0: skip)")
    p.add_argument("--no-cross-start", action="store_true",
                   help="do not restart each optimisation from the other's result")
    p.add_argument("--starts", type=int, default=1, help="random starting chains per optimisation (best kept)")
    p.add_argument("--time-limit", type=float, default=None, help="seconds per optimisation")
    p.add_argument("--defender", choices=["thesis", "robust"], default="thesis",
                   help="robust: also compute P_robust, minimising the worst over --models of the expected "
                        "attacker payoff (game.robust), and print the strategy-by-model table")
    p.add_argument("--models", default="oracle,mle,bayes",
                   help="comma-separated attacker models of the robust defender and its table (default all three)")
    p.add_argument("--robust-attackers", type=int, default=100,
                   help="common-random-number attackers per model in the robust objective (default 100)")
    p.add_argument("--robust-evals", type=int, default=400,
                   help="objective evaluations per robust search (two searches, from the best of P_lim, P_inf "
                        "and each model's best response, those half as many; default 400)")
    p.add_argument("--figure", default=None,
                   help="figure path (default out/game-<instance>.png, like the demo's out/); 'none' to skip")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--records", action="store_true", help="with --json, keep every attacker's record")
    p.set_defaults(func=run)
    return p


def _fmt_table(res: dict) -> list[str]:
    Te, Le = res["P_lim"]["table_T_edges"], res["P_lim"]["table_Lambda_edges"]
    heads = [f"T {Te[b]:g}-{Te[b + 1]:g}" for b in range(len(Te) - 1)]
    out = ["attacker payoff by Lambda band and T band (v_lim / v_inf, mean over the cell; n = attackers):",
           f"{'Lambda':>12} | " + " | ".join(f"{h:^21}" for h in heads)]
    for a in reversed(range(len(Le) - 1)):
        cells = []
        for b in range(len(Te) - 1):
            vl, vi = res["P_lim"]["table"][a][b], res["P_inf"]["table"][a][b]
            c = res["P_lim"]["table_count"][a][b]
            cells.append(f"{'-' if vl is None else f'{vl:6.2f}'} / {'-' if vi is None else f'{vi:6.2f}'} n={c:<3}")
        out.append(f"{Le[a]:5.2f}-{Le[a + 1]:5.2f} | " + " | ".join(f"{c:^21}" for c in cells))
    return out


def _fmt_cross(res: dict) -> list[str]:
    """The strategy-by-model table of ``--defender robust``: renege fraction, mean payoff +- SE."""
    models = res["models"]
    out = ["same attackers of every model against every strategy (renege fraction, mean attacker payoff +- SE):",
           f"{'':10}" + "".join(f"{m:>26}" for m in models) + f"{'worst payoff':>16}"]
    for name, row in res["cross"].items():
        cells = "".join(f"{row[m]['renege_fraction']:8.3f}, {row[m]['mean_attacker_payoff']:7.3f} "
                        f"+- {row[m]['attacker_payoff_se']:5.3f}" for m in models)
        worst = max(row[m]["mean_attacker_payoff"] for m in models)
        out.append(f"{name:10}" + cells + f"{worst:16.3f}")
    return out


def format_text(res: dict) -> str:
    names = [k for k in ("P_lim", "P_inf", "P_robust", "P_start") if k in res]
    rows = [
        ("f (5.6), minimised by P_lim", "f_lim"),
        ("-x at argmax u, min. by P_inf", "f_inf"),
        ("max u (attacker knowing P)", "max_u"),
        ("predicted renege (5.6)", "predicted_renege"),
        ("attacker-model renege (MC)", "model_renege_mc"),
        ("simulated renege fraction", "renege_fraction"),
        ("capture fraction", "capture_fraction"),
        ("mean attacker payoff", "mean_attacker_payoff"),
        ("  standard error", "mean_attacker_payoff_se"),
        ("mean defender payoff", "mean_defender_payoff"),
    ]
    lines = [f"instance {res['instance']}: n={res['n']} L={res['L']} psi={res['psi']:g} rho={res['rho']:g} "
             f"T~U{{{res['T'][0]}..{res['T'][1]}}} Lambda~U[{res['Lambda'][0]:g},{res['Lambda'][1]:g}] "
             f"{res['attackers']} attackers ({res['model']}, seed {res['seed']})",
             f"{'':32}" + "".join(f"{k:>10}" for k in names)]
    for label, key in rows:
        if all(res[k].get(key) is not None for k in names):
            lines.append(f"{label:32}" + "".join(f"{res[k][key]:10.3f}" for k in names))
    lines.append(f"{'irreducible':32}" + "".join(f"{str(res[k]['irreducible']):>10}" for k in names))
    for om in res[names[0]].get("other_models", {}):
        for label, key in (("renege fraction", "renege_fraction"), ("mean attacker payoff", "mean_attacker_payoff")):
            lines.append(f"{f'{om} attackers: {label}':32}"
                         + "".join(f"{res[k]['other_models'][om][key]:10.3f}" for k in names))
    if res.get("relative_decrease_attacker_payoff") is not None:
        lines.append(f"relative decrease of the mean attacker payoff (P_inf -> P_lim): "
                     f"{100 * res['relative_decrease_attacker_payoff']:.1f} %")
    if "cross" in res:
        lines += _fmt_cross(res)
    lines += _fmt_table(res)
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from .experiment import GameConfig, run_game
    from .instances import resolve_instance
    from .plot import plot_strategies

    if args.attackers < 1:
        raise ValueError(f"--attackers: must be >= 1, got {args.attackers}")
    if args.samples < 2:
        raise ValueError(f"--samples: must be >= 2, got {args.samples}")
    models = tuple(m.strip() for m in args.models.split(",") if m.strip())
    bad = [m for m in models if m not in MODELS]
    if bad or not models:
        raise ValueError(f"--models: expected a comma-separated subset of {','.join(MODELS)}, got {args.models!r}")
    if args.robust_attackers < 2:
        raise ValueError(f"--robust-attackers: must be >= 2, got {args.robust_attackers}")
    T = tuple(int(v) for v in parse_range(args.T, integer=True))
    lam = parse_range(args.lam, integer=False)
    inst = resolve_instance(args.instance, seed=args.seed)
    cfg = GameConfig(L=args.L, psi=args.psi, rho=args.rho, T=T, Lambda=lam, attackers=args.attackers,
                     seed=args.seed, model=args.model, variance=args.variance, samples=args.samples,
                     max_evals=args.max_evals, time_limit=args.time_limit,
                     starts=args.starts, renege_mc=args.renege_mc,
                     cross_start=not args.no_cross_start, other_models=tuple(args.compare_model),
                     defender=args.defender, models=models, robust_attackers=args.robust_attackers,
                     robust_evals=args.robust_evals)
    res = run_game(inst, cfg)
    if args.figure != "none":
        fig = Path(args.figure or f"out/game-{inst.name}.png")
        fig.parent.mkdir(parents=True, exist_ok=True)
        chains = {"P_inf (hard to attack)": __import__("numpy").array(res["P_inf"]["chain"]),
                  "P_lim (hard to learn and attack)": __import__("numpy").array(res["P_lim"]["chain"])}
        if "P_robust" in res:
            chains["P_robust (worst case over models)"] = __import__("numpy").array(res["P_robust"]["chain"])
        plot_strategies(inst, chains, fig, title=res["instance"])
        res["figure"] = str(fig)
        print(f"figure: {fig}", file=sys.stderr)
    if args.json:
        if not args.records:
            for k in ("P_lim", "P_inf", "P_robust", "P_start"):
                res.get(k, {}).pop("attacker_records", None)
        print(json.dumps(res, indent=1))
    else:
        print(format_text(res))
    return 0
