"""persmon experiment: config keys and values refused before any run starts; cells and their ids."""

from __future__ import annotations

import subprocess

import pytest
from conftest import EXE, write_config

from persmon_planner.experiment.config import parse_config


def base(maps) -> dict:
    return {"maps": [str(maps / "grid.graph"), str(maps / "example.graph")], "algorithms": ["hcr", "tsp-spacing"],
            "robots": [2, 4], "seeds": [0, 1], "duration": 300, "graph_latency": 2000}


def test_product_of_lists_and_fixed_scalars(maps):
    cfg = parse_config(base(maps))
    cells = cfg.cells()
    assert len(cells) == 16  # 2 maps x 2 algorithms x 2 team sizes x 2 seeds
    ids = [c.id for c in cells]
    assert len(set(ids)) == 16
    assert all(c["duration"] == 300.0 and c["motion"] == "ideal" for c in cells)
    assert {(c.row()["map"], c["algorithm"], c["robots"], c["seed"]) for c in cells} == {
        (m, a, r, s) for m in ("grid", "example") for a in ("hcr", "tsp-spacing") for r in (2, 4) for s in (0, 1)}
    # ids are a function of the parameters: the same config gives the same ids, a changed key new ones
    assert [c.id for c in parse_config(base(maps)).cells()] == ids
    other = parse_config({**base(maps), "duration": 301}).cells()
    assert not set(c.id for c in other) & set(ids)
    more = parse_config({**base(maps), "seeds": [0, 1, 2]}).cells()
    assert set(ids) < set(c.id for c in more) and len(more) == 24


def test_attrition_settings(maps):
    cfg = parse_config({**base(maps), "algorithms": "hcr", "attrition": [None, [100], [50, 150]], "robots": 4})
    assert sorted(set(c["attrition"] for c in cfg.cells())) == [(), (50.0, 150.0), (100.0,)]
    one = parse_config({**base(maps), "algorithms": "hcr", "attrition": [100, 200], "robots": 4})
    assert sorted(set(c["attrition"] for c in one.cells())) == [(100.0,), (200.0,)]


@pytest.mark.parametrize("change, field", [
    ({"colour": 1}, "unknown key 'colour'"),
    ({"robots": [2, 0]}, "robots: must be >= 1"),
    ({"robots": 2.5}, "robots: expected an integer"),
    ({"algorithms": ["hcr", "nope"]}, "algorithms: unknown algorithm 'nope'"),
    ({"maps": ["missing.graph"]}, "maps: 'missing.graph': no such file"),
    ({"motion": "fly"}, "motion: 'ideal' or 'base'"),
    ({"comm_loss": 1.5}, "comm_loss: must be >= 0 and <= 1"),
    ({"speed_cv": 0.2}, "speed_cv/stop_rate/stop_mean: only with motion: base"),
    ({"attrition": [300]}, "attrition: every time must be < duration"),
    ({"duration": -1}, "duration: must be > 0"),
    ({"seeds": "x"}, "seeds: expected a number"),
    ({"save_visits": "yes"}, "save_visits: expected true or false"),
])
def test_bad_key_or_value_refused_before_any_run(maps, tmp_path, change, field):
    cfg = write_config(tmp_path / "c.yaml", {**base(maps), **change})
    out = tmp_path / "out"
    p = subprocess.run([EXE, "experiment", str(cfg), "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("persmon: error: ") and field in lines[0], p.stderr
    assert not out.exists()  # nothing ran


def test_missing_required_key(maps):
    doc = base(maps)
    del doc["robots"]
    with pytest.raises(ValueError, match="robots: required"):
        parse_config(doc)


def test_scheduler_without_dask_says_how_to_install(maps, tmp_path, monkeypatch):
    import importlib.util

    from persmon_planner.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "distributed" else real(name, *a))
    cfg = write_config(tmp_path / "c.yaml", base(maps))
    assert main(["experiment", str(cfg), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert not (tmp_path / "o").exists()
