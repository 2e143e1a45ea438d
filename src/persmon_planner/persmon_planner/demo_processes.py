"""The processes of ``persmon demo``: start the nodes (each its own process group), wait until they hold
the plan, supervise the run, stop them all, read the monitor's summary.  No ROS import (the nodes are
processes)."""

from __future__ import annotations

import argparse
import functools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def wait_caught_up(out: Path, stop_at: float, timeout: float) -> bool:
    """After the clock stopped: until the monitor's summary says every robot's visits up to ``stop_at`` are in."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            s = json.loads((out / "summary.json").read_text())
            if s["time"] >= stop_at and (s.get("liveness") or {}).get("caught_up"):
                return True
        except (OSError, ValueError, KeyError, TypeError):
            pass
        _check_signalled()
        time.sleep(0.2)
    return False


MAX_DOMAIN_ID = 232  # Fast DDS: 7400 + 250 x domain + offsets must stay a valid UDP port


def check_domain_id(env: dict[str, str] | None = None) -> None:
    """``ROS_DOMAIN_ID`` (unset = 0) must be an integer in 0..232, else every node of the team fails to
    open its ports; say so before anything starts (ValueError naming the variable)."""
    raw = (os.environ if env is None else env).get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return
    if not raw.isdigit() or int(raw) > MAX_DOMAIN_ID:
        raise ValueError(f"ROS_DOMAIN_ID: expected an integer in 0..{MAX_DOMAIN_ID} (Fast DDS ports), got {raw[:20]!r}")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("HOME", str(Path.cwd() / "out" / "home"))
    # one OpenBLAS thread per node unless asked otherwise: numpy's OpenBLAS starts a thread per core at import and
    # stops them at exit, about 120 CPU ms of every node's start-up and end here (343 -> 217 ms for `import numpy`,
    # median of 20, bench/README session 13), and the nodes' matrices (n <= a few hundred) gain nothing from them
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env["PERSMON_SUPERVISOR_PID"] = str(os.getpid())  # nodes/common.watch_supervisor: no node outlives the demo
    if "AMENT_PREFIX_PATH" not in env:
        env["AMENT_PREFIX_PATH"] = sys.prefix
    return env


def wait_ready(out: Path, specs, timeout: float) -> bool:
    """Wait until every robot, the monitor, the world and the estimator have logged that they hold the first
    plan, the readers of visits (monitor, world, estimator, recorder) that they have matched every
    robot's visit publisher (a visit sent before that is lost to them), and a robot driving a base
    that its base is ready (placed, its goal_pose reader matched: a goal sent before is lost); and a clock
    started with them (``start_file``) that it is up, holding time."""
    keys = {"robot": ("plan 0 from",), "monitor": ("monitor: plan 0", "monitor: hears "),
            "clock": ("clock: holding",), "recorder": ("recording ", "recorder: hears "),
            "world": ("world: plan 0", "world: hears "), "estimator": ("estimator: plan 0", "estimator: hears ")}
    need = {s.name: keys[s.executable] + (("base ready on",) if s.parameters.get("motion") == "base" else ())
            for s in specs if s.executable in keys
            and (s.executable != "clock" or s.parameters.get("start_file"))}  # a clock started with the team
    for s in specs:  # a fleet process: each of its robots, by the id in its lines
        for m in s.members:
            k = m.parameters["robot_id"]
            need.setdefault(s.name, ())
            need[s.name] += (f"robot {k}: plan 0 from",) + ((f"robot {k}: base ready on",)
                                                             if m.parameters.get("motion") == "base" else ())
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        done = [n for n, key in need.items()
                if (out / "logs" / f"{n}.log").exists()
                and all(k in (out / "logs" / f"{n}.log").read_text() for k in key)]
        if len(done) == len(need):
            return True
        _check_signalled()
        time.sleep(0.2)
    return False


def wait_file(path: str, timeout: float) -> bool:
    """Until ``path`` exists (``--start-after``; True at once for ''), at most ``timeout`` wall s."""
    end = time.monotonic() + timeout
    while path and not os.path.exists(path):
        if time.monotonic() > end:
            return False
        _check_signalled()
        time.sleep(0.05)
    return True


def _own_group(parent: int | None = None) -> None:
    """In the child before exec: a session (and process group) of its own, so the caller's terminal
    signals and its timeout reach the demo, which stops the nodes itself; and (Linux) SIGTERM when
    the demo dies, even by SIGKILL, so no node outlives it.  ``parent``: the launching process's pid; a
    child whose parent is already gone by the time the death signal is set (the demo killed while it
    started its nodes) never gets that signal, so it ends here instead of running on as an orphan (seen:
    a demo's clock, started as the demo was SIGKILLed, held its time at 0 until the next test's nodes on
    the same ROS domain matched it, then drove their time at its own speed)."""
    os.setsid()
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if parent is not None and os.getppid() != parent:
        os._exit(143)


def launch_held(specs, out: Path, procs: list[tuple[str, subprocess.Popen]]) -> Path:
    """Start every node into ``procs``, the clock first, holding time (and silent) until the returned go
    file exists; the caller creates it once every other node holds the plan.  No robot misses the start of
    simulated time however slowly its process comes up, and the clock discovers the team while it comes up
    (started after it, its discovery took 2-3 wall s of every demo, the whole team waiting)."""
    go = out / "logs" / "clock.go"
    go.unlink(missing_ok=True)
    clock = next(s for s in specs if s.executable == "clock")
    clock.parameters["start_file"] = str(go.resolve())
    procs += launch([clock] + [s for s in specs if s is not clock], out)
    return go


def launch(specs, out: Path, append: bool = False) -> list[tuple[str, subprocess.Popen]]:
    """Start each node as a process (its console script) in its own process group, logs in
    ``out/logs`` (``append``: after what an earlier run of the node logged, for a respawn).  If one fails
    to start, the ones already started are stopped."""
    bindir = Path(sys.executable).parent
    (out / "logs").mkdir(parents=True, exist_ok=True)
    procs: list[tuple[str, subprocess.Popen]] = []
    own_group = functools.partial(_own_group, os.getpid())
    try:
        for s in specs:
            exe = bindir / s.script
            if s.members:  # a fleet: its members' parameters in a file, by node name
                s.params_file = str((out / "logs" / f"{s.name}.params.yaml").resolve())
                Path(s.params_file).write_text(s.fleet_params())
            cmd = [str(exe) if exe.exists() else s.script] + s.ros_args()
            with open(out / "logs" / f"{s.name}.log", "a" if append else "w") as log:
                procs.append((s.name, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=_env(),
                                                       preexec_fn=own_group)))
    except BaseException:
        stop(procs)
        raise
    return procs


def _signal_group(p: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(p.pid, sig)  # the node and anything it started
    except (ProcessLookupError, PermissionError):
        pass


def stop(procs: list[tuple[str, subprocess.Popen]], grace: float = 10.0) -> None:
    """Stop every node: the monitor first (robots exiting under a running monitor would be reported lost:
    their liveliness leases end), then the rest, the recorder last, so it hears everything."""
    first = [(n, p) for n, p in procs if n == "persmon_monitor"]
    last = [(n, p) for n, p in procs if n == "persmon_recorder"]
    rest = [(n, p) for n, p in procs if n not in ("persmon_monitor", "persmon_recorder")]
    for group in (first, rest, last):
        if group:
            _stop_group(group, grace)


def _stop_group(procs: list[tuple[str, subprocess.Popen]], grace: float) -> None:
    """SIGINT to every node's process group, SIGKILL to the groups still there after ``grace``."""
    for _, p in procs:
        if p.poll() is None:
            _signal_group(p, signal.SIGINT)
    t0 = time.monotonic()
    for _, p in procs:
        try:
            p.wait(timeout=max(0.1, grace - (time.monotonic() - t0)))
        except subprocess.TimeoutExpired:
            pass
    for _, p in procs:
        _signal_group(p, signal.SIGKILL)  # also what a node left behind in its group
        if p.poll() is None:
            p.wait()


def attrition_schedule(times: list[float], robots: int, lose_robot: int | None = None,
                       lose_at: float | None = None) -> list[tuple[float, int]]:
    """``--attrition``: (sim time, robot id) — at each time the lowest-id robot still running (the
    ``--lose-robot`` victim no longer counts once it is killed, at ``lose_at``); the last robot is kept."""
    left = list(range(robots))
    out = []
    lost = lose_robot is not None and lose_at is not None
    for t in sorted(times):
        if lost and lose_robot in left and lose_at <= t:
            left.remove(lose_robot)
        if len(left) <= 1:
            break
        out.append((float(t), left.pop(0)))
    return out


def attrition_params(args: argparse.Namespace, robots: int, stop_at: float) -> dict[int, dict]:
    """Robot parameters for ``--attrition``: each victim falls silent at its time exactly (``fail_at``,
    in sim time; the demo then also kills its process, as --lose-robot does)."""
    lose_at = args.lose_at if args.lose_at is not None else stop_at / 3
    return {rid: {"fail_at": t if t > 0 else 1e-9}
            for t, rid in attrition_schedule(getattr(args, "attrition", None) or [], robots, args.lose_robot, lose_at)}


class _Terminated(Exception):
    """SIGTERM/SIGHUP to the demo: unwinds like an exception so the nodes are stopped on the way out."""


_SIGNALLED: list[str] = []  # SIGTERM/SIGHUP received (a raise from the handler can be swallowed, see below)


def _raise_terminated(signum, frame) -> None:
    """Raise at once, and remember: the handler runs between any two bytecodes, and when that is inside a
    finaliser or a callback Python only prints "Exception ignored" and goes on (seen in CI: the demo went
    on running after SIGTERM); the supervising loops re-raise from :func:`_check_signalled`."""
    _SIGNALLED.append(signal.Signals(signum).name)
    raise _Terminated(_SIGNALLED[-1])


def _check_signalled() -> None:
    """Raise _Terminated if a SIGTERM/SIGHUP came and its raise was swallowed (called in the wait loops)."""
    if _SIGNALLED:
        raise _Terminated(_SIGNALLED[-1])


def _sim_time(out: Path) -> float:
    """The monitor's latest simulated time, from the summary it rewrites at every report."""
    try:
        return float(json.loads((out / "summary.json").read_text())["time"])
    except (OSError, ValueError, KeyError):
        return 0.0


def default_timeout(duration: float, speed: float) -> float:
    """Wall seconds a run of ``duration`` sim s at ``speed`` x may take: 1.5 x the nominal time
    (a loaded machine runs the clock late) plus 60 s for the processes to come up and stop."""
    if speed <= 0:  # --speed max (lockstep): as fast as the nodes go; allow 50x on a loaded machine
        return duration / 50.0 + 60.0
    return 1.5 * duration / speed + 60.0


def _supervise(args: argparse.Namespace, specs, out: Path, robots: int,
               procs: list[tuple[str, subprocess.Popen]]) -> int:
    """Start the nodes into ``procs`` (the caller stops them) and wait for the clock's end."""
    go = launch_held(specs, out, procs)
    if not wait_ready(out, specs, timeout=min(180.0, args.timeout)):
        print(f"persmon demo: nodes did not come up (see {out / 'logs'})", file=sys.stderr)
        return 1
    if not wait_file(getattr(args, "start_after", ""), timeout=min(180.0, args.timeout)):
        print(f"persmon demo: --start-after: {args.start_after} did not appear", file=sys.stderr)
        return 1
    go.touch()
    clock = next(p for name, p in procs if name == "persmon_clock")
    victim = None
    if args.lose_robot is not None:
        if not 0 <= args.lose_robot < robots:
            print(f"persmon demo: --lose-robot: no robot {args.lose_robot} (robots 0..{robots - 1})", file=sys.stderr)
            return 2
        victim = next(p for name, p in procs if name == f"persmon_robot_{args.lose_robot}")
    stop_at = float(next(s for s in specs if s.executable == "clock").parameters["stop_at"])
    lose_at = args.lose_at if args.lose_at is not None else stop_at / 3
    attrition = attrition_schedule(getattr(args, "attrition", None) or [], robots, args.lose_robot, lose_at)
    stopped: set = set()
    t0 = time.monotonic()
    restarts: list[dict] = []
    while clock.poll() is None:
        if victim is not None and victim.poll() is None and _sim_time(out) >= lose_at:
            victim.kill()
            stopped.add(victim)
            print(f"persmon demo: killed robot {args.lose_robot} at t~{_sim_time(out):g}", flush=True)
        while attrition and _sim_time(out) >= attrition[0][0]:  # silent since its time (fail_at); now gone too
            t_a, rid = attrition.pop(0)
            p = next(p for name, p in procs if name == f"persmon_robot_{rid}")
            p.kill()
            stopped.add(p)
            print(f"persmon demo: attrition at {t_a:g}: stopped robot {rid} (silent since t={t_a:g}, process killed "
                  f"at t~{_sim_time(out):g})", flush=True)
        if time.monotonic() - t0 > args.timeout:
            speed = float(next(s for s in specs if s.executable == "clock").parameters["speed"])
            print(f"persmon demo: timed out after {args.timeout:g} wall s at simulated t~{_sim_time(out):g} of "
                  f"{stop_at:g} ({speed or 'max'}x): the run was cut short there and the results below cover only "
                  f"that part; pass a larger --timeout (or --speed) to finish it", file=sys.stderr)
            return 1
        dead = [n for n, p in procs if p.poll() is not None and n != "persmon_clock" and p not in stopped]
        if dead and getattr(args, "respawn", False):
            respawn(dead, specs, out, procs, restarts)
            dead = [n for n in dead if len([r for r in restarts if r["node"] == n and r["quick"]]) >= CRASH_LOOP]
        if dead:
            print(f"persmon demo: node(s) exited early: {dead} (see {out / 'logs'})", file=sys.stderr)
            return 1
        _check_signalled()
        time.sleep(0.2)
    if getattr(args, "respawn", False):
        print(f"persmon demo: {len(restarts)} restarts" + (": " + ", ".join(
            f"{r['node']} at t~{r['time']:g}" for r in restarts) if restarts else ""), flush=True)
    if not wait_caught_up(out, stop_at, timeout=args.drain_timeout):
        print(f"persmon demo: the monitor did not hold every visit within {args.drain_timeout:g} s "
              f"(the machine cannot keep up)", file=sys.stderr)
    time.sleep(0.5)  # the recorder and the viz node hear the last visits too
    return 0


CRASH_LOOP = 3  # a node that died this many times within QUICK wall s of its start is not respawned again
QUICK = 2.0


def respawn(dead: list[str], specs, out: Path, procs: list[tuple[str, subprocess.Popen]], restarts: list[dict]) -> None:
    """``--respawn``: start each dead node again (its log continues), report it, and note it in ``restarts``
    (also written to ``<out>/restarts.json``).  A restarted monitor resumes its record, a planner its plan in
    force, a robot its schedule at the current time (docs/reliability.md)."""
    by_name = {s.name: s for s in specs}
    for name in dead:
        k = next(i for i, (n, _) in enumerate(procs) if n == name)
        old = procs[k][1]
        lived = time.monotonic() - getattr(old, "persmon_started", 0.0)
        prev = [r for r in restarts if r["node"] == name]
        if prev and prev[-1]["quick"] and len([r for r in prev if r["quick"]]) >= CRASH_LOOP:
            continue
        new = launch([by_name[name]], out, append=True)[0][1]
        new.persmon_started = time.monotonic()  # type: ignore[attr-defined]
        procs[k] = (name, new)
        t = _sim_time(out)
        restarts.append({"node": name, "time": t, "exit_code": old.returncode, "quick": lived < QUICK})
        print(f"persmon demo: restarted {name} (exit code {old.returncode}) at t~{t:g}", flush=True)
    try:
        (out / "restarts.json").write_text(json.dumps(restarts, indent=1) + "\n")
    except OSError:
        pass


RUN_STATE = ("summary.json", "visits.csv", "planner_state.json", "robot_*_history.jsonl")


def fresh_run(out: Path, extra: tuple[str, ...] = ()) -> None:
    """Delete what a run leaves in ``out`` for a restart to resume (the monitor's record, the planner's plan in
    force, the robots' kept visits; ``extra``: more names or globs), so that a new run in the same directory
    resumes nothing of an earlier one (docs/reliability.md).  ``persmon demo``, tools/chaos.py and
    tools/netns_patrol.py call it before each new run (the launch file does not: a second launch on the same
    ``output_dir`` resumes, as respawn:=true needs)."""
    for pattern in (*RUN_STATE, *extra):
        for f in out.glob(pattern):
            f.unlink(missing_ok=True)


def run_processes(args: argparse.Namespace, specs, out: Path, robots: int) -> tuple[int, dict | None]:
    """Start the nodes (the clock still until the others hold the plan), run until the clock's
    ``stop_at``, optionally kill a robot on the way, stop everything.  Returns the exit code and
    the monitor's summary (None, with a message, if it wrote none)."""
    out.mkdir(parents=True, exist_ok=True)
    stop_at = float(next(s for s in specs if s.executable == "clock").parameters["stop_at"])
    speed = float(next(s for s in specs if s.executable == "clock").parameters["speed"])
    if args.timeout is None:
        args.timeout = default_timeout(stop_at, speed)
    fresh_run(out)
    _SIGNALLED.clear()
    old_handlers = {sig: signal.signal(sig, _raise_terminated) for sig in (signal.SIGTERM, signal.SIGHUP)}
    procs: list[tuple[str, subprocess.Popen]] = []
    code = 0
    try:
        code = _supervise(args, specs, out, robots, procs)
    except (_Terminated, KeyboardInterrupt) as exc:
        print(f"persmon demo: interrupted ({exc.__class__.__name__} {exc}); stopping the nodes", file=sys.stderr)
        code = 130
    finally:  # every way out: normal end, timeout, a node dying, an exception, SIGINT/SIGTERM/SIGHUP
        held = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:  # a second signal must not cut the stopping short
            stop(procs)
        finally:
            for sig, h in {**held, **old_handlers}.items():  # the handlers from before the demo
                signal.signal(sig, h)
    if code in (2, 130) or (code and not procs):
        return code, None
    rec = next((s for s in specs if s.executable == "recorder"), None)
    if rec is not None:
        bag = Path(rec.parameters["output"])
        ok = (bag / "metadata.yaml").is_file()
        print(f"persmon demo: recorded {bag}" + (f" (ros2 bag info {bag}; persmon evaluate-bag {bag})" if ok else
                                                 f": no metadata.yaml, the recorder did not stop cleanly "
                                                 f"(see {out / 'logs'})"), flush=True)
    summary_path = out / "summary.json"
    if not summary_path.exists():
        print(f"persmon demo: the monitor wrote no summary (see {out / 'logs'})", file=sys.stderr)
        return code or 1, None
    summary = json.loads(summary_path.read_text())
    live = summary.get("liveness") or {}
    if live.get("behind_episodes"):
        print(f"persmon demo: the machine could not keep up at this speed: robots fell up to "
              f"{live.get('max_lag', 0):.0f} sim s behind the monitor ({live['behind_episodes']} 'behind' reports, "
              f"not losses); --speed max runs as fast as the nodes keep up", flush=True)
    return code, summary
