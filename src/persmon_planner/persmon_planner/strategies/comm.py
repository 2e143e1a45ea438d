"""The team's communication model, applied by the caller (robot node or sim engine) to every message.

patrolling_sim drops each peer message with probability ``lost_message_rate`` at the receiver
(``PatrolAgent::resultsCB`` / ``positionsCB``; default 0.5 there) and delays nothing; persmon adds a
delivery delay and a range:

* ``comm_loss`` - probability that a receiving robot drops a message from another robot (default 0);
* ``comm_delay`` - sim seconds from sending until the receiver acts on it (default 0);
* ``comm_range`` - the receiver hears the sender only if their positions are within this distance
  (0 = unlimited, the default).

One ``CommModel`` per receiving robot (or one shared, in a simulator), each with its own seeded
stream; the loss draw is made only when ``0 < comm_loss < 1`` and the message is in range, so a run
without loss consumes no random numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .base import TeamMessage


def _number(name: str, v: Any, lo: float, hi: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{name}: expected a finite number, got {v!r}")
    if v < lo or (hi is not None and v > hi):
        rng = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise ValueError(f"{name}: must be {rng}, got {v!r}")
    return float(v)


class CommModel:
    """Loss / delay / range for robot-to-robot messages (not for visits reaching the monitor)."""

    def __init__(self, loss: float = 0.0, delay: float = 0.0, range: float = 0.0,  # noqa: A002 - the API's name
                 rng: np.random.Generator | None = None) -> None:
        self.loss = _number("comm_loss", loss, 0.0, 1.0)
        self.delay = _number("comm_delay", delay, 0.0)
        self.range = _number("comm_range", range, 0.0)
        self.rng = rng if rng is not None else np.random.default_rng(0)

    @classmethod
    def from_params(cls, params: Mapping[str, Any], rng: np.random.Generator | None = None) -> CommModel:
        """From a mapping with optional ``comm_loss``, ``comm_delay``, ``comm_range``."""
        return cls(params.get("comm_loss", 0.0), params.get("comm_delay", 0.0), params.get("comm_range", 0.0), rng)

    @property
    def ideal(self) -> bool:
        return self.loss == 0.0 and self.delay == 0.0 and self.range == 0.0

    def in_range(self, sender_xy: Sequence[float] | None, receiver_xy: Sequence[float] | None) -> bool:
        """Whether the receiver hears the sender (always, with ``comm_range`` 0 or unknown positions)."""
        if self.range <= 0.0 or sender_xy is None or receiver_xy is None:
            return True
        return math.dist((float(sender_xy[0]), float(sender_xy[1])),
                         (float(receiver_xy[0]), float(receiver_xy[1]))) <= self.range

    def deliver(self, msg: TeamMessage, sender_xy: Sequence[float] | None = None,
                receiver_xy: Sequence[float] | None = None) -> float | None:
        """Delivery time of ``msg`` at one receiver (``msg.time + comm_delay``), or None if dropped."""
        if not self.in_range(sender_xy, receiver_xy):
            return None
        if self.loss > 0.0 and (self.loss >= 1.0 or self.rng.random() < self.loss):
            return None
        return msg.time + self.delay
