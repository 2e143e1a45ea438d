"""The processes of ``persmon demo``: start the nodes (each its own process group), wait until they hold
the plan, supervise the run, stop them all, read the monitor's summary.  No ROS import (the nodes are
processes)."""

from __future__ import annotations

import argparse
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
    if "AMENT_PREFIX_PATH" not in env:
        env["AMENT_PREFIX_PATH"] = sys.prefix
    return env


def wait_ready(out: Path, specs, timeout: float) -> bool:
    """Wait until every robot, the monitor, the world and the estimator have logged that they hold the first
    plan, the readers of visits (monitor, world, estimator, recorder) that they have matched every
    robot's visit publisher (a visit sent before that is lost to them), and a robot driving a base
    that its base is ready (placed, its goal_pose reader matched: a goal sent before is lost)."""
    keys = {"robot": ("plan 0 from",), "monitor": ("monitor: plan 0", "monitor: hears "),
            "recorder": ("recording ", "recorder: hears "), "world": ("world: plan 0", "world: hears "),
            "estimator": ("estimator: plan 0", "estimator: hears ")}
    need = {s.name: keys[s.executable] + (("base ready on",) if s.parameters.get("motion") == "base" else ())
            for s in specs if s.executable in keys}
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        done = [n for n, key in need.items()
                if (out / "logs" / f"{n}.log").exists()
                and all(k in (out / "logs" / f"{n}.log").read_text() for k in key)]
        if len(done) == len(need):
            return True
        time.sleep(0.2)
    return False


def _own_group() -> None:
    """In the child before exec: a session (and process group) of its own, so the caller's terminal
    signals and its timeout reach the demo, which stops the nodes itself; and (Linux) SIGTERM when
    the demo dies, even by SIGKILL, so no node outlives it."""
    os.setsid()
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def launch(specs, out: Path) -> list[tuple[str, subprocess.Popen]]:
    """Start each node as a process (its console script) in its own process group, logs in
    ``out/logs``.  If one fails to start, the ones already started are stopped."""
    bindir = Path(sys.executable).parent
    (out / "logs").mkdir(parents=True, exist_ok=True)
    procs: list[tuple[str, subprocess.Popen]] = []
    try:
        for s in specs:
            exe = bindir / s.script
            cmd = [str(exe) if exe.exists() else s.script] + s.ros_args()
            with open(out / "logs" / f"{s.name}.log", "w") as log:
                procs.append((s.name, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=_env(),
                                                       preexec_fn=_own_group)))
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


class _Terminated(Exception):
    """SIGTERM/SIGHUP to the demo: unwinds like an exception so the nodes are stopped on the way out."""


def _raise_terminated(signum, frame) -> None:
    raise _Terminated(signal.Signals(signum).name)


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
    # every node but the clock first; the clock starts once they all hold the plan, so no robot
    # misses the start of simulated time however slowly its process comes up
    procs += launch([s for s in specs if s.executable != "clock"], out)
    if not wait_ready(out, specs, timeout=min(180.0, args.timeout)):
        print(f"persmon demo: nodes did not come up (see {out / 'logs'})", file=sys.stderr)
        return 1
    procs += launch([s for s in specs if s.executable == "clock"], out)
    clock = next(p for name, p in procs if name == "persmon_clock")
    victim = None
    if args.lose_robot is not None:
        if not 0 <= args.lose_robot < robots:
            print(f"persmon demo: --lose-robot: no robot {args.lose_robot} (robots 0..{robots - 1})", file=sys.stderr)
            return 2
        victim = next(p for name, p in procs if name == f"persmon_robot_{args.lose_robot}")
    stop_at = float(next(s for s in specs if s.executable == "clock").parameters["stop_at"])
    lose_at = args.lose_at if args.lose_at is not None else stop_at / 3
    attrition = list(getattr(args, "attrition", None) or [])  # sorted sim times
    stopped: set = set()
    t0 = time.monotonic()
    while clock.poll() is None:
        if victim is not None and victim.poll() is None and _sim_time(out) >= lose_at:
            victim.kill()
            stopped.add(victim)
            print(f"persmon demo: killed robot {args.lose_robot} at t~{_sim_time(out):g}", flush=True)
        while attrition and _sim_time(out) >= attrition[0]:
            t_a = attrition.pop(0)
            left = [(int(n.rsplit("_", 1)[1]), p) for n, p in procs
                    if n.startswith("persmon_robot_") and p.poll() is None and p not in stopped]
            if len(left) <= 1:
                print(f"persmon demo: --attrition at {t_a:g}: only {len(left)} robot left; it keeps going",
                      flush=True)
                continue
            rid, p = min(left, key=lambda x: x[0])
            p.kill()
            stopped.add(p)
            print(f"persmon demo: attrition at {t_a:g}: stopped robot {rid} at t~{_sim_time(out):g}", flush=True)
        if time.monotonic() - t0 > args.timeout:
            speed = float(next(s for s in specs if s.executable == "clock").parameters["speed"])
            print(f"persmon demo: timed out after {args.timeout:g} wall s at simulated t~{_sim_time(out):g} of "
                  f"{stop_at:g} ({speed or 'max'}x): the run was cut short there and the results below cover only "
                  f"that part; pass a larger --timeout (or --speed) to finish it", file=sys.stderr)
            return 1
        dead = [n for n, p in procs if p.poll() is not None and n != "persmon_clock" and p not in stopped]
        if dead:
            print(f"persmon demo: node(s) exited early: {dead} (see {out / 'logs'})", file=sys.stderr)
            return 1
        time.sleep(0.2)
    if not wait_caught_up(out, stop_at, timeout=args.drain_timeout):
        print(f"persmon demo: the monitor did not hold every visit within {args.drain_timeout:g} s "
              f"(the machine cannot keep up)", file=sys.stderr)
    time.sleep(0.5)  # the recorder and the viz node hear the last visits too
    return 0


def run_processes(args: argparse.Namespace, specs, out: Path, robots: int) -> tuple[int, dict | None]:
    """Start the nodes (the clock last, once the others hold the plan), run until the clock's
    ``stop_at``, optionally kill a robot on the way, stop everything.  Returns the exit code and
    the monitor's summary (None, with a message, if it wrote none)."""
    out.mkdir(parents=True, exist_ok=True)
    stop_at = float(next(s for s in specs if s.executable == "clock").parameters["stop_at"])
    speed = float(next(s for s in specs if s.executable == "clock").parameters["speed"])
    if args.timeout is None:
        args.timeout = default_timeout(stop_at, speed)
    for f in ("summary.json", "visits.csv"):
        (out / f).unlink(missing_ok=True)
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
