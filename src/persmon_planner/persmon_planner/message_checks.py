"""What a node accepts in a message beyond its schema (no ROS).

``persmon_msgs_json`` checks types, signs and finiteness; a node also refuses what cannot belong
to the run it is part of (the handler raises MessageError naming the field, ``subscribe_json`` logs
and drops the message before any state changes):

* **times within the run's horizon**: no later than the node's clock, or the start of the plan in
  force if that is later, plus :data:`LEAD` simulated seconds.  Honest messages are dated when
  their events happen (a visit's departure at most one hold later), and the nodes' clocks stay
  within a lockstep window of each other; LEAD is one simulated day so that a node lagging its
  robots by several wall seconds at 500x still accepts their messages, while ``arrive = 1e308`` or a
  re-plan in a million years is refused;
* **vertices of the instance** (``Instance.idx`` raises InstanceError naming the vertex);
* **robots of the plan**: a robot id that no plan seen so far has (visits, detection reports,
  heartbeats), once a plan is known.  A re-plan request may name new robots (a robot joining).
"""

from __future__ import annotations

import math
from collections.abc import Collection

from persmon_msgs_json import MessageError

LEAD = 86_400.0  # sim s past the node's clock (or the plan's start) that a message may be dated


def horizon(now: float, plan_start: float = 0.0, lead: float = LEAD) -> float:
    """The latest simulated time a message may carry at a node whose clock reads ``now``."""
    return max(float(now), float(plan_start)) + lead


def check_time(value: float, field: str, limit: float) -> float:
    """``value`` (a time in sim s) if it is at most ``limit``; MessageError naming ``field`` otherwise."""
    if not (isinstance(value, (int, float)) and math.isfinite(value)) or value > limit:
        raise MessageError(f"{field}: {value:g} is past the run's horizon (t <= {limit:g}: the node's clock, "
                           f"or the plan's start, + {LEAD:g} sim s)")
    return float(value)


def check_robot(robot: int, robots: Collection[int] | None, field: str) -> int:
    """``robot`` if ``robots`` (the robots of the plans seen; None or empty: no plan yet) has it."""
    if robots and robot not in robots:
        listed = sorted(robots)
        raise MessageError(f"{field}: robot {robot} is in no plan of this run (robots {listed[:20]}"
                           f"{' ...' if len(listed) > 20 else ''})")
    return robot
