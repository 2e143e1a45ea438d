"""``persmon demo --algorithm <strategy>``: one of the field's reactive strategies on persmon's nodes.

The planner publishes a ``reactive`` plan (start vertices, strategy, parameters); every robot decides
its next vertex on arrival (persmon_robot.reactive_role) and talks to the team on ``/persmon/team``
through its comm model (``--comm-loss``, ``--comm-delay``, ``--comm-range``); the monitor measures the
field's idleness and interferences (``summary.json``).  ``--attrition T1,T2,...`` stops the lowest-id
remaining robot at each time; the others go on with the team the monitor reports.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .demo import _key_path, comm_params, pace_args, prepare_record, print_input, run_processes, want_viz
from .scenario import patrol_nodes


def strategy_params(args: argparse.Namespace) -> dict:
    from .plans import strategy_params_json

    return strategy_params_json(args.strategy_params, "--strategy-params")


def drawing_speed(inst) -> float:
    """Map units per sim s at which a base covers an edge's drawing in the edge's length: the median over
    the edges of (distance between the drawn endpoints) / length.  ir-sim drives in map units, and a
    reactive robot does not hold, so at ir-sim's default of 1 unit per s its legs would follow the drawing
    (5.7 units in 5.7 s on grid.graph, whose edges are 76 long) instead of the instance's lengths; the demo
    gives ir-sim this ``max_speed`` so the lengths are the nominal times, as on the kinematic base (0.075
    on grid.graph).  1.0 when no edge has a drawn length and a positive length."""
    import numpy as np

    xy, L = inst.xy, inst.length_matrix
    i, j = np.nonzero(~np.eye(inst.n, dtype=bool) & np.isfinite(L) & (L > 0))
    d = np.hypot(*(xy[i] - xy[j]).T) if i.size else np.zeros(0)
    r = d[d > 0] / L[i, j][d > 0] if i.size else np.zeros(0)
    return float(np.median(r)) if r.size else 1.0


def irsim_reactive_params(inst, radius: float = 0.3) -> tuple[dict, dict]:
    """(base_sim, robot) parameters for a reactive plan on ir-sim bases (persmon_robot.irsim_world,
    irsim_fleet): ``max_speed`` from :func:`drawing_speed`; a goal tolerance of at most 2 % of the shortest
    drawn edge (0.1 on grid.graph); a goal another robot is nearer to reached from ``beside`` it, one
    robot's width plus the tolerance (``2 radius + tolerance``: 0.7 for the default radius); the robot
    counts an arrival only from a base at rest within that distance (``arrive_at_rest``: a base passing
    by is moving), and the world waits up to 5 wall s for each next goal (``await_goal``).  Step 0.25 sim s:
    at full speed a base moves a quarter of a world unit per step, within the tolerance (1.33 world units on
    grid.graph), and the ROS-free legs were as long as at 0.1 (1.03 against 1.02 times the length) in half
    the wall time."""
    tol = min(0.1, 2 * arrival_radius(inst))
    beside = 2 * radius + tol
    base = {"max_speed": drawing_speed(inst), "goal_tolerance": tol, "irsim_beside": beside,
            "report_radius": beside, "await_goal": 5.0, "step_time": 0.25, "irsim_radius": radius}
    return base, {"arrival_radius": beside, "arrive_at_rest": True}


def irsim_patience(specs: list, robots: int, await_goal: float) -> list:
    """The ir-sim world waits up to ``await_goal`` wall s for each robot's next goal in turn, and every robot's
    progress (its odometry's stamp) stands meanwhile: on a loaded machine (a CI run) 4 robots arriving within 3
    sim s of each other held it for over 10 wall s, the clock's stalled-reporter rule and the monitor's stuck
    rule (10 wall s each) fired, and the run was cut.  Both rules wait ``robots * await_goal + 10`` wall s here
    (30 for 4 robots): a hung node is found later, a slow round trip is not taken for one."""
    from .scenario import patient

    return [patient(s, robots * await_goal + 10.0) for s in specs]


def reactive_motion_params(inst, engine: str) -> tuple[dict, dict]:
    """(base_sim, robot) parameters a reactive plan needs on ``motion:=base`` (the demo's and the launch
    file's): on the kinematic engine a robot counts an arrival only at rest within :func:`arrival_radius`;
    on ir-sim, :func:`irsim_reactive_params`."""
    if engine == "irsim":
        return irsim_reactive_params(inst)
    return {}, {"arrival_radius": arrival_radius(inst), "arrive_at_rest": True}


def arrival_radius(inst) -> float:
    """A reactive robot leaves a vertex as soon as it has arrived, so it must not count an arrival before the
    base is there: with the default radius (0.5) a base turning back from within it would start its next goal
    part-way along the edge (and base_sim times a goal from off a vertex by its straight-line distance, not
    the edge's length).  The kinematic base reports the exact moment it reaches a vertex: 1 % of the shortest
    distance between two neighbours' positions."""
    import numpy as np

    xy = inst.xy
    L = inst.length_matrix
    i, j = np.nonzero(~np.eye(inst.n, dtype=bool) & np.isfinite(L))
    d = np.hypot(*(xy[i] - xy[j]).T) if i.size else np.zeros(0)
    d = d[d > 0]
    return 0.01 * float(d.min()) if d.size else 0.01


def reactive_pace(args: argparse.Namespace, inst) -> dict:
    """The clock's pace; a lockstep window of at most half the shortest edge: robots decide on what they
    have heard, and a robot may run at most the window ahead of the slowest, so a peer's message sent
    before ``t - window`` has reached it when it decides at ``t`` (a wide window would let a robot make
    many decisions before hearing any)."""
    import numpy as np

    pace = pace_args(args)
    L = inst.length_matrix
    off = ~np.eye(inst.n, dtype=bool) & np.isfinite(L) & (L > 0)
    if off.any():
        pace["window"] = min(pace["window"], 0.5 * float(L[off].min()))
    return pace


def run_reactive_demo(args: argparse.Namespace, inst, inst_path: str) -> int:
    from .strategies import REACTIVE_ALGORITHMS

    if args.algorithm not in REACTIVE_ALGORITHMS:
        raise ValueError(f"--algorithm: --kind reactive needs one of {', '.join(REACTIVE_ALGORITHMS)}, "
                         f"got {args.algorithm!r}")
    if args.motion == "ideal" and (args.speed_cv or args.stop_rate or args.stop_mean):
        raise ValueError("--speed-cv/--stop-rate/--stop-mean: only with --motion base")
    if args.motion == "ideal" and args.engine != "kinematic":
        raise ValueError("--engine: only with --motion base")
    if args.risk:
        raise ValueError("--risk: for walk plans; a reactive strategy plans no walks")
    if args.distributed or args.online:
        raise ValueError("--distributed/--online: for Markov plans")
    if args.engine == "irsim":
        import importlib.util

        if importlib.util.find_spec("irsim") is None:
            raise ValueError("--engine irsim: needs the ir-sim package (pip install ir-sim), which is not installed")
    given = getattr(args, "plan_file", None)  # --plan FILE: a reactive plan, checked against the instance
    robots = len(given.robots) if given is not None else (args.robots or 2)
    duration = args.duration or 3600.0
    out = Path(args.out)
    comm = comm_params(args)
    sp = strategy_params(args)
    from .demo_processes import attrition_params

    att = attrition_params(args, robots, duration)
    base_extra, robot_extra = reactive_motion_params(inst, args.engine) if args.motion == "base" else ({}, {})
    rp = {}
    for k in range(robots):
        rp[k] = {**comm, **att.get(k, {})}
        if args.motion == "base":
            rp[k]["stall_timeout"] = max(60.0, 2 * (args.speed or 1000.0))
            rp[k].update(robot_extra)
    base_params = {"speed_cv": float(args.speed_cv), "stop_rate": float(args.stop_rate),
                   "stop_mean": float(args.stop_mean), "engine": args.engine, **base_extra}
    pace = reactive_pace(args, inst)
    specs = patrol_nodes(robots=robots, instance=inst_path, kind="reactive", algorithm=args.algorithm,
                         seed=int(getattr(args, "seed", 0) or 0),
                         speed=args.speed, stop_at=duration, output_dir=str(out.resolve()),
                         report_period=duration / 20, **pace, motion=args.motion, base_params=base_params,
                         planner_params={"params": json.dumps(sp)} if given is None else
                         {"plan_file": str(Path(args.plan).resolve())}, robot_params=rp,
                         monitor_params={"interference_distance": float(args.interference_distance)},
                         team_key_file=_key_path(args), record=prepare_record(args, out), viz=want_viz(args))
    if args.motion == "base" and args.engine == "irsim":
        specs = irsim_patience(specs, robots, float(base_params["await_goal"]))
    print(f"persmon demo: {inst.name} ({inst.n} vertices), reactive {args.algorithm}, {robots} robots, "
          f"{duration:g} sim s at {args.speed or 'max'}x, motion {args.motion}"
          + (f" (speed_cv {args.speed_cv:g})" if args.motion == "base" else "")
          + f"; comm loss {comm['comm_loss']:g} delay {comm['comm_delay']:g} range {comm['comm_range']:g}"
          + (f"; attrition at {', '.join(f'{t:g}' for t in args.attrition)}" if args.attrition else "")
          + f"; {len(specs)} processes", flush=True)
    code, s = run_processes(args, specs, out, robots)
    if s is None:
        return code or 1
    print_input(s)
    print_idleness(s)
    for st in s.get("status", []):
        if st["event"] in ("robot_lost", "robot_back", "replan"):
            print(f"monitor: t={st['time']:g} {st['event']} " + ", ".join(f"{k}={v}" for k, v in st.items()
                                                                         if k not in ("event", "time")))
    print(f"wrote {out / 'visits.csv'}, {out / 'summary.json'}")
    return code


def print_idleness(s: dict) -> None:
    """The idleness table (per vertex mean, stddev, counted visits) and the graph's figures."""
    idl = s.get("idleness")
    if not idl:
        print("monitor: no idleness block (no visits)")
        return
    print(f"\n{'vertex':>8} {'mean idleness':>14} {'stddev':>9} {'visits':>7}")
    for vid, e in idl["vertices"].items():
        print(f"{vid:>8} {e['mean']:>14.1f} {e['stddev']:>9.1f} {e['visits']:>7}")

    def f(x):
        return "-" if x is None else f"{x:.1f}"

    print(f"\nidleness: avg {f(idl['avg'])}, median {f(idl['median'])}, stddev {f(idl['stddev'])}, worst avg "
          f"{f(idl['worst_avg'])}; over all {idl['intervals']} intervals min {f(idl['min'])}, avg "
          f"{f(idl['global_avg'])}, stddev {f(idl['global_stddev'])}, max {f(idl['max'])}; cycles {idl['cycles']}")
    it = s.get("interferences") or {}
    print(f"monitor: {s['visits']} visits up to t={s['time']:g}; interferences (within {it.get('distance')}): "
          f"{it.get('count')}")
