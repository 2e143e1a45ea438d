"""``persmon demo``: the default patrol end to end, every node its own process.

Starts the clock, the planner, R robots and the monitor (the list of ``scenario.patrol_nodes``),
runs ``--duration`` simulated seconds at ``--speed`` x real time, stops them all, prints the
table (vertex, r(v), max latency observed by the monitor, predicted by ``persmon evaluate``) and
writes ``patrol.png`` (walks on the graph, latency over time) to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from persmon_msgs_json import Plan

from .demo_processes import (  # noqa: F401 (re-exported: the demo's process API)
    _sim_time,
    attrition_params,
    default_timeout,
    launch,
    run_processes,
    stop,
    wait_caught_up,
    wait_ready,
)
from .instance import load_instance
from .scenario import default_instance_path, fleets, patrol_nodes, robots_per_process


def add_demo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--instance", default="", help="instance file (default: the shipped one)")
    p.add_argument("--kind", default="walks", choices=["walks", "markov", "reactive"],
                   help="latency walks, Markov chains, or a reactive strategy (inferred from --algorithm)")
    p.add_argument("--plan", default="", metavar="FILE",
                   help="run this plan (JSON of 'persmon plan': walks, Markov chains or reactive) on the instance "
                        "instead of planning; refused, naming the field, if its vertices or robots do not fit the "
                        "instance")
    p.add_argument("--algorithm", default="",
                   help="planner (walks: default orienteering-greedy; markov: default regions) or one of the field's "
                        "reactive strategies (random, cr, hcr, hpcc, cgg, msp, gbs, sebs, cbls, dtag, dtap, ahpa; "
                        "docs/reactive-strategies-on-robots.md)")
    p.add_argument("--distributed", action="store_true",
                   help="markov: the robots improve their chains by token passing (thesis 4.7)")
    p.add_argument("--chain-search", action=argparse.BooleanOptionalAction, default=True,
                   help="with --distributed: each token holder also improves its own chain with Algorithm 5 "
                        "(default). Measured on two 20-vertex 4.9.1 instances it reached 1.07-1.12 x the "
                        "centralised ascent's f against 0.90-0.96 x without, at about 5 x the computing time; "
                        "--no-chain-search for many robots or large regions, where each search is slow")
    p.add_argument("--objective", default="random", choices=["random", "adversarial-time", "adversarial-vertex"])
    p.add_argument("--event-rate", type=float, default=1.0, help="markov: events per sim s per unit psi")
    p.add_argument("--online", action="store_true",
                   help="markov: the estimator node learns psi and durations from the robots' detection reports "
                        "and publishes changes (thesis 4.7)")
    p.add_argument("--change-at", type=float, default=0.0, metavar="T",
                   help="markov: at sim time T multiply every vertex's true psi and event duration (see below)")
    p.add_argument("--change-psi", type=float, default=1.0, metavar="F", help="with --change-at: psi factor")
    p.add_argument("--change-duration", type=float, default=1.0, metavar="F",
                   help="with --change-at: event-duration factor")
    p.add_argument("--robots", type=int, default=0, help="robots (default: fewest meeting every r(v))")
    p.add_argument("--duration", type=float, default=0.0,
                   help="simulated seconds (default: 3 x the time each vertex's visit pattern takes to repeat, >= 600)")
    p.add_argument("--speed", type=_speed, default=60.0,
                   help="simulated seconds per wall second; 'max': as fast as the nodes keep up (--pace lockstep)")
    p.add_argument("--pace", default="", choices=["", "free", "lockstep"],
                   help="clock pace: free (default) or lockstep (never more than --window ahead of the nodes' "
                        "progress; the default with --speed max)")
    p.add_argument("--window", type=float, default=1000.0,
                   help="lockstep: sim s the clock may run ahead of the slowest node (each catch-up costs every "
                        "node a few wake-ups, so a small window is slow on a loaded machine)")
    p.add_argument("--out", default="out/demo", help="directory for visits.csv, summary.json, patrol.png")
    p.add_argument("--timeout", type=float, default=None,
                   help="wall seconds before giving up (default: 1.5 x duration / speed + 60 s for start-up)")
    p.add_argument("--plot", action=argparse.BooleanOptionalAction, default=True,
                   help="draw the run's figures into --out at the end (patrol.png; Markov runs partition.png, "
                        "markov_maps.png, online.png; default on); --no-plot for scripted runs that read the "
                        "CSV and JSON only (matplotlib's import and the drawing are about 1.3 CPU s)")
    p.add_argument("--viz", action=argparse.BooleanOptionalAction, default=None,
                   help="start the viz node (/persmon/markers for RViz or Foxglove; default: with --record only, "
                        "as it is one more process on the machine)")
    p.add_argument("--visit-readers", type=int, default=0, metavar="N",
                   help="readers of /persmon/visits outside the team (your own logger, a test's subscriber) that "
                        "each robot waits for before its first visit, so they hear every visit (default 0)")
    p.add_argument("--start-after", default="", metavar="FILE",
                   help="simulated time starts only once FILE exists too: a program outside the team creates it "
                        "when its readers have matched the team's writers (a DDS reader matched late misses what "
                        "was sent before; with --visit-readers)")
    p.add_argument("--record", action="store_true",
                   help="also record every persmon topic, /clock, the markers and poses as a rosbag2 bag "
                        "(MCAP) in <out>/bag (see persmon evaluate-bag, persmon export)")
    p.add_argument("--drain-timeout", type=float, default=60.0,
                   help="wall s to wait, after the clock stopped, for the monitor to hold every visit")
    b = p.add_argument_group("driving bases (walks): robots send goal_pose / read odom of a base_sim each")
    b.add_argument("--motion", default="ideal", choices=["ideal", "base"],
                   help="ideal: positions are a function of time; base: drive simulated bases with schedule keeping")
    b.add_argument("--speed-cv", type=float, default=0.0, metavar="CV", help="base: CV of each edge's travel time")
    b.add_argument("--stop-rate", type=float, default=0.0, metavar="R", help="base: halts per sim s while moving")
    b.add_argument("--stop-mean", type=float, default=0.0, metavar="M", help="base: mean halt, sim s")
    b.add_argument("--engine", default="kinematic", choices=["kinematic", "irsim"],
                   help="base simulator: kinematic (the exact noise model, one process per robot) or irsim "
                        "(ir-sim: turning, acceleration, robots steering around each other; one process, "
                        "needs pip install ir-sim; at most ~30x real time)")
    b.add_argument("--arrival-radius", type=float, default=0.5, metavar="D",
                   help="base: a vertex counts as reached within this distance (a tiny one: the exact arrival)")
    b.add_argument("--risk", type=float, default=0.0, metavar="EPS",
                   help="plan for violation probability <= EPS at every vertex under the noise above")
    p.add_argument("--lose-robot", type=int, default=None, metavar="K",
                   help="kill robot K's process mid-run (SIGKILL) to show loss detection and re-planning")
    p.add_argument("--team-key", default="", metavar="FILE",
                   help="sign and verify every message with this team key (HMAC-SHA256; make one with "
                        "'python -m persmon_msgs_json.auth FILE'; default: a fresh random key for the run, "
                        "<out>/team.key, mode 0600)")
    p.add_argument("--no-auth", action="store_true",
                   help="no team key: the nodes accept unsigned messages (anyone on the ROS domain can forge "
                        "visits, plans and commands)")
    p.add_argument("--respawn", action="store_true",
                   help="start a node that dies again (not the clock), and report each restart; the monitor resumes "
                        "its record, the planner its plan in force, a robot its schedule (docs/reliability.md)")
    p.add_argument("--robots-per-process", type=int, default=None, metavar="K",
                   help="host K robot nodes in each persmon-fleet process (one executor; each robot still its own "
                        "node, namespace, parameters and liveliness); default: one process per robot while the "
                        "robots fit the cores, else (walks) the robots spread evenly over one fleet per core")
    p.add_argument("--lose-at", type=float, default=None, metavar="T",
                   help="simulated time of the kill (default: a third of the duration)")
    p.add_argument("--attrition", type=_times, default=[], metavar="T1,T2,...",
                   help="at each simulated time stop the lowest-id remaining robot (SIGKILL; as patrolling_sim's "
                        "attrition_times), on top of --lose-robot")
    c = p.add_argument_group("what robots tell each other (strategy messages, heartbeats and tokens; not the visits)")
    c.add_argument("--comm-loss", type=float, default=0.0, metavar="P",
                   help="probability that a receiving robot drops a message from another robot")
    c.add_argument("--comm-delay", type=float, default=0.0, metavar="S", help="sim s before a robot acts on it")
    c.add_argument("--comm-range", type=float, default=0.0, metavar="D",
                   help="a robot hears another only within D map units (0: unlimited)")
    p.add_argument("--seed", type=int, default=0,
                   help="the planner's seed; robot k's streams (Markov sampling, reactive tie-breaks and comm loss) "
                        "and its base's noise are seed x 100 + k; reactive: also the start vertices' spread")
    p.add_argument("--strategy-params", default="{}", metavar="JSON",
                   help="reactive strategies: their parameters, a JSON object (docs/strategies.md)")
    p.add_argument("--interference-distance", type=float, default=2.0, metavar="D",
                   help="the monitor counts an interference when two robots come within D map units (default 2)")


def _times(text: str) -> list[float]:
    """``--attrition``: comma-separated simulated times >= 0."""
    out = []
    for part in text.split(","):
        try:
            t = float(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected simulated times T1,T2,..., got {part!r}") from None
        if not t >= 0 or t == float("inf"):
            raise argparse.ArgumentTypeError(f"expected simulated times >= 0, got {part!r}")
        out.append(t)
    return sorted(out)


def comm_params(args: argparse.Namespace) -> dict[str, float]:
    """The robots' comm model parameters (checked here: a clear error before any node starts)."""
    out = {"comm_loss": float(args.comm_loss), "comm_delay": float(args.comm_delay),
           "comm_range": float(args.comm_range)}
    if not 0 <= out["comm_loss"] <= 1:
        raise ValueError(f"--comm-loss: a probability in [0, 1], got {args.comm_loss}")
    for k in ("comm_delay", "comm_range"):
        if not 0 <= out[k] < float("inf"):
            raise ValueError(f"--{k.replace('_', '-')}: expected a finite number >= 0, got {out[k]}")
    return out


def _speed(text: str) -> float:
    """``--speed``: a positive number, or ``max`` (0: unlimited, lockstep)."""
    if text == "max":
        return 0.0
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'max', got {text!r}") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number > 0 or 'max', got {text!r}")
    return v


def in_fleets(args: argparse.Namespace, specs, robots: int):
    """The node list with the robots grouped into fleet processes (``--robots-per-process``); a robot
    ``--lose-robot`` kills keeps a process of its own (killing a fleet would lose all its robots)."""
    k = robots_per_process(robots, getattr(args, "robots_per_process", None), kind=getattr(args, "kind", "walks"))
    lose = getattr(args, "lose_robot", None)
    return fleets(specs, k, keep=() if lose is None else (int(lose),))


def pace_args(args: argparse.Namespace) -> dict:
    """The clock's pace and window for ``patrol_nodes`` (``--speed max`` needs lockstep), and the readers of
    visits outside the team (``--visit-readers``) the robots wait for before simulated time's first visits."""
    pace = args.pace or ("lockstep" if args.speed == 0 else "free")
    if args.speed == 0 and pace != "lockstep":
        raise SystemExit("persmon demo: --speed max needs --pace lockstep")
    readers = int(getattr(args, "visit_readers", 0))
    if readers < 0:
        raise SystemExit(f"persmon demo: --visit-readers: expected 0 or more, got {readers}")
    return {"pace": pace, "window": float(args.window), "extra_visit_readers": readers}


def read_visits(path: Path, inst) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v, a, d = [], [], []
    with open(path) as fh:
        for row in csv.DictReader(fh):
            v.append(inst.idx(row["vertex"]))
            a.append(float(row["arrive"]))
            d.append(float(row["depart"]))
    return np.asarray(v, dtype=int), np.asarray(a), np.asarray(d)


def want_viz(args: argparse.Namespace) -> bool:
    """``--viz``, by default on exactly when recording (the bag then holds the markers)."""
    v = getattr(args, "viz", None)
    return bool(getattr(args, "record", False)) if v is None else bool(v)


def prepare_record(args: argparse.Namespace, out: Path) -> str:
    """The bag directory for ``--record`` (an old one is removed: rosbag2 never overwrites), or ''."""
    import shutil

    if not getattr(args, "record", False):
        return ""
    bag = out.resolve() / "bag"
    if bag.exists():
        shutil.rmtree(bag)
    return str(bag)


def run_markov_demo(args: argparse.Namespace, inst, inst_path: str) -> int:
    """Markov chains on the nodes: detections against f, and with ``--distributed`` the token-passing
    local moves (4.7) improving the team objective; writes the final partition (figure 4.6)."""
    from .plans import plan_to_chains
    from .plotting import save_partition_figure
    from .stochastic.api import MarkovPolicy, evaluate_markov

    plan_file = getattr(args, "plan_file", None)
    robots = len(plan_file.robots) if plan_file is not None else (args.robots or 3)
    algorithm = args.algorithm or "regions"
    duration = args.duration or 4000.0
    att = attrition_params(args, robots, duration)
    out = Path(args.out)
    specs = patrol_nodes(robots=robots, instance=inst_path, kind="markov", algorithm=algorithm, seed=args.seed,
                         objective=args.objective, speed=args.speed, stop_at=duration,
                         output_dir=str(out.resolve()), report_period=duration / 20,
                         distributed=args.distributed, chain_search=args.chain_search, event_rate=args.event_rate,
                         estimate=args.online, record=prepare_record(args, out), viz=want_viz(args),
                         **pace_args(args),
                         world_params={"change_at": float(args.change_at),
                                       "change_psi_factor": float(args.change_psi),
                                       "change_duration_factor": float(args.change_duration)},
                         robot_params={k: {**comm_params(args), **att.get(k, {})} for k in range(robots)},
                         monitor_params={"interference_distance": float(args.interference_distance)},
                         planner_params=None if plan_file is None else {"plan_file": str(Path(args.plan).resolve())},
                         team_key_file=_key_path(args))
    specs = in_fleets(args, specs, robots)
    print(f"persmon demo: {inst.name} ({inst.n} vertices), markov/{algorithm}, {robots} robots"
          f"{', distributed local moves' if args.distributed else ''}, {duration:g} sim s at {args.speed or 'max'}x",
          flush=True)
    code, s = run_processes(args, specs, out, robots)
    if s is None:
        return code or 1
    print_input(s)
    summary_path = out / "summary.json"
    first = Plan.from_json(s["plans"][0])
    f0 = evaluate_markov(inst, [MarkovPolicy(v, P) for v, P in plan_to_chains(inst, first).values()])
    det = s.get("detections") or {}
    dist = s.get("distributed") or {}
    obj = dist.get("objective") or []
    print(f"\nplan f = {f0['expected_reward']:.4f} (f2 {f0['f2']:.4f}, f3 {f0['f3']:.4f}) of "
          f"{f0['total_reward']:.4f} available")
    if obj:
        print(f"{'time':>8} {'f':>9} {'f2':>9} {'f3':>9} {'messages':>9} {'round':>6}")
        for rec in obj:
            print(f"{rec['time']:>8.1f} {rec['f']:>9.4f} {rec['f2']:>9.4f} {rec['f3']:>9.4f} "
                  f"{rec['messages']:>9} {rec['round']:>6}")
        print(f"distributed: {len(obj)} adopted moves, {dist['messages']} token messages, {dist['rounds']} rounds, "
              f"converged: {dist['converged']}")
    if det.get("events"):
        lo, hi = det["f_ci95"]
        f_final, f_avg = team_f(f0["expected_reward"], obj, float(first.start_time), float(s["time"]))
        print(f"events: {det['events']} decided, {det['detected']} detected; observed reward rate / rate = "
              f"{det['f_estimate']:.4f} (95 % CI {lo:.4f} .. {hi:.4f}); predicted f of the team's final agreed "
              f"chains {f_final:.4f}" + (f", averaged over the run as the chains changed {f_avg:.4f} (the one "
                                         f"to compare), at the start {f0['expected_reward']:.4f}" if obj else ""))
    if args.online:
        from .plotting import save_online_figure

        params = [e for e in s.get("status", []) if e.get("event") == "params"]
        print(f"online: {len(params)} parameter updates" + ("" if not params else f", the last at t="
              f"{params[-1]['time']:g}: {online_changes(inst, params[-1])}"))
        if getattr(args, "plot", True):
            print(f"wrote {save_online_figure(out / 'online.png', inst, params, args.change_at or None, duration)}")
    if not getattr(args, "plot", True):
        print(f"wrote {out / 'visits.csv'}, {summary_path}")
        return code
    team = obj[-1]["partition"] if obj else {str(r.robot): r.vertices for r in first.robots}
    png = save_partition_figure(out / "partition.png", inst, {int(r): [inst.idx(v) for v in vs]
                                                              for r, vs in team.items()})
    maps = save_markov_run_maps(out, inst, first, f0, det, float(s["time"]), moved=bool(obj))
    print(f"wrote {png}, {maps}, {summary_path}")
    return code


def _key_path(args: argparse.Namespace) -> str:
    """The run's team key file, absolute: ``--team-key`` (checked here, so a bad file fails before any node
    starts), '' with ``--no-auth``, else a fresh random key in ``<out>/team.key`` (mode 0600), so a demo is
    authenticated by default (issue 23: a flood of unsigned visits and commands for real robot ids got robots
    declared lost and the team re-planned)."""
    from persmon_msgs_json.auth import load_key, write_key

    if getattr(args, "no_auth", False):
        if args.team_key:
            raise ValueError("--no-auth and --team-key: choose one")
        return ""
    if args.team_key:
        load_key(args.team_key)  # ValueError naming the file
        return str(Path(args.team_key).resolve())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out.resolve() / "team.key"
    path.unlink(missing_ok=True)  # a key of an earlier run (and its mode) is not reused
    write_key(path)
    return str(path)


def print_input(summary: dict) -> None:
    """One line on what the monitor refused (malformed, too large, unauthenticated)."""
    inp = summary.get("input") or {}
    if not inp.get("refused") and not inp.get("errors"):
        return
    auth = inp.get("auth")
    print(f"monitor input: {inp['accepted']} messages accepted, {inp['refused']} refused, {inp['errors']} errors"
          + ("" if auth is None else f"; authentication: {auth['unsigned']} unsigned, {auth['forged']} forged, "
             f"{auth['replayed']} replayed dropped"))


def save_markov_run_maps(out: Path, inst, plan: Plan, ev: dict, det: dict, t_end: float, moved: bool) -> Path:
    """``markov_maps.png``: observed visit frequency and detection rate per vertex beside the
    predicted ones (of the plan at the start: with adopted local moves the chains changed later)."""
    from .plans import plan_to_chains
    from .plotting import predicted_visit_rates, save_markov_maps

    v, a, _ = read_visits(out / "visits.csv", inst)
    start = float(plan.start_time)
    span = max(t_end - start, 1e-9)
    obs_visits = np.bincount(v[a >= start], minlength=inst.n) / span
    per = det.get("per_vertex") or {}
    obs_det = np.array([per[str(vid)]["detected"] / per[str(vid)]["events"]
                        if str(vid) in per and per[str(vid)]["events"] else np.nan for vid in inst.ids])
    pred_det = np.asarray(ev.get("detection", np.full(inst.n, np.nan)), dtype=float)
    path = save_markov_maps(out / "markov_maps.png", inst, obs_visits,
                            predicted_visit_rates(inst, list(plan_to_chains(inst, plan).values())), obs_det, pred_det)
    if moved:
        print("persmon demo: markov_maps.png predicts from the plan at the start; the adopted local moves "
              "changed the chains after it", flush=True)
    return path


def team_f(f_start: float, adopted: list[dict], start: float, end: float) -> tuple[float, float]:
    """The predicted f of the team's last agreed chains, and its time average over ``[start, end]``
    (f of the chains in force, piecewise constant between adopted moves): what the observed reward
    rate of a run whose chains changed should be compared with."""
    times = [start] + [max(start, float(r["time"])) for r in adopted] + [end]
    fs = [f_start] + [float(r["f"]) for r in adopted]
    span = end - start
    avg = sum(f * max(0.0, b - a) for f, a, b in zip(fs, times[:-1], times[1:])) / span if span > 0 else fs[-1]
    return fs[-1], avg


def online_changes(inst, params: dict) -> str:
    """The vertices whose published psi or duration scale differs from the instance by more than 10 %."""
    parts = []
    for vid, val in (params.get("psi") or {}).items():
        base = float(inst.psi[inst.idx(vid)])
        if abs(val - base) > 0.1 * base:
            parts.append(f"psi({vid}) {base:.3g} -> {val:.3g}")
    for vid, val in (params.get("duration_scale") or {}).items():
        if abs(val - 1.0) > 0.1:
            parts.append(f"duration({vid}) x{val:.2f}")
    return ", ".join(parts) or "no change above 10 %"


def pattern_period(inst, walks) -> float:
    """How long until every vertex's visit pattern repeats: per vertex, the lcm of the periods of
    the walks that visit it (a partitioned plan needs only its own walk's period), maximised."""
    from .latency.walks import _common_period, expand

    scheds = [expand(inst, w) for w in walks]
    out = 0.0
    for v in range(inst.n):
        per = [s.period for s in scheds if v in set(s.vertex.tolist())]
        H = _common_period(per) if per else 0.0
        out = max(out, H if H is not None else max(per))
    return out


def report_base_run(inst, walks, noise, v, a, d, horizon: float, summary: dict) -> dict:
    """Observed fraction of gaps over r(v) against the Monte Carlo's violation probability; stalls and lateness."""
    from .latency.robustness import evaluate_robustness, observed_violations

    ex, cnt = observed_violations(inst, v, a, d, horizon)
    rb = evaluate_robustness(inst, walks, noise, runs=300, seed=1, horizon=horizon)
    pred = rb["violation_probability"]
    exp = sum(cnt[k] * (pred[str(inst.ids[k])] or 0.0) for k in range(inst.n))
    print(f"\nbase motion: {int(ex.sum())} of {int(cnt.sum())} gaps between visits exceeded r(v) "
          f"(fraction {ex.sum() / max(cnt.sum(), 1):.4f}); the Monte Carlo of the same noise predicts "
          f"{exp:.1f} (max violation probability {rb['max_violation_probability']:.4f})")
    worst = [(str(inst.ids[k]), int(ex[k]), int(cnt[k]), pred[str(inst.ids[k])]) for k in range(inst.n) if ex[k]]
    if worst:
        print("  per vertex (exceeded / gaps, predicted p): "
              + ", ".join(f"{vid}: {e}/{c} ({p:.3f})" for vid, e, c, p in worst))
    stalls = [s for s in summary.get("status", []) if s.get("event") == "stalled"]
    print(f"  stalled events: {len(stalls)}")
    out = {"violations": int(ex.sum()), "gaps": int(cnt.sum()), "predicted_violations": exp,
           "max_violation_probability": rb["max_violation_probability"], "stalled": len(stalls)}
    summary["base"] = out
    return out


def run_demo(args: argparse.Namespace) -> int:
    from .latency.planners import plan_latency
    from .plans import evaluate_walk_plan, plan_to_walks
    from .plotting import save_patrol_figure

    inst_path = args.instance or str(default_instance_path())
    inst = load_instance(inst_path)
    inst.require_connected()
    args.plan_file = None
    if getattr(args, "plan", ""):
        from .plan_file import load_plan_file

        args.plan_file = load_plan_file(args.plan, inst, robots=args.robots)  # ValueError naming the field
        args.kind = args.plan_file.kind
        if args.kind == "reactive":
            args.algorithm = args.plan_file.algorithm
    if args.kind == "markov":
        return run_markov_demo(args, inst, inst_path)
    from .strategies import REACTIVE_ALGORITHMS

    if args.kind == "reactive" or args.algorithm in REACTIVE_ALGORITHMS:
        from .demo_reactive import run_reactive_demo

        return run_reactive_demo(args, inst, inst_path)
    from .latency.robustness import NoiseModel, plan_latency_robust
    from .latency.walks import expand

    args.algorithm = args.algorithm or "orienteering-greedy"
    if args.motion == "ideal" and (args.speed_cv or args.stop_rate or args.stop_mean):
        raise ValueError("--speed-cv/--stop-rate/--stop-mean: only with --motion base")
    if args.motion == "ideal" and args.engine != "kinematic":
        raise ValueError("--engine: only with --motion base")
    if args.engine == "irsim":  # a clear error now rather than a base_sim process dying at start-up
        import importlib.util

        if importlib.util.find_spec("irsim") is None:
            raise ValueError("--engine irsim: needs the ir-sim package (pip install ir-sim), which is not installed")
    noise = NoiseModel(args.speed_cv, args.stop_rate, args.stop_mean)
    planner_params = {}
    out = Path(args.out)
    if args.plan:
        plan_path = Path(args.plan).resolve()
        if not plan_path.is_file():
            raise ValueError(f"--plan: {args.plan!r}: no such file")
        given = Plan.from_json(plan_path.read_text())
        if given.kind != "walks":
            raise ValueError(f"--plan: a walk plan is needed, got kind {given.kind!r}")
        pre_walks = list(plan_to_walks(inst, given).values())
        robots = len(pre_walks)
        planner_params = {"plan_file": str(plan_path)}
        print(f"persmon demo: running the plan in {args.plan} ({robots} robots)", flush=True)
        if args.risk:  # re-plans after a loss keep the noise model
            planner_params.update(risk=float(args.risk), speed_cv=noise.speed_cv, stop_rate=noise.stop_rate,
                                  stop_mean=noise.stop_mean)
    elif args.risk:
        from .plans import walks_to_plan

        rp = plan_latency_robust(inst, args.algorithm, noise, args.risk, robots=args.robots or None, seed=0)
        pre_walks, robots = rp.walks, rp.robots
        out.mkdir(parents=True, exist_ok=True)
        plan_path = (out / "plan.json").resolve()
        plan_path.write_text(walks_to_plan(inst, rp.walks, info={"algorithm": args.algorithm, "risk": args.risk,
                                                                  "inflation": rp.inflation}).to_json())
        # the planner node publishes this plan, and its re-plans after a loss keep the noise model
        planner_params = {"plan_file": str(plan_path), "risk": float(args.risk), "speed_cv": noise.speed_cv,
                          "stop_rate": noise.stop_rate, "stop_mean": noise.stop_mean}
        print(f"persmon demo: --risk {args.risk:g}: lengths inflated by {rp.inflation:g} for the plan, "
              f"{robots} robots ({rp.robots_nominal} for exact travel)", flush=True)
    else:
        pre = plan_latency(inst, args.algorithm, robots=args.robots or None)
        pre_walks, robots = pre.walks, pre.robots
    if args.duration:
        duration = args.duration
    elif args.motion == "base":  # noisy travel has no repeating pattern: a few longest periods
        duration = max(600.0, 3 * max(expand(inst, w).period for w in pre_walks))
    else:
        duration = max(600.0, 3 * pattern_period(inst, pre_walks))
    out = Path(args.out)
    stall = {"stall_timeout": max(60.0, 2 * (args.speed or 1000.0)),
             "arrival_radius": float(args.arrival_radius)} if args.motion == "base" else {}
    att = attrition_params(args, robots, duration)
    base_params = {"speed_cv": noise.speed_cv, "stop_rate": noise.stop_rate, "stop_mean": noise.stop_mean,
                   "engine": args.engine}
    specs = patrol_nodes(robots=robots, instance=inst_path, algorithm=args.algorithm, speed=args.speed, seed=args.seed,
                         stop_at=duration, output_dir=str(out.resolve()),
                         report_period=duration / (100 if args.lose_robot is not None else 20), **pace_args(args),
                         motion=args.motion, base_params=base_params, planner_params=planner_params,
                         # a base silent for 2 wall s counts as stalled, however fast the clock runs
                         robot_params={k: {**comm_params(args), **stall, **att.get(k, {})} for k in range(robots)},
                         monitor_params={"interference_distance": float(args.interference_distance)},
                         team_key_file=_key_path(args),
                         record=prepare_record(args, out), viz=want_viz(args))
    specs = in_fleets(args, specs, robots)
    print(f"persmon demo: {inst.name} ({inst.n} vertices), {args.algorithm}, {robots} robots, "
          f"{duration:g} sim s at {args.speed or 'max'}x, motion {args.motion}"
          + (f" (engine {args.engine}, speed_cv {noise.speed_cv:g}, stop_rate {noise.stop_rate:g}, "
             f"stop_mean {noise.stop_mean:g})"
             if args.motion == "base" else "") + f"; {len(specs)} processes"
          + (f" ({sum(len(s_.members) for s_ in specs)} robots in {sum(bool(s_.members) for s_ in specs)} fleets)"
             if any(s_.members for s_ in specs) else ""), flush=True)
    code, summary = run_processes(args, specs, out, robots)
    if summary is None:
        return code or 1
    summary_path = out / "summary.json"
    print_input(summary)
    plan = Plan.from_json(summary["plan"])
    pred = evaluate_walk_plan(inst, plan)
    observed = {str(v["vertex"]): v for v in summary["latency"]["vertices"]}
    rec = summary.get("recovery")
    after = rec["observed"] if rec else None
    print(f"\n{'vertex':>8} {'r(v)':>8} {'observed max':>13} {'predicted':>10} {'visits':>7}"
          + (f" {'after re-plan':>14}" if after else ""))
    worst = 0.0
    for vid in inst.ids:
        o = observed[str(vid)]
        p = pred["latency"][str(vid)]
        r = pred["constraint"][str(vid)]
        om = o["maximum"]
        if om is not None and p is not None:
            worst = max(worst, abs(om - p))
        fmt = lambda x: "-" if x is None else f"{x:g}"  # noqa: E731
        print(f"{str(vid):>8} {fmt(r):>8} {fmt(om):>13} {fmt(p):>10} {o['visits']:>7}"
              + (f" {fmt(after[str(vid)]):>14}" if after else ""))
    print(f"\nmonitor: {summary['visits']} visits up to t={summary['time']:g}; max |observed - predicted| = "
          f"{worst:g}; violations observed: {summary['latency']['violations'] or 'none'}; "
          f"plan feasible: {pred['feasible']}")
    for st in summary.get("status", []):
        if st["event"] in ("robot_lost", "robot_back", "replan"):
            print(f"monitor: t={st['time']:g} {st['event']} " + ", ".join(f"{k}={v}" for k, v in st.items()
                                                                             if k not in ("event", "time")))
    if rec:
        print(f"after re-plan {rec['plan_id']} (robots {rec['robots']}, start t={rec['start_time']:g}): every vertex "
              f"visited again: {rec['every_vertex_visited_after']}; max latency from t={rec['steady_from']:g}: "
              f"observed {rec['observed_max_latency']}, predicted {rec.get('predicted_max_latency')}")
    v, a, d = read_visits(out / "visits.csv", inst)
    walks = list(plan_to_walks(inst, plan).values())
    if args.motion == "base":
        report_base_run(inst, walks, noise, v, a, d, float(summary["time"]), summary)
    if not getattr(args, "plot", True):
        print(f"wrote {out / 'visits.csv'}, {summary_path}")
        return code
    png = save_patrol_figure(out / "patrol.png", inst, walks, v, a, d, float(summary["time"]))
    print(f"wrote {png}, {out / 'visits.csv'}, {summary_path}")
    return code
