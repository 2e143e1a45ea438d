"""The robot bases of a patrol in one ir-sim world (no ROS): ``base_sim``'s ``engine:=irsim``.

ir-sim (MIT; PyPI ``ir-sim``, import ``irsim``) is a 2D robot simulator.  Here every robot is a
circle of radius ``radius`` with differential-drive (``diff``: it must turn towards its goal, at
most ``max_turn`` rad/s) or omnidirectional (``omni``) kinematics, its speed limited to the
traversal's speed and its changes of speed to ``accel`` per s (``turn_accel`` for turning), so it
accelerates out of a vertex and turns where the walk bends.  The behaviour ``rvo`` (reciprocal
velocity obstacles, ir-sim's own) steers around the other robots, so two robots meeting on an edge
pass each other and a robot arriving at a vertex another one holds waits beside it or is slowed
until it can get in (``dash`` drives straight, and robots then block each other head-on until
one is given another goal).  ``collision_mode`` is ir-sim's (``contact``: overlapping robots push
each other, nothing freezes; ``stop``: colliding robots stop; ``unobstructed``: no collisions).

The world runs in its own units, ``scale = 1 / max_speed`` world units per instance unit, so that a
base at full speed moves 1 world unit per sim s whatever the instance's units: ir-sim's RVO picks its
velocity from a grid of 0.05 world units per s (``RVO._axis_candidates`` in ir-sim 2.12), which at a
``max_speed`` of 0.075 (grid.graph's drawing per unit of length) left it three candidate speeds and
made legs take 3-6 times their length (measured, ROS-free; ``tests/core/test_irsim_walks.py`` keeps
the check).  Every position, radius, tolerance and acceleration is converted in and out, so in
instance units nothing changes but that grid.

A goal is reached within ``goal_tolerance``; the robot then rests (no goal; its velocity is zeroed at
once, where ir-sim would brake within a step).  With ``beside`` > 0 a goal is also reached from beside
it: within ``beside`` of the goal while another robot is within ``beside`` of it too.  Without that,
robots sent to one vertex (a ``random`` strategy does it often) crowd round it with none of them within
the tolerance and wait for ever (seen: three robots at 0.24-0.46 from a vertex for 1600 sim s).  A base
within ``beside`` of its goal does not start a halt, so a base at rest there has arrived (an RVO stop
with both speeds exactly 0 there is the one exception left, not seen).

Travel-time noise is applied as in the kinematic engine where it can be: each goal's speed limit is
``max_speed / X`` (with ``rvo`` up to :func:`rvo_speed_bound` max_speed, ``1 + 3 speed_cv``; RVO's own
bound used to be ``max_speed``, which capped it, so a draw X < 1 drove no faster than X = 1),
X log-normal with mean 1 and CV ``speed_cv``, and while moving the robot halts at the events of a
Poisson process of ``stop_rate`` per sim s of moving, for Exp(mean ``stop_mean``) sim s each.  The
time a traversal takes is then ``length X / max_speed`` plus the halts plus what turning,
accelerating and the other robots add.

ir-sim is optional: :func:`import_irsim` imports it on first use and raises an ImportError naming
the ``engine`` parameter when it is missing.
"""

from __future__ import annotations

import contextlib
import io
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from persmon_planner.latency.robustness import NoiseModel

KINEMATICS = ("diff", "omni")


def rvo_speed_bound(speed_cv: float) -> float:
    """RVO's own speed bound, in max_speed (world units per s): ``1 + 3 speed_cv``, so a traversal drawn with
    X < 1 / (1 + 3 speed_cv) (about 1 % of them at CV 0.2) is capped there.  Not higher: RVO scores a grid of
    candidate velocities 0.05 apart over the whole bound (``RVO._axis_candidates``), so its cost grows with the
    square of the bound: at 4 max_speed a 4-robot ir-sim demo spent 77 % of a core in RVO (py-spy), against
    1 at CV 0 (the grid of before, 40 x 40)."""
    return 1.0 + 3.0 * float(speed_cv)
BEHAVIORS = ("rvo", "dash")
COLLISION_MODES = ("contact", "stop", "unobstructed")


def import_irsim() -> Any:
    """The ``irsim`` module, or an ImportError that says which parameter needs it and how to get it."""
    try:
        # ir-sim prints its search for an interactive matplotlib backend on import
        with contextlib.redirect_stdout(io.StringIO()):
            import irsim
    except ImportError as exc:
        raise ImportError("engine: 'irsim' needs the ir-sim package (pip install ir-sim; it imports as irsim), "
                          f"which is not installed here ({exc}); engine:=kinematic needs nothing more") from exc
    return irsim


@dataclass(frozen=True)
class IrsimConfig:
    """ir-sim settings (see the module docstring); lengths in the instance's units, times in sim s."""

    kinematics: str = "diff"
    behavior: str = "rvo"
    collision_mode: str = "contact"
    radius: float = 0.3
    max_turn: float = 2.0
    accel: float = 1.0
    turn_accel: float = 4.0
    step_time: float = 0.1
    goal_tolerance: float = 0.1
    beside: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.beside) and self.beside >= 0):
            raise ValueError(f"irsim_beside: must be a finite number >= 0, got {self.beside!r}")
        for name, allowed in (("kinematics", KINEMATICS), ("behavior", BEHAVIORS),
                              ("collision_mode", COLLISION_MODES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"irsim_{name}: one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        for name in ("radius", "max_turn", "accel", "turn_accel", "step_time", "goal_tolerance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"irsim_{name}: must be a finite number > 0, got {v!r}")


class IrsimWorld:
    """``starts`` (N x 3: x, y, heading) robots in one headless ir-sim world around ``bounds``
    ((lo_x, lo_y), (hi_x, hi_y)); ``max_speed`` in units per sim s; ``t`` is the world's time."""

    def __init__(self, starts: np.ndarray, max_speed: float, cfg: IrsimConfig = IrsimConfig(), *,
                 noise: NoiseModel | None = None, seed: int = 0,
                 bounds: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        irsim = import_irsim()
        starts = np.asarray(starts, dtype=float).reshape(-1, 3)
        if not (math.isfinite(max_speed) and max_speed > 0):
            raise ValueError(f"max_speed: must be a finite number > 0, got {max_speed}")
        self.cfg, self.max_speed, self.noise = cfg, float(max_speed), noise or NoiseModel()
        self.scale = c = 1.0 / self.max_speed  # world units per instance unit: full speed is 1 world unit/s
        self.rng = np.random.default_rng(seed)
        n = len(starts)
        lo, hi = (starts[:, :2].min(0), starts[:, :2].max(0)) if bounds is None else map(np.asarray, bounds)
        pad = 5.0 + 4 * cfg.radius
        size = (np.maximum(hi - lo, 1.0) + 2 * pad) * c
        turn = cfg.max_turn if cfg.kinematics == "diff" else 1.0
        world = {"height": float(size[1]), "width": float(size[0]),
                 "offset": [float((lo[0] - pad) * c), float((lo[1] - pad) * c)],
                 "step_time": float(cfg.step_time), "sample_time": float(cfg.step_time),
                 "collision_mode": cfg.collision_mode, "control_mode": "auto"}
        beh: dict[str, Any] = {"name": cfg.behavior}
        if cfg.behavior == "rvo":  # its own speed bounds (a goal's speed may exceed max_speed: X < 1), the goal's
            # limit (``_limit``: desired speed and clip) below them
            vb = rvo_speed_bound(self.noise.speed_cv)
            beh.update(vxmax=vb, vymax=vb, acce=cfg.accel * c,
                       neighbor_threshold=6 * cfg.radius * c)
        robot = {"number": n, "distribution": {"name": "manual"}, "kinematics": {"name": cfg.kinematics},
                 "shape": [{"name": "circle", "radius": float(cfg.radius * c)}],
                 "state": [[float(x * c), float(y * c), float(h)] for x, y, h in starts],
                 "vel_max": [1.0, float(turn)], "vel_min": [-1.0, -float(turn)],
                 "acce": [float(cfg.accel * c), float(cfg.turn_accel if cfg.kinematics == "diff" else cfg.accel * c)],
                 "goal_threshold": float(cfg.goal_tolerance * c), "behavior": [beh]}
        with tempfile.TemporaryDirectory(prefix="persmon_irsim_") as tmp:
            path = Path(tmp) / "world.yaml"
            path.write_text(yaml.safe_dump({"world": world, "robot": [robot]}))
            with contextlib.redirect_stdout(io.StringIO()):
                self.env = irsim.make(str(path), headless=True, log_level="ERROR", seed=int(seed))
        self.robots = list(self.env.robot_list)
        if len(self.robots) != n:
            raise RuntimeError(f"ir-sim made {len(self.robots)} robots, asked for {n}")
        self.v_full = np.array([[1.0], [float(turn)]])
        self.goal: list[np.ndarray | None] = [None] * n
        self.speed = np.full(n, self.max_speed)  # this traversal's speed limit
        self.halt_until = np.full(n, -math.inf)
        self.next_halt = np.full(n, math.inf)  # moving time left until the next halt
        self.t = 0.0
        for k in range(n):
            self.robots[k].set_goal(None)
            self._limit(k, 0.0)

    @property
    def n(self) -> int:
        return len(self.robots)

    def _limit(self, k: int, speed: float) -> None:
        r = self.robots[k]
        f = speed / self.max_speed
        r.vel_max = self.v_full * f
        r.vel_min = -self.v_full * f

    def place(self, k: int, x: float, y: float, heading: float) -> None:
        """Put robot ``k`` at rest at ``(x, y)`` facing ``heading`` (``initialpose``)."""
        self.robots[k].set_state([float(x) * self.scale, float(y) * self.scale, float(heading)])
        self.robots[k].set_goal(None)
        self.goal[k] = None
        self._limit(k, 0.0)

    def set_goal(self, k: int, x: float, y: float, heading: float = 0.0) -> None:
        """Send robot ``k`` to ``(x, y)``, drawing this traversal's speed (and its first halt)."""
        speed = self.max_speed
        if self.noise.speed_cv > 0:
            mu, sigma = self.noise.lognormal
            speed /= float(self.rng.lognormal(mu, sigma))
        self.speed[k] = speed
        self.goal[k] = np.array([float(x), float(y)])
        self.robots[k].set_goal([float(x) * self.scale, float(y) * self.scale, float(heading)])
        nm = self.noise
        halts = nm.stop_rate > 0 and nm.stop_mean > 0
        self.next_halt[k] = self.rng.exponential(1 / nm.stop_rate) if halts else math.inf
        if self.t >= self.halt_until[k]:
            self._limit(k, speed)

    def pose(self, k: int) -> tuple[float, float, float]:
        s = self.robots[k].state.ravel()
        return float(s[0]) / self.scale, float(s[1]) / self.scale, float(s[2])

    def linear_speed(self, k: int) -> float:
        v = np.asarray(self.robots[k].velocity, dtype=float).ravel()
        w = float(abs(v[0])) if self.cfg.kinematics == "diff" else float(np.hypot(v[0], v[1]))
        return w / self.scale

    def angular_speed(self, k: int) -> float:
        """Turning rate (rad/s) of a differential-drive base; 0 for an omnidirectional one."""
        if self.cfg.kinematics != "diff":
            return 0.0
        return float(np.asarray(self.robots[k].velocity, dtype=float).ravel()[1])

    def distance_to_goal(self, k: int) -> float:
        g = self.goal[k]
        if g is None:
            return 0.0
        x, y, _ = self.pose(k)
        return float(math.hypot(x - g[0], y - g[1]))

    def step(self) -> list[int]:
        """One ir-sim step of ``step_time``; returns the robots that reached their goal in it."""
        dt, beside = self.cfg.step_time, self.cfg.beside
        for k in range(self.n):
            if self.goal[k] is None:
                continue
            if self.t >= self.halt_until[k] and self.halt_until[k] > -math.inf:
                self.halt_until[k] = -math.inf
                self._limit(k, self.speed[k])
            if self.halt_until[k] == -math.inf and not (beside > 0 and self.distance_to_goal(k) <= beside):
                self.next_halt[k] -= dt
                if self.next_halt[k] <= 0:  # a halt: no motion for Exp(stop_mean)
                    self.halt_until[k] = self.t + float(self.rng.exponential(self.noise.stop_mean))
                    self.next_halt[k] = float(self.rng.exponential(1 / self.noise.stop_rate))
                    self._limit(k, 0.0)
        self.env.step()
        self.t += dt
        arrived = []
        pos = np.array([self.pose(k)[:2] for k in range(self.n)])
        for k in range(self.n):
            g = self.goal[k]
            if g is None:
                continue
            d = np.hypot(*(pos - g).T)
            if d[k] <= self.cfg.goal_tolerance or (beside > 0 and d[k] <= beside
                                                   and bool(np.any(np.delete(d, k) <= beside))):
                self.robots[k].set_goal(None)
                self.robots[k].set_velocity(None)
                self.goal[k] = None
                self.halt_until[k] = -math.inf
                self._limit(k, 0.0)
                arrived.append(k)
        return arrived

    def close(self) -> None:
        with contextlib.suppress(Exception), contextlib.redirect_stdout(io.StringIO()):
            self.env.end(0)


def run_walks(inst, walks: list, horizon: float, *, cfg: IrsimConfig = IrsimConfig(), noise: NoiseModel | None = None,
              seed: int = 0, max_speed: float = 1.0, arrival_radius: float = 0.5
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Walks driven in ir-sim with the robot node's schedule keeping, without ROS: every robot
    starts where its schedule is at time 0 (``base_motion``'s initial pose), counts a vertex reached
    within ``arrival_radius``, leaves at max(arrival, planned departure) for the next planned vertex.
    Returns (robot, vertex, arrive, depart, planned departure) of the visits with arrival in
    [0, horizon] (a hold in force at time 0 is a visit arriving at 0)."""
    from persmon_planner.latency.robustness import planned_stream
    from persmon_planner.latency.walks import expand

    from .schedule import scheduled_position, vertex_positions

    xy, _ = vertex_positions(inst)
    streams = [planned_stream(inst, w, horizon) for w in walks]
    starts = []
    for w in walks:
        s = expand(inst, w)
        u, v, f, _ = scheduled_position(s, s.phase)
        p = (1 - f) * xy[u] + f * xy[v]
        d = xy[v] - xy[u]
        starts.append([p[0], p[1], math.atan2(d[1], d[0]) if f > 0 else 0.0])
    world = IrsimWorld(np.array(starts), max_speed, cfg, noise=noise, seed=seed, bounds=(xy.min(0), xy.max(0)))
    n = len(walks)
    item = [0] * n  # current item of each robot's stream
    leave = [0.0 if s.vertex[0] < 0 else float(s.p_dep[0]) for s in streams]  # holding until (None: driving)
    out: list[tuple[int, int, float, float, float]] = []
    for k, s in enumerate(streams):
        if s.vertex[0] >= 0:
            out.append((k, int(s.vertex[0]), 0.0, leave[k], leave[k]))
    driving = [False] * n
    try:
        while world.t <= horizon:
            for k, s in enumerate(streams):
                if s.stationary:
                    continue
                if not driving[k] and world.t >= leave[k] and item[k] + 1 < len(s.vertex):
                    item[k] += 1
                    x, y = xy[s.vertex[item[k]]]
                    world.set_goal(k, x, y)
                    driving[k] = True
            world.step()
            for k, s in enumerate(streams):
                if driving[k]:
                    x, y, _ = world.pose(k)
                    gx, gy = xy[s.vertex[item[k]]]
                    if math.hypot(x - gx, y - gy) <= arrival_radius:
                        a = world.t
                        leave[k] = max(a, float(s.p_dep[item[k]]))
                        driving[k] = False
                        out.append((k, int(s.vertex[item[k]]), a, leave[k], float(s.p_dep[item[k]])))
    finally:
        world.close()
    r, v, a, d, pd = (np.array(c) for c in zip(*out)) if out else (np.zeros(0),) * 5
    keep = a <= horizon
    return r[keep].astype(int), v[keep].astype(int), a[keep], d[keep], pd[keep]
