"""The token ring's wire format (thesis 4.7, Algorithm 6): agent entries, token identities, payload checks.

Used by :mod:`persmon_robot.token_ring` (the agent) and by the robot node, which refuses a malformed
payload (:func:`check_payload`) before the agent sees it.  No ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from persmon_msgs_json.schemas import Token
from persmon_planner.stochastic.model import MarkovPolicy, check_team_view, policy_from_entry

Tid = tuple[int, int, int]  # (epoch, seq, holder): a token's identity, ordered lexicographically
NO_TOKEN: Tid = (0, -1, -1)


def _entry(pol: MarkovPolicy, version: int, switch: float) -> dict[str, Any]:
    return {"v": int(version), "vertices": [int(v) for v in pol.vertices], "matrix": pol.matrix.tolist(),
            "switch": float(switch)}


@dataclass
class _Pending:
    """A proposal of ours (we are r) whose outcome we do not know yet."""

    pid: str
    k: int
    msg: Token
    deadline: float
    new_r: dict[str, Any]
    move: dict[str, Any]
    aborts: int = 0


@dataclass
class _AwaitAck:
    """A token pass we may have to re-send."""

    msg: Token
    tid: Tid
    deadline: float
    tries: int = 0


_REQUIRED = {"propose": ("pid", "tok", "vr", "vk", "r", "k", "move"), "accept": ("pid", "r", "k"),
             "reject": ("pid", "k"), "abort": ("pid", "tok")}


def check_payload(op: str, payload: dict[str, Any], n: int) -> None:
    """Refuse a token message whose payload the agent could not handle, before it touches any state.

    Types only (MessageError naming the field): ``gen`` an integer, ``tok`` three integers, ``pid`` a
    string or integer, ``vr``/``vk`` integers >= 0, ``r``/``k`` agent entries and ``team`` a team view
    (stochastic.model.policy_from_entry: row-stochastic chains on positions < n), ``clean`` robot ids,
    ``done`` a boolean, ``reason`` a string, ``move`` an object.  A well-formed message can still be a
    lie; only the team key (persmon_msgs_json.auth) keeps those out."""
    from persmon_msgs_json import MessageError

    def is_int(x: Any) -> bool:
        return isinstance(x, int) and not isinstance(x, bool)

    for key in _REQUIRED.get(op, ()):
        if key not in payload:
            raise MessageError(f"payload.{key}: missing in a {op!r} message")
    pl = payload
    if "gen" in pl and not is_int(pl["gen"]):
        raise MessageError("payload.gen: expected an integer")
    if "tok" in pl and not (isinstance(pl["tok"], list) and len(pl["tok"]) == 3 and all(map(is_int, pl["tok"]))):
        raise MessageError("payload.tok: expected three integers")
    if "pid" in pl and not (isinstance(pl["pid"], str) or is_int(pl["pid"])):
        raise MessageError("payload.pid: expected a string")
    for key in ("vr", "vk"):
        if key in pl and not (is_int(pl[key]) and pl[key] >= 0):
            raise MessageError(f"payload.{key}: expected an integer >= 0")
    for key in ("r", "k"):
        if key in pl:
            policy_from_entry(pl[key], n, f"payload.{key}")
    if "team" in pl:
        check_team_view(pl["team"], n)
    if "clean" in pl and not (isinstance(pl["clean"], list) and all(is_int(x) and x >= 0 for x in pl["clean"])):
        raise MessageError("payload.clean: expected a list of robot ids")
    if "done" in pl and not isinstance(pl["done"], bool):
        raise MessageError("payload.done: expected true or false")
    if "reason" in pl and not isinstance(pl["reason"], str):
        raise MessageError("payload.reason: expected a string")
    if "move" in pl and not isinstance(pl["move"], dict):
        raise MessageError("payload.move: expected an object")
    if "switch" in pl and not (isinstance(pl["switch"], (int, float)) and not isinstance(pl["switch"], bool)):
        raise MessageError("payload.switch: expected a number")


def _tid(tok: Any) -> Tid:
    if not isinstance(tok, list) or len(tok) != 3:
        return NO_TOKEN
    return int(tok[0]), int(tok[1]), int(tok[2])
