"""Reactive multi-robot patrolling strategies: the field's baselines (patrolling_sim), ROS-free.

``make_strategy(name, inst, robot_id, team, params, rng)`` builds one robot's decision maker; the
interface is in ``base.py`` (STRATEGY_API.md), the comm model in ``comm.py``, one module per
strategy or family.  docs/strategies.md describes each strategy and our choices.
"""

from __future__ import annotations

import importlib

from .base import (
    REACTIVE_ALGORITHMS,
    STRATEGIES,
    MessageError,
    Strategy,
    TeamMessage,
    make_strategy,
    register,
    spread_starts,
)
from .comm import CommModel

_MODULES = ("random_walk", "conscientious", "heuristic", "bayesian", "routes", "dta")


def _load_all() -> None:
    """Import every strategy module (each registers its classes in STRATEGIES)."""
    for m in _MODULES:
        importlib.import_module(f"{__name__}.{m}")


_load_all()

__all__ = ["REACTIVE_ALGORITHMS", "STRATEGIES", "CommModel", "MessageError", "Strategy", "TeamMessage",
           "make_strategy", "register", "spread_starts"]
