"""measurement.EndHold: the final report goes out once, ``hold`` wall s after simulated time reached stop_at
and after the last detection report that came in since (``touch``)."""

from __future__ import annotations

import time

from persmon_planner.measurement import EndHold


def test_due_once_after_the_hold_and_a_report_restarts_it():
    end = EndHold(stop_at=100.0, hold=0.3)
    end.touch()  # before stop_at: nothing to restart
    assert not end.due(50.0) and end.since is None
    t0 = time.monotonic()
    assert not end.due(100.0)  # time is there: the hold starts
    time.sleep(0.2)
    end.touch()  # a report 0.2 s in: 0.3 s more from here
    time.sleep(0.2)
    assert not end.due(100.0)  # 0.4 s after stop_at, 0.2 s after the report
    while not end.due(100.0):
        time.sleep(0.01)
    assert time.monotonic() - t0 >= 0.5
    assert not end.due(100.0)  # once
    end.touch()
    assert not end.due(100.0)


def test_no_stop_at_is_never_due():
    end = EndHold(stop_at=0.0, hold=0.0)
    end.touch()
    assert not end.due(1e9)
