"""Helpers shared by persmon nodes: safe JSON subscriptions, sim time, clean spinning."""

from __future__ import annotations

import copy
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any, TypeVar

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from persmon_msgs_json import Message, MessageError, Visit, Visits, loads, visit_list
from persmon_msgs_json.auth import AuthError, TeamAuth, load_key

from ..instance import InstanceError

M = TypeVar("M", bound=Message)


def log_at_shutdown(node: Node, msg: str) -> None:
    """Log ``msg`` from a shutdown hook; the ROS logger may already be gone then, so print instead."""
    try:
        node.get_logger().info(msg)
    except Exception:  # noqa: BLE001 - logging may already be shut down
        print(msg, flush=True)


def use_sim_time(node: Node) -> None:
    """Every persmon node but the clock runs on /clock (thesis time is simulated time)."""
    node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])


def now_s(node: Node) -> float:
    """The node's current (simulated) time in seconds."""
    return node.get_clock().now().nanoseconds * 1e-9


class InputGuard:
    """A node's defences for what it receives and its signature on what it publishes.

    Parameters (declared by the first :func:`subscribe_json` / :func:`wrap_for` of a node):
    the size limits of ``persmon_msgs_json.Limits`` (``max_message_bytes``, ``max_depth``,
    ``max_vertices``, ``max_edges``, ``max_robots``, ``max_walk_length``) and ``team_key_file``
    ('' = no authentication; else every message published is signed and every message received
    must be, see ``persmon_msgs_json.auth``).

    ``counts``: per topic, messages ``accepted``, ``refused`` (malformed, too large, or rejected by
    the handler with a MessageError/InstanceError naming the field) and ``errors`` (any other
    exception: a bug, logged with its traceback; tests require none); ``auth``: the TeamAuth
    counts (unsigned, forged, replayed).
    """

    def __init__(self, node: Node) -> None:
        from persmon_msgs_json import DEFAULT_LIMITS, Limits

        def p(name: str, default: Any) -> Any:
            if not node.has_parameter(name):
                node.declare_parameter(name, default)
            return node.get_parameter(name).value

        self.node = node
        self.limits = Limits(**{f: int(p(f, getattr(DEFAULT_LIMITS, f))) for f in Limits.__dataclass_fields__})
        key_file = str(p("team_key_file", ""))
        self.auth: TeamAuth | None = None
        if key_file:
            self.auth = TeamAuth(load_key(key_file), sender=node.get_fully_qualified_name())
            node.get_logger().info("messages are signed and verified with the team key "
                                   f"(HMAC-SHA256, {key_file})")
        else:
            node.get_logger().warning("no team_key_file: this team is unauthenticated (any process on the ROS "
                                      "domain can forge visits, plans and commands; persmon demo and the launch "
                                      "file create a key per run, see docs/reliability.md)")
        self.counts: dict[str, dict[str, int]] = {}
        self.last_error = ""  # the traceback of the last ``errors`` entry (for tests and reports)
        self.last_refusal = ""  # why the last message was refused (it names the field)

    def count(self, topic: str, what: str) -> None:
        c = self.counts.setdefault(topic, {"accepted": 0, "refused": 0, "errors": 0})
        c[what] += 1

    def summary(self) -> dict[str, Any]:
        """Counts for reports: per topic, totals, and the authentication counts."""
        tot = {k: sum(c[k] for c in self.counts.values()) for k in ("accepted", "refused", "errors")}
        return {"topics": {t: dict(c) for t, c in self.counts.items()}, **tot,
                "auth": dict(self.auth.counts) if self.auth is not None else None}

    def receive(self, cls: type[M] | tuple[type[M], ...], topic: str, data: Any) -> M:
        """Limits, decoding, authentication, schema: raises MessageError (AuthError) and nothing else.
        ``cls`` may be a tuple of message types: the document's ``type`` picks one."""
        doc = loads(data, self.limits, tree=False)
        if isinstance(cls, tuple):
            t = doc.get("type") if isinstance(doc, dict) else None
            pick = next((c for c in cls if c.TYPE == t), None)
            if pick is None:
                raise MessageError(f"type: expected one of {[c.TYPE for c in cls]}, got {str(t)[:40]!r}")
            cls = pick
        doc = cls.admit(doc, self.limits)
        if self.auth is not None:
            self.auth.verify(doc, topic)
        return cls.from_doc(doc, self.limits, admitted=True)

    def wrap(self, topic: str, msg: Message) -> String:
        text = msg.to_json()
        return String(data=self.auth.sign_json(text, topic) if self.auth is not None else text)


def guard(node: Node) -> InputGuard:
    """The node's InputGuard, created on first use."""
    g = getattr(node, "_persmon_guard", None)
    if g is None:
        g = InputGuard(node)
        node._persmon_guard = g  # type: ignore[attr-defined]
    return g


def wrap_for(node: Node, topic: str, msg: Message) -> String:
    """``msg`` as a std_msgs/String for ``topic``, signed when the node has a team key."""
    return guard(node).wrap(topic, msg)


def publish_json(node: Node, pub, msg: Message) -> None:
    """Publish ``msg`` on ``pub`` (signed when the node has a team key).  Once the node's context is shut
    down (SIGINT arrived while a callback ran) there is nobody to publish to: dropped, not raised."""
    if not node.context.ok():
        return
    pub.publish(guard(node).wrap(pub.topic_name, msg))


def plan_robots(node: Node) -> set[int]:
    """The robots of every plan ``node`` has held so far (``node.plan``, remembered across re-plans, so a
    robot dropped after a loss and back again is still one of the run's); empty before any plan."""
    seen: set[int] = getattr(node, "_persmon_plan_robots", set())
    plan = getattr(node, "plan", None)
    if plan is not None and hasattr(plan, "robots"):
        seen |= {r.robot for r in plan.robots}
    node._persmon_plan_robots = seen  # type: ignore[attr-defined]
    return seen


def check_visits(node: Node, vs: list[Visit], inst=None, robots: set[int] | None = None) -> None:
    """Refuse (MessageError naming the entry and field) visits dated past the run's horizon
    (persmon_planner.message_checks), of a robot no plan has (``robots``), or, with ``inst``, at a
    vertex the instance lacks; before any of them is handled."""
    from ..message_checks import check_robot, check_time, horizon

    plan = getattr(node, "plan", None)
    limit = horizon(now_s(node), getattr(plan, "start_time", 0.0) if plan is not None else 0.0)
    many = len(vs) > 1
    for k, v in enumerate(vs):
        at = f"visits[{k}]." if many else ""
        check_time(v.arrive, f"{at}arrive", limit)
        check_time(v.depart, f"{at}depart", limit)
        check_robot(v.robot, robots, f"{at}robot")
        if inst is not None:
            try:
                inst.idx(v.vertex)
            except InstanceError as exc:
                raise MessageError(f"{at}vertex: {exc}") from None


def each_visit(node: Node, on_visit: Callable[[Visit], None]) -> Callable[[Visit | Visits], None]:
    """A callback for ``(Visit, Visits)`` on /persmon/visits that hands ``on_visit`` each visit in order.
    A batch with a vertex the node's instance (``node.inst``) lacks is refused whole (MessageError
    naming the entry) before any of its visits is handled."""
    def cb(msg: Visit | Visits) -> None:
        vs = visit_list(msg)
        inst = getattr(node, "inst", None)
        check_visits(node, vs, inst if len(vs) > 1 else None, plan_robots(node))
        for v in vs:
            on_visit(v)
    return cb


LATCHED_READER_DEPTH = 100


class VisitPublishers:
    """Logs ``<who>: hears N visit publishers`` once every robot's visit publisher is matched.

    ``persmon demo`` starts simulated time only after every reader of ``/persmon/visits`` has logged
    it, because a visit published before DDS matched a reader is lost to that reader.
    """

    def __init__(self, node: Node, who: str) -> None:
        self.node, self.who = node, who
        self.announced = 0  # the team size last announced

    def check(self, robots: int) -> None:
        """Call on each tick with the team size of the plan in force (0 before a plan)."""
        if robots <= self.announced:
            return
        from persmon_msgs_json import topics

        n = self.node.count_publishers(topics.VISITS)
        if n >= robots:
            self.announced = robots
            self.node.get_logger().info(f"{self.who}: hears {n} visit publishers")


def latched_reader(qos):
    """A reader of a latched topic (transient local, depth 1) keeps ``LATCHED_READER_DEPTH`` samples.

    With depth 1, every sample that arrives before the executor takes the previous one replaces it:
    a node on the domain publishing junk on /persmon/plan could push the genuine plan out of a
    starting robot's queue (at matching, every writer's latched sample arrives at once) and the
    robot would never patrol.  The writers keep depth 1 (late joiners get the last plan only);
    depth is no part of QoS compatibility."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile

    if (isinstance(qos, QoSProfile) and qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
            and qos.history == HistoryPolicy.KEEP_LAST and qos.depth < LATCHED_READER_DEPTH):
        qos = copy.copy(qos)
        qos.depth = LATCHED_READER_DEPTH
    return qos


def subscribe_json(node: Node, cls: type[M] | tuple[type[M], ...], topic: str, callback: Callable[[M], None], qos,
                   drain: int = 0, **kwargs) -> object:
    """Subscribe to JSON messages of type ``cls``; whatever arrives, the node survives.

    A message that fails the size limits, decoding, authentication or the schema, or that the
    callback rejects with a MessageError or InstanceError (which name the field), is counted and
    logged as a warning in one line (throttled to one line a second per topic under a flood, the
    counts in it).  Any other exception from the callback is a bug: counted under ``errors`` and
    logged at error level with its traceback, and the message is dropped.  A callback that
    rejects a message must do so before changing any state.

    ``kwargs`` go to ``create_subscription`` (e.g. ``event_callbacks``).  ``drain``: after each
    message, also handle up to this many more that are already queued (one executor round costs
    O(entities of the node); a busy stream such as the visits would otherwise be read one
    message per round).
    """
    g = guard(node)
    log = node.get_logger()
    last_log = {"t": -1e18, "quiet": 0}
    name = "/".join(c.TYPE for c in cls) if isinstance(cls, tuple) else cls.TYPE

    def warn(text: str) -> None:
        now = time.monotonic()
        if now - last_log["t"] >= 1.0:
            more = f" (and {last_log['quiet']} more since the last line)" if last_log["quiet"] else ""
            log.warning(text + more)
            last_log.update(t=now, quiet=0)
        else:
            last_log["quiet"] += 1

    def _cb(msg: String) -> None:
        try:
            parsed = g.receive(cls, topic, msg.data)
        except AuthError as exc:
            g.count(topic, "refused")
            warn(f"dropped {exc.kind} {name} message on {topic}: {exc} (auth counts {g.auth.counts})")
            return
        except MessageError as exc:
            g.count(topic, "refused")
            g.last_refusal = str(exc)
            warn(f"dropped malformed {name} message on {topic}: {exc}")
            return
        except Exception as exc:  # noqa: BLE001 - the parser raises only MessageError; anything else is a bug
            g.count(topic, "errors")
            g.last_error = traceback.format_exc()
            log.error(f"dropped {name} message on {topic}: parser bug {type(exc).__name__}: "
                      f"{str(exc)[:200]}\n{g.last_error}")
            return
        try:
            callback(parsed)
        except (MessageError, InstanceError) as exc:
            g.count(topic, "refused")
            g.last_refusal = str(exc)
            warn(f"dropped {name} message on {topic}: {str(exc)[:300]}")
            return
        except Exception as exc:  # noqa: BLE001 - a node must survive any input; but this is a bug
            g.count(topic, "errors")
            g.last_error = traceback.format_exc()
            log.error(f"dropped {name} message on {topic}: {type(exc).__name__}: {str(exc)[:200]}\n"
                      f"{g.last_error}")
            return
        g.count(topic, "accepted")

    def _drain(msg: String) -> None:
        _cb(msg)
        for _ in range(drain):
            try:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
            except Exception:  # noqa: BLE001 - shutting down (invalid context): the executor stops anyway
                return
            if got is None:
                return
            _cb(got[0])

    sub = node.create_subscription(String, topic, _drain if drain else _cb, latched_reader(qos), **kwargs)
    sub.persmon_guard = g  # type: ignore[attr-defined]
    return sub


PARENT_ENV = "PERSMON_SUPERVISOR_PID"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def watch_supervisor(grace: float | None = None, period: float = 0.5) -> threading.Thread | None:
    """A node started by ``persmon demo`` (``$PERSMON_SUPERVISOR_PID`` is its parent) must not outlive it.

    The demo also sets PR_SET_PDEATHSIG (SIGTERM at its death), but a CI run once left a node alive 30 s after
    the demo was SIGKILLed (which node, and why, unknown: the signal missed, or the shutdown hung).  This daemon
    thread notices the re-parenting itself: it shuts the ROS contexts down (the node's normal way out) and, if
    the process is still there ``grace`` s later (default ``$PERSMON_SUPERVISOR_GRACE`` or 10), ends it with
    ``os._exit(143)`` (143 = killed by SIGTERM).  A node whose supervisor was already gone when it started
    (the demo SIGKILLed while it launched its nodes) exits at once.  Nothing happens without the variable,
    or when it names a live process that is not the parent (a node run by hand)."""
    want = os.environ.get(PARENT_ENV, "")
    if not want.isdigit():
        return None
    if int(want) != os.getppid():
        if not _pid_alive(int(want)):  # started as the demo died: no death signal will come (demo_processes)
            print(f"persmon: supervisor {want} was gone before this node started; exiting", file=sys.stderr,
                  flush=True)
            os._exit(143)
        return None  # named, alive, not our parent: a node run by hand from a demo's environment
    if grace is None:
        grace = float(os.environ.get("PERSMON_SUPERVISOR_GRACE", "10"))

    def run() -> None:
        while os.getppid() == int(want):
            time.sleep(period)
        print(f"persmon: supervisor {want} is gone; shutting down", file=sys.stderr, flush=True)
        try:
            rclpy.try_shutdown()
        except Exception:  # noqa: BLE001 - the deadline below still holds
            pass
        time.sleep(grace)
        os._exit(143)

    t = threading.Thread(target=run, name="persmon-supervisor-watch", daemon=True)
    t.start()
    return t


def watch_shutdown(context: Any = None, grace: float | None = None, period: float = 0.5) -> threading.Event:
    """Bound the time a node takes to end once its ROS context is shut down (SIGINT, SIGTERM, the supervisor).

    A CI run once saw the lib/ planner, idle, not exit within 30 s of SIGINT, with nothing in its log after
    it (cause not found; it passed 6 of 6 runs alone).  This daemon thread polls ``context.ok()`` and, once
    it is false, gives the node ``grace`` s (default ``$PERSMON_SHUTDOWN_GRACE`` or 20: the monitor's final
    files and the recorder's bag are written in that time) to finish; after that it prints every thread's
    stack to stderr, which shows where the shutdown hung, and ends the process with ``os._exit(1)``.
    Setting the returned event (the node's ``main`` has finished its clean-up) ends the watch: a node run
    inside another program (a test) must not end that program later."""
    import faulthandler

    ctx = context or rclpy.get_default_context()
    if grace is None:
        grace = float(os.environ.get("PERSMON_SHUTDOWN_GRACE", "20"))
    finished = threading.Event()

    def run() -> None:
        while ctx.ok() and not finished.is_set():
            time.sleep(period)
        if finished.wait(grace):
            return
        print(f"persmon: the node did not end within {grace:g} s of its shutdown; its threads:", file=sys.stderr,
              flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        os._exit(1)

    threading.Thread(target=run, name="persmon-shutdown-watch", daemon=True).start()
    return finished


class TolerantExecutor(SingleThreadedExecutor):
    """rclpy's single-threaded executor, except that a message rclpy fails to take off the middleware is logged
    (``log``) and dropped (counted in ``dropped``) instead of ending the process.

    Seen once in a spray test under load: the planner died of ``RuntimeError: Unable to convert call argument
    '0' to Python object`` raised by ``take_message`` (cause not found: sprayed String messages with invalid
    UTF-8 are decoded with replacement characters, not refused).  A malformed message must not crash a node, and
    catching the error around ``spin_once`` is not enough: rclpy would leave the subscription marked as being
    taken and its callback group as executing, so that group (a node's default one: its timers too) never ran
    again.  Taking is the one step overridden here (``_take_subscription``; the callback runs after it, so an
    error in a callback still ends the node)."""

    def __init__(self, *args: Any, log: Callable[[str], None] | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.dropped = 0

    def _take_subscription(self, sub):  # noqa: ANN001, ANN202 - rclpy's signature
        try:
            return super()._take_subscription(sub)
        except RuntimeError as exc:
            if not self.context.ok():
                raise
            self.dropped += 1
            self.log(f"dropped a message on {sub.topic_name} that rclpy could not take "
                     f"({type(exc).__name__}: {exc}); {self.dropped} so far")
            return None


def light_type_support() -> None:
    """Give rclpy the ``import_type_support`` of ``rosidl_generator_py`` without the rest of that package.

    Each message type's first use imports ``rosidl_generator_py`` for that one function, and the package's
    ``__init__`` also imports its code generator (the IDL parser, the templates): about 80 CPU ms of every node
    process's start (``import rclpy, rosidl_generator_py``: 188 -> 267 ms, median of 16; bench/README, session
    13).  This registers the package module with only that function and the package's own ``__path__``, so its
    submodules import as before, and ``generate_py`` is loaded on first access.  Nothing is done if the package
    is imported already or is laid out otherwise."""
    import importlib.util
    import types

    if "rosidl_generator_py" in sys.modules:
        return
    spec = importlib.util.find_spec("rosidl_generator_py")
    if spec is None or not spec.submodule_search_locations:
        return
    pkg_dir = list(spec.submodule_search_locations)
    if not os.path.isfile(os.path.join(pkg_dir[0], "import_type_support_impl.py")):
        return
    pkg = types.ModuleType("rosidl_generator_py")
    pkg.__path__ = pkg_dir
    pkg.__file__ = spec.origin
    pkg.__spec__ = spec
    pkg.__package__ = "rosidl_generator_py"

    def __getattr__(name: str) -> Any:  # noqa: N807 - PEP 562 module attribute hook
        if name == "generate_py":
            from rosidl_generator_py.generate_py_impl import generate_py

            return generate_py
        raise AttributeError(f"module 'rosidl_generator_py' has no attribute {name!r}")

    pkg.__getattr__ = __getattr__
    sys.modules["rosidl_generator_py"] = pkg
    try:
        from rosidl_generator_py.import_type_support_impl import import_type_support
    except Exception:  # noqa: BLE001 - fall back to the package as it is
        del sys.modules["rosidl_generator_py"]
        return
    pkg.import_type_support = import_type_support
    pkg.__all__ = ["import_type_support", "generate_py"]


def freeze_startup() -> None:
    """Move every object alive once a node is built (modules, classes, the node) out of the garbage collector's
    reach (``gc.freeze``): they live as long as the process, yet each full collection would walk them all again,
    and so would the collection at exit.  A node process then costs about 120 CPU ms less (start and end of a
    node: 531 -> 407 ms, median of 16; bench/README, session 13).  What is made later is collected as before."""
    import gc

    gc.freeze()


def spin_until_shutdown(executor: SingleThreadedExecutor, poll: float = 1.0) -> None:
    """``rclpy.spin`` for an executor holding its nodes, except that its wait ends at least every ``poll`` wall s.

    In one CI run a node given SIGINT just after it was up stayed in the executor's wait until the shutdown
    watch's 20 s grace ended it: its context was shut down, but nothing woke the wait again (probably: rclpy's
    SIGINT handler wakes executors through a guard condition and shuts the contexts down, and an executor that
    wakes between the two sees a live context and waits again; tests/core/test_node_startup.py shows rclpy's
    ``spin`` waiting on after a shutdown that wakes nothing).  A wait bounded by ``poll`` sees the shut-down
    context within ``poll``; it costs one wake-up a second."""
    while executor.context.ok() and not executor._is_shutdown:
        executor.spin_once(timeout_sec=poll)


def spin_node(node_factory: Callable[[], Node], args: list[str] | None = None,
              on_shutdown: Callable[[Node], None] | None = None) -> int:
    """Standard ``main``: init, spin, clean up on Ctrl-C / external shutdown (ros2/demos style); started by the
    demo, the node also ends when the demo is gone (:func:`watch_supervisor`); a shutdown that hangs ends the
    process after a grace (:func:`watch_shutdown`)."""
    light_type_support()
    rclpy.init(args=args)
    watch_supervisor()
    finished = watch_shutdown()
    node = None
    code = 0
    try:
        executor = TolerantExecutor()
        node = node_factory()
        executor.log = node.get_logger().error
        freeze_startup()
        executor.add_node(node)
        try:
            spin_until_shutdown(executor)
        finally:
            executor.remove_node(node)  # (as rclpy.spin does)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # SIGINT shuts the context down between spin's ``ok()`` and the next wait set ("the given context is
        # not valid"; seen in a node's log under load): that is the shutdown asked for, not a failure
        if rclpy.ok():
            raise
    except SystemExit as exc:  # a node may finish on its own (e.g. the clock's stop_at)
        code = int(exc.code or 0)
    finally:
        try:
            if node is not None:
                if on_shutdown is not None:
                    on_shutdown(node)
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            finished.set()
    return code
