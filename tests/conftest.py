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
