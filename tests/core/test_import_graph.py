"""No import cycles in the library: the graph of every ``import`` statement (module level and inside
functions) between persmon_planner's modules, read with ``ast`` from the installed sources."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import persmon_planner

ROOT = Path(persmon_planner.__file__).parent


def _module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """module -> the persmon_planner modules it imports (``from .x import y`` counts x, or x.y when
    that is a module)."""
    mods = {_module_name(p, root): p for p in root.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")
                    up = up[: len(up) - (node.level - 1)]
                    base = ".".join(up + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != mod and t.startswith("persmon_planner") and t != "persmon_planner":
                    graph[mod].add(t)
    return graph


def find_cycle(graph: dict[str, set[str]], within: str) -> list[str] | None:
    """A cycle among the modules whose names start with ``within`` (None if there is none)."""
    nodes = [m for m in graph if m.startswith(within)]
    colour: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        colour[m] = 1
        stack.append(m)
        for t in sorted(graph[m]):
            if not t.startswith(within) or t.endswith("__init__"):
                continue
            if colour.get(t) == 1:
                return stack[stack.index(t):] + [t]
            if t not in colour and (c := visit(t)):
                return c
        colour[m] = 2
        stack.pop()
        return None

    for m in sorted(nodes):
        if m not in colour and (c := visit(m)):
            return c
    return None


def test_graph_finds_a_planted_cycle(tmp_path):
    pkg = tmp_path / "persmon_planner"
    (pkg / "game").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "game" / "__init__.py").write_text("")
    (pkg / "game" / "a.py").write_text("from .b import f\n")
    (pkg / "game" / "b.py").write_text("def f():\n    from . import a\n")
    (pkg / "game" / "c.py").write_text("from persmon_planner.game.a import f\n")
    g = import_graph(pkg)
    assert g["persmon_planner.game.a"] == {"persmon_planner.game.b"}
    assert g["persmon_planner.game.b"] == {"persmon_planner.game.a"}
    assert g["persmon_planner.game.c"] == {"persmon_planner.game.a"}
    assert find_cycle(g, "persmon_planner.game") in (
        ["persmon_planner.game.a", "persmon_planner.game.b", "persmon_planner.game.a"],
        ["persmon_planner.game.b", "persmon_planner.game.a", "persmon_planner.game.b"])


def test_game_ds_and_defender_do_not_import_each_other():
    g = import_graph()
    assert "persmon_planner.game._ds" in g["persmon_planner.game.defender"]
    assert "persmon_planner.game.defender" not in g["persmon_planner.game._ds"]
    assert find_cycle(g, "persmon_planner.game") is None


def test_ds_and_defender_import_alone():
    for mod in ("persmon_planner.game._ds", "persmon_planner.game.defender"):
        subprocess.run([sys.executable, "-c", f"import {mod}"], check=True, timeout=60)


LATENCY = "persmon_planner.latency"


def _reach(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for t in graph[todo.pop()]:
            if t not in seen:
                seen.add(t)
                todo.append(t)
    return seen


def test_latency_package_has_no_import_cycle():
    """Issue 24, "the house": planning -> exact solving -> bounds, never back (function-level imports count)."""
    g = import_graph()
    assert find_cycle(g, LATENCY) is None
    below = {  # module: what it must never reach, directly or through others
        "bounds": {"exact", "planners", "shared", "robustness"},
        "exact": {"planners", "shared", "robustness"},
        "single": {"bounds", "exact", "planners"},
        "cheap_bounds": {"bounds", "exact", "planners", "single", "grids"},
        "grids": {"bounds", "exact", "planners", "single"},
        "shared": {"bounds", "exact", "planners"},
    }
    for mod, banned in below.items():
        reached = {t.rpartition(".")[2] for t in _reach(g, f"{LATENCY}.{mod}") if t.startswith(LATENCY)}
        assert not reached & banned, (mod, sorted(reached & banned))
    assert f"{LATENCY}.exact" in g[f"{LATENCY}.planners"] and f"{LATENCY}.bounds" in g[f"{LATENCY}.exact"]


def test_latency_layers_import_alone_and_keep_their_names():
    code = ("from persmon_planner.latency.bounds import conflict_clique, exact_unit, exact_unit_values, "
            "lower_bound_report, pair_bound, share_bound\n"
            "from persmon_planner.latency.exact import MC_CAP, exact_walks, feasible, model_check_grids\n"
            "from persmon_planner.latency.planners import ALGORITHMS, lower_bound, plan_latency\n"
            "from persmon_planner.latency import cheap_bounds, grids\n"
            "assert lower_bound is share_bound is cheap_bounds.share_bound\n"
            "assert model_check_grids is grids.model_check_grids and exact_unit is grids.exact_unit\n"
            "assert 'exact' in ALGORITHMS\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    for mod in ("cheap_bounds", "grids", "single", "bounds", "exact", "shared", "planners"):
        subprocess.run([sys.executable, "-c", f"import {LATENCY}.{mod}"], check=True, timeout=60)
