"""``persmon experiment`` configuration: keys, validation, the sweep's cells and their ids (no ROS).

A config is a YAML (or JSON) mapping.  Every key of :data:`KEYS` may be a scalar (fixed for every
cell) or a list (swept: the cells are the product of all lists).  ``attrition`` takes a number, a
list of numbers or ``null`` per cell, so a sweep over attrition settings is a list of those
(``attrition: [null, [1800]]``); a single list of numbers is a sweep of one-loss settings.

A cell is identified by a hash of its parameters (:func:`cell_id`): the canonical JSON of every
key with its value, the map by its path *and* the hash of its file's bytes, so a changed config
(or a changed map file) runs only its new cells.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..latency.planners import ALGORITHMS as WALK_ALGORITHMS

MARKOV_ALGORITHMS = ("regions", "direct-search", "orienteering-tours")


def reactive_algorithms() -> tuple[str, ...]:
    """The reactive strategies of ``persmon_planner.strategies`` (empty while that package is absent)."""
    try:
        from ..strategies import REACTIVE_ALGORITHMS
    except ImportError:
        return ()
    return tuple(REACTIVE_ALGORITHMS)


def algorithm_kind(name: str) -> str:
    """``walks``, ``markov`` or ``reactive``; ValueError naming ``algorithms`` for an unknown name."""
    if name in WALK_ALGORITHMS:
        return "walks"
    if name in MARKOV_ALGORITHMS:
        return "markov"
    if name in reactive_algorithms():
        return "reactive"
    known = sorted(WALK_ALGORITHMS) + list(MARKOV_ALGORITHMS) + list(reactive_algorithms())
    raise ValueError(f"algorithms: unknown algorithm {name!r} (known: {', '.join(known)})")


# key -> (default, checker name); the defaults are those of ``persmon demo``
KEYS: dict[str, Any] = {
    "maps": None,  # required
    "algorithms": None,  # required
    "robots": None,  # required
    "seeds": [0],
    "duration": 1800.0,
    "motion": "ideal",
    "speed_cv": 0.0,
    "stop_rate": 0.0,
    "stop_mean": 0.0,
    "comm_loss": 0.0,
    "comm_delay": 0.0,
    "comm_range": 0.0,
    "attrition": None,
    "risk": 0.0,
    "graph_latency": None,
    "graph_weight": 1.0,
    "graph_side": None,
    # run options (not swept, not part of a cell's id)
    "timeout": 0.0,
    "save_visits": False,
}
RUN_OPTIONS = ("timeout", "save_visits")
REQUIRED = ("maps", "algorithms", "robots")
# column order of a cell's parameters in results.csv
PARAM_COLUMNS = ("map", "algorithm", "robots", "seed", "duration", "motion", "speed_cv", "stop_rate", "stop_mean",
                 "comm_loss", "comm_delay", "comm_range", "attrition", "risk", "graph_latency", "graph_weight",
                 "graph_side")


def _num(key: str, v: Any, *, lo: float = 0.0, hi: float = math.inf, integer: bool = False,
         positive: bool = False) -> float | int:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{key}: expected a number, got {v!r}")
    if not math.isfinite(v):
        raise ValueError(f"{key}: expected a finite number, got {v!r}")
    if integer and int(v) != v:
        raise ValueError(f"{key}: expected an integer, got {v!r}")
    if v < lo or (positive and v <= 0) or v > hi:
        bound = f"> {lo:g}" if positive else f">= {lo:g}"
        raise ValueError(f"{key}: must be {bound}" + (f" and <= {hi:g}" if math.isfinite(hi) else "") + f", got {v!r}")
    return int(v) if integer else float(v)


def _attrition(v: Any) -> tuple[float, ...]:
    if v is None or v == [] or v == "none":
        return ()
    vals = v if isinstance(v, (list, tuple)) else [v]
    return tuple(sorted(_num("attrition", x, positive=True) for x in vals))


def _check(key: str, v: Any, base: Path) -> Any:
    """One value of ``key``, normalised; ValueError naming the key."""
    if key == "maps":
        if not isinstance(v, str) or not v:
            raise ValueError(f"maps: expected a file path, got {v!r}")
        p = Path(v).expanduser()
        p = p if p.is_absolute() else (base / p)
        if not p.is_file():
            raise ValueError(f"maps: {v!r}: no such file")
        return str(p.resolve())
    if key == "algorithms":
        if not isinstance(v, str):
            raise ValueError(f"algorithms: expected a name, got {v!r}")
        algorithm_kind(v)
        return v
    if key == "robots":
        return _num(key, v, lo=1, integer=True)
    if key == "seeds":
        return _num(key, v, lo=0, integer=True)
    if key == "duration":
        return _num(key, v, positive=True)
    if key == "motion":
        if v not in ("ideal", "base"):
            raise ValueError(f"motion: 'ideal' or 'base', got {v!r}")
        return v
    if key == "comm_loss":
        return _num(key, v, hi=1.0)
    if key in ("speed_cv", "stop_rate", "stop_mean", "comm_delay", "comm_range", "risk"):
        return _num(key, v, hi=1.0 if key == "risk" else math.inf)
    if key == "graph_latency":
        return None if v is None else _num(key, v, positive=True)
    if key == "graph_weight":
        return _num(key, v, positive=True)
    if key == "graph_side":
        if v is None:
            return None
        p = Path(str(v)).expanduser()
        p = p if p.is_absolute() else (base / p)
        if not p.is_file():
            raise ValueError(f"graph_side: {v!r}: no such file")
        return str(p.resolve())
    if key == "attrition":
        return _attrition(v)
    raise AssertionError(key)


@dataclass(frozen=True)
class Cell:
    """One run of the sweep: every parameter fixed."""

    params: tuple[tuple[str, Any], ...]  # (key, value) in PARAM_COLUMNS order, map as a resolved path

    def __getitem__(self, key: str) -> Any:
        return dict(self.params)[key]

    def as_dict(self) -> dict[str, Any]:
        return dict(self.params)

    @property
    def kind(self) -> str:
        return algorithm_kind(self["algorithm"])

    @property
    def id(self) -> str:
        return cell_id(self.as_dict())

    def row(self) -> dict[str, Any]:
        """The cell's parameters as results columns (map by its file stem, attrition as ``T1;T2``)."""
        d = self.as_dict()
        d["map"] = Path(d["map"]).stem
        d["attrition"] = ";".join(f"{t:g}" for t in d["attrition"])
        d["graph_side"] = Path(d["graph_side"]).name if d["graph_side"] else ""
        d["graph_latency"] = "" if d["graph_latency"] is None else d["graph_latency"]
        return d


_FILE_HASH: dict[str, str] = {}


def _file_hash(path: str) -> str:
    if path not in _FILE_HASH:
        _FILE_HASH[path] = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    return _FILE_HASH[path]


def cell_id(params: dict[str, Any]) -> str:
    """12 hex digits of the SHA-256 of the cell's canonical JSON (maps and side files by name and content)."""
    doc = dict(params)
    doc["map"] = [Path(doc["map"]).name, _file_hash(doc["map"])]
    if doc.get("graph_side"):
        doc["graph_side"] = [Path(doc["graph_side"]).name, _file_hash(doc["graph_side"])]
    doc["attrition"] = list(doc["attrition"])
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def plan_key(params: dict[str, Any]) -> str:
    """Id of a walk cell's first plan: what the planner sees (map, graph options, algorithm, robots,
    seed, and the noise with ``risk``).  Cells differing only in what happens after planning (engine,
    duration, attrition, motion without risk) share it, so they run the same plan."""
    keys = ["map", "graph_latency", "graph_weight", "graph_side", "algorithm", "robots", "seed", "risk"]
    if params.get("risk"):
        keys += ["speed_cv", "stop_rate", "stop_mean"]
    doc = {k: params.get(k) for k in keys}
    doc["map"] = [Path(doc["map"]).name, _file_hash(doc["map"])]
    if doc.get("graph_side"):
        doc["graph_side"] = [Path(doc["graph_side"]).name, _file_hash(doc["graph_side"])]
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


@dataclass(frozen=True)
class Config:
    """A validated config: swept values per key, and the run options."""

    values: dict[str, list[Any]]
    timeout: float
    save_visits: bool
    path: str = ""

    def cells(self) -> list[Cell]:
        """The product of every key's values, in a stable order (maps, algorithms, robots, seeds, then the rest)."""
        cols = {"map": "maps", "algorithm": "algorithms", "seed": "seeds"}
        keys = [cols.get(c, c) for c in PARAM_COLUMNS]
        out = []
        for combo in itertools.product(*(self.values[k] for k in keys)):
            out.append(Cell(tuple(zip(PARAM_COLUMNS, combo))))
        return out


def parse_config(doc: Any, base: Path | str = ".", path: str = "") -> Config:
    """Validate a config mapping (``base``: the directory relative paths are taken from)."""
    base = Path(base)
    if not isinstance(doc, dict):
        raise ValueError(f"config: expected a mapping of keys, got {type(doc).__name__}")
    for k in doc:
        if k not in KEYS:
            raise ValueError(f"config: unknown key {k!r} (known: {', '.join(KEYS)})")
    for k in REQUIRED:
        if doc.get(k) in (None, []):
            raise ValueError(f"{k}: required (a value or a list of values)")
    values: dict[str, list[Any]] = {}
    for k, default in KEYS.items():
        if k in RUN_OPTIONS:
            continue
        v = doc.get(k, default)
        if k == "attrition":
            if isinstance(v, list) and v and all(isinstance(x, (list, tuple)) or x is None for x in v):
                vals = v  # a sweep over attrition settings
            elif isinstance(v, list):
                vals = list(v) if v else [None]  # a sweep of one-loss settings
            else:
                vals = [v]
        else:
            vals = v if isinstance(v, list) else [v]
        if not vals:
            raise ValueError(f"{k}: an empty list")
        values[k] = list(dict.fromkeys(_check(k, x, base) for x in vals))  # duplicates once
    timeout = _num("timeout", doc.get("timeout", 0.0))
    save = doc.get("save_visits", False)
    if not isinstance(save, bool):
        raise ValueError(f"save_visits: expected true or false, got {save!r}")
    cfg = Config(values, float(timeout), save, path)
    for c in cfg.cells():  # combinations no engine runs: refused before any run starts
        _check_cell(c)
    return cfg


def _check_cell(c: Cell) -> None:
    kind = c.kind
    if kind != "walks" and c["risk"]:
        raise ValueError(f"risk: only for walk algorithms, not {c['algorithm']!r}")
    if c["motion"] == "ideal" and (c["speed_cv"] or c["stop_rate"] or c["stop_mean"]):
        raise ValueError("speed_cv/stop_rate/stop_mean: only with motion: base")
    if (c["stop_rate"] > 0) != (c["stop_mean"] > 0):
        raise ValueError("stop_rate/stop_mean: give both (halts need a rate and a mean duration)")
    if kind == "markov" and c["motion"] == "base":
        raise ValueError(f"motion: base drives walk and reactive plans, not Markov ({c['algorithm']!r})")
    if c["risk"] and c["motion"] != "base":
        raise ValueError("risk: needs motion: base and a noise (speed_cv)")
    if any(t >= c["duration"] for t in c["attrition"]):
        raise ValueError(f"attrition: every time must be < duration ({c['duration']:g}), got "
                         f"{list(c['attrition'])}")
    if len(c["attrition"]) >= c["robots"]:
        raise ValueError(f"attrition: {len(c['attrition'])} losses leave no robot of {c['robots']}")


def load_config(path: str | Path) -> Config:
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"config {str(p)!r}: not found")
    try:
        doc = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"config {str(p)!r}: not valid YAML: {str(exc).splitlines()[0]}") from None
    return parse_config(doc, p.parent, str(p))
