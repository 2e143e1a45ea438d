"""``persmon demo`` leaves no node behind: SIGTERM mid-run, and SIGKILL (the caller's timeout)."""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def _procs(name: str):
    """(pid, contents of /proc/<pid>/<name>) of every process that can be read."""
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                yield int(d.name), (d / name).read_bytes()
            except OSError:
                continue


def children(pid: int) -> set[int]:
    """Direct children of ``pid`` from /proc."""
    return {q for q, stat in _procs("stat") if int(stat.rsplit(b")", 1)[1].split()[1]) == pid}


def supervised_by(pid: int) -> set[int]:
    """Every process whose environment names ``pid`` as its supervisor (the demo's nodes, its children or not:
    a node the demo started as it was killed is re-parented at once)."""
    want = f"PERSMON_SUPERVISOR_PID={pid}".encode()
    return {q for q, env in _procs("environ") if want in env.split(b"\0") and alive(q)}


def wait_up(log: Path, p: subprocess.Popen | None = None, timeout: float = 60.0) -> bool:
    """Until the probe child (CHILD) has written "up" to ``log`` (and, with ``p``, while it runs)."""
    end = time.monotonic() + timeout
    while "up" not in log.read_text() and time.monotonic() < end and (p is None or p.poll() is None):
        time.sleep(0.1)
    return "up" in log.read_text()


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def start_demo(tmp_path: Path) -> tuple[subprocess.Popen, set[int]]:
    """A long demo; returns once every node process (clock included) runs."""
    exe = Path(sys.executable).parent / "persmon"
    p = subprocess.Popen([str(exe), "demo", "--duration", "100000", "--speed", "20", "--out", str(tmp_path / "d"),
                          "--timeout", "300"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    end = time.monotonic() + 120
    kids: set[int] = set()
    while time.monotonic() < end and p.poll() is None:
        kids = children(p.pid)
        if len(kids) >= 5 and (tmp_path / "d" / "logs" / "persmon_clock.log").exists():  # 2 robots + 3 nodes
            break
        time.sleep(0.2)
    assert p.poll() is None and len(kids) >= 5, (kids, p.poll())
    return p, kids


def wait_gone(pids: set[int], timeout: float = 30.0) -> set[int]:
    end = time.monotonic() + timeout
    while time.monotonic() < end and any(alive(q) for q in pids):
        time.sleep(0.2)
    return {q for q in pids if alive(q)}


def test_sigterm_to_the_demo_stops_every_node(tmp_path):
    p, kids = start_demo(tmp_path)
    os.kill(p.pid, signal.SIGTERM)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 130, out
    assert "interrupted" in out
    assert wait_gone(kids) == set(), out


def test_sigkill_to_the_demo_leaves_no_orphan(tmp_path):
    """What ``subprocess.run(timeout=...)`` does to it: the nodes get SIGTERM from the kernel (parent death)."""
    p, kids = start_demo(tmp_path)
    p.kill()
    p.wait(timeout=30)
    left = wait_gone(kids | supervised_by(p.pid))
    end = time.monotonic() + 5  # and none it was starting at the kill turns up later
    while time.monotonic() < end and not left:
        left = supervised_by(p.pid)
        time.sleep(0.2)
    who = {q: describe(q, tmp_path / "d" / "logs") for q in left}
    for q in left:  # do not leak them into the next test, but fail
        os.kill(q, signal.SIGKILL)
    assert left == set(), who


def describe(pid: int, logs: Path) -> str:
    """A survivor's command line and the end of its log (which node, and where it stood)."""
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:300]
    except OSError:
        return "gone"
    tails = [f"{f.name}: {f.read_text()[-600:]}" for f in sorted(logs.glob("*.log"))
             if f.stem.split(".")[0] in cmd]
    return cmd + "\n" + "\n".join(tails)


CHILD = """
import sys, time
import rclpy.node
from persmon_planner.nodes.common import spin_node
hang = sys.argv[1] == "hang"
def on_shutdown(node):
    print("on_shutdown", flush=True)
    while hang:
        time.sleep(1)
def factory():
    node = rclpy.node.Node("persmon_watch_probe")
    print("up", flush=True)  # spin_node has started its watch before it calls the factory
    return node
sys.exit(spin_node(factory, on_shutdown=on_shutdown))
"""

PARENT = """
import os, subprocess, sys, time
env = dict(os.environ, PERSMON_SUPERVISOR_PID=str(os.getpid()),
           PERSMON_SUPERVISOR_GRACE="8" if sys.argv[2] == "hang" else "20")
p = subprocess.Popen([sys.executable, "-c", sys.argv[1], sys.argv[2]], env=env, stdout=open(sys.argv[3], "w"))
print(p.pid, flush=True)
time.sleep(600)
"""


@pytest.mark.parametrize("mode", ["normal", "hang"])
def test_a_node_whose_supervisor_died_without_a_death_signal_ends(tmp_path, mode):
    """No PR_SET_PDEATHSIG here (the case of the CI run that left a node behind): the node notices that its
    supervisor is gone and shuts down; one whose shutdown hangs is ended ``grace`` (8) s later, code 143.
    (A normal node gets 20 s: a 1-2 s grace ended loaded nodes before their on_shutdown, see below.)"""
    log = tmp_path / "child.log"
    sup = subprocess.Popen([sys.executable, "-c", PARENT, CHILD, mode, str(log)], stdout=subprocess.PIPE, text=True)
    child = int(sup.stdout.readline())
    assert wait_up(log), log.read_text()
    sup.kill()
    sup.wait(timeout=10)
    left = wait_gone({child}, timeout=30)
    if left:
        os.kill(child, signal.SIGKILL)
    text = log.read_text()
    assert not left and "on_shutdown" in text, text


@pytest.mark.parametrize("mode", ["normal", "hang"])
def test_a_node_whose_shutdown_hangs_after_sigint_ends_with_its_stacks(tmp_path, mode):
    """SIGINT to a node run by hand (no supervisor): it ends at once (code 0); one whose shutdown hangs is
    ended ``$PERSMON_SHUTDOWN_GRACE`` (8) s after it with code 1, and stderr shows where it hung.  (The grace
    was 1 s for both: in a suite run at load ~14 the normal node, slow to get from the context's shutdown to
    its on_shutdown, was ended by the watch before it printed; the normal node now has 20 s.  The hanging one
    had 3 s until a suite run on a loaded machine ended it, too, before its on_shutdown.)"""
    log, err = tmp_path / "child.log", tmp_path / "child.err"
    env = {k: v for k, v in os.environ.items() if k != "PERSMON_SUPERVISOR_PID"}
    env["PERSMON_SHUTDOWN_GRACE"] = "8" if mode == "hang" else "20"
    with open(log, "w") as out, open(err, "w") as fh:
        p = subprocess.Popen([sys.executable, "-c", CHILD, mode], stdout=out, stderr=fh, env=env)
    assert wait_up(log), log.read_text() + err.read_text()
    time.sleep(0.5)  # spinning
    p.send_signal(signal.SIGINT)
    try:
        code = p.wait(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        raise
    assert "on_shutdown" in log.read_text(), (code, log.read_text(), err.read_text())
    if mode == "normal":
        assert code == 0, err.read_text()
        assert "did not end" not in err.read_text()
    else:
        assert code == 1, err.read_text()
        text = err.read_text()
        assert "did not end within 8 s of its shutdown" in text and "in on_shutdown" in text, text


def test_spin_node_that_has_returned_does_not_end_its_process_later(tmp_path):
    """A program (a test, say) that ran ``spin_node`` and goes on after it: the shutdown watch ends with the
    node's clean-up, so ``$PERSMON_SHUTDOWN_GRACE`` later the program is still there (a pytest worker that
    had run ``spin_node`` in-process was ended 20 s later, in the middle of another test).  On the way: what
    was alive once the node was built is frozen out of the garbage collector's walks (``freeze_startup``)."""
    code = ("import gc, os, sys, threading, time\n"
            "import rclpy, rclpy.node\n"
            "from persmon_planner.nodes.common import spin_node\n"
            "print('frozen before', gc.get_freeze_count(), flush=True)\n"
            "def factory():\n"
            "    node = rclpy.node.Node('persmon_watch_probe3')\n"
            "    threading.Timer(0.5, rclpy.try_shutdown).start()\n"
            "    return node\n"
            "print('spin_node', spin_node(factory), flush=True)\n"
            "print('frozen after', gc.get_freeze_count(), flush=True)\n"
            "time.sleep(4.0)\n"
            "print('still here', flush=True)\n")
    env = {k: v for k, v in os.environ.items() if k != "PERSMON_SUPERVISOR_PID"}
    env["PERSMON_SHUTDOWN_GRACE"] = "1.5"  # (0.3 s: a loaded machine may take that long to get to spin_node's end)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0 and "spin_node 0" in r.stdout and "still here" in r.stdout, r.stdout + r.stderr
    frozen = {ln.split()[1]: int(ln.split()[2]) for ln in r.stdout.splitlines() if ln.startswith("frozen")}
    assert frozen["before"] == 0 and frozen["after"] > 10_000, frozen  # rclpy's and the node's objects, at least
    assert "did not end" not in r.stderr


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_a_child_whose_launcher_died_before_its_death_signal_was_set_ends_before_exec():
    """demo_processes._own_group with the launcher's pid: a child that finds another parent (the launcher died
    between fork and prctl, so PR_SET_PDEATHSIG will never fire) exits 143 instead of starting the node; the
    control, with the right parent, runs."""
    from persmon_planner.demo_processes import _own_group

    orphan = subprocess.Popen([sys.executable, "-c", "print('ran')"], stdout=subprocess.PIPE, text=True,
                              preexec_fn=functools.partial(_own_group, _dead_pid()))
    out, _ = orphan.communicate(timeout=30)
    assert orphan.returncode == 143 and "ran" not in out
    control = subprocess.Popen([sys.executable, "-c", "print('ran')"], stdout=subprocess.PIPE, text=True,
                               preexec_fn=functools.partial(_own_group, os.getpid()))
    out, _ = control.communicate(timeout=30)
    assert control.returncode == 0 and "ran" in out


def test_a_node_whose_supervisor_was_gone_before_it_started_exits_at_once(tmp_path):
    """``$PERSMON_SUPERVISOR_PID`` names a process that no longer exists: the node exits 143 at once (the orphan
    clock of a SIGKILLed demo drove the next test's nodes); naming a live process that is not the parent (a
    node run by hand from a demo's environment) changes nothing, the control."""
    log = tmp_path / "child.log"
    # the control's normal shutdown must not meet the watch's deadline on a loaded machine (a 1 s grace ended it
    # with code 1 in a CI run)
    env = dict(os.environ, PERSMON_SUPERVISOR_PID=str(_dead_pid()), PERSMON_SHUTDOWN_GRACE="20")
    r = subprocess.run([sys.executable, "-c", CHILD, "normal"], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 143 and "up" not in r.stdout, r.stdout + r.stderr
    assert "was gone before this node started" in r.stderr
    env["PERSMON_SUPERVISOR_PID"] = "1"  # alive, not our parent
    with open(log, "w") as fh:
        p = subprocess.Popen([sys.executable, "-c", CHILD, "normal"], stdout=fh, stderr=subprocess.STDOUT, env=env)
    assert wait_up(log, p) and p.poll() is None, log.read_text()
    p.send_signal(signal.SIGINT)
    assert p.wait(timeout=30) == 0, log.read_text()


def test_stop_order_monitor_first_recorder_last(tmp_path):
    """``stop``: the monitor exits before any robot gets SIGINT (robots leaving under a running monitor
    would be reported lost at the end of every run), the recorder only after all the others."""
    from persmon_planner.demo_processes import _own_group, stop

    log = tmp_path / "order.txt"
    code = ("import signal, sys, time\n"
            "def h(*a):\n"
            f"    open({str(log)!r}, 'a').write(sys.argv[1] + ' %.6f\\n' % time.monotonic()); time.sleep(0.3)"
            "; sys.exit(0)\n"
            "signal.signal(signal.SIGINT, h)\n"
            "print('up', flush=True)\n"
            "while True: time.sleep(0.05)\n")
    names = ["persmon_robot_0", "persmon_recorder", "persmon_monitor", "persmon_clock"]
    procs = [(n, subprocess.Popen([sys.executable, "-c", code, n], stdout=subprocess.PIPE, preexec_fn=_own_group))
             for n in names]
    for _, p in procs:
        assert p.stdout.readline().strip() == b"up"
    stop(procs, grace=10)
    got = [line.split() for line in log.read_text().splitlines()]
    order = [n for n, _ in sorted(got, key=lambda x: float(x[1]))]
    assert order[0] == "persmon_monitor" and order[-1] == "persmon_recorder" and len(order) == 4, got
    t = {n: float(s) for n, s in got}
    assert t["persmon_robot_0"] - t["persmon_monitor"] >= 0.25  # the monitor had exited (0.3 s handler)
    assert all(p.poll() is not None for _, p in procs)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the swallowed raise, on purpose
def test_a_swallowed_sigterm_is_raised_again_by_the_wait_loops():
    """A handler's raise that lands in a finaliser is only printed ("Exception ignored"), as a CI run showed
    (the demo went on after SIGTERM); the supervising loops raise it again from what the handler noted."""
    import gc

    from persmon_planner import demo_processes as dp

    dp._SIGNALLED.clear()

    class Finalised:
        def __del__(self):
            dp._raise_terminated(signal.SIGTERM, None)  # the signal arriving while a finaliser runs

    Finalised()
    gc.collect()  # nothing propagated: Python printed "Exception ignored in ..."
    with pytest.raises(dp._Terminated, match="SIGTERM"):
        dp._check_signalled()
    dp._SIGNALLED.clear()
    dp._check_signalled()  # no signal: nothing
