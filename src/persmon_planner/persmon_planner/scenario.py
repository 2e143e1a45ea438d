"""The node list of a patrol, in one place: read by ``persmon demo`` and ``launch/patrol.launch.py``."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any


def default_instance_path() -> Path:
    """The instance shipped inside persmon_planner (12 vertices, constraints and event data)."""
    return Path(str(resources.files("persmon_planner") / "data" / "default_instance.json"))


@dataclass
class NodeSpec:
    """One process: ``ros2 run <package> <executable>`` or the console script ``script``."""

    package: str
    executable: str
    script: str
    name: str
    parameters: dict[str, Any] = field(default_factory=dict)
    namespace: str = ""  # e.g. "robot_0" (a robot's own nodes, ROS convention); "" = the root
    members: list[NodeSpec] = field(default_factory=list)  # a fleet process: the robot nodes it hosts
    params_file: str = ""  # a fleet's parameters file (written by the demo's launch, fleet_params_yaml)

    def ros_args(self) -> list[str]:
        """``--ros-args -r __node:=name [-r __ns:=/ns] -p k:=v ...`` for a command line; for a fleet
        ``--nodes ns/name,... --ros-args --params-file FILE`` (each member's parameters by its name)."""
        if self.members:
            if not self.params_file:
                raise ValueError(f"{self.name}: a fleet needs its params_file written first")
            return ["--nodes", ",".join(f"{m.namespace}/{m.name}".lstrip("/") for m in self.members),
                    "--ros-args", "--params-file", self.params_file]
        out = ["--ros-args", "-r", f"__node:={self.name}"]
        if self.namespace:
            out += ["-r", f"__ns:=/{self.namespace.strip('/')}"]
        for k, v in self.parameters.items():
            val = ("true" if v else "false") if isinstance(v, bool) else str(v)
            if isinstance(v, str) and val == "":
                val = "''"
            elif isinstance(v, str) and val[:1] in "{[":  # YAML would read a JSON text as a mapping or list
                val = "'" + val.replace("'", "''") + "'"
            out += ["-p", f"{k}:={val}"]
        return out

    def fleet_params(self) -> str:
        """A fleet's ROS 2 parameters file: each member's parameters under its fully qualified name (JSON
        is YAML, so no YAML writer is needed)."""
        import json

        doc = {("/" + m.namespace.strip("/") + "/" if m.namespace.strip("/") else "/") + m.name:
               {"ros__parameters": dict(m.parameters)} for m in self.members}
        return json.dumps(doc, indent=1) + "\n"


# /clock messages per wall s (``rate`` None): each wakes every node of the team.  A free clock's robots compute
# their visits exactly whatever the step, so 10 (default demo: 12.9 instead of 14.1 CPU s here at 20 instead of
# 50; 10 and robots that step on it, below: 9.4 instead of 10.6).  A lockstep clock moves at most once per
# message, at most ``window`` past the slowest progress: 25 (it was 50) still lets a 5 sim s window run at 120x,
# and ``--speed max`` with the default window is bound by the nodes' work, not the rate (4 robots, 20,000 sim s:
# 5.9 wall s at 50 and at 25).  The default patrol at 100x for 1500 sim s: 15.9 CPU s at 50, 11.4 at 25.
FREE_CLOCK_RATE = 10.0
LOCKSTEP_CLOCK_RATE = 25.0
# Markov teams keep 20 and 50: with the lockstep clock at 25 Hz the distributed test (3 robots, 40x, chain
# search; tests/core/test_distributed_processes.py) converged in 8 rounds to 0.885 of the centralised ascent in 2
# of 4 runs, at 50 Hz in 18-32 rounds to 1.02-1.23 in 3 of 3.  Why the ring stops earlier on coarser time steps
# is not known (its timeouts are simulated seconds: bench/README, session 12).
MARKOV_CLOCK_RATES = {"free": 20.0, "lockstep": 50.0}
MONITOR_FREE_TICK = 0.1  # wall s between the monitor's steps on a free clock (each is a wake-up, bench/node_wakeups.py)
LOCKSTEP_TICK = 0.25  # wall s between a lockstep walk robot's timer steps (it also steps on each /clock jump)


def patrol_nodes(
    *,
    robots: int,
    instance: str = "",
    kind: str = "walks",
    algorithm: str = "",
    objective: str = "random",
    seed: int = 0,
    speed: float = 20.0,
    rate: float | None = None,
    stop_at: float = 0.0,
    output_dir: str = "",
    report_period: float = 10.0,
    planner_robots: int | None = None,
    robot_params: dict[int, dict[str, Any]] | None = None,
    extra_visit_readers: int = 0,
    distributed: bool = False,
    chain_search: bool = False,
    event_rate: float = 1.0,
    estimate: bool = False,
    monitor_params: dict[str, Any] | None = None,
    world_params: dict[str, Any] | None = None,
    estimator_params: dict[str, Any] | None = None,
    pace: str = "free",
    window: float = 100.0,
    motion: str = "ideal",
    base_params: dict[str, Any] | None = None,
    planner_params: dict[str, Any] | None = None,
    team_key_file: str = "",
    viz: bool = True,
    record: str = "",
    visit_batch: int = 100,
    robot_tick: float = 0.05,
) -> list[NodeSpec]:
    """Clock, planner, world, ``robots`` robots (ids 0..robots-1) and the monitor, with their parameters
    (with ``estimate`` also the estimator).  The world (``world_params``: event_seed, change_at, ...) is
    the simulated truth: events, the robots' sensors, attack outcomes; the rest is the system.
    ``pace``/``window``: the clock's (``lockstep``: never more than ``window`` sim s ahead of the robots'
    and the monitor's progress; ``speed`` 0 = as fast as that allows).

    ``motion="base"``: robot k and a ``base_sim`` (``base_params``: speed_cv, stop_rate, stop_mean,
    max_speed, ...) run in namespace ``robot_<k>`` and talk over ``/robot_<k>/goal_pose`` and ``odom``;
    with ``base_params["engine"] == "irsim"`` one ``base_sim`` in the root namespace serves every robot.
    With ``viz`` the markers node, with ``record`` (a bag directory) the rosbag2 recorder.
    ``team_key_file``: every node but the recorder signs and verifies its messages with this key (the clock
    verifies the progress it paces by).
    ``extra_visit_readers``: readers of /persmon/visits outside the team (a logger, a test's subscriber) the
    robots' first visits wait for too.
    ``visit_batch``: the robots send up to this many visits of one tick in one ``visits`` message;
    ``robot_tick``: wall s between an ideal-motion walk or reactive robot's timer steps (at least
    ``LOCKSTEP_TICK``: they step on each /clock message too; a Markov robot's tick stays its own default,
    token passing runs on it)."""
    if motion not in ("ideal", "base"):
        raise ValueError(f"motion: 'ideal' or 'base', got {motion!r}")
    if rate is None:
        if kind == "markov":
            rate = MARKOV_CLOCK_RATES["lockstep" if pace == "lockstep" else "free"]
        else:
            rate = LOCKSTEP_CLOCK_RATE if pace == "lockstep" else FREE_CLOCK_RATE
    base = motion == "base"
    irsim = base and (base_params or {}).get("engine") == "irsim"  # one base_sim for all robots
    # ideal walk and reactive robots step on the clock (one wake-up per /clock message for rclpy's time source
    # and the step together; their timer only retries and beats): a lockstep clock waits for their progress,
    # and on a free clock it halves their wake-ups (20 + 20 a wall s before)
    step_on_clock = kind in ("walks", "reactive") and not base
    # on a lockstep clock, walk or reactive robots driving bases and kinematic bases step on it too: the base
    # sends odometry at each /clock jump and the robot reports its progress at each odometry message, so the
    # clock waits for a chain of messages, not for three timers in turn (bench/README, session 14: the risk
    # test's plain run 27.5 -> 10.4 wall s; the ir-sim hcr demo 61.8 -> 12.0, its world on its own timer)
    robot_base_step = base and pace == "lockstep" and kind in ("walks", "reactive")
    base_step = robot_base_step and not irsim
    eager_monitor = pace == "lockstep" and speed == 0
    extra = []
    if estimate:
        extra.append(NodeSpec("persmon_planner", "estimator", "persmon-estimator", "persmon_estimator",
                              {"event_rate": float(event_rate), "report_period": float(report_period),
                               **(estimator_params or {})}))
    if viz:
        extra.append(NodeSpec("persmon_planner", "viz", "persmon-viz", "persmon_viz", {"rate": 5.0}))
    if record:
        extra.append(NodeSpec("persmon_planner", "recorder", "persmon-recorder", "persmon_recorder",
                              {"output": record, "robots": int(robots)}))
    nodes = [
        NodeSpec("persmon_planner", "clock", "persmon-clock", "persmon_clock",
                 {"speed": float(speed), "rate": float(rate), "stop_at": float(stop_at),
                  # planner, monitor, world, every robot (and its base), estimator, viz and recorder listen to /clock
                  # (a robot stepping on the clock subscribes to /clock twice: rclpy's time source and its own)
                  "wait_for": robots * (1 + int(step_on_clock or robot_base_step))
                  + (robots * (1 + int(base_step)) if base and not irsim else 0) + (1 if irsim else 0)
                  + 3 + len(extra),
                  "pace": pace, "window": float(window), "participants": robots + 1}),  # they report progress
        NodeSpec("persmon_planner", "planner", "persmon-planner", "persmon_planner",
                 {"instance": instance, "kind": kind, "algorithm": algorithm, "objective": objective,
                  "robots": int(robots if planner_robots is None else planner_robots), "seed": int(seed),
                  # a planner started again (respawn) publishes the plan in force, not a new plan from t = 0
                  **({"state_file": str(Path(output_dir) / "planner_state.json")} if output_dir else {}),
                  **(planner_params or {})}),
        NodeSpec("persmon_planner", "monitor", "persmon-monitor", "persmon_monitor",
                 {"report_period": float(report_period), "output_dir": output_dir, "event_rate": float(event_rate),
                  "stop_at": float(stop_at),
                  "expected_lag": 2 * float(window) if pace == "lockstep" else 0.0,
                  # a lockstep clock at full speed waits for the monitor: files less often
                  "write_period": 5.0 if pace == "lockstep" else 1.0,
                  # a free clock does not wait for the monitor's progress, and a lockstep clock at full speed
                  # steps as soon as the monitor's progress (sent as soon as it moves) and the robots' allow: the
                  # monitor steps 10 times a wall s, not 50 (a lockstep clock at a capped speed steps on its
                  # timer, and waits for the progress the monitor reports on its own)
                  **({"tick": MONITOR_FREE_TICK} if pace != "lockstep" or eager_monitor else {}),
                  **({"progress_period": 0.0} if eager_monitor else {}), **(monitor_params or {})}),
        NodeSpec("persmon_planner", "world", "persmon-world", "persmon_world",
                 {"event_rate": float(event_rate), **(world_params or {})}),
    ]
    for k in range(robots):
        params: dict[str, Any] = {"robot_id": k, "seed": int(seed) * 100 + k, "distributed": bool(distributed),
                                  "chain_search": bool(chain_search), "objective": objective,
                                  "visit_batch": int(visit_batch),
                                  # started again while the team runs (respawn), a robot rejoins its schedule there
                                  "rejoin": True}
        if base:
            params.update(motion="base", initial_pose=True)
            if robot_base_step:  # the timer only retries and beats
                params.update(step_on_clock=True, tick=LOCKSTEP_TICK)
        elif kind in ("walks", "reactive"):  # (Markov robots keep their default step: token passing runs on it)
            params["tick"] = float(robot_tick)
            if step_on_clock:  # step when the clock jumps; the timer only retries and beats
                params.update(step_on_clock=True, tick=max(float(robot_tick), LOCKSTEP_TICK))
        # the first visits (a base's arrival at its start vertex) wait for every reader: monitor, world
        # (the robots' sensor), estimator, viz, recorder
        params["visit_readers"] = (2 + int(bool(estimate)) + int(bool(viz)) + int(bool(record))
                                   + int(extra_visit_readers))
        if kind == "reactive" and algorithm == "hpcc":  # global knowledge: the other robots read the visits too
            params["visit_readers"] += robots - 1
        if output_dir:  # its kept visits survive its death: a respawned robot sends them again (replay.py)
            params["history_file"] = str(Path(output_dir) / f"robot_{k}_history.jsonl")
        params.update((robot_params or {}).get(k, {}))
        ns = f"robot_{k}" if base else ""
        nodes.append(NodeSpec("persmon_robot", "robot", "persmon-robot", f"persmon_robot_{k}", params, ns))
        if base and not irsim:
            bp = {"robot_id": k, "seed": int(seed) * 100 + k, "engine": "kinematic",
                  **({"step_on_clock": True, "tick": LOCKSTEP_TICK} if base_step else {}), **(base_params or {})}
            nodes.append(NodeSpec("persmon_robot", "base_sim", "persmon-base-sim", f"persmon_base_sim_{k}", bp, ns))
    if irsim:  # robots block each other only in one world: one process serves /robot_0 .. /robot_<n-1>
        bp = {"seed": int(seed) * 100, **(base_params or {}), "robots": int(robots)}
        nodes.append(NodeSpec("persmon_robot", "base_sim", "persmon-base-sim", "persmon_base_sim", bp, ""))
    if team_key_file:
        for s_ in nodes + extra:
            if s_.executable in ("clock", "planner", "monitor", "robot", "base_sim", "markers", "viz", "world",
                                 "estimator"):
                s_.parameters["team_key_file"] = str(team_key_file)
    return nodes + extra


PATIENCE_KEYS = {"clock": "stall_timeout", "monitor": "stuck_timeout"}


def patient(spec: NodeSpec, wall_s: float) -> NodeSpec:
    """``spec`` with the rule that gives up on a silent node waiting at least ``wall_s`` (the clock's stalled
    reporter, the monitor's stuck robot; both 10 wall s by default, never lowered); other nodes unchanged."""
    key = PATIENCE_KEYS.get(spec.executable)
    if key is None:
        return spec
    return replace(spec, parameters={**spec.parameters, key: max(float(spec.parameters.get(key, 10.0)), wall_s)})


def fleets(specs: list[NodeSpec], per_process: int, keep: tuple[int, ...] = ()) -> list[NodeSpec]:
    """The robot nodes of ``specs`` hosted ``per_process`` to a ``persmon-fleet`` process (one executor,
    each robot still its own node, namespace, parameters and liveliness); ``per_process`` <= 1 leaves
    them one per process.  Robots in ``keep`` (e.g. the one ``--lose-robot`` kills) keep their own
    process.  Every other node is unchanged, in order, the fleets where their first robot was."""
    if per_process <= 1:
        return list(specs)
    robots = [s for s in specs if s.executable == "robot" and int(s.parameters.get("robot_id", -1)) not in keep]
    groups = [g for g in (robots[i:i + per_process] for i in range(0, len(robots), per_process)) if len(g) > 1]
    # a fleet shares one /clock subscription (persmon_robot.fleet_node.share_clock): the clock waits for fewer
    cut = sum(len(g) - 1 + max(0, sum(bool(m.parameters.get("step_on_clock")) for m in g) - 1) for g in groups)
    # one executor steps K robots: its progress moves in bursts K times as long, so the lockstep clock's
    # "stalled reporter" rule and the monitor's "stuck" rule wait K wall s (at least their 10 s default)
    # before they give an alive fleet member up (100 robots in 2 fleets of 50: 84 robots left behind, then
    # declared stuck, at 10 s)
    patience = float(max((len(g) for g in groups), default=0))
    out: list[NodeSpec] = []
    for s in specs:
        if s.executable == "clock" and "wait_for" in s.parameters and cut:
            s = patient(replace(s, parameters={**s.parameters,
                                               "wait_for": max(0, int(s.parameters["wait_for"]) - cut)}), patience)
        if s.executable == "monitor" and groups:
            s = patient(s, patience)
        g = next((g for g in groups if g and g[0] is s), None)
        if g is not None:
            ids = [int(m.parameters["robot_id"]) for m in g]
            out.append(NodeSpec("persmon_robot", "fleet", "persmon-fleet", f"persmon_fleet_{ids[0]}_{ids[-1]}",
                                members=list(g)))
        elif not any(s in g for g in groups):
            out.append(s)
    return out


def robots_per_process(robots: int, asked: int | None, cores: int | None = None, kind: str = "walks") -> int:
    """``--robots-per-process``: ``asked`` when given (>= 1), else one process per robot while the robots
    fit the cores and, beyond, as many robots per fleet as spread them evenly over the cores.  Markov
    teams keep a process per robot unless asked: a token holder's chain search (Algorithm 5) would hold
    up the heartbeats of every robot in its executor, and the others judge it by those."""
    import math
    import os

    if asked is not None:
        if asked < 1:
            raise ValueError(f"--robots-per-process: expected an integer >= 1, got {asked}")
        return asked
    cores = cores or os.cpu_count() or 1
    return 1 if robots <= cores or kind != "walks" else math.ceil(robots / cores)
