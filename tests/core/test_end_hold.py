"""measurement.EndHold: the final report goes out once, ``hold`` wall s after simulated time reached stop_at
and after the last detection report that came in since (``touch``).  The wall clock is a fake one here, so
the test does not depend on how loaded the machine is."""

from __future__ import annotations

import time

from persmon_planner.measurement import EndHold


class FakeClock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_due_once_after_the_hold_and_a_report_restarts_it(monkeypatch):
    wall = FakeClock()
    monkeypatch.setattr(time, "monotonic", wall)
    end = EndHold(stop_at=100.0, hold=0.3)
    end.touch()  # before stop_at: nothing to restart
    assert not end.due(50.0) and end.since is None
    assert not end.due(100.0)  # time is there: the hold starts
    wall.t += 0.2
    end.touch()  # a report 0.2 s in: 0.3 s more from here
    wall.t += 0.2
    assert not end.due(100.0)  # 0.4 s after stop_at, 0.2 s after the report
    wall.t += 0.1
    assert end.due(100.0)  # 0.3 s after the report
    assert not end.due(100.0)  # once
    end.touch()
    wall.t += 1.0
    assert not end.due(100.0)


def test_without_reports_due_hold_after_stop_at(monkeypatch):
    wall = FakeClock()
    monkeypatch.setattr(time, "monotonic", wall)
    end = EndHold(stop_at=100.0, hold=0.5)
    assert not end.due(100.0)
    wall.t += 0.49
    assert not end.due(120.0)
    wall.t += 0.01
    assert end.due(120.0)


def test_no_stop_at_is_never_due():
    end = EndHold(stop_at=0.0, hold=0.0)
    end.touch()
    assert not end.due(1e9)
