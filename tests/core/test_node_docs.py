"""The node pages of the docs are generated from the nodes' own declarations: every parameter a node
declares has a description (``ros2 param describe`` shows it), and docs/nodes/<node>.md lists it."""

from __future__ import annotations

import sys

import pytest
from conftest import ROOT

sys.path.insert(0, str(ROOT / "tools"))


@pytest.fixture(scope="module")
def pages():
    import node_docs

    return node_docs.generate()


def test_every_declared_parameter_has_a_description(pages):
    import node_docs

    assert len(pages) == len(node_docs.NODES)
    assert sum(len(info["params"]) for _, info in pages.values()) > 100
    assert node_docs.undescribed(pages) == []


def test_the_node_pages_list_every_declared_parameter(pages):
    for key, (text, info) in pages.items():
        path = ROOT / "docs" / "nodes" / f"{key}.md"
        assert path.is_file(), f"{path} missing: run python tools/node_docs.py --write"
        on_page = path.read_text()
        missing = [n for n in info["params"] if f"| `{n}` |" not in on_page]
        assert not missing, f"{path.name} lacks {missing}: run python tools/node_docs.py --write"
        assert on_page == text, f"{path.name} is stale: run python tools/node_docs.py --write"


def test_a_parameter_described_in_the_table_reaches_ros(pages):
    from persmon_planner.nodes.params import describe

    assert pages["robot"][1]["params"]["robot_id"][2] == describe("robot", "robot_id") != ""
    assert pages["clock"][1]["params"]["speed"][2] != pages["robot"][1]["params"].get("speed", (0, 0, ""))[2]
