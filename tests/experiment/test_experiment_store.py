"""The results store: appended rows survive a torn write; results.csv only ever holds whole rows."""

from __future__ import annotations

import csv

from persmon_planner.experiment.store import COLUMNS, ResultStore


def row(cell: str, status: str = "ok", avg: float = 1.5) -> dict:
    return {"cell": cell, "map": "grid", "algorithm": "hcr", "robots": 2, "seed": 0, "status": status,
            "idleness.avg": avg}


def test_torn_last_line_dropped_and_cut(tmp_path):
    st = ResultStore(tmp_path)
    st.append(row("a"))
    st.append(row("b", status="failed"))
    with open(tmp_path / "results.jsonl", "ab") as fh:  # a kill in the middle of a write
        fh.write(b'{"cell":"c","map":"gr')
    st2 = ResultStore(tmp_path)
    assert sorted(st2.rows) == ["a", "b"]
    assert st2.done() == {"a"}  # the failed one is run again
    st2.append(row("b", avg=2.5))  # the re-run's row replaces the failed one
    st3 = ResultStore(tmp_path)
    assert st3.rows["b"]["status"] == "ok" and st3.rows["b"]["idleness.avg"] == 2.5
    lines = (tmp_path / "results.jsonl").read_bytes().splitlines(keepends=True)
    assert all(line.endswith(b"\n") for line in lines) and len(lines) == 3
    with open(tmp_path / "results.csv") as fh:
        got = list(csv.DictReader(fh))
    assert [r["cell"] for r in got] == ["a", "b"] and list(got[0]) == list(COLUMNS)
    assert got[1]["idleness.avg"] == "2.5"
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary file left behind


def test_table_rebuilt_from_the_log_at_the_end(tmp_path):
    """Rows appended within a second share one table rewrite; ``finish`` (the end of a sweep, Ctrl-C included)
    writes the table from the log on disk, also a row whose log line landed but whose table write did not."""
    st = ResultStore(tmp_path)
    for c in "abc":
        st.append(row(c))
    with open(tmp_path / "results.csv") as fh:
        assert [r["cell"] for r in csv.DictReader(fh)] == ["a"]  # b and c came within the same second
    with open(tmp_path / "results.jsonl", "ab") as fh:  # an interrupt after the log line, before the table
        fh.write(b'{"cell":"d","status":"ok"}\n')
    st.finish()
    with open(tmp_path / "results.csv") as fh:
        assert [r["cell"] for r in csv.DictReader(fh)] == ["a", "b", "c", "d"]
