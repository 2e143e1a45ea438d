"""List every persmon node's parameters, publishers and subscriptions from the live nodes (no docs
written by hand): each node class is instantiated in-process, in a context of its own, and read back.

``python tools/node_docs.py --write`` regenerates ``docs/nodes/<node>.md``; ``--check`` exits 1 when a
page differs from what the code declares (the test suite runs the same check).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# (page name, ros2 run package/executable, module, class, constructor kwargs)
NODES = [
    ("planner", "persmon_planner planner", "persmon_planner.nodes.planner_node", "PlannerNode"),
    ("monitor", "persmon_planner monitor", "persmon_planner.nodes.monitor_node", "MonitorNode"),
    ("clock", "persmon_planner clock", "persmon_planner.nodes.clock_node", "ClockNode"),
    ("world", "persmon_planner world", "persmon_planner.nodes.world_node", "WorldNode"),
    ("estimator", "persmon_planner estimator", "persmon_planner.nodes.estimator_node", "EstimatorNode"),
    ("viz", "persmon_planner viz", "persmon_planner.nodes.viz_node", "VizNode"),
    ("recorder", "persmon_planner recorder", "persmon_planner.nodes.recorder_node", "RecorderNode"),
    ("robot", "persmon_robot robot", "persmon_robot.robot_node", "RobotNode"),
    ("base_sim", "persmon_robot base_sim", "persmon_robot.base_sim_node", "BaseSimNode"),
    ("attacker", "persmon_robot attacker", "persmon_robot.attacker_node", "AttackerNode"),
]
# Declared by rclpy itself for every node, not by persmon.
RCLPY_PARAMETERS = {"use_sim_time", "start_type_description_service"}


def _qos(q) -> str:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    parts = ["reliable" if q.reliability == ReliabilityPolicy.RELIABLE else "best effort"]
    if q.durability == DurabilityPolicy.TRANSIENT_LOCAL:
        parts.append("transient local")
    parts.append("keep all" if q.history == HistoryPolicy.KEEP_ALL else f"depth {q.depth}")
    return ", ".join(parts)


def introspect(module: str, cls: str, overrides: dict | None = None) -> dict:
    """Parameters (name -> (default, type, description)), publishers and subscriptions of one node."""
    import rclpy
    from rclpy.parameter import Parameter

    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    try:
        node_cls = getattr(importlib.import_module(module), cls)
        node = node_cls(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in (overrides or {}).items()])
        try:
            params = {}
            for name, p in sorted(node._parameters.items()):
                if name.startswith("qos_overrides."):
                    continue
                d = node.describe_parameter(name)
                params[name] = (p.value, p.type_.name.lower(), d.description)
            pubs = sorted({(p.topic_name, p.msg_type.__name__, _qos(p.qos_profile)) for p in node.publishers
                           if p.topic_name not in ("/rosout", "/parameter_events")})
            subs = sorted({(s.topic_name, s.msg_type.__name__, _qos(s.qos_profile)) for s in node.subscriptions
                           if s.topic_name not in ("/parameter_events",)})
            doc = (sys.modules[module].__doc__ or "").strip()
            return {"name": node.get_name(), "params": params, "pubs": pubs, "subs": subs, "doc": doc}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def _fmt(v) -> str:
    if v == "(required)":
        return v
    if isinstance(v, str):
        return f"`'{v}'`" if v else "`''`"
    if isinstance(v, (list, tuple)):
        return "`" + repr(list(v)) + "`"
    return f"`{v}`"


def page(title: str, run: str, info: dict) -> str:
    out = [f"# {title}", "", f"`ros2 run {run}` (node name `{info['name']}`)", ""]
    if info["doc"]:
        out += [info["doc"].split("\n\n")[0], ""]
    out += ["## Publishes", "", "| topic | type | QoS |", "|---|---|---|"]
    out += [f"| `{t}` | `{m}` | {q} |" for t, m, q in info["pubs"]] or ["| (none) | | |"]
    out += ["", "## Subscribes", "", "| topic | type | QoS |", "|---|---|---|"]
    out += [f"| `{t}` | `{m}` | {q} |" for t, m, q in info["subs"]] or ["| (none) | | |"]
    out += ["", "Topics under a robot's namespace are shown for robot 0. Every message on a `String` topic",
            "is a JSON document of `persmon_msgs_json` ([Topics and messages](topics.md)).", "",
            "## Parameters", "",
            "Generated from the node's declarations (`ros2 param describe` shows the same text).", "",
            "| parameter | default | type | description |", "|---|---|---|---|"]
    for name, (v, typ, desc) in info["params"].items():
        out.append(f"| `{name}` | {_fmt(v)} | {typ} | {desc.replace('|', '/')} |")
    return "\n".join(out) + "\n"


# Extra declarations to read: parameters a node declares only in one mode, and required ones.
MODES = {"robot": [{"motion": "base"}], "recorder": []}
REQUIRED = {"recorder": {"output": ""}}  # a fresh temporary folder per instantiation


def _required(key: str) -> dict:
    import atexit
    import shutil
    import tempfile

    out = {}
    for name in REQUIRED.get(key, {}):
        tmp = tempfile.mkdtemp(prefix="persmon-docs-")
        atexit.register(shutil.rmtree, tmp, True)
        out[name] = str(Path(tmp) / "bag")
    return out


def node_info(key: str, mod: str, cls: str) -> dict:
    """The node's declarations in its default mode, with those of its other modes added."""
    info = introspect(mod, cls, _required(key))
    for name in REQUIRED.get(key, {}):
        v, typ, d = info["params"][name]
        info["params"][name] = ("(required)", typ, d)
    for extra in MODES.get(key, []):
        more = introspect(mod, cls, {**_required(key), **extra})
        for name, val in more["params"].items():
            info["params"].setdefault(name, val)
        info["params"] = dict(sorted(info["params"].items()))
        for k in ("pubs", "subs"):
            info[k] = sorted(set(info[k]) | set(more[k]))
    return info


def generate() -> dict[str, tuple[str, dict]]:
    return {key: (page(key, run, info), info) for key, run, mod, cls in NODES
            for info in [node_info(key, mod, cls)]}


def undescribed(pages: dict[str, tuple[str, dict]]) -> list[str]:
    return [f"{key}.{name}" for key, (_, info) in pages.items() for name, (_, _, d) in info["params"].items()
            if not d.strip()]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="write docs/nodes/<node>.md")
    ap.add_argument("--check", action="store_true", help="exit 1 if a page is stale or a parameter undescribed")
    a = ap.parse_args(argv)
    pages = generate()
    bad = undescribed(pages)
    stale = []
    for key, (text, _) in pages.items():
        path = ROOT / "docs" / "nodes" / f"{key}.md"
        if a.write:
            path.write_text(text)
        elif not path.is_file() or path.read_text() != text:
            stale.append(str(path.relative_to(ROOT)))
    for b in bad:
        print(f"no description: {b}", file=sys.stderr)
    for s in stale:
        print(f"stale: {s} (run python tools/node_docs.py --write)", file=sys.stderr)
    return 1 if (a.check and (bad or stale)) or (a.write and bad) else 0


if __name__ == "__main__":
    sys.exit(main())
