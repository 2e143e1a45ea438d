"""``persmon experiment``: sweeps of maps x strategies x team sizes x seeds x noise x attrition x
communication (issue 21), in the ROS-free library.

* :mod:`.config`: the CONFIG keys, validation (one line naming the bad key), the cells and their ids;
* :mod:`.sim`: ``--engine sim``, the discrete-event simulation of the same system;
* :mod:`.ros`: ``--engine ros``, each cell as ``persmon demo`` runs it;
* :mod:`.metrics`: the results row's metrics from the visits (the monitor's measurement code);
* :mod:`.store`: the append-only, atomic results (``results.jsonl`` -> ``results.csv``, ``.parquet``);
* :mod:`.runner`: one cell, and the sweep (process pool, ros threads, Dask);
* :mod:`.report`: ``report.md`` and the plots.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .config import Cell, Config, load_config, parse_config

__all__ = ["Cell", "Config", "add_parser", "cmd_experiment", "load_config", "parse_config"]


def add_parser(sub) -> None:
    p = sub.add_parser("experiment", help="run a sweep of runs from a YAML config (docs/experiments.md)")
    p.add_argument("config", help="YAML config: maps, algorithms, robots, seeds, ... (lists are swept)")
    p.add_argument("--out", default=None, help="output directory (default: out/experiment/<config name>)")
    p.add_argument("--jobs", type=int, default=None, help="local processes (default: the cores)")
    p.add_argument("--engine", default="sim", choices=["sim", "ros"],
                   help="sim: the discrete-event simulation (default); ros: each cell as persmon demo runs it")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="submit the cells to a Dask distributed scheduler (tcp://host:8786) instead")
    p.set_defaults(func=cmd_experiment)


def cmd_experiment(args: argparse.Namespace) -> int:
    from .report import write_report
    from .runner import run_sweep
    from .store import ResultStore

    cfg = load_config(args.config)
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs: must be >= 1, got {args.jobs}")
    if args.scheduler:
        import importlib.util

        if importlib.util.find_spec("distributed") is None:
            raise ValueError("--scheduler: needs Dask's distributed scheduler, which is not installed "
                             "(pip install 'dask[distributed]')")
    if args.engine == "ros":
        from ..demo_processes import check_domain_id

        check_domain_id()
    out = Path(args.out or Path("out") / "experiment" / Path(args.config).stem)
    cells = cfg.cells()
    print(f"persmon experiment: {len(cells)} cells, engine {args.engine}, "
          + (f"scheduler {args.scheduler}" if args.scheduler else f"{args.jobs or os.cpu_count()} jobs")
          + f", results in {out}", file=sys.stderr, flush=True)
    counts = run_sweep(cfg, out, engine=args.engine, jobs=args.jobs, scheduler=args.scheduler)
    rows = ResultStore(out).table()
    rep = write_report(rows, out, title=f"persmon experiment: {Path(args.config).name}")
    print(f"persmon experiment: {counts['ok']} ok, {counts['failed']} failed, {counts['skipped']} already done"
          + (" (interrupted: run the same command again to finish)" if counts["interrupted"] else "")
          + f"; wrote {out / 'results.csv'}, {rep}", file=sys.stderr)
    if counts["interrupted"]:
        return 130
    return 1 if counts["failed"] else 0
