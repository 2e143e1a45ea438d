"""The simulated world, without ROS: the random events robots detect and the outcome of announced attacks.

:class:`EventWorld` owns the truth of thesis 4.2.  Events at vertex j form a Poisson process of rate
``rate * psi_j`` with durations ``L ~ g_j`` (:func:`~persmon_planner.stochastic.simulate.generate_events`),
generated lazily in blocks and in time order, each with an integer id.  A robot arriving at j at time a detects
the events active there, ``start <= a <= start + L`` (:meth:`EventWorld.active`): so an event is
detected iff some robot arrives within ``[t, t + L]``, the detection rule of eq. 4.3 that the
monitor's f estimate and the planner's f assume.  ``set_true_arrivals`` / ``set_true_durations`` change
the truth from the current generation time on (thesis 4.7: the parameters the robots must learn).

:class:`AttackJudge` decides announced attacks (thesis 5.2): attack-when(j, i) starting at ``start``
is a capture iff a robot reaches j in ``(start, start + L]``, else a success.  Both are the world's
business: a real deployment has neither an event generator nor a referee.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .instance.model import Instance


class EventWorld:
    """Events of the instance ``inst`` from ``start`` on (``rate`` per unit psi per second, ``seed``)."""

    def __init__(self, inst: Instance, rate: float = 1.0, seed: int = 0, start: float = 0.0,
                 block: float = 10.0) -> None:
        from .stochastic.model import StochasticModel

        if not (np.isfinite(rate) and rate >= 0):
            raise ValueError(f"event_rate: expected a finite number >= 0, got {rate!r}")
        self.inst, self.rate, self.start, self.block = inst, float(rate), float(start), float(block)
        self.model = StochasticModel(inst)
        self.rng = np.random.default_rng(seed)
        self.generated_to = float(start)
        self.times = np.zeros(0)
        self.verts = np.zeros(0, dtype=int)
        self.durs = np.zeros(0)
        self.true_psi: np.ndarray | None = None
        self.true_scale: np.ndarray | None = None
        self.published = 0  # events handed out by new_events
        self.published_to = float(start)
        self.max_duration = float(self.model.T)  # longest duration ever generated (a bound for queries)

    def __len__(self) -> int:
        return int(self.times.size)

    # ------------------------------------------------------------------ truth changes
    def set_true_arrivals(self, psi: np.ndarray) -> None:
        """New true arrival probabilities from the current generation time on."""
        psi = np.asarray(psi, dtype=float)
        if psi.shape != (self.inst.n,) or not np.all(np.isfinite(psi)) or psi.min() < 0:
            raise ValueError(f"true_psi: expected {self.inst.n} finite values >= 0, got {psi.size}")
        self.true_psi = psi
        self._rebuild()

    def set_true_durations(self, scale: np.ndarray) -> None:
        """True durations ``c_j L_j`` (relative to the instance's) from the current generation time on."""
        scale = np.asarray(scale, dtype=float)
        if scale.shape != (self.inst.n,) or not np.all(np.isfinite(scale)) or scale.min() <= 0:
            raise ValueError(f"true_duration_scale: expected {self.inst.n} finite values > 0, got {scale.size}")
        self.true_scale = scale
        self._rebuild()

    def _rebuild(self) -> None:
        from .online import with_arrivals, with_duration_scales
        from .stochastic.model import StochasticModel

        inst = self.inst
        if self.true_psi is not None:
            inst = with_arrivals(inst, self.true_psi)
        if self.true_scale is not None:
            inst = with_duration_scales(inst, self.true_scale)
        self.model = StochasticModel(inst)
        self.max_duration = max(self.max_duration, float(self.model.T))

    def truth(self) -> dict[str, dict[str, float]]:
        """The true psi and duration scales in force, by vertex id ({} where the instance's hold)."""
        ids = self.inst.ids
        out: dict[str, dict[str, float]] = {"psi": {}, "duration_scale": {}}
        for key, arr in (("psi", self.true_psi), ("duration_scale", self.true_scale)):
            if arr is not None:
                out[key] = {str(ids[j]): float(arr[j]) for j in range(self.inst.n)}
        return out

    # ------------------------------------------------------------------ events
    def generate_to(self, t: float) -> None:
        """Draw the events that appear up to ``t`` under the current truth, in whole blocks of ``block`` s
        from ``start`` (so the draws do not depend on when the world is asked; a truth change takes
        effect at the end of the block drawn last)."""
        from .stochastic.simulate import generate_events

        if t <= self.generated_to:
            return
        step = self.block if self.block > 0 else t - self.generated_to
        parts = []
        while self.generated_to < t:  # block by block: the same draws however the calls fall
            hi = self.generated_to + step
            parts.append(generate_events(self.model, self.rng, self.generated_to, hi, rate=self.rate))
            self.generated_to = hi
        self.times = np.concatenate([self.times, *(p[0] for p in parts)])
        self.verts = np.concatenate([self.verts, *(p[1] for p in parts)]).astype(int)
        self.durs = np.concatenate([self.durs, *(p[2] for p in parts)])

    def active(self, vertex: int, t: float) -> list[int]:
        """Ids of the events active at position ``vertex`` at time ``t`` (``start <= t <= start + L``)."""
        self.generate_to(t)
        lo = int(np.searchsorted(self.times, t - self.max_duration, side="left"))
        hi = int(np.searchsorted(self.times, t, side="right"))
        k = np.arange(lo, hi)
        sel = (self.verts[lo:hi] == vertex) & (self.times[lo:hi] + self.durs[lo:hi] >= t)
        return [int(x) for x in k[sel]]

    def new_events(self) -> tuple[float, float, list[dict[str, Any]]]:
        """The events generated since the previous call: ``(since, until, [{id, vertex, start, duration}])``,
        every start in ``[since, until)`` (the windows of successive calls tile the time line)."""
        since, self.published_to = self.published_to, self.generated_to
        k0, self.published = self.published, len(self)
        ids = self.inst.ids
        return since, self.published_to, [
            {"id": k, "vertex": ids[int(self.verts[k])], "start": float(self.times[k]),
             "duration": float(self.durs[k])} for k in range(k0, self.published)]


def parse_attack(data: dict[str, Any], inst: Instance) -> dict[str, Any]:
    """attack-when(j, i) started at ``start`` from an ``attack`` status: the announcement validated
    (MessageError naming the field), with positions ``j`` and ``i``."""
    from persmon_msgs_json import MessageError, number

    for key in ("vertex", "when", "start", "L", "phi", "psi", "rho"):
        if key not in data:
            raise MessageError(f"data.{key}: missing in attack announcement")
        if key not in ("vertex", "when"):
            number(data[key], f"data.{key}", minimum=0.0)
    return {**data, "j": inst.idx(data["vertex"]), "i": inst.idx(data["when"]),
            "start": float(data["start"]), "L": float(data["L"])}


class AttackJudge:
    """Announced attacks waiting for their outcome; :meth:`judge` decides those whose window closed."""

    def __init__(self) -> None:
        self.open: list[dict[str, Any]] = []
        self.results: list[dict[str, Any]] = []

    def add(self, attack: dict[str, Any]) -> None:
        self.open.append(attack)

    def judge(self, visits: list[tuple[int, float]], complete_to: float) -> list[dict[str, Any]]:
        """Outcomes decided by the visits ``(position, arrival)`` known complete up to ``complete_to``:
        capture (attacker -psi, defender rho) or success (attacker phi, defender -phi)."""
        from .game.attacker import attack_outcome

        out = []
        for a in list(self.open):
            res = attack_outcome(visits, a["j"], a["i"], a["start"], a["L"], now=complete_to)
            if not res.done:
                continue
            self.open.remove(a)
            captured = res.status == "captured"
            rec = {k: v for k, v in a.items() if k not in ("i", "j")}
            rec.update(outcome=res.status, end=res.t_end,
                       attacker_payoff=-a["psi"] if captured else a["phi"],
                       defender_payoff=a["rho"] if captured else -a["phi"])
            self.results.append(rec)
            out.append(rec)
        return out
