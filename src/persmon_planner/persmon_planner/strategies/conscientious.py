"""``cr``: Conscientious Reactive - go to the neighbour this robot itself visited least recently.

Machado et al., MABS 2002 (the conscientious reactive agent); patrolling_sim
``Conscientious_Reactive_Agent.cpp``.  The idleness is *individual*: only this robot's own visits
count (the peer's ``instantaneous_idleness`` is updated by ``PatrolAgent::update_idleness`` from
its own arrivals; CR ignores the team's messages), so the robots do not coordinate.  Ties (e.g. at
the start, when every vertex has the same idleness) go to the robot's seeded rng, as the peer's
random pick among the maxima.
"""

from __future__ import annotations

from .base import Strategy, register


@register
class ConscientiousReactive(Strategy):
    name = "cr"

    def decide(self, vertex: int, time: float) -> int:
        idl = self.own_idleness(time)
        return self.argmax_choice(self.neighbours(vertex), idl)
