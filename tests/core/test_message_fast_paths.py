"""The fast paths of message checking agree with the checks that name the field.

``check_tree`` first walks a document without building paths (``_tree_fine``) and walks it again, naming
the path, only when that walk is unsure; ``TruthEvents.parse`` takes its events in one loop
(``_events_fine``) and field by field only when that loop finds a fault.  Both are worth it on the world's
truth messages (thousands of events); here each is checked against the path-naming walk it stands in for.
"""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from persmon_msgs_json import Limits, MessageError
from persmon_msgs_json._base import _DupDict, _tree_fine, check_tree
from persmon_msgs_json.sensing import TruthEvent, TruthEvents, _event, _events_fine

_leaf = (st.none() | st.booleans() | st.integers(-2**64, 2**64) | st.floats() | st.text(max_size=4)
         | st.sampled_from([math.nan, math.inf, -math.inf, 2**63, -2**63, 2**63 - 1, 10**400]))
_tree = st.recursive(_leaf, lambda c: st.lists(c, max_size=4) | st.tuples(c, c)
                     | st.dictionaries(st.text(max_size=3), c, max_size=4), max_leaves=30)


def _slow_refuses(doc, limits: Limits) -> bool:
    """check_tree's path-naming walk alone (the fast walk patched out)."""
    import persmon_msgs_json._base as base

    fine = base._tree_fine
    base._tree_fine = lambda d, m: False
    try:
        check_tree(doc, limits)
    except MessageError:
        return True
    finally:
        base._tree_fine = fine
    return False


@settings(max_examples=400, deadline=None)
@given(doc=_tree, depth=st.integers(1, 6))
def test_the_fast_walk_passes_only_what_the_naming_walk_passes(doc, depth):
    limits = Limits(max_depth=depth)
    if _tree_fine(doc, depth):
        assert not _slow_refuses(doc, limits)
    # and check_tree, fast walk included, decides as the naming walk alone does
    try:
        check_tree(doc, limits)
        refused = False
    except MessageError:
        refused = True
    assert refused == _slow_refuses(doc, limits)


def test_the_fast_walk_is_taken_on_plain_documents_and_not_on_faults():
    plain = {"a": [1, 2.5, "x", None, True, {"b": [[-3]]}], "c": {"d": 2**63 - 1}}
    assert _tree_fine(plain, 32)
    for bad in ({"a": [1, math.nan]}, {"a": [math.inf]}, [2**63], {"a": {"b": [[1]]}}, [{1: 2}]):
        assert not _tree_fine(bad, 3 if bad == {"a": {"b": [[1]]}} else 32), bad
    dup = _DupDict({"a": 1})
    dup.dup = "a"
    assert not _tree_fine({"x": dup}, 32)
    with pytest.raises(MessageError, match=r"^x\.a: duplicated key"):
        check_tree({"x": dup})


_event_doc = st.fixed_dictionaries(
    {"id": st.one_of(st.integers(0, 50), st.integers(-2, 2**64), st.booleans(), st.floats()),
     "vertex": st.one_of(st.integers(-5, 5), st.text(max_size=2), st.integers(2**63, 2**64), st.booleans(),
                         st.none()),
     "start": st.one_of(st.floats(0, 12), st.integers(-1, 12), st.floats(), st.booleans(), st.just(10**400)),
     "duration": st.one_of(st.floats(0, 5), st.integers(0, 3), st.floats(), st.booleans(), st.text(max_size=1))})


@settings(max_examples=400, deadline=None)
@given(items=st.lists(st.one_of(_event_doc, _event_doc.map(lambda e: {k: v for k, v in e.items() if k != "id"}),
                                st.integers()), max_size=5),
       since=st.floats(0, 4), span=st.floats(0, 8))
def test_the_events_loop_agrees_with_the_field_by_field_parse(items, since, span):
    t = since + span
    try:
        want = [_event(e, f"events[{k}]", since, t) for k, e in enumerate(items)]
    except MessageError:
        want = None
    got = _events_fine(items, since, t)
    assert got == want  # the same events, or a fault the field-by-field parse names


def test_a_well_formed_truth_message_takes_the_loop_and_a_fault_is_named():
    evs = [{"id": i, "vertex": i % 3, "start": 0.5 * i, "duration": 2.0} for i in range(5)]
    doc = {"type": "truth_events", "schema_version": 1, "since": 0.0, "time": 3.0, "rate": 1.0, "events": evs}
    assert _events_fine(evs, 0.0, 3.0) == [TruthEvent(i, i % 3, 0.5 * i, 2.0) for i in range(5)]
    assert TruthEvents.from_json(json.dumps(doc)).events == _events_fine(evs, 0.0, 3.0)
    evs[3]["duration"] = -1
    with pytest.raises(MessageError, match=r"^events\[3\]\.duration: must be >= 0"):
        TruthEvents.from_json(json.dumps(doc))
