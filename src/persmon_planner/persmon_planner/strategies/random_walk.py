"""``random``: a uniformly random neighbour on every arrival (patrolling_sim ``Random_Agent.cpp``;
Machado et al., "Multi-agent patrolling: an empirical analysis of alternative architectures", MABS 2002).

It knows nothing and uses nothing.  The peer re-seeds ``rand`` with the wall clock on every
decision (``srand(time(NULL))``, so robots deciding in the same second pick alike); ours draws from
the robot's seeded stream, so a run is reproducible.
"""

from __future__ import annotations

from .base import Strategy, register


@register
class RandomStrategy(Strategy):
    name = "random"

    def decide(self, vertex: int, time: float) -> int:
        return self.choose(self.neighbours(vertex))
