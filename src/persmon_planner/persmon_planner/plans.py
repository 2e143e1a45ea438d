"""Plans as documents: convert between library results and the ``Plan`` message (no ROS).

Walk plans (chapter 3) carry vertex ids, holds and phases; Markov plans (chapters 4-5) carry
each robot's vertex ids and row-stochastic matrix.  Conversion back checks every id against
the instance and names the offending field.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from persmon_msgs_json import MessageError, Plan, RobotChain, RobotReactive, RobotWalk

from .instance.model import Instance
from .latency.walks import TimedWalk, latency


def walks_to_plan(inst: Instance, walks: list[TimedWalk], *, info: dict[str, Any] | None = None,
                  plan_id: int = 0, start_time: float = 0.0, robot_ids: list[int] | None = None) -> Plan:
    """``robot_ids[k]`` drives ``walks[k]`` (default: robot k)."""
    ids = robot_ids if robot_ids is not None else range(len(walks))
    robots = [RobotWalk(rid, [inst.ids[v] for v in w.vertices], list(w.holds), float(w.phase))
              for rid, w in zip(ids, walks)]
    return Plan(kind="walks", robots=robots, plan_id=plan_id, start_time=start_time,
                instance_name=inst.name, info=info or {})


def _positions(inst: Instance, ids: list[Any], where: str) -> list[int]:
    out = []
    for i, v in enumerate(ids):
        try:
            out.append(inst.idx(v))
        except ValueError:
            raise MessageError(f"{where}[{i}]: unknown vertex {v!r} (instance {inst.name!r})") from None
    return out


def plan_to_walks(inst: Instance, plan: Plan) -> dict[int, TimedWalk]:
    """Robot id -> TimedWalk; raises MessageError naming ``robots[k].walk[i]`` on a bad id."""
    if plan.kind != "walks":
        raise MessageError(f"kind: expected 'walks', got {plan.kind!r}")
    out = {}
    for k, r in enumerate(plan.robots):
        assert isinstance(r, RobotWalk)
        out[r.robot] = TimedWalk(_positions(inst, r.walk, f"robots[{k}].walk"), list(r.holds), r.phase)
    return out


def markov_to_plan(inst: Instance, policies: list[Any], *, info: dict[str, Any] | None = None,
                   plan_id: int = 0, start_time: float = 0.0, robot_ids: list[int] | None = None) -> Plan:
    """``policies``: objects with ``vertices`` (positions) and ``matrix`` (row-stochastic);
    ``robot_ids[k]`` follows ``policies[k]`` (default: robot k)."""
    ids = robot_ids if robot_ids is not None else range(len(policies))
    robots = [RobotChain(rid, [inst.ids[v] for v in p.vertices], np.asarray(p.matrix, dtype=float).tolist())
              for rid, p in zip(ids, policies)]
    return Plan(kind="markov", robots=robots, plan_id=plan_id, start_time=start_time,
                instance_name=inst.name, info=info or {})


def plan_to_chains(inst: Instance, plan: Plan) -> dict[int, tuple[list[int], np.ndarray]]:
    """Robot id -> (vertex positions, matrix) for a Markov plan, with edges checked.

    A transition i -> j (i != j) with positive probability needs an edge of the instance; the
    diagonal is staying one time unit (always allowed).
    """
    if plan.kind != "markov":
        raise MessageError(f"kind: expected 'markov', got {plan.kind!r}")
    out = {}
    L = inst.length_matrix
    for k, r in enumerate(plan.robots):
        assert isinstance(r, RobotChain)
        pos = _positions(inst, r.vertices, f"robots[{k}].vertices")
        P = np.asarray(r.matrix, dtype=float)
        a, b = np.nonzero(P > 0)
        for i, j in zip(a, b):
            if i != j and not np.isfinite(L[pos[i], pos[j]]):
                raise MessageError(f"robots[{k}].matrix[{i}][{j}]: no edge {r.vertices[i]!r} -> {r.vertices[j]!r}")
        out[r.robot] = (pos, P)
    return out


def reactive_to_plan(inst: Instance, algorithm: str, starts: dict[int, int], *, params: dict[str, Any] | None = None,
                     info: dict[str, Any] | None = None, plan_id: int = 0, start_time: float = 0.0) -> Plan:
    """A ``reactive`` plan: strategy ``algorithm`` with ``params``; robot id -> start vertex position."""
    check_reactive_algorithm(algorithm)
    robots = [RobotReactive(rid, inst.ids[int(v)]) for rid, v in sorted(starts.items())]
    return Plan(kind="reactive", robots=robots, plan_id=plan_id, start_time=start_time, instance_name=inst.name,
                info=info or {}, algorithm=algorithm, params=dict(params or {}))


def strategy_params_json(text: str, field: str = "params") -> dict[str, Any]:
    """A reactive strategy's parameters from their JSON text ('' = none); ValueError naming ``field``."""
    import json

    try:
        p = json.loads(text or "{}")
    except ValueError as exc:
        raise ValueError(f"{field}: not JSON ({exc})") from None
    if not isinstance(p, dict):
        raise ValueError(f"{field}: expected a JSON object")
    return p


def check_reactive_algorithm(algorithm: str, field: str = "algorithm") -> None:
    """ValueError naming ``field`` unless ``algorithm`` is one of the library's reactive strategies."""
    from .strategies import REACTIVE_ALGORITHMS

    if algorithm not in REACTIVE_ALGORITHMS:
        raise MessageError(f"{field}: unknown reactive strategy {algorithm!r} "
                           f"(one of {', '.join(REACTIVE_ALGORITHMS)})")


def plan_to_reactive(inst: Instance, plan: Plan) -> dict[int, int]:
    """Robot id -> start vertex position of a reactive plan; MessageError naming ``algorithm`` (an unknown
    strategy) or ``robots[k].start`` (a vertex the instance lacks)."""
    if plan.kind != "reactive":
        raise MessageError(f"kind: expected 'reactive', got {plan.kind!r}")
    check_reactive_algorithm(plan.algorithm)
    out = {}
    for k, r in enumerate(plan.robots):
        assert isinstance(r, RobotReactive)
        try:
            out[r.robot] = inst.idx(r.start)
        except ValueError:
            raise MessageError(f"robots[{k}].start: unknown vertex {r.start!r} (instance {inst.name!r})") from None
    return out


def evaluate_walk_plan(inst: Instance, plan: Plan) -> dict[str, Any]:
    """Exact latencies of a walk plan against r(v): the ``persmon evaluate`` report."""
    walks = list(plan_to_walks(inst, plan).values())
    L = latency(inst, walks)
    viol = [inst.ids[v] for v in np.nonzero(L > inst.r + 1e-9)[0]]

    def num(x: float) -> float | None:
        return None if not np.isfinite(x) else float(x)

    return {
        "kind": "walks",
        "robots": len(walks),
        "latency": {str(inst.ids[v]): num(L[v]) for v in range(inst.n)},
        "constraint": {str(inst.ids[v]): num(inst.r[v]) for v in range(inst.n)},
        "max_latency": num(float(L.max())),
        "max_weighted_latency": num(float(np.max(inst.phi * L))),
        "feasible": not viol,
        "violations": viol,
    }
