"""bench/ and tools/ run outside pytest: every persmon name they import must exist.

A module split (demo -> demo_processes) once left tools/netns_patrol.py importing a name that had
moved, which only the netns process test found.  This checks every ``from persmon... import``
of the scripts, including the ones inside functions, against the installed packages.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _imports(path: Path) -> list[tuple[str, str]]:
    return [(n.module, a.name) for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, ast.ImportFrom) and n.module and n.module.split(".")[0].startswith("persmon")
            for a in n.names]


def _resolves(module: str, name: str) -> bool:
    m = importlib.import_module(module)
    if hasattr(m, name):
        return True
    try:
        importlib.import_module(f"{module}.{name}")
        return True
    except ImportError:
        return False


def test_every_script_import_resolves():
    scripts = sorted((ROOT / "bench").glob("*.py")) + sorted((ROOT / "tools").glob("*.py"))
    pairs = [(s.relative_to(ROOT), m, n) for s in scripts for m, n in _imports(s)]
    assert len(pairs) > 30  # the scripts do import the library
    missing = [p for p in pairs if not _resolves(p[1], p[2])]
    assert not missing, missing


def test_a_moved_name_is_caught():
    assert not _resolves("persmon_planner.demo", "no_such_name_here")
    assert _resolves("persmon_planner.demo_processes", "_own_group")
