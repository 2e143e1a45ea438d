"""Shared bits of the ``persmon experiment`` tests."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest

MAPS = Path(__file__).resolve().parents[3] / "shared" / "benchmarks" / "patrolling_sim_maps"
EXE = str(Path(sys.executable).parent / "persmon")


@pytest.fixture
def maps() -> Path:
    if not (MAPS / "grid.graph").is_file():
        pytest.skip(f"patrolling_sim maps not found in {MAPS}")
    return MAPS


def write_config(path: Path, doc: dict) -> Path:
    path.write_text(json.dumps(doc))  # JSON is YAML
    return path


def rows(out: Path) -> list[dict]:
    with open(out / "results.csv") as fh:
        return list(csv.DictReader(fh))


def log_rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def visits_of(out: Path, cell: str) -> list[tuple[int, str, float, float]]:
    with open(out / "runs" / cell / "visits.csv") as fh:
        return [(int(r["robot"]), r["vertex"], float(r["arrive"]), float(r["depart"])) for r in csv.DictReader(fh)]


def by_params(out: Path, engine: str) -> dict[str, str]:
    """cell id of each parameter set (the engine aside) among ``engine``'s rows."""
    out_ = {}
    for r in log_rows(out):
        if r["engine"] == engine:
            key = json.dumps({k: r[k] for k in ("map", "algorithm", "robots", "seed", "duration", "motion",
                                                 "speed_cv", "comm_loss", "attrition")}, sort_keys=True)
            out_[key] = r["cell"]
    return out_
