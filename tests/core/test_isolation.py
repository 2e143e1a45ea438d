"""The test environment itself: one locked ROS domain per test, and no stale install."""

from __future__ import annotations

import os
import subprocess
import sys

import conftest


def test_each_test_holds_its_own_locked_domain(ros_domain):
    """The domain is in the environment, and another process cannot take it while this test runs."""
    assert os.environ["ROS_DOMAIN_ID"] == str(ros_domain) and 101 <= ros_domain <= 230
    probe = ("import fcntl, sys\nf = open(sys.argv[1], 'a+')\ntry:\n    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)\n"
             "except OSError:\n    print('held')\nelse:\n    print('free')\n")
    p = subprocess.run([sys.executable, "-c", probe, f"/tmp/persmon-ros-domain-{ros_domain}.lock"],
                       capture_output=True, text=True, timeout=30)
    assert p.stdout.strip() == "held", p.stdout + p.stderr


def test_successive_tests_get_different_domains(ros_domain):
    """The next allocation, while this test's domain is held and after it is freed, is another id."""
    nxt = conftest.acquire_domain()
    assert nxt is not None and nxt[0] != ros_domain
    conftest.release_domain(nxt[1])
    again = conftest.acquire_domain()
    assert again is not None and again[0] not in (ros_domain, nxt[0])
    conftest.release_domain(again[1])


def test_the_installed_copy_matches_src(tmp_path):
    """conftest refuses to run when src/ and the install differ; here: the check sees an edit (on a copy
    of src/, so the checkout is never touched)."""
    import shutil

    assert conftest.stale_install() == []
    for pkg in conftest.PACKAGES:
        shutil.copytree(conftest.ROOT / "src" / pkg, tmp_path / "src" / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info", "test"))
    assert conftest.stale_install(tmp_path) == []
    f = tmp_path / "src" / "persmon_planner" / "persmon_planner" / "progress.py"
    f.write_text(f.read_text() + "\n# edited\n")
    assert conftest.stale_install(tmp_path) == ["src/persmon_planner/persmon_planner/progress.py"]
