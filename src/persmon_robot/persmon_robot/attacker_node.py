"""attacker: a chapter 5 intruder that watches one robot, estimates its chain and strikes or reneges.

It observes ``robot``'s visits for ``T`` simulated seconds (from ``start``), estimates the chain
(maximum likelihood, or a Dirichlet posterior with ``model:=bayes``), applies rule (5.3) with
risk aversion ``Lambda`` and either reneges (reported on ``/persmon/detections``) or announces
attack-when(j, i) on ``/persmon/status`` when the robot next leaves i; the monitor then
decides capture or success from the visits and reports the payoffs.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import String

from persmon_msgs_json import Detection, Status, Visit, topics
from persmon_msgs_json import Instance as InstanceMsg
from persmon_msgs_json.ros import latched_qos, stream_qos
from persmon_planner.game.attacker import decide
from persmon_planner.game.estimation import counts_from_visits
from persmon_planner.game.spec import GameSpec
from persmon_planner.instance import instance_from_dict
from persmon_planner.nodes.common import now_s, publish_json, spin_node, subscribe_json, use_sim_time


class AttackerNode(Node):
    """Parameters: ``attacker_id``, ``robot`` (watched), ``start`` and ``T`` (sim s of observation),
    ``Lambda`` (risk aversion), ``L`` (attack duration), ``psi`` (capture penalty), ``rho``
    (defender's capture reward), ``model`` (mle|bayes), ``seed``, ``decision_lag`` (sim s waited
    after the observation window so that its last visits have arrived)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "persmon_attacker"), **kwargs)
        use_sim_time(self)
        p = self.declare_parameter
        self.attacker_id = int(p("attacker_id", 0).value)
        self.robot = int(p("robot", 0).value)
        self.start = float(p("start", 0.0).value)
        self.T = float(p("T", 100.0).value)
        self.Lambda = float(p("Lambda", 0.0).value)
        self.L = int(p("L", 8).value)
        self.psi = float(p("psi", 5.0).value)
        self.rho = float(p("rho", 5.0).value)
        self.model = str(p("model", "mle").value)
        self.lag = float(p("decision_lag", 2.0).value)
        self.rng = np.random.default_rng(int(p("seed", 0).value))
        if self.model not in ("mle", "bayes"):
            raise ValueError(f"model: expected 'mle' or 'bayes', got {self.model!r}")
        self.det_pub = self.create_publisher(String, topics.DETECTIONS, 10)
        self.status_pub = self.create_publisher(String, topics.STATUS, stream_qos())
        self.inst = None
        self.spec: GameSpec | None = None
        self.seen: list[tuple[int, float]] = []
        self.decision = None
        self.t_decide: float | None = None
        self.attack_started = False
        subscribe_json(self, InstanceMsg, topics.INSTANCE, self.on_instance, latched_qos())
        subscribe_json(self, Visit, topics.VISITS, self.on_visit, stream_qos())
        self.timer = self.create_timer(0.02, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_instance(self, msg: InstanceMsg) -> None:
        inst = instance_from_dict(msg.document)
        inst.require_connected()
        self.spec = GameSpec.from_instance(inst, L=self.L, psi=self.psi, rho=self.rho)
        self.inst = inst

    def on_visit(self, v: Visit) -> None:
        if v.robot != self.robot or self.inst is None:
            return
        self.seen.append((self.inst.idx(v.vertex), v.arrive))
        if self.decision is not None and not self.decision.renege and not self.attack_started:
            i = self.decision.when_i
            if self.seen[-1][0] == i and v.arrive >= self.t_decide:
                self.launch(v.arrive)

    def on_tick(self) -> None:
        now = now_s(self)
        if self.decision is None and self.spec is not None and now >= self.start + self.T + self.lag:
            self.decide_now(now)

    def decide_now(self, now: float) -> None:
        """Rule (5.3) on the transitions seen in [start, start + T]."""
        obs = sorted((x for x in self.seen if x[1] >= self.start), key=lambda x: x[1])
        counts = counts_from_visits(obs, self.spec.n, t_start=self.start, t_end=self.start + self.T)
        self.decision = d = decide(self.spec, counts, self.T, self.Lambda, model=self.model, rng=self.rng)
        self.t_decide = self.start + self.T
        info = {"attacker": self.attacker_id, "robot": self.robot, "T": self.T, "Lambda": self.Lambda,
                "model": self.model, "transitions": int(counts.sum()), "score": d.score,
                "expected_payoff": d.expected_payoff, "variance": d.variance}
        if d.renege:
            self.get_logger().info(f"attacker {self.attacker_id}: reneges (best score {d.score:.4g})")
            publish_json(self, self.det_pub, Detection(kind="attack", time=now, data={**info, "outcome": "renege",
                                                                              "attacker_payoff": 0.0,
                                                                              "defender_payoff": 0.0}))
            return
        j, i = self.inst.ids[d.vertex_j], self.inst.ids[d.when_i]
        self.get_logger().info(f"attacker {self.attacker_id}: attack-when({j}, {i}), expected {d.expected_payoff:.4g}")
        for v, t in self.seen:  # the robot may already have left i since the decision time
            if v == d.when_i and t >= self.t_decide:
                self.launch(t)
                break

    def launch(self, t_start: float) -> None:
        self.attack_started = True
        d = self.decision
        data = {"attacker": self.attacker_id, "robot": self.robot, "vertex": self.inst.ids[d.vertex_j],
                "when": self.inst.ids[d.when_i], "start": t_start, "L": self.L, "phi": float(self.spec.phi[d.vertex_j]),
                "psi": self.psi, "rho": self.rho, "expected_payoff": d.expected_payoff, "model": self.model,
                "T": self.T, "Lambda": self.Lambda}
        publish_json(self, self.status_pub, Status(event="attack", time=t_start, data=data))


def main(args: list[str] | None = None) -> int:
    return spin_node(AttackerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
