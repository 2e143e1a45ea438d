"""``persmon bound INSTANCE``: a lower bound on the robots of any plan, as JSON (:mod:`.bounds`)."""

from __future__ import annotations

import argparse
import json


def add_parser(subparsers, add_instance_args, load) -> argparse.ArgumentParser:
    p = subparsers.add_parser("bound", help="lower bound on the robots of ANY plan meeting every r(v)",
                              description="Prints {lower_bound, method, bounds, ...}: the largest of the "
                                          "bounds of persmon_planner.latency.bounds (share, pair, clique, exact "
                                          "one-robot search on the real lengths, model "
                                          "check on a relaxed grid; --horizon: horizon LP and ILP), each valid "
                                          "for every plan, shared vertices and waiting allowed.")
    add_instance_args(p)
    p.add_argument("--time-limit", type=float, default=10.0,
                   help="seconds for the model checker (and horizon programs), default 10")
    p.add_argument("--horizon", action="store_true", help="also the horizon LP and ILP (HiGHS; slow)")
    p.set_defaults(func=lambda args: run(args, load))
    return p


def run(args: argparse.Namespace, load) -> int:
    from .bounds import lower_bound_report

    if args.time_limit is not None and args.time_limit <= 0:
        raise ValueError(f"--time-limit: must be > 0, got {args.time_limit:g}")
    inst = load(args)
    rep = lower_bound_report(inst, time_limit=args.time_limit, horizon=args.horizon)
    rep["runtime_s"] = round(rep["runtime_s"], 4)
    print(json.dumps(rep, indent=1))
    return 0
