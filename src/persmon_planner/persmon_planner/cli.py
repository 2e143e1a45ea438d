"""``persmon``: plan, evaluate, generate, play the game, and run the demo from the shell.

Every failure on bad input exits with status 2 and one line ``persmon: error: <what>`` naming
the field and the problem.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from persmon_msgs_json import MessageError, Plan

from .instance import InstanceError, load_instance
from .progress import ProgressBar


def _add_instance_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("instance", help="instance file (.json, .yaml, or patrolling_sim .graph)")
    g = p.add_argument_group("options for .graph maps")
    g.add_argument("--graph-latency", type=float, default=None, help="r(v) for every vertex of a .graph map")
    g.add_argument("--graph-weight", type=float, default=1.0, help="weight phi for every vertex of a .graph map")
    g.add_argument("--graph-side", default=None, help="JSON/YAML side file with per-vertex fields")


def _load(args: argparse.Namespace):
    opts = {}
    if str(args.instance).endswith(".graph"):
        opts = {"latency": args.graph_latency, "weight": args.graph_weight, "side": args.graph_side}
    return load_instance(args.instance, **opts)


def _write(doc: dict[str, Any] | str, out: str | None) -> None:
    text = doc if isinstance(doc, str) else json.dumps(doc, indent=1)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text + "\n")
    else:
        print(text)


def cmd_plan_latency(args: argparse.Namespace) -> int:
    from .latency.planners import plan_latency
    from .plans import walks_to_plan

    inst = _load(args)
    if args.risk is not None:
        return _plan_latency_risk(args, inst)
    if args.speed_cv is not None:
        raise ValueError("--speed-cv: only with --risk (persmon evaluate --speed-cv measures a plan)")
    bar = ProgressBar()
    try:
        opts = {"time_limit": args.time_limit, "backend": args.backend} if args.algorithm == "exact" else {}
        res = plan_latency(inst, args.algorithm, robots=args.robots, seed=args.seed, progress=bar, **opts)
    finally:
        bar.close()
    info = {"algorithm": res.algorithm, "robots": res.robots, "runtime_s": round(res.runtime_s, 6),
            **{k: v for k, v in res.info.items() if isinstance(v, (int, float, str, bool))}}
    plan = walks_to_plan(inst, res.walks, info=info)
    _write(plan.to_json() if args.compact else json.dumps(plan.to_dict(), indent=1), args.output)
    print(f"{res.algorithm}: {res.robots} robots, max latency {res.info['max_latency']:g}, "
          f"{res.runtime_s:.3f} s", file=sys.stderr)
    return 0


def _noise(args: argparse.Namespace):
    from .latency.robustness import NoiseModel

    if (args.stop_rate > 0) != (args.stop_mean > 0):
        raise ValueError("--stop-rate/--stop-mean: give both (halts need a rate and a mean duration)")
    return NoiseModel(args.speed_cv or 0.0, args.stop_rate, args.stop_mean)


def _plan_latency_risk(args: argparse.Namespace, inst) -> int:
    """``--risk EPS``: plan on inflated lengths, the inflation chosen by the Monte Carlo (latency.robustness)."""
    from .latency.robustness import plan_latency_robust
    from .plans import walks_to_plan

    if args.speed_cv is None:
        raise ValueError("--risk: needs --speed-cv (the noise model the risk is measured under)")
    rp = plan_latency_robust(inst, args.algorithm, _noise(args), args.risk, robots=args.robots, seed=args.seed,
                             runs=args.runs, mc_seed=args.mc_seed)
    rb = rp.robustness
    info = {"algorithm": args.algorithm, "robots": rp.robots, "robots_nominal": rp.robots_nominal,
            "inflation": rp.inflation, "risk": args.risk, "speed_cv": rb["speed_cv"], "stop_rate": rb["stop_rate"],
            "stop_mean": rb["stop_mean"], "max_violation_probability": rb["max_violation_probability"]}
    plan = walks_to_plan(inst, rp.walks, info=info)
    _write(plan.to_json() if args.compact else json.dumps(plan.to_dict(), indent=1), args.output)
    print(f"{args.algorithm} --risk {args.risk:g} at speed_cv {rb['speed_cv']:g}: inflation {rp.inflation:g}, "
          f"{rp.robots} robots ({rp.robots - rp.robots_nominal:+d} against the plan for exact travel), "
          f"max violation probability {rb['max_violation_probability']:.4f} ({rb['runs']} runs)", file=sys.stderr)
    return 0


def cmd_plan_markov(args: argparse.Namespace) -> int:
    from .plans import markov_to_plan
    from .stochastic.api import evaluate_markov, plan_markov

    inst = _load(args)
    bar = ProgressBar()
    try:
        opts = {} if args.start is None or args.algorithm != "direct-search" else {"start": args.start}
        if args.max_evaluations is not None and args.algorithm == "direct-search":
            if args.max_evaluations < 1:
                raise ValueError(f"--max-evaluations: must be >= 1, got {args.max_evaluations}")
            opts["max_evaluations"] = args.max_evaluations
        pols = plan_markov(inst, args.robots, objective=args.objective, algorithm=args.algorithm,
                           seed=args.seed, chains=args.chains, progress=bar, **opts)
    finally:
        bar.close()
    ev = evaluate_markov(inst, pols)
    plan = markov_to_plan(inst, pols, info={"algorithm": args.algorithm, "objective": args.objective,
                                            "chains": args.chains, "expected_reward": ev["expected_reward"],
                                            "f2": ev["f2"], "f3": ev["f3"]})
    _write(json.dumps(plan.to_dict(), indent=1), args.output)
    print(f"{args.algorithm}/{args.objective} ({args.chains} chains): f={ev['expected_reward']:.6g} f2={ev['f2']:.6g} "
          f"f3={ev['f3']:.6g} of {ev['total_reward']:.6g}", file=sys.stderr)
    return 0


def evaluate(inst, plan: Plan) -> dict[str, Any]:
    """The ``persmon evaluate`` report for a walk or Markov plan (walks: with the field's ``idleness`` block,
    exact over the plan's hyperperiod, and its ``interferences``, persmon_planner.field_metrics)."""
    from .plans import evaluate_walk_plan, plan_to_chains, plan_to_walks

    if plan.kind == "walks":
        from .field_metrics import walk_plan_idleness

        return {**evaluate_walk_plan(inst, plan), **walk_plan_idleness(inst, list(plan_to_walks(inst, plan).values()))}
    if plan.kind == "reactive":
        raise ValueError("plan: a reactive plan decides as it goes and has no exact evaluation; run it "
                         "(persmon demo --algorithm <strategy>) and read summary.json's idleness")
    from .stochastic.api import MarkovPolicy, evaluate_markov

    chains = plan_to_chains(inst, plan)
    pols = [MarkovPolicy(vertices=v, matrix=P) for v, P in chains.values()]
    ev = evaluate_markov(inst, pols)
    det = ev.get("detection")
    if det is not None:
        ev = dict(ev, detection={str(inst.ids[v]): float(det[v]) for v in range(inst.n)})
    return {"kind": "markov", "robots": len(pols), **ev}


def cmd_evaluate(args: argparse.Namespace) -> int:
    inst = _load(args)
    p = Path(args.plan)
    if not p.is_file():
        raise InstanceError(f"plan file {str(p)!r}: not found")
    plan = Plan.from_json(p.read_text())
    out = evaluate(inst, plan)
    if args.speed_cv is not None:
        if plan.kind != "walks":
            raise ValueError("--speed-cv: the travel-noise Monte Carlo is for walk plans")
        from .latency.robustness import evaluate_robustness
        from .plans import plan_to_walks

        out["robustness"] = evaluate_robustness(inst, list(plan_to_walks(inst, plan).values()), _noise(args),
                                                runs=args.runs, seed=args.seed, horizon=args.horizon)
    elif args.stop_rate or args.stop_mean:
        raise ValueError("--stop-rate/--stop-mean: only with --speed-cv")
    print(json.dumps(out, indent=1, default=float))
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    from .instance import save_instance
    from .instance.generate import draw_latency_constraints, random_knn_instance, random_stochastic_instance

    if args.n < 1:
        raise ValueError(f"--n: must be >= 1, got {args.n}")
    if args.kind == "stochastic":
        inst = random_stochastic_instance(args.n, seed=args.seed, k=args.k)
    else:
        inst = random_knn_instance(args.n, k=args.k, seed=args.seed)
        if args.kind == "latency":
            inst = draw_latency_constraints(inst, seed=args.seed)
    if args.output:
        save_instance(inst, args.output)
    else:
        from .instance import instance_to_dict

        print(json.dumps(instance_to_dict(inst), indent=1))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo
    from .demo_processes import check_domain_id

    check_domain_id()
    return run_demo(args)


def _add_noise_args(g) -> None:
    g.add_argument("--speed-cv", type=float, default=None, metavar="CV",
                   help="travel time of an edge: length x X, X log-normal with mean 1 and this CV")
    g.add_argument("--stop-rate", type=float, default=0.0, metavar="R", help="halts per sim s while moving")
    g.add_argument("--stop-mean", type=float, default=0.0, metavar="M", help="mean halt (exponential), sim s")
    g.add_argument("--runs", type=int, default=1000, metavar="N", help="Monte Carlo runs")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="persmon", description="Multi-robot persistent monitoring (plan, evaluate, run).")
    sub = ap.add_subparsers(dest="command", required=True)

    plan = sub.add_parser("plan", help="compute a plan").add_subparsers(dest="plan_kind", required=True)
    pl = plan.add_parser("latency", help="walks meeting latency constraints (chapter 3)")
    _add_instance_args(pl)
    from .latency.planners import ALGORITHMS

    pl.add_argument("--algorithm", default="tsp-spacing", choices=sorted(ALGORITHMS))
    pl.add_argument("--robots", type=int, default=None, help="robot count (default: fewest meeting every r(v))")
    pl.add_argument("--seed", type=int, default=None)
    pl.add_argument("-o", "--output", default=None, help="write the plan JSON here (default: stdout)")
    pl.add_argument("--compact", action="store_true", help="one-line JSON")
    pl.add_argument("--time-limit", type=float, default=60.0,
                    help="exact: seconds before returning the best plan and proven bound (default 60)")
    pl.add_argument("--backend", default="model-check", choices=["model-check", "highs", "cp-sat"],
                    help="exact: our model checker (default) or a time-expanded integer program")
    rk = pl.add_argument_group("planning for noisy travel (latency.robustness)")
    rk.add_argument("--risk", type=float, default=None, metavar="EPS",
                    help="violation probability allowed at every vertex under --speed-cv (inflated-length plan)")
    _add_noise_args(rk)
    rk.add_argument("--mc-seed", type=int, default=0, help="seed of the Monte Carlo that picks the inflation")
    pl.set_defaults(func=cmd_plan_latency)

    pm = plan.add_parser("markov", help="Markov-chain patrols maximising detections (chapter 4)")
    _add_instance_args(pm)
    pm.add_argument("--robots", type=int, required=True)
    pm.add_argument("--objective", default="random", choices=["random", "adversarial-time", "adversarial-vertex"])
    pm.add_argument("--algorithm", default="direct-search", choices=["direct-search", "orienteering-tours"])
    pm.add_argument("--start", default=None, choices=["random", "partition", "orienteering-tours", "best"],
                    help="direct-search start (default: partition with --chains patrol or for adversarial-vertex, "
                         "else random; best: "
                         "that and the orienteering tours, keeping the better)")
    pm.add_argument("--chains", default="patrol", choices=["patrol", "free"],
                    help="patrol (default): only patrol chains, as the distributed agents (irreducible on the "
                         "robot's vertices, every vertex reached within twice the random walk's time); free: the "
                         "thesis' unconstrained ascent, which may park a robot at one vertex (docs/markov-chains.md)")
    pm.add_argument("--max-evaluations", type=int, default=None, metavar="N",
                    help="direct-search: objective evaluations per robot search (default: until converged)")
    pm.add_argument("--seed", type=int, default=None)
    pm.add_argument("-o", "--output", default=None)
    pm.set_defaults(func=cmd_plan_markov)

    ev = sub.add_parser("evaluate", help="exact latencies (walks) or objectives (markov) of a plan")
    _add_instance_args(ev)
    ev.add_argument("plan", help="plan JSON written by `persmon plan`")
    en = ev.add_argument_group("noisy travel with schedule keeping (walk plans; adds 'robustness')")
    _add_noise_args(en)
    en.add_argument("--seed", type=int, default=0, help="Monte Carlo seed")
    en.add_argument("--horizon", type=float, default=None, help="sim s per run (default: 20 x the longest period)")
    ev.set_defaults(func=cmd_evaluate)

    ge = sub.add_parser("generate", help="random instances as the thesis builds them")
    ge.add_argument("kind", choices=["graph", "latency", "stochastic"],
                    help="graph: kNN graph only; latency: + r(v) of 3.6.1; stochastic: + event data of 4.9.1")
    ge.add_argument("--n", type=int, default=20)
    ge.add_argument("--k", type=int, default=4, help="nearest neighbours per vertex")
    ge.add_argument("--seed", type=int, default=None)
    ge.add_argument("-o", "--output", default=None, help=".json or .yaml (default: JSON on stdout)")
    ge.set_defaults(func=cmd_generate)

    from .demo import add_demo_args

    de = sub.add_parser("demo", help="run the default patrol: clock, planner, robots, monitor as processes")
    add_demo_args(de)
    de.set_defaults(func=cmd_demo)

    from .experiment import add_parser as add_experiment

    add_experiment(sub)

    from .runs import add_parsers as add_run_parsers

    add_run_parsers(sub)  # evaluate-bag, export

    from .latency.cli_bound import add_parser as add_bound

    add_bound(sub, _add_instance_args, _load)

    try:
        from .game.cli import add_parser as add_game
    except ImportError:
        add_game = None
    if add_game is not None:
        add_game(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0
    except (InstanceError, MessageError, ValueError, OSError) as exc:
        print(f"persmon: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
