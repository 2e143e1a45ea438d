"""``persmon demo --plan FILE``: a plan made with ``persmon plan`` checked against the instance it is to run on
(no ROS).  Every refusal names the field: ``instance_name``, ``kind``, ``robots``, ``robots[k].robot``,
``robots[k].walk[i]`` / ``robots[k].vertices[i]`` (a vertex the instance lacks), ``robots[k].matrix[i][j]``
(a move along an edge the instance lacks), ``algorithm`` (a reactive plan's unknown strategy)."""

from __future__ import annotations

from pathlib import Path

from persmon_msgs_json import MessageError, Plan

from .instance import Instance
from .plans import plan_to_chains, plan_to_reactive, plan_to_walks

KINDS = ("walks", "markov", "reactive")


def load_plan_file(path: str | Path, inst: Instance, robots: int = 0) -> Plan:
    """The plan in ``path`` if it fits ``inst`` (and, with ``robots`` > 0, has that many robots); else
    ValueError ``--plan FILE: <field>: <problem>``.  The demo starts robots 0..R-1, so the plan's robot ids
    must be exactly those."""
    where = f"--plan {path}"
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ValueError(f"{where}: cannot read: {exc.strerror}") from None
    try:
        plan = Plan.from_json(text)
        if plan.kind not in KINDS:
            raise MessageError(f"kind: this demo runs {' or '.join(KINDS)} plans, got {plan.kind!r}")
        if plan.instance_name and plan.instance_name != inst.name:
            raise MessageError(f"instance_name: the plan is for {plan.instance_name!r}, the instance is {inst.name!r}")
        if not plan.robots:
            raise MessageError("robots: empty")
        ids = [r.robot for r in plan.robots]
        for k, rid in enumerate(ids):
            if ids.index(rid) != k:
                raise MessageError(f"robots[{k}].robot: robot {rid} appears twice")
        if sorted(ids) != list(range(len(ids))):
            bad = next(k for k, rid in enumerate(ids) if not 0 <= rid < len(ids))
            raise MessageError(f"robots[{bad}].robot: the demo starts robots 0..{len(ids) - 1} for a plan of "
                               f"{len(ids)} robots, got robot {ids[bad]}")
        if robots and robots != len(ids):
            raise MessageError(f"robots: the plan has {len(ids)} robots, --robots asks for {robots}")
        # every vertex and move checked (reactive: the strategy's name and every start vertex)
        {"walks": plan_to_walks, "markov": plan_to_chains, "reactive": plan_to_reactive}[plan.kind](inst, plan)
    except MessageError as exc:
        raise ValueError(f"{where}: {exc}") from None
    except ValueError as exc:  # an InstanceError
        raise ValueError(f"{where}: {exc}") from None
    return plan
