"""Shared fixtures: ROS environment for node tests, paths, small instances."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH_MAPS = ROOT.parent / "shared" / "benchmarks" / "patrolling_sim_maps"
sys.path.insert(0, str(ROOT / "tests"))  # tests/reference: the independent simulations, importable everywhere
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_LOG_DIR", str(ROOT / "out" / "ros_log"))
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)


@pytest.fixture
def root() -> Path:
    return ROOT


@pytest.fixture
def bench_maps() -> Path:
    if not BENCH_MAPS.is_dir():
        pytest.skip("shared/benchmarks not present beside the checkout")
    return BENCH_MAPS


@pytest.fixture
def fig31():
    """Thesis figure 3.1: a - b and a - c with unit edges."""
    from persmon_planner.instance import instance_from_dict

    return instance_from_dict({"name": "fig31", "vertices": [{"id": "a"}, {"id": "b"}, {"id": "c"}],
                               "edges": [{"source": "a", "target": "b", "length": 1},
                                         {"source": "a", "target": "c", "length": 1}]})


# ----------------------------------------------------------------------------- hypothesis profiles
# CI: the same examples every run (a failure reproduces); dev: random, with the blob to replay it.
from hypothesis import settings as _hsettings  # noqa: E402

_hsettings.register_profile("ci", derandomize=True, print_blob=True, deadline=None)
_hsettings.register_profile("dev", print_blob=True, deadline=None)
_hsettings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "dev"))


# ----------------------------------------------------------------------------- stale install
PACKAGES = ("persmon_msgs_json", "persmon_planner", "persmon_robot")


def _digest(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def stale_install(root: Path = ROOT) -> list[str]:
    """Files of src/ whose installed copy in this interpreter's prefix differs or is missing: the
    modules and package data, the lib/<pkg>/ executables and share/<pkg>/package.xml (the tests
    import the non-editable install, so an edit without ``make`` would test stale code)."""
    import importlib.util

    out = []
    for pkg in PACKAGES:
        src = root / "src" / pkg
        spec = importlib.util.find_spec(pkg)
        if spec is None or not spec.submodule_search_locations:
            out.append(f"{pkg}: not installed")
            continue
        inst = Path(list(spec.submodule_search_locations)[0]).resolve()
        if inst == (src / pkg).resolve():
            continue  # run against src/ (PYTHONPATH): nothing can be stale
        pairs = [(f, inst / f.relative_to(src / pkg)) for f in (src / pkg).rglob("*")
                 if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc"]
        pairs += [(f, Path(sys.prefix) / "lib" / pkg / f.name) for f in (src / "scripts").glob("*") if f.is_file()]
        pairs.append((src / "package.xml", Path(sys.prefix) / "share" / pkg / "package.xml"))
        for a, b in pairs:
            if not b.is_file() or _digest(a) != _digest(b):
                out.append(str(a.relative_to(root)))
    return out


def pytest_configure(config) -> None:
    if os.environ.get("PERSMON_ALLOW_STALE") or not (ROOT / "src").is_dir():
        return
    bad = stale_install()
    if bad:
        raise pytest.UsageError(
            f"the installed persmon packages in {sys.prefix} differ from src/ ({len(bad)} files, e.g. "
            f"{', '.join(bad[:3])}): run `make venv` (or `make test`), which reinstalls them; "
            "PERSMON_ALLOW_STALE=1 skips this check")


# ----------------------------------------------------------------------------- the heaviest tests first
def pytest_collection_modifyitems(config, items) -> None:
    """Tests marked ``heavy(seconds)`` first, the longest first, the rest in their order (a stable sort).
    pytest-xdist hands work out in collection order as workers free up, so a two-minute test collected
    last would run alone at the end while the other workers idle; started first, the short tests fill in
    around it (longest-processing-time-first scheduling)."""
    def cost(item) -> float:
        m = item.get_closest_marker("heavy")
        return -float(m.args[0]) if m is not None and m.args else 0.0

    items.sort(key=cost)


# ----------------------------------------------------------------------------- CPU per test (opt-in)
@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """With ``PERSMON_TEST_CPU=<file>``, append one line per test: its CPU seconds (this worker and every
    process it reaped, so a demo's nodes count once ``persmon demo`` has waited for them), its wall seconds,
    and its id. Wall time under ``-n 4`` on 2 cores says little of what a test costs; CPU does."""
    target = os.environ.get("PERSMON_TEST_CPU")
    if not target:
        yield
        return
    import resource
    import time

    def cpu() -> float:
        s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime

    c0, w0 = cpu(), time.monotonic()
    yield
    with open(target, "a") as fh:
        fh.write(f"{cpu() - c0:.2f}\t{time.monotonic() - w0:.2f}\t{item.nodeid}\n")


# ----------------------------------------------------------------------------- ROS domain per test
DOMAINS = range(101, 231)  # 0-232 are valid on Linux; 0-100 left to hand-run demos and `make demo`
_next_domain = [os.getpid() % len(DOMAINS)]


def acquire_domain():
    """(domain id, open lock file) for the first id not held by any process, round-robin from where
    the last one was taken (a per-process offset to start), locked with flock; None if all are held."""
    import fcntl

    for k in range(len(DOMAINS)):
        dom = DOMAINS[(_next_domain[0] + k) % len(DOMAINS)]
        fh = open(f"/tmp/persmon-ros-domain-{dom}.lock", "a+")  # noqa: SIM115 - held by the caller
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _next_domain[0] = (_next_domain[0] + k + 1) % len(DOMAINS)
        return dom, fh
    return None


def release_domain(fh) -> None:
    import fcntl

    fcntl.flock(fh, fcntl.LOCK_UN)
    fh.close()


@pytest.fixture(scope="session", autouse=True)
def worker_ros_domain():
    """The default ROS domain of this pytest process (each pytest-xdist worker its own, locked for the whole
    session): module- and session-scoped fixtures are set up before the per-test ``ros_domain`` below, so a
    demo they start used to run in the one ``ROS_DOMAIN_ID`` the Makefile gives every worker, and two workers'
    demos heard each other (a bag with another run's visits)."""
    got = acquire_domain()
    if got is None:
        pytest.fail(f"every ROS domain in {DOMAINS} is held by another test run")
    dom, fh = got
    old = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(dom)
    try:
        yield dom
    finally:
        if old is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = old
        release_domain(fh)


@pytest.fixture(autouse=True)
def ros_domain(monkeypatch):
    """Every test runs in a ROS domain no other test (of this run or another pytest on the machine)
    holds: ids are locked with flock on /tmp/persmon-ros-domain-<id>.lock for the test's duration,
    tried round-robin, so successive tests use different domains and a leftover node cannot talk
    into the next test.  Subprocesses inherit it through the environment."""
    got = acquire_domain()
    if got is None:
        pytest.fail(f"every ROS domain in {DOMAINS} is held by another test run")
    dom, fh = got
    monkeypatch.setenv("ROS_DOMAIN_ID", str(dom))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        yield dom
    finally:
        release_domain(fh)


# ----------------------------------------------------------------------------- record_property under xdist
def _plain(value):
    """``value`` as plain JSON data: pytest-xdist serialises user properties with execnet, which refuses
    numpy scalars (a numpy.float64 in one test's properties ended the whole parallel run)."""
    import json

    return json.loads(json.dumps(value, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


@pytest.fixture
def record_property(request):
    """pytest's ``record_property``, with the value converted to plain JSON data first."""

    def record(name: str, value) -> None:
        request.node.user_properties.append((name, _plain(value)))

    return record
